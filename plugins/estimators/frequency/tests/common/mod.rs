//! Shared test signals: a continuous-time simulation of known systems driven by analytic or
//! held inputs, sampled onto a grid.
#![allow(dead_code, clippy::unwrap_used, clippy::too_many_arguments)]

use std::f64::consts::PI;

/// Logarithmic chirp from `f0` to `f1` Hz over `t_end` s, amplitude 1.
pub fn log_chirp(t: f64, f0: f64, f1: f64, t_end: f64) -> f64 {
    if t <= 0.0 {
        return 0.0;
    }
    let k = (f1 / f0).ln() / t_end;
    (2.0 * PI * f0 * ((k * t).exp() - 1.0) / k).sin()
}

/// `y'' + 2 zeta wn y' + wn^2 y = gain wn^2 u(t - delay)`, integrated by RK4 with `sub` steps
/// per sample period `ts`, `n` samples of `y` at `k ts`.
pub fn second_order(
    u: impl Fn(f64) -> f64,
    wn: f64,
    zeta: f64,
    gain: f64,
    delay: f64,
    ts: f64,
    n: usize,
    sub: usize,
) -> Vec<f64> {
    let h = ts / sub as f64;
    let f = |t: f64, x: [f64; 2]| -> [f64; 2] {
        let ud = u(t - delay);
        [
            x[1],
            gain * wn * wn * ud - 2.0 * zeta * wn * x[1] - wn * wn * x[0],
        ]
    };
    let mut x = [0.0, 0.0];
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        out.push(x[0]);
        for j in 0..sub {
            let t = k as f64 * ts + j as f64 * h;
            let k1 = f(t, x);
            let k2 = f(
                t + h / 2.0,
                [x[0] + h / 2.0 * k1[0], x[1] + h / 2.0 * k1[1]],
            );
            let k3 = f(
                t + h / 2.0,
                [x[0] + h / 2.0 * k2[0], x[1] + h / 2.0 * k2[1]],
            );
            let k4 = f(t + h, [x[0] + h * k3[0], x[1] + h * k3[1]]);
            for i in 0..2 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    out
}

/// Standard deviation.
pub fn std(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

/// Every number in `v` is finite; `null` only at paths `null_ok` accepts (optional fields
/// absent by design).
pub fn assert_all_finite(v: &serde_json::Value, path: &str, null_ok: &dyn Fn(&str) -> bool) {
    match v {
        serde_json::Value::Null => assert!(null_ok(path), "null at {path}"),
        serde_json::Value::Number(n) => {
            assert!(n.as_f64().is_some_and(f64::is_finite), "{path}: {n}");
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                assert_all_finite(x, &format!("{path}[{i}]"), null_ok);
            }
        }
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                assert_all_finite(x, &format!("{path}.{k}"), null_ok);
            }
        }
        _ => {}
    }
}
