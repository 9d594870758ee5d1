//! Deterministic simulated flights shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used)]

use nalgebra::DMatrix;
use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext, RawParams};
use sysid_lse::{FittedLse, LseParams};

/// A fit of `data` with `KEY=VALUE` parameters, through the checked parameters.
pub fn fit(pairs: &[&str], data: &Dataset) -> FittedLse {
    LseParams::from_raw(&RawParams::parse_pairs(pairs).unwrap())
        .unwrap()
        .check()
        .unwrap()
        .fit(data, &FitContext::default())
        .unwrap()
}

/// Paper 000, eq. 15: `z'' + 0.804 z' = 0.016 Uz - 9.744`.
pub const K: f64 = 0.804;
/// Propeller effectiveness of eq. 15.
pub const KU: f64 = 0.016;
/// Gravity of eq. 15.
pub const G: f64 = 9.744;
/// Hover command `g / Ku`.
pub const HOVER: f64 = G / KU;

/// A held random excitation around `offset`: a new level uniform in `[-amp, amp]` every
/// 0.5..2 s (25..100 samples at 50 Hz).
pub fn held_random(rng: &mut Rng, n: usize, offset: f64, amp: f64, min_hold: usize) -> Vec<f64> {
    let mut u = Vec::with_capacity(n);
    while u.len() < n {
        let level = offset + amp * (2.0 * rng.uniform() - 1.0);
        let hold = min_hold + (rng.uniform() * 3.0 * min_hold as f64) as usize;
        for _ in 0..hold.min(n - u.len()) {
            u.push(level);
        }
    }
    u
}

/// Altitude flight of eq. 15 sampled every `ts` for `n` samples, Uz held between samples and
/// integrated exactly (closed form of the first-order speed equation), altitude measured with
/// Gaussian noise of `noise` m.
pub fn altitude_flight(seed: u64, n: usize, ts: f64, noise: f64) -> Dataset {
    altitude_flight_with(seed, n, ts, noise, K, KU, G)
}

/// As [`altitude_flight`] with other parameters.
pub fn altitude_flight_with(
    seed: u64,
    n: usize,
    ts: f64,
    noise: f64,
    k: f64,
    ku: f64,
    g: f64,
) -> Dataset {
    let mut rng = Rng::new(seed);
    let u = held_random(&mut rng, n, g / ku, 40.0, 25);
    let e = (-k * ts).exp();
    let (mut z, mut v) = (10.0f64, 0.0f64);
    let mut y = Vec::with_capacity(n);
    for uk in &u {
        y.push(z + noise * rng.normal());
        // Speed relaxes to vs = (Ku Uz - g)/K with time constant 1/K while Uz is held.
        let vs = (ku * uk - g) / k;
        z += vs * ts + (v - vs) * (1.0 - e) / k;
        v = vs + (v - vs) * e;
    }
    Dataset::new(ts, vec![u], y, vec!["Uz".into()], "z".into()).unwrap()
}

/// Exact ZOH simulation of `num(s)/den(s)` (strictly proper, descending powers) from rest.
pub fn simulate_tf(num: &[f64], den: &[f64], u: &[f64], ts: f64) -> Vec<f64> {
    let n = den.len() - 1;
    let a0 = den[0];
    // Controllable canonical form: x' = A x + e_n u, y = c x.
    let mut aug = DMatrix::<f64>::zeros(n + 1, n + 1);
    for i in 0..n - 1 {
        aug[(i, i + 1)] = ts;
    }
    for j in 0..n {
        aug[(n - 1, j)] = -den[n - j] / a0 * ts;
    }
    aug[(n - 1, n)] = ts;
    let e = aug.exp();
    let mut c = vec![0.0; n];
    for (i, b) in num.iter().rev().enumerate() {
        c[i] = b / a0;
    }
    let mut x = vec![0.0; n];
    let mut y = Vec::with_capacity(u.len());
    for uk in u {
        y.push(c.iter().zip(&x).map(|(c, x)| c * x).sum());
        let next: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| e[(i, j)] * x[j]).sum::<f64>() + e[(i, n)] * uk)
            .collect();
        x = next;
    }
    y
}

/// Relative error `|est - truth| / |truth|`.
pub fn rel(est: f64, truth: f64) -> f64 {
    (est - truth).abs() / truth.abs()
}

/// A body rate `p' = -a p + sum_i b_i u_i(t - tau) + c` driven by held commands, integrated
/// exactly: the delayed commands switch `tau` after the samples, so every period is two exact
/// sub-steps of the first-order lag. Commands before the first sample equal the first sample;
/// the rate starts at `p0`. Returns the noise-free rate.
pub fn simulate_rate(
    a: f64,
    b: &[f64],
    c: f64,
    tau: f64,
    inputs: &[Vec<f64>],
    ts: f64,
    p0: f64,
) -> Vec<f64> {
    let n = inputs[0].len();
    let x = tau / ts;
    let d = x.floor() as usize;
    let frac = x - d as f64;
    let relax = |p: f64, v: f64, h: f64| {
        // Exact over h with the right-hand side's forcing v held.
        let e = (-a * h).exp();
        p * e + v * (1.0 - e) / a
    };
    let at = |u: &[f64], k: usize, back: usize| u[k.saturating_sub(back)];
    let mut p = p0;
    let mut y = Vec::with_capacity(n);
    for k in 0..n {
        y.push(p);
        let before: f64 = b
            .iter()
            .zip(inputs)
            .map(|(b, u)| b * at(u, k, d + 1))
            .sum::<f64>()
            + c;
        let after: f64 = b
            .iter()
            .zip(inputs)
            .map(|(b, u)| b * at(u, k, d))
            .sum::<f64>()
            + c;
        if frac > 0.0 {
            p = relax(p, before, frac * ts);
        }
        p = relax(p, after, (1.0 - frac) * ts);
    }
    y
}

/// A rate flight from rest: commands held for 60-240 ms at random levels in `[-30, 30]`
/// around 5, one per gain in `b`, the rate of [`simulate_rate`] measured with Gaussian gyro
/// noise of `noise`.
#[allow(clippy::too_many_arguments)]
pub fn rate_flight(
    seed: u64,
    n: usize,
    ts: f64,
    a: f64,
    b: &[f64],
    c: f64,
    tau: f64,
    noise: f64,
) -> Dataset {
    let mut rng = Rng::new(seed);
    let hold = ((0.06 / ts).round() as usize).max(1);
    let inputs: Vec<Vec<f64>> = b
        .iter()
        .map(|_| held_random(&mut rng, n, 5.0, 30.0, hold))
        .collect();
    let p = simulate_rate(a, b, c, tau, &inputs, ts, 0.0);
    let y: Vec<f64> = p.iter().map(|v| v + noise * rng.normal()).collect();
    let names = (1..=b.len())
        .map(|i| {
            if b.len() == 1 {
                "u".to_string()
            } else {
                format!("u{i}")
            }
        })
        .collect();
    Dataset::new(ts, inputs, y, names, "p".into()).unwrap()
}

/// Writes `t,u,y` of a one-input dataset as CSV with 17 significant digits, for the Python
/// oracles; to `LSE_ORACLE_CSV` when set, else to `default_path`.
pub fn write_csv(data: &Dataset, default_path: &str) {
    let path = std::env::var("LSE_ORACLE_CSV").unwrap_or_else(|_| default_path.into());
    let mut s = String::from("t,u,y\n");
    for k in 0..data.len() {
        s.push_str(&format!(
            "{:.17e},{:.17e},{:.17e}\n",
            data.time(k),
            data.inputs[0][k],
            data.output[k]
        ));
    }
    std::fs::write(&path, s).unwrap();
}
