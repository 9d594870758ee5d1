//! Continuous-time transfer functions recovered from simulated data.
#![allow(clippy::unwrap_used)]

mod common;

use common::{fit, held_random, rel, simulate_tf};
use sysid_core::signal::Rng;
use sysid_core::{Dataset, Estimator, FitContext, FitReport, Model, RawParams};
use sysid_lse::LseEstimator;

const TS: f64 = 0.01; // 100 Hz
const N: usize = 6000; // 60 s

/// `2 wn^2 / (s^2 + 2 zeta wn s + wn^2)` with wn = 5 rad/s, zeta = 0.4.
const WN: f64 = 5.0;
const ZETA: f64 = 0.4;
const GAIN: f64 = 2.0;

fn second_order(seed: u64, noise: f64) -> Dataset {
    let mut rng = Rng::new(seed);
    let u = rng.prbs(N, 1.0, 10);
    let y0 = simulate_tf(&[GAIN * WN * WN], &[1.0, 2.0 * ZETA * WN, WN * WN], &u, TS);
    let y: Vec<f64> = y0.iter().map(|v| v + noise * rng.normal()).collect();
    Dataset::new(TS, vec![u], y, vec!["u".into()], "y".into()).unwrap()
}

#[test]
fn second_order_transfer_function_is_recovered_within_one_percent() {
    let data = second_order(5, 0.01);
    let f = fit(&["model=ct", "n=2", "m=0"], &data);
    let (a1, a2, b0) = (
        f.value("a1").unwrap(),
        f.value("a2").unwrap(),
        f.value("b0").unwrap(),
    );
    eprintln!(
        "ct: a1 = {a1:.5} +- {:.5} (4), a2 = {a2:.4} +- {:.4} (25), b0 = {b0:.4} +- {:.4} (50), cond = {:.3e}",
        f.std("a1").unwrap(),
        f.std("a2").unwrap(),
        f.std("b0").unwrap(),
        f.condition_number
    );
    assert!(rel(a1, 2.0 * ZETA * WN) < 0.01, "a1 = {a1}");
    assert!(rel(a2, WN * WN) < 0.01, "a2 = {a2}");
    assert!(rel(b0, GAIN * WN * WN) < 0.01, "b0 = {b0}");
    assert!(rel(b0 / a2, GAIN) < 0.01, "static gain {}", b0 / a2);
}

#[test]
fn fitted_poles_carry_natural_frequency_and_damping() {
    let data = second_order(5, 0.01);
    let fitted = LseEstimator
        .fit(
            &data,
            &RawParams::new().with("model", "ct"),
            &FitContext::default(),
        )
        .unwrap();
    let Model::TransferFunction(tf) = &fitted.model else {
        panic!("expected a transfer function, got {:?}", fitted.model);
    };
    assert_eq!(tf.den.len(), 3);
    assert_eq!(tf.num.len(), 1);
    assert_eq!(tf.delay, 0.0);
    let poles = &fitted.diagnostics.poles;
    assert_eq!(poles.len(), 2);
    for p in poles {
        let (wn, zeta) = (p.wn.unwrap(), p.zeta.unwrap());
        eprintln!(
            "pole {:.4} {:+.4}j: wn = {wn:.4}, zeta = {zeta:.4}",
            p.re, p.im
        );
        assert!(rel(wn, WN) < 0.01, "wn = {wn}");
        assert!(rel(zeta, ZETA) < 0.02, "zeta = {zeta}");
    }
    assert!(!fitted.diagnostics.unstable);
    let report = FitReport::assemble(fitted, &data, None).unwrap();
    eprintln!("ct report: r2 = {:.6}", report.metrics.estimation.r2);
    assert!(report.metrics.estimation.r2 > 0.99);
}

#[test]
fn two_inputs_get_their_own_numerators() {
    // y = (3 s + 6)/(s + 2)^2 u1 + (-s + 1)/(s + 2)^2 u2: a common denominator of order 2 and
    // one first-order numerator per input (the first cancels to 3/(s + 2), which LS must find).
    let den = [1.0, 4.0, 4.0];
    let (num1, num2) = ([3.0, 6.0], [-1.0, 1.0]);
    let mut rng = Rng::new(9);
    let u1 = rng.prbs(N, 1.0, 7);
    let u2 = held_random(&mut rng, N, 0.0, 1.0, 20);
    let y1 = simulate_tf(&num1, &den, &u1, TS);
    let y2 = simulate_tf(&num2, &den, &u2, TS);
    let y: Vec<f64> = y1.iter().zip(&y2).map(|(a, b)| a + b).collect();
    let data = Dataset::new(
        TS,
        vec![u1, u2],
        y,
        vec!["u1".into(), "u2".into()],
        "y".into(),
    )
    .unwrap();
    let f = fit(&["model=ct", "n=2", "m=1"], &data);
    let want = [
        ("a1", 4.0),
        ("a2", 4.0),
        ("b0[u1]", 3.0),
        ("b1[u1]", 6.0),
        ("b0[u2]", -1.0),
        ("b1[u2]", 1.0),
    ];
    for (name, v) in want {
        let got = f.value(name).unwrap();
        eprintln!("{name} = {got:.6} ({v})");
        assert!(rel(got, v) < 0.01, "{name} = {got}, want {v}");
    }
    assert_eq!(f.dynamics.num.len(), 2);
    assert_eq!(f.dynamics.num[1].len(), 2);
}
