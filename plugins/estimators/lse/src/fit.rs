//! The fits: regression rows streamed into a QR least-squares solver, parameters unscaled, the
//! model and diagnostics assembled.

use std::collections::BTreeMap;

use sysid_core::dataset::MIN_SAMPLES;
use sysid_core::poles::continuous_poles;
use sysid_core::{
    Dataset, Detrend, Diagnostics, Error, FitContext, FittedModel, Model, Parameter, Physical,
    Reason, Result, TransferFunction,
};
use sysid_linalg::{LeastSquares, LinalgError, LsSolution};

use crate::checks;
use crate::params::{Derivative, Instrument, Lse, LseModel};
use crate::rate::{DelaySearch, RATE_EQUATION, RATE_EQUATION_MISO, RATE_FILTER_ORDER};
use crate::svf::{Hold, MAX_ORDER, Svf, SvfState, transient_samples};
use crate::{ID, VERSION};

/// Cancellation and progress are looked at every this many samples.
pub(crate) const CHECK_EVERY: usize = 1 << 16;

/// The equation of the altitude template, as reported.
pub const ALTITUDE_EQUATION: &str = "z'' + K z' = Ku Uz - g";

/// A fitted `lse` model.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedLse {
    /// The model that was fitted.
    pub model: LseModel,
    /// How the derivatives were formed.
    pub derivative: Derivative,
    /// SVF bandwidth (rad/s) when `derivative = svf`.
    pub lambda: Option<f64>,
    /// Estimates with standard errors: `K, Ku, g` (altitude; `g` without a standard error when
    /// held) or `a1..an, b0..bm` (ct; `b<l>[<input>]` with several inputs).
    pub parameters: Vec<Parameter>,
    /// Covariance of the estimated parameters, in the order of `parameters` without a held `g`.
    pub covariance: Vec<Vec<f64>>,
    /// The linear dynamics: `Ku / (s^2 + K s)` for the altitude model, `N_i(s)/D(s)` for ct.
    pub dynamics: TransferFunction,
    /// Constant right-hand side: `-g` for the altitude model, 0 for ct.
    pub forcing: f64,
    /// 2-norm condition number of the column-scaled regressor.
    pub condition_number: f64,
    /// Regression rows used.
    pub rows: usize,
    /// Samples dropped at the start while the filters' initial transient dies out.
    pub transient_samples: usize,
    /// Residual variance of the regression equation (in the units of the scaled equation).
    pub sigma2: f64,
    /// What the user should know about this fit.
    pub warnings: Vec<String>,
    /// The delay search of the rate model (`None` for the others).
    pub delay_search: Option<DelaySearch>,
    /// Quality findings about the physics of the fit (unstable dynamics, negative gains), for
    /// the report's `quality.reasons`.
    pub findings: Vec<Reason>,
}

impl FittedLse {
    /// An estimate by name (`K`, `Ku`, `g`, `a1`, `b0`, ...).
    pub fn value(&self, name: &str) -> Option<f64> {
        self.parameters
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.value)
    }

    /// A standard error by name (`None` for a held or unknown parameter).
    pub fn std(&self, name: &str) -> Option<f64> {
        self.parameters
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| p.std)
    }

    /// The common model representation with poles and diagnostics.
    pub fn to_fitted_model(&self) -> FittedModel {
        let poles = continuous_poles(&self.dynamics.den);
        let unstable = poles.iter().any(|p| p.re > 0.0);
        let physical = |template: &str, equation: &str| {
            Model::Physical(Physical {
                template: template.into(),
                equation: equation.into(),
                values: self
                    .parameters
                    .iter()
                    .map(|p| (p.name.clone(), p.value))
                    .collect(),
                dynamics: self.dynamics.clone(),
                forcing: self.forcing,
            })
        };
        let model = match self.model {
            LseModel::Altitude => physical("altitude", ALTITUDE_EQUATION),
            LseModel::Ct => Model::TransferFunction(self.dynamics.clone()),
            LseModel::Rate if self.dynamics.num.len() > 1 => physical("rate", RATE_EQUATION_MISO),
            LseModel::Rate => physical("rate", RATE_EQUATION),
        };
        let mut extra = BTreeMap::new();
        if let Some(search) = &self.delay_search {
            extra.insert("delay_search".to_string(), search.to_json());
        }
        extra.insert(
            "lse".to_string(),
            serde_json::json!({
                "model": self.model.as_str(),
                "derivative": self.derivative.as_str(),
                "lambda": self.lambda,
                "rows": self.rows,
                "transient_samples": self.transient_samples,
                "sigma2": self.sigma2,
            }),
        );
        FittedModel {
            estimator: ID.into(),
            estimator_version: VERSION,
            model,
            parameters: self.parameters.clone(),
            diagnostics: Diagnostics {
                converged: None,
                iterations: None,
                condition_number: Some(self.condition_number),
                poles,
                unstable,
                warnings: self.warnings.clone(),
                extra,
                findings: self.findings.clone(),
            },
            series: BTreeMap::new(),
        }
    }
}

/// One regression column: the parameter it estimates and how to undo the time scaling.
#[derive(Debug, Clone)]
pub(crate) struct Column {
    /// Parameter name.
    pub(crate) param: String,
    /// What the regressor is, for error messages.
    pub(crate) what: String,
    /// What to do when it is a combination of the earlier columns.
    pub(crate) hint: String,
    /// `parameter = sign * scale * theta`.
    pub(crate) scale: f64,
    /// Sign of the parameter relative to the regression coefficient.
    pub(crate) sign: f64,
}

impl Column {
    pub(crate) fn new(param: &str, what: &str, hint: &str, scale: f64, sign: f64) -> Self {
        Column {
            param: param.to_string(),
            what: what.to_string(),
            hint: hint.to_string(),
            scale,
            sign,
        }
    }
}

impl Lse {
    /// Fits the model to `data` (inputs held between samples, output linear between samples,
    /// as [`Dataset`] resamples them by default).
    ///
    /// Errors: wrong number of inputs, too few samples for the filter transient and the
    /// parameters, a constant input or a regressor that is a combination of the others (the data
    /// do not excite the system), a filter bandwidth above the Nyquist frequency, cancellation.
    pub fn fit(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedLse> {
        ctx.check()?;
        self.check_inputs(data.n_inputs())?;
        if data.len() < MIN_SAMPLES {
            return Err(Error::data(format!(
                "{} samples are too few for lse; give at least {MIN_SAMPLES} (in practice \
                 several seconds of excited flight)",
                data.len()
            )));
        }
        data.require_excited_inputs()?;
        let mut warnings = Vec::new();
        if self.derivative == Derivative::Svf {
            check_bandwidth(self.lambda, data.sample_time, &mut warnings)?;
        }
        if data.segments().len() > 1 && self.derivative == Derivative::Svf {
            let order = match self.model {
                LseModel::Altitude => 2,
                LseModel::Ct => self.n,
                LseModel::Rate => RATE_FILTER_ORDER,
            };
            let skip = transient_samples(order, self.lambda, data.sample_time);
            let short = data.segments().iter().filter(|s| s.len <= skip).count();
            if short > 0 {
                warnings.push(format!(
                    "{short} of the {} segments are no longer than the filter transient \
                     ({skip} samples at lambda = {} rad/s) and add no rows; raise lambda to use \
                     them",
                    data.segments().len(),
                    self.lambda
                ));
            }
        }
        let mut fit = match (self.model, self.derivative) {
            (LseModel::Altitude, Derivative::Svf) => self.altitude_svf(data, ctx)?,
            (LseModel::Altitude, d) => self.altitude_differences(data, d, ctx)?,
            (LseModel::Ct, _) => self.ct_svf(data, ctx)?,
            (LseModel::Rate, _) => self.rate_svf(data, ctx)?,
        };
        if let Some(name) = &data.reference_name {
            let used = self.model == LseModel::Rate && self.instrument == Instrument::Auto;
            if !used {
                warnings.push(format!(
                    "the dataset's reference `{name}` is not used: {}; a fit of closed-loop \
                     data without it is biased by the feedback",
                    if self.model == LseModel::Rate {
                        "instrument=none asks for plain least squares".to_string()
                    } else {
                        format!(
                            "only model=rate takes instruments from it, model={} is plain \
                             least squares",
                            self.model.as_str()
                        )
                    }
                ));
            }
        }
        if self.model == LseModel::Altitude && data.detrend != Detrend::None {
            warnings.push(
                "the data were detrended: Uz and z lost their offsets, so g is not gravity \
                 (it absorbs Ku times the mean of Uz); K and Ku are unaffected — fit \
                 undetrended data for a physical g"
                    .into(),
            );
        }
        match self.derivative {
            Derivative::Svf => {}
            Derivative::Euler => warnings.push(
                "derivative=euler (paper 000's method) differentiates the measured altitude \
                 twice: the noise of z' (backward difference) and z'' is correlated, which \
                 biases K upward on noisy altitude (a few mm of noise at 50 Hz is enough to \
                 multiply it); this bias is expected — use derivative=svf for an unbiased K"
                    .into(),
            ),
            Derivative::Central => warnings.push(
                "derivative=central differentiates the measured altitude twice: noise in z' \
                 (errors in variables) biases K toward zero on noisy altitude; this bias is \
                 expected — use derivative=svf for an unbiased K"
                    .into(),
            ),
        }
        warnings.append(&mut fit.warnings);
        fit.warnings = warnings;
        checks::review(&mut fit, data.detrend != Detrend::None);
        ctx.progress(1.0, "done");
        Ok(fit)
    }

    /// `z'' + K z' = Ku Uz - g` on signals filtered by `lambda^2/(s + lambda)^2`.
    fn altitude_svf(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedLse> {
        let ts = data.sample_time;
        let lambda = self.lambda;
        let fz = Svf::new(2, lambda, ts, Hold::Foh)?;
        let fu = Svf::new(2, lambda, ts, Hold::Zoh)?;
        let skip = transient_samples(2, lambda, ts);
        let l2 = lambda * lambda;
        let columns = altitude_columns(self.g.is_some(), l2, lambda);
        check_segment_rows(data, skip, 0, columns.len(), Some(lambda))?;
        let y = &data.output;
        let u = &data.inputs[0];
        let (mut oz, mut ou, mut o1) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        let mut ls = LeastSquares::new(columns.len());
        let n = y.len();
        // Every segment is a separate experiment: the filters start from rest and the first
        // `skip` samples of each are transient.
        for seg in data.segments().iter().filter(|s| s.len > 0) {
            let (a, b) = (seg.start, seg.end());
            // z enters only through derivatives: shifting it by z(0) shrinks the initial
            // transient.
            let z0 = y[a];
            let (mut sz, mut su, mut s1) = (
                SvfState::default(),
                SvfState::default(),
                SvfState::default(),
            );
            for k in a..b {
                if k % CHECK_EVERY == 0 {
                    ctx.check()?;
                    ctx.progress(0.9 * k as f64 / n as f64, "filtering");
                }
                let zk = y[k] - z0;
                let znext = if k + 1 < b { y[k + 1] - z0 } else { zk };
                fz.outputs(&sz, zk, &mut oz);
                fu.outputs(&su, u[k], &mut ou);
                fu.outputs(&s1, 1.0, &mut o1);
                if k - a >= skip {
                    match self.g {
                        None => ls.push_row(&[ou[0], o1[0], -oz[1]], oz[2]),
                        Some(g) => ls.push_row(&[ou[0], -oz[1]], oz[2] + g / l2 * o1[0]),
                    }
                }
                fz.step(&mut sz, zk, znext);
                fu.step(&mut su, u[k], u[k]);
                fu.step(&mut s1, 1.0, 1.0);
            }
        }
        ctx.progress(0.9, "solving");
        let sol = solve(ls, &columns)?;
        Ok(self.altitude_result(sol, &columns, Some(lambda), skip))
    }

    /// The paper's regression with differenced altitude.
    fn altitude_differences(
        &self,
        data: &Dataset,
        derivative: Derivative,
        ctx: &FitContext,
    ) -> Result<FittedLse> {
        let ts = data.sample_time;
        let columns = altitude_columns(self.g.is_some(), 1.0, 1.0);
        // Rows 1..=N-2 of every segment: both neighbours are needed, in the same segment.
        check_segment_rows(data, 1, 1, columns.len(), None)?;
        let y = &data.output;
        let u = &data.inputs[0];
        let mut ls = LeastSquares::new(columns.len());
        let n = y.len();
        for seg in data.segments().iter().filter(|s| s.len > 2) {
            for i in seg.start + 1..seg.end() - 1 {
                if i % CHECK_EVERY == 0 {
                    ctx.check()?;
                    ctx.progress(0.9 * i as f64 / n as f64, "differencing");
                }
                let dz = match derivative {
                    Derivative::Central => (y[i + 1] - y[i - 1]) / (2.0 * ts),
                    _ => (y[i] - y[i - 1]) / ts,
                };
                let ddz = (y[i + 1] - 2.0 * y[i] + y[i - 1]) / (ts * ts);
                match self.g {
                    None => ls.push_row(&[u[i], 1.0, -dz], ddz),
                    Some(g) => ls.push_row(&[u[i], -dz], ddz + g),
                }
            }
        }
        ctx.progress(0.9, "solving");
        let sol = solve(ls, &columns)?;
        Ok(self.altitude_result(sol, &columns, None, 1))
    }

    fn altitude_result(
        &self,
        sol: Unscaled,
        columns: &[Column],
        lambda: Option<f64>,
        skip: usize,
    ) -> FittedLse {
        let find = |name: &str| columns.iter().position(|c| c.param == name);
        let param = |name: &str| -> Parameter {
            match find(name) {
                Some(j) => Parameter {
                    name: name.into(),
                    value: sol.theta[j],
                    std: Some(sol.std[j]),
                },
                None => Parameter {
                    name: name.into(),
                    value: self.g.unwrap_or(f64::NAN),
                    std: None,
                },
            }
        };
        let parameters = vec![param("K"), param("Ku"), param("g")];
        let (k, ku, g) = (
            parameters[0].value,
            parameters[1].value,
            parameters[2].value,
        );
        // Covariance in the order K, Ku[, g].
        let order: Vec<usize> = ["K", "Ku", "g"].iter().filter_map(|n| find(n)).collect();
        let covariance = order
            .iter()
            .map(|i| order.iter().map(|j| sol.covariance[*i][*j]).collect())
            .collect();
        FittedLse {
            model: LseModel::Altitude,
            derivative: self.derivative,
            lambda,
            parameters,
            covariance,
            dynamics: TransferFunction {
                num: vec![vec![ku]],
                den: vec![1.0, k, 0.0],
                delay: 0.0,
            },
            forcing: -g,
            condition_number: sol.condition_number,
            rows: sol.rows,
            transient_samples: skip,
            sigma2: sol.sigma2,
            warnings: Vec::new(),
            delay_search: None,
            findings: Vec::new(),
        }
    }

    /// `y^(n) + a1 y^(n-1) + .. + an y = sum_i B_i(s) u_i` on signals filtered by
    /// `lambda^n/(s + lambda)^n`.
    fn ct_svf(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedLse> {
        let (n, m) = (self.n, self.m);
        let ts = data.sample_time;
        let lambda = self.lambda;
        let fy = Svf::new(n, lambda, ts, Hold::Foh)?;
        let fu = Svf::new(n, lambda, ts, Hold::Zoh)?;
        let skip = transient_samples(n, lambda, ts);
        let several = data.n_inputs() > 1;
        let mut columns = Vec::with_capacity(n + data.n_inputs() * (m + 1));
        for j in 1..=n {
            columns.push(Column::new(
                &format!("a{j}"),
                &format!("filtered output derivative of order {}", n - j),
                &format!(
                    "the output does not move enough to identify a denominator of order {n}: \
                     check the output channel and the window, or lower n"
                ),
                lambda.powi(j as i32),
                1.0,
            ));
        }
        for name in &data.input_names {
            for l in 0..=m {
                let param = if several {
                    format!("b{l}[{name}]")
                } else {
                    format!("b{l}")
                };
                columns.push(Column::new(
                    &param,
                    &format!("filtered derivative of order {} of input `{name}`", m - l),
                    &format!(
                        "input `{name}` does not excite the system enough for a numerator of \
                         order {m} (or duplicates another input): choose a window where it \
                         moves, drop it, or lower m"
                    ),
                    lambda.powi((n + l - m) as i32),
                    1.0,
                ));
            }
        }
        check_segment_rows(data, skip, 0, columns.len(), Some(lambda))?;
        let ni = data.n_inputs();
        let y = &data.output;
        let mut oy = [0.0; MAX_ORDER + 1];
        let mut ou = [0.0; MAX_ORDER + 1];
        let mut phi = vec![0.0; columns.len()];
        let mut ls = LeastSquares::new(columns.len());
        let len = y.len();
        // Filters from rest and `skip` transient samples in every segment.
        for seg in data.segments() {
            let (a, b) = (seg.start, seg.end());
            let mut sy = SvfState::default();
            let mut su = vec![SvfState::default(); ni];
            for k in a..b {
                if k % CHECK_EVERY == 0 {
                    ctx.check()?;
                    ctx.progress(0.9 * k as f64 / len as f64, "filtering");
                }
                let keep = k - a >= skip;
                fy.outputs(&sy, y[k], &mut oy);
                if keep {
                    for j in 1..=n {
                        phi[j - 1] = -oy[n - j];
                    }
                }
                for (i, (u, st)) in data.inputs.iter().zip(su.iter_mut()).enumerate() {
                    if keep {
                        fu.outputs(st, u[k], &mut ou);
                        for l in 0..=m {
                            phi[n + i * (m + 1) + l] = ou[m - l];
                        }
                    }
                    fu.step(st, u[k], u[k]);
                }
                if keep {
                    ls.push_row(&phi, oy[n]);
                }
                let ynext = if k + 1 < b { y[k + 1] } else { y[k] };
                fy.step(&mut sy, y[k], ynext);
            }
        }
        ctx.progress(0.9, "solving");
        let sol = solve(ls, &columns)?;
        let mut den = vec![1.0];
        den.extend_from_slice(&sol.theta[..n]);
        let num: Vec<Vec<f64>> = (0..ni)
            .map(|i| sol.theta[n + i * (m + 1)..n + (i + 1) * (m + 1)].to_vec())
            .collect();
        let parameters = columns
            .iter()
            .enumerate()
            .map(|(j, c)| Parameter {
                name: c.param.clone(),
                value: sol.theta[j],
                std: Some(sol.std[j]),
            })
            .collect();
        Ok(FittedLse {
            model: LseModel::Ct,
            derivative: Derivative::Svf,
            lambda: Some(lambda),
            parameters,
            covariance: sol.covariance,
            dynamics: TransferFunction {
                num,
                den,
                delay: 0.0,
            },
            forcing: 0.0,
            condition_number: sol.condition_number,
            rows: sol.rows,
            transient_samples: skip,
            sigma2: sol.sigma2,
            warnings: Vec::new(),
            delay_search: None,
            findings: Vec::new(),
        })
    }
}

/// Regression columns of the altitude model, `[Uz, 1, -z']` (or `[Uz, -z']` with g held),
/// scaled by `l2` (Uz and 1) and `l1` (z').
fn altitude_columns(g_held: bool, l2: f64, l1: f64) -> Vec<Column> {
    let mut c = vec![Column::new(
        "Ku",
        "Uz",
        "Uz does not excite the system: choose a window where the command moves",
        l2,
        1.0,
    )];
    if !g_held {
        c.push(Column::new(
            "g",
            "the constant 1",
            "Uz is (nearly) constant over the window, so Ku and g cannot be told apart: it does \
             not excite the system — choose a window where Uz moves, or hold gravity with g=9.81",
            l2,
            -1.0,
        ));
    }
    c.push(Column::new(
        "K",
        "z' (vertical speed)",
        "the altitude does not move, or moves in step with Uz: check the output channel and \
         the window",
        l1,
        1.0,
    ));
    c
}

/// Refuses a fit with too few regression rows, before any work.
fn check_rows(len: usize, skip: usize, params: usize, lambda: Option<f64>) -> Result<()> {
    let rows = len.saturating_sub(skip);
    if rows <= params {
        return Err(match lambda {
            Some(l) => Error::data(format!(
                "{len} samples leave {rows} regression rows after the {skip} samples of filter \
                 transient (lambda = {l} rad/s) for {params} parameters; record a longer window \
                 or raise lambda"
            )),
            None => Error::data(format!(
                "{len} samples give {rows} regression rows for {params} parameters; record a \
                 longer window"
            )),
        });
    }
    Ok(())
}

/// [`check_rows`] over the segments of `data`: each loses its first `skip` samples to the
/// filter transient and its last `edge` to a forward difference.
pub(crate) fn check_segment_rows(
    data: &Dataset,
    skip: usize,
    edge: usize,
    params: usize,
    lambda: Option<f64>,
) -> Result<()> {
    let segments = data.segments();
    if segments.len() <= 1 {
        return check_rows(data.len().saturating_sub(edge), skip, params, lambda);
    }
    let rows: usize = segments
        .iter()
        .map(|s| s.len.saturating_sub(skip + edge))
        .sum();
    if rows <= params {
        let what = match lambda {
            Some(l) => format!(
                "after the {skip} samples of filter transient at the start of each (lambda = \
                 {l} rad/s)"
            ),
            None => "after the end samples of each".to_string(),
        };
        return Err(Error::data(format!(
            "the {} segments ({} samples) leave {rows} regression rows {what} for {params} \
             parameters; use longer segments{}",
            segments.len(),
            data.len(),
            if lambda.is_some() {
                " or raise lambda"
            } else {
                ""
            }
        )));
    }
    Ok(())
}

/// Refuses a filter bandwidth at or above the Nyquist frequency and warns when close to it.
fn check_bandwidth(lambda: f64, ts: f64, warnings: &mut Vec<String>) -> Result<()> {
    let nyquist = std::f64::consts::PI / ts;
    if lambda >= nyquist {
        return Err(Error::param(
            "lambda",
            format!(
                "the filter bandwidth {lambda} rad/s is at or above the Nyquist frequency \
                 {nyquist:.4} rad/s of the data (Ts = {ts} s): the filtered derivatives would be \
                 made of what sampling cannot represent; choose lambda well below {:.4}",
                nyquist / 4.0
            ),
        ));
    }
    if lambda > nyquist / 4.0 {
        warnings.push(format!(
            "the filter bandwidth {lambda} rad/s is above a quarter of the Nyquist frequency \
             ({nyquist:.4} rad/s): the filtered derivatives amplify measurement noise and the \
             linear interpolation of the output between samples; a lower lambda is safer"
        ));
    }
    Ok(())
}

/// The solution with the time scaling undone: parameters in column order.
pub(crate) struct Unscaled {
    pub(crate) theta: Vec<f64>,
    pub(crate) std: Vec<f64>,
    pub(crate) covariance: Vec<Vec<f64>>,
    pub(crate) condition_number: f64,
    pub(crate) rows: usize,
    pub(crate) sigma2: f64,
}

pub(crate) fn solve(ls: LeastSquares, columns: &[Column]) -> Result<Unscaled> {
    let sol: LsSolution = ls.finish().map_err(|e| linalg_error(e, columns))?;
    Ok(unscale(sol, columns))
}

/// A solution in the columns' scaled units turned into the parameters'.
pub(crate) fn unscale(sol: LsSolution, columns: &[Column]) -> Unscaled {
    let f: Vec<f64> = columns.iter().map(|c| c.sign * c.scale).collect();
    let theta = sol.theta.iter().zip(&f).map(|(t, f)| t * f).collect();
    let std = sol.std.iter().zip(&f).map(|(s, f)| s * f.abs()).collect();
    let covariance = sol
        .covariance
        .iter()
        .zip(&f)
        .map(|(row, fi)| row.iter().zip(&f).map(|(c, fj)| c * fi * fj).collect())
        .collect();
    Unscaled {
        theta,
        std,
        covariance,
        condition_number: sol.condition_number,
        rows: sol.rows,
        sigma2: sol.sigma2,
    }
}

pub(crate) fn linalg_error(e: LinalgError, columns: &[Column]) -> Error {
    match e {
        LinalgError::RankDeficient { column, condition } => match columns.get(column) {
            Some(c) => Error::data(format!(
                "the regressor of `{}` ({}) is numerically a combination of the earlier \
                 regressors (condition number {condition:.3e}): {}",
                c.param, c.what, c.hint
            )),
            None => Error::Internal(format!(
                "least squares reported a rank deficiency in column {column} of {}",
                columns.len()
            )),
        },
        LinalgError::TooFewRows { rows, params } => Error::data(format!(
            "{rows} regression rows are too few for {params} parameters; record a longer window"
        )),
        LinalgError::NonFinite => Error::data(
            "the regression holds non-finite values (the signals or their filtered derivatives \
             overflow): check the channels' units and scale",
        ),
        #[allow(unreachable_patterns)]
        other => Error::Internal(format!("least squares failed: {other}")),
    }
}
