//! End-to-end tests of the `sysid` binary: real processes, real files, JSON read back.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn sysid(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sysid"))
        .args(args)
        .output()
        .expect("the sysid binary runs")
}

fn dryer() -> String {
    concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/datasets/daisy/dryer.dat"
    )
    .to_string()
}

fn ok_json(args: &[&str]) -> Value {
    let out = sysid(args);
    assert!(
        out.status.success(),
        "sysid {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

/// Runs a command that must fail and returns its one-line error.
fn err_line(args: &[&str]) -> String {
    let out = sysid(args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "sysid {args:?} succeeded");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    assert!(
        out.stdout.is_empty(),
        "stdout on failure: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one error line, got: {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    lines[0].to_string()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn arx_on_the_dryer_matches_numpy_to_1e9_relative() {
    // Reference: dryer.dat written as t,u,y (t = 0.08 k) and
    //   oracle.py dryer.csv --method arx --na 2 --nb 2 --nk 1 --ts 0.08 --backends numpy_ls
    // (numpy 2.3.5 lstsq on rows k = 2..999).
    const A: [f64; 2] = [-1.6889547224140753, 0.7384833964537961];
    const B: [f64; 2] = [0.0038009203341851476, 0.044176239522055176];
    const STD_A: [f64; 2] = [0.01583840251558701, 0.015378952507521903];
    const LOSS_V: f64 = 0.009043730221306077;
    let d = dryer();
    let r = ok_json(&[
        "fit",
        &d,
        "--columns",
        "u,y",
        "--ts",
        "0.08",
        "--method",
        "arx",
        "--input",
        "u",
        "--output",
        "y",
        "--param",
        "na=2",
        "--param",
        "nb=2",
        "--param",
        "nk=1",
        "--json",
    ]);
    let a = r["model"]["a"].as_array().unwrap();
    let b = r["model"]["b"][0].as_array().unwrap();
    assert_eq!(a[0].as_f64().unwrap(), 1.0);
    for i in 0..2 {
        assert!(
            rel(a[i + 1].as_f64().unwrap(), A[i]) < 1e-9,
            "a{}: {}",
            i + 1,
            a[i + 1]
        );
        // b is padded with the delay's leading zero: b = [0, b1, b2].
        assert!(rel(b[i + 1].as_f64().unwrap(), B[i]) < 1e-9, "b: {b:?}");
    }
    assert_eq!(b[0].as_f64().unwrap(), 0.0);
    assert_eq!(r["model"]["kind"], "polynomial");
    assert_eq!(r["model"]["nk"][0], 1);
    let params = r["parameters"].as_array().unwrap();
    let a1 = params.iter().find(|p| p["name"] == "a1").unwrap();
    assert!(rel(a1["std"].as_f64().unwrap(), STD_A[0]) < 1e-6, "{a1}");
    assert!(params.iter().any(|p| p["name"] == "b2"), "{params:?}");
    let est = &r["metrics"]["estimation"];
    assert!(rel(est["mse"].as_f64().unwrap(), LOSS_V) < 1e-9, "{est}");
    assert_eq!(est["samples"], 998);
    assert!(est["fit_percent"].as_f64().unwrap() > 80.0, "{est}");
    assert!(r["metrics"]["validation"].is_null());
    assert_eq!(r["estimator"], "arx");
    assert_eq!(r["estimator_version"], 1);
    assert_eq!(r["data"]["samples"], 1000);
    assert_eq!(r["data"]["sample_time"], 0.08);
    assert_eq!(r["data"]["inputs"][0], "u");
    assert_eq!(r["data"]["output"], "y");
    assert_eq!(r["residuals"]["max_lag"], 25);
    assert!(r["residuals"]["autocorr_ok"].is_boolean());
    let poles = r["diagnostics"]["poles"].as_array().unwrap();
    assert_eq!(poles.len(), 2);
    assert!(poles[0]["re"].as_f64().unwrap() > 0.84 && poles[0]["re"].as_f64().unwrap() < 0.85);
}

#[test]
fn validation_window_gets_its_own_metrics() {
    let d = dryer();
    let r = ok_json(&[
        "fit",
        &d,
        "--columns",
        "u,y",
        "--ts",
        "0.08",
        "--method",
        "arx",
        "--input",
        "u",
        "--output",
        "y",
        "--start",
        "0",
        "--end",
        "40",
        "--validate-start",
        "40",
        "--validate-end",
        "79.92",
        "--json",
    ]);
    let est = &r["metrics"]["estimation"];
    let val = &r["metrics"]["validation"];
    assert_eq!(r["data"]["samples"], 501);
    assert_eq!(val["samples"].as_u64().unwrap() + 2, 500);
    assert!(val["fit_percent"].as_f64().unwrap() > 50.0, "{val}");
    assert!(val["fit_percent_sim"].as_f64().unwrap() < val["fit_percent"].as_f64().unwrap());
    assert_ne!(est["sse"], val["sse"]);
}

#[test]
fn a_csv_with_a_header_and_time_column_fits_and_prints_a_table() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = sysid_core::signal::Rng::new(5);
    let u = rng.prbs(600, 1.0, 2);
    let e = rng.white(600, 0.01);
    let mut y = vec![0.0; 600];
    let mut text = String::from("time,u,y\n");
    for k in 0..600 {
        if k >= 2 {
            y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1] + e[k];
        }
        text.push_str(&format!("{},{},{}\n", k as f64 * 0.01, u[k], y[k]));
    }
    let f = write(dir.path(), "sim.csv", &text);
    let out = sysid(&[
        "fit",
        f.to_str().unwrap(),
        "--method",
        "arx",
        "--input",
        "u",
        "--output",
        "y",
        "--param",
        "nb=1",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("parameter")
            && stdout.contains("a1")
            && stdout.contains("residual whiteness"),
        "{stdout}"
    );
    let r = ok_json(&[
        "fit",
        f.to_str().unwrap(),
        "--method",
        "arx",
        "--input",
        "u",
        "--output",
        "y",
        "--param",
        "nb=1",
        "--json",
    ]);
    let a = r["model"]["a"].as_array().unwrap();
    assert!(
        (a[1].as_f64().unwrap() + 1.5).abs() < 0.01 && (a[2].as_f64().unwrap() - 0.7).abs() < 0.01,
        "{a:?}"
    );
    assert!((r["data"]["sample_time"].as_f64().unwrap() - 0.01).abs() < 1e-12);
}

#[test]
fn channels_json_lists_columns_with_counts_and_rates() {
    let d = dryer();
    let r = ok_json(&["channels", &d, "--columns", "u,y", "--ts", "0.08", "--json"]);
    assert_eq!(r["format"], "csv");
    let ch = r["channels"].as_array().unwrap();
    assert_eq!(ch.len(), 2);
    assert_eq!(ch[0]["name"], "u");
    assert_eq!(ch[0]["samples"], 1000);
    assert!((ch[0]["rate_hz"].as_f64().unwrap() - 12.5).abs() < 1e-9);
    assert_eq!(ch[1]["end"].as_f64().unwrap(), 999.0 * 0.08);
    assert!(r["metadata"].is_object() && r["warnings"].is_array());
}

#[test]
fn estimators_lists_every_registered_method() {
    let r = ok_json(&["estimators", "--json"]);
    let ids: Vec<&str> = r
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    for id in ["arx", "armax", "oe", "lse", "cia", "freq"] {
        assert!(ids.contains(&id), "{ids:?}");
    }
}

#[test]
fn bad_files_give_one_clear_sentence() {
    let dir = tempfile::tempdir().unwrap();
    let p = |f: &PathBuf| f.to_str().unwrap().to_string();
    let fit = |file: &str, extra: &[&str]| {
        let mut a = vec![
            "fit", file, "--method", "arx", "--input", "u", "--output", "y",
        ];
        a.extend_from_slice(extra);
        err_line(&a)
    };
    let empty = p(&write(dir.path(), "empty.csv", ""));
    assert!(fit(&empty, &[]).contains("empty"), "{}", fit(&empty, &[]));
    let header = p(&write(dir.path(), "header.csv", "t,u,y\n"));
    let e = fit(&header, &[]);
    assert!(e.contains("no data"), "{e}");
    let text = p(&write(dir.path(), "text.csv", "t,u,y\n0,1,2\n0.1,abc,3\n"));
    let e = fit(&text, &[]);
    assert!(e.contains("abc") && e.contains('3'), "{e}");
    let mut nan = String::from("t,u,y\n");
    for k in 0..50 {
        let y = if k == 20 {
            "NaN".to_string()
        } else {
            format!("{}", k % 3)
        };
        nan.push_str(&format!("{},{},{y}\n", k as f64 * 0.1, k % 2));
    }
    let nanf = p(&write(dir.path(), "nan.csv", &nan));
    let e = fit(&nanf, &[]);
    assert!(
        e.contains("non-finite") && e.contains("`y`") && e.contains("2.0"),
        "{e}"
    );
    let inf = nan.replace("NaN", "inf");
    let inff = p(&write(dir.path(), "inf.csv", &inf));
    assert!(fit(&inff, &[]).contains("non-finite"));
    let missing = dir.path().join("nope.csv");
    assert!(fit(&p(&missing), &[]).contains("cannot open"));
    assert!(fit(dir.path().to_str().unwrap(), &[]).contains("directory"));
}

fn good_csv(dir: &Path) -> String {
    let mut rng = sysid_core::signal::Rng::new(9);
    let u = rng.prbs(400, 1.0, 1);
    let mut y = vec![0.0; 400];
    let mut text = String::from("t,u,y,c\n");
    for k in 0..400 {
        if k >= 1 {
            y[k] = 0.8 * y[k - 1] + u[k - 1] + 0.01 * rng.normal();
        }
        text.push_str(&format!("{},{},{},1.0\n", k as f64 * 0.05, u[k], y[k]));
    }
    write(dir, "good.csv", &text).to_str().unwrap().to_string()
}

#[test]
fn bad_requests_give_one_clear_sentence_naming_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let f = good_csv(dir.path());
    let fit = |extra: &[&str]| {
        let mut a = vec!["fit", f.as_str(), "--method", "arx"];
        a.extend_from_slice(extra);
        err_line(&a)
    };
    let e = fit(&["--input", "w", "--output", "y"]);
    assert!(e.contains("unknown channel `w`"), "{e}");
    let e = fit(&[
        "--input", "u", "--output", "y", "--start", "10", "--end", "50",
    ]);
    assert!(e.contains("outside the data"), "{e}");
    let e = fit(&[
        "--input", "u", "--output", "y", "--start", "0", "--end", "0.2", "--param", "na=5",
    ]);
    assert!(e.contains("samples"), "{e}");
    let e = fit(&["--input", "c", "--output", "y"]);
    assert!(e.contains("does not excite"), "{e}");
    let e = fit(&["--input", "u", "--output", "y", "--param", "na=-1"]);
    assert!(e.contains("na"), "{e}");
    let e = fit(&["--input", "u", "--output", "y", "--param", "na=100000"]);
    assert!(e.contains("na"), "{e}");
    let e = fit(&["--input", "u", "--output", "y", "--param", "nx=2"]);
    assert!(e.contains("unknown parameter `nx`"), "{e}");
    let e = fit(&["--input", "u", "--output", "y", "--param", "na"]);
    assert!(e.contains("KEY=VALUE"), "{e}");
    let e = err_line(&[
        "fit",
        f.as_str(),
        "--method",
        "nope",
        "--input",
        "u",
        "--output",
        "y",
    ]);
    assert!(
        e.contains("unknown estimator `nope`") && e.contains("arx"),
        "{e}"
    );
    let e = fit(&["--input", "u", "--output", "y", "--ts", "-1"]);
    assert!(e.contains("--ts"), "{e}");
}

fn shared(rel: &str) -> String {
    format!("{}/../tests/fixtures/{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn stable_with_positive_fit(r: &Value) {
    let poles = r["diagnostics"]["poles"].as_array().unwrap();
    assert!(!poles.is_empty());
    for p in poles {
        let m = p["re"].as_f64().unwrap().hypot(p["im"].as_f64().unwrap());
        assert!(m < 1.0, "unstable pole {p}");
    }
    assert_eq!(r["diagnostics"]["unstable"], false);
    let fit = r["metrics"]["estimation"]["fit_percent"].as_f64().unwrap();
    assert!(fit > 0.0, "fit {fit}");
}

#[test]
fn arx_on_the_roll_axis_of_a_real_arducopter_flight_is_stable_with_positive_fit() {
    let log = shared("logs/ardupilot/log171.bin");
    let r = ok_json(&[
        "fit",
        &log,
        "--method",
        "arx",
        "--input",
        "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4",
        "--output",
        "IMU/GyrX",
        "--start",
        "177",
        "--end",
        "254",
        "--param",
        "na=2",
        "--param",
        "nb=3",
        "--param",
        "nk=1",
        "--json",
    ]);
    stable_with_positive_fit(&r);
    assert_eq!(r["data"]["output"], "IMU/GyrX");
    // IMU at ~50 Hz: the grid is the output's median period.
    assert!((r["data"]["sample_time"].as_f64().unwrap() - 0.02).abs() < 1e-3);
    assert!(r["data"]["samples"].as_u64().unwrap() > 3800);
}

#[test]
fn arx_on_a_real_px4_log_is_stable_with_positive_fit() {
    let log = shared("logs/px4/sample_log_small.ulg");
    // The log has a 0.16 s logging dropout right after its first sample at 20.327 s: start
    // after it (the gap test below shows the refusal).
    let r = ok_json(&[
        "fit",
        &log,
        "--method",
        "arx",
        "--input",
        "actuator_controls_0/control[0]",
        "--output",
        "vehicle_angular_velocity/xyz[0]",
        "--start",
        "20.6",
        "--param",
        "na=2",
        "--param",
        "nb=3",
        "--param",
        "nk=1",
        "--json",
    ]);
    stable_with_positive_fit(&r);
    assert_eq!(r["data"]["inputs"][0], "actuator_controls_0[0]/control[0]");
}

#[test]
fn a_logging_gap_inside_the_window_is_refused_with_its_start_and_length() {
    let log = shared("logs/px4/sample_log_small.ulg");
    let e = err_line(&[
        "fit",
        &log,
        "--method",
        "arx",
        "--input",
        "actuator_controls_0/control[0]",
        "--output",
        "vehicle_angular_velocity/xyz[0]",
    ]);
    assert!(e.contains("gap of 0.16") && e.contains("20.327"), "{e}");
}

#[test]
fn channels_of_every_shared_log_decode() {
    for (file, format) in [
        ("logs/ardupilot/log171.bin", "dataflash"),
        ("logs/px4/sample_log_small.ulg", "ulog"),
        ("logs/px4/sample.ulg", "ulog"),
    ] {
        let r = ok_json(&["channels", &shared(file), "--json"]);
        assert_eq!(r["format"], format, "{file}");
        assert!(r["channels"].as_array().unwrap().len() > 10, "{file}");
    }
}

#[test]
fn freq_on_the_real_roll_axis_reports_coherence_and_an_honest_verdict() {
    // Issue 4 test (d). log171 is a closed-loop flight (LOITER, then ACRO), so the motor mix is
    // largely the controller's reaction to the measured rate: the measured response mixes the
    // plant with the inverse of the controller and no low-order model fits it well. What must
    // hold is honesty: a coherence report, a finite cost and the verdict its thresholds give.
    let log = shared("logs/ardupilot/log171.bin");
    let r = ok_json(&[
        "fit",
        &log,
        "--method",
        "freq",
        "--input",
        "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4",
        "--output",
        "IMU/GyrX",
        "--start",
        "177",
        "--end",
        "254",
        "--json",
    ]);
    let fr = &r["series"]["frequency_response"];
    let coh: Vec<f64> = fr["coherence"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(coh.len() >= 20);
    assert!(coh.iter().all(|c| (0.0..=1.0).contains(c)), "{coh:?}");
    for key in ["w", "mag_db", "phase_deg", "fit_mag_db", "fit_phase_deg"] {
        assert_eq!(fr[key].as_array().unwrap().len(), coh.len(), "{key}");
    }
    let est = &r["metrics"]["estimation"];
    let j = est["cost"].as_f64().unwrap();
    let mean_coh = est["coherence_mean"].as_f64().unwrap();
    assert!(j.is_finite() && j >= 0.0 && (0.0..=1.0).contains(&mean_coh));
    let verdict = est["cost_verdict"].as_str().unwrap();
    let expected = if j <= 50.0 {
        "excellent"
    } else if j <= 100.0 {
        "acceptable"
    } else {
        "poor"
    };
    assert_eq!(verdict, expected, "J = {j}");
    eprintln!("log171 roll: J = {j:.1} ({verdict}), mean coherence {mean_coh:.3}");
    assert_eq!(r["model"]["kind"], "transfer_function");
}

fn bundled(rel: &str) -> String {
    format!("{}/../tests/fixtures/{rel}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_freq_fit_that_used_to_panic_exits_cleanly_with_a_verdict() {
    // Issue 12: this command exited 101 ("Singular value was NaN" in the simulation).
    let log = bundled("logs/ardupilot/log171.bin");
    let mut args = vec![
        "fit",
        log.as_str(),
        "--method",
        "freq",
        "--input",
        "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4",
        "--output",
        "IMU/GyrX",
        "--start",
        "217",
        "--end",
        "238.3",
        "--param",
        "den=2",
        "--param",
        "num=0",
        "--param",
        "w_min=6",
        "--param",
        "w_max=40",
    ];
    // The table form prints the verdict.
    let out = sysid(&args);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("verdict: "), "{text}");
    args.push("--json");
    let r = ok_json(&args);
    let verdict = r["quality"]["verdict"].as_str().unwrap();
    assert!(
        ["good", "usable", "poor", "useless"].contains(&verdict),
        "{}",
        r["quality"]
    );
    for c in r["model"]["den"].as_array().unwrap() {
        assert!(c.as_f64().unwrap().is_finite(), "{}", r["model"]);
    }
}

/// Two runs of `y(k) = 1.5 y(k-1) - 0.7 y(k-2) + 0.5 u(k-1) + e(k)` (10 ms samples, 600 each)
/// logged in one CSV file with a 10 s gap between them, the second run at another operating
/// point (u + 1, y + 20).
fn two_runs_csv(dir: &Path) -> PathBuf {
    let mut text = String::from("time,u,y\n");
    for (run, t0, du, dy) in [(0u64, 0.0, 0.0, 0.0), (1, 16.0, 1.0, 20.0)] {
        let mut rng = sysid_core::signal::Rng::new(40 + run);
        let u = rng.prbs(600, 1.0, 2);
        let e = rng.white(600, 0.01);
        let mut y = vec![0.0; 600];
        for k in 0..600 {
            if k >= 2 {
                y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1] + e[k];
            }
            let t = t0 + k as f64 * 0.01;
            text.push_str(&format!("{t},{},{}\n", u[k] + du, y[k] + dy));
        }
    }
    write(dir, "two_runs.csv", &text)
}

#[test]
fn a_gap_between_two_runs_is_refused_unless_split_gaps_fits_them_as_segments() {
    let dir = tempfile::tempdir().unwrap();
    let f = two_runs_csv(dir.path());
    let f = f.to_str().unwrap();
    let base = [
        "fit", f, "--method", "arx", "--input", "u", "--output", "y", "--param", "nb=1",
    ];
    let e = err_line(&base);
    assert!(
        e.contains("gap of 10.0100 s starting at t = 5.9900 s") && e.contains("--split-gaps"),
        "{e}"
    );
    let mut args = base.to_vec();
    args.extend(["--split-gaps", "--detrend", "mean", "--json"]);
    let r = ok_json(&args);
    assert_eq!(r["data"]["segments"], 2, "{}", r["data"]);
    assert_eq!(r["data"]["samples"], 1200);
    assert!((r["data"]["start"].as_f64().unwrap() - 0.0).abs() < 1e-9);
    assert!((r["data"]["end"].as_f64().unwrap() - 21.99).abs() < 1e-6);
    let a = r["model"]["a"].as_array().unwrap();
    assert!(
        (a[1].as_f64().unwrap() + 1.5).abs() < 0.01 && (a[2].as_f64().unwrap() - 0.7).abs() < 0.01,
        "{a:?}"
    );
    let est = &r["metrics"]["estimation"];
    // Each segment spends its first k0 = 2 samples on history.
    assert_eq!(est["samples"], 2 * 598);
    let segs = est["segments"].as_array().unwrap();
    assert_eq!(segs.len(), 2);
    for (s, (t0, t1)) in segs.iter().zip([(0.0, 5.99), (16.0, 21.99)]) {
        assert!((s["start"].as_f64().unwrap() - t0).abs() < 1e-6, "{s}");
        assert!((s["end"].as_f64().unwrap() - t1).abs() < 1e-6, "{s}");
        assert_eq!(s["samples"], 598);
        assert!(s["fit_percent"].as_f64().unwrap() > 90.0, "{s}");
        assert!(s["fit_percent_sim"].as_f64().unwrap() > 50.0, "{s}");
    }
    // The plotted times jump the gap: no sample lies inside it.
    let t = r["series"]["fit_estimation"]["t"].as_array().unwrap();
    assert!(t.iter().all(|t| {
        let t = t.as_f64().unwrap();
        t <= 5.99 + 1e-6 || t >= 16.0 - 1e-6
    }));
    // One run alone has one segment: the JSON keeps its usual shape.
    let mut one = base.to_vec();
    one.extend(["--end", "5.99", "--split-gaps", "--json"]);
    let r = ok_json(&one);
    assert!(r["data"].get("segments").is_none(), "{}", r["data"]);
    assert!(r["metrics"]["estimation"].get("segments").is_none());
}

#[test]
fn fit_writes_the_asked_plot_and_refuses_a_plot_the_model_has_no_series_for() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("dryer-bode.svg");
    let svg_arg = svg.to_string_lossy().into_owned();
    let d = dryer();
    let out = sysid(&[
        "fit",
        &d,
        "--columns",
        "u,y",
        "--ts",
        "0.08",
        "--method",
        "arx",
        "--input",
        "u",
        "--output",
        "y",
        "--plot",
        &svg_arg,
        "--plot-kind",
        "bode",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", &text[..text.len().min(80)]);
    assert!(
        text.contains("frequency (rad/s)"),
        "the Bode plot labels its axis"
    );

    let e = err_line(&[
        "fit",
        &d,
        "--columns",
        "u,y",
        "--ts",
        "0.08",
        "--method",
        "arx",
        "--input",
        "u",
        "--output",
        "y",
        "--plot",
        &svg_arg,
        "--plot-kind",
        "trajectories",
    ]);
    assert!(e.contains("trajectories") && e.contains("cia"), "{e}");

    // A .png name is refused before the fit, naming the .svg to use; nothing is written.
    let png = dir.path().join("fit.png");
    let out = sysid(&[
        "fit",
        &d,
        "--columns",
        "u,y",
        "--ts",
        "0.08",
        "--method",
        "arx",
        "--input",
        "u",
        "--output",
        "y",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("SVG") && e.contains("fit.svg"), "{e}");
    assert!(!png.exists());
}

/// The flags `fit` and `identify` share (one clap struct, `sysid_client::dataset_args`).
const SHARED_FIT_FLAGS: [&str; 15] = [
    "--method",
    "--input",
    "--output",
    "--param",
    "--start",
    "--end",
    "--validate-start",
    "--validate-end",
    "--mode",
    "--split-gaps",
    "--ts",
    "--detrend",
    "--input-interp",
    "--output-interp",
    "--seed",
];

/// The help entry of `flag` in a `--help` text: its line and the description line under it.
fn help_entry(help: &str, flag: &str) -> Option<String> {
    let lines: Vec<&str> = help.lines().collect();
    let i = lines.iter().position(|l| {
        let l = l.trim_start();
        l == flag || l.starts_with(&format!("{flag} <"))
    })?;
    Some(format!("{}\n{}", lines[i].trim(), lines.get(i + 1)?.trim()))
}

#[test]
fn fit_and_identify_list_the_same_shared_flags_and_refuse_a_capitalised_detrend() {
    let help = |cmd: &str| {
        let out = sysid(&[cmd, "--help"]);
        assert!(out.status.success(), "sysid {cmd} --help failed");
        String::from_utf8(out.stdout).unwrap()
    };
    let (fit, identify) = (help("fit"), help("identify"));
    for flag in SHARED_FIT_FLAGS {
        let f = help_entry(&fit, flag).unwrap_or_else(|| panic!("fit --help lacks {flag}: {fit}"));
        let i = help_entry(&identify, flag)
            .unwrap_or_else(|| panic!("identify --help lacks {flag}: {identify}"));
        assert_eq!(f, i, "{flag} is described differently by fit and identify");
    }
    for (flag, default) in [
        ("--detrend", "[default: none]"),
        ("--input-interp", "[default: zoh]"),
        ("--output-interp", "[default: linear]"),
        ("--seed", "[default: 0]"),
    ] {
        let entry = help_entry(&fit, flag).unwrap();
        assert!(entry.contains(default), "{flag}: {entry}");
    }

    let common = ["--method", "arx", "--input", "u", "--output", "y"];
    let bad = ["--detrend", "Mean"];
    let fit_args: Vec<&str> = [&["fit", "log.csv"][..], &common, &bad].concat();
    let identify_args: Vec<&str> = [
        &[
            "identify",
            "LOG",
            "--name",
            "roll",
            "--server",
            "http://127.0.0.1:1",
        ][..],
        &common,
        &bad,
    ]
    .concat();
    for args in [fit_args, identify_args] {
        let out = sysid(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?}");
        assert!(
            stderr.contains("invalid value 'Mean' for '--detrend"),
            "{args:?}: {stderr}"
        );
        assert!(stderr.contains("none, mean, linear"), "{args:?}: {stderr}");
    }
}

#[test]
fn usage_lines_do_not_demand_the_server_and_token_that_come_from_the_environment() {
    for args in [
        vec!["identify"],
        vec!["models", "show"],
        vec!["logs", "show"],
    ] {
        let out = sysid(&args);
        assert!(!out.status.success());
        let e = String::from_utf8_lossy(&out.stderr);
        let usage = e
            .lines()
            .find(|l| l.starts_with("Usage:"))
            .unwrap_or_default();
        assert!(!usage.is_empty(), "{e}");
        assert!(
            !usage.contains("--server") && !usage.contains("--token"),
            "{usage}"
        );
    }
}

#[test]
fn an_output_error_fit_prints_its_f_and_b_and_is_judged_on_validation() {
    let d = dryer();
    let out = sysid(&[
        "fit",
        &d,
        "--columns",
        "u,y",
        "--ts",
        "0.08",
        "--method",
        "oe",
        "--input",
        "u",
        "--output",
        "y",
        "--param",
        "nb=2",
        "--param",
        "nf=2",
        "--param",
        "nk=3",
        "--validate-start",
        "50",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("model: output error y = B(q)/F(q) u + e"),
        "{text}"
    );
    assert!(text.contains("  F = [1.000000, -1.2"), "{text}");
    assert!(text.contains("verdict: GOOD (validation"), "{text}");
    let r = ok_json(&[
        "fit",
        &d,
        "--columns",
        "u,y",
        "--ts",
        "0.08",
        "--method",
        "oe",
        "--input",
        "u",
        "--output",
        "y",
        "--param",
        "nb=2",
        "--param",
        "nf=2",
        "--param",
        "nk=3",
        "--json",
    ]);
    let names: Vec<&str> = r["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["b3", "b4", "f1", "f2"]);
    assert_eq!(r["estimator"], "oe");
}
