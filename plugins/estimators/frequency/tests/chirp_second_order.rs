#![allow(clippy::unwrap_used)]
//! Test (b): a logarithmic chirp (0.1 to 20 Hz) at 40 Hz sampling through a known second-order
//! system with a 60 ms delay and measurement noise; and the time-domain verification on a
//! validation record through core's `FitReport`.

mod common;

use sysid_core::signal::Rng;
use sysid_core::{Dataset, Estimator, FitContext, FitReport, Model, RawParams};
use sysid_frequency::{FittedFreq, Freq, FreqEstimator, FreqParams};

const TS: f64 = 0.025;
const WN: f64 = 12.0;
const ZETA: f64 = 0.35;
const GAIN: f64 = 1.5;
const DELAY: f64 = 0.060;

/// A 120 s sweep (CIFER's typical length), output noise of 5 % of the output's standard
/// deviation. Across noise seeds 1..8 the errors were at most 0.61 % (wn), 1.25 % (zeta) and
/// 1.3 ms (delay); the noise-free record gives +0.9 % on zeta, the bias of Hann windows on a
/// sweep (input and lagging output see different parts of the taper).
fn chirp_record(seed: u64) -> Dataset {
    let t_end = 120.0;
    let n = (t_end / TS) as usize;
    let u: Vec<f64> = (0..n)
        .map(|k| common::log_chirp(k as f64 * TS, 0.1, 20.0, t_end))
        .collect();
    let y = common::second_order(
        |t| common::log_chirp(t, 0.1, 20.0, t_end),
        WN,
        ZETA,
        GAIN,
        DELAY,
        TS,
        n,
        25,
    );
    let noise = Rng::new(seed).white(n, 0.05 * common::std(&y));
    let y: Vec<f64> = y.iter().zip(&noise).map(|(a, b)| a + b).collect();
    Dataset::new(TS, vec![u], y, vec!["u".into()], "y".into()).unwrap()
}

fn params() -> FreqParams {
    FreqParams {
        num: 0,
        den: 2,
        delay_min: 0.0,
        delay_max: 0.15,
        w_min: Some(1.0),
        w_max: Some(40.0),
        ..FreqParams::default()
    }
}

/// Natural frequency, damping and delay of a fit with a complex pair.
fn figures(fit: &FittedFreq) -> (f64, f64, f64) {
    let pole = fit
        .poles
        .iter()
        .find(|p| p.im > 0.0)
        .expect("a complex pair");
    (pole.wn.unwrap(), pole.zeta.unwrap(), fit.tf.delay)
}

#[test]
fn chirp_fit_recovers_natural_frequency_damping_and_delay() {
    let data = chirp_record(1);
    let fit = Freq::new(params().check().unwrap())
        .fit(&data, &FitContext::default())
        .unwrap();
    let (wn, zeta, tau) = figures(&fit);
    eprintln!(
        "wn = {wn:.4} zeta = {zeta:.4} tau = {tau:.5} J = {:.3} ({:?}) coherence_mean = {:.3} \
         tf = {:?} warnings = {:?}",
        fit.cost, fit.verdict, fit.coherence_mean, fit.tf, fit.warnings
    );
    assert!((wn - WN).abs() / WN < 0.02, "wn = {wn}");
    assert!((zeta - ZETA).abs() / ZETA < 0.02, "zeta = {zeta}");
    assert!((tau - DELAY).abs() < 0.005, "tau = {tau}");
    assert!(fit.cost < 50.0, "J = {}", fit.cost);
    assert_eq!(fit.verdict.as_str(), "excellent");
    let gain = fit.tf.num[0][0] / fit.tf.den[2];
    assert!((gain - GAIN).abs() / GAIN < 0.02, "static gain {gain}");
}

#[test]
fn the_report_carries_navfit_metrics_and_validation_j_rms_and_theil() {
    let data = chirp_record(2);
    // Validation: a different excitation never used in the fit, a random binary sequence
    // held between samples (0.2 s clock), which is what core's zero-order-hold simulation
    // assumes of an input.
    let n = 1800;
    let uv = Rng::new(9).prbs(n, 1.0, 8);
    let held = uv.clone();
    let yv = common::second_order(
        move |t| {
            if t < 0.0 {
                0.0
            } else {
                held[((t / TS + 1e-9).floor() as usize).min(n - 1)]
            }
        },
        WN,
        ZETA,
        GAIN,
        DELAY,
        TS,
        n,
        25,
    );
    let val = Dataset::new(TS, vec![uv], yv, vec!["u".into()], "y".into()).unwrap();
    let raw = RawParams::new()
        .with("den", 2)
        .with("delay_max", 0.15)
        .with("w_min", 1.0)
        .with("w_max", 40.0);
    let est = FreqEstimator;
    est.check_params(&raw, 1).unwrap();
    let fitted = est.fit(&data, &raw, &FitContext::default()).unwrap();
    assert!(matches!(fitted.model, Model::TransferFunction(_)));
    let fr = &fitted.series["frequency_response"];
    for key in [
        "w",
        "mag_db",
        "phase_deg",
        "coherence",
        "fit_mag_db",
        "fit_phase_deg",
    ] {
        let arr = fr[key].as_array().unwrap_or_else(|| panic!("{key}"));
        assert_eq!(arr.len(), 200, "{key}");
        assert!(arr.iter().all(|v| v.as_f64().unwrap().is_finite()), "{key}");
    }
    let report = FitReport::assemble(fitted, &data, Some(&val)).unwrap();
    let est_m = &report.metrics.estimation;
    let cost = est_m.extra["cost"].as_f64().unwrap();
    assert!(cost < 50.0, "{cost}");
    assert_eq!(est_m.extra["cost_verdict"], "excellent");
    let coh = est_m.extra["coherence_mean"].as_f64().unwrap();
    assert!(coh > 0.8 && coh <= 1.0, "{coh}");
    let v = report.metrics.validation.as_ref().unwrap();
    let (j_rms, tic) = (v.j_rms.unwrap(), v.tic.unwrap());
    let fit_sim = v.fit_percent_sim.unwrap();
    eprintln!(
        "validation: j_rms = {j_rms:.5} tic = {tic:.5} fit% = {:.2} fit_sim% = {fit_sim:.2} (y std {:.3})",
        v.fit_percent,
        common::std(&val.output)
    );
    // Noise-free validation output: the simulated model follows it closely.
    assert!(j_rms < 0.05 * common::std(&val.output), "j_rms = {j_rms}");
    assert!(tic < 0.05, "tic = {tic}");
    assert!(fit_sim > 90.0, "fit_percent_sim = {fit_sim}");
    assert!(
        report
            .diagnostics
            .poles
            .iter()
            .all(|p| p.wn.is_some() && p.zeta.is_some())
    );
}

#[test]
fn a_sweep_with_the_default_band_is_fitted_over_its_coherent_range_without_a_feedback_finding() {
    let data = chirp_record(1);
    let params = FreqParams {
        w_min: None,
        w_max: None,
        ..params()
    };
    let fit = Freq::new(params.check().unwrap())
        .fit(&data, &FitContext::default())
        .unwrap();
    let (wn, zeta, tau) = figures(&fit);
    eprintln!(
        "band [{:.3}, {:.3}] ({:?}) wn = {wn:.4} zeta = {zeta:.4} tau = {tau:.5} J = {:.2} \
         findings {:?}",
        fit.band.lo, fit.band.hi, fit.band.source, fit.cost, fit.findings
    );
    assert_eq!(fit.band.source.as_str(), "coherence");
    assert!(fit.band.coherent.is_none(), "{:?}", fit.band);
    // The sweep covers 0.6-126 rad/s; the band must hold the resonance with room either side.
    assert!(
        fit.band.lo < WN / 4.0 && fit.band.hi > 3.0 * WN,
        "{:?}",
        fit.band
    );
    assert!((wn - WN).abs() / WN < 0.02, "wn = {wn}");
    assert!((zeta - ZETA).abs() / ZETA < 0.03, "zeta = {zeta}");
    assert!((tau - DELAY).abs() < 0.005, "tau = {tau}");
    assert!(fit.findings.is_empty(), "{:?}", fit.findings);
}
