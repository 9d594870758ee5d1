//! Datasets in several segments (separate flights, or one log split at gaps).
#![allow(clippy::unwrap_used)]

use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext};

use crate::{Cia, CiaParams};

/// `z'' + K z' = Ku Uz - g` with these values.
const K: f64 = 0.8;
const KU: f64 = 20.0;
const G: f64 = 9.81;
const TS: f64 = 0.02;

/// One flight of `n` samples from rest at altitude `z0`: Uz is hover +- 0.05 (a PRBS held
/// for 25 samples), simulated exactly for the held input (the model's zero-order hold), with
/// white noise of `noise` m on z.
fn flight(seed: u64, n: usize, z0: f64, noise: f64) -> Dataset {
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
fn two_flights(noise: f64) -> (Dataset, Dataset) {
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
fn worst(k: f64, ku: f64, g: f64) -> f64 {
    [(k, K), (ku, KU), (g, G)]
        .iter()
        .map(|(v, t)| ((v - t) / t).abs())
        .fold(0.0, f64::max)
}

fn fit_error(data: &Dataset) -> (f64, crate::FittedCia) {
    // gamma0 = 1e6: the final estimate is the plain (filtered) least-squares one.
    let cia = Cia::new(CiaParams::altitude().gamma0(1e6).check().unwrap());
    let fit = cia.fit(data, &FitContext::default()).unwrap();
    let e = worst(
        fit.value("K").unwrap(),
        fit.value("Ku").unwrap(),
        fit.value("g").unwrap(),
    );
    (e, fit)
}

#[test]
fn altitude_on_two_flights_restarts_the_filters_and_beats_naive_concatenation() {
    let (split, naive) = two_flights(0.0);
    let (got, fit) = fit_error(&split);
    let alone = [flight(21, 3000, 0.0, 0.0), flight(22, 3000, 50.0, 0.0)]
        .iter()
        .map(|d| fit_error(d).0)
        .fold(0.0, f64::max);
    let (bad, _) = fit_error(&naive);
    eprintln!(
        "cia altitude two flights: K {:?} Ku {:?} g {:?}: worst relative error {got:.2e} \
         (each flight alone at most {alone:.2e}); glued {bad:.2e}",
        fit.value("K"),
        fit.value("Ku"),
        fit.value("g")
    );
    // Two flights carry more information than either alone: at least as accurate.
    assert!(got <= 1.5 * alone, "split {got:.2e} vs alone {alone:.2e}");
    // Glued, the filters see a 50 m step at the junction.
    assert!(bad > 100.0 * got, "glued {bad:.2e} vs split {got:.2e}");
    // The trajectory keeps the dataset's clock: its points after the junction are at 100 s
    // and later, none inside the gap.
    assert!(
        fit.trajectory_t
            .iter()
            .all(|t| *t <= 60.0 + 1e-9 || *t >= 100.0 - 1e-9)
    );
}
