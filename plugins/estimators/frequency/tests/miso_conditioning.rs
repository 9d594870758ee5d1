//! Test (c): two correlated inputs (the second a filtered copy of the first plus independent
//! noise) driving known transfer functions: the conditioned responses recover both, where the
//! single-input estimate is biased.
#![allow(clippy::unwrap_used)]

use realfft::num_complex::Complex64;
use sysid_core::signal::Rng;
use sysid_core::{Dataset, Estimator, FitContext, FitReport, Model, RawParams};
use sysid_frequency::FreqEstimator;
use sysid_frequency::composite::composite;
use sysid_frequency::miso::condition;

const TS: f64 = 0.02;

/// `B(e^{j theta}) / A(e^{j theta})`, coefficients of q^-k from k = 0.
fn discrete_response(b: &[f64], a: &[f64], theta: f64) -> Complex64 {
    let z = |c: &[f64]| -> Complex64 {
        c.iter()
            .enumerate()
            .map(|(k, v)| Complex64::from_polar(*v, -theta * k as f64))
            .sum()
    };
    z(b) / z(a)
}

const A: [f64; 3] = [1.0, -1.5, 0.7];
const B1: [f64; 2] = [0.0, 0.5];
const B2: [f64; 3] = [0.0, 0.3, -0.2];

/// `cross_noise`: standard deviation of the part of u2 independent of u1.
fn record(n: usize, cross_noise: f64) -> Dataset {
    let mut rng = Rng::new(42);
    let u1 = rng.white(n, 1.0);
    let indep = rng.white(n, cross_noise);
    let e = rng.white(n, 0.1);
    let mut f = vec![0.0; n];
    let mut u2 = vec![0.0; n];
    for k in 1..n {
        f[k] = 0.9 * f[k - 1] + 0.3 * u1[k];
        u2[k] = 0.8 * f[k] + indep[k];
    }
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = -A[1] * y[k - 1] - A[2] * y[k - 2]
            + B1[1] * u1[k - 1]
            + B2[1] * u2[k - 1]
            + B2[2] * u2[k - 2];
    }
    let y: Vec<f64> = y.iter().zip(&e).map(|(a, b)| a + b).collect();
    Dataset::new(
        TS,
        vec![u1, u2],
        y,
        vec!["u1".into(), "u2".into()],
        "y".into(),
    )
    .unwrap()
}

fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

#[test]
fn conditioned_responses_recover_both_inputs_where_the_siso_estimate_is_biased() {
    let data = record(40_000, 1.0);
    let w = log_grid(0.5, 100.0, 60);
    let sig: Vec<&[f64]> = vec![&data.inputs[0], &data.inputs[1], &data.output];
    let comp = composite(&sig, TS, &[40.0, 20.0, 10.0, 5.0, 2.5], 0.5, &w).unwrap();
    let siso = composite(
        &[&data.inputs[0], &data.output],
        TS,
        &[40.0, 20.0, 10.0, 5.0, 2.5],
        0.5,
        &w,
    )
    .unwrap();
    let (mut worst1, mut worst2, mut worst_siso, mut max_rho) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (k, wk) in w.iter().enumerate() {
        let theta = wk * TS;
        let h1 = discrete_response(&B1, &A, theta);
        let h2 = discrete_response(&B2, &A, theta);
        let c = condition(comp.matrix.block(k), 2);
        assert!(c.valid, "w = {wk}");
        worst1 = worst1.max((c.h[0] - h1).norm() / h1.norm());
        let e2 = (c.h[1] - h2).norm() / h2.norm();
        if e2 > worst2 {
            eprintln!(
                "u2 error {e2:.4} at {wk:.3} rad/s, rho {:.3}, partial {:.3}",
                c.input_coherence[1], c.partial[1]
            );
        }
        worst2 = worst2.max(e2);
        max_rho = max_rho.max(c.input_coherence[1]);
        let s = siso.matrix.block(k);
        let h_siso = s[1] / s[0].re;
        worst_siso = worst_siso.max((h_siso - h1).norm() / h1.norm());
        assert!(c.partial.iter().all(|g| (0.0..=1.0).contains(g)));
        assert!((0.0..=1.0).contains(&c.multiple));
    }
    eprintln!(
        "max relative error: conditioned u1 {worst1:.4}, u2 {worst2:.4}, SISO u1 {worst_siso:.4}; \
         max input coherence {max_rho:.3}"
    );
    assert!(worst1 < 0.05, "conditioned H1 error {worst1}");
    assert!(worst2 < 0.10, "conditioned H2 error {worst2}");
    assert!(
        worst_siso > 0.3,
        "SISO error {worst_siso} should show the cross-feed bias"
    );
}

#[test]
fn the_miso_estimator_returns_one_numerator_per_input_and_core_simulates_it() {
    let data = record(20_000, 1.0);
    let raw = RawParams::new()
        .with("num", 1)
        .with("den", 2)
        .with("delay_max", 0.05)
        .with("w_min", 0.5)
        .with("w_max", 60.0);
    let est = FreqEstimator;
    est.check_params(&raw, 2).unwrap();
    let fitted = est.fit(&data, &raw, &FitContext::default()).unwrap();
    let Model::TransferFunction(tf) = &fitted.model else {
        panic!("not a transfer function");
    };
    assert_eq!(tf.num.len(), 2);
    assert!(fitted.parameter("b0[u2]").is_some() && fitted.parameter("a2").is_some());
    assert!(fitted.series.contains_key("frequency_response_u2"));
    let report = FitReport::assemble(fitted, &data, None).unwrap();
    // The 0.1 output noise alone caps the fit at 100 (1 - 0.1 / std(y)).
    let m = data.output.iter().sum::<f64>() / data.output.len() as f64;
    let sy = (data.output.iter().map(|v| (v - m).powi(2)).sum::<f64>() / data.output.len() as f64)
        .sqrt();
    let ceiling = 100.0 * (1.0 - 0.1 / sy);
    let cost = report.metrics.estimation.extra["cost"].as_f64().unwrap();
    let fit_sim = report.metrics.estimation.fit_percent_sim.unwrap();
    eprintln!(
        "MISO cost {cost:.2}, fit_percent_sim {fit_sim:.2} (noise ceiling {ceiling:.2}), tf {:?}",
        report.model
    );
    // A continuous second-order model of a discrete system at Ts = 0.02 s, fitted over
    // 0.5..60 rad/s of the 157 rad/s the white inputs excite. Core simulates it with held
    // inputs (zero-order hold), which adds half a sample of lag (14 degrees at the 24 rad/s
    // resonance) to a response that was fitted to sampled data: the simulated fit stays well
    // below the noise ceiling for that reason, not because of the conditioning.
    assert!(cost < 50.0, "{cost}");
    assert!(
        fit_sim > 60.0 && fit_sim < ceiling,
        "{fit_sim} vs ceiling {ceiling}"
    );
}

#[test]
fn strongly_correlated_inputs_are_reported() {
    let data = record(20_000, 0.02);
    let raw = RawParams::new()
        .with("den", 2)
        .with("num", 1)
        .with("delay_max", 0.0)
        .with("w_min", 0.5)
        .with("w_max", 60.0);
    let fitted = FreqEstimator
        .fit(&data, &raw, &FitContext::default())
        .unwrap();
    let w = fitted.diagnostics.warnings.join("\n");
    assert!(w.contains("strongly correlated"), "{w}");
}
