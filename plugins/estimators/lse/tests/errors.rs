//! Bad parameters and bad data are refused with messages that say what to do.
#![allow(clippy::unwrap_used)]

mod common;

use common::altitude_flight;
use sysid_core::{Dataset, ErrorKind, Estimator, FitContext, RawParams};
use sysid_lse::{LseEstimator, estimators};

fn raw(pairs: &[&str]) -> RawParams {
    RawParams::parse_pairs(pairs).unwrap()
}

#[test]
fn registry_lists_lse_version_two_with_its_parameter_table() {
    let list = estimators();
    assert_eq!(list.len(), 1);
    let info = list[0].info();
    assert_eq!(info.id, "lse");
    assert_eq!(info.version, 2);
    let names: Vec<&str> = info.params.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "model",
            "derivative",
            "lambda",
            "g",
            "n",
            "m",
            "delay_min",
            "delay_max",
            "instrument"
        ]
    );
}

#[test]
fn unknown_key_is_refused_and_the_known_keys_are_listed() {
    let err = LseEstimator.check_params(&raw(&["na=2"]), 1).unwrap_err();
    assert_eq!(err.field(), Some("na"));
    assert!(
        err.to_string().contains("model, derivative, lambda"),
        "{err}"
    );
}

#[test]
fn out_of_range_values_name_their_key() {
    for (pairs, key) in [
        (&["lambda=0"][..], "lambda"),
        (&["lambda=-3"][..], "lambda"),
        (&["lambda=inf"][..], "lambda"),
        (&["model=ct", "n=11"][..], "n"),
        (&["model=ct", "n=0"][..], "n"),
        (&["model=ct", "n=2", "m=2"][..], "m"),
        (&["model=ct", "g=9.81"][..], "g"),
        (&["model=ct", "derivative=euler"][..], "derivative"),
        (&["m=1"][..], "m"),
        (&["derivative=central", "lambda=2"][..], "lambda"),
        (&["model=arx"][..], "model"),
        (&["model=rate", "delay_min=-0.01"][..], "delay_min"),
        (&["model=rate", "delay_max=11"][..], "delay_max"),
        (&["model=rate", "delay_max=nan"][..], "delay_max"),
        (
            &["model=rate", "delay_min=0.08", "delay_max=0.05"][..],
            "delay_min",
        ),
        (
            &["model=rate", "delay_max=0.01", "delay_min=0.05"][..],
            "delay_min",
        ),
        (&["model=rate", "delay_min=0.2"][..], "delay_min"),
        (&["model=rate", "g=9.81"][..], "g"),
        (&["model=rate", "n=2"][..], "n"),
        (&["model=rate", "derivative=central"][..], "derivative"),
        (&["model=rate", "lambda=0"][..], "lambda"),
        (&["delay_max=0.1"][..], "delay_max"),
        (&["model=ct", "delay_min=0"][..], "delay_min"),
        (&["instrument=none"][..], "instrument"),
        (&["model=ct", "instrument=auto"][..], "instrument"),
        (&["model=rate", "instrument=maybe"][..], "instrument"),
    ] {
        let err = LseEstimator.check_params(&raw(pairs), 1).unwrap_err();
        assert_eq!(err.field(), Some(key), "{pairs:?}: {err}");
        assert_eq!(err.kind(), ErrorKind::InvalidArgument);
    }
}

#[test]
fn altitude_refuses_two_inputs_at_submit_time_and_at_fit_time() {
    let err = LseEstimator.check_params(&RawParams::new(), 2).unwrap_err();
    assert!(err.to_string().contains("exactly one input"), "{err}");
    let d = altitude_flight(1, 1000, 0.02, 0.0);
    let two = Dataset::new(
        0.02,
        vec![
            d.inputs[0].clone(),
            d.inputs[0].iter().map(|v| v * 0.5).collect(),
        ],
        d.output.clone(),
        vec!["a".into(), "b".into()],
        "z".into(),
    )
    .unwrap();
    let err = LseEstimator
        .fit(&two, &RawParams::new(), &FitContext::default())
        .unwrap_err();
    assert!(err.to_string().contains("exactly one input"), "{err}");
    assert!(LseEstimator.check_params(&raw(&["model=ct"]), 2).is_ok());
}

#[test]
fn constant_command_is_refused_because_it_does_not_excite_the_system() {
    let d = altitude_flight(1, 3000, 0.02, 0.003);
    let flat = Dataset::new(
        0.02,
        vec![vec![609.0; 3000]],
        d.output,
        vec!["Uz".into()],
        "z".into(),
    )
    .unwrap();
    let err = LseEstimator
        .fit(&flat, &RawParams::new(), &FitContext::default())
        .unwrap_err();
    assert_eq!(err.kind(), ErrorKind::FailedPrecondition);
    assert!(err.to_string().contains("does not excite"), "{err}");
}

#[test]
fn motionless_altitude_is_refused_naming_the_regressor_of_k() {
    let d = altitude_flight(1, 3000, 0.02, 0.0);
    let still = Dataset::new(
        0.02,
        d.inputs,
        vec![12.5; 3000],
        vec!["Uz".into()],
        "z".into(),
    )
    .unwrap();
    let err = LseEstimator
        .fit(&still, &RawParams::new(), &FitContext::default())
        .unwrap_err();
    eprintln!("{err}");
    assert_eq!(err.kind(), ErrorKind::FailedPrecondition);
    assert!(err.to_string().contains("`K`"), "{err}");
    assert!(err.to_string().contains("altitude does not move"), "{err}");
}

#[test]
fn record_shorter_than_the_filter_transient_is_refused() {
    // lambda = 5 rad/s drops 2 s = 100 samples at 50 Hz.
    let d = altitude_flight(1, 90, 0.02, 0.0);
    let err = LseEstimator
        .fit(&d, &RawParams::new(), &FitContext::default())
        .unwrap_err();
    assert_eq!(err.kind(), ErrorKind::FailedPrecondition);
    assert!(err.to_string().contains("regression rows"), "{err}");
    assert!(err.to_string().contains("longer window"), "{err}");
    let tiny = altitude_flight(1, 3, 0.02, 0.0);
    assert!(
        LseEstimator
            .fit(&tiny, &raw(&["derivative=euler"]), &FitContext::default())
            .is_err()
    );
}

#[test]
fn filter_bandwidth_above_nyquist_is_refused_and_near_it_warned() {
    let d = altitude_flight(1, 3000, 0.02, 0.003);
    // Nyquist at 50 Hz is pi / 0.02 = 157 rad/s.
    let err = LseEstimator
        .fit(&d, &raw(&["lambda=500"]), &FitContext::default())
        .unwrap_err();
    assert_eq!(err.field(), Some("lambda"), "{err}");
    assert!(err.to_string().contains("Nyquist"), "{err}");
    let fitted = LseEstimator
        .fit(&d, &raw(&["lambda=60"]), &FitContext::default())
        .unwrap();
    assert!(
        fitted
            .diagnostics
            .warnings
            .iter()
            .any(|w| w.contains("Nyquist")),
        "{:?}",
        fitted.diagnostics.warnings
    );
}

#[test]
fn detrended_altitude_data_get_a_warning_about_g() {
    let mut d = altitude_flight(1, 3000, 0.02, 0.003);
    d.apply_detrend(sysid_core::Detrend::Mean);
    let fitted = LseEstimator
        .fit(&d, &RawParams::new(), &FitContext::default())
        .unwrap();
    assert!(
        fitted
            .diagnostics
            .warnings
            .iter()
            .any(|w| w.contains("detrended")),
        "{:?}",
        fitted.diagnostics.warnings
    );
}

#[test]
fn cancelled_fit_stops_with_cancelled() {
    let d = altitude_flight(1, 1000, 0.02, 0.0);
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let ctx = FitContext::new(flag, None, 0);
    let err = LseEstimator.fit(&d, &RawParams::new(), &ctx).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Cancelled);
}

#[test]
fn rate_needs_an_input_and_takes_several() {
    let rate = raw(&["model=rate"]);
    let err = LseEstimator.check_params(&rate, 0).unwrap_err();
    assert!(err.to_string().contains("at least one input"), "{err}");
    assert!(LseEstimator.check_params(&rate, 3).is_ok());
}

#[test]
fn delay_search_longer_than_the_window_is_refused_naming_delay_max() {
    // 2 s of data: a delay of 2 s cannot be searched; 1.9 s leaves no rows after the filter
    // transient (0.5 s at lambda = 20).
    let d = altitude_flight(1, 101, 0.02, 0.0);
    for max in ["2", "5", "1.9"] {
        let err = LseEstimator
            .fit(
                &d,
                &raw(&["model=rate", &format!("delay_max={max}")]),
                &FitContext::default(),
            )
            .unwrap_err();
        eprintln!("delay_max={max}: {err}");
        assert_eq!(err.field(), Some("delay_max"), "{err}");
        assert_eq!(err.kind(), ErrorKind::InvalidArgument);
        assert!(err.to_string().contains("window"), "{err}");
    }
    assert!(
        LseEstimator
            .fit(
                &d,
                &raw(&["model=rate", "delay_max=0.5"]),
                &FitContext::default()
            )
            .is_ok()
    );
}

#[test]
fn constant_command_is_refused_for_the_rate_model_too() {
    let d = altitude_flight(1, 1000, 0.02, 0.003);
    let flat = Dataset::new(
        0.02,
        vec![vec![5.0; 1000]],
        d.output,
        vec!["u".into()],
        "p".into(),
    )
    .unwrap();
    let err = LseEstimator
        .fit(&flat, &raw(&["model=rate"]), &FitContext::default())
        .unwrap_err();
    assert_eq!(err.kind(), ErrorKind::FailedPrecondition);
    assert!(err.to_string().contains("does not excite"), "{err}");
}

#[test]
fn cancelled_rate_fit_stops_with_cancelled() {
    let d = altitude_flight(1, 1000, 0.02, 0.0);
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let ctx = FitContext::new(flag, None, 0);
    let err = LseEstimator
        .fit(&d, &raw(&["model=rate"]), &ctx)
        .unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Cancelled);
}

#[test]
fn constant_reference_cannot_serve_as_an_instrument() {
    let d = altitude_flight(1, 1000, 0.02, 0.003)
        .with_reference("RATE/RDes", vec![0.5; 1000])
        .unwrap();
    let err = LseEstimator
        .fit(&d, &raw(&["model=rate"]), &FitContext::default())
        .unwrap_err();
    eprintln!("{err}");
    assert_eq!(err.kind(), ErrorKind::FailedPrecondition);
    assert!(
        err.to_string()
            .contains("`RATE/RDes` cannot serve as an instrument"),
        "{err}"
    );
    assert!(err.to_string().contains("instrument=none"), "{err}");
    // Without instruments the same data fit.
    assert!(
        LseEstimator
            .fit(
                &d,
                &raw(&["model=rate", "instrument=none"]),
                &FitContext::default()
            )
            .is_ok()
    );
}

#[test]
fn a_reference_the_fit_does_not_use_is_warned_about() {
    let d = altitude_flight(1, 3000, 0.02, 0.003);
    let r = d.output.clone();
    let d = d.with_reference("CTUN/DAlt", r).unwrap();
    for pairs in [&[][..], &["model=rate", "instrument=none"][..]] {
        let fitted = LseEstimator
            .fit(&d, &raw(pairs), &FitContext::default())
            .unwrap();
        assert!(
            fitted
                .diagnostics
                .warnings
                .iter()
                .any(|w| w.contains("reference `CTUN/DAlt` is not used")),
            "{pairs:?}: {:?}",
            fitted.diagnostics.warnings
        );
    }
}
