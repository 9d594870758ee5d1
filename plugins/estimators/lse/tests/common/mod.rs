//! Deterministic simulated flights shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used)]

use nalgebra::DMatrix;
use sysid_core::Dataset;
use sysid_core::signal::Rng;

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
