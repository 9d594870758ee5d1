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
use sysid_linalg::LinalgError;

mod regression;

use regression::{Instruments, Problem};

use crate::fit::{Column, FittedLse, Unscaled, check_segment_rows, linalg_error};
use crate::params::{Derivative, Instrument, Lse, LseModel};
use crate::svf::{Hold, Svf, transient_samples};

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
