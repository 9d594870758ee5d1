//! The altitude model of paper 000 (eq. 15) recovered from simulated flights.
#![allow(clippy::unwrap_used)]

mod common;

use common::{G, K, KU, altitude_flight, altitude_flight_with, fit, rel, write_csv};
use sysid_core::{Estimator, FitContext, FitReport, Model, RawParams};
use sysid_lse::{Derivative, LseEstimator};

const TS: f64 = 0.02; // 50 Hz
const N: usize = 6000; // 120 s
const NOISE: f64 = 0.003; // 3 mm altitude noise

#[test]
fn svf_recovers_paper_model_within_one_percent() {
    let data = altitude_flight(1, N, TS, NOISE);
    let f = fit(&[], &data);
    let (k, ku, g) = (
        f.value("K").unwrap(),
        f.value("Ku").unwrap(),
        f.value("g").unwrap(),
    );
    eprintln!(
        "svf: K = {k:.5} +- {:.5}, Ku = {ku:.6} +- {:.6}, g = {g:.4} +- {:.4}, cond = {:.3e}, rows = {}",
        f.std("K").unwrap(),
        f.std("Ku").unwrap(),
        f.std("g").unwrap(),
        f.condition_number,
        f.rows
    );
    assert!(rel(k, K) < 0.01, "K = {k}");
    assert!(rel(ku, KU) < 0.01, "Ku = {ku}");
    assert!(rel(g, G) < 0.01, "g = {g}");
    assert!(f.warnings.is_empty(), "{:?}", f.warnings);
    assert_eq!(f.transient_samples, 100);
    assert_eq!(f.rows, N - 100);
}

#[test]
fn svf_is_exact_on_noise_free_data() {
    let data = altitude_flight(2, N, TS, 0.0);
    let f = fit(&[], &data);
    let (k, ku, g) = (
        f.value("K").unwrap(),
        f.value("Ku").unwrap(),
        f.value("g").unwrap(),
    );
    eprintln!("svf noise-free: K = {k:.8}, Ku = {ku:.9}, g = {g:.7}");
    // What is left is the first-order hold of the smooth altitude between samples: on average
    // the linear interpolation is z + Ts^2/12 z'', a relative error of order (w Ts)^2 / 12 at
    // the frequencies w the filter passes. Observed: 1.1e-3 on K, 8e-4 on Ku, 8e-4 on g.
    assert!(rel(k, K) < 2e-3, "K = {k}");
    assert!(rel(ku, KU) < 2e-3, "Ku = {ku}");
    assert!(rel(g, G) < 2e-3, "g = {g}");
}

#[test]
fn euler_differences_bias_k_upward_on_noisy_altitude() {
    let data = altitude_flight(1, N, TS, NOISE);
    let f = fit(&["derivative=euler"], &data);
    let (k, ku, g) = (
        f.value("K").unwrap(),
        f.value("Ku").unwrap(),
        f.value("g").unwrap(),
    );
    eprintln!(
        "euler, 3 mm noise: K = {k:.4} (true {K}), Ku = {ku:.5} (true {KU}), g = {g:.3} (true {G})"
    );
    // Backward-difference z' and second-difference z'' share noise samples, correlated by
    // 3 sigma^2 / Ts^3, which dwarfs the signal: observed K = 36.5 (45 times too large), with
    // Ku = 0.295 and g = 180 dragged along.
    assert!(k > 10.0 * K, "K = {k}");
    assert!(ku > 5.0 * KU && g > 5.0 * G, "Ku = {ku}, g = {g}");
    assert!(
        f.warnings.iter().any(|w| w.contains("biases K")),
        "{:?}",
        f.warnings
    );
    assert_eq!(f.derivative, Derivative::Euler);
}

#[test]
fn euler_differences_are_nearly_unbiased_without_noise() {
    let data = altitude_flight(2, N, TS, 0.0);
    let f = fit(&["derivative=euler"], &data);
    let k = f.value("K").unwrap();
    eprintln!("euler noise-free: K = {k:.5}");
    // Without noise only the discretisation is left: the second difference at i spans the
    // commands Uz(i-1) and Uz(i) while the row holds Uz(i), and z' lags half a sample.
    // Observed K = 0.775 (3.6 % low).
    assert!(rel(k, K) < 0.05, "K = {k}");
}

#[test]
fn central_differences_bias_k_toward_zero_on_noisy_altitude() {
    let data = altitude_flight(1, N, TS, NOISE);
    let f = fit(&["derivative=central"], &data);
    let k = f.value("K").unwrap();
    eprintln!("central, 3 mm noise: K = {k:.4} (true {K})");
    // Errors in variables: the noise of z' (sigma / (sqrt 2 Ts)) attenuates K. Observed 0.540
    // (33 % low; METHODS.md 1 quotes 0.67 for a Savitzky-Golay check on other data).
    assert!(k < 0.9 * K && k > 0.5 * K, "K = {k}");
    assert!(
        f.warnings.iter().any(|w| w.contains("biases K")),
        "{:?}",
        f.warnings
    );
}

#[test]
fn held_gravity_gives_k_and_ku_within_one_percent() {
    let data = altitude_flight(1, N, TS, NOISE);
    let f = fit(&["g=9.744"], &data);
    let (k, ku) = (f.value("K").unwrap(), f.value("Ku").unwrap());
    eprintln!(
        "g held: K = {k:.5} +- {:.5}, Ku = {ku:.7} +- {:.7}",
        f.std("K").unwrap(),
        f.std("Ku").unwrap()
    );
    assert!(rel(k, K) < 0.01, "K = {k}");
    assert!(rel(ku, KU) < 0.01, "Ku = {ku}");
    assert_eq!(f.value("g"), Some(9.744));
    assert_eq!(f.std("g"), None);
    assert_eq!(f.covariance.len(), 2);
}

#[test]
fn fitted_altitude_model_predicts_the_flight() {
    let data = altitude_flight(1, N, TS, NOISE);
    let fitted = LseEstimator
        .fit(&data, &RawParams::new(), &FitContext::default())
        .unwrap();
    let Model::Physical(ph) = &fitted.model else {
        panic!("expected a physical model, got {:?}", fitted.model);
    };
    assert_eq!(ph.template, "altitude");
    assert_eq!(ph.equation, "z'' + K z' = Ku Uz - g");
    assert_eq!(ph.dynamics.den.len(), 3);
    assert!(rel(-ph.forcing, G) < 0.01, "forcing {}", ph.forcing);
    assert_eq!(fitted.estimator, "lse");
    assert_eq!(fitted.estimator_version, 2);
    // Poles of s^2 + K s: 0 and -K.
    let poles = &fitted.diagnostics.poles;
    assert_eq!(poles.len(), 2);
    assert!(poles.iter().any(|p| rel(-p.re, K) < 0.01), "{poles:?}");
    assert!(!fitted.diagnostics.unstable);
    let report = FitReport::assemble(fitted, &data, None).unwrap();
    let m = &report.metrics.estimation;
    eprintln!(
        "report: r2 = {:.6}, fit = {:.2} %, fit_sim = {:?}, mse = {:.3e}, aic = {:.1}",
        m.r2, m.fit_percent, m.fit_percent_sim, m.mse, m.aic
    );
    assert!(m.r2 > 0.99, "r2 = {}", m.r2);
    for v in [m.sse, m.r2, m.fit_percent, m.mse, m.aic, m.fpe, m.bic] {
        assert!(v.is_finite(), "{m:?}");
    }
    assert!(m.fit_percent_sim.is_some_and(f64::is_finite));
}

#[test]
fn svf_matches_the_python_oracle_on_the_same_flight() {
    // Reference: the flight of `altitude_flight(1, 6000, 0.02, 0.003)` written to CSV by the
    // ignored test `dump_flight_for_the_oracle` below, then
    //   /root/.cache/sysid-oracles/bin/python /work/shared/tools/oracle.py flight.csv \
    //       --method altitude --svf-lambda 5 --skip 1.99
    // (scipy lsim of lambda^2 s^k/(s+lambda)^2: z linear between samples, U held; numpy lstsq
    // on the same rows k >= 100): results.altitude.svf_ls.
    // The oracle reports n_used = 5900, as here.
    const ORACLE: [(&str, f64, f64); 3] = [
        ("K", 0.802275088418549, 0.004802883461689916),
        ("Ku", 0.015981453603409537, 6.691455460373653e-05),
        ("g", 9.732729126844243, 0.04074409680711205),
    ];
    let data = altitude_flight(1, N, TS, NOISE);
    let f = fit(&[], &data);
    assert_eq!(f.rows, 5900);
    for (name, want, want_std) in ORACLE {
        let (got, std) = (f.value(name).unwrap(), f.std(name).unwrap());
        assert!(rel(got, want) < 1e-9, "{name}: {got} vs oracle {want}");
        assert!(
            rel(std, want_std) < 1e-6,
            "std {name}: {std} vs oracle {want_std}"
        );
    }
}

#[test]
fn negative_drag_is_an_unstable_model_finding_with_its_time_constant() {
    // K = -0.3: the vertical speed diverges with time constant 1/|K| = 3.33 s (20 s of it).
    let data = altitude_flight_with(3, 1000, TS, NOISE, -0.3, KU, G);
    let f = fit(&[], &data);
    let k = f.value("K").unwrap();
    eprintln!("K = {k:.4}, findings {:?}", f.findings);
    assert!(rel(k, -0.3) < 0.02, "K = {k}");
    assert_eq!(f.findings.len(), 1, "{:?}", f.findings);
    assert_eq!(f.findings[0].code, "unstable_model");
    assert!(
        f.findings[0].message.contains("exp(t / 3.33"),
        "{}",
        f.findings[0].message
    );
    let fitted = LseEstimator
        .fit(&data, &RawParams::new(), &FitContext::default())
        .unwrap();
    assert!(fitted.diagnostics.unstable);
    assert_eq!(fitted.diagnostics.findings, f.findings);
}

#[test]
fn pwm_offset_makes_g_the_intercept_and_the_warning_gives_the_zero_thrust_command() {
    // A command that is 1000 at zero thrust: z'' + K z' = Ku (Uz - 1000) - g, so the fitted
    // constant is g + 1000 Ku = 25.744.
    let data = altitude_flight_with(1, N, TS, NOISE, K, KU, G + 1000.0 * KU);
    let f = fit(&[], &data);
    let g = f.value("g").unwrap();
    assert!(rel(g, G + 1000.0 * KU) < 0.01, "g = {g}");
    assert!(rel(f.value("Ku").unwrap(), KU) < 0.01);
    let w = f
        .warnings
        .iter()
        .find(|w| w.contains("is not gravity"))
        .unwrap_or_else(|| panic!("{:?}", f.warnings));
    eprintln!("{w}");
    // Observed g = 25.714 and U0 = 995.4; the truth is 996.1 = (25.744 - 9.80665) / 0.016,
    // not 1000, because the paper's model took g = 9.744, not standard gravity.
    assert!(w.contains("U0 = (g - 9.80665)/Ku = 995.4"), "{w}");
    assert!(w.contains("accelerometer"), "{w}");
    assert!(f.findings.is_empty(), "{:?}", f.findings);
    // With gravity held there is no intercept to explain.
    assert!(
        fit(&["g=9.81"], &data)
            .warnings
            .iter()
            .all(|w| !w.contains("is not gravity"))
    );
}

#[test]
#[ignore = "writes the CSV the oracle constants above were computed from"]
fn dump_flight_for_the_oracle() {
    let data = altitude_flight(1, N, TS, NOISE);
    write_csv(&data, "/tmp/lse_flight.csv");
}
