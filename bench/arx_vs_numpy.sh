#!/usr/bin/env bash
# ARX(2,2,1) and ARMAX(2,2,1,1) ELS on 10^6 samples (criterion, release, one thread) next to
# numpy's lstsq on an ARX(2,2,1) regressor of the same size, measured in the same run.
# Usage: bench/arx_vs_numpy.sh   (needs ../shared/tools/setup-oracles.sh to have run)
set -euo pipefail
cd "$(dirname "$0")/.."
py="${ORACLE_PY:-${XDG_CACHE_HOME:-$HOME/.cache}/sysid-oracles/bin/python}"
cargo bench -q -p sysid-polynomial --bench fit -- --noplot 2>&1 | grep -E "^fit_1e6|time:"
"$py" - <<'PY'
import time, numpy as np
n = 1_000_000
rng = np.random.default_rng(1)
u = np.sign(rng.standard_normal(n)); e = 0.01 * rng.standard_normal(n)
y = np.zeros(n)
for k in range(2, n):
    y[k] = 1.5 * y[k-1] - 0.7 * y[k-2] + 0.5 * u[k-1] + 0.2 * u[k-2] + e[k]
phi = np.column_stack([-y[1:-1], -y[:-2], u[1:-1], u[:-2]]); Y = y[2:]
best = 1e9
for _ in range(5):
    t = time.perf_counter(); np.linalg.lstsq(phi, Y, rcond=None); best = min(best, time.perf_counter() - t)
print(f"numpy lstsq ARX(2,2,1) 1e6 rows (regressor prebuilt): best of 5 = {best*1e3:.1f} ms")
PY
