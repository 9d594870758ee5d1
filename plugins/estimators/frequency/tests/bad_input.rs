//! Bad input: a clear error naming the parameter (or a stated warning), never a panic, never a
//! NaN in the output.
#![allow(clippy::unwrap_used)]

mod common;

use sysid_core::signal::Rng;
use sysid_core::{Dataset, Estimator, FitContext, RawParams};
use sysid_frequency::FreqEstimator;

const TS: f64 = 0.02;

/// A white-noise input through a lightly damped discrete second-order system.
fn record(n: usize) -> Dataset {
    let mut rng = Rng::new(7);
    let u = rng.white(n, 1.0);
    let e = rng.white(n, 0.05);
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1] + e[k];
    }
    Dataset::new(TS, vec![u], y, vec!["u".into()], "y".into()).unwrap()
}

fn fit_err(data: &Dataset, raw: &RawParams) -> sysid_core::Error {
    FreqEstimator
        .fit(data, raw, &FitContext::default())
        .expect_err("the fit should be refused")
}

#[test]
fn a_record_too_short_for_the_lowest_frequency_names_w_min_and_the_fix() {
    let data = record(500); // 10 s
    let err = fit_err(
        &data,
        &RawParams::new().with("w_min", 0.5).with("w_max", 50),
    );
    assert_eq!(err.field(), Some("w_min"), "{err}");
    assert!(err.to_string().contains("too short"), "{err}");
}

#[test]
fn a_window_longer_than_the_record_is_refused() {
    let data = record(1000); // 20 s
    let raw = RawParams::new()
        .with("window_lengths", "30,10")
        .with("w_min", 2)
        .with("w_max", 50);
    let err = fit_err(&data, &raw);
    assert_eq!(err.field(), Some("window_lengths"), "{err}");
    assert!(err.to_string().contains("longer than the record"), "{err}");
}

#[test]
fn a_frequency_range_above_nyquist_is_refused_with_the_limit() {
    let data = record(2000);
    let err = fit_err(&data, &RawParams::new().with("w_min", 1).with("w_max", 200));
    assert_eq!(err.field(), Some("w_max"), "{err}");
    assert!(err.to_string().contains("157.0796"), "{err}");
}

#[test]
fn orders_the_fit_points_cannot_support_are_refused_before_and_after_the_data() {
    // At check time: 8 fit points are 16 residuals for 8 + 8 + 1 + 1 parameters.
    let raw = RawParams::new()
        .with("num", 8)
        .with("den", 8)
        .with("fit_points", 8);
    let err = FreqEstimator.check_params(&raw, 1).unwrap_err();
    assert_eq!(err.field(), Some("fit_points"), "{err}");
    // With the data: a coherence threshold only a few fit points pass.
    let data = record(4000);
    let raw = RawParams::new()
        .with("num", 3)
        .with("den", 4)
        .with("w_min", 1)
        .with("w_max", 150)
        .with("coherence_min", 0.999);
    let err = fit_err(&data, &raw).to_string();
    assert!(
        err.contains("cannot support these orders") || err.contains("reaches coherence_min"),
        "{err}"
    );
}

#[test]
fn an_output_unrelated_to_the_input_has_zero_coherence_and_is_refused() {
    let mut rng = Rng::new(3);
    let n = 4000;
    let u = rng.white(n, 1.0);
    // An all-zero output: every coherence is exactly zero.
    let data = Dataset::new(
        TS,
        vec![u.clone()],
        vec![0.0; n],
        vec!["u".into()],
        "y".into(),
    )
    .unwrap();
    let msg = fit_err(&data, &RawParams::new().with("w_min", 1).with("w_max", 50)).to_string();
    assert!(
        msg.contains("reaches coherence_min") && msg.contains("0.000"),
        "{msg}"
    );
    assert!(!msg.contains("NaN"), "{msg}");
    // Independent noise: only chance coherence (about 1/n_d, so a long window with three
    // segments may pass 0.6 at a point or two), never a fit.
    let data = Dataset::new(TS, vec![u], rng.white(n, 1.0), vec!["u".into()], "y".into()).unwrap();
    let msg = fit_err(&data, &RawParams::new().with("w_min", 1).with("w_max", 50)).to_string();
    assert!(
        msg.contains("reaches coherence_min") || msg.contains("cannot support these orders"),
        "{msg}"
    );
    assert!(!msg.contains("NaN"), "{msg}");
}

#[test]
fn negative_delay_bounds_and_improper_orders_are_refused_at_submit_time() {
    let est = FreqEstimator;
    let err = est
        .check_params(&RawParams::new().with("delay_max", -0.1), 1)
        .unwrap_err();
    assert_eq!(err.field(), Some("delay_max"));
    let err = est
        .check_params(
            &RawParams::new()
                .with("delay_min", 0.2)
                .with("delay_max", 0.1),
            1,
        )
        .unwrap_err();
    assert_eq!(err.field(), Some("delay_min"));
    let err = est
        .check_params(&RawParams::new().with("num", 3).with("den", 2), 1)
        .unwrap_err();
    assert!(err.to_string().contains("improper"), "{err}");
    let err = est
        .check_params(&RawParams::new().with("windowz", 3), 1)
        .unwrap_err();
    assert!(err.to_string().contains("windowz"), "{err}");
}

#[test]
fn a_band_limited_input_gives_a_finite_report_with_stated_warnings() {
    // The input only excites below ~10 rad/s: the upper part of the range has no coherence.
    let mut rng = Rng::new(11);
    let n = 6000;
    let white = rng.white(n, 1.0);
    let mut u = vec![0.0; n];
    for k in 1..n {
        u[k] = 0.85 * u[k - 1] + 0.15 * white[k];
    }
    let e = rng.white(n, 0.05);
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1];
    }
    let y: Vec<f64> = y.iter().zip(&e).map(|(a, b)| a + b).collect();
    let data = Dataset::new(TS, vec![u], y, vec!["u".into()], "y".into()).unwrap();
    let raw = RawParams::new().with("w_min", 1).with("w_max", 150);
    let fitted = FreqEstimator
        .fit(&data, &raw, &FitContext::default())
        .unwrap();
    let json = serde_json::to_value(&fitted).unwrap();
    assert_all_finite(&json, "");
    let w = fitted.diagnostics.warnings.join("\n");
    assert!(w.contains("fall below coherence_min"), "{w}");
}

/// Every number in `v` is finite; `null` only where an optional field is absent by design
/// (no condition number; no standard error where the information matrix is singular).
fn assert_all_finite(v: &serde_json::Value, path: &str) {
    common::assert_all_finite(v, path, &|p| {
        p.ends_with("condition_number") || p.ends_with(".std")
    });
}

#[test]
fn an_output_unrelated_to_the_input_with_the_default_band_is_refused_not_fitted() {
    let mut rng = Rng::new(5);
    let n = 6000;
    let u = rng.white(n, 1.0);
    let y = rng.white(n, 1.0);
    let data = Dataset::new(TS, vec![u], y, vec!["u".into()], "y".into()).unwrap();
    let msg = fit_err(&data, &RawParams::new()).to_string();
    assert!(msg.contains("no usable fit band"), "{msg}");
    assert!(msg.contains("give w_min and w_max"), "{msg}");
}

#[test]
fn one_given_end_of_the_band_is_kept_and_the_other_comes_from_coherence() {
    let data = record(6000);
    let fitted = FreqEstimator
        .fit(
            &data,
            &RawParams::new().with("w_min", 3.0),
            &FitContext::default(),
        )
        .unwrap();
    let m = &fitted.diagnostics.extra["metrics"];
    assert_eq!(m["band_source"], "mixed");
    assert_eq!(m["fit_band_min"].as_f64(), Some(3.0));
    let hi = m["fit_band_max"].as_f64().unwrap();
    assert!(
        hi > 6.0 && hi <= std::f64::consts::PI / (2.0 * TS) + 1e-9,
        "{hi}"
    );
}

#[test]
fn extreme_magnitudes_give_finite_numbers_or_a_clear_error_never_a_panic() {
    let base = record(4000);
    // (input scale, output scale, fits): within 1e-75..1e75 the fit is finite; beyond it the
    // spectra would overflow and the signal is refused with the fix.
    let cases = [
        (1e70, 1e-70, true),
        (1e-70, 1e70, true),
        (1e300, 1.0, false),
        (1.0, 1e-300, false),
        (1e80, 1e80, false),
    ];
    for (su, sy, fits) in cases {
        let u: Vec<f64> = base.inputs[0].iter().map(|v| v * su).collect();
        let y: Vec<f64> = base.output.iter().map(|v| v * sy).collect();
        let data = Dataset::new(TS, vec![u], y, vec!["u".into()], "y".into()).unwrap();
        for raw in [
            RawParams::new(),
            RawParams::new()
                .with("w_min", 1)
                .with("w_max", 60)
                .with("den", 2),
        ] {
            let r = FreqEstimator.fit(&data, &raw, &FitContext::default());
            if fits {
                let fitted = r.unwrap();
                assert_all_finite(&serde_json::to_value(&fitted).unwrap(), "");
            } else {
                let msg = r.unwrap_err().to_string();
                assert!(msg.contains("rescale it"), "{su:e} {sy:e}: {msg}");
            }
        }
    }
}
