#!/usr/bin/env python3
"""Reference for tests/oe.rs: output-error fit by scipy least squares on the simulation error.

    SYSID_DUMP_DIR=/tmp cargo test -p sysid-polynomial --test dump_data -- --ignored
    "$ORACLE_PY" plugins/estimators/polynomial/tests/oe_oracle.py /tmp/oe.csv

Model y = B/F u + e with nb=2, nf=2, nk=1; x = lfilter([0, b1, b2], [1, f1, f2], u) from zero
state; residuals y[k0:] - x[k0:] with k0 = max(nf, nk+nb-1) = 2.
"""
import json
import sys

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

d = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
u, y = d[:, 1], d[:, 2]
K0 = 2


def res(p):
    b1, b2, f1, f2 = p
    return y[K0:] - lfilter([0.0, b1, b2], [1.0, f1, f2], u)[K0:]


best = None
for start in ([0.5, 0.3, -1.5, 0.7], [0.1, 0.1, -1.0, 0.3]):
    r = least_squares(res, start, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=20000)
    if best is None or r.cost < best.cost:
        best = r
print(json.dumps({"b1": best.x[0], "b2": best.x[1], "f1": best.x[2], "f2": best.x[3],
                  "loss": 2 * best.cost / (len(y) - K0)}))
