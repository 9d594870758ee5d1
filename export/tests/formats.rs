//! Exported text read back in Rust: the coefficients in the MATLAB, Python and CSV files
//! reproduce the model's own frequency response. No external tool (MATLAB, Python) runs in
//! these tests; the generated code is parsed here.
#![allow(clippy::unwrap_used)]

#[path = "../../tests/support/fit_reports.rs"]
mod common;

use nalgebra::Complex;
use sysid_core::{FitReport, Model};
use sysid_export::response::{C64, evaluate, polyval_desc};
use sysid_export::{Domain, ExportError, Format, export};

fn text(report: &FitReport, format: Format, to: Option<(Domain, Option<f64>)>) -> String {
    String::from_utf8(export(report, format, to).unwrap().content).unwrap()
}

/// The value of `name = ...;` (MATLAB) or `name = ...` (Python) on its own line.
fn assignment<'a>(src: &'a str, name: &str) -> &'a str {
    let prefix = format!("{name} = ");
    let line = src
        .lines()
        .find(|l| l.starts_with(&prefix))
        .unwrap_or_else(|| panic!("no `{name} = ` line in:\n{src}"));
    let v = &line[prefix.len()..];
    let v = v.split(['%', '#']).next().unwrap().trim();
    v.trim_end_matches(';')
}

/// Every innermost `[...]` group as a vector of numbers (MATLAB spaces or Python commas).
fn vectors(v: &str) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    let mut rest = v;
    while let Some(open) = rest.rfind('[').and(rest.find('[')) {
        let after = &rest[open + 1..];
        let close = after.find(']').unwrap();
        let inner = &after[..close];
        if inner.contains('[') {
            rest = &rest[open + 1..];
            continue;
        }
        out.push(
            inner
                .split([' ', ','])
                .filter(|s| !s.is_empty())
                .map(|s| s.parse::<f64>().unwrap())
                .collect(),
        );
        rest = &after[close + 1..];
    }
    out
}

fn scalar(src: &str, name: &str) -> f64 {
    assignment(src, name).parse().unwrap()
}

fn rel(a: C64, b: C64) -> f64 {
    (a - b).norm() / b.norm()
}

const FREQS: [f64; 5] = [0.05, 0.3, 1.0, 4.0, 30.0];

fn check_discrete(report: &FitReport, src_m: &str, src_py: &str) {
    let Model::Polynomial(p) = &report.model else {
        panic!("expected a polynomial model");
    };
    let ts = scalar(src_m, "Ts");
    assert_eq!(ts, p.sample_time);
    let a = vectors(assignment(src_m, "A")).remove(0);
    let bs = vectors(assignment(src_m, "B"));
    assert_eq!(bs.len(), p.b.len());
    // Python: descending powers of z, evaluated at z = exp(j w Ts) (an independent formula).
    let nums = vectors(assignment(src_py, "num"));
    let dens = vectors(assignment(src_py, "den"));
    assert_eq!(scalar(src_py, "Ts"), p.sample_time);
    for w in FREQS.iter().filter(|w| **w < std::f64::consts::PI / ts) {
        let qinv = Complex::from_polar(1.0, -w * ts);
        let z = Complex::from_polar(1.0, w * ts);
        for (i, b) in bs.iter().enumerate() {
            let own = evaluate(&report.model, i, *w).unwrap();
            let asc = |c: &[f64]| {
                c.iter()
                    .rev()
                    .fold(C64::new(0.0, 0.0), |acc, v| acc * qinv + v)
            };
            let from_m = asc(b) / asc(&a);
            let from_py = polyval_desc(&nums[i], z) / polyval_desc(&dens[i], z);
            assert!(
                rel(from_m, own) < 1e-9,
                "matlab, input {i}, w={w}: {from_m} vs {own}"
            );
            assert!(
                rel(from_py, own) < 1e-9,
                "python, input {i}, w={w}: {from_py} vs {own}"
            );
        }
    }
}

fn check_continuous(model: &Model, src_m: &str, src_py: &str) {
    let den_m = vectors(assignment(src_m, "den")).remove(0);
    let nums_m = vectors(assignment(src_m, "num"));
    let delay_m = scalar(src_m, "InputDelay");
    let nums_py = vectors(assignment(src_py, "num"));
    let den_py = vectors(assignment(src_py, "den")).remove(0);
    let delay_py = scalar(src_py, "delay");
    for w in FREQS {
        let s = C64::new(0.0, w);
        for i in 0..nums_m.len() {
            let own = evaluate(model, i, w).unwrap();
            let from_m = polyval_desc(&nums_m[i], s) / polyval_desc(&den_m, s)
                * Complex::from_polar(1.0, -w * delay_m);
            let from_py = polyval_desc(&nums_py[i], s) / polyval_desc(&den_py, s)
                * Complex::from_polar(1.0, -w * delay_py);
            assert!(rel(from_m, own) < 1e-9, "matlab w={w}: {from_m} vs {own}");
            assert!(rel(from_py, own) < 1e-9, "python w={w}: {from_py} vs {own}");
        }
    }
}

#[test]
fn arx_export_reproduces_the_models_frequency_response() {
    let r = common::dryer_fit("arx", &[]);
    let m = text(&r, Format::Matlab, None);
    let py = text(&r, Format::Python, None);
    check_discrete(&r, &m, &py);
    assert!(m.contains("idpoly(A, B, C, 1, 1, NoiseVariance, Ts"), "{m}");
    assert!(
        py.contains(&format!("control.tf(num, den, {:?}", r.data.sample_time)),
        "{py}"
    );
}

#[test]
fn armax_export_keeps_the_noise_polynomial() {
    let r = common::dryer_fit("armax", &[("nc", "1")]);
    let Model::Polynomial(p) = &r.model else {
        panic!()
    };
    let m = text(&r, Format::Matlab, None);
    assert_eq!(vectors(assignment(&m, "C")).remove(0), p.c);
    assert_eq!(p.c.len(), 2);
    check_discrete(&r, &m, &text(&r, Format::Python, None));
}

#[test]
fn coefficients_are_written_with_every_digit() {
    let r = common::dryer_fit("arx", &[]);
    let Model::Polynomial(p) = &r.model else {
        panic!()
    };
    let m = text(&r, Format::Matlab, None);
    let py = text(&r, Format::Python, None);
    for v in p.a.iter().chain(&p.b[0]) {
        let s = format!("{v:?}");
        assert!(s.parse::<f64>().unwrap() == *v);
        assert!(m.contains(&s) && py.contains(&s), "{s} missing");
    }
    // The shortest round-trip form of -1.6889547224140742 has 17 significant digits.
    assert!(p.a[1].to_string().trim_start_matches('-').len() >= 17);
}

#[test]
fn transfer_function_export_carries_the_delay() {
    let r = common::dryer_fit("freq", &[]);
    let Model::TransferFunction(tf) = &r.model else {
        panic!("freq returns a transfer function")
    };
    assert!(tf.delay > 0.0, "dryer has a transport delay: {}", tf.delay);
    let m = text(&r, Format::Matlab, None);
    let py = text(&r, Format::Python, None);
    check_continuous(&r.model, &m, &py);
    assert!(m.contains("'InputDelay', InputDelay"), "{m}");
    assert!(py.contains("control.pade(delay, 5)"), "{py}");
}

#[test]
fn continuous_model_exported_as_discrete_is_its_zero_order_hold() {
    let r = common::dryer_fit("freq", &[]);
    let Model::TransferFunction(tf) = &r.model else {
        panic!()
    };
    let e = export(&r, Format::Matlab, Some((Domain::Discrete, None))).unwrap();
    assert!(e.file_name.ends_with("_discrete.m"), "{}", e.file_name);
    let m = String::from_utf8(e.content).unwrap();
    assert!(m.contains("converted to discrete time") && m.contains("zero-order hold"));
    // Ts defaults to the report's sample time.
    let ts = r.data.sample_time;
    let want = sysid_export::c2d(tf, ts).unwrap().model;
    assert_eq!(scalar(&m, "Ts"), ts);
    assert_eq!(vectors(assignment(&m, "A")).remove(0), want.a);
    assert_eq!(vectors(assignment(&m, "B")).remove(0), want.b[0]);
    // The delay (0.1 s) is 1.25 samples: d2c gives an integer delay and a numerator one degree
    // higher, a different transfer function with the same zero-order hold.
    assert!((tf.delay / ts - 1.25).abs() < 1e-9, "delay {}", tf.delay);
    let back = sysid_export::d2c(&want).unwrap().model;
    let again = sysid_export::c2d(&back, ts).unwrap().model;
    let scale = want.b[0].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert_eq!(again.b[0].len(), want.b[0].len());
    for (x, y) in again.b[0].iter().zip(&want.b[0]) {
        assert!(
            (x - y).abs() < 1e-9 * scale,
            "{:?} vs {:?}",
            again.b,
            want.b
        );
    }
    for (x, y) in again.a.iter().zip(&want.a) {
        assert!((x - y).abs() < 1e-9, "{:?} vs {:?}", again.a, want.a);
    }
}

#[test]
fn discrete_model_exported_as_continuous_matches_d2c() {
    let r = common::dryer_fit("arx", &[]);
    let Model::Polynomial(p) = &r.model else {
        panic!()
    };
    let m = text(&r, Format::Matlab, Some((Domain::Continuous, None)));
    let py = text(&r, Format::Python, Some((Domain::Continuous, None)));
    let g = Model::TransferFunction(sysid_export::d2c(p).unwrap().model);
    check_continuous(&g, &m, &py);
    assert!(m.contains("inverse zero-order hold"), "{m}");
}

#[test]
fn two_input_models_export_one_numerator_per_input() {
    let log = common::miso();
    let r = common::fit(
        &log,
        &["u1", "u2"],
        "arx",
        &[("na", "2"), ("nb", "1,1"), ("nk", "1,2")],
        false,
    );
    let m = text(&r, Format::Matlab, None);
    let py = text(&r, Format::Python, None);
    assert!(assignment(&m, "B").starts_with('{'), "{m}");
    assert!(m.contains("filt(B, repmat({A}, 1, 2), Ts)"), "{m}");
    assert!(
        py.contains(&format!(
            "control.tf([num], [den], {:?}",
            r.data.sample_time
        )),
        "{py}"
    );
    check_discrete(&r, &m, &py);
    // nk = 2 on one input still fits the hold's relative degree: one continuous model.
    let Model::Polynomial(p) = &r.model else {
        panic!()
    };
    let g = Model::TransferFunction(sysid_export::d2c(p).unwrap().model);
    let mc = text(&r, Format::Matlab, Some((Domain::Continuous, None)));
    let pyc = text(&r, Format::Python, Some((Domain::Continuous, None)));
    check_continuous(&g, &mc, &pyc);
    assert!(mc.contains("repmat({den}, 1, 2)"), "{mc}");
    // Delays of whole samples that differ per input have no one continuous delay.
    let r = common::fit(
        &log,
        &["u1", "u2"],
        "arx",
        &[("na", "2"), ("nb", "1,1"), ("nk", "1,4")],
        false,
    );
    let e = export(&r, Format::Matlab, Some((Domain::Continuous, None))).unwrap_err();
    assert!(
        e.to_string().contains("different whole-sample delays"),
        "{e}"
    );
}

#[test]
fn physical_models_export_their_parameters_and_dynamics() {
    for method in ["lse", "cia"] {
        let r = common::dryer_fit(method, &[]);
        let Model::Physical(ph) = &r.model else {
            panic!("{method} altitude is a physical model")
        };
        let m = text(&r, Format::Matlab, None);
        let py = text(&r, Format::Python, None);
        let csv = text(&r, Format::Csv, None);
        for (name, v) in &ph.values {
            let s = format!("{v:?}");
            assert!(m.contains(&format!("params.{name} = {s};")), "{m}");
            assert!(py.contains(&format!("\"{name}\": {s}")), "{py}");
            assert!(csv.contains(&format!("{name},{s},")), "{csv}");
        }
        assert!(csv.starts_with("name,value,std\n"));
        assert!(m.contains(&format!("forcing = {:?};", ph.forcing)));
        check_continuous(&Model::TransferFunction(ph.dynamics.clone()), &m, &py);
    }
}

#[test]
fn csv_holds_the_frequency_response_on_a_log_grid() {
    let r = common::dryer_fit("freq", &[]);
    let csv = text(&r, Format::Csv, None);
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("input,w_rad_s,magnitude,mag_db,phase_deg")
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 200);
    let mut prev_w = 0.0;
    let mut prev_ph: Option<f64> = None;
    for row in &rows {
        assert_eq!(row[0], "u");
        let w: f64 = row[1].parse().unwrap();
        let mag: f64 = row[2].parse().unwrap();
        let db: f64 = row[3].parse().unwrap();
        let ph: f64 = row[4].parse().unwrap();
        assert!(w > prev_w);
        prev_w = w;
        let h = evaluate(&r.model, 0, w).unwrap();
        assert!((mag - h.norm()).abs() <= 1e-12 * h.norm());
        assert!((db - 20.0 * mag.log10()).abs() < 1e-9);
        // Unwrapped: the same angle modulo 360, no jumps between neighbours.
        let d = (ph - h.arg().to_degrees()) / 360.0;
        assert!((d - d.round()).abs() < 1e-9);
        if let Some(p) = prev_ph {
            assert!((ph - p).abs() < 180.0, "jump {p} -> {ph}");
        }
        prev_ph = Some(ph);
    }
}

#[test]
fn json_export_reads_back_as_the_same_model() {
    let r = common::dryer_fit("armax", &[]);
    let e = export(&r, Format::Json, None).unwrap();
    assert_eq!(e.content_type, "application/json");
    assert_eq!(e.file_name, "sysid_armax_y.json");
    let v: serde_json::Value = serde_json::from_slice(&e.content).unwrap();
    let model: Model = serde_json::from_value(v["model"].clone()).unwrap();
    assert_eq!(model, r.model);
    assert_eq!(
        v["parameters"].as_array().unwrap().len(),
        r.parameters.len()
    );
    assert!(v["conversion"].is_null());
    let e = export(&r, Format::Json, Some((Domain::Continuous, None))).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&e.content).unwrap();
    assert_eq!(v["model"]["kind"], "transfer_function");
    assert_eq!(v["fitted_model"]["kind"], "polynomial");
    assert_eq!(v["conversion"]["to"], "continuous");
}

#[test]
fn hostile_channel_names_stay_inside_comments_and_strings() {
    let mut r = common::dryer_fit("arx", &[]);
    r.data.output = "y'\nsystem('rm -rf x')\n\"\"\"\nimport os".into();
    let m = text(&r, Format::Matlab, None);
    let py = text(&r, Format::Python, None);
    assert!(!m.lines().any(|l| l.starts_with("system(")), "{m}");
    assert!(m.contains("'y'' system(''rm -rf x'')"), "{m}");
    assert!(!py.lines().any(|l| l.starts_with("import os")), "{py}");
    assert_eq!(py.matches("\"\"\"").count(), 2, "{py}");
}

#[test]
fn unknown_names_and_broken_models_give_clear_errors() {
    let e = Format::parse("xlsx").unwrap_err().to_string();
    assert!(e.contains("json, matlab, python, csv"), "{e}");
    let e = Domain::parse("hybrid").unwrap_err().to_string();
    assert!(e.contains("continuous or discrete"), "{e}");
    assert_eq!(Format::parse("MATLAB").unwrap(), Format::Matlab);
    let mut r = common::dryer_fit("arx", &[]);
    if let Model::Polynomial(p) = &mut r.model {
        p.a[1] = f64::NAN;
    }
    let e = export(&r, Format::Matlab, None).unwrap_err();
    assert!(matches!(e, ExportError::BadModel(_)), "{e:?}");
    assert!(e.to_string().contains("non-finite"), "{e}");
    let r = common::dryer_fit("arx", &[]);
    let e = export(&r, Format::Csv, Some((Domain::Continuous, Some(0.1)))).unwrap_err();
    assert!(e.to_string().contains("drop --ts"), "{e}");
}
