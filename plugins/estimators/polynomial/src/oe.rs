//! Output error, `oe` (MATLAB `oe`, orders `nb nf nk`): the model whose simulation, not its
//! one-step prediction, matches the output.
//!
//! ```text
//! y(k) = sum_i B_i(q)/F(q) u_i(k) + e(k)
//! F = 1 + f1 q^-1 + .. + f_nf q^-nf        (one denominator shared by every input)
//! ```
//!
//! **Loss.** `V(theta) = sum (y(k) - x(k))^2` over the rows `k >= k0 = max(nf, nk+nb-1)` of
//! every segment, where `x = (B/F) u` is simulated from zero state at each segment's first
//! sample (inputs before it count as zero): exactly `scipy.signal.lfilter(b, [1, f..], u)` on
//! one record.
//!
//! **Minimisation.** Levenberg-Marquardt (Gauss-Newton with damping rows `sqrt(lambda)|psi_j|`
//! in the same streamed least squares as `armax`). The gradient columns are
//! `psi_b(lag) = u(k-lag)/F` and `psi_f(i) = -x(k-i)/F`, filtered from each segment's start.
//! The start is the better (lower V) of the ARX estimate with `na = nf` and one
//! instrumental-variable pass on its noise-free simulation; an F with zeros on or outside the
//! unit circle is reflected inside first. **F is kept stable**: a step whose F has a zero at
//! `|z| >= 1` is refused and the damping raised. It stops when the accepted step is below
//! `tol` relative, when no damping finds a decrease of V, or after `max_iter` steps (then
//! `converged: false` and a warning). Standard errors: `sigma^2 (psi^T psi)^-1` at the optimum.
//!
//! **Closed loop.** With a reference in the dataset ([`sysid_core::Dataset::reference`]) the
//! fit is the two-stage method of [`crate::closed_loop`]: the inputs are replaced by the part
//! the reference explains before the output-error fit, so feedback of the output noise cannot
//! bias `B/F`. `diagnostics.extra["closed_loop"]` says so.
//!
//! **Stored as** the equivalent idpoly `A = C = F` ([`sysid_core::Polynomial`]): `A y = B u +
//! C e` with `A = C = F` is `y = B/F u + e`, so every simulator, predictor and exporter handles
//! it unchanged; the parameters are named `b<lag>` and `f1..`.

use sysid_core::{
    Dataset, Diagnostics, Error, FitContext, FittedModel, Model, Parameter, Polynomial, Result,
};
use sysid_linalg::{DEFAULT_BLOCK_ROWS, LeastSquares, LsSolution};

use crate::armax::{minimum_phase, rel_change, stabilise};
use crate::arx::{per_input, solve_arx};
use crate::closed_loop;
use crate::orders::{self, MAX_ORDER, Orders};

/// Estimator id of OE.
pub const OE_ID: &str = "oe";
/// Version of the OE estimator.
pub const OE_VERSION: u32 = 1;
/// Largest accepted `max_iter`.
pub const MAX_ITER: usize = 10_000;

/// Unchecked OE parameters; [`OeParams::check`] turns them into [`CheckedOeParams`].
///
/// | Name | Default | Purpose | Range |
/// |---|---|---|---|
/// | `nb` | 2 | B coefficients per input (one value for all, or one per input) | 0..=100, not all 0 |
/// | `nf` | 2 | order of F (shared by every input) | 0..=100 |
/// | `nk` | 1 | delay per input (samples) | 0..=100 |
/// | `max_iter` | 100 | Levenberg-Marquardt step limit | 1..=10000 |
/// | `tol` | 1e-8 | relative parameter change that stops the iteration | [0, 1) |
#[derive(Debug, Clone, PartialEq)]
pub struct OeParams {
    /// B coefficients: one value for all inputs or one per input.
    pub nb: Vec<usize>,
    /// Order of F.
    pub nf: usize,
    /// Delays: one value for all inputs or one per input.
    pub nk: Vec<usize>,
    /// Step limit.
    pub max_iter: usize,
    /// Relative step that stops the iteration.
    pub tol: f64,
}

impl Default for OeParams {
    fn default() -> Self {
        OeParams {
            nb: vec![2],
            nf: 2,
            nk: vec![1],
            max_iter: 100,
            tol: 1e-8,
        }
    }
}

impl OeParams {
    /// Defaults (`nb=2 nf=2 nk=1`).
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets nb.
    pub fn nb(mut self, nb: impl Into<Vec<usize>>) -> Self {
        self.nb = nb.into();
        self
    }

    /// Sets nf.
    pub fn nf(mut self, nf: usize) -> Self {
        self.nf = nf;
        self
    }

    /// Sets nk.
    pub fn nk(mut self, nk: impl Into<Vec<usize>>) -> Self {
        self.nk = nk.into();
        self
    }

    /// Sets the step limit.
    pub fn max_iter(mut self, max_iter: usize) -> Self {
        self.max_iter = max_iter;
        self
    }

    /// Sets the stopping tolerance.
    pub fn tol(mut self, tol: f64) -> Self {
        self.tol = tol;
        self
    }

    /// Checks the parameters for `n_inputs` inputs.
    ///
    /// Errors ([`Error::InvalidParam`] naming the key): an order above 100, a list whose
    /// length is neither 1 nor `n_inputs`, nb 0 for every input, more than 200 parameters,
    /// `max_iter` outside 1..=10000, `tol` outside [0, 1).
    pub fn check(&self, n_inputs: usize) -> Result<CheckedOeParams> {
        // Orders' layout: the F coefficients take the place of A's.
        let orders = Orders {
            na: self.nf,
            nb: per_input(&self.nb, n_inputs),
            nk: per_input(&self.nk, n_inputs),
            nc: 0,
        };
        if self.nf > MAX_ORDER {
            return Err(Error::param(
                "nf",
                format!("{} is outside the accepted range 0..={MAX_ORDER}", self.nf),
            ));
        }
        orders.validate(n_inputs).map_err(|e| match e {
            Error::InvalidParam { name, reason } if name == "na" => {
                Error::param("nf", reason.replace("lower na, nb or nc", "lower nb or nf"))
            }
            other => other,
        })?;
        if !(1..=MAX_ITER).contains(&self.max_iter) {
            return Err(Error::param(
                "max_iter",
                format!(
                    "{} is outside the accepted range 1..={MAX_ITER}",
                    self.max_iter
                ),
            ));
        }
        if !(0.0..1.0).contains(&self.tol) {
            return Err(Error::param(
                "tol",
                format!("{} is outside the accepted range [0, 1)", self.tol),
            ));
        }
        Ok(CheckedOeParams {
            orders,
            max_iter: self.max_iter,
            tol: self.tol,
            n_inputs,
        })
    }
}

/// Checked OE parameters for a given number of inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedOeParams {
    orders: Orders,
    max_iter: usize,
    tol: f64,
    n_inputs: usize,
}

impl CheckedOeParams {
    /// nf.
    pub fn nf(&self) -> usize {
        self.orders.na
    }

    /// nb per input.
    pub fn nb(&self) -> &[usize] {
        &self.orders.nb
    }

    /// nk per input.
    pub fn nk(&self) -> &[usize] {
        &self.orders.nk
    }
}

/// The OE estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct Oe {
    params: CheckedOeParams,
}

/// A fitted OE model.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedOe {
    /// nf (as `na`), nb and nk.
    pub orders: Orders,
    /// Estimates in column order `b` per input, then `f1..` (MATLAB signs), with the
    /// Gauss-Newton covariance at the optimum.
    pub solution: LsSolution,
    /// The model (idpoly with `A = C = F`).
    pub polynomial: Polynomial,
    /// Named parameters with standard errors.
    pub parameters: Vec<Parameter>,
    /// Loss `V / rows` (simulation error variance).
    pub loss: f64,
    /// Levenberg-Marquardt steps taken.
    pub iterations: usize,
    /// Whether the iteration met its stopping rule.
    pub converged: bool,
    /// With a reference: the share of each input's variance it explains.
    pub reference_explained: Option<Vec<f64>>,
    /// With a reference: the loss of the second, whitened pass (what ranks delays and orders
    /// in closed loop, where the plain simulation loss is dominated by low-frequency noise).
    pub whitened_loss: Option<f64>,
    /// Warnings for the report.
    pub warnings: Vec<String>,
}

/// `theta` layout: `b` per input in column order, then `f1..f_nf` (MATLAB signs).
fn split(orders: &Orders, theta: &[f64]) -> usize {
    theta.len() - orders.na
}

/// The noise-free simulation `x = (B/F) u` per segment from zero state.
fn simulate(orders: &Orders, theta: &[f64], data: &Dataset, x: &mut Vec<f64>) {
    let n = data.len();
    x.clear();
    x.resize(n, 0.0);
    let fb = split(orders, theta);
    let f = &theta[fb..];
    for seg in data.segments() {
        for k in seg.start..seg.end() {
            let mut v = 0.0;
            let mut j = 0;
            for ((&nb, &nk), u) in orders.nb.iter().zip(&orders.nk).zip(&data.inputs) {
                for lag in nk..nk + nb {
                    if k >= seg.start + lag {
                        v += theta[j] * u[k - lag];
                    }
                    j += 1;
                }
            }
            for (i, fi) in f.iter().enumerate() {
                if k > seg.start + i {
                    v -= fi * x[k - 1 - i];
                }
            }
            x[k] = v;
        }
    }
}

/// Simulation loss over the rows `k >= k0` of every segment (infinite when not finite).
fn loss(orders: &Orders, theta: &[f64], data: &Dataset, x: &mut Vec<f64>) -> f64 {
    simulate(orders, theta, data, x);
    let v: f64 = orders::regression_rows(data, orders.k0())
        .iter()
        .flat_map(|r| r.clone())
        .map(|k| (data.output[k] - x[k]).powi(2))
        .sum();
    if v.is_finite() { v } else { f64::INFINITY }
}

/// True when every zero of `F = [1, f..]` lies strictly inside the unit circle.
fn stable(f: &[f64]) -> bool {
    f.is_empty() || (f.iter().all(|v| v.is_finite()) && minimum_phase(f))
}

/// The Gauss-Newton regression at `theta`: the columns `psi` over the rows `k >= k0`, target
/// `y - x`; returns the solver and the column norms.
fn gradient(orders: &Orders, theta: &[f64], data: &Dataset, x: &[f64]) -> (LeastSquares, Vec<f64>) {
    let d = theta.len();
    let fb = split(orders, theta);
    let f = &theta[fb..];
    let nf = f.len();
    let k0 = orders.k0();
    let neg_x: Vec<f64> = x.iter().map(|v| -v).collect();
    let mut sources: Vec<(&[f64], usize)> = Vec::with_capacity(d);
    for ((&nb, &nk), u) in orders.nb.iter().zip(&orders.nk).zip(&data.inputs) {
        for lag in nk..nk + nb {
            sources.push((u, lag));
        }
    }
    for i in 1..=nf {
        sources.push((&neg_x, i));
    }
    let block = DEFAULT_BLOCK_ROWS * 16;
    let mut ls = LeastSquares::new(d);
    let mut norms = vec![0.0; d];
    let mut bufs = vec![vec![0.0; nf + block]; d];
    let mut target = vec![0.0; block];
    for seg in data.segments() {
        if seg.len <= k0 {
            continue;
        }
        for buf in &mut bufs {
            buf[..nf].fill(0.0);
        }
        let mut start = seg.start;
        while start < seg.end() {
            let len = block.min(seg.end() - start);
            for (j, (src, lag)) in sources.iter().enumerate() {
                let buf = &mut bufs[j];
                for t in 0..len {
                    let k = start + t;
                    let mut v = if k >= seg.start + lag {
                        src[k - lag]
                    } else {
                        0.0
                    };
                    for (i, fi) in f.iter().enumerate() {
                        v -= fi * buf[nf + t - 1 - i];
                    }
                    buf[nf + t] = v;
                }
            }
            // Push only the rows k >= seg.start + k0.
            let first = (seg.start + k0).max(start);
            if first < start + len {
                let off = first - start;
                let m = len - off;
                for (j, buf) in bufs.iter().enumerate() {
                    norms[j] += buf[nf + off..nf + len].iter().map(|v| v * v).sum::<f64>();
                }
                for (t, slot) in target[..m].iter_mut().enumerate() {
                    let k = first + t;
                    *slot = data.output[k] - x[k];
                }
                let cols: Vec<&[f64]> = bufs.iter().map(|b| &b[nf + off..nf + len]).collect();
                ls.push_columns(&cols, &target[..m]);
            }
            for buf in bufs.iter_mut() {
                buf.copy_within(len..len + nf, 0);
            }
            start += len;
        }
    }
    (ls, norms.into_iter().map(f64::sqrt).collect())
}

/// ARX `[a.., b..]` (MATLAB signs) to the OE layout `[b.., f..]`, F stabilised.
fn arx_to_oe(orders: &Orders, arx: &[f64]) -> (Vec<f64>, bool) {
    let na = orders.na;
    let mut theta: Vec<f64> = arx[na..].to_vec();
    let f = &arx[..na];
    let reflected = !stable(f);
    if reflected {
        theta.extend(stabilise(f));
    } else {
        theta.extend_from_slice(f);
    }
    (theta, reflected)
}

/// Levenberg-Marquardt on the simulation error from `theta` (see the module docs). Returns the
/// estimate, its loss, the steps taken and whether it converged.
fn lm(
    orders: &Orders,
    mut theta: Vec<f64>,
    work: &Dataset,
    (max_iter, tol): (usize, f64),
    ctx: &FitContext,
    names: &[String],
) -> Result<(Vec<f64>, f64, usize, bool)> {
    let fail = |e| orders::ls_error(e, orders, names);
    let mut x = Vec::with_capacity(work.len());
    let mut v = loss(orders, &theta, work, &mut x);
    if !v.is_finite() {
        return Err(fail(sysid_linalg::LinalgError::NonFinite));
    }
    let d = theta.len();
    let fb = split(orders, &theta);
    let mut x_try = Vec::with_capacity(work.len());
    let mut lambda = 0.0f64;
    let mut converged = false;
    let mut steps = 0;
    'outer: for it in 1..=max_iter {
        ctx.check()?;
        ctx.progress(
            0.1 + 0.85 * it as f64 / max_iter as f64,
            "oe: simulation error",
        );
        steps = it;
        let (ls, norms) = gradient(orders, &theta, work, &x);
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
            let step = trial.finish().map_err(fail)?;
            let cand: Vec<f64> = theta.iter().zip(&step.theta).map(|(t, s)| t + s).collect();
            let rel = rel_change(&cand, &theta);
            let v_try = if stable(&cand[fb..]) {
                loss(orders, &cand, work, &mut x_try)
            } else {
                f64::INFINITY
            };
            if v_try < v {
                theta = cand;
                std::mem::swap(&mut x, &mut x_try);
                let small = (v - v_try) <= 1e-14 * v;
                v = v_try;
                lambda = if lambda < 1e-6 { 0.0 } else { lambda / 10.0 };
                if rel <= tol || small {
                    converged = true;
                    break 'outer;
                }
                break;
            }
            if lambda == 0.0 && rel < 1e-9 {
                converged = true;
                break 'outer;
            }
            lambda = if lambda == 0.0 { 1e-4 } else { lambda * 10.0 };
            if lambda > 1e10 {
                converged = rel < 1e-6;
                break 'outer;
            }
        }
    }
    Ok((theta, v, steps, converged))
}

/// Order of the AR whitening filter of the two-stage fit's second pass.
const WHITENING_ORDER: usize = 8;

/// The AR(8) whitening filter `L = 1 + l1 q^-1 + ..` of the residual `y - x` (least squares),
/// `None` when it cannot be fitted or is not minimum phase.
fn whitening_filter(data: &Dataset, x: &[f64]) -> Option<Vec<f64>> {
    let e: Vec<f64> = data.output.iter().zip(x).map(|(a, b)| a - b).collect();
    let n = WHITENING_ORDER;
    let mut ls = LeastSquares::new(n);
    for rr in data.rows_with_history(n) {
        let (s0, t) = (rr.start, rr.end);
        let cols: Vec<&[f64]> = (1..=n).map(|i| &e[s0 - i..t - i]).collect();
        ls.push_columns(&cols, &e[s0..t]);
    }
    let sol = ls.finish().ok()?;
    let l: Vec<f64> = sol.theta.iter().map(|a| -a).collect();
    (stable(&l) && l.iter().all(|v| v.is_finite())).then_some(l)
}

/// `data` with its output and inputs filtered by the FIR `L = [1, l..]` (per segment, zero
/// history).
fn prefiltered(data: &Dataset, l: &[f64]) -> Dataset {
    let filt = |s: &[f64]| {
        let mut out = s.to_vec();
        for seg in data.segments() {
            for k in seg.start..seg.end() {
                let mut v = s[k];
                for (i, li) in l.iter().enumerate() {
                    if k > seg.start + i {
                        v += li * s[k - 1 - i];
                    }
                }
                out[k] = v;
            }
        }
        out
    };
    let mut d = data.clone();
    d.output = filt(&data.output);
    d.inputs = data.inputs.iter().map(|u| filt(u)).collect();
    d
}

impl Oe {
    /// An estimator with checked parameters.
    pub fn new(params: CheckedOeParams) -> Self {
        Oe { params }
    }

    /// Fits the model to `data` (with its reference, when it has one: see the module docs).
    ///
    /// Errors ([`Error::Data`]): a constant input or reference, too few samples for the
    /// orders, a regressor that is a linear combination of the others (named), non-finite
    /// results; [`Error::InvalidArgument`] when `data` has another number of inputs than the
    /// parameters were checked for; [`Error::Cancelled`] (checked between steps).
    pub fn fit(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedOe> {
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
        let mut warnings = Vec::new();
        let (work, explained) = if data.reference.is_some() {
            ctx.progress(0.05, "oe: first stage on the reference");
            let s1 = closed_loop::stage1(data)?;
            for (e, name) in s1.explained.iter().zip(&data.input_names) {
                if *e < 0.1 {
                    warnings.push(format!(
                        "the reference explains only {:.0} % of input `{name}`'s variance: \
                         the loop is driven mostly by noise here, and the two-stage estimate \
                         is uncertain",
                        100.0 * e
                    ));
                }
            }
            let explained = s1.explained.clone();
            (closed_loop::with_inputs(data, s1.inputs), Some(explained))
        } else {
            (data.clone(), None)
        };
        let names = &data.input_names;
        let fail = |e| orders::ls_error(e, orders, names);
        let rows: usize = orders::regression_rows(&work, orders.k0())
            .iter()
            .map(|r| r.len())
            .sum();
        ctx.check()?;
        // Start: ARX, and one IV pass on its simulation; the lower loss wins.
        let mut arx = solve_arx(orders, orders.k0(), &work).map_err(fail)?;
        orders::to_matlab_signs(&mut arx, orders.na);
        let (mut theta, mut reflected) = arx_to_oe(orders, &arx.theta);
        let mut x = Vec::with_capacity(work.len());
        let mut v = loss(orders, &theta, &work, &mut x);
        if orders.na > 0 && stable(&arx.theta[..orders.na]) {
            let start_iv = closed_loop::iv_on_simulation(orders, &work, &arx.theta)
                .ok()
                .map(|iv| arx_to_oe(orders, &iv));
            if let Some((cand, refl)) = start_iv {
                let vc = loss(orders, &cand, &work, &mut x);
                if vc < v {
                    (theta, reflected, v) = (cand, refl, vc);
                }
            }
        }
        if reflected {
            warnings.push(
                "the starting estimate of F had zeros outside the unit circle; they were \
                 reflected inside before the iteration"
                    .to_string(),
            );
        }
        if !v.is_finite() {
            return Err(fail(sysid_linalg::LinalgError::NonFinite));
        }
        let (mut theta, mut v, mut steps, mut converged) =
            lm(orders, theta, &work, (p.max_iter, p.tol), ctx, names)?;
        let mut whitened_loss = None;
        if explained.is_some() {
            // Second pass of the two-stage fit: weight by the residual's AR whitening filter.
            let mut x = Vec::new();
            simulate(orders, &theta, &work, &mut x);
            if let Some(l) = whitening_filter(&work, &x) {
                let filtered = prefiltered(&work, &l);
                let (t2, _, s2, c2) = lm(
                    orders,
                    theta.clone(),
                    &filtered,
                    (p.max_iter, p.tol),
                    ctx,
                    names,
                )?;
                let mut x2 = Vec::new();
                let v2 = loss(orders, &t2, &work, &mut x2);
                if v2.is_finite() {
                    let mut xf = Vec::new();
                    whitened_loss =
                        Some(loss(orders, &t2, &filtered, &mut xf) / rows.max(1) as f64);
                    (theta, v, steps, converged) = (t2, v2, steps + s2, c2);
                }
            }
        }
        let d = theta.len();
        let mut x = Vec::with_capacity(work.len());
        if !converged {
            warnings.push(format!(
                "the output-error iteration did not converge in {steps} steps; raise max_iter"
            ));
        }
        simulate(orders, &theta, &work, &mut x);
        let (ls, _) = gradient(orders, &theta, &work, &x);
        let mut solution = ls.finish().map_err(fail)?;
        let loss_v = v / rows.max(1) as f64;
        solution.theta.clone_from(&theta);
        solution.sse = v;
        solution.sigma2 = v / rows.saturating_sub(d).max(1) as f64;
        let nf = orders.na;
        let polynomial = self.polynomial(&theta, data.sample_time);
        let mut names_out = Vec::with_capacity(d);
        for ((&nb, &nk), name) in orders.nb.iter().zip(&orders.nk).zip(names) {
            for lag in nk..nk + nb {
                names_out.push(if names.len() > 1 {
                    format!("b{lag}[{name}]")
                } else {
                    format!("b{lag}")
                });
            }
        }
        for i in 1..=nf {
            names_out.push(format!("f{i}"));
        }
        let parameters = names_out
            .into_iter()
            .zip(theta.iter().zip(&solution.std))
            .map(|(name, (&value, &std))| Parameter {
                name,
                value,
                std: Some(std),
            })
            .collect();
        ctx.progress(1.0, "oe: done");
        Ok(FittedOe {
            orders: orders.clone(),
            solution,
            polynomial,
            parameters,
            loss: loss_v,
            iterations: steps,
            converged,
            reference_explained: explained,
            whitened_loss,
            warnings,
        })
    }

    /// The idpoly form `A = C = F` of `theta`.
    fn polynomial(&self, theta: &[f64], sample_time: f64) -> Polynomial {
        let orders = &self.params.orders;
        let fb = split(orders, theta);
        let mut f = vec![1.0];
        f.extend_from_slice(&theta[fb..]);
        let mut b = Vec::with_capacity(orders.nb.len());
        let mut at = 0;
        for (&nb, &nk) in orders.nb.iter().zip(&orders.nk) {
            if nb == 0 {
                b.push(Vec::new());
                continue;
            }
            let mut bi = vec![0.0; nk];
            bi.extend_from_slice(&theta[at..at + nb]);
            at += nb;
            b.push(bi);
        }
        Polynomial {
            sample_time,
            a: f.clone(),
            b,
            c: f,
            nk: orders.nk.clone(),
        }
    }
}

impl FittedOe {
    /// The noise-free simulation `(B/F) u` of the fitted model on `data`'s inputs (zero state
    /// at each segment's start).
    pub fn simulation(&self, data: &Dataset) -> Vec<f64> {
        let mut x = Vec::new();
        simulate(&self.orders, &self.solution.theta, data, &mut x);
        x
    }

    /// The estimator-independent result (model, parameters, diagnostics).
    pub fn into_fitted_model(self) -> FittedModel {
        let (poles, unstable) = orders::poles(&self.polynomial);
        let mut warnings =
            orders::common_warnings(unstable, &poles, self.solution.condition_number);
        warnings.extend(self.warnings);
        let mut diagnostics = Diagnostics {
            condition_number: Some(self.solution.condition_number),
            warnings,
            poles,
            unstable,
            converged: Some(self.converged),
            iterations: Some(self.iterations),
            ..Diagnostics::default()
        };
        let extra = &mut diagnostics.extra;
        extra.insert("loss".into(), self.loss.into());
        extra.insert("rows".into(), self.solution.rows.into());
        extra.insert("structure".into(), "output error: A = C = F".into());
        if let Some(w) = self.whitened_loss {
            extra.insert("loss_whitened".into(), w.into());
        }
        if let Some(explained) = self.reference_explained {
            extra.insert(
                "closed_loop".into(),
                "two-stage: inputs replaced by their reference-explained part (FIR on the \
                 reference) before the output-error fit"
                    .into(),
            );
            extra.insert(
                "reference_explained".into(),
                serde_json::to_value(explained).unwrap_or(serde_json::Value::Null),
            );
        }
        FittedModel {
            estimator: OE_ID.to_string(),
            estimator_version: OE_VERSION,
            model: Model::Polynomial(self.polynomial),
            parameters: self.parameters,
            diagnostics,
            series: Default::default(),
        }
    }
}
