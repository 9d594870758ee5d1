#!/usr/bin/env bash
# End-to-end speed of `sysid fit --method arx` against the Python reference
# (`oracle.py --method arx --backends numpy_ls`) on the same 10^6-row CSV, measured in one run.
# Usage: bench/cli_vs_oracle.sh [ROWS]   (needs ../shared/tools/setup-oracles.sh to have run)
set -euo pipefail
cd "$(dirname "$0")/.."
rows="${1:-1000000}"
py="${ORACLE_PY:-${XDG_CACHE_HOME:-$HOME/.cache}/sysid-oracles/bin/python}"
oracle="../shared/tools/oracle.py"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
csv="$work/arx.csv"
"$py" - "$rows" "$csv" <<'PY'
import sys, numpy as np
n, path = int(sys.argv[1]), sys.argv[2]
rng = np.random.default_rng(1)
u = np.sign(rng.standard_normal(n))
e = 0.01 * rng.standard_normal(n)
y = np.zeros(n)
for k in range(2, n):
    y[k] = 1.5 * y[k-1] - 0.7 * y[k-2] + 0.5 * u[k-1] + 0.2 * u[k-2] + e[k]
t = np.arange(n) * 0.01
np.savetxt(path, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="", fmt="%.17g")
PY
cargo build --release -q -p sysid-client --bin sysid
bin=target/release/sysid
now() { date +%s.%N; }
best() { # best of 3 wall-clock seconds of a command
  local b=1e9
  for _ in 1 2 3; do
    local s e; s=$(now); "$@" >/dev/null 2>&1; e=$(now)
    b=$(python3 -c "print(min($b, $e - $s))")
  done
  echo "$b"
}
ours=$(best "$bin" fit "$csv" --method arx --input u --output y --param na=2 --param nb=2 --param nk=1 --json)
ref=$(best "$py" "$oracle" "$csv" --method arx --na 2 --nb 2 --nk 1 --backends numpy_ls)
python3 - "$rows" "$ours" "$ref" <<'PY'
import sys
rows, ours, ref = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
print(f"rows={rows} sysid_fit_arx={ours:.3f}s oracle_numpy_ls={ref:.3f}s speedup={ref/ours:.1f}x (best of 3)")
PY
