#!/usr/bin/env bash
# PX4 ULog decoding: sysid-format-ulog next to pyulog, throughput and peak memory, in one run.
#  1. criterion (plugins/formats/ulog/benches/decode.rs): each of the five shared PX4 logs decoded
#     from memory N times per iteration (N x size >= 100 MB; concatenated ULog files are not a
#     valid log), median of 10 iterations; plus the output floor (allocating and writing the
#     decoded f64 vectors of sample.ulg, nothing decoded). Run twice: with glibc's default malloc
#     settings (freed logs go back to the kernel, so every decode pays fresh page faults) and
#     with GLIBC_TUNABLES that keep freed memory in the process.
#  2. pyulog.ULog(path) on the same files, timed inside one Python process, best of 3.
#  3. one real 100 MB ULog (sample.ulg with its data section repeated 25 times, subscriptions
#     kept and time stamps shifted so they keep increasing) decoded from disk by the
#     `ulog_decode` example (streamed, as `sysid` reads files) and by pyulog: median of 3, and
#     peak RSS from /usr/bin/time; peak RSS of the example on each of the five logs too.
# Ratios are computed from figures of this one run; the load average is printed before and after
# (the machine may be shared). MB = 10^6 bytes.
# Usage: bench/ulog_vs_pyulog.sh   (needs ../shared/tools/setup-oracles.sh to have run)
set -euo pipefail
cd "$(dirname "$0")/.."
py="${ORACLE_PY:-${XDG_CACHE_HOME:-$HOME/.cache}/sysid-oracles/bin/python}"
logs=../shared/data/logs/px4
names=(sample.ulg sample_appended_multiple.ulg sample_log_small.ulg
  sample_logging_tagged_and_default_params.ulg sample_px4_events.ulg)
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
keep=glibc.malloc.trim_threshold=2000000000:glibc.malloc.mmap_threshold=2000000000
target="${CARGO_TARGET_DIR:-target}"
echo "# $(date -u +%FT%TZ) commit $(git rev-parse --short HEAD 2>/dev/null || echo '?'), $(nproc) cores," \
  "load average (1/5/15 min) at start: $(cut -d' ' -f1-3 /proc/loadavg)"

cargo build --release -q -p sysid-format-ulog --example ulog_decode
cargo bench -q -p sysid-format-ulog --bench decode --no-run
bin="$target/release/examples/ulog_decode"

# 1. criterion, read back from its sample files: median seconds per iteration.
criterion() { # $1 = label
  cargo bench -q -p sysid-format-ulog --bench decode -- --noplot >"$work/bench-$1.log" 2>&1
  python3 - "$1" "$target/criterion" "$logs" "${names[@]}" >>"$work/rates.tsv" <<'PY'
import json, os, statistics, sys
label, crit, logs, names = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
def ids(name):
    size = os.path.getsize(os.path.join(logs, name))
    return f"{name} x{-(-100_000_000 // size)}"
for group, name in [("ulog_decode", n) for n in names] + [("ulog_output_floor", "sample.ulg")]:
    d = os.path.join(crit, group, ids(name), "new")
    b, s = (json.load(open(os.path.join(d, f))) for f in ("benchmark.json", "sample.json"))
    sec = statistics.median(t / i for t, i in zip(s["times"], s["iters"])) / 1e9
    print(label, group, name, b["throughput"]["Bytes"] / sec / 1e6, sep="\t")
PY
}
criterion default
GLIBC_TUNABLES=$keep criterion keep

# 3. a real 100 MB log.
big="$work/sample_x25.ulg"
python3 - "$logs/sample.ulg" "$big" <<'PY'
import struct, sys
src, dst = sys.argv[1], sys.argv[2]
b = open(src, "rb").read()
i, start, msgs = 16, None, []
while i + 3 <= len(b):
    size, typ = struct.unpack_from("<HB", b, i)
    if i + 3 + size > len(b):
        break
    if start is None and typ in b"ADLC":
        start = i  # the definitions section ends at the first subscription or logged string
    if start is not None:
        msgs.append((i, size, typ))
    i += 3 + size
at = {ord("D"): 5, ord("L"): 4, ord("C"): 6}  # where a message's uint64 time stamp is
ts = [struct.unpack_from("<Q", b, o + at[t])[0] for o, _, t in msgs if t in at]
span = max(ts) - min(ts) + 1_000_000
out, copy = bytearray(b[:start]), 0
while len(out) < 100_000_000:
    for o, s, t in msgs:
        if copy and t == ord("A"):
            continue  # subscribed already: the same ids keep their topics
        m = bytearray(b[o:o + 3 + s])
        if copy and t in at:
            struct.pack_into("<Q", m, at[t], struct.unpack_from("<Q", m, at[t])[0] + copy * span)
        out += m
    copy += 1
open(dst, "wb").write(out)
PY
for run in 1 2 3; do
  /usr/bin/time -f "rss_kb=%M" "$bin" "$big" >"$work/ours-$run.txt" 2>&1
  /usr/bin/time -f "rss_kb=%M" "$py" -c '
import sys, time, pyulog
t = time.perf_counter(); u = pyulog.ULog(sys.argv[1]); t = time.perf_counter() - t
n = sum(len(d.data["timestamp"]) for d in u.data_list)
print("decode_seconds_median=%.6f samples=%d" % (t, n))
' "$big" >"$work/py-$run.txt" 2>&1
done
/usr/bin/time -f "rss_kb=%M" "$py" -c 'import pyulog' >"$work/py-import.txt" 2>&1
for n in "${names[@]}"; do
  /usr/bin/time -f "rss_kb=%M" "$bin" "$logs/$n" >"$work/rss-$n.txt" 2>&1
done

# 2. pyulog on the five logs (after the Rust runs, so both see the files in the page cache).
"$py" - "$logs" "${names[@]}" >"$work/pyulog.tsv" <<'PY'
import os, sys, time, pyulog
logs, names = sys.argv[1], sys.argv[2:]
for name in names:
    path = os.path.join(logs, name)
    best = 1e9
    for _ in range(3):
        t = time.perf_counter(); pyulog.ULog(path); best = min(best, time.perf_counter() - t)
    print(name, os.path.getsize(path) / best / 1e6, sep="\t")
PY

echo "# load average at end: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$work" "$logs" "$big" "${names[@]}" <<'PY'
import os, re, statistics, sys
work, logs, big, names = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
rate = {}
for line in open(os.path.join(work, "rates.tsv")):
    label, group, name, mbs = line.split("\t")
    rate[label, group, name] = float(mbs)
py = {n: float(v) for n, v in (l.split("\t") for l in open(os.path.join(work, "pyulog.tsv")))}
def field(path, key):
    return float(re.search(key + r"=([0-9.]+)", open(path).read()).group(1))
print("\nDecoding from memory (criterion, median of 10 iterations of >= 100 MB each; pyulog best of 3):")
print(f"{'log':46} {'MB':>6} {'sysid MB/s':>11} {'(kept mem)':>11} {'pyulog MB/s':>12} {'ratio':>6} {'(kept)':>7} {'peak RSS MB':>12} {'RSS/size':>9}")
for n in names:
    size = os.path.getsize(os.path.join(logs, n)) / 1e6
    d, k = rate["default", "ulog_decode", n], rate["keep", "ulog_decode", n]
    rss = field(os.path.join(work, f"rss-{n}.txt"), "rss_kb") * 1024 / 1e6
    print(f"{n:46} {size:6.2f} {d:11.0f} {k:11.0f} {py[n]:12.1f} {d / py[n]:5.1f}x {k / py[n]:6.1f}x {rss:12.1f} {rss / size:8.1f}x")
d, k = rate["default", "ulog_output_floor", "sample.ulg"], rate["keep", "ulog_output_floor", "sample.ulg"]
p = py["sample.ulg"]
print(f"{'output floor, sample.ulg (allocate+write only)':46} {'':6} {d:11.0f} {k:11.0f} {'':12} {d / p:5.1f}x {k / p:6.1f}x")
size = os.path.getsize(big) / 1e6
ours = statistics.median(field(os.path.join(work, f"ours-{r}.txt"), "decode_seconds_median") for r in (1, 2, 3))
theirs = statistics.median(field(os.path.join(work, f"py-{r}.txt"), "decode_seconds_median") for r in (1, 2, 3))
ours_rss = max(field(os.path.join(work, f"ours-{r}.txt"), "rss_kb") for r in (1, 2, 3)) * 1024 / 1e6
py_rss = max(field(os.path.join(work, f"py-{r}.txt"), "rss_kb") for r in (1, 2, 3)) * 1024 / 1e6
py_base = field(os.path.join(work, "py-import.txt"), "rss_kb") * 1024 / 1e6
out = re.search(r"output_bytes=([0-9]+)", open(os.path.join(work, "ours-1.txt")).read()).group(1)
print(f"\nOne {size:.1f} MB log from disk (sample.ulg's data x25), median of 3 processes:")
print(f"  sysid  {ours:6.3f} s {size / ours:7.1f} MB/s  peak RSS {ours_rss:6.1f} MB ({ours_rss / size:.2f}x the file; decoded channels {int(out) / 1e6:.1f} MB)")
print(f"  pyulog {theirs:6.3f} s {size / theirs:7.1f} MB/s  peak RSS {py_rss:6.1f} MB ({py_rss - py_base:.1f} MB above `import pyulog`)")
print(f"  ratio  {theirs / ours:.1f}x")
PY
