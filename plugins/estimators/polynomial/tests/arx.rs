//! ARX: accuracy against an independent QR reference, the unstable altitude pole, order
//! search and several inputs.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use sysid_core::signal::Rng;
use sysid_core::{Dataset, Estimator, FitContext, Model, RawParams};
use sysid_polynomial::{Arx, ArxEstimator, ArxParams, Criterion, OrderSearch};

// Reference: `SYSID_DUMP_DIR=/tmp/poly-oracle cargo test -p sysid-polynomial --test dump_data
// -- --ignored`, then
// /root/.cache/sysid-oracles/bin/python /work/shared/tools/oracle.py /tmp/poly-oracle/altitude.csv \
//     --method arx --na 2 --nb 1 --nk 3 --backends numpy_ls
// (numpy.linalg.lstsq on rows k0=3..1999; std via QR of the column-scaled regressor).
const ALT_A: [f64; 2] = [-1.6702899726193607, 0.667151960516826];
const ALT_B3: f64 = 0.012215216295067817;
const ALT_STD: [f64; 3] = [
    0.01069296073643528,
    0.010791951440670801,
    0.0002201975881776962,
];
const ALT_LOSS_V: f64 = 9.661484151386934e-05;
const ALT_POLE: f64 = 1.009257558059598;
// Checksums of the record the constants belong to (numpy on the same CSV: y.sum(), u.sum()).
const ALT_SUM_Y: f64 = -5043730680.865511;
const ALT_SUM_U: f64 = 60.0;

#[test]
fn altitude_arx_matches_numpy_qr_reference_and_reports_the_unstable_pole() {
    let data = table1_data(ALTITUDE, 3);
    let sum_y: f64 = data.output.iter().sum();
    let sum_u: f64 = data.inputs[0].iter().sum();
    assert!(
        rel(sum_y, ALT_SUM_Y) < 1e-12,
        "the simulated record changed (sum y = {sum_y}): regenerate the oracle constants"
    );
    assert_eq!(sum_u, ALT_SUM_U);

    let params = RawParams::new().with("na", 2).with("nb", 1).with("nk", 3);
    let fit = ArxEstimator
        .fit(&data, &params, &FitContext::default())
        .unwrap();
    let got: Vec<f64> = ["a1", "a2", "b3"]
        .iter()
        .map(|n| fit.parameter(n).unwrap().value)
        .collect();
    let want = [ALT_A[0], ALT_A[1], ALT_B3];
    for i in 0..3 {
        eprintln!(
            "altitude ARX parameter {i}: {:.17} vs numpy {:.17} (relative {:.1e}), std relative {:.1e}",
            got[i],
            want[i],
            rel(got[i], want[i]),
            rel(fit.parameters[i].std.unwrap(), ALT_STD[i])
        );
        assert!(
            rel(got[i], want[i]) < 1e-6,
            "parameter {i}: {} vs numpy {}",
            got[i],
            want[i]
        );
        let std = fit.parameters[i].std.unwrap();
        assert!(
            rel(std, ALT_STD[i]) < 1e-6,
            "std {i}: {std} vs {}",
            ALT_STD[i]
        );
    }
    let d = &fit.diagnostics;
    assert!(d.unstable, "the pole at 1.00926 must be reported");
    let max_pole = d.poles.iter().map(|p| p.abs()).fold(0.0, f64::max);
    assert!(rel(max_pole, ALT_POLE) < 1e-8, "pole {max_pole}");
    assert!(
        d.warnings.iter().any(|w| w.contains("unstable")),
        "{:?}",
        d.warnings
    );
    let cond = d.condition_number.unwrap();
    eprintln!("altitude ARX: condition number of the scaled regressor {cond:.3e}");
    assert!(cond > 1e3, "{cond}");
    let rows = d.extra["rows"].as_u64().unwrap() as f64;
    let noise = d.extra["noise_variance"].as_f64().unwrap();
    assert!(rel(noise * (rows - 3.0) / rows, ALT_LOSS_V) < 1e-6);
    match &fit.model {
        Model::Polynomial(p) => {
            assert_eq!(p.a.len(), 3);
            assert_eq!(p.b, vec![vec![0.0, 0.0, 0.0, got[2]]]);
            assert_eq!(p.c, vec![1.0]);
            assert_eq!(p.nk, vec![3]);
            assert_eq!(p.k0(), 3);
        }
        other => panic!("expected a polynomial, got {other:?}"),
    }
}

/// y(k) = 1.5 y(k-1) - 0.7 y(k-2) + 1.0 u(k-1) + 0.5 u(k-2) + e(k)
fn arx221_data(seed: u64, n: usize, noise: f64) -> Dataset {
    let mut rng = Rng::new(seed);
    let u = rng.prbs(n, 1.0, 1);
    let e = rng.white(n, noise);
    let y = simulate(
        &[1.0, -1.5, 0.7],
        &[vec![0.0, 1.0, 0.5]],
        &[1.0],
        std::slice::from_ref(&u),
        &e,
    );
    Dataset::new(0.01, vec![u], y, vec!["u".into()], "y".into()).unwrap()
}

#[test]
fn orders_auto_picks_the_true_orders_of_arx221_data() {
    let data = arx221_data(5, 2000, 0.1);
    for criterion in ["aic", "bic", "fpe"] {
        let params = RawParams::new()
            .with("orders", "auto")
            .with("criterion", criterion);
        let fit = ArxEstimator
            .fit(&data, &params, &FitContext::default())
            .unwrap();
        let names: Vec<&str> = fit.parameters.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["a1", "a2", "b1", "b2"], "criterion {criterion}");
        let table = fit.diagnostics.extra["order_search"].as_array().unwrap();
        assert_eq!(table.len(), 4 * 4 * 4);
        let best = table
            .iter()
            .filter_map(|r| r["criterion"].as_f64().map(|c| (c, r)))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap()
            .1;
        assert_eq!(
            (
                best["na"].as_u64(),
                best["nb"].as_u64(),
                best["nk"].as_u64()
            ),
            (Some(2), Some(2), Some(1))
        );
        assert_eq!(fit.diagnostics.extra["order_criterion"], criterion);
        let a1 = fit.parameter("a1").unwrap();
        assert!((a1.value + 1.5).abs() < 3.0 * a1.std.unwrap());
    }
}

#[test]
fn order_search_compares_candidates_on_the_same_rows() {
    // With k0 of the largest candidate for everyone, a larger model can never have a larger
    // loss than a nested smaller one.
    let data = arx221_data(6, 600, 0.1);
    let search = OrderSearch {
        na_max: 3,
        nb_max: 3,
        nk_max: 2,
        criterion: Criterion::Aic,
    };
    let fitted = Arx::new(ArxParams::new().search(search).check(1).unwrap())
        .fit(&data, &FitContext::default())
        .unwrap();
    let (_, table) = fitted.order_search.unwrap();
    let loss = |na, nb, nk| {
        table
            .iter()
            .find(|c| c.na == na && c.nb == nb && c.nk == nk)
            .unwrap()
            .loss
            .unwrap()
    };
    assert!(loss(3, 2, 1) <= loss(2, 2, 1) * (1.0 + 1e-12));
    assert!(loss(2, 3, 1) <= loss(2, 2, 1) * (1.0 + 1e-12));
    // nk=1, nb=3 spans the lags of nk=2, nb=2.
    assert!(loss(2, 3, 1) <= loss(2, 2, 2) * (1.0 + 1e-12));
}

#[test]
fn multi_input_arx_recovers_two_inputs_with_different_nb_and_nk() {
    // y(k) = 1.2 y(k-1) - 0.5 y(k-2) + 0.8 u1(k-1) + 0.3 u1(k-2) - 0.6 u2(k-3) + e(k)
    let n = 3000;
    let mut rng = Rng::new(21);
    let u1 = rng.prbs(n, 1.0, 1);
    let u2 = rng.prbs(n, 2.0, 2);
    let e = rng.white(n, 0.05);
    let inputs = vec![u1, u2];
    let y = simulate(
        &[1.0, -1.2, 0.5],
        &[vec![0.0, 0.8, 0.3], vec![0.0, 0.0, 0.0, -0.6]],
        &[1.0],
        &inputs,
        &e,
    );
    let data = Dataset::new(
        0.02,
        inputs,
        y,
        vec!["roll_cmd".into(), "pitch_cmd".into()],
        "rate".into(),
    )
    .unwrap();
    let params = RawParams::new()
        .with("na", 2)
        .with("nb", "2,1")
        .with("nk", "1,3");
    ArxEstimator.check_params(&params, 2).unwrap();
    let fit = ArxEstimator
        .fit(&data, &params, &FitContext::default())
        .unwrap();
    let truth = [
        ("a1", -1.2),
        ("a2", 0.5),
        ("b1[roll_cmd]", 0.8),
        ("b2[roll_cmd]", 0.3),
        ("b3[pitch_cmd]", -0.6),
    ];
    assert_eq!(fit.parameters.len(), truth.len());
    for (name, value) in truth {
        let p = fit.parameter(name).unwrap_or_else(|| panic!("no {name}"));
        let z = (p.value - value) / p.std.unwrap();
        eprintln!("{name}: {:.5} (truth {value}, {z:+.2} sigma)", p.value);
        assert!(z.abs() < 3.0, "{name}: {} vs {value}", p.value);
    }
    match &fit.model {
        Model::Polynomial(p) => {
            assert_eq!(p.b.len(), 2);
            assert_eq!(p.b[0].len(), 3);
            assert_eq!(&p.b[1][..3], &[0.0, 0.0, 0.0]);
            assert_eq!(p.nk, vec![1, 3]);
        }
        other => panic!("expected a polynomial, got {other:?}"),
    }
}

#[test]
fn noise_free_arx_data_give_the_exact_parameters() {
    let data = arx221_data(8, 400, 0.0);
    let fit = Arx::new(ArxParams::new().check(1).unwrap())
        .fit(&data, &FitContext::default())
        .unwrap();
    let want = [-1.5, 0.7, 1.0, 0.5];
    for (got, want) in fit.solution.theta.iter().zip(want) {
        assert!((got - want).abs() < 1e-10, "{got} vs {want}");
    }
}
