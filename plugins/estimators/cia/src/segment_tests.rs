//! Datasets in several segments (separate flights, or one log split at gaps).
#![allow(clippy::unwrap_used)]

#[path = "../../../../tests/support/altitude_flights.rs"]
mod altitude_flights;

use sysid_core::{Dataset, FitContext};

use altitude_flights::{flight, two_flights, worst};

use crate::{Cia, CiaParams};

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
