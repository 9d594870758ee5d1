//! The filtered regression of the rate template at one candidate delay: rows streamed from the
//! state-variable filters, solved by least squares or by two-stage least squares with
//! instruments from the closed loop's reference (see [`super`] for the equations).

use sysid_core::{Dataset, Error, FitContext, Result};
use sysid_linalg::{LeastSquares, LinalgError};

use super::RATE_FILTER_ORDER;
use crate::fit::{CHECK_EVERY, Column, Unscaled, linalg_error, unscale};
use crate::svf::{Svf, SvfState};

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
pub(super) struct Instruments<'a> {
    pub(super) reference: &'a [f64],
    pub(super) name: String,
    /// Lags of the filtered reference (s), the first 0.
    pub(super) lags: Vec<f64>,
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
pub(super) type Solved = std::result::Result<(Unscaled, f64), LinalgError>;

/// The regression of one fit: filters, rows and columns shared by every candidate delay.
pub(super) struct Problem<'a> {
    pub(super) data: &'a Dataset,
    pub(super) lambda: f64,
    /// Filter of the rate (linear between samples).
    pub(super) fp: Svf,
    /// Filter of the constant 1 (held).
    pub(super) fc: Svf,
    /// Samples each segment loses before its first row: filter transient plus the delay's
    /// (and the instruments' lags') reach back.
    pub(super) lead: usize,
    /// Columns a, b.., c.
    pub(super) columns: Vec<Column>,
    /// Two-stage least squares with these instruments; plain least squares without.
    pub(super) iv: Option<Instruments<'a>>,
    /// First-stage projections of the columns that do not move with the delay (the rate, the
    /// constant, the regressand), once computed.
    pub(super) fixed_stage: std::cell::OnceCell<Vec<Vec<f64>>>,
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
    pub(super) fn columns_with(&self, jacobian: bool) -> Vec<Column> {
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
    pub(super) fn estimate(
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
    pub(super) fn solve_at(&self, tau: f64, ctx: &FitContext) -> Result<(Unscaled, f64)> {
        let cols = self.columns_with(false);
        self.estimate(tau, None, false, ctx)?
            .map_err(|e| linalg_error(e, &cols))
    }

    /// The final solution at the estimated delay, with its noise variance.
    pub(super) fn solve_final(&self, tau: f64, ctx: &FitContext) -> Result<Unscaled> {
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
