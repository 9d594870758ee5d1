//! Bad input: every refusal names what is wrong.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use sysid_core::{Dataset, Error, Estimator, FitContext, RawParams};
use sysid_polynomial::{ArmaxEstimator, ArxEstimator, estimators};

fn fit_err(est: &dyn Estimator, data: &Dataset, params: RawParams) -> Error {
    match est.fit(data, &params, &FitContext::default()) {
        Ok(_) => panic!("fit with {params:?} should fail"),
        Err(e) => e,
    }
}

#[test]
fn registry_lists_arx_armax_and_oe_version_one() {
    let ids: Vec<(String, u32)> = estimators()
        .iter()
        .map(|e| (e.info().id, e.info().version))
        .collect();
    assert_eq!(
        ids,
        [
            ("arx".to_string(), 1),
            ("armax".to_string(), 1),
            ("oe".to_string(), 1)
        ]
    );
}

#[test]
fn constant_input_is_refused_because_it_does_not_excite_the_system() {
    let mut data = table1_data(ROLL, 1);
    data.inputs[0].fill(0.5);
    for est in estimators() {
        for nb in [1, 2] {
            let err = fit_err(est.as_ref(), &data, RawParams::new().with("nb", nb));
            assert!(matches!(err, Error::Data(_)), "{err:?}");
            let msg = err.to_string();
            assert!(
                msg.contains("input `u` does not excite the system"),
                "{}: {msg}",
                est.info().id
            );
        }
    }
}

#[test]
fn input_too_poor_for_the_orders_names_the_regressor() {
    // A square wave of period 4 spans only two lags: u(k-3) = -u(k-1).
    let mut data = table1_data(ROLL, 1);
    for (k, u) in data.inputs[0].iter_mut().enumerate() {
        *u = if k % 4 < 2 { 1.0 } else { -1.0 };
    }
    let err = fit_err(&ArxEstimator, &data, RawParams::new().with("nb", 3));
    let msg = err.to_string();
    assert!(matches!(err, Error::Data(_)), "{err:?}");
    assert!(
        msg.contains("input `u` does not excite the system enough") && msg.contains("`b3`"),
        "{msg}"
    );
}

#[test]
fn too_few_samples_for_the_orders_says_how_many_are_needed() {
    let data = table1_data(ROLL, 1).slice(0, 8).unwrap();
    let err = fit_err(
        &ArmaxEstimator,
        &data,
        RawParams::new().with("na", 2).with("nb", 2).with("nk", 3),
    );
    let msg = err.to_string();
    assert!(matches!(err, Error::Data(_)), "{err:?}");
    // k0 = 4, d = 5: at least 10 samples.
    assert!(
        msg.contains("8 samples are too few") && msg.contains("at least 10"),
        "{msg}"
    );
    let err = fit_err(
        &ArxEstimator,
        &data,
        RawParams::new().with("orders", "auto"),
    );
    assert!(err.to_string().contains("too few"), "{err}");
}

#[test]
fn negative_absurd_and_inconsistent_orders_are_refused_naming_the_key() {
    let cases: Vec<(&dyn Estimator, RawParams, &str)> = vec![
        (&ArxEstimator, RawParams::new().with("na", -1), "na"),
        (&ArxEstimator, RawParams::new().with("na", 101), "na"),
        (&ArxEstimator, RawParams::new().with("nb", "1,-2"), "nb"),
        (&ArxEstimator, RawParams::new().with("nk", 1000), "nk"),
        (&ArxEstimator, RawParams::new().with("nb", 0), "nb"),
        (&ArxEstimator, RawParams::new().with("nb", "1,2,3"), "nb"),
        (&ArxEstimator, RawParams::new().with("na", "two"), "na"),
        (
            &ArxEstimator,
            RawParams::new().with("orders", "auto").with("na", 2),
            "na",
        ),
        (&ArxEstimator, RawParams::new().with("na_max", 3), "na_max"),
        (
            &ArxEstimator,
            RawParams::new().with("orders", "auto").with("na_max", 31),
            "na_max",
        ),
        (
            &ArxEstimator,
            RawParams::new()
                .with("orders", "auto")
                .with("na_max", 20)
                .with("nb_max", 20)
                .with("nk_max", 20),
            "na_max",
        ),
        (
            &ArxEstimator,
            RawParams::new().with("criterion", "aicc"),
            "criterion",
        ),
        (&ArmaxEstimator, RawParams::new().with("nc", 0), "nc"),
        (&ArmaxEstimator, RawParams::new().with("nc", 500), "nc"),
        (&ArmaxEstimator, RawParams::new().with("nb", "0"), "nb"),
        (
            &ArmaxEstimator,
            RawParams::new().with("max_iter", 0),
            "max_iter",
        ),
        (&ArmaxEstimator, RawParams::new().with("tol", -1), "tol"),
        (&ArmaxEstimator, RawParams::new().with("tol", "nan"), "tol"),
        (
            &ArmaxEstimator,
            RawParams::new().with("method", "gn"),
            "method",
        ),
    ];
    for (est, params, key) in cases {
        let err = est
            .check_params(&params, 2)
            .expect_err(&format!("{} {params:?} should be refused", est.info().id));
        assert_eq!(err.field(), Some(key), "{params:?}: {err}");
        assert!(err.to_string().contains(key), "{err}");
    }
}

#[test]
fn unknown_parameter_names_are_refused_naming_the_key() {
    for est in estimators() {
        let err = est
            .check_params(&RawParams::new().with("order", 2), 1)
            .unwrap_err();
        assert_eq!(err.field(), Some("order"));
        let msg = err.to_string();
        assert!(msg.contains("`order`") && msg.contains("nb"), "{msg}");
        // fit refuses it too, before touching the data.
        let data = table1_data(ROLL, 1);
        let err = fit_err(est.as_ref(), &data, RawParams::new().with("nz", 1));
        assert_eq!(err.field(), Some("nz"));
    }
    // arx has no nc.
    let err = ArxEstimator
        .check_params(&RawParams::new().with("nc", 1), 1)
        .unwrap_err();
    assert_eq!(err.field(), Some("nc"));
}

#[test]
fn one_value_applies_to_every_input_and_lists_must_match_the_inputs() {
    ArxEstimator
        .check_params(&RawParams::new().with("nb", 2).with("nk", "1,3"), 2)
        .unwrap();
    let err = ArxEstimator
        .check_params(&RawParams::new().with("nk", "1,3"), 3)
        .unwrap_err();
    assert!(err.to_string().contains("2 values for 3 inputs"), "{err}");
    let err = ArxEstimator.check_params(&RawParams::new(), 0).unwrap_err();
    assert!(err.to_string().contains("at least one input"), "{err}");
}

#[test]
fn cancelled_fits_stop_with_cancelled() {
    let data = table1_data(ROLL, 1);
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let ctx = FitContext::new(flag, None, 0);
    for est in estimators() {
        let err = est.fit(&data, &RawParams::new(), &ctx).unwrap_err();
        assert!(matches!(err, Error::Cancelled), "{err:?}");
    }
}
