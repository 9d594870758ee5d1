//! The real roll of log171 (tests/fixtures/logs/ardupilot/log171.bin, ArduCopter 3.3 quad-X, see
//! tests/fixtures/README.md): the ACRO stretch 217-238.3 s, the only one with pilot stick
//! inputs (1-4 Hz) that excite the roll plant, before the crash at 238.4 s; input the roll mix
//! of the motor PWM, output IMU/GyrX (rad/s).
//!
//! What the data support (issue 12): about `0.36 e^{-0.044 s} / (s + 0.7)` rad/s per PWM over
//! 6-25 rad/s, J about 20-30. The roll loop is closed: below about 6 rad/s the direct estimate
//! is the controller's inverse (phase -125 to -160 deg, beyond what a first-order plant with at
//! most 0.1 s of delay can have), although the coherence there passes 0.6 from 3 rad/s up.
//!
//! Tolerances, from the data: the gain and the delay are set by the band's middle and top and
//! move little with the band's ends (gain 0.31-0.36, delay 0.037-0.047 s for bands starting at
//! 5.5-8 rad/s and ending at 25-32 rad/s, with 3- to 8-average windows), so they are held to
//! 0.30-0.40 and 0.035-0.050 s (less than half a 20 ms sample). The pole, about 0.7 rad/s, lies
//! a decade below the band: it only moves the phase at the band's low end by a few degrees,
//! exactly where the feedback contaminates it, and the fits put it anywhere in -1.3..+0.7
//! rad/s; the data only say that it is far below the band, so that is what is held (|a| below
//! a third of the band's low end).
//!
//! Figures of this version (default band, num=0, den=1): coherent range 2.99-31.37 rad/s, band
//! 5.94-31.37 rad/s (low end raised past the feedback signature),
//! `0.327 e^{-0.0399 s} / (s - 1.08)`, J = 29.2.
#![allow(clippy::unwrap_used)]

mod common;

use sysid_core::quality::code;
use sysid_core::signal::Rng;
use sysid_core::{Dataset, DatasetSpec, Estimator, FitContext, FitReport, Model, RawParams};
use sysid_format_dataflash::DataflashDecoder;
use sysid_frequency::FreqEstimator;

const LOG171: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../tests/fixtures/logs/ardupilot/log171.bin"
);
const ROLL_MIX: &str = "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4";

fn acro(reference: Option<&str>) -> Dataset {
    let mut f = std::fs::File::open(LOG171).unwrap();
    let log = DataflashDecoder::new().decode_log(&mut f).unwrap().log;
    let mut spec = DatasetSpec::new(vec![ROLL_MIX.into()], "IMU/GyrX".into());
    spec.window.start = Some(217.0);
    spec.window.end = Some(238.3);
    spec.reference = reference.map(str::to_string);
    Dataset::from_log(&log, &spec).unwrap()
}

fn first_order() -> RawParams {
    RawParams::new().with("num", 0).with("den", 1)
}

fn plant(model: &Model) -> (f64, f64, f64) {
    let Model::TransferFunction(tf) = model else {
        panic!("not a transfer function: {model:?}")
    };
    (tf.num[0][0], tf.den[1], tf.delay)
}

fn metric(extra: &serde_json::Value, key: &str) -> f64 {
    extra[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key}: {extra}"))
}

/// Every number in `v` is finite (`null` is allowed: absent optional values).
fn assert_finite(v: &serde_json::Value, path: &str) {
    common::assert_all_finite(v, path, &|_| true);
}

#[test]
fn the_acro_roll_with_the_default_band_gives_the_plant_the_issue_states() {
    let data = acro(None);
    let fitted = FreqEstimator
        .fit(&data, &first_order(), &FitContext::default())
        .unwrap();
    let (b, a, tau) = plant(&fitted.model);
    let m = fitted.diagnostics.extra["metrics"].clone();
    let (lo, hi, j) = (
        metric(&m, "fit_band_min"),
        metric(&m, "fit_band_max"),
        metric(&m, "cost"),
    );
    eprintln!(
        "{b:.4} e^(-{tau:.4} s) / (s + {a:.3}), J = {j:.1}, band [{lo:.2}, {hi:.2}] rad/s, \
         metrics {m}"
    );
    assert!((0.30..=0.40).contains(&b), "gain {b}");
    assert!((0.035..=0.050).contains(&tau), "delay {tau}");
    assert!(
        a.abs() < lo / 3.0,
        "pole {a} is not far below the band [{lo}, {hi}]"
    );
    assert!((10.0..=50.0).contains(&j), "J = {j}");
    assert!(
        (4.0..=8.0).contains(&lo) && (20.0..=40.0).contains(&hi),
        "[{lo}, {hi}]"
    );
    // The estimator says the pole is not determined.
    assert!(
        fitted
            .diagnostics
            .warnings
            .iter()
            .any(|w| w.contains("the data do not determine it")),
        "{:?}",
        fitted.diagnostics.warnings
    );
}

#[test]
fn the_default_band_on_the_acro_stretch_is_the_coherent_range_stated_in_the_report() {
    let data = acro(None);
    let fitted = FreqEstimator
        .fit(&data, &first_order(), &FitContext::default())
        .unwrap();
    let series = fitted.series["frequency_response"].clone();
    let report = FitReport::assemble(fitted, &data, None).unwrap();
    let extra = &serde_json::to_value(&report.metrics.estimation.extra).unwrap();
    assert_eq!(extra["band_source"], "coherence");
    let (lo, hi) = (metric(extra, "fit_band_min"), metric(extra, "fit_band_max"));
    let (c_lo, c_hi) = (
        metric(extra, "coherent_band_min"),
        metric(extra, "coherent_band_max"),
    );
    eprintln!("coherent [{c_lo:.3}, {c_hi:.3}], fitted [{lo:.3}, {hi:.3}] rad/s");
    assert!(c_lo < lo && (c_hi - hi).abs() < 1e-9, "{extra}");
    // On the reported grid: the coherent range passes 0.6 (single dips bridged) and the
    // coherence fails just outside it.
    let w: Vec<f64> = series["w"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let coh: Vec<f64> = series["coherence"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let inside: Vec<f64> = w
        .iter()
        .zip(&coh)
        .filter(|(w, _)| (c_lo..=c_hi).contains(*w))
        .map(|(_, c)| *c)
        .collect();
    let passing = inside.iter().filter(|c| **c >= 0.6).count();
    assert!(
        passing * 10 >= inside.len() * 9,
        "{passing} of {}",
        inside.len()
    );
    let fails_near = |a: f64, b: f64| {
        w.iter()
            .zip(&coh)
            .any(|(w, c)| (a..=b).contains(w) && *c < 0.6)
    };
    assert!(fails_near(c_lo / 1.15, c_lo), "below {c_lo}");
    assert!(fails_near(c_hi, c_hi * 1.15), "above {c_hi}");
    // The raised low end is a finding that names the range and the fix.
    let quality = report.quality.as_ref().unwrap();
    let cl = quality
        .reasons
        .iter()
        .find(|r| r.code == code::CLOSED_LOOP_SUSPECTED)
        .unwrap_or_else(|| panic!("{quality:?}"));
    assert!(
        cl.message.contains("the coherent range was"),
        "{}",
        cl.message
    );
    assert!(cl.message.contains("--reference"), "{}", cl.message);
}

#[test]
fn with_the_rate_target_as_reference_the_plant_comes_from_the_reference_ratio() {
    // RATE/RDes (10 Hz, held): the pilot's stick through ACRO's rate target.
    let data = acro(Some("RATE/RDes"));
    let fitted = FreqEstimator
        .fit(&data, &first_order(), &FitContext::default())
        .unwrap();
    let (b, a, tau) = plant(&fitted.model);
    let m = fitted.diagnostics.extra["metrics"].clone();
    let (lo, j) = (metric(&m, "fit_band_min"), metric(&m, "cost"));
    eprintln!("{b:.4} e^(-{tau:.4} s) / (s + {a:.3}), metrics {m}");
    assert_eq!(m["response_method"], "reference_ratio");
    assert_eq!(m["reference"], "RATE/RDes");
    assert!((0.30..=0.45).contains(&b), "gain {b}");
    assert!((0.02..=0.05).contains(&tau), "delay {tau}");
    assert!(a.abs() < lo / 2.0, "pole {a}, band from {lo}");
    assert!(j < 50.0, "J = {j}");
    assert!(
        fitted
            .diagnostics
            .findings
            .iter()
            .all(|r| r.code != code::CLOSED_LOOP_SUSPECTED),
        "{:?}",
        fitted.diagnostics.findings
    );
}

#[test]
fn the_issue_command_that_panicked_fits_finite_values_and_reports_cleanly() {
    // sysid fit log171.bin --method freq --input ROLL_MIX --output IMU/GyrX --start 217
    //   --end 238.3 --param den=2 --param num=0 --param w_min=6 --param w_max=40
    let data = acro(None);
    let raw = RawParams::new()
        .with("den", 2)
        .with("num", 0)
        .with("w_min", 6)
        .with("w_max", 40);
    match FreqEstimator.fit(&data, &raw, &FitContext::default()) {
        Ok(fitted) => {
            assert_finite(&serde_json::to_value(&fitted).unwrap(), "fitted");
            let Model::TransferFunction(tf) = &fitted.model else {
                panic!("{:?}", fitted.model)
            };
            eprintln!(
                "{tf:?} findings {:?} metrics {}",
                fitted.diagnostics.findings, fitted.diagnostics.extra["metrics"]
            );
            assert_eq!(fitted.diagnostics.extra["metrics"]["band_source"], "given");
            let report = FitReport::assemble(fitted, &data, None).unwrap();
            assert_finite(&serde_json::to_value(&report).unwrap(), "report");
            // An unstable pair with a negative gain: the verdict must not trust it.
            let q = report.quality.as_ref().unwrap();
            assert!(matches!(q.verdict.as_str(), "poor" | "useless"), "{q:?}");
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(!msg.contains("NaN") && !msg.is_empty(), "{msg}");
        }
    }
}

#[test]
fn an_output_unrelated_to_the_roll_input_is_refused_not_fitted() {
    // The real roll mix against seeded noise on the same grid.
    let real = acro(None);
    let noise = Rng::new(171).white(real.len(), 0.5);
    let data = Dataset::new(
        real.sample_time,
        real.inputs.clone(),
        noise,
        real.input_names.clone(),
        "noise".into(),
    )
    .unwrap();
    let msg = FreqEstimator
        .fit(&data, &first_order(), &FitContext::default())
        .unwrap_err()
        .to_string();
    eprintln!("{msg}");
    assert!(msg.contains("no usable fit band"), "{msg}");
    assert!(msg.contains("coherence_min = 0.6"), "{msg}");
    assert!(!msg.contains("NaN"), "{msg}");
}
