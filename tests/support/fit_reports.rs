//! Real fit reports for the tests: the bundled dryer record (DaISy 96-006) through the same
//! registry the CLI uses, and a synthetic two-input record for the MISO cases.
//!
//! One file included by path (`#[path] mod common;`) by the integration tests of `sysid-plot`
//! and `sysid-export` and by the Bode unit test in `plot/src/bode.rs`, which need the same
//! reports: a crate of its own for these few helpers
//! would cost both a build and a dependency for test code only.
#![allow(clippy::unwrap_used, dead_code)]

use sysid_core::{DatasetSpec, DecodeOptions, FitContext, FitReport, FlightLog, RawParams, Window};
use sysid_plugins::FitRequest;

pub fn dryer() -> FlightLog {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/datasets/daisy/dryer.dat"
    );
    let opts = DecodeOptions {
        columns: Some(vec!["u".into(), "y".into()]),
        sample_time: Some(0.08),
        ..DecodeOptions::default()
    };
    sysid_plugins::decode_file(std::path::Path::new(path), None, &opts).unwrap()
}

/// A two-input record: y(k) = 1.5 y(k-1) - 0.7 y(k-2) + 0.5 u1(k-1) + 0.3 u2(k-2) + e.
pub fn miso() -> FlightLog {
    let mut rng = sysid_core::signal::Rng::new(7);
    let n = 800;
    let u1 = rng.prbs(n, 1.0, 2);
    let u2 = rng.prbs(n, 1.0, 3);
    let e = rng.white(n, 0.01);
    let mut y = vec![0.0; n];
    let mut text = String::from("time,u1,u2,y\n");
    for k in 0..n {
        if k >= 2 {
            y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u1[k - 1] + 0.3 * u2[k - 2] + e[k];
        }
        text.push_str(&format!(
            "{},{},{},{}\n",
            k as f64 * 0.01,
            u1[k],
            u2[k],
            y[k]
        ));
    }
    sysid_plugins::decode_bytes(text.as_bytes(), Some("csv"), &DecodeOptions::default()).unwrap()
}

pub fn fit(
    log: &FlightLog,
    inputs: &[&str],
    method: &str,
    params: &[(&str, &str)],
    validation: bool,
) -> FitReport {
    fit_ts(log, inputs, method, params, validation, None)
}

/// As the CLI's `fit` with `--ts`: the grid period is given, not taken from the log.
pub fn fit_ts(
    log: &FlightLog,
    inputs: &[&str],
    method: &str,
    params: &[(&str, &str)],
    validation: bool,
    ts: Option<f64>,
) -> FitReport {
    let mut raw = RawParams::new();
    for (k, v) in params {
        raw = raw.with(k, v);
    }
    let mut spec = DatasetSpec::new(
        inputs.iter().map(|s| s.to_string()).collect(),
        "y".to_string(),
    );
    spec.sample_time = ts;
    if validation {
        spec.window = Window {
            start: None,
            end: Some(50.0),
        };
    }
    let req = FitRequest {
        method: method.into(),
        params: raw,
        spec,
        validation: validation.then_some((Some(50.0), None)),
        mode: None,
        trim_unsafe: false,
    };
    sysid_plugins::fit(log, &req, &FitContext::with_seed(0)).unwrap()
}

pub fn dryer_fit(method: &str, params: &[(&str, &str)]) -> FitReport {
    fit_ts(&dryer(), &["u"], method, params, true, Some(0.08))
}
