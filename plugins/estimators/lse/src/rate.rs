//! The rate template `p' = -a p + sum_i b_i u_i(t - tau) + c`: one least-squares solve per
//! candidate delay on state-variable-filtered signals, the delay chosen by the smallest
//! equation error.
//!
//! Regression. Every signal goes through `F = lambda^2/(s + lambda)^2` (order 2, one above the
//! model's, so the filtered derivative `s F[p]` is low-passed like the rest):
//!
//! ```text
//! s F[p] = -a F[p] + sum_i b_i F[u_i](t - tau) + c F[1]
//! ```
//!
//! p linear between samples, the commands held; filter and delay commute, and the filtered
//! command delayed by any tau, whole samples and a fraction, is computed exactly
//! ([`crate::svf::Svf::delayed`]): no interpolation of signals or costs.
//!
//! Search. Candidates `delay_min, delay_min + h, .., delay_max` with `h = Ts`, or
//! `(delay_max - delay_min)/200` when that is coarser (at most [`MAX_DELAY_CANDIDATES`]). Each
//! is one QR solve over the same rows: every segment starts its rows after the filter
//! transient plus `floor(delay_max/Ts) + 1` samples, so no candidate reaches before its
//! segment and the costs compare like with like. The cost is the mean squared equation error
//! in the output's units per second squared. Around the best grid delay a golden-section
//! search on the exact cost of fractional delays narrows the bracket between its neighbours to
//! [`REFINE_TOLERANCE`] of a step (about 11 more solves; it assumes the cost has one minimum
//! between the neighbours, which holds near the minimum of a smooth cost). The estimate is the
//! cheapest delay evaluated. `delay_min = delay_max` holds the delay: one solve.
//!
//! One delay for all inputs: the common model carries one delay
//! ([`sysid_core::TransferFunction::delay`]), so core simulates and validates exactly what was
//! fitted; physically the delay of an axis (motor spin-up, ESC and gyro filtering, logging) is
//! common to every motor command mixed into it. Per-input delays would need a model with one
//! delay per numerator.
//!
//! Standard errors are joint in `(a, b.., c, tau)`: one more solve at the estimate with the
//! model's derivative with respect to tau, `-sum_i b_i d/dt F[u_i](t - tau)`, as a last column
//! (the Gauss-Newton step's covariance); at a bound of the range the delay is a constrained
//! estimate and the fit warns. Like every least-squares standard error here they assume white
//! equation errors, so read them as lower bounds.
//!
//! Closed loop. With a controller flying the vehicle, the commands respond to the disturbances
//! that drive the equation error, and least squares is biased (on log171's ACRO roll it gives
//! an unstable a and a gain nine times too small; [`crate::checks`] says so when a or b comes
//! out negative). The loop's external input r (the dataset's reference: a rate target, a pilot
//! stick) drives the commands but not the disturbances, so functions of it are instruments:
//!
//! ```text
//! z = [F[r](t - l_0), .., F[r](t - l_m), s F[r](t) / lambda, F[1]]
//! l_j = j L / m,  m = n_inputs + 1,  L = max(delay_max, m Ts)
//! ```
//!
//! two more instruments than regressors, fixed for every candidate delay. Each solve is then
//! two-stage least squares, both stages QR solves: regress every column of X (and Y) on z,
//! `X^ = P_z X`, then `theta = argmin |P_z Y - X^ theta|^2`. The cost of a delay is that
//! stage's residual, `|P_z (Y - X theta)|^2 / rows` (the part of the equation error the
//! instruments still explain: zero in expectation at the true delay; an exactly identified
//! solve would make it zero for every delay, hence the two extra instruments). The standard
//! errors are `sigma2 (X^T P_z X)^-1` with sigma2 from the equation error itself (one more
//! pass at the estimate). Consistent, with the disturbances as its variance: on the simulated
//! loop of [`sysid_core::signal::ClosedLoop`] it recovers the plant exactly without
//! turbulence and within 2 % (gain) and 1.2 samples (delay) over 480 s with it.

use sysid_core::{Dataset, Error, FitContext, Parameter, Result, TransferFunction};
use sysid_linalg::{LeastSquares, LinalgError};

use crate::fit::{
    CHECK_EVERY, Column, FittedLse, Unscaled, check_segment_rows, linalg_error, unscale,
};
use crate::params::{Derivative, Instrument, Lse, LseModel};
use crate::svf::{Hold, Svf, SvfState, transient_samples};

/// The equation of the rate template with one input, as reported.
pub const RATE_EQUATION: &str = "p' = -a p + b u(t - tau) + c";
/// The equation of the rate template with several inputs, as reported.
pub const RATE_EQUATION_MISO: &str = "p' = -a p + sum_i b[u_i] u_i(t - tau) + c";
/// Order of the state-variable filter of the rate template: one above the model's, so the
/// filtered derivative of the rate is low-passed like the other filtered signals and gyro noise
/// reaches the regression attenuated.
pub const RATE_FILTER_ORDER: usize = 2;
/// Most grid points of the delay search: a range longer than this many sample times is
/// searched on this many evenly spaced delays instead.
pub const MAX_DELAY_CANDIDATES: usize = 201;
/// The refinement around the best grid delay stops when its bracket is this fraction of a grid
/// step.
pub const REFINE_TOLERANCE: f64 = 0.01;
/// Cap on the refinement's evaluations (the golden-section search needs about 11).
const MAX_REFINE: usize = 40;

/// What the delay search did: the cost of every candidate and where it settled.
#[derive(Debug, Clone, PartialEq)]
pub struct DelaySearch {
    /// Candidate delays of the grid (s), `delay_min` up to `delay_max`.
    pub grid: Vec<f64>,
    /// Cost of each grid delay: the mean squared equation error of the filtered regression in
    /// the output's units per second squared (`(rad/s^2)^2` for a body rate in rad/s); with
    /// instruments, that of its projection on the instruments (the two-stage criterion).
    pub cost: Vec<f64>,
    /// Grid step (s): the sample time, or a coarser even step for long ranges.
    pub step: f64,
    /// The delay estimate (s) after refinement between grid points.
    pub estimate: f64,
    /// Cost at the estimate.
    pub cost_at_estimate: f64,
    /// Least-squares solves run (grid and refinement).
    pub evaluations: usize,
    /// `delay_min` or `delay_max` when the estimate sits on that end of the range.
    pub at_bound: Option<&'static str>,
    /// True when `delay_min = delay_max`: the delay was held, not searched.
    pub held: bool,
    /// The closed loop's reference the solves took their instruments from (two-stage least
    /// squares); `None` for plain least squares.
    pub reference: Option<String>,
    /// Lags of the filtered reference among the instruments (s); empty without a reference.
    pub instrument_lags: Vec<f64>,
}

impl DelaySearch {
    /// The diagnostics entry `delay_search`.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "grid_s": self.grid,
            "cost": self.cost,
            "cost_unit": "mean squared filtered equation error, (output unit / s)^2",
            "step_s": self.step,
            "estimate_s": self.estimate,
            "cost_at_estimate": self.cost_at_estimate,
            "evaluations": self.evaluations,
            "at_bound": self.at_bound,
            "held": self.held,
            "method": if self.reference.is_some() {
                "two_stage_least_squares"
            } else {
                "least_squares"
            },
            "reference": self.reference,
            "instrument_lags_s": self.instrument_lags,
        })
    }
}

/// A delay split into whole samples and a fraction of one.
fn split_delay(tau: f64, ts: f64) -> (usize, f64) {
    let x = (tau / ts).max(0.0);
    let mut d = x.floor();
    let mut frac = x - d;
    if frac > 1.0 - 1e-9 {
        d += 1.0;
        frac = 0.0;
    } else if frac < 1e-9 {
        frac = 0.0;
    }
    // tau <= delay_max < the window, checked before: d fits.
    (d as usize, frac)
}

/// A held signal delayed by `d` whole samples and a fraction `frac` of one, through the
/// rate template's filter.
struct Delayed {
    f: Svf,
    d: usize,
    frac: f64,
}

impl Delayed {
    fn new(lambda: f64, ts: f64, tau: f64) -> Result<Self> {
        let (d, frac) = split_delay(tau, ts);
        Ok(Delayed {
            f: Svf::delayed(RATE_FILTER_ORDER, lambda, ts, frac)?,
            d,
            frac,
        })
    }

    /// Writes the filtered delayed signal at sample k into `out` (when given) and advances the
    /// state to k + 1. Before the segment's first sample `a` the signal is taken as its value
    /// there: a transient that the rows' lead covers.
    #[inline]
    fn advance(&self, st: &mut SvfState, u: &[f64], k: usize, a: usize, out: Option<&mut [f64]>) {
        let at = |back: usize| if k >= a + back { u[k - back] } else { u[a] };
        let (prev, cur) = (at(self.d + 1), at(self.d));
        if let Some(out) = out {
            // The value in force at t_k: u(k-d-1) while the fraction runs.
            self.f
                .outputs(st, if self.frac > 0.0 { prev } else { cur }, out);
        }
        self.f.step(st, prev, cur);
    }
}

/// Instruments of the two-stage least squares: the closed loop's reference, filtered like the
/// other signals, at fixed lags, its filtered derivative and the constant.
struct Instruments<'a> {
    reference: &'a [f64],
    name: String,
    /// Lags of the filtered reference (s), the first 0.
    lags: Vec<f64>,
}

impl Instruments<'_> {
    /// Instruments per row: the lags, the derivative at lag 0, the constant.
    fn count(&self) -> usize {
        self.lags.len() + 2
    }
}

/// What receives the rows: (regressors, regressand, instruments).
type RowSink<'s> = dyn FnMut(&[f64], f64, &[f64]) + 's;

/// A solve at one delay: the solution and its cost, or the linear-algebra failure of the last
/// stage (for the caller to name).
type Solved = std::result::Result<(Unscaled, f64), LinalgError>;

/// The regression of one fit: filters, rows and columns shared by every candidate delay.
struct Problem<'a> {
    data: &'a Dataset,
    lambda: f64,
    /// Filter of the rate (linear between samples).
    fp: Svf,
    /// Filter of the constant 1 (held).
    fc: Svf,
    /// Samples each segment loses before its first row: filter transient plus the delay's
    /// (and the instruments' lags') reach back.
    lead: usize,
    /// Columns a, b.., c.
    columns: Vec<Column>,
    /// Two-stage least squares with these instruments; plain least squares without.
    iv: Option<Instruments<'a>>,
    /// First-stage projections of the columns that do not move with the delay (the rate, the
    /// constant, the regressand), once computed.
    fixed_stage: std::cell::OnceCell<Vec<Vec<f64>>>,
}

impl Problem<'_> {
    /// Hands every row at delay `tau` to `sink` as (regressors, regressand, instruments); with
    /// `jacobian = Some(b)` (the physical gains) a last regressor holds the derivative of the
    /// model with respect to tau (s), so that the solve's covariance is the joint one of
    /// `(a, b.., c, tau)` (Gauss-Newton at the estimate). The instruments are empty without a
    /// reference.
    fn stream(
        &self,
        tau: f64,
        jacobian: Option<&[f64]>,
        ctx: &FitContext,
        sink: &mut RowSink<'_>,
    ) -> Result<()> {
        let data = self.data;
        let ts = data.sample_time;
        let fu = Delayed::new(self.lambda, ts, tau)?;
        let fr = match &self.iv {
            Some(iv) => iv
                .lags
                .iter()
                .map(|l| Delayed::new(self.lambda, ts, *l))
                .collect::<Result<Vec<_>>>()?,
            None => Vec::new(),
        };
        let ni = data.n_inputs();
        let width = self.columns.len() + usize::from(jacobian.is_some());
        let mut phi = vec![0.0; width];
        let mut z = vec![0.0; self.iv.as_ref().map_or(0, Instruments::count)];
        let (mut op, mut oc, mut ou) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        let y = &data.output;
        let mut count = 0usize;
        for seg in data.segments() {
            let (a, b) = (seg.start, seg.end());
            let mut sp = SvfState::default();
            let mut sc = SvfState::default();
            let mut su = vec![SvfState::default(); ni];
            let mut sr = vec![SvfState::default(); fr.len()];
            for k in a..b {
                count += 1;
                if count.is_multiple_of(CHECK_EVERY) {
                    ctx.check()?;
                }
                let keep = k - a >= self.lead;
                self.fp.outputs(&sp, y[k], &mut op);
                self.fc.outputs(&sc, 1.0, &mut oc);
                let mut dmodel = 0.0;
                for (i, (u, st)) in data.inputs.iter().zip(su.iter_mut()).enumerate() {
                    fu.advance(st, u, k, a, keep.then_some(&mut ou[..]));
                    if keep {
                        phi[1 + i] = ou[0];
                        if let Some(gains) = jacobian {
                            // d/dtau of (b/lambda) f0[u](t - tau) = -b f1[u](t - tau).
                            dmodel -= gains[i] * ou[1];
                        }
                    }
                }
                if let Some(iv) = &self.iv {
                    let nl = iv.lags.len();
                    for (j, (f, st)) in fr.iter().zip(sr.iter_mut()).enumerate() {
                        f.advance(st, iv.reference, k, a, keep.then_some(&mut ou[..]));
                        if keep {
                            z[j] = ou[0];
                            if j == 0 {
                                z[nl] = ou[1];
                            }
                        }
                    }
                    z[nl + 1] = oc[0];
                }
                if keep {
                    phi[0] = -op[0];
                    phi[1 + ni] = oc[0];
                    if jacobian.is_some() {
                        phi[2 + ni] = dmodel;
                    }
                    sink(&phi, op[1], &z);
                }
                let next = if k + 1 < b { y[k + 1] } else { y[k] };
                self.fp.step(&mut sp, y[k], next);
                self.fc.step(&mut sc, 1.0, 1.0);
            }
        }
        Ok(())
    }

    /// The columns of a solve, with the delay's when `jacobian` is given.
    fn columns_with(&self, jacobian: bool) -> Vec<Column> {
        let mut cols = self.columns.clone();
        if jacobian {
            cols.push(Column::new(
                "tau",
                "the model's derivative with respect to the delay",
                "",
                1.0,
                1.0,
            ));
        }
        cols
    }

    /// The solution at delay `tau` (conditional on it, or joint with it when `jacobian` is
    /// given) and its cost: least squares, or two-stage least squares with the reference's
    /// instruments. `final_solve` gives the two-stage solution its proper noise variance (one
    /// more pass), which the delay search does not need.
    fn estimate(
        &self,
        tau: f64,
        jacobian: Option<&[f64]>,
        final_solve: bool,
        ctx: &FitContext,
    ) -> Result<Solved> {
        ctx.check()?;
        let cols = self.columns_with(jacobian.is_some());
        let l2 = self.lambda * self.lambda;
        let Some(iv) = &self.iv else {
            let mut ls = LeastSquares::new(cols.len());
            self.stream(tau, jacobian, ctx, &mut |x, y, _| ls.push_row(x, y))?;
            return Ok(ls.finish().map(|sol| {
                let cost = l2 * sol.sse / sol.rows.max(1) as f64;
                (unscale(sol, &cols), cost)
            }));
        };
        // Stage 1: every regressor and the regressand projected on the instruments. The rate,
        // the constant and the regressand do not depend on the delay: their projections are
        // computed once, at the first solve.
        let (nx, nz) = (cols.len(), iv.count());
        let ni = self.data.n_inputs();
        let fixed = match self.fixed_stage.get() {
            Some(g) => g,
            None => {
                let mut first: Vec<LeastSquares> = (0..3).map(|_| LeastSquares::new(nz)).collect();
                self.stream(tau, None, ctx, &mut |x, y, z| {
                    first[0].push_row(z, x[0]);
                    first[1].push_row(z, x[1 + ni]);
                    first[2].push_row(z, y);
                })?;
                let mut g = Vec::with_capacity(3);
                for ls in first {
                    g.push(ls.finish().map_err(|e| instrument_error(e, iv))?.theta);
                }
                self.fixed_stage.get_or_init(|| g)
            }
        };
        // The delayed inputs (and the delay's column), projected at this delay.
        let moving: Vec<usize> = (1..=ni).chain(ni + 2..nx).collect();
        let mut first: Vec<LeastSquares> = moving.iter().map(|_| LeastSquares::new(nz)).collect();
        self.stream(tau, jacobian, ctx, &mut |x, _, z| {
            for (ls, j) in first.iter_mut().zip(&moving) {
                ls.push_row(z, x[*j]);
            }
        })?;
        let mut gamma = vec![Vec::new(); nx + 1];
        for (ls, j) in first.into_iter().zip(&moving) {
            gamma[*j] = ls.finish().map_err(|e| instrument_error(e, iv))?.theta;
        }
        gamma[0] = fixed[0].clone();
        gamma[1 + ni] = fixed[1].clone();
        gamma[nx] = fixed[2].clone();
        // Stage 2: least squares of the projected regressand on the projected regressors; its
        // residual is the projection of the equation error on the instruments (the 2SLS cost).
        let dot = |z: &[f64], g: &[f64]| z.iter().zip(g).map(|(a, b)| a * b).sum::<f64>();
        let mut second = LeastSquares::new(nx);
        let mut xh = vec![0.0; nx];
        self.stream(tau, jacobian, ctx, &mut |_, _, z| {
            for (v, g) in xh.iter_mut().zip(&gamma) {
                *v = dot(z, g);
            }
            second.push_row(&xh, dot(z, &gamma[nx]));
        })?;
        let mut sol = match second.finish() {
            Ok(sol) => sol,
            Err(e) => return Ok(Err(e)),
        };
        let cost = l2 * sol.sse / sol.rows.max(1) as f64;
        if final_solve {
            // The noise variance is that of the equation error itself, not of its projection.
            let mut sse = 0.0;
            self.stream(tau, jacobian, ctx, &mut |x, y, _| {
                sse += (y - dot(x, &sol.theta)).powi(2);
            })?;
            let sigma2 = sse / sol.rows.saturating_sub(nx).max(1) as f64;
            let f = if sol.sigma2 > 0.0 {
                sigma2 / sol.sigma2
            } else {
                f64::INFINITY
            };
            for row in &mut sol.covariance {
                for v in row.iter_mut() {
                    *v *= f;
                }
            }
            for v in &mut sol.std {
                *v *= f.sqrt();
            }
            sol.sigma2 = sigma2;
            sol.sse = sse;
        }
        Ok(Ok((unscale(sol, &cols), cost)))
    }

    /// [`Problem::estimate`] conditional on the delay, failures named.
    fn solve_at(&self, tau: f64, ctx: &FitContext) -> Result<(Unscaled, f64)> {
        let cols = self.columns_with(false);
        self.estimate(tau, None, false, ctx)?
            .map_err(|e| linalg_error(e, &cols))
    }

    /// The final solution at the estimated delay, with its noise variance.
    fn solve_final(&self, tau: f64, ctx: &FitContext) -> Result<Unscaled> {
        let cols = self.columns_with(false);
        Ok(self
            .estimate(tau, None, true, ctx)?
            .map_err(|e| linalg_error(e, &cols))?
            .0)
    }
}

/// A first-stage failure: the instruments do not span what they should.
fn instrument_error(e: LinalgError, iv: &Instruments<'_>) -> Error {
    match e {
        LinalgError::RankDeficient { condition, .. } => Error::data(format!(
            "the reference `{}` cannot serve as an instrument: filtered and at the lags {:?} s \
             its values are (nearly) combinations of each other (condition number \
             {condition:.3e}), so it does not move enough within the window; give a reference \
             that moves at the frequencies of the manoeuvres (the rate target), or fit without \
             one (instrument=none)",
            iv.name, iv.lags
        )),
        other => Error::data(format!(
            "the first stage of the instrumental-variable solve failed: {other}"
        )),
    }
}

impl Lse {
    /// `p' = -a p + sum_i b_i u_i(t - tau) + c` on signals filtered by `lambda^2/(s + lambda)^2`,
    /// tau searched over `[delay_min, delay_max]`.
    pub(crate) fn rate_svf(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedLse> {
        let ts = data.sample_time;
        let lambda = self.lambda;
        let (delay_min, delay_max) = (self.delay_min, self.delay_max);
        let skip = transient_samples(RATE_FILTER_ORDER, lambda, ts);
        let columns = rate_columns(data, lambda);
        let held = delay_max <= delay_min;
        let params = columns.len() + usize::from(!held);
        check_segment_rows(data, skip, 0, params, Some(lambda))?;
        let longest = data.segments().iter().map(|s| s.len).max().unwrap_or(0);
        let span = longest.saturating_sub(1) as f64 * ts;
        if delay_max >= span {
            return Err(Error::param(
                "delay_max",
                format!(
                    "the delay search reaches {delay_max} s back, as long as or longer than the \
                     window ({span:.4} s{}): lower delay_max or fit a longer window",
                    if data.segments().len() > 1 {
                        ", its longest segment"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let iv = match (&data.reference, self.instrument) {
            (Some(r), Instrument::Auto) => Some(Instruments {
                reference: r,
                name: data
                    .reference_name
                    .clone()
                    .unwrap_or_else(|| "reference".into()),
                lags: instrument_lags(data.n_inputs(), delay_max, ts),
            }),
            _ => None,
        };
        // Whole samples the longest delay (or instrument lag) reaches back, plus one for a
        // fractional part.
        let reach = iv
            .as_ref()
            .and_then(|iv| iv.lags.last().copied())
            .unwrap_or(0.0)
            .max(delay_max);
        if reach >= span {
            return Err(Error::param(
                "delay_max",
                format!(
                    "the instruments' lags reach {reach} s back, as long as or longer than the \
                     window ({span:.4} s): fit a longer window or without the reference \
                     (instrument=none)"
                ),
            ));
        }
        let history = (reach / ts + 1e-9).floor() as usize + 1;
        let lead = skip + history;
        let rows: usize = data
            .segments()
            .iter()
            .map(|s| s.len.saturating_sub(lead))
            .sum();
        if rows <= params {
            return Err(Error::param(
                "delay_max",
                format!(
                    "after the {skip} samples of filter transient (lambda = {lambda} rad/s) and \
                     the {history} samples the delay search reaches back (delay_max = \
                     {delay_max} s), {rows} regression rows are left for {params} parameters: \
                     lower delay_max, raise lambda or fit a longer window"
                ),
            ));
        }
        let problem = Problem {
            data,
            lambda,
            fp: Svf::new(RATE_FILTER_ORDER, lambda, ts, Hold::Foh)?,
            fc: Svf::new(RATE_FILTER_ORDER, lambda, ts, Hold::Zoh)?,
            lead,
            columns,
            iv,
            fixed_stage: std::cell::OnceCell::new(),
        };

        // The grid: delay_min, delay_min + step, .., delay_max.
        let range = delay_max - delay_min;
        let step = if held {
            ts
        } else {
            ts.max(range / (MAX_DELAY_CANDIDATES - 1) as f64)
        };
        let mut grid = Vec::new();
        if held {
            grid.push(delay_min);
        } else {
            let count = (range / step + 1e-9).floor() as usize;
            grid.extend((0..=count).map(|j| delay_min + j as f64 * step));
            if grid.last().is_some_and(|t| *t < delay_max - 1e-9 * step) {
                grid.push(delay_max);
            }
        }
        let expected = grid.len() + if held { 1 } else { 12 };
        let mut evaluations = 0usize;
        let mut cost = Vec::with_capacity(grid.len());
        let mut best: Option<(f64, Unscaled, f64)> = None;
        let mut keep_best = |tau: f64, sol: Unscaled, c: f64| {
            if best.as_ref().is_none_or(|b| c < b.2) {
                best = Some((tau, sol, c));
            }
        };
        for &tau in &grid {
            ctx.progress(
                0.95 * evaluations as f64 / expected as f64,
                "searching the delay",
            );
            let (sol, c) = problem.solve_at(tau, ctx)?;
            evaluations += 1;
            cost.push(c);
            keep_best(tau, sol, c);
        }
        // Refinement between the neighbours of the best grid delay: golden-section search on
        // the exact cost of fractional delays (the filters hold the delayed command exactly).
        let jbest = cost
            .iter()
            .enumerate()
            .min_by(|x, y| x.1.total_cmp(y.1))
            .map_or(0, |(j, _)| j);
        if grid.len() > 1 {
            let mut lo = grid[jbest.saturating_sub(1)];
            let mut hi = grid[(jbest + 1).min(grid.len() - 1)];
            let r = (5f64.sqrt() - 1.0) / 2.0;
            let mut x1 = hi - r * (hi - lo);
            let mut x2 = lo + r * (hi - lo);
            let (s1, mut c1) = problem.solve_at(x1, ctx)?;
            keep_best(x1, s1, c1);
            let (s2, mut c2) = problem.solve_at(x2, ctx)?;
            keep_best(x2, s2, c2);
            evaluations += 2;
            let mut n = 2;
            while hi - lo > REFINE_TOLERANCE * step && n < MAX_REFINE {
                ctx.progress(
                    0.95 * (evaluations as f64 / expected as f64).min(1.0),
                    "refining the delay",
                );
                if c1 <= c2 {
                    hi = x2;
                    x2 = x1;
                    c2 = c1;
                    x1 = hi - r * (hi - lo);
                    let (s, c) = problem.solve_at(x1, ctx)?;
                    keep_best(x1, s, c);
                    c1 = c;
                } else {
                    lo = x1;
                    x1 = x2;
                    c1 = c2;
                    x2 = lo + r * (hi - lo);
                    let (s, c) = problem.solve_at(x2, ctx)?;
                    keep_best(x2, s, c);
                    c2 = c;
                }
                evaluations += 1;
                n += 1;
            }
        }
        let Some((tau, mut sol, cost_at)) = best else {
            return Err(Error::Internal(
                "the delay search evaluated no delay".into(),
            ));
        };
        if problem.iv.is_some() {
            // The search's two-stage solves skip the noise variance of the equation error.
            sol = problem.solve_final(tau, ctx)?;
        }
        let ni = data.n_inputs();
        let gains: Vec<f64> = sol.theta[1..=ni].to_vec();
        let tol = REFINE_TOLERANCE * step;
        let at_bound = if held {
            None
        } else if tau >= delay_max - tol {
            Some("delay_max")
        } else if tau <= delay_min + tol && delay_min > 0.0 {
            Some("delay_min")
        } else {
            None
        };

        // Joint covariance of (a, b.., c, tau): one more solve with the model's derivative
        // with respect to tau as a last column.
        let mut warnings = Vec::new();
        let mut joint: Option<(Vec<f64>, Vec<Vec<f64>>)> = None;
        if !held {
            match problem.estimate(tau, Some(&gains), true, ctx)? {
                Ok((ext, _)) => joint = Some((ext.std, ext.covariance)),
                Err(LinalgError::RankDeficient { .. }) => warnings.push(
                    "the delay has no standard error: the model does not change with it (the \
                     fitted gains are zero or the input does not move within the delay range); \
                     the other standard errors hold the delay fixed"
                        .to_string(),
                ),
                Err(e) => return Err(linalg_error(e, &problem.columns_with(true))),
            }
        }
        match at_bound {
            Some("delay_max") => warnings.push(format!(
                "the delay estimate {tau:.4} s is at the end of the search range (delay_max = \
                 {delay_max} s): the equation error may fall further for longer delays — raise \
                 delay_max and fit again"
            )),
            Some(_) => warnings.push(format!(
                "the delay estimate {tau:.4} s is at the start of the search range (delay_min = \
                 {delay_min} s): the best delay may be shorter — lower delay_min and fit again"
            )),
            None => {}
        }

        let (std, covariance) = match joint {
            Some((std, cov)) => (std, cov),
            None => (sol.std.clone(), sol.covariance.clone()),
        };
        let mut parameters: Vec<Parameter> = problem
            .columns
            .iter()
            .enumerate()
            .map(|(j, c)| Parameter {
                name: c.param.clone(),
                value: sol.theta[j],
                std: Some(std[j]),
            })
            .collect();
        parameters.push(Parameter {
            name: "tau".into(),
            value: tau,
            std: std.get(problem.columns.len()).copied(),
        });
        let a = sol.theta[0];
        let c = sol.theta[1 + ni];
        let search = DelaySearch {
            grid,
            cost,
            step,
            estimate: tau,
            cost_at_estimate: cost_at,
            evaluations,
            at_bound,
            held,
            reference: problem.iv.as_ref().map(|iv| iv.name.clone()),
            instrument_lags: problem
                .iv
                .as_ref()
                .map_or_else(Vec::new, |iv| iv.lags.clone()),
        };
        ctx.progress(0.95, "done searching");
        Ok(FittedLse {
            model: LseModel::Rate,
            derivative: Derivative::Svf,
            lambda: Some(lambda),
            parameters,
            covariance,
            dynamics: TransferFunction {
                num: gains.iter().map(|b| vec![*b]).collect(),
                den: vec![1.0, a],
                delay: tau,
            },
            forcing: c,
            condition_number: sol.condition_number,
            rows: sol.rows,
            transient_samples: lead,
            sigma2: sol.sigma2,
            warnings,
            delay_search: Some(search),
            findings: Vec::new(),
        })
    }
}

/// Lags of the filtered reference used as instruments: `n_inputs + 2` of them, evenly from 0 to
/// `max(delay_max, (n_inputs + 1) Ts)`, so that there are two more instruments than
/// regressors (the cost of a delay is then the size of the equation error's projection on the
/// instruments, which an exactly identified solve would make zero for every delay).
fn instrument_lags(n_inputs: usize, delay_max: f64, ts: f64) -> Vec<f64> {
    let n = n_inputs + 2;
    let last = delay_max.max((n - 1) as f64 * ts);
    (0..n).map(|j| last * j as f64 / (n - 1) as f64).collect()
}

/// Regression columns of the rate model, `[-f0[p], f0[u_i](t - tau).., f0[1]]`, all scaled by
/// lambda (the regressand is the normalised filtered derivative `f1[p] = f0[p'] / lambda`).
fn rate_columns(data: &Dataset, lambda: f64) -> Vec<Column> {
    let several = data.n_inputs() > 1;
    let mut c = vec![Column::new(
        "a",
        "the filtered rate",
        "the rate does not move, or moves in step with the command: check the output channel \
         and the window",
        lambda,
        1.0,
    )];
    for name in &data.input_names {
        let param = if several {
            format!("b[{name}]")
        } else {
            "b".to_string()
        };
        c.push(Column::new(
            &param,
            &format!("the filtered, delayed input `{name}`"),
            &format!(
                "input `{name}` does not excite the rate, or duplicates another input: choose a \
                 window where it moves, or drop it"
            ),
            lambda,
            1.0,
        ));
    }
    c.push(Column::new(
        "c",
        "the constant 1",
        "the inputs are (nearly) constant, so their gains and the constant offset c cannot be \
         told apart: choose a window where the commands move",
        lambda,
        1.0,
    ));
    c
}
