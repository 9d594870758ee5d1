#!/usr/bin/env bash
# PX4 ULog decoding: sysid-format-ulog next to pyulog, throughput and peak memory, in one run.
#
#  1. criterion (plugins/formats/ulog/benches/decode.rs): each of the five shared PX4 logs decoded
#     from memory N times per iteration (N x size >= 100 MB: concatenated ULog files are not a
#     valid log, so the same bytes are decoded N times), median of 10 iterations, wall clock;
#     plus the output floor (allocating and writing the f64 vectors a decode of sample.ulg
#     returns, nothing decoded). Run twice, the second time with GLIBC_TUNABLES that keep freed
#     memory in glibc's malloc ("glibc tun."): the bench and the example use mimalloc (no_thp),
#     the global allocator of `sysid` and `sysid-server`, so glibc's malloc is not used for the
#     decoded data and the second run measures the same thing again (run-to-run noise). Up to
#     commit c40661c both ran on glibc's malloc, where keeping freed memory ("kept") saved the
#     page faults of every decode's fresh output.
#  2. ROUNDS (default 5) interleaved rounds, each timing on every log: the `ulog_decode` example
#     streaming the file from disk as `sysid` does, N times (>= 100 MB; wall clock: median per
#     decode, CPU time: mean), as is and with the same GLIBC_TUNABLES; and pyulog.ULog(path) in
#     one Python process, best of 3. Both wall clock and CPU time (/proc/self/schedstat; Python's
#     process_time), because the machine may be shared: CPU time leaves out the waits for a core.
#     Ratios are per round, then the median over the rounds.
#  3. One real 100 MB ULog: sample.ulg with its data section repeated 25 times (subscriptions kept,
#     time stamps shifted so they keep increasing), in the same rounds, one decode each; and the
#     peak RSS (/usr/bin/time) of both on it and of the example on each of the five logs. Also in
#     each round, in a fresh process, the output floor: `ulog_decode --floor` allocating and
#     writing as many bytes of f64 vectors as that log decodes to, nothing read or decoded. Its
#     ratio to pyulog is the most any decoder returning f64 channels can reach on this machine.
#
# MB = 10^6 bytes. The load average is printed at the start and the end.
# Usage: bench/ulog_vs_pyulog.sh   (needs ../shared/tools/setup-oracles.sh to have run)
#        ROUNDS=3 CRITERION=0 bench/ulog_vs_pyulog.sh   (fewer rounds, section 1 left out)
set -euo pipefail
cd "$(dirname "$0")/.."
py="${ORACLE_PY:-${XDG_CACHE_HOME:-$HOME/.cache}/sysid-oracles/bin/python}"
rounds="${ROUNDS:-5}"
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

# 3. The 100 MB log.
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
files=()
for n in "${names[@]}"; do files+=("$logs/$n"); done
files+=("$big")
big_out=$("$bin" "$big" | sed -n 's/.*output_bytes=\([0-9]*\).*/\1/p')

cat >"$work/pyulog_time.py" <<'PY'
import os, sys, time, pyulog
tries = int(sys.argv[1])
for path in sys.argv[2:]:
    wall = cpu = 1e9
    for _ in range(tries):
        w, c = time.perf_counter(), time.process_time()
        pyulog.ULog(path)
        wall, cpu = min(wall, time.perf_counter() - w), min(cpu, time.process_time() - c)
    print(os.path.basename(path), os.path.getsize(path), wall, cpu, sep="\t")
PY

# 1. criterion, read back from its sample files: median seconds per iteration.
criterion() { # $1 = label
  cargo bench -q -p sysid-format-ulog --bench decode -- --noplot >"$work/bench-$1.log" 2>&1
  python3 - "$1" "$target/criterion" "$logs" "${names[@]}" >>"$work/criterion.tsv" <<'PY'
import json, os, statistics, sys
label, crit, logs, names = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
for group, name in [("ulog_decode", n) for n in names] + [("ulog_output_floor", "sample.ulg")]:
    size = os.path.getsize(os.path.join(logs, name))
    d = os.path.join(crit, group, f"{name} x{-(-100_000_000 // size)}", "new")
    b, s = (json.load(open(os.path.join(d, f))) for f in ("benchmark.json", "sample.json"))
    sec = statistics.median(t / i for t, i in zip(s["times"], s["iters"])) / 1e9
    print(label, group, name, b["throughput"]["Bytes"] / sec / 1e6, sep="\t")
PY
}
if [ "${CRITERION:-1}" != 0 ]; then
  criterion default
  GLIBC_TUNABLES=$keep criterion kept
fi

# 2. Interleaved rounds.
for r in $(seq "$rounds"); do
  for f in "${files[@]}"; do
    n=$(python3 -c "import os,sys; print(-(-100_000_000 // os.path.getsize(sys.argv[1])))" "$f")
    echo "$r $(basename "$f") default $("$bin" "$f" --repeat "$n")" >>"$work/ours.txt"
    if [ "$f" != "$big" ]; then
      echo "$r $(basename "$f") kept $(GLIBC_TUNABLES=$keep "$bin" "$f" --repeat "$n")" >>"$work/ours.txt"
    fi
  done
  echo "$r floor default $("$bin" "$big" --floor "$big_out")" >>"$work/ours.txt"
  "$py" "$work/pyulog_time.py" 3 "${files[@]:0:5}" | sed "s/^/$r\t/" >>"$work/pyulog.tsv"
  "$py" "$work/pyulog_time.py" 1 "$big" | sed "s/^/$r\t/" >>"$work/pyulog.tsv"
done

# Peak memory.
for f in "${files[@]}"; do
  /usr/bin/time -f "rss_kb=%M" "$bin" "$f" >"$work/rss-$(basename "$f").txt" 2>&1
done
/usr/bin/time -f "rss_kb=%M" "$py" -c 'import sys, pyulog; pyulog.ULog(sys.argv[1])' "$big" \
  >"$work/rss-pyulog.txt" 2>&1
/usr/bin/time -f "rss_kb=%M" "$py" -c 'import pyulog' >"$work/rss-pyulog-import.txt" 2>&1

echo "# load average at end: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$work" "$rounds" "$(basename "$big")" "${names[@]}" <<'PY'
import os, re, statistics, sys
work, rounds, big, names = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4:]
med = statistics.median
def val(text, key):
    return float(re.search(key + r"=([0-9.]+)", text).group(1))
ours = {}  # (round, name, malloc) -> (wall s per decode, cpu s per decode)
for line in open(os.path.join(work, "ours.txt")):
    r, name, malloc, rest = line.split(" ", 3)
    ours[int(r), name, malloc] = (val(rest, "decode_seconds_median"), val(rest, "cpu_seconds_mean"))
pyu, size = {}, {}
for line in open(os.path.join(work, "pyulog.tsv")):
    r, name, n, wall, cpu = line.split("\t")
    pyu[int(r), name], size[name] = (float(wall), float(cpu)), int(n) / 1e6
crit = {}
if os.path.exists(os.path.join(work, "criterion.tsv")):
    for line in open(os.path.join(work, "criterion.tsv")):
        label, group, name, mbs = line.split("\t")
        crit[label, group, name] = float(mbs)
rss = {n: val(open(os.path.join(work, f"rss-{n}.txt")).read(), "rss_kb") * 1024 / 1e6 for n in names + [big]}
R = range(1, rounds + 1)
def rate(name, k, malloc=None):  # median MB/s over the rounds; k = 0 wall, 1 cpu
    t = [(ours[r, name, malloc][k] if malloc else pyu[r, name][k]) for r in R]
    return size[name] / med(t)
def ratio(name, k, malloc):
    return med(pyu[r, name][k] / ours[r, name, malloc][k] for r in R)

if crit:
  print(f"\n1. criterion, from memory, >= 100 MB per iteration, median of 10 (wall clock, MB/s of input);")
  print(f"   ratio to pyulog's median wall-clock rate of section 2")
  print(f"{'log':46} {'sysid':>8} {'gl.tun.':>8} {'pyulog':>7} {'ratio':>6} {'gl.tun':>6}")
  for n in names + ["(output floor) sample.ulg"]:
    g, key = ("ulog_output_floor", "sample.ulg") if n.startswith("(") else ("ulog_decode", n)
    d, k, p = crit["default", g, key], crit["kept", g, key], rate(key, 0)
    print(f"{n:46} {d:8.0f} {k:8.0f} {p:7.1f} {d / p:5.1f}x {k / p:5.1f}x")

print(f"\n2. from disk (ulog_decode example, >= 100 MB per process) and pyulog, {rounds} interleaved rounds:")
print(f"   MB/s by CPU time (wall clock in brackets), ratio = median over rounds of pyulog time / ours")
print(f"{'log':46} {'MB':>6} {'sysid':>14} {'glibc tun.':>14} {'pyulog':>12} {'ratio':>12} {'ratio gl.tun':>12} {'peak RSS':>9}")
for n in names + [big]:
    has_kept = n != big
    k = f"{rate(n, 1, 'kept'):6.0f} ({rate(n, 0, 'kept'):5.0f})" if has_kept else ""
    rk = f"{ratio(n, 1, 'kept'):5.1f}x ({ratio(n, 0, 'kept'):4.1f}x)" if has_kept else ""
    print(f"{n:46} {size[n]:6.2f} {rate(n, 1, 'default'):6.0f} ({rate(n, 0, 'default'):5.0f}) {k:>14} "
          f"{rate(n, 1):4.1f} ({rate(n, 0):4.1f}) {ratio(n, 1, 'default'):5.1f}x ({ratio(n, 0, 'default'):4.1f}x) {rk:>12} "
          f"{rss[n]:6.1f} MB")

out = val(open(os.path.join(work, f"rss-{big}.txt")).read(), "output_bytes") / 1e6
prss = val(open(os.path.join(work, "rss-pyulog.txt")).read(), "rss_kb") * 1024 / 1e6
base = val(open(os.path.join(work, "rss-pyulog-import.txt")).read(), "rss_kb") * 1024 / 1e6
fl = [ours[r, "floor", "default"][1] for r in R]
print(f"\n3. output floor in a fresh process (allocate and write {out:.1f} MB of f64 vectors, nothing decoded): "
      f"{med(fl) * 1e3:.0f} ms CPU, median of {rounds}; pyulog/floor = "
      f"{med(pyu[r, big][1] / ours[r, 'floor', 'default'][1] for r in R):.1f}x, the most a decoder returning f64 channels can reach here")
print(f"   peak RSS on the {size[big]:.1f} MB log: sysid {rss[big]:.1f} MB ({rss[big] / size[big]:.2f}x the file; "
      f"the decoded channels alone are {out:.1f} MB), pyulog {prss:.1f} MB ({prss - base:.1f} MB above `import pyulog`)")
PY
