#!/bin/sh
# Seeds for the `mcap` fuzz target, made at run time (nothing here is committed):
#   sh mcap_seeds.sh corpus/mcap
# The three ROS 2 bags of shared/ (Apache-2.0), whole and cut to their first 4 KiB (no
# summary: the decoder reads the data section from the start), and small JSON and protobuf
# files written by sysid_format_mcap::write_mcap (examples/mcap_seeds.rs).
set -eu
out=${1:-corpus/mcap}
mkdir -p "$out"
for f in ../../shared/data/logs/mcap/*.mcap; do
  cat "$f" > "$out/$(basename "$f")"
  head -c 4096 "$f" > "$out/head4k_$(basename "$f")"
done
cargo run --quiet --example mcap_seeds -- "$out"
