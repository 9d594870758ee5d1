//! The altitude template on records simulated from paper 000's identified model (eq. 15,
//! `z'' + 0.804 z' = 0.016 Uz - 9.744`): convergence, agreement with `lse`, the paper's
//! settings, standard errors, and the shape of what the fit returns.
#![allow(clippy::unwrap_used)]

mod common;

use common::{G, K, KU, altitude_record};
use sysid_cia::{Cia, CiaEstimator, CiaParams, FittedCia};
use sysid_core::{Estimator, FitContext, FitReport, Model, RawParams};

fn fit(params: CiaParams, ds: &sysid_core::Dataset) -> FittedCia {
    Cia::new(params.check().unwrap())
        .fit(ds, &FitContext::default())
        .unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn noise_free_record_recovers_eq15_to_a_part_in_ten_thousand() {
    // 120 s at 50 Hz, Uz = hover +- 60 (PRBS, mean hold 1 s); Gamma(0) = 1e6 I so the prior
    // does not bias the estimate (see the paper-settings test for Gamma(0) = 1000 I).
    let ds = altitude_record(0.02, 120.0, 60.0, 50, 0.0, 3);
    let f = fit(CiaParams::altitude().gamma0(1e6), &ds);
    for (name, truth) in [("K", K), ("Ku", KU), ("g", G)] {
        let v = f.value(name).unwrap();
        assert!(rel(v, truth) < 1e-4, "{name}: {v} vs {truth}");
        assert!(f.verdict(name).unwrap().settled, "{name} did not settle");
    }
}

#[test]
fn noisy_records_converge_to_eq15_within_two_percent() {
    // 5 cm barometer-like noise on z; five seeds.
    for seed in 1..=5 {
        let ds = altitude_record(0.02, 120.0, 60.0, 50, 0.05, seed);
        let f = fit(CiaParams::altitude().gamma0(1e6), &ds);
        for (name, truth) in [("K", K), ("Ku", KU), ("g", G)] {
            let v = f.value(name).unwrap();
            assert!(rel(v, truth) < 0.02, "seed {seed}, {name}: {v} vs {truth}");
        }
    }
}

#[test]
fn cia_without_prior_or_forgetting_agrees_with_lse_on_the_same_data() {
    // With alpha -> 0 and Gamma(0)^-1 -> 0 the CIA estimate is the batch least-squares
    // solution of the same filtered regression that `lse` (derivative=svf) solves: the same
    // exact ZOH/FOH filters, the trapezoid rule in time versus a plain sum over the samples,
    // both skipping the first 10/lambda seconds. Measured differences: 7e-10 relative without
    // noise, 1e-5 relative and 0.003 of lse's standard error with noise.
    for (noise, lambda) in [(0.0, 1.0), (0.05, 1.0), (0.1, 2.0)] {
        let ds = altitude_record(0.02, 120.0, 60.0, 50, noise, 3);
        let ctx = FitContext::default();
        let lse = sysid_lse::LseEstimator
            .fit(&ds, &RawParams::new().with("lambda", lambda), &ctx)
            .unwrap();
        let raw = RawParams::new()
            .with("lambda", lambda)
            .with("alpha", 1e-9)
            .with("gamma0", 1e12);
        let cia = CiaEstimator.fit(&ds, &raw, &ctx).unwrap();
        for name in ["K", "Ku", "g"] {
            let a = lse.parameter(name).unwrap();
            let b = cia.parameter(name).unwrap();
            assert!(
                rel(b.value, a.value) < 1e-4,
                "noise {noise}, {name}: cia {} vs lse {}",
                b.value,
                a.value
            );
            if noise > 0.0 {
                let z = (b.value - a.value).abs() / a.std.unwrap();
                assert!(
                    z < 0.02,
                    "noise {noise}, {name}: {z:.3} lse standard errors apart"
                );
            }
        }
    }
}

#[test]
fn cia_without_prior_or_forgetting_matches_the_python_oracles_svf_least_squares() {
    // The record of the noisy case above (seed 3, 5 cm noise, 6001 samples at 50 Hz) written
    // as t,u,y CSV with 17 significant digits and given to the reference implementation:
    //   /root/.cache/sysid-oracles/bin/python ../shared/tools/oracle.py eq15_seed3.csv \
    //       --method altitude --svf-lambda 1 --skip 10
    // results.altitude.svf_ls (scipy lsim of lambda^2 s^k/(s+lambda)^2 with z linear and U
    // held, z - z(0), numpy lstsq from t = 10 s):
    const ORACLE: [(&str, f64, f64); 3] = [
        ("K", 0.8035505492222725, 0.002626402977578689),
        ("Ku", 0.01600014652831435, 4.237594693142263e-05),
        ("g", 9.744065353734815, 0.025828883796595228),
    ];
    let ds = altitude_record(0.02, 120.0, 60.0, 50, 0.05, 3);
    let f = fit(
        CiaParams::altitude().lambda(1.0).alpha(1e-9).gamma0(1e12),
        &ds,
    );
    for (name, value, std) in ORACLE {
        let v = f.value(name).unwrap();
        assert!(rel(v, value) < 1e-4, "{name}: {v} vs oracle {value}");
        assert!(
            (v - value).abs() < 0.02 * std,
            "{name}: {v} vs oracle {value}"
        );
    }
}

#[test]
fn papers_settings_let_g_and_ku_settle_and_k_tends_to_settle_last() {
    // Paper 000's settings (alpha = 0.001, Gamma(0) = 1000 I, rho(0) = 0 with the estimator
    // running from t = 0) on 120 s of noisy altitude (20 cm noise, Uz = hover +- 60, mean hold
    // 1 s), lambda = 1 rad/s, twenty seeds. What we observe, and assert:
    // - Ku and g settle (within 5 % of their final values over the last quarter) in every
    //   seed, as in the paper's figures 4 and 6;
    // - K settles last in most seeds (15 of 20 measured; paper figure 5), by 1.7 s on average:
    //   a tendency, not a rule. With Gamma(0) = 1000 I all three estimates start shrunk toward
    //   0 by a common factor (the prior's pull along the poorly excited Ku/g direction, Uz
    //   staying near hover) and grow together as information accumulates; the noise on z,
    //   which reaches K's regressor (the filtered velocity), adds K's own wander on top;
    // - the final values are within 10 % of eq. 15 (measured: within 4.3 %; the shrinkage has
    //   not quite faded, and the fit warns that Gamma(0) still pulls the estimates by ~1 %).
    let seeds = 20;
    let mut k_last = 0;
    let mut lead = 0.0;
    for seed in 1..=seeds {
        let ds = altitude_record(0.02, 120.0, 60.0, 50, 0.2, seed);
        let f = fit(CiaParams::altitude().lambda(1.0).warmup(0.0), &ds);
        let (k, ku, g) = (
            f.verdict("K").unwrap(),
            f.verdict("Ku").unwrap(),
            f.verdict("g").unwrap(),
        );
        assert!(ku.settled && g.settled, "seed {seed}: {ku:?} {g:?}");
        let others = ku.settling_time.max(g.settling_time);
        if k.settling_time > others {
            k_last += 1;
        }
        lead += k.settling_time - others;
        for (name, truth) in [("K", K), ("Ku", KU), ("g", G)] {
            let v = f.value(name).unwrap();
            assert!(rel(v, truth) < 0.10, "seed {seed}, {name}: {v} vs {truth}");
        }
    }
    let mean_lead = lead / seeds as f64;
    assert!(
        k_last >= 13,
        "K settled last in only {k_last} of {seeds} seeds"
    );
    assert!(
        mean_lead > 0.5,
        "K settles last by {mean_lead:.2} s on average"
    );
}

#[test]
fn papers_initial_gain_with_a_fast_filter_leaves_a_warning_about_the_prior() {
    // lambda = 5 makes the regressors 25 times smaller than lambda = 1: Gamma(0)^-1 = 1e-3 I
    // then dominates the Ku/g direction and shrinks every estimate (to about a fifth here).
    let ds = altitude_record(0.02, 120.0, 40.0, 25, 0.05, 1);
    let f = fit(CiaParams::altitude().lambda(5.0), &ds);
    assert!(f.value("g").unwrap() < 0.5 * G);
    assert!(
        f.prior_shift.iter().all(|s| s.unwrap() > 0.5),
        "{:?}",
        f.prior_shift
    );
    assert!(
        f.warnings.iter().any(|w| w.contains("pulls `g` toward 0")),
        "{:?}",
        f.warnings
    );
}

#[test]
fn standard_errors_match_the_spread_over_noise_seeds() {
    // 30 seeds of 20 cm noise; the batch-means standard error should match the observed
    // spread of the estimates (measured ratio spread/reported: 0.83 here; 0.77-0.79 at
    // lambda = 2, 0.61-0.67 at lambda = 5, 0.95-0.98 at lambda = 0.5: slightly conservative).
    let runs: Vec<FittedCia> = (0..30)
        .map(|seed| {
            let ds = altitude_record(0.02, 120.0, 60.0, 100, 0.2, 100 + seed);
            fit(CiaParams::altitude().gamma0(1e9), &ds)
        })
        .collect();
    for (i, name) in ["K", "Ku", "g"].iter().enumerate() {
        let v: Vec<f64> = runs.iter().map(|f| f.values[i]).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let spread =
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
        let reported = runs.iter().map(|f| f.std[i].unwrap()).sum::<f64>() / runs.len() as f64;
        let ratio = spread / reported;
        assert!(
            (0.6..1.5).contains(&ratio),
            "{name}: spread {spread:.3e}, reported {reported:.3e}"
        );
    }
}

#[test]
fn fit_returns_the_altitude_model_trajectories_and_verdicts() {
    let ds = altitude_record(0.01, 200.0, 60.0, 100, 0.05, 9);
    assert!(ds.len() > 2000);
    let raw = RawParams::new().with("gamma0", 1e6);
    let fm = CiaEstimator.fit(&ds, &raw, &FitContext::default()).unwrap();
    assert_eq!((fm.estimator.as_str(), fm.estimator_version), ("cia", 1));
    let (k, ku, g) = (
        fm.parameter("K").unwrap().value,
        fm.parameter("Ku").unwrap().value,
        fm.parameter("g").unwrap().value,
    );
    let Model::Physical(ph) = &fm.model else {
        panic!("expected a physical model, got {:?}", fm.model);
    };
    assert_eq!(ph.template, "altitude");
    assert_eq!(ph.dynamics.num, vec![vec![ku]]);
    assert_eq!(ph.dynamics.den, vec![1.0, k, 0.0]);
    assert_eq!(ph.forcing, -g);
    assert!(fm.parameters.iter().all(|p| p.std.is_some_and(|s| s > 0.0)));
    // Poles 0 and -K; a pole at the origin is not unstable.
    assert!(!fm.diagnostics.unstable);
    assert!(fm.diagnostics.poles.iter().any(|p| (p.re + k).abs() < 1e-9));
    assert_eq!(fm.diagnostics.converged, Some(true));
    // Trajectories: at most 2000 points, from the first to the last sample.
    let tr = &fm.series["trajectories"];
    let t = tr["t"].as_array().unwrap();
    assert_eq!(t.len(), 2000);
    assert_eq!(t[0].as_f64().unwrap(), ds.time(0));
    assert!((t[1999].as_f64().unwrap() - ds.end()).abs() < 1e-9);
    for name in ["K", "Ku", "g"] {
        let v = tr[name].as_array().unwrap();
        assert_eq!(v.len(), 2000);
        assert_eq!(v[1999].as_f64().unwrap(), fm.parameter(name).unwrap().value);
    }
    let conv = fm.diagnostics.extra["convergence"].as_array().unwrap();
    assert_eq!(conv.len(), 3);
    assert_eq!(conv[0]["parameter"], "K");
    assert_eq!(conv[0]["settled"], true);
    assert_eq!(conv[0]["band"], 0.05);
    // Core can simulate the model and score it: the simulated altitude follows the record.
    let report = FitReport::assemble(fm, &ds, None).unwrap();
    let fit_sim = report.metrics.estimation.fit_percent_sim.unwrap();
    assert!(fit_sim > 90.0, "simulation fit {fit_sim:.1} %");
    serde_json::to_string(&report).unwrap();
}

#[test]
fn an_unsettled_parameter_is_reported_with_a_warning() {
    // A 0.2 % band over the last half of a noisy, short record: nothing settles that tightly.
    let ds = altitude_record(0.02, 60.0, 40.0, 25, 0.3, 4);
    let raw = RawParams::new()
        .with("settle_band", 0.002)
        .with("settle_window", 0.5);
    let fm = CiaEstimator.fit(&ds, &raw, &FitContext::default()).unwrap();
    assert_eq!(fm.diagnostics.converged, Some(false));
    let conv = fm.diagnostics.extra["convergence"].as_array().unwrap();
    for c in conv {
        if c["settled"] == false {
            let name = c["parameter"].as_str().unwrap();
            assert!(
                fm.diagnostics
                    .warnings
                    .iter()
                    .any(|w| w.contains(&format!("`{name}` did not settle"))),
                "{:?}",
                fm.diagnostics.warnings
            );
        }
    }
    assert!(
        fm.diagnostics
            .warnings
            .iter()
            .any(|w| w.contains("K converges poorly"))
    );
}
