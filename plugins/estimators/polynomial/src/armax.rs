//! ARMAX by extended least squares and by the prediction-error method (METHODS.md 4).
//!
//! ```text
//! A(q) y(k) = sum_i B_i(q) u_i(k) + C(q) e(k)
//! ```
//!
//! - `els`: the regressor gets the lagged residuals of the previous pass,
//!   `phi(k, i) = [-y(k-1)..-y(k-na), u(k-nk)..u(k-nk-nb+1), xi(k-1, i)..xi(k-nc, i)]`,
//!   `theta(i)` is its least-squares solution and `xi(k, i+1) = y(k) - phi(k, i)^T theta(i)`,
//!   starting from the ARX residuals; it stops when `|theta(i) - theta(i-1)| <= tol |theta(i)|`
//!   or after `max_iter` passes. Standard errors are those of the last regression.
//! - `pem`: Levenberg-Marquardt on `V(theta) = sum e(k)^2` over `k >= k0`, with the one-step
//!   prediction errors `e = (A y - B u) / C` (zero for `k < k0`, exactly as
//!   [`sysid_core::sim::innovations`] computes them), started from ELS. The gradient columns
//!   are the ARMAX regressors filtered through `1/C` (zero initial state at `k0`), built block
//!   by block; damping enters as extra rows of the same streamed least squares. C is kept
//!   minimum phase (its zeros are reflected into the unit circle at the start, and steps that
//!   leave it are refused). It stops when the accepted step is below `tol` relative, when no
//!   damping finds a decrease of V (the minimum to rounding), or after `max_iter` steps.
//!   Standard errors: `sigma^2 (psi^T psi)^-1` at the optimum.
//!
//! A dataset in several segments (split at gaps) is fitted on the rows `k0..N_s-1` of every
//! segment `s`: the residual recursion, the ELS residual lags and the `1/C` filters of the
//! gradient restart from zero at the start of each segment, as they do at `k0` of one record.

use sysid_core::{
    Dataset, Diagnostics, Error, FitContext, FittedModel, Model, Parameter, Polynomial, Result,
};
use sysid_linalg::{DEFAULT_BLOCK_ROWS, LeastSquares, LsSolution};

use crate::arx::{per_input, solve_arx};
use crate::orders::{self, Orders};

/// Estimator id of ARMAX.
pub const ARMAX_ID: &str = "armax";
/// Version of the ARMAX estimator.
pub const ARMAX_VERSION: u32 = 1;
/// Rows per ELS sweep chunk: a multiple of the solver's block, small enough for L2.
const ELS_CHUNK: usize = DEFAULT_BLOCK_ROWS * 16;

/// Largest accepted `max_iter`.
pub const MAX_ITER: usize = 10_000;

/// How ARMAX is estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ArmaxMethod {
    /// Extended least squares (paper 003).
    #[default]
    Els,
    /// Prediction-error method (Gauss-Newton / Levenberg-Marquardt), started from ELS.
    Pem,
}

impl ArmaxMethod {
    /// The key word (`els`, `pem`).
    pub fn as_str(self) -> &'static str {
        match self {
            ArmaxMethod::Els => "els",
            ArmaxMethod::Pem => "pem",
        }
    }
}

/// Unchecked ARMAX parameters (builder); [`ArmaxParams::check`] gives [`CheckedArmaxParams`].
///
/// | Name | Default | Purpose | Range |
/// |---|---|---|---|
/// | `na` | 2 | order of A | 0..=100 |
/// | `nb` | 2 | B coefficients per input (one value for all, or one per input) | 0..=100, not all 0 |
/// | `nc` | 1 | order of C | 1..=100 |
/// | `nk` | 1 | delay per input (samples) | 0..=100 |
/// | `method` | els | extended least squares or prediction error | `els\|pem` |
/// | `max_iter` | 100 | iteration limit | 1..=10000 |
/// | `tol` | 1e-8 | relative parameter change that stops the iteration | [0, 1) |
#[derive(Debug, Clone, PartialEq)]
pub struct ArmaxParams {
    /// Order of A.
    pub na: usize,
    /// B coefficients: one value for all inputs or one per input.
    pub nb: Vec<usize>,
    /// Order of C.
    pub nc: usize,
    /// Delays: one value for all inputs or one per input.
    pub nk: Vec<usize>,
    /// Estimation method.
    pub method: ArmaxMethod,
    /// Iteration limit.
    pub max_iter: usize,
    /// Relative parameter-change tolerance.
    pub tol: f64,
}

impl Default for ArmaxParams {
    fn default() -> Self {
        ArmaxParams {
            na: 2,
            nb: vec![2],
            nc: 1,
            nk: vec![1],
            method: ArmaxMethod::Els,
            max_iter: 100,
            tol: 1e-8,
        }
    }
}

impl ArmaxParams {
    /// Defaults (`na=2 nb=2 nc=1 nk=1 method=els max_iter=100 tol=1e-8`).
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets na.
    pub fn na(mut self, na: usize) -> Self {
        self.na = na;
        self
    }

    /// Sets nb (one value for all inputs or one per input).
    pub fn nb(mut self, nb: impl Into<Vec<usize>>) -> Self {
        self.nb = nb.into();
        self
    }

    /// Sets nc.
    pub fn nc(mut self, nc: usize) -> Self {
        self.nc = nc;
        self
    }

    /// Sets nk (one value for all inputs or one per input).
    pub fn nk(mut self, nk: impl Into<Vec<usize>>) -> Self {
        self.nk = nk.into();
        self
    }

    /// Sets the method.
    pub fn method(mut self, method: ArmaxMethod) -> Self {
        self.method = method;
        self
    }

    /// Sets the iteration limit.
    pub fn max_iter(mut self, max_iter: usize) -> Self {
        self.max_iter = max_iter;
        self
    }

    /// Sets the tolerance.
    pub fn tol(mut self, tol: f64) -> Self {
        self.tol = tol;
        self
    }

    /// Checks the parameters for `n_inputs` inputs.
    ///
    /// Errors ([`Error::InvalidParam`] naming the key): orders above 100, lists whose length is
    /// neither 1 nor `n_inputs`, nb 0 for every input, nc 0 (that is ARX), more than 200
    /// parameters, `max_iter` outside 1..=10000, `tol` outside [0, 1); no inputs
    /// ([`Error::InvalidArgument`]).
    pub fn check(&self, n_inputs: usize) -> Result<CheckedArmaxParams> {
        let orders = Orders {
            na: self.na,
            nb: per_input(&self.nb, n_inputs),
            nk: per_input(&self.nk, n_inputs),
            nc: self.nc,
        };
        orders.validate(n_inputs)?;
        if self.nc == 0 {
            return Err(Error::param(
                "nc",
                "nc=0 has no noise model, which is an ARX model: use method arx or give nc >= 1",
            ));
        }
        if !(1..=MAX_ITER).contains(&self.max_iter) {
            return Err(Error::param(
                "max_iter",
                format!(
                    "{} is outside the accepted range 1..={MAX_ITER}",
                    self.max_iter
                ),
            ));
        }
        if !(self.tol.is_finite() && (0.0..1.0).contains(&self.tol)) {
            return Err(Error::param(
                "tol",
                format!("{} is outside the accepted range [0, 1)", self.tol),
            ));
        }
        Ok(CheckedArmaxParams {
            orders,
            method: self.method,
            max_iter: self.max_iter,
            tol: self.tol,
            n_inputs,
        })
    }
}

/// Checked ARMAX parameters for a given number of inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedArmaxParams {
    orders: Orders,
    method: ArmaxMethod,
    max_iter: usize,
    tol: f64,
    n_inputs: usize,
}

impl CheckedArmaxParams {
    /// The orders.
    pub fn orders(&self) -> &Orders {
        &self.orders
    }

    /// The method.
    pub fn method(&self) -> ArmaxMethod {
        self.method
    }

    /// Iteration limit.
    pub fn max_iter(&self) -> usize {
        self.max_iter
    }

    /// Tolerance.
    pub fn tol(&self) -> f64 {
        self.tol
    }

    /// Number of inputs the parameters were checked for.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }
}

/// The ARMAX estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct Armax {
    params: CheckedArmaxParams,
}

/// A fitted ARMAX model.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedArmax {
    /// Orders.
    pub orders: Orders,
    /// Method used.
    pub method: ArmaxMethod,
    /// Estimates in MATLAB signs with the covariance of the last regression (ELS) or of the
    /// Gauss-Newton regression at the optimum (PEM).
    pub solution: LsSolution,
    /// The model as MATLAB idpoly arrays.
    pub polynomial: Polynomial,
    /// Named parameters with standard errors.
    pub parameters: Vec<Parameter>,
    /// Iterations of the method (ELS passes, or PEM steps).
    pub iterations: usize,
    /// ELS passes before PEM started (equal to `iterations` for ELS).
    pub els_iterations: usize,
    /// Whether the tolerance was met.
    pub converged: bool,
    /// Loss `V = mean e(k)^2` of the one-step prediction errors over `k >= k0`.
    pub loss: f64,
    /// Things the user should know.
    pub warnings: Vec<String>,
}

/// Relative change `|a - b| / |a|`.
pub(crate) fn rel_change(new: &[f64], old: &[f64]) -> f64 {
    let num: f64 = new.iter().zip(old).map(|(a, b)| (a - b) * (a - b)).sum();
    let den: f64 = new.iter().map(|a| a * a).sum();
    if den > 0.0 {
        (num / den).sqrt()
    } else {
        num.sqrt()
    }
}

/// One-step prediction errors for `theta` in internal signs (C coefficients last), zero
/// before `k0`. Returns the loss `sum e^2`.
fn innovations(
    orders: &Orders,
    k0: usize,
    theta: &[f64],
    data: &Dataset,
    out: &mut Vec<f64>,
) -> f64 {
    let d = orders.n_params();
    let n = data.len();
    let c = &theta[d - orders.nc..];
    out.resize(n, 0.0);
    let (y, u) = (&data.output, &data.inputs);
    for seg in data.segments() {
        // The recursion starts afresh in every segment: its history is zero, as at k0.
        out[seg.start..(seg.start + k0).min(seg.end())].fill(0.0);
    }
    let rows = orders::regression_rows(data, k0);
    for r in &rows {
        orders::regression_residuals(orders, r.clone(), theta, y, u, None, out);
        for k in r.clone() {
            let mut v = out[k];
            for (i, ci) in c.iter().enumerate() {
                v -= ci * out[k - 1 - i];
            }
            out[k] = v;
        }
    }
    rows.iter()
        .flat_map(|r| out[r.clone()].iter())
        .map(|e| e * e)
        .sum()
}

/// True when every zero of `C = [1, c..]` lies strictly inside the unit circle.
pub(crate) fn minimum_phase(c: &[f64]) -> bool {
    let mut poly = vec![1.0];
    poly.extend_from_slice(c);
    sysid_core::poles::roots(&poly)
        .iter()
        .all(|(re, im)| re.hypot(*im) < 1.0)
}

/// Reflects zeros of `C = [1, c..]` outside (or on) the unit circle to the inside.
pub(crate) fn stabilise(c: &[f64]) -> Vec<f64> {
    let mut poly = vec![1.0];
    poly.extend_from_slice(c);
    let roots = sysid_core::poles::roots(&poly);
    // Multiply out prod (z - r_i) in complex arithmetic.
    let mut coef: Vec<(f64, f64)> = vec![(1.0, 0.0)];
    for (re, im) in roots {
        let r = re.hypot(im);
        let (re, im) = if r >= 1.0 {
            let s = (1.0 / r).min(0.99) / r;
            (re * s, im * s)
        } else {
            (re, im)
        };
        let mut next = vec![(0.0, 0.0); coef.len() + 1];
        for (k, &(a, b)) in coef.iter().enumerate() {
            next[k].0 += a;
            next[k].1 += b;
            next[k + 1].0 -= a * re - b * im;
            next[k + 1].1 -= a * im + b * re;
        }
        coef = next;
    }
    coef.into_iter().skip(1).map(|(re, _)| re).collect()
}

/// The Gauss-Newton regression at `theta`: columns `psi_j = phi_j / C` over rows `k0..N`
/// (zero initial state), target `e`. Returns the solver and the column norms.
fn gradient_regression(
    orders: &Orders,
    k0: usize,
    theta: &[f64],
    data: &Dataset,
    e: &[f64],
) -> (LeastSquares, Vec<f64>) {
    let d = orders.n_params();
    let nc = orders.nc;
    let c = &theta[d - nc..];
    let y = &data.output;
    // Source signal and lag of every column.
    let mut sources: Vec<(&[f64], usize)> = Vec::with_capacity(d);
    for i in 1..=orders.na {
        sources.push((y, i));
    }
    for ((&nb, &nk), u) in orders.nb.iter().zip(&orders.nk).zip(&data.inputs) {
        for lag in nk..nk + nb {
            sources.push((u, lag));
        }
    }
    for i in 1..=nc {
        sources.push((e, i));
    }
    let block = DEFAULT_BLOCK_ROWS * 16;
    let mut ls = LeastSquares::new(d);
    let mut bufs = vec![vec![0.0; nc + block]; d];
    let mut norms = vec![0.0; d];
    for rows in orders::regression_rows(data, k0) {
        // Zero filter state at the start of every segment.
        for buf in &mut bufs {
            buf[..nc].fill(0.0);
        }
        gradient_rows(&sources, c, rows, e, block, &mut bufs, &mut norms, &mut ls);
    }
    (ls, norms.into_iter().map(f64::sqrt).collect())
}

/// The Gauss-Newton rows `rows` of one segment, `block` at a time, continuing the filter state
/// in `bufs` (each `nc + block` long).
#[allow(clippy::too_many_arguments)]
fn gradient_rows(
    sources: &[(&[f64], usize)],
    c: &[f64],
    rows: std::ops::Range<usize>,
    e: &[f64],
    block: usize,
    bufs: &mut [Vec<f64>],
    norms: &mut [f64],
    ls: &mut LeastSquares,
) {
    let nc = c.len();
    let n = rows.end;
    let mut start = rows.start;
    while start < n {
        let len = block.min(n - start);
        for (j, (src, lag)) in sources.iter().enumerate() {
            let buf = &mut bufs[j];
            let raw = &src[start - lag..start - lag + len];
            for t in 0..len {
                let mut v = raw[t];
                for (i, ci) in c.iter().enumerate() {
                    v -= ci * buf[nc + t - 1 - i];
                }
                buf[nc + t] = v;
            }
            norms[j] += buf[nc..nc + len].iter().map(|v| v * v).sum::<f64>();
        }
        let cols: Vec<&[f64]> = bufs.iter().map(|b| &b[nc..nc + len]).collect();
        ls.push_columns(&cols, &e[start..start + len]);
        for buf in bufs.iter_mut() {
            buf.copy_within(len..len + nc, 0);
        }
        start += len;
    }
}

struct Els {
    theta: Vec<f64>,
    solution: LsSolution,
    iterations: usize,
    converged: bool,
    last_change: f64,
}

impl Armax {
    /// An estimator with checked parameters.
    pub fn new(params: CheckedArmaxParams) -> Self {
        Armax { params }
    }

    /// Fits the model to `data`.
    ///
    /// Errors ([`Error::Data`]): a constant input ("input `u` does not excite the system"),
    /// too few samples for the orders, a regressor that is a linear combination of the others
    /// (named), non-finite results; [`Error::InvalidArgument`] when `data` has another number
    /// of inputs than the parameters were checked for; [`Error::Cancelled`] (checked between
    /// iterations). Not converging is no error: the result says `converged: false` and warns.
    pub fn fit(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedArmax> {
        let p = &self.params;
        if data.n_inputs() != p.n_inputs {
            return Err(Error::arg(
                "inputs",
                format!(
                    "the parameters were checked for {} inputs but the data have {}",
                    p.n_inputs,
                    data.n_inputs()
                ),
            ));
        }
        let orders = &p.orders;
        orders::require_excited_inputs(orders, data)?;
        orders.require_rows(data)?;
        let names = &data.input_names;
        let fail = |e| orders::ls_error(e, orders, names);
        let k0 = orders.k0();
        let rows: usize = orders::regression_rows(data, k0)
            .iter()
            .map(|r| r.len())
            .sum();
        let mut warnings = Vec::new();

        let els = self.els(data, ctx)?;
        if !els.converged {
            warnings.push(format!(
                "extended least squares did not converge in {} iterations (last relative \
                 change {:.1e} > tol {:.1e}); raise max_iter{}",
                els.iterations,
                els.last_change,
                p.tol,
                if p.method == ArmaxMethod::Els {
                    " or use method=pem"
                } else {
                    ""
                }
            ));
        }
        let mut e = Vec::with_capacity(data.len());
        let (theta, mut solution, iterations, converged) = match p.method {
            ArmaxMethod::Els => {
                let (it, conv) = (els.iterations, els.converged);
                (els.theta, els.solution, it, conv)
            }
            ArmaxMethod::Pem => {
                let (theta, it, conv) = self.pem(els.theta, data, ctx, &mut warnings)?;
                innovations(orders, k0, &theta, data, &mut e);
                let (ls, _) = gradient_regression(orders, k0, &theta, data, &e);
                (theta, ls.finish().map_err(fail)?, it, conv)
            }
        };
        let v = innovations(orders, k0, &theta, data, &mut e) / rows as f64;
        if !v.is_finite() {
            return Err(fail(sysid_linalg::LinalgError::NonFinite));
        }
        if p.method == ArmaxMethod::Pem && !converged {
            warnings.push(format!(
                "the prediction-error iteration did not converge in {} steps; raise max_iter",
                iterations
            ));
        }
        solution.theta = theta;
        orders::to_matlab_signs(&mut solution, orders.na);
        if !minimum_phase(&solution.theta[orders.n_params() - orders.nc..]) {
            warnings.push(
                "C has zeros on or outside the unit circle: the one-step predictor is unstable; \
                 try method=pem"
                    .to_string(),
            );
        }
        let polynomial = orders.polynomial(&solution.theta, data.sample_time);
        let parameters = orders::parameters(orders, &solution, names);
        ctx.progress(1.0, "armax: done");
        Ok(FittedArmax {
            orders: orders.clone(),
            method: p.method,
            solution,
            polynomial,
            parameters,
            iterations,
            els_iterations: els.iterations,
            converged,
            loss: v,
            warnings,
        })
    }

    /// Extended least squares from the ARX residuals (internal signs).
    fn els(&self, data: &Dataset, ctx: &FitContext) -> Result<Els> {
        let p = &self.params;
        let orders = &p.orders;
        let names = &data.input_names;
        let k0 = orders.k0();
        let d = orders.n_params();
        let (y, u) = (&data.output, &data.inputs);
        let arx_orders = Orders {
            nc: 0,
            ..orders.clone()
        };
        ctx.check()?;
        let arx = solve_arx(&arx_orders, k0, data)
            .map_err(|e| orders::ls_error(e, &arx_orders, names))?;
        let mut theta_prev = arx.theta.clone();
        theta_prev.resize(d, 0.0);
        let n = y.len();
        let seg_rows = orders::regression_rows(data, k0);
        // xi^(i-1), computed during pass i just ahead of the rows that use its lags (one sweep
        // over the signals per pass), and xi^(i-2) that it is computed from.
        let mut xi = vec![0.0; n];
        let mut xi_prev = vec![0.0; n];
        let mut last = None;
        let mut change = f64::INFINITY;
        let mut iterations = 0;
        let share = if p.method == ArmaxMethod::Els {
            0.95
        } else {
            0.3
        };
        for it in 1..=p.max_iter {
            ctx.check()?;
            ctx.progress(share * it as f64 / p.max_iter as f64, "armax: els");
            let mut ls = LeastSquares::new(d);
            // xi stays zero on every segment's first k0 samples: the residual lags restart
            // in each segment.
            for seg_rows in &seg_rows {
                let (mut start, n) = (seg_rows.start, seg_rows.end);
                while start < n {
                    let rows = start..(start + ELS_CHUNK).min(n);
                    if it == 1 {
                        let (r, th) = (rows.clone(), &arx.theta);
                        orders::regression_residuals(&arx_orders, r, th, y, u, None, &mut xi);
                    } else {
                        let (r, prev) = (rows.clone(), Some(xi_prev.as_slice()));
                        orders::regression_residuals(orders, r, &theta_prev, y, u, prev, &mut xi);
                    }
                    orders::push_regression(&mut ls, orders, rows.clone(), y, u, Some(&xi), y);
                    start = rows.end;
                }
            }
            let sol = ls
                .finish()
                .map_err(|e| orders::ls_error(e, orders, names))?;
            std::mem::swap(&mut xi, &mut xi_prev);
            change = rel_change(&sol.theta, &theta_prev);
            theta_prev.clone_from(&sol.theta);
            last = Some(sol);
            iterations = it;
            if change <= p.tol {
                break;
            }
        }
        let solution = last.ok_or_else(|| Error::Internal("ELS ran no iteration".into()))?;
        Ok(Els {
            theta: theta_prev,
            solution,
            iterations,
            converged: change <= p.tol,
            last_change: change,
        })
    }

    /// Levenberg-Marquardt on the prediction errors from `theta` (internal signs).
    /// Returns the estimate, the steps taken and whether it converged.
    fn pem(
        &self,
        mut theta: Vec<f64>,
        data: &Dataset,
        ctx: &FitContext,
        warnings: &mut Vec<String>,
    ) -> Result<(Vec<f64>, usize, bool)> {
        let p = &self.params;
        let orders = &p.orders;
        let names = &data.input_names;
        let k0 = orders.k0();
        let d = orders.n_params();
        let nc = orders.nc;
        if !minimum_phase(&theta[d - nc..]) {
            let c = stabilise(&theta[d - nc..]);
            theta[d - nc..].copy_from_slice(&c);
            warnings.push(
                "the ELS estimate of C had zeros outside the unit circle; they were reflected \
                 inside before the prediction-error iteration"
                    .to_string(),
            );
        }
        let mut e = Vec::with_capacity(data.len());
        let mut e_try = Vec::with_capacity(data.len());
        let mut v = innovations(orders, k0, &theta, data, &mut e);
        let mut lambda = 0.0f64;
        let mut converged = false;
        let mut steps = 0;
        'outer: for it in 1..=p.max_iter {
            ctx.check()?;
            ctx.progress(0.3 + 0.65 * it as f64 / p.max_iter as f64, "armax: pem");
            steps = it;
            let (ls, norms) = gradient_regression(orders, k0, &theta, data, &e);
            loop {
                let mut trial = ls.clone();
                if lambda > 0.0 {
                    let mut row = vec![0.0; d];
                    for j in 0..d {
                        row.fill(0.0);
                        row[j] = lambda.sqrt() * norms[j].max(f64::MIN_POSITIVE);
                        trial.push_row(&row, 0.0);
                    }
                }
                let step = trial
                    .finish()
                    .map_err(|err| orders::ls_error(err, orders, names))?;
                let candidate: Vec<f64> =
                    theta.iter().zip(&step.theta).map(|(t, s)| t + s).collect();
                let rel = rel_change(&candidate, &theta);
                let v_try = if minimum_phase(&candidate[d - nc..]) {
                    innovations(orders, k0, &candidate, data, &mut e_try)
                } else {
                    f64::INFINITY
                };
                if v_try < v {
                    theta = candidate;
                    std::mem::swap(&mut e, &mut e_try);
                    v = v_try;
                    lambda = if lambda < 1e-6 { 0.0 } else { lambda / 10.0 };
                    if rel <= p.tol {
                        converged = true;
                        break 'outer;
                    }
                    break;
                }
                if lambda == 0.0 && rel < 1e-6 {
                    // The undamped step is tiny and gives no decrease: the minimum is reached
                    // to within the rounding of V.
                    converged = true;
                    break 'outer;
                }
                lambda = if lambda == 0.0 { 1e-4 } else { lambda * 10.0 };
                if lambda > 1e8 {
                    converged = rel < 1e-6;
                    break 'outer;
                }
            }
        }
        Ok((theta, steps, converged))
    }
}

impl FittedArmax {
    /// The estimator-independent result (model, parameters, diagnostics).
    pub fn into_fitted_model(self) -> FittedModel {
        let (poles, unstable) = orders::poles(&self.polynomial);
        let mut warnings =
            orders::common_warnings(unstable, &poles, self.solution.condition_number);
        warnings.extend(self.warnings);
        let mut diagnostics = Diagnostics {
            converged: Some(self.converged),
            iterations: Some(self.iterations),
            condition_number: Some(self.solution.condition_number),
            poles,
            unstable,
            warnings,
            ..Diagnostics::default()
        };
        let extra = &mut diagnostics.extra;
        extra.insert("method".into(), self.method.as_str().into());
        extra.insert("loss".into(), self.loss.into());
        extra.insert("noise_variance".into(), self.solution.sigma2.into());
        extra.insert("rows".into(), self.solution.rows.into());
        if self.method == ArmaxMethod::Pem {
            extra.insert("els_iterations".into(), self.els_iterations.into());
        }
        FittedModel {
            estimator: ARMAX_ID.to_string(),
            estimator_version: ARMAX_VERSION,
            model: Model::Polynomial(self.polynomial),
            parameters: self.parameters,
            diagnostics,
            series: Default::default(),
        }
    }
}
