//! ARMAX on the roll and pitch models of paper 003 Table 1, and the residual tests that tell
//! ARX from ARMAX.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use sysid_core::{Estimator, FitContext, FitReport, FittedModel, RawParams};
use sysid_polynomial::{ArmaxEstimator, ArxEstimator};

fn armax(data: &sysid_core::Dataset, method: &str) -> FittedModel {
    let params = RawParams::new()
        .with("na", 2)
        .with("nb", 1)
        .with("nc", 1)
        .with("nk", 3)
        .with("method", method);
    ArmaxEstimator
        .fit(data, &params, &FitContext::default())
        .unwrap()
}

fn truth(m: Table1) -> [(&'static str, f64); 4] {
    [("a1", m.a1), ("a2", m.a2), ("b3", m.b3), ("c1", m.c1)]
}

/// Prints and returns the largest |estimate - truth| / std.
fn sigma_errors(label: &str, fit: &FittedModel, m: Table1) -> f64 {
    let mut worst: f64 = 0.0;
    for (name, value) in truth(m) {
        let Some(p) = fit.parameter(name) else {
            eprintln!("{label}: {name} not estimated (truth {value})");
            continue;
        };
        let z = (p.value - value) / p.std.unwrap();
        eprintln!(
            "{label}: {name} = {:.6} +- {:.6} (truth {value}, {z:+.2} sigma)",
            p.value,
            p.std.unwrap()
        );
        worst = worst.max(z.abs());
    }
    worst
}

#[test]
fn armax_recovers_roll_and_pitch_models_within_three_sigma_by_els_and_pem() {
    for (label, model, seed) in [("roll", ROLL, 1), ("pitch", PITCH, 2)] {
        let data = table1_data(model, seed);
        for method in ["els", "pem"] {
            let fit = armax(&data, method);
            let tag = format!("{label} {method}");
            let worst = sigma_errors(&tag, &fit, model);
            assert!(worst < 3.0, "{tag}: a parameter is {worst:.2} sigma off");
            let d = &fit.diagnostics;
            eprintln!(
                "{tag}: converged {:?} after {:?} iterations, loss {}",
                d.converged, d.iterations, d.extra["loss"]
            );
            assert_eq!(d.converged, Some(true), "{tag}");
            assert!(!d.unstable, "{tag}");
            assert_eq!(d.extra["method"], method);
        }
    }
}

// Reference: /root/.cache/sysid-oracles/bin/python /work/shared/tools/oracle.py
// /tmp/poly-oracle/roll.csv --method armax --na 2 --nb 1 --nc 1 --nk 3 --backends numpy_els,numpy_pem
// (CSV from the dump_data test). numpy_els iterates the same ELS recursion to max|dtheta| < 1e-12;
// numpy_pem is scipy least_squares(lm) with filters started at k=0 (ours start at k0), so it is
// compared only to 1e-3 relative.
const ROLL_ELS: [f64; 4] = [
    -1.4730876635838,
    0.586981462990119,
    0.03723800450891499,
    0.13788212765915261,
];
const ROLL_PEM: [f64; 4] = [
    -1.4724111592266609,
    0.5862640894162487,
    0.037261428880794145,
    0.1403233675451748,
];

#[test]
fn roll_els_and_pem_agree_with_the_numpy_oracle() {
    let data = table1_data(ROLL, 1);
    let params = RawParams::new()
        .with("na", 2)
        .with("nb", 1)
        .with("nk", 3)
        .with("tol", "1e-12");
    for (method, want, tol) in [("els", ROLL_ELS, 1e-8), ("pem", ROLL_PEM, 1e-3)] {
        let fit = ArmaxEstimator
            .fit(
                &data,
                &params.clone().with("method", method),
                &FitContext::default(),
            )
            .unwrap();
        for (p, w) in fit.parameters.iter().zip(want) {
            eprintln!(
                "roll {method} {}: {:.12} vs oracle {w:.12}",
                p.name, p.value
            );
            assert!(
                rel(p.value, w) < tol,
                "{method} {}: {} vs {w}",
                p.name,
                p.value
            );
        }
    }
}

#[test]
fn arx_fails_the_whiteness_test_on_roll_data_where_armax_passes() {
    let data = table1_data(ROLL, 1);
    let arx_params = RawParams::new().with("na", 2).with("nb", 1).with("nk", 3);
    let arx = ArxEstimator
        .fit(&data, &arx_params, &FitContext::default())
        .unwrap();
    let armax = armax(&data, "pem");
    sigma_errors("roll arx", &arx, ROLL);
    sigma_errors("roll armax", &armax, ROLL);
    let arx_report = FitReport::assemble(arx, &data, None).unwrap();
    let armax_report = FitReport::assemble(armax, &data, None).unwrap();
    let ra = arx_report.residuals.unwrap();
    let rm = armax_report.residuals.unwrap();
    for (label, r) in [("arx", &ra), ("armax", &rm)] {
        eprintln!(
            "roll {label}: whiteness {} (Ljung-Box Q {:.1} vs {:.1}, r_e(1) {:+.3}, {} lags \
             outside +-{:.3}); cross-correlation with u {} (S {:.1} vs {:.1})",
            if r.autocorr_ok { "passes" } else { "fails" },
            r.ljung_box_q,
            r.ljung_box_limit,
            r.autocorr[0],
            r.autocorr_exceed,
            r.bound_95,
            if r.crosscorr_ok { "passes" } else { "fails" },
            r.crosscorr_stat[0],
            r.crosscorr_limit
        );
    }
    assert!(
        !ra.autocorr_ok,
        "ARX residuals of roll data should not be white"
    );
    assert!(
        rm.autocorr_ok,
        "ARMAX residuals of roll data should be white"
    );
}

#[test]
fn armax_on_the_exploding_altitude_record_succeeds_and_reports_the_unstable_pole() {
    let data = table1_data(ALTITUDE, 3);
    for method in ["els", "pem"] {
        let fit = armax(&data, method);
        let d = &fit.diagnostics;
        let max_pole = d.poles.iter().map(|p| p.abs()).fold(0.0, f64::max);
        eprintln!(
            "altitude {method}: largest pole {max_pole:.6}, converged {:?} in {:?}, warnings {:?}",
            d.converged, d.iterations, d.warnings
        );
        assert!(d.unstable, "{method}");
        assert!((max_pole - 1.00926).abs() < 1e-4, "{method}: {max_pole}");
        let b3 = fit.parameter("b3").unwrap();
        assert!(
            (b3.value - ALTITUDE.b3).abs() < 3.0 * b3.std.unwrap(),
            "{method}"
        );
    }
}
