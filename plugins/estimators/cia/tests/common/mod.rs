//! Shared test data: records simulated exactly (zero-order hold on the input, closed-form or
//! matrix-exponential state transition) from rest, independently of the crate under test.
#![allow(dead_code, clippy::unwrap_used)]

use nalgebra::DMatrix;
use sysid_core::Dataset;
use sysid_core::signal::Rng;

/// Paper 000, eq. 15: z'' + 0.804 z' = 0.016 Uz - 9.744.
pub const K: f64 = 0.804;
/// Propeller effectiveness of eq. 15.
pub const KU: f64 = 0.016;
/// Gravity of eq. 15.
pub const G: f64 = 9.744;

/// Hover command of eq. 15: Ku Uz = g.
pub fn hover() -> f64 {
    G / KU
}

/// Exact samples of z'' + K z' = Ku U - g for U held between samples, from z = z0, z' = 0.
pub fn simulate_altitude(u: &[f64], ts: f64, z0: f64) -> Vec<f64> {
    let e = (-K * ts).exp();
    let (mut z, mut v) = (z0, 0.0);
    let mut out = Vec::with_capacity(u.len());
    for uk in u {
        out.push(z);
        // v' = -K v + c, c held: v(h) = c/K + (v - c/K) e^(-Kh); z integrates it.
        let c = KU * uk - G;
        let vinf = c / K;
        z += vinf * ts + (v - vinf) * (1.0 - e) / K;
        v = vinf + (v - vinf) * e;
    }
    out
}

/// `seconds` of eq. 15 at sample time `ts`: Uz = hover + `amp` PRBS (switching with
/// probability 1/`clock` per sample), z exact from rest at 10 m, plus white measurement noise
/// of `noise` m.
pub fn altitude_record(
    ts: f64,
    seconds: f64,
    amp: f64,
    clock: usize,
    noise: f64,
    seed: u64,
) -> Dataset {
    let n = (seconds / ts).round() as usize + 1;
    let mut rng = Rng::new(seed);
    let u: Vec<f64> = rng
        .prbs(n, amp, clock)
        .iter()
        .map(|v| hover() + v)
        .collect();
    let z = simulate_altitude(&u, ts, 10.0);
    let e = rng.white(n, noise);
    let y: Vec<f64> = z.iter().zip(&e).map(|(z, e)| z + e).collect();
    Dataset::new(ts, vec![u], y, vec!["Uz".into()], "z".into()).unwrap()
}

/// Exact ZOH samples of `num(s)/den(s)` (strictly proper, monic den) from rest.
pub fn simulate_tf(num: &[f64], den: &[f64], u: &[f64], ts: f64) -> Vec<f64> {
    let n = den.len() - 1;
    // Controllable canonical: x' = A x + e_n u, y = c x.
    let mut aug = DMatrix::<f64>::zeros(n + 1, n + 1);
    for i in 0..n - 1 {
        aug[(i, i + 1)] = ts;
    }
    for j in 0..n {
        aug[(n - 1, j)] = -den[n - j] * ts;
    }
    aug[(n - 1, n)] = ts;
    let e = aug.exp();
    let mut c = vec![0.0; n];
    for (i, v) in num.iter().rev().enumerate() {
        c[i] = *v;
    }
    let mut x = vec![0.0; n];
    let mut out = Vec::with_capacity(u.len());
    for uk in u {
        out.push(c.iter().zip(&x).map(|(a, b)| a * b).sum());
        let next: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| e[(i, j)] * x[j]).sum::<f64>() + e[(i, n)] * uk)
            .collect();
        x = next;
    }
    out
}

/// `seconds` of `num(s)/den(s)` driven by a PRBS of amplitude `amp` from rest, plus white
/// output noise.
#[allow(clippy::too_many_arguments)]
pub fn tf_record(
    num: &[f64],
    den: &[f64],
    ts: f64,
    seconds: f64,
    amp: f64,
    clock: usize,
    noise: f64,
    seed: u64,
) -> Dataset {
    let n = (seconds / ts).round() as usize + 1;
    let mut rng = Rng::new(seed);
    let u = rng.prbs(n, amp, clock);
    let y0 = simulate_tf(num, den, &u, ts);
    let e = rng.white(n, noise);
    let y: Vec<f64> = y0.iter().zip(&e).map(|(a, b)| a + b).collect();
    Dataset::new(ts, vec![u], y, vec!["u".into()], "y".into()).unwrap()
}
