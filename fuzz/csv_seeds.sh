#!/bin/sh
# Seeds for the `csv` fuzz target, made at run time (nothing here is committed):
#   sh csv_seeds.sh corpus/csv
# The first byte of an input chooses the decode options (see fuzz_targets/csv.rs); every seed
# is written once per choice, as `0`..`3` in front of the text.
set -eu
out=${1:-corpus/csv}
mkdir -p "$out"
D=../../shared/data/datasets
tmp=$(mktemp -d)
head -n 8 $D/daisy/dryer.dat > "$tmp/dryer_head.dat"
head -n 3 $D/daisy/powerplant.dat > "$tmp/powerplant_head.dat"
head -n 8 $D/sysidentpy/buck_id.csv > "$tmp/buck_id_head.csv"
printf 't;u;y\n0;1,5;2\n0,5;2,5;3.25\n1;3;4\n' > "$tmp/semicolon.csv"
printf 'time [ms]\tu\ty\n0\t1\t2\n10\t2\t3\n20\t-1\t4\n' > "$tmp/tab_ms.tsv"
printf '"t","u [V]","a, b"\n0,1,2\n1,"2",3\n2,nan,4\n' > "$tmp/quoted_header.csv"
printf '# comment\n%% other\nx,u,y\r\n0,1,2\r\n0.1,inf,3\r\n\r\n0.2,-0,4\r\n' > "$tmp/x_crlf.csv"
printf '0,1\n1,2\n2,3\n3,5e-3\n' > "$tmp/headerless.csv"
printf 'gyr_x [rad/s],y (m),,t\n1,2,3,0\n4,5,6,1\n' > "$tmp/units_empty_name.csv"
for f in "$tmp"/*; do
  for k in 0 1 2 3; do
    { printf '%s' "$k"; cat "$f"; } > "$out/${k}_$(basename "$f")"
  done
done
rm -r "$tmp"
