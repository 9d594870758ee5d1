//! Datasets in several segments (separate flights, or one log split at gaps).
#![allow(clippy::unwrap_used)]

#[path = "../../../../tests/support/altitude_flights.rs"]
mod altitude_flights;

use sysid_core::{Dataset, FitContext};

use altitude_flights::{flight, two_flights, worst};

use crate::LseParams;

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
