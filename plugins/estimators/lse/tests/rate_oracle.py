"""Equation-error fit of p' = -a p + b u(t - tau) + c on SVF-filtered signals (reference for sysid-lse model=rate).
Filters lam^2 s^k/(s+lam)^2 by scipy.signal.lsim from rest at the first sample: p linear between samples (FOH),
u held (ZOH) and delayed exactly by tau (on a grid ten times finer, where the delay is whole samples).
Rows: samples k >= ceil(skip/Ts) + floor(reach/Ts) + 1 (the same rows for every candidate delay), reach = delay_max
or the longest instrument lag.
CSV columns: t, u_1..u_m, y; with --iv: t, u_1..u_m, r, y, and the solve is two-stage least squares
(statsmodels IV2SLS) with instruments [F[r](t - l_j) for lags l_j = j L/(m+1), j = 0..m+1, L = max(delay_max, (m+1) Ts),
s F[r]/lam... (here lam^2 s/(s+lam)^2 r, the physical derivative), F[1]]."""
import sys, json, argparse
import numpy as np
from scipy import signal

def filt(x, t, lam, k, interp):
    num = [0.0, 0.0, 0.0]; num[2 - k] = lam ** 2
    sysf = signal.lti(num, [1.0, 2 * lam, lam ** 2])
    _, y, _ = signal.lsim(sysf, x, t, interp=interp)
    return y

def filt_delayed(u, t, lam, tau, m=10):
    """F[v](t_k) with v(t) = u(t - tau), u held between samples and equal to u_0 before t_0, filters from
    rest at t_0; computed on a uniform grid m times finer where v is held too (exact when tau is a multiple
    of Ts/m, as lsim's zero-order hold is exact)."""
    ts = t[1] - t[0]
    h = ts / m
    sh = int(round(tau / h))
    assert abs(sh * h - tau) < 1e-9 * max(ts, 1), "tau must be a multiple of Ts/m"
    n = len(t)
    j = np.arange(n * m)
    src = np.clip((j - sh) // m, 0, n - 1)
    v = u[src]
    tf = j * h
    y0 = filt(v, tf, lam, 0, False); y1 = filt(v, tf, lam, 1, False)
    return y0[::m], y1[::m]

def fit(t, us, p, lam, tau, rows, Z=None):
    p0 = filt(p, t, lam, 0, True); p1 = filt(p, t, lam, 1, True)
    one = filt(np.ones_like(p), t, lam, 0, False)
    cols = [-p0]
    for u in us:
        cols.append(filt_delayed(u, t, lam, tau)[0])
    cols.append(one)
    X = np.column_stack(cols)[rows]; Y = p1[rows]
    if Z is None:
        th, *_ = np.linalg.lstsq(X, Y, rcond=None)
        r = Y - X @ th
        return th, float(r @ r), X, Y, None
    from statsmodels.sandbox.regression.gmm import IV2SLS
    res = IV2SLS(Y, X, Z[rows]).fit()
    th = res.params
    r = Y - X @ th
    # 2SLS criterion: the equation error projected on the instruments
    Q, _ = np.linalg.qr(Z[rows])
    pr = Q @ (Q.T @ r)
    return th, float(r @ r), X, Y, {'std': list(res.bse), 'cost2sls': float(pr @ pr) / len(rows)}

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('csv'); ap.add_argument('--lam', type=float, default=20); ap.add_argument('--skip', type=float, default=None)
    ap.add_argument('--delay-min', type=float, default=0.0); ap.add_argument('--delay-max', type=float, default=0.1)
    ap.add_argument('--taus', default=None, help='comma list of delays to evaluate')
    ap.add_argument('--iv', action='store_true', help='second-to-last column is the reference: 2SLS')
    a = ap.parse_args()
    data = np.loadtxt(a.csv, delimiter=',', skiprows=1)
    t = data[:, 0] - data[0, 0]; p = data[:, -1]
    last_u = data.shape[1] - (2 if a.iv else 1)
    us = [data[:, j] for j in range(1, last_u)]
    ts = (t[-1] - t[0]) / (len(t) - 1); t = np.arange(len(t)) * ts
    skip = a.skip if a.skip is not None else 10.0 / a.lam
    reach = a.delay_max
    Z = None
    if a.iv:
        r = data[:, -2]
        m = len(us) + 1
        L = max(a.delay_max, m * ts)
        lags = [L * j / m for j in range(m + 1)]
        reach = max(reach, lags[-1])
        zc = [filt_delayed(r, t, a.lam, round(l, 12))[0] for l in lags]
        zc.append(filt(r, t, a.lam, 1, False))
        zc.append(filt(np.ones_like(p), t, a.lam, 0, False))
        Z = np.column_stack(zc)
    first = int(np.ceil(skip / ts - 1e-9)) + int(np.floor(reach / ts + 1e-9)) + 1
    rows = np.arange(first, len(t))
    taus = [float(x) for x in a.taus.split(',')] if a.taus else list(np.arange(a.delay_min, a.delay_max + 1e-9, ts))
    out = []
    for tau in taus:
        th, sse, X, Y, iv = fit(t, us, p, a.lam, tau, rows, Z)
        s2 = sse / (len(rows) - X.shape[1])
        std = np.sqrt(np.diag(s2 * np.linalg.inv(X.T @ X))) if iv is None else np.array(iv['std'])
        o = {'tau': tau, 'a': th[0], 'b': list(th[1:-1]), 'c': th[-1],
             'std': list(std), 'sse': sse, 'mse': sse / len(rows)}
        if iv is not None:
            o['cost_2sls'] = iv['cost2sls']
        out.append(o)
    print(json.dumps({'rows': len(rows), 'first_row': int(first), 'ts': ts, 'results': out}, indent=1))

main()
