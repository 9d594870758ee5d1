//! `oe`: the output-error estimator on a hidden OE model with coloured noise
//! ([`common::oe_data`]), against the truth, against ARX, and against an independent
//! reference: scipy's least squares on the same simulation error.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use sysid_core::Estimator;
use sysid_core::{FitContext, RawParams};
use sysid_polynomial::{Arx, ArxParams, Oe, OeEstimator, OeParams};

/// scipy's estimate on `oe_data(7)` (dumped by `tests/dump_data.rs`):
/// `"$ORACLE_PY" plugins/estimators/polynomial/tests/oe_oracle.py /tmp/oe.csv`:
/// `scipy.optimize.least_squares` (method `lm`, `xtol=ftol=gtol=1e-15`) on
/// `y[k0:] - lfilter([0, b1, b2], [1, f1, f2], u)[k0:]`, k0 = 2. Order: b1, b2, f1, f2; the
/// loss `sum r^2 / (N - k0)` was 0.421088280918959.
const SCIPY: [f64; 4] = [SCIPY_B1, SCIPY_B2, SCIPY_F1, SCIPY_F2];
const SCIPY_B1: f64 = 0.49245109817678645;
const SCIPY_B2: f64 = 0.32434960189992296;
const SCIPY_F1: f64 = -1.4905917172787813;
const SCIPY_F2: f64 = 0.69120092358635;

fn oe_fit(data: &sysid_core::Dataset) -> sysid_polynomial::FittedOe {
    let p = OeParams::new()
        .nb(vec![2])
        .nf(2)
        .nk(vec![1])
        .check(1)
        .unwrap();
    Oe::new(p).fit(data, &FitContext::default()).unwrap()
}

fn estimates(f: &sysid_polynomial::FittedOe) -> [f64; 4] {
    let v = |n: &str| f.parameters.iter().find(|p| p.name == n).unwrap().value;
    [v("b1"), v("b2"), v("f1"), v("f2")]
}

#[test]
fn output_error_recovers_a_hidden_oe_model_where_arx_is_biased() {
    // Over seeds 7-9 (observed): oe's F within 1.3 % and its DC gain within 3 %; ARX's F is
    // pulled towards the noise pole every time (f1 -1.449..-1.466 against -1.5).
    let truth = [OE_B[1], OE_B[2], OE_F[1], OE_F[2]];
    let dc = |e: &[f64; 4]| (e[0] + e[1]) / (1.0 + e[2] + e[3]);
    let dc_truth = dc(&truth);
    let seeds = [7, 8, 9];
    let (mut bias_oe, mut bias_arx) = ([0.0; 2], [0.0; 2]);
    for seed in seeds {
        let data = oe_data(seed);
        let f = oe_fit(&data);
        assert!(f.converged, "{:?}", f.warnings);
        let e = estimates(&f);
        let arx = Arx::new(
            ArxParams::new()
                .na(2)
                .nb(vec![2])
                .nk(vec![1])
                .check(1)
                .unwrap(),
        )
        .fit(&data, &FitContext::default())
        .unwrap();
        let a = &arx.solution.theta; // a1, a2, b1, b2
        let arx_e = [a[2], a[3], a[0], a[1]];
        eprintln!("seed {seed}: oe {e:?}, arx {arx_e:?}");
        for i in 0..2 {
            assert!(
                rel(e[2 + i], truth[2 + i]) < 0.03,
                "seed {seed}: f{} {e:?}",
                i + 1
            );
            bias_oe[i] += (e[2 + i] - truth[2 + i]) / seeds.len() as f64;
            bias_arx[i] += (arx_e[2 + i] - truth[2 + i]) / seeds.len() as f64;
        }
        assert!(
            rel(dc(&e), dc_truth) < 0.05,
            "seed {seed}: dc gain {}",
            dc(&e)
        );
    }
    eprintln!("mean bias of F: oe {bias_oe:?}, arx {bias_arx:?}");
    for i in 0..2 {
        assert!(
            bias_arx[i].abs() > 3.0 * bias_oe[i].abs(),
            "f{}: arx bias {} vs oe {}",
            i + 1,
            bias_arx[i],
            bias_oe[i]
        );
    }
}

#[test]
fn output_error_agrees_with_scipy_least_squares_on_the_simulation_error() {
    let f = oe_fit(&oe_data(7));
    let e = estimates(&f);
    for (i, (a, b)) in e.iter().zip(SCIPY).enumerate() {
        assert!(
            (a - b).abs() <= 1e-4 * b.abs().max(1e-3),
            "{i}: {a} vs scipy {b}"
        );
    }
    // The reported loss is the simulation error variance over the rows from k0.
    assert!((f.loss - 0.421088280918959).abs() < 1e-6, "{}", f.loss);
}

#[test]
fn the_output_error_denominator_stays_stable_and_the_model_is_stored_as_a_equal_c() {
    let f = oe_fit(&oe_data(8));
    let p = &f.polynomial;
    assert_eq!(p.a, p.c);
    assert_eq!(p.a.len(), 3);
    let roots = sysid_core::poles::roots(&p.a);
    assert!(roots.iter().all(|(r, i)| r.hypot(*i) < 1.0));
    let fitted = f.into_fitted_model();
    assert_eq!(fitted.estimator, "oe");
    let names: Vec<&str> = fitted.parameters.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["b1", "b2", "f1", "f2"]);
}

#[test]
fn bad_output_error_parameters_name_their_key() {
    let est = OeEstimator;
    for (kv, key) in [
        ("nf=101", "nf"),
        ("nb=0", "nb"),
        ("max_iter=0", "max_iter"),
        ("na=2", "na"),
        ("nb=1,2", "nb"),
    ] {
        let raw = RawParams::parse_pairs(&[kv]).unwrap();
        let e = est.check_params(&raw, 1).unwrap_err().to_string();
        assert!(e.contains(key), "{kv}: {e}");
    }
}

#[test]
fn output_error_refuses_a_constant_input_and_a_too_short_record() {
    let mut data = oe_data(7);
    data.inputs[0].iter_mut().for_each(|v| *v = 1.0);
    let p = OeParams::new().check(1).unwrap();
    let e = Oe::new(p.clone())
        .fit(&data, &FitContext::default())
        .unwrap_err();
    assert!(e.to_string().contains("does not excite"), "{e}");
    let short = oe_data(7).slice(0, 5).unwrap();
    let e = Oe::new(p).fit(&short, &FitContext::default()).unwrap_err();
    assert!(e.to_string().contains("too few"), "{e}");
}
