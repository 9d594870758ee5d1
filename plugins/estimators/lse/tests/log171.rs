//! The templates on the real ArduCopter log171 (tests/fixtures/logs/ardupilot/log171.bin,
//! PROVENANCE.md): the rate template on the ACRO roll stretch 217-238.3 s, the altitude
//! template on the demo's LOITER window. Both are closed-loop data; the tests state what the
//! equation-error fits find and hold the fits to saying so, not to a plausible-looking number.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use sysid_core::dataset::DatasetSpec;
use sysid_core::{
    Dataset, Estimator, FitContext, FitReport, FittedModel, FlightLog, RawParams, Verdict,
};
use sysid_format_dataflash::DataflashDecoder;
use sysid_lse::LseEstimator;

/// The roll mix of the quad-X log171: motors 2 and 3 minus 1 and 4 (PWM).
const ROLL_MIX: &str = "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4";
/// The summed motor command of the demo's altitude job.
const THRUST_SUM: &str = "RCOU/Ch1 + RCOU/Ch2 + RCOU/Ch3 + RCOU/Ch4";

/// Issue 12's frequency-domain plant over 6-25 rad/s (coherent band of the ACRO stretch):
/// `0.36 e^(-0.044 s) / (s + 0.7)` rad/s per PWM.
const FREQ_GAIN: f64 = 0.36;
const FREQ_POLE: f64 = 0.7;
const FREQ_DELAY: f64 = 0.044;

fn log171() -> FlightLog {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../tests/fixtures/logs/ardupilot/log171.bin");
    let mut f = std::fs::File::open(&path).unwrap();
    DataflashDecoder::new().decode_log(&mut f).unwrap().log
}

fn window(log: &FlightLog, input: &str, output: &str, start: f64, end: f64) -> Dataset {
    window_with(log, input, output, start, end, None)
}

fn window_with(
    log: &FlightLog,
    input: &str,
    output: &str,
    start: f64,
    end: f64,
    reference: Option<&str>,
) -> Dataset {
    let mut spec = DatasetSpec::new(vec![input.into()], output.into());
    spec.reference = reference.map(str::to_string);
    spec.window.start = Some(start);
    spec.window.end = Some(end);
    Dataset::from_log(log, &spec).unwrap()
}

fn value(f: &FittedModel, name: &str) -> (f64, f64) {
    let p = f.parameter(name).unwrap();
    (p.value, p.std.unwrap_or(f64::NAN))
}

/// `|b / (j w + a)|` of a first-order rate model.
fn magnitude(b: f64, a: f64, w: f64) -> f64 {
    b / a.hypot(w)
}

#[test]
fn acro_roll_rate_fit_without_the_reference_is_flagged_unstable_and_its_gain_far_below_the_frequency_estimate()
 {
    let log = log171();
    let est = window(&log, ROLL_MIX, "IMU/GyrX", 217.0, 238.3);
    assert_eq!(est.len(), 1066);
    let fitted = LseEstimator
        .fit(
            &est,
            &RawParams::new().with("model", "rate"),
            &FitContext::default(),
        )
        .unwrap();
    let (a, sa) = value(&fitted, "a");
    let (b, sb) = value(&fitted, "b");
    let (c, sc) = value(&fitted, "c");
    let (tau, st) = value(&fitted, "tau");
    eprintln!(
        "log171 ACRO roll, lambda = 20: a = {a:.3} +- {sa:.3} 1/s, b = {b:.4} +- {sb:.4} rad/s^2 \
         per PWM, c = {c:.3} +- {sc:.3}, tau = {tau:.4} +- {st:.4} s"
    );
    for w in [6.0, 10.0, 25.0] {
        eprintln!(
            "  |P(j{w})|: template {:.5}, frequency-domain {:.5} rad/s per PWM",
            magnitude(b, a, w),
            magnitude(FREQ_GAIN, FREQ_POLE, w)
        );
    }
    eprintln!(
        "  delay search costs {:?}",
        fitted.diagnostics.extra["delay_search"]["cost"]
    );
    // What the equation-error fit finds on this closed-loop stretch (observed: a = -0.78 +-
    // 0.20, b = 0.039 +- 0.003, c = -0.19, tau = 0.033 +- 0.022 s): an unstable pole, and a
    // gain nine times below the frequency-domain 0.36 (|P| 0.0039 against 0.036 at 10 rad/s).
    // The delay, 1.6 samples, is within its standard error of 0.044 s, but its cost curve is
    // shallow (6.09 .. 5.99 .. 6.30). None of this is a plant model: the rate controller turns
    // gyro noise and disturbances into commands, so the command is correlated with the equation
    // error (the lambda = 5..80 fits all give a < 0 and b = 0.011..0.066). With the rate
    // target as instrument the bias goes (the next test).
    assert!(a < 0.0, "a = {a}");
    assert!(b > 0.0 && b < FREQ_GAIN / 4.0, "b = {b}");
    assert!((0.0..0.1).contains(&tau), "tau = {tau}");
    assert!((tau - FREQ_DELAY).abs() < 2.0 * st, "tau = {tau} +- {st}");
    // ... and the fit says so.
    let unstable: Vec<_> = fitted
        .diagnostics
        .findings
        .iter()
        .filter(|r| r.code == "unstable_model")
        .collect();
    assert_eq!(unstable.len(), 1, "{:?}", fitted.diagnostics.findings);
    assert!(
        unstable[0].message.contains("closed-loop"),
        "{}",
        unstable[0].message
    );
    assert!(fitted.diagnostics.unstable);
    // Core does not simulate a model that diverges over the window, and the verdict is poor
    // at best.
    let report = FitReport::assemble(fitted, &est, None).unwrap();
    let m = &report.metrics.estimation;
    let quality = report.quality.as_ref().unwrap();
    eprintln!(
        "  simulation: {:?}; verdict {} ({:?})",
        m.simulation,
        quality.verdict,
        quality.reasons.iter().map(|r| &r.code).collect::<Vec<_>>()
    );
    assert!(m.fit_percent_sim.is_none(), "{m:?}");
    assert!(quality.verdict >= Verdict::Poor, "{quality:?}");
    assert!(
        quality
            .reasons
            .iter()
            .any(|r| r.code == "unstable_model" && r.message.starts_with("a = ")),
        "{quality:?}"
    );
}

#[test]
fn demo_altitude_window_is_flagged_unstable_with_insignificant_ku_and_g_not_gravity() {
    // The demo's altitude job: summed PWM to BARO/Alt over 80-215 s (LOITER, altitude held
    // by the controller).
    let log = log171();
    let est = window(&log, THRUST_SUM, "BARO/Alt", 80.0, 215.0);
    let fitted = LseEstimator
        .fit(&est, &RawParams::new(), &FitContext::default())
        .unwrap();
    let (k, sk) = value(&fitted, "K");
    let (ku, sku) = value(&fitted, "Ku");
    let (g, sg) = value(&fitted, "g");
    eprintln!(
        "log171 80-215 s: K = {k:.4} +- {sk:.4}, Ku = {ku:.2e} +- {sku:.2e}, g = {g:.3} +- {sg:.3}"
    );
    for r in &fitted.diagnostics.findings {
        eprintln!("  finding {}: {}", r.code, r.message);
    }
    for w in &fitted.diagnostics.warnings {
        eprintln!("  warning: {w}");
    }
    // Observed K = -0.120 +- 0.110, Ku = 3.2e-4 +- 4.3e-4, g = 1.89 +- 2.55: negative drag,
    // a thrust effectiveness indistinguishable from zero (METHODS.md 1 puts the accelerometer's
    // at 0.0016-0.0036 per PWM-sum unit on this log) and an intercept that is not gravity.
    assert!(k < 0.0, "K = {k}");
    let codes: Vec<&str> = fitted
        .diagnostics
        .findings
        .iter()
        .map(|r| r.code.as_str())
        .collect();
    assert!(codes.contains(&"unstable_model"), "{codes:?}");
    let msg = &fitted.diagnostics.findings[0].message;
    assert!(msg.contains(&format!("{:.3} s", 1.0 / k.abs())), "{msg}");
    // The standard error is reported as computed, larger than the value.
    assert!(sku.is_finite() && sku > ku.abs(), "Ku = {ku} +- {sku}");
    assert!(
        fitted
            .diagnostics
            .warnings
            .iter()
            .any(|w| w.contains("is not gravity") && w.contains("accelerometer")),
        "{:?}",
        fitted.diagnostics.warnings
    );
}

#[test]
fn acro_roll_rate_with_the_rate_target_as_instrument_agrees_with_the_frequency_estimate() {
    // RATE/RDes (the ACRO rate target, 10 Hz, held onto the 50 Hz grid) drives the loop and
    // not the turbulence: two-stage least squares with it as instrument.
    let log = log171();
    let est = window_with(&log, ROLL_MIX, "IMU/GyrX", 217.0, 238.3, Some("RATE/RDes"));
    let fitted = LseEstimator
        .fit(
            &est,
            &RawParams::new().with("model", "rate"),
            &FitContext::default(),
        )
        .unwrap();
    let (a, sa) = value(&fitted, "a");
    let (b, sb) = value(&fitted, "b");
    let (tau, st) = value(&fitted, "tau");
    eprintln!(
        "log171 ACRO roll with RATE/RDes, lambda = 20: a = {a:.3} +- {sa:.3}, b = {b:.4} +- \
         {sb:.4}, tau = {tau:.4} +- {st:.4} s"
    );
    for w in [6.0, 10.0, 25.0] {
        eprintln!(
            "  |P(j{w})|: template {:.5}, frequency-domain {:.5} rad/s per PWM",
            magnitude(b, a, w),
            magnitude(FREQ_GAIN, FREQ_POLE, w)
        );
    }
    assert_eq!(
        fitted.diagnostics.extra["delay_search"]["method"],
        "two_stage_least_squares"
    );
    // Observed a = 0.07 +- 1.00, b = 0.400 +- 0.049, tau = 0.040 +- 0.014 s: the gain 11 %
    // above the frequency-domain 0.36 (within one standard error), the delay 0.2 samples
    // below 0.044 s, and a pole that 21 s of 6-25 rad/s stick inputs do not determine (0.7 is
    // within its standard error; so is 0). Plausible as a plant, unlike the fit without the
    // reference above (lambda = 10..40 give b = 0.38..0.46, tau = 0.036..0.055 s).
    assert!((b - FREQ_GAIN).abs() < 0.2 * FREQ_GAIN, "b = {b}");
    assert!((tau - FREQ_DELAY).abs() < 0.02, "tau = {tau}");
    assert!((a - FREQ_POLE).abs() < sa, "a = {a} +- {sa}");
    assert!(sa > a.abs(), "a = {a} +- {sa}: the pole is not determined");
    assert!(
        fitted.diagnostics.findings.is_empty(),
        "{:?}",
        fitted.diagnostics.findings
    );
    // Core's verdict judges the free-run simulation from the command, in which this near
    // integrator (time constant 1/a of 15 s) drifts away over 21 s with the loop opened: no
    // skill, whatever the plant's frequency response. That is core's call; the template has
    // nothing to add to it.
    let report = FitReport::assemble(fitted, &est, None).unwrap();
    let q = report.quality.as_ref().unwrap();
    eprintln!(
        "  simulation fit {:?} %, verdict {} ({:?})",
        report.metrics.estimation.fit_percent_sim,
        q.verdict,
        q.reasons.iter().map(|r| &r.code).collect::<Vec<_>>()
    );
}
