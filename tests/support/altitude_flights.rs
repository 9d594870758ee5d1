//! Synthetic altitude flights for the two-flight (segmented dataset) tests of the LSE and CIA
//! estimators: `z'' + K z' = Ku Uz - g`, simulated exactly for the held input.
//!
//! One file included by path (`#[path] mod ...;`) by `segment_tests.rs` of `sysid-lse` and
//! `sysid-cia`, which fit the same flights: a crate of its own for these few helpers would
//! cost a build and a dependency for test code only.
#![allow(clippy::unwrap_used)]

use sysid_core::Dataset;
use sysid_core::signal::Rng;

/// `z'' + K z' = Ku Uz - g` with these values.
pub(super) const K: f64 = 0.8;
pub(super) const KU: f64 = 20.0;
pub(super) const G: f64 = 9.81;
pub(super) const TS: f64 = 0.02;

/// One flight of `n` samples from rest at altitude `z0`: Uz is hover +- 0.05 (a PRBS held
/// for 25 samples), simulated exactly for the held input (the model's zero-order hold), with
/// white noise of `noise` m on z.
pub(super) fn flight(seed: u64, n: usize, z0: f64, noise: f64) -> Dataset {
    let mut rng = Rng::new(seed);
    let hover = G / KU;
    let du = rng.prbs(n, 0.05, 25);
    let e = (-K * TS).exp();
    let (mut z, mut v) = (z0, 0.0);
    let mut zs = Vec::with_capacity(n);
    let mut us = Vec::with_capacity(n);
    for d in du {
        let u = hover + d;
        zs.push(z + noise * rng.normal());
        us.push(u);
        let f = KU * u - G;
        let z_next = z + (1.0 - e) / K * v + f / K * (TS - (1.0 - e) / K);
        v = e * v + (1.0 - e) / K * f;
        z = z_next;
    }
    Dataset::new(TS, vec![us], zs, vec!["uz".into()], "z".into()).unwrap()
}

/// Two flights 60 s each, the second from 50 m higher (another take-off site), recorded
/// 100 s after the first; and the same samples glued into one record.
pub(super) fn two_flights(noise: f64) -> (Dataset, Dataset) {
    let a = flight(21, 3000, 0.0, noise);
    let mut b = flight(22, 3000, 50.0, noise);
    b.start = 100.0;
    let split = Dataset::concat(&[a, b]).unwrap();
    let naive = Dataset::new(
        TS,
        split.inputs.clone(),
        split.output.clone(),
        vec!["uz".into()],
        "z".into(),
    )
    .unwrap();
    (split, naive)
}

/// Largest relative error of K, Ku, g.
pub(super) fn worst(k: f64, ku: f64, g: f64) -> f64 {
    [(k, K), (ku, KU), (g, G)]
        .iter()
        .map(|(v, t)| ((v - t) / t).abs())
        .fold(0.0, f64::max)
}
