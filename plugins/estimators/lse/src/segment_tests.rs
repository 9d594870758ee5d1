//! Datasets in several segments (separate flights, or one log split at gaps).
#![allow(clippy::unwrap_used)]

use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext};

use crate::LseParams;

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

/// Worst relative error of a fit of `data` with `raw` parameters.
fn fit_error(data: &Dataset, raw: &sysid_core::RawParams) -> (f64, crate::FittedLse) {
    let lse = LseParams::from_raw(raw).unwrap().check().unwrap();
    let fit = lse.fit(data, &FitContext::default()).unwrap();
    let e = worst(
        fit.value("K").unwrap(),
        fit.value("Ku").unwrap(),
        fit.value("g").unwrap(),
    );
    (e, fit)
}

/// The split fit is as accurate as a fit of either flight alone; the glued record is not.
fn check_two_flights(raw: &sysid_core::RawParams, glued_factor: f64) -> crate::FittedLse {
    let (split, naive) = two_flights(0.0);
    let (got, fit) = fit_error(&split, raw);
    let alone = [flight(21, 3000, 0.0, 0.0), flight(22, 3000, 50.0, 0.0)]
        .iter()
        .map(|d| fit_error(d, raw).0)
        .fold(0.0, f64::max);
    let (bad, _) = fit_error(&naive, raw);
    eprintln!(
        "lse {raw:?} two flights: worst relative error {got:.2e} (each flight alone at most \
         {alone:.2e}); glued {bad:.2e}"
    );
    assert!(got <= 1.5 * alone, "split {got:.2e} vs alone {alone:.2e}");
    assert!(
        bad > glued_factor * got,
        "glued {bad:.2e} vs split {got:.2e}"
    );
    fit
}

#[test]
fn altitude_on_two_flights_restarts_the_filters_and_beats_naive_concatenation() {
    // Glued, the 50 m step at the junction rings through the filters as a climb that never
    // happened (1.4 relative error against 1.3e-3).
    let fit = check_two_flights(&sysid_core::RawParams::new(), 100.0);
    // Each segment loses its own filter transient.
    assert_eq!(fit.rows, 2 * (3000 - fit.transient_samples));
}

#[test]
fn differences_on_two_flights_never_straddle_the_junction() {
    // Central differences carry their own bias at every PRBS switch (6 % here, the same in
    // each flight alone); across the junction they see a 50 m jump (37 relative error).
    let raw = sysid_core::RawParams::new().with("derivative", "central");
    let fit = check_two_flights(&raw, 100.0);
    assert_eq!(fit.rows, 2 * (3000 - 2));
}
