//! The `ct` template: continuous transfer functions of orders n, m, with and without the
//! constant input.
#![allow(clippy::unwrap_used)]

mod common;

use common::{simulate_tf, tf_record};
use sysid_cia::{CiaEstimator, CiaParams, FittedCia};
use sysid_core::{Dataset, Estimator, FitContext, Model, RawParams};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn fit(params: CiaParams, ds: &Dataset) -> FittedCia {
    sysid_cia::Cia::new(params.check().unwrap())
        .fit(ds, &FitContext::default())
        .unwrap()
}

// A rate-loop-like plant: (2 s + 30) / (s^2 + 6 s + 25), poles -3 +- 4j.
const NUM: [f64; 2] = [2.0, 30.0];
const DEN: [f64; 3] = [1.0, 6.0, 25.0];

#[test]
fn second_order_transfer_function_is_recovered_from_clean_and_noisy_records() {
    // Gamma(0) = 1e10 I: at lambda = 5 the regressors are ~ signal / 25, and the paper's 1000
    // (or even 1e6, a 0.25 % pull) would weigh on the estimate. Without noise the remaining
    // error is the O(Ts^2) discretisation (measured 2e-4 on a2 at Ts = 0.01 s, as lse's).
    for (noise, tol) in [(0.0, 5e-4), (0.02, 0.02)] {
        let ds = tf_record(&NUM, &DEN, 0.01, 60.0, 1.0, 10, noise, 2);
        let f = fit(CiaParams::ct(2, 1).gamma0(1e10), &ds);
        let want = [
            ("a1", DEN[1]),
            ("a2", DEN[2]),
            ("b0", NUM[0]),
            ("b1", NUM[1]),
        ];
        for (name, truth) in want {
            let v = f.value(name).unwrap();
            assert!(rel(v, truth) < tol, "noise {noise}, {name}: {v} vs {truth}");
        }
    }
}

#[test]
fn transfer_function_model_carries_the_estimates_and_their_poles() {
    let ds = tf_record(&NUM, &DEN, 0.01, 60.0, 1.0, 10, 0.01, 3);
    let raw = RawParams::new()
        .with("model", "ct")
        .with("n", 2)
        .with("m", 1)
        .with("gamma0", 1e10);
    let fm = CiaEstimator.fit(&ds, &raw, &FitContext::default()).unwrap();
    let names: Vec<&str> = fm.parameters.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["a1", "a2", "b0", "b1"]);
    let Model::TransferFunction(tf) = &fm.model else {
        panic!("expected a transfer function, got {:?}", fm.model);
    };
    let v = |n: &str| fm.parameter(n).unwrap().value;
    assert_eq!(tf.den, vec![1.0, v("a1"), v("a2")]);
    assert_eq!(tf.num, vec![vec![v("b0"), v("b1")]]);
    assert_eq!(tf.delay, 0.0);
    // Poles -3 +- 4j: wn = 5, zeta = 0.6.
    assert_eq!(fm.diagnostics.poles.len(), 2);
    for p in &fm.diagnostics.poles {
        assert!((p.wn.unwrap() - 5.0).abs() < 0.05, "{p:?}");
        assert!((p.zeta.unwrap() - 0.6).abs() < 0.01, "{p:?}");
    }
    assert!(!fm.diagnostics.unstable);
    let tr = fm.series["trajectories"].as_object().unwrap();
    let keys: Vec<&str> = tr.keys().map(String::as_str).collect();
    assert_eq!(keys.len(), 5);
    for k in ["t", "a1", "a2", "b0", "b1"] {
        assert!(tr.contains_key(k), "{keys:?}");
    }
}

#[test]
fn constant_input_recovers_a_forcing_term_and_returns_a_physical_model() {
    // y'' + 6 y' + 25 y = 2 u' + 30 u + 12.5: the plant settles at y = 0.5 above its input
    // response.
    let ts = 0.01;
    let n = 6001;
    let mut rng = sysid_core::signal::Rng::new(4);
    let u = rng.prbs(n, 1.0, 10);
    let y0 = simulate_tf(&NUM, &DEN, &u, ts);
    let step = simulate_tf(&[12.5], &DEN, &vec![1.0; n], ts);
    let y: Vec<f64> = y0.iter().zip(&step).map(|(a, b)| a + b).collect();
    let ds = Dataset::new(ts, vec![u], y, vec!["u".into()], "y".into()).unwrap();
    let f = fit(CiaParams::ct(2, 1).constant(true).gamma0(1e10), &ds);
    assert!(
        rel(f.value("forcing").unwrap(), 12.5) < 1e-3,
        "{:?}",
        f.values
    );
    assert!(rel(f.value("a2").unwrap(), 25.0) < 1e-3, "{:?}", f.values);
    let Model::Physical(ph) = f.model() else {
        panic!("expected a physical model");
    };
    assert_eq!(ph.template, "ct");
    assert_eq!(ph.equation, "y'' + a1 y' + a2 y = b0 u' + b1 u + forcing");
    assert_eq!(ph.forcing, f.value("forcing").unwrap());
    // Without the constant input the same record gives a visibly wrong static gain.
    let g = fit(CiaParams::ct(2, 1).gamma0(1e10), &ds);
    assert!(rel(g.value("b1").unwrap(), 30.0) > 0.01, "{:?}", g.values);
}

#[test]
fn first_and_third_order_models_are_recovered() {
    // 4 / (s + 2) and 6 / ((s + 1)(s + 2)(s + 3)) = 6 / (s^3 + 6 s^2 + 11 s + 6).
    let cases: [(&[f64], &[f64], usize, f64); 2] = [
        (&[4.0], &[1.0, 2.0], 1, 3.0),
        (&[6.0], &[1.0, 6.0, 11.0, 6.0], 3, 3.0),
    ];
    for (num, den, n, lambda) in cases {
        let ds = tf_record(num, den, 0.01, 80.0, 1.0, 20, 0.0, 5);
        let f = fit(CiaParams::ct(n, 0).lambda(lambda).gamma0(1e8), &ds);
        for (i, truth) in den[1..].iter().enumerate() {
            let v = f.values[i];
            assert!(rel(v, *truth) < 1e-3, "n {n}, a{}: {v} vs {truth}", i + 1);
        }
        assert!(
            rel(f.value("b0").unwrap(), num[0]) < 1e-3,
            "n {n}: {:?}",
            f.values
        );
    }
}

#[test]
fn ct_agrees_with_lse_without_prior_or_forgetting() {
    let ds = tf_record(&NUM, &DEN, 0.01, 60.0, 1.0, 10, 0.02, 6);
    let ctx = FitContext::default();
    let base = RawParams::new()
        .with("model", "ct")
        .with("n", 2)
        .with("m", 1)
        .with("lambda", 5);
    let lse = sysid_lse::LseEstimator.fit(&ds, &base, &ctx).unwrap();
    let cia = CiaEstimator
        .fit(
            &ds,
            &base.clone().with("alpha", 1e-9).with("gamma0", 1e12),
            &ctx,
        )
        .unwrap();
    for name in ["a1", "a2", "b0", "b1"] {
        let a = lse.parameter(name).unwrap();
        let b = cia.parameter(name).unwrap();
        let z = (b.value - a.value).abs() / a.std.unwrap();
        assert!(
            z < 0.25,
            "{name}: cia {} vs lse {} ({z:.3} standard errors)",
            b.value,
            a.value
        );
    }
}
