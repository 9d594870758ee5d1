//! A simulated closed rate loop with a known plant (`sysid_core::signal::ClosedLoop`): plant
//! `40 / (s + 4)` with a 30 ms delay, a PID on the measured rate, turbulence at the plant input
//! and gyro noise, pilot doublets and a multisine on the reference.
//!
//! `ClosedLoop::rate_loop`'s own excitation (multisine 0.15 rad/s per sine over 1-20 rad/s,
//! turbulence 0.3) leaves the reference coherent with the input over less than an octave: no
//! method can identify the plant from it, and the estimator says so (a test below). The
//! identification runs use a firmer, still plausible test: two minutes (24 000 samples at
//! 200 Hz), a multisine of 0.5 rad/s per sine over 1-40 rad/s (RMS about 1.2 rad/s,
//! 70 deg/s, a firm sweep), doublets of 0.5 rad/s and turbulence 0.1 (4 rad/s^2 of angular
//! acceleration). Turbulence at low and gyro noise through the controller at high frequency
//! still dominate parts of the direct estimate: without the reference the fit is biased.
//!
//! Figures (seeds 1-3, num=0, den=1, default band), relative errors of gain, pole, delay:
//! with the reference +1.0/+1.4/-2.8 %, +2.6/+5.4/-2.4 %, +4.6/+3.8/-3.1 %; without it
//! +18/+29/-20 %, +39/-141/-23 %, +46/-334/-38 %, J 415-687.
#![allow(clippy::unwrap_used)]

use sysid_core::quality::code;
use sysid_core::signal::ClosedLoop;
use sysid_core::{Dataset, Estimator, FitContext, FitReport, FittedModel, Model, RawParams};
use sysid_frequency::FreqEstimator;

/// The identification test (see the module docs).
fn firm_test(seed: u64) -> ClosedLoop {
    let mut cl = ClosedLoop::rate_loop(seed);
    cl.n = 24_000;
    cl.turbulence = 0.1;
    cl.multisine = 0.5;
    cl.band = (1.0, 40.0);
    cl.doublet = 0.5;
    cl
}

fn record(cl: &ClosedLoop, with_reference: bool) -> Dataset {
    let run = cl.run();
    let d = Dataset::new(
        cl.ts,
        vec![run.input],
        run.output,
        vec!["u".into()],
        "p".into(),
    )
    .unwrap();
    if with_reference {
        d.with_reference("r", run.reference).unwrap()
    } else {
        d
    }
}

fn first_order() -> RawParams {
    RawParams::new().with("num", 0).with("den", 1)
}

/// Gain, pole and delay of `b / (s + a) e^{-tau s}`.
fn plant(fitted: &FittedModel) -> (f64, f64, f64) {
    let Model::TransferFunction(tf) = &fitted.model else {
        panic!("not a transfer function: {:?}", fitted.model)
    };
    (tf.num[0][0], tf.den[1], tf.delay)
}

fn rel(v: f64, truth: f64) -> f64 {
    (v - truth) / truth
}

fn codes(fitted: &FittedModel) -> Vec<&str> {
    fitted
        .diagnostics
        .findings
        .iter()
        .map(|r| r.code.as_str())
        .collect()
}

#[test]
fn with_the_reference_freq_recovers_gain_pole_and_delay_within_ten_percent() {
    for seed in 1..=3 {
        let cl = firm_test(seed);
        let data = record(&cl, true);
        let fitted = FreqEstimator
            .fit(&data, &first_order(), &FitContext::default())
            .unwrap();
        let (b, a, tau) = plant(&fitted);
        let m = &fitted.diagnostics.extra["metrics"];
        eprintln!(
            "seed {seed}: {b:.3} / (s + {a:.4}) e^(-{tau:.4} s), errors {:+.1} % {:+.1} % \
             {:+.1} %, J = {:.1}, band [{:.2}, {:.2}] rad/s",
            100.0 * rel(b, cl.gain),
            100.0 * rel(a, cl.pole),
            100.0 * rel(tau, cl.delay),
            m["cost"],
            m["fit_band_min"].as_f64().unwrap(),
            m["fit_band_max"].as_f64().unwrap()
        );
        assert!(rel(b, cl.gain).abs() < 0.10, "seed {seed}: gain {b}");
        assert!(rel(a, cl.pole).abs() < 0.10, "seed {seed}: pole {a}");
        assert!(rel(tau, cl.delay).abs() < 0.10, "seed {seed}: delay {tau}");
        assert_eq!(m["response_method"], "reference_ratio");
        assert_eq!(m["reference"], "r");
        assert_eq!(m["band_source"], "coherence");
        assert!(m["cost"].as_f64().unwrap() < 50.0, "{m}");
        assert!(
            !codes(&fitted).contains(&code::CLOSED_LOOP_SUSPECTED),
            "{:?}",
            fitted.diagnostics.findings
        );
    }
}

#[test]
fn without_the_reference_the_fit_is_biased_and_flagged_closed_loop_suspected() {
    for seed in 1..=3 {
        let cl = firm_test(seed);
        let data = record(&cl, false);
        let fitted = FreqEstimator
            .fit(&data, &first_order(), &FitContext::default())
            .unwrap();
        let (b, a, tau) = plant(&fitted);
        let worst = [rel(b, cl.gain), rel(a, cl.pole), rel(tau, cl.delay)]
            .iter()
            .fold(0.0f64, |m, e| m.max(e.abs()));
        eprintln!(
            "seed {seed}: {b:.3} / (s + {a:.4}) e^(-{tau:.4} s), worst error {:.0} %, \
             findings {:?}",
            100.0 * worst,
            codes(&fitted)
        );
        // The direct estimate follows the controller's inverse where the noise drives the
        // input: far more than the reference method's few percent.
        assert!(worst > 0.15, "seed {seed}: not biased ({worst})");
        let finding = fitted
            .diagnostics
            .findings
            .iter()
            .find(|r| r.code == code::CLOSED_LOOP_SUSPECTED)
            .unwrap_or_else(|| panic!("seed {seed}: {:?}", fitted.diagnostics.findings));
        assert!(
            finding.message.contains("--reference"),
            "{}",
            finding.message
        );
        assert_eq!(
            fitted.diagnostics.extra["metrics"]["response_method"],
            "input_output"
        );
    }
}

#[test]
fn the_report_carries_the_band_and_the_closed_loop_finding_into_the_quality_verdict() {
    let cl = firm_test(1);
    let data = record(&cl, false);
    let fitted = FreqEstimator
        .fit(&data, &first_order(), &FitContext::default())
        .unwrap();
    let report = FitReport::assemble(fitted, &data, None).unwrap();
    let extra = &report.metrics.estimation.extra;
    for key in ["fit_band_min", "fit_band_max", "cost", "coherence_mean"] {
        assert!(extra[key].as_f64().is_some_and(f64::is_finite), "{key}");
    }
    assert_eq!(extra["band_source"], "coherence");
    let quality = report.quality.as_ref().unwrap();
    assert!(
        quality
            .reasons
            .iter()
            .any(|r| r.code == code::CLOSED_LOOP_SUSPECTED),
        "{quality:?}"
    );
    assert_ne!(quality.verdict.as_str(), "good");
}

#[test]
fn a_reference_that_barely_moves_the_loop_is_refused_for_lack_of_coherence() {
    // The loop's own defaults: strong turbulence, a weak multisine.
    let cl = ClosedLoop::rate_loop(1);
    let data = record(&cl, true);
    let err = FreqEstimator
        .fit(&data, &first_order(), &FitContext::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("no usable fit band"), "{err}");
    assert!(err.contains("reference `r`"), "{err}");
}

#[test]
fn several_inputs_with_one_reference_are_refused_naming_the_reference_flag() {
    let cl = firm_test(1);
    let run = cl.run();
    let second: Vec<f64> = run.input.iter().map(|v| 0.5 * v).collect();
    let data = Dataset::new(
        cl.ts,
        vec![run.input, second],
        run.output,
        vec!["u1".into(), "u2".into()],
        "p".into(),
    )
    .unwrap()
    .with_reference("r", run.reference)
    .unwrap();
    let err = FreqEstimator
        .fit(&data, &first_order(), &FitContext::default())
        .unwrap_err();
    assert_eq!(err.field(), Some("--reference"), "{err}");
    assert!(
        err.to_string().contains("cannot separate 2 inputs"),
        "{err}"
    );
}

#[test]
fn a_constant_reference_is_refused_naming_the_reference_flag() {
    let cl = firm_test(1);
    let run = cl.run();
    let n = run.output.len();
    let data = Dataset::new(
        cl.ts,
        vec![run.input],
        run.output,
        vec!["u".into()],
        "p".into(),
    )
    .unwrap()
    .with_reference("r", vec![0.3; n])
    .unwrap();
    let err = FreqEstimator
        .fit(&data, &first_order(), &FitContext::default())
        .unwrap_err();
    assert_eq!(err.field(), Some("--reference"), "{err}");
    assert!(err.to_string().contains("constant"), "{err}");
}
