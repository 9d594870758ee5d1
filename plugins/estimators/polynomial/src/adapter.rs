//! The [`Estimator`] adapters: raw `KEY=VALUE` parameters to typed ones, and back out as a
//! [`FittedModel`].

use sysid_core::{
    Dataset, Error, Estimator, EstimatorInfo, FitContext, FittedModel, ParamKind, ParamSpec,
    RawParams, Result,
};

use crate::armax::{ARMAX_ID, ARMAX_VERSION, Armax, ArmaxMethod, ArmaxParams, MAX_ITER};
use crate::arx::{ARX_ID, ARX_VERSION, Arx, ArxParams, Criterion, MAX_SEARCH_ORDER, OrderSearch};
use crate::oe::{MAX_ITER as OE_MAX_ITER, OE_ID, OE_VERSION, Oe, OeParams};
use crate::orders::MAX_ORDER;

const ORDER_MAX: i64 = MAX_ORDER as i64;
const SEARCH_MAX: i64 = MAX_SEARCH_ORDER as i64;

fn int(min: i64, max: i64) -> ParamKind {
    ParamKind::Int { min, max }
}

fn int_list(min: i64, max: i64) -> ParamKind {
    ParamKind::IntList { min, max }
}

fn choice(options: &[&str]) -> ParamKind {
    ParamKind::Choice {
        options: options.iter().map(|s| s.to_string()).collect(),
    }
}

/// The parameter table of `arx`.
pub fn arx_specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::new(
            "na",
            Some("2"),
            int(0, ORDER_MAX),
            "order of A (output lags)",
        ),
        ParamSpec::new(
            "nb",
            Some("2"),
            int_list(0, ORDER_MAX),
            "B coefficients per input: one value for all inputs or a comma list in input order",
        ),
        ParamSpec::new(
            "nk",
            Some("1"),
            int_list(0, ORDER_MAX),
            "input delay in samples: one value for all inputs or a comma list in input order",
        ),
        ParamSpec::new(
            "orders",
            Some("fixed"),
            choice(&["fixed", "auto"]),
            "`auto` picks na, nb, nk by a grid search (MATLAB arxstruc/selstruc)",
        ),
        ParamSpec::new(
            "na_max",
            Some("4"),
            int(1, SEARCH_MAX),
            "orders=auto: na is searched over 1..=na_max",
        ),
        ParamSpec::new(
            "nb_max",
            Some("4"),
            int(1, SEARCH_MAX),
            "orders=auto: nb (the same for every input) is searched over 1..=nb_max",
        ),
        ParamSpec::new(
            "nk_max",
            Some("4"),
            int(1, SEARCH_MAX),
            "orders=auto: nk (the same for every input) is searched over 1..=nk_max",
        ),
        ParamSpec::new(
            "criterion",
            Some("aic"),
            choice(&["aic", "fpe", "bic"]),
            "orders=auto: the information criterion minimised",
        ),
    ]
}

/// The parameter table of `armax`.
pub fn armax_specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::new(
            "na",
            Some("2"),
            int(0, ORDER_MAX),
            "order of A (output lags)",
        ),
        ParamSpec::new(
            "nb",
            Some("2"),
            int_list(0, ORDER_MAX),
            "B coefficients per input: one value for all inputs or a comma list in input order",
        ),
        ParamSpec::new(
            "nc",
            Some("1"),
            int(1, ORDER_MAX),
            "order of C (noise lags)",
        ),
        ParamSpec::new(
            "nk",
            Some("1"),
            int_list(0, ORDER_MAX),
            "input delay in samples: one value for all inputs or a comma list in input order",
        ),
        ParamSpec::new(
            "method",
            Some("els"),
            choice(&["els", "pem"]),
            "extended least squares, or prediction error (Gauss-Newton/Levenberg-Marquardt \
             started from ELS)",
        ),
        ParamSpec::new(
            "max_iter",
            Some("100"),
            int(1, MAX_ITER as i64),
            "iteration limit",
        ),
        ParamSpec::new(
            "tol",
            Some("1e-8"),
            ParamKind::Float {
                min: 0.0,
                max: 0.999_999,
            },
            "relative parameter change that stops the iteration",
        ),
    ]
}

/// The parameter table of `oe`.
pub fn oe_specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::new(
            "nb",
            Some("2"),
            int_list(0, ORDER_MAX),
            "B coefficients per input: one value for all inputs or a comma list in input order",
        ),
        ParamSpec::new(
            "nf",
            Some("2"),
            int(0, ORDER_MAX),
            "order of F (the denominator shared by every input)",
        ),
        ParamSpec::new(
            "nk",
            Some("1"),
            int_list(0, ORDER_MAX),
            "input delay in samples: one value for all inputs or a comma list in input order",
        ),
        ParamSpec::new(
            "max_iter",
            Some("100"),
            int(1, OE_MAX_ITER as i64),
            "Levenberg-Marquardt step limit",
        ),
        ParamSpec::new(
            "tol",
            Some("1e-8"),
            ParamKind::Float {
                min: 0.0,
                max: 0.999_999,
            },
            "relative parameter change that stops the iteration",
        ),
    ]
}

/// `OeParams` from raw parameters.
pub fn oe_params_from_raw(raw: &RawParams) -> Result<OeParams> {
    raw.check_against(OE_ID, &oe_specs())?;
    let mut p = OeParams::default();
    if let Some(v) = raw.usize_list("nb", MAX_ORDER)? {
        p.nb = v;
    }
    if let Some(v) = raw.usize("nf", MAX_ORDER)? {
        p.nf = v;
    }
    if let Some(v) = raw.usize_list("nk", MAX_ORDER)? {
        p.nk = v;
    }
    if let Some(v) = raw.usize("max_iter", OE_MAX_ITER)? {
        p.max_iter = v;
    }
    if let Some(v) = raw.float("tol", 0.0, 0.999_999)? {
        p.tol = v;
    }
    Ok(p)
}

/// `ArxParams` from raw parameters (keys and ranges already checked against the specs).
pub fn arx_params_from_raw(raw: &RawParams) -> Result<ArxParams> {
    raw.check_against(ARX_ID, &arx_specs())?;
    let mut p = ArxParams::default();
    let auto = raw.choice("orders", &["fixed", "auto"])?.as_deref() == Some("auto");
    let fixed_keys = ["na", "nb", "nk"];
    let search_keys = ["na_max", "nb_max", "nk_max", "criterion"];
    if auto {
        if let Some(k) = fixed_keys.iter().find(|k| raw.get(k).is_some()) {
            return Err(Error::param(
                *k,
                format!(
                    "`{k}` fixes an order but orders=auto searches them; drop `{k}` or give \
                     `{k}_max` to bound the search"
                ),
            ));
        }
        let mut s = OrderSearch::default();
        if let Some(v) = raw.usize("na_max", MAX_SEARCH_ORDER)? {
            s.na_max = v;
        }
        if let Some(v) = raw.usize("nb_max", MAX_SEARCH_ORDER)? {
            s.nb_max = v;
        }
        if let Some(v) = raw.usize("nk_max", MAX_SEARCH_ORDER)? {
            s.nk_max = v;
        }
        s.criterion = match raw.choice("criterion", &["aic", "fpe", "bic"])?.as_deref() {
            Some("fpe") => Criterion::Fpe,
            Some("bic") => Criterion::Bic,
            _ => Criterion::Aic,
        };
        p.search = Some(s);
    } else {
        if let Some(k) = search_keys.iter().find(|k| raw.get(k).is_some()) {
            return Err(Error::param(
                *k,
                format!("`{k}` only applies with orders=auto; drop it or add orders=auto"),
            ));
        }
        if let Some(v) = raw.usize("na", MAX_ORDER)? {
            p.na = v;
        }
        if let Some(v) = raw.usize_list("nb", MAX_ORDER)? {
            p.nb = v;
        }
        if let Some(v) = raw.usize_list("nk", MAX_ORDER)? {
            p.nk = v;
        }
    }
    Ok(p)
}

/// `ArmaxParams` from raw parameters.
pub fn armax_params_from_raw(raw: &RawParams) -> Result<ArmaxParams> {
    raw.check_against(ARMAX_ID, &armax_specs())?;
    let mut p = ArmaxParams::default();
    if let Some(v) = raw.usize("na", MAX_ORDER)? {
        p.na = v;
    }
    if let Some(v) = raw.usize_list("nb", MAX_ORDER)? {
        p.nb = v;
    }
    if let Some(v) = raw.usize("nc", MAX_ORDER)? {
        p.nc = v;
    }
    if let Some(v) = raw.usize_list("nk", MAX_ORDER)? {
        p.nk = v;
    }
    if let Some(m) = raw.choice("method", &["els", "pem"])? {
        p.method = if m == "pem" {
            ArmaxMethod::Pem
        } else {
            ArmaxMethod::Els
        };
    }
    if let Some(v) = raw.usize("max_iter", MAX_ITER)? {
        p.max_iter = v;
    }
    if let Some(v) = raw.float("tol", 0.0, 0.999_999)? {
        p.tol = v;
    }
    Ok(p)
}

/// The `arx` estimator on raw parameters (adapter of [`ArxParams`] / [`Arx`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct ArxEstimator;

impl Estimator for ArxEstimator {
    fn info(&self) -> EstimatorInfo {
        EstimatorInfo {
            id: ARX_ID.to_string(),
            version: ARX_VERSION,
            summary: "ARX polynomial model by QR least squares, optional order search \
                      (A y = B u + e)"
                .to_string(),
            params: arx_specs(),
        }
    }

    fn check_params(&self, params: &RawParams, n_inputs: usize) -> Result<()> {
        arx_params_from_raw(params)?.check(n_inputs).map(|_| ())
    }

    fn fit(&self, data: &Dataset, params: &RawParams, ctx: &FitContext) -> Result<FittedModel> {
        let checked = arx_params_from_raw(params)?.check(data.n_inputs())?;
        Ok(Arx::new(checked).fit(data, ctx)?.into_fitted_model())
    }

    fn uses_reference(&self) -> bool {
        true
    }
}

/// The `armax` estimator on raw parameters (adapter of [`ArmaxParams`] / [`Armax`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct ArmaxEstimator;

impl Estimator for ArmaxEstimator {
    fn info(&self) -> EstimatorInfo {
        EstimatorInfo {
            id: ARMAX_ID.to_string(),
            version: ARMAX_VERSION,
            summary: "ARMAX polynomial model by extended least squares or prediction error \
                      (A y = B u + C e)"
                .to_string(),
            params: armax_specs(),
        }
    }

    fn check_params(&self, params: &RawParams, n_inputs: usize) -> Result<()> {
        armax_params_from_raw(params)?.check(n_inputs).map(|_| ())
    }

    fn fit(&self, data: &Dataset, params: &RawParams, ctx: &FitContext) -> Result<FittedModel> {
        let checked = armax_params_from_raw(params)?.check(data.n_inputs())?;
        Ok(Armax::new(checked).fit(data, ctx)?.into_fitted_model())
    }
}

/// The `oe` estimator on raw parameters (adapter of [`OeParams`] / [`Oe`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct OeEstimator;

impl Estimator for OeEstimator {
    fn info(&self) -> EstimatorInfo {
        EstimatorInfo {
            id: OE_ID.to_string(),
            version: OE_VERSION,
            summary: "output-error polynomial model by Levenberg-Marquardt on the simulation \
                      error, F kept stable (y = B/F u + e)"
                .to_string(),
            params: oe_specs(),
        }
    }

    fn check_params(&self, params: &RawParams, n_inputs: usize) -> Result<()> {
        oe_params_from_raw(params)?.check(n_inputs).map(|_| ())
    }

    fn fit(&self, data: &Dataset, params: &RawParams, ctx: &FitContext) -> Result<FittedModel> {
        let checked = oe_params_from_raw(params)?.check(data.n_inputs())?;
        Ok(Oe::new(checked).fit(data, ctx)?.into_fitted_model())
    }

    fn uses_reference(&self) -> bool {
        true
    }
}
