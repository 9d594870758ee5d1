//! Bad input: every refusal is an error naming what is wrong, never a panic, and no output
//! ever carries a NaN.
#![allow(clippy::unwrap_used)]

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use common::altitude_record;
use sysid_cia::{CiaEstimator, estimators};
use sysid_core::signal::Rng;
use sysid_core::{Dataset, Error, ErrorKind, Estimator, FitContext, FittedModel, RawParams};

fn raw(pairs: &[(&str, &str)]) -> RawParams {
    pairs
        .iter()
        .fold(RawParams::new(), |p, (k, v)| p.with(k, v))
}

fn fit(ds: &Dataset, pairs: &[(&str, &str)]) -> Result<FittedModel, Error> {
    CiaEstimator.fit(ds, &raw(pairs), &FitContext::default())
}

/// Every number of the fit is finite (serde_json would write a NaN as `null`, so the
/// trajectories are checked element by element).
fn all_finite(fm: &FittedModel) -> bool {
    let params = fm
        .parameters
        .iter()
        .all(|p| p.value.is_finite() && p.std.is_none_or(f64::is_finite));
    let traj = fm.series["trajectories"]
        .as_object()
        .unwrap()
        .values()
        .all(|v| {
            v.as_array()
                .unwrap()
                .iter()
                .all(|x| x.as_f64().is_some_and(f64::is_finite))
        });
    let poles = fm
        .diagnostics
        .poles
        .iter()
        .all(|p| p.re.is_finite() && p.im.is_finite());
    let cond = fm.diagnostics.condition_number.is_some_and(f64::is_finite);
    params && traj && poles && cond
}

#[test]
fn registry_lists_cia_with_its_parameter_table() {
    let all = estimators();
    assert_eq!(all.len(), 1);
    let info = all[0].info();
    assert_eq!((info.id.as_str(), info.version), ("cia", 1));
    let keys: Vec<&str> = info.params.iter().map(|p| p.name.as_str()).collect();
    for k in [
        "model",
        "n",
        "m",
        "lambda",
        "d",
        "alpha",
        "gamma0",
        "constant",
        "settle_band",
        "settle_window",
        "warmup",
    ] {
        assert!(keys.contains(&k), "{k} missing from {keys:?}");
    }
}

#[test]
fn bad_parameters_are_refused_at_submit_time_naming_the_key() {
    let cases: &[(&[(&str, &str)], &str)] = &[
        (&[("alpha", "0")], "alpha"),
        (&[("alpha", "-0.1")], "alpha"),
        (&[("alpha", "nan")], "alpha"),
        (&[("gamma0", "0")], "gamma0"),
        (&[("gamma0", "-1000")], "gamma0"),
        (&[("gamma0", "inf")], "gamma0"),
        (&[("lambda", "0")], "lambda"),
        (&[("lambda", "-2")], "lambda"),
        (&[("model", "ct"), ("n", "2"), ("d", "1,-2")], "d"),
        (&[("model", "ct"), ("n", "3"), ("d", "1,1,6")], "d"),
        (&[("model", "ct"), ("n", "2"), ("d", "3")], "d"),
        (&[("model", "ct"), ("n", "0")], "n"),
        (&[("model", "ct"), ("n", "9")], "n"),
        (&[("model", "ct"), ("n", "2"), ("m", "2")], "m"),
        (&[("n", "3")], "n"),
        (&[("model", "box")], "model"),
        (&[("constant", "maybe")], "constant"),
        (&[("settle_window", "0")], "settle_window"),
        (&[("warmup", "-1")], "warmup"),
    ];
    for (pairs, key) in cases {
        let err = CiaEstimator.check_params(&raw(pairs), 1).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidArgument, "{pairs:?}: {err}");
        assert_eq!(err.field(), Some(*key), "{pairs:?}: {err}");
    }
    let err = CiaEstimator
        .check_params(&raw(&[("na", "2")]), 1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("`na`") && err.contains("lambda"), "{err}");
    let err = CiaEstimator.check_params(&RawParams::new(), 2).unwrap_err();
    assert_eq!(err.field(), Some("--input"), "{err}");
    CiaEstimator.check_params(&RawParams::new(), 1).unwrap();
}

#[test]
fn a_non_hurwitz_filter_names_the_offending_root() {
    let err = CiaEstimator
        .check_params(&raw(&[("model", "ct"), ("n", "3"), ("d", "1,1,6")]), 1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("not Hurwitz") && err.contains("root"), "{err}");
}

#[test]
fn orders_the_data_cannot_support_are_refused() {
    let ds = common::tf_record(&[1.0], &[1.0, 2.0], 0.01, 0.5, 1.0, 5, 0.0, 1);
    // 51 samples for an 8th-order model with 8 numerator terms: 16 parameters.
    let err = fit(
        &ds,
        &[
            ("model", "ct"),
            ("n", "8"),
            ("m", "7"),
            ("lambda", "50"),
            ("warmup", "0"),
        ],
    )
    .unwrap_err();
    assert_eq!(err.kind(), ErrorKind::FailedPrecondition, "{err}");
    assert!(
        err.to_string().contains("cannot support 16 parameters"),
        "{err}"
    );
    // A warm-up eating the record.
    let err = fit(&ds, &[("model", "ct"), ("n", "1"), ("warmup", "0.45")]).unwrap_err();
    assert_eq!(err.field(), Some("warmup"), "{err}");
    // A model whose regressors the input cannot separate: a first-order plant fitted as
    // third order with two zeros, excited by a slow square wave.
    let ds = common::tf_record(&[2.0], &[1.0, 1.0], 0.01, 30.0, 1.0, 1000, 0.0, 2);
    let err = fit(
        &ds,
        &[
            ("model", "ct"),
            ("n", "3"),
            ("m", "2"),
            ("gamma0", "1e12"),
            ("alpha", "1e-9"),
        ],
    )
    .unwrap_err();
    assert_eq!(err.kind(), ErrorKind::FailedPrecondition, "{err}");
    assert!(
        err.to_string()
            .contains("do not determine the 6 parameters"),
        "{err}"
    );
}

#[test]
fn data_problems_are_clear_errors() {
    let good = altitude_record(0.02, 30.0, 60.0, 50, 0.0, 1);
    // Constant input.
    let mut ds = good.clone();
    ds.inputs[0] = vec![600.0; ds.len()];
    let err = fit(&ds, &[]).unwrap_err();
    assert!(err.to_string().contains("constant"), "{err}");
    // Two inputs.
    let mut ds = good.clone();
    ds.inputs.push(ds.inputs[0].clone());
    ds.input_names.push("u2".into());
    assert_eq!(fit(&ds, &[]).unwrap_err().field(), Some("--input"));
    // Non-finite samples slipped in past Dataset::new (the fields are public).
    let mut ds = good.clone();
    ds.output[100] = f64::NAN;
    let err = fit(&ds, &[]).unwrap_err().to_string();
    assert!(
        err.contains("non-finite") && err.contains("t = 2.0"),
        "{err}"
    );
    let mut ds = good.clone();
    ds.inputs[0][7] = f64::INFINITY;
    assert!(fit(&ds, &[]).is_err());
    // Filter or forgetting too fast for the sampling.
    let err = fit(&good, &[("lambda", "80")]).unwrap_err();
    assert_eq!(err.field(), Some("lambda"), "{err}");
    let err = fit(&good, &[("alpha", "100")]).unwrap_err();
    assert_eq!(err.field(), Some("alpha"), "{err}");
    // Output constant: the K regressor is identically zero.
    let mut ds = good.clone();
    ds.output = vec![3.0; ds.len()];
    let err = fit(&ds, &[]).unwrap_err();
    assert!(err.to_string().contains("do not determine"), "{err}");
}

#[test]
fn huge_signals_give_an_error_or_finite_numbers_never_nan() {
    let good = altitude_record(0.02, 30.0, 60.0, 50, 0.0, 1);
    for scale in [1e100, 1e150, 1e200, 1e300] {
        let mut ds = good.clone();
        for v in ds.output.iter_mut().chain(ds.inputs[0].iter_mut()) {
            *v *= scale;
        }
        match fit(&ds, &[]) {
            Ok(fm) => assert!(all_finite(&fm), "scale {scale}: {:?}", fm.parameters),
            Err(e) => assert!(
                e.to_string().contains("overflow") || e.to_string().contains("determine"),
                "scale {scale}: {e}"
            ),
        }
    }
    // And tiny ones.
    let mut ds = good.clone();
    for v in ds.output.iter_mut().chain(ds.inputs[0].iter_mut()) {
        *v *= 1e-200;
    }
    if let Ok(fm) = fit(&ds, &[]) {
        assert!(all_finite(&fm));
    }
}

#[test]
fn random_records_and_settings_never_panic_or_return_nan() {
    let mut rng = Rng::new(99);
    for case in 0..60 {
        let n = 40 + (rng.next_u64() % 400) as usize;
        let ts = [0.001, 0.01, 0.1][case % 3];
        let u: Vec<f64> = (0..n)
            .map(|_| rng.normal() * 10f64.powi((case % 5) as i32))
            .collect();
        let y: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let ds = Dataset::new(ts, vec![u], y, vec!["u".into()], "y".into()).unwrap();
        let order = 1 + case % 3;
        let pairs: Vec<(String, String)> = vec![
            (
                "model".into(),
                if case % 2 == 0 { "ct" } else { "altitude" }.into(),
            ),
            (
                "lambda".into(),
                format!("{}", 0.1 + rng.uniform() * 0.9 / ts),
            ),
            (
                "alpha".into(),
                format!("{}", 1e-6 + rng.uniform() * 0.5 / ts),
            ),
            (
                "gamma0".into(),
                format!("{}", 10f64.powi((case % 13) as i32 - 6)),
            ),
        ];
        let mut p = RawParams::new();
        for (k, v) in &pairs {
            p = p.with(k, v);
        }
        if case % 2 == 0 {
            p = p
                .with("n", order)
                .with("m", case % order)
                .with("constant", case % 4 == 0);
        }
        let result = std::panic::catch_unwind(|| CiaEstimator.fit(&ds, &p, &FitContext::default()));
        let result = result.unwrap_or_else(|_| panic!("case {case} panicked: {pairs:?}"));
        if let Ok(fm) = result {
            assert!(all_finite(&fm), "case {case}: {:?}", fm.parameters);
        }
    }
}

#[test]
fn cancellation_stops_the_fit_and_progress_is_reported() {
    let ds = altitude_record(0.01, 200.0, 60.0, 50, 0.0, 1);
    let cancel = Arc::new(AtomicBool::new(true));
    let ctx = FitContext::new(cancel.clone(), None, 0);
    let err = CiaEstimator.fit(&ds, &RawParams::new(), &ctx).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Cancelled);
    let calls = Arc::new(AtomicUsize::new(0));
    let seen = calls.clone();
    let ctx = FitContext::new(
        Arc::new(AtomicBool::new(false)),
        Some(Arc::new(move |f: f64, _: &str| {
            assert!((0.0..=1.0).contains(&f));
            seen.fetch_add(1, Ordering::Relaxed);
        })),
        0,
    );
    CiaEstimator.fit(&ds, &RawParams::new(), &ctx).unwrap();
    // 20001 samples, a report every 4096 plus the first and the last.
    assert!(
        calls.load(Ordering::Relaxed) >= 6,
        "{}",
        calls.load(Ordering::Relaxed)
    );
}
