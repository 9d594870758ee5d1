//! The pipeline's honesty about what it fitted: verdicts against the baselines, the
//! flight-segment checks and `--trim-unsafe`, the validation window rule, and closed-loop
//! signatures, on simulated logs with known truth and on the bundled real flight.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use sysid_core::quality::{Verdict, code};
use sysid_core::signal::{ClosedLoop, Rng};
use sysid_core::{
    Channel, DatasetSpec, DecodeOptions, FitContext, FitReport, FlightLog, Metadata, RawParams,
    Window,
};
use sysid_plugins::{FitRequest, decode_file, fit};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures")
        .join(rel)
}

fn log_of(ts: f64, channels: Vec<(&str, Vec<f64>)>) -> FlightLog {
    let n = channels[0].1.len();
    let t: sysid_core::Times = (0..n).map(|k| k as f64 * ts).collect();
    FlightLog {
        format: "test".into(),
        metadata: Metadata::default(),
        channels: channels
            .into_iter()
            .map(|(name, values)| Channel {
                name: name.into(),
                unit: None,
                time: t.clone(),
                values,
            })
            .collect(),
        warnings: Vec::new(),
    }
}

fn request(method: &str, input: &str, output: &str, params: &[(&str, &str)]) -> FitRequest {
    let mut raw = RawParams::new();
    for (k, v) in params {
        raw = raw.with(k, v);
    }
    FitRequest {
        method: method.into(),
        params: raw,
        spec: DatasetSpec::new(vec![input.into()], output.into()),
        validation: None,
        mode: None,
        trim_unsafe: false,
    }
}

fn codes(r: &FitReport) -> Vec<&str> {
    r.quality
        .as_ref()
        .unwrap()
        .reasons
        .iter()
        .map(|x| x.code.as_str())
        .collect()
}

fn verdict(r: &FitReport) -> Verdict {
    r.quality.as_ref().unwrap().verdict
}

#[test]
fn an_output_unrelated_to_the_input_is_useless_for_want_of_input_information() {
    let mut rng = Rng::new(3);
    let n = 3000;
    let u = rng.prbs(n, 1.0, 4);
    // y is an AR(2) process driven by its own noise: nothing of u in it.
    let e = rng.white(n, 0.1);
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + e[k];
    }
    let log = log_of(0.01, vec![("u", u), ("y", y)]);
    let mut req = request("arx", "u", "y", &[("na", "2"), ("nb", "2"), ("nk", "1")]);
    req.validation = Some((Some(20.0), None));
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    let v = r.metrics.validation.as_ref().unwrap();
    // The one-step prediction is good (the AR part), but no better than the baseline.
    assert!(v.fit_percent > 40.0, "{}", v.fit_percent);
    assert!(v.skill.unwrap().abs() < 1.0, "{:?}", v.skill);
    assert!(v.skill_sim.unwrap() < 5.0, "{:?}", v.skill_sim);
    assert_eq!(verdict(&r), Verdict::Useless, "{:?}", r.quality);
    assert!(
        codes(&r).contains(&code::NO_INPUT_INFORMATION),
        "{:?}",
        codes(&r)
    );
}

#[test]
fn a_well_excited_open_loop_plant_is_good_and_beats_its_baselines() {
    let mut rng = Rng::new(4);
    let n = 4000;
    let u = rng.prbs(n, 1.0, 5);
    let e = rng.white(n, 0.05);
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 1.2 * y[k - 1] - 0.4 * y[k - 2] + 0.3 * u[k - 1] + e[k];
    }
    let log = log_of(0.02, vec![("u", u), ("y", y)]);
    let mut req = request("arx", "u", "y", &[("na", "2"), ("nb", "1"), ("nk", "1")]);
    req.validation = Some((Some(50.0), None));
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    let v = r.metrics.validation.as_ref().unwrap();
    assert!(v.fit_percent_sim.unwrap() > 80.0, "{v:?}");
    assert!(v.skill_sim.unwrap() > 50.0, "{v:?}");
    assert_eq!(verdict(&r), Verdict::Good, "{:?}", r.quality);
}

#[test]
fn validation_after_a_start_without_an_end_ends_the_estimation_window_there() {
    // Ljung's dryer, 1000 samples at 0.08 s: validation from 40 s holds the second half.
    let opts = DecodeOptions {
        columns: Some(vec!["u".into(), "y".into()]),
        sample_time: Some(0.08),
        ..DecodeOptions::default()
    };
    let log = decode_file(&fixture("datasets/daisy/dryer.dat"), None, &opts).unwrap();
    let mut req = request("arx", "u", "y", &[("na", "2"), ("nb", "2"), ("nk", "1")]);
    req.validation = Some((Some(40.0), None));
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    let v = r.data.validation.as_ref().unwrap();
    assert_eq!(r.data.samples, 500, "{:?}", r.data);
    assert_eq!(v.samples, 500, "{v:?}");
    assert!(r.data.end < v.start, "{:?}", r.data);
    assert!(!codes(&r).contains(&code::VALIDATION_OVERLAPS_ESTIMATION));
    // Windows that do overlap are flagged and cannot be better than usable.
    req.spec.window = Window {
        start: None,
        end: Some(60.0),
    };
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    assert!(
        codes(&r).contains(&code::VALIDATION_OVERLAPS_ESTIMATION),
        "{:?}",
        codes(&r)
    );
    assert!(verdict(&r) >= Verdict::Usable);
}

/// 50 Hz: hover with roll-rate excitation until `flip` s, a flip through 170 degrees, then
/// the vehicle inverted on the ground with the roll command stuck.
fn crash_log(flip: f64, end: f64) -> FlightLog {
    let ts = 0.02;
    let n = (end / ts) as usize;
    let mut rng = Rng::new(11);
    let cmd = rng.prbs(n, 0.2, 10);
    let e = rng.white(n, 0.02);
    let (mut roll, mut accz, mut gyro, mut u) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], cmd);
    let mut p = 0.0;
    for k in 0..n {
        let t = k as f64 * ts;
        if t < flip {
            p = 0.9 * p + 0.5 * if k > 0 { u[k - 1] } else { 0.0 };
            gyro[k] = p + e[k];
            roll[k] = 3.0 * p.signum();
            accz[k] = -9.8 + e[k];
        } else if t < flip + 1.0 {
            gyro[k] = -12.0 + e[k];
            roll[k] = -170.0 * (t - flip);
            accz[k] = if t < flip + 0.5 { -30.0 } else { 9.8 };
        } else {
            u[k] = 0.35;
            gyro[k] = e[k] * 0.01;
            roll[k] = -175.0;
            accz[k] = 9.8;
        }
    }
    log_of(
        ts,
        vec![
            ("ROLL_CMD", u),
            ("IMU/GyrX", gyro),
            ("ATT/Roll", roll),
            ("ATT/Pitch", vec![0.0; n]),
            ("IMU/AccX", vec![0.0; n]),
            ("IMU/AccY", vec![0.0; n]),
            ("IMU/AccZ", accz),
        ],
    )
}

#[test]
fn a_window_ending_in_a_flip_and_an_inverted_vehicle_is_flagged_with_its_times() {
    let log = crash_log(40.0, 60.0);
    let req = request(
        "arx",
        "ROLL_CMD",
        "IMU/GyrX",
        &[("na", "1"), ("nb", "1"), ("nk", "1")],
    );
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    let q = r.quality.as_ref().unwrap();
    let att = q
        .reasons
        .iter()
        .find(|x| x.code == code::WINDOW_EXTREME_ATTITUDE)
        .unwrap_or_else(|| panic!("{q:?}"));
    let start = att.start.unwrap();
    assert!((39.9..=40.1).contains(&start), "{att:?}");
    assert!(att.end.unwrap() >= 59.9, "{att:?}");
    assert!(q.verdict >= Verdict::Poor, "{q:?}");
    // Trimmed, the fit keeps to the flight before the flip and nothing is flagged.
    let mut req = req;
    req.trim_unsafe = true;
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    assert!(r.data.end < 40.0 - 0.4, "{:?}", r.data);
    assert!(r.data.start < 0.1, "{:?}", r.data);
    let c = codes(&r);
    assert!(!c.iter().any(|c| c.starts_with("window_")), "{c:?}");
    assert!(
        r.diagnostics
            .warnings
            .iter()
            .any(|w| w.contains("--trim-unsafe")),
        "{:?}",
        r.diagnostics.warnings
    );
}

const ROLL_MIX: &str = "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4";

fn log171() -> FlightLog {
    decode_file(
        &fixture("logs/ardupilot/log171.bin"),
        None,
        &DecodeOptions::default(),
    )
    .unwrap()
}

#[test]
fn the_real_crash_at_the_end_of_log171_is_flagged_and_trimmed_away() {
    let log = log171();
    let mut req = request(
        "arx",
        ROLL_MIX,
        "IMU/GyrX",
        &[("na", "2"), ("nb", "3"), ("nk", "1")],
    );
    req.spec.window = Window {
        start: Some(177.0),
        end: Some(254.0),
    };
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    let q = r.quality.as_ref().unwrap();
    let att = q
        .reasons
        .iter()
        .find(|x| x.code == code::WINDOW_EXTREME_ATTITUDE)
        .unwrap_or_else(|| panic!("{q:?}"));
    // The flip: attitude beyond 90 degrees and the impact from about 238.9 s, inverted on the
    // ground to the end of the window.
    assert!((238.4..239.1).contains(&att.start.unwrap()), "{att:?}");
    assert!(att.end.unwrap() > 253.9, "{att:?}");
    // The crash's 20 rad/s are an outlier against hover and the pilot's manoeuvres.
    assert!(
        codes(&r).contains(&code::WINDOW_OUTPUT_OUTLIERS),
        "{:?}",
        codes(&r)
    );
    // This is the demo's old roll model: its input adds nothing, whatever its 74 % one-step fit.
    assert!(r.metrics.estimation.fit_percent > 70.0);
    assert_eq!(q.verdict, Verdict::Useless, "{q:?}");
    assert!(codes(&r).contains(&code::NO_INPUT_INFORMATION));
    // Trimmed: the clean stretch ends before the flip, about 238.3 s.
    req.trim_unsafe = true;
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    assert!((237.8..238.5).contains(&r.data.end), "{:?}", r.data);
    assert_eq!(r.data.start, 177.0);
    assert!(
        !codes(&r).iter().any(|c| c.starts_with("window_")),
        "{:?}",
        codes(&r)
    );
    // The ACRO stretch alone has no segment warning either: manoeuvres are not outliers.
    req.trim_unsafe = false;
    req.spec.window = Window {
        start: Some(217.0),
        end: Some(238.3),
    };
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    assert!(
        !codes(&r).iter().any(|c| c.starts_with("window_")),
        "{:?}",
        codes(&r)
    );
}

#[test]
fn the_px4_sample_log_never_leaves_the_ground_and_its_roll_model_is_useless() {
    let log = decode_file(
        &fixture("logs/px4/sample_log_small.ulg"),
        None,
        &DecodeOptions::default(),
    )
    .unwrap();
    let mut req = request(
        "arx",
        "actuator_controls_0/control[0]",
        "vehicle_angular_velocity/xyz[0]",
        &[("na", "2"), ("nb", "3"), ("nk", "1")],
    );
    req.spec.window = Window {
        start: Some(20.6),
        end: None,
    };
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    let q = r.quality.as_ref().unwrap();
    assert!(codes(&r).contains(&code::WINDOW_NOT_AIRBORNE), "{q:?}");
    assert_eq!(q.verdict, Verdict::Useless, "{q:?}");
    // Nothing of it is flight: trimming refuses with the reason.
    req.trim_unsafe = true;
    let e = fit(&log, &req, &FitContext::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("window_not_airborne"), "{e}");
}

#[test]
fn a_closed_loop_fit_without_its_reference_is_flagged_as_feedback() {
    // Strong turbulence and little reference excitation: u mostly answers the noise, and an
    // ARX fit of u -> y comes out biased towards the inverse of the controller.
    let mut cl = ClosedLoop::rate_loop(5);
    cl.turbulence = 2.0;
    cl.doublet = 0.0;
    cl.multisine = 0.02;
    let run = cl.run();
    let log = log_of(
        cl.ts,
        vec![("r", run.reference), ("u", run.input), ("y", run.output)],
    );
    let nk = (cl.delay_samples() + 1).to_string();
    let req = request(
        "arx",
        "u",
        "y",
        &[("na", "1"), ("nb", "2"), ("nk", nk.as_str())],
    );
    let r = fit(&log, &req, &FitContext::default()).unwrap();
    assert!(
        codes(&r).contains(&code::CLOSED_LOOP_SUSPECTED),
        "{:?} {:?}",
        r.model,
        r.quality
    );
    assert!(verdict(&r) >= Verdict::Poor);
}

/// The rate loop of the polynomial crate's closed-loop tests (firm pilot doublets and
/// multisine), 120 s.
fn rate_loop_log(seed: u64) -> (FlightLog, usize) {
    let mut cl = ClosedLoop::rate_loop(seed);
    cl.n = (120.0 / cl.ts) as usize;
    cl.doublet = 3.0;
    cl.multisine = 0.5;
    let run = cl.run();
    let log = log_of(
        cl.ts,
        vec![("r", run.reference), ("u", run.input), ("y", run.output)],
    );
    (log, cl.delay_samples() + 1)
}

#[test]
fn time_domain_fits_of_a_closed_loop_without_the_reference_are_flagged_and_with_it_are_not() {
    let (log, nk) = rate_loop_log(3);
    let nk = nk.to_string();
    for (method, params) in [
        ("oe", vec![("nb", "1"), ("nf", "1"), ("nk", nk.as_str())]),
        ("arx", vec![("na", "1"), ("nb", "1"), ("nk", nk.as_str())]),
    ] {
        let mut req = request(method, "u", "y", &params);
        let r = fit(&log, &req, &FitContext::default()).unwrap();
        assert!(
            codes(&r).contains(&code::CLOSED_LOOP_SUSPECTED),
            "{method}: {:?}",
            r.quality
        );
        req.spec.reference = Some("r".into());
        let r = fit(&log, &req, &FitContext::default()).unwrap();
        assert!(
            !codes(&r).contains(&code::CLOSED_LOOP_SUSPECTED),
            "{method} with the reference: {:?}",
            r.quality
        );
    }
}

#[test]
fn an_open_loop_fit_is_not_taken_for_feedback() {
    // The plant of the rate loop driven directly by a coloured multisine-and-doublet input,
    // with the same turbulence: no controller, so no feedback however coloured the input.
    let (log, nk) = rate_loop_log(3);
    let u = log.channel("r").unwrap().values.clone();
    let cl = ClosedLoop::rate_loop(3);
    let f = (-cl.pole * cl.ts).exp();
    let b = cl.gain * (1.0 - f) / cl.pole;
    let mut rng = Rng::new(11);
    let mut y = vec![0.0; u.len()];
    let mut dist = 0.0;
    for k in 1..u.len() {
        let ud = if k >= nk { u[k - nk] } else { 0.0 };
        y[k] = f * y[k - 1] + b * (0.1 * ud + dist);
        dist = 0.98 * dist + 0.05 * rng.normal();
    }
    let log = log_of(cl.ts, vec![("u", u), ("y", y)]);
    let nk = nk.to_string();
    for (method, params) in [
        ("oe", vec![("nb", "1"), ("nf", "1"), ("nk", nk.as_str())]),
        ("arx", vec![("na", "1"), ("nb", "1"), ("nk", nk.as_str())]),
    ] {
        let r = fit(
            &log,
            &request(method, "u", "y", &params),
            &FitContext::default(),
        )
        .unwrap();
        assert!(
            !codes(&r).contains(&code::CLOSED_LOOP_SUSPECTED),
            "{method}: {:?}",
            r.quality
        );
    }
}

#[test]
fn the_report_carries_the_units_the_log_states() {
    // A CSV header states units as `name [unit]`.
    let (u, y) = {
        let mut rng = Rng::new(4);
        let u = rng.prbs(600, 1.0, 3);
        let mut y = vec![0.0; 600];
        for k in 1..600 {
            y[k] = 0.9 * y[k - 1] + 0.5 * u[k - 1] + 0.01 * rng.normal();
        }
        (u, y)
    };
    let mut text = String::from("t [s],heater [V],temp [degC],fan [V]\n");
    for k in 0..600 {
        text.push_str(&format!("{},{},{},{}\n", k as f64 * 0.1, u[k], y[k], u[k]));
    }
    let log =
        sysid_plugins::decode_bytes(text.as_bytes(), Some("csv"), &Default::default()).unwrap();
    let r = fit(
        &log,
        &request("arx", "heater", "temp", &[]),
        &FitContext::default(),
    )
    .unwrap();
    let units = r.data.units.as_ref().unwrap();
    assert_eq!(units.output.as_deref(), Some("degC"));
    assert_eq!(units.inputs, [Some("V".to_string())]);
    // A combination of channels with one unit keeps it; mixed units have none.
    let r = fit(
        &log,
        &request("arx", "0.5*heater + 0.5*fan", "temp", &[]),
        &FitContext::default(),
    )
    .unwrap();
    assert_eq!(
        r.data.units.as_ref().unwrap().inputs,
        [Some("V".to_string())]
    );
    let r = fit(
        &log,
        &request("arx", "heater + temp", "temp", &[]),
        &FitContext::default(),
    )
    .unwrap();
    assert_eq!(r.data.units.as_ref().unwrap().inputs, [None]);
}
