//! The CIA recursion, sample by sample: filters and estimator integrated over one sample
//! interval at a time. Usable on its own (onboard, streaming) or through [`crate::Cia`].
//!
//! # Why the information form
//!
//! The estimator of METHODS.md 2,
//!
//! ```text
//! Omega' = -Gamma rho rho^T Omega + Gamma rho zeta~
//! Gamma' = -Gamma rho rho^T Gamma + alpha Gamma
//! ```
//!
//! is a Riccati equation in `Gamma`: stiff when `Gamma(0)` is large (the paper uses 1000 I) and
//! prone to losing symmetry and definiteness under explicit integration. Its inverse
//! `P = Gamma^-1` and `q = P Omega` obey *linear* equations,
//!
//! ```text
//! P' = rho rho^T - alpha P,     q' = rho zeta~ - alpha q,
//! ```
//!
//! (differentiate `P Gamma = I` and `q = P Omega`), so over one sample interval of length h
//!
//! ```text
//! P(t+h) = e^(-alpha h) P(t) + int_0^h e^(-alpha (h - tau)) rho(t+tau) rho(t+tau)^T dtau
//! ```
//!
//! and likewise for `q`. This is unconditionally stable, keeps `P` symmetric (only one
//! triangle is accumulated) and positive definite (a decayed positive definite matrix plus
//! positive semidefinite terms), and `Omega = P^-1 q`, `Gamma = P^-1` are recovered only when
//! asked for. The estimate is the exponentially weighted continuous-time least-squares solution
//! regularised by `Gamma(0)^-1`, exactly the solution of the ODE pair above.
//!
//! # What is exact and what is assumed between samples
//!
//! The filters are integrated exactly for an input held over each sample interval
//! (zero-order hold) and an output linear between samples ([`crate::filter`]). The integrands
//! `rho rho^T`, `rho zeta~` are taken linear between their values at the samples, and the
//! integral is then exact (weights `c0`, `c1` of [`trapezoid_weights`], which include the
//! forgetting): the trapezoidal rule with exponential weights. Sample instants are where the
//! output is measured; in between, `zeta~ = s^n y / D(s)` would contain the raw interpolation
//! error of the output (`y - y_linear`, of order `Ts^2 y''/8`) undamped, which biases the
//! estimate by about `(lambda Ts)^2 / 8` (a three-point Gauss rule inside the interval did
//! exactly that in development). At the samples the equation error is the filtered
//! interpolation error only, and the estimate of a noise-free record converges to the true
//! parameters as `Ts^2` (tests/discretisation.rs).

use nalgebra::{DMatrix, DVector};
use sysid_core::{Error, Result};

use crate::filter::DiscreteFilter;
use crate::params::{CheckedCiaParams, Template};

/// The accumulated data part of `P` and `q` at one moment, to difference later into the
/// contribution of a stretch of the record.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Time (s since the start).
    pub time: f64,
    /// Data part of `P`, upper triangle row-major.
    pub info: Vec<f64>,
    /// `q`.
    pub q: Vec<f64>,
}

/// The running filter and estimator state.
#[derive(Debug, Clone)]
pub struct Recursion {
    filter: DiscreteFilter,
    n: usize,
    /// Regressor column -> index into `x` (`[zeta; sigma; kappa]`, n each).
    cols: Vec<usize>,
    /// Filter states at the current sample.
    x: Vec<f64>,
    scratch: Vec<f64>,
    rho: Vec<f64>,
    /// Output at the current sample.
    y: f64,
    /// Data part of `P` less the current sample's end weight: `P_data = info + c1 rho rho^T`
    /// (upper triangle, row-major p x p).
    info: Vec<f64>,
    /// `q` less the current sample's end weight, likewise.
    q: Vec<f64>,
    /// `int e^(-alpha (t - s)) zeta~^2 ds` less the current sample's end weight.
    r: f64,
    /// `e^(-alpha t)`: the weight left on `P(0) = Gamma(0)^-1`.
    decay: f64,
    /// `int_0^t e^(-alpha (t - s)) ds`.
    weight: f64,
    prior: f64,
    alpha: f64,
    step_decay: f64,
    /// `int_0^h e^(-alpha (h - tau)) dtau`, computed without cancellation.
    step_weight: f64,
    /// Trapezoid weights of the sample at the start (`c0`) and end (`c1`) of an interval.
    c0: f64,
    c1: f64,
    time: f64,
    /// True when the current sample ended an estimator interval, so that its end weight `c1`
    /// is still to be added (see `info`).
    pending: bool,
}

impl Recursion {
    /// A recursion at `t = 0` (filters at rest, `Omega(0) = 0`, `Gamma(0) = gamma0 I`) for
    /// samples `ts` seconds apart.
    pub fn new(params: &CheckedCiaParams, ts: f64) -> Result<Self> {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(Error::arg(
                "--ts",
                format!("sample time must be a positive number of seconds, got {ts}"),
            ));
        }
        let p = params.params();
        let d = params.filter_coefficients();
        let n = d.len();
        let filter = DiscreteFilter::new(d, ts)?;
        let cols: Vec<usize> = match p.template {
            // rho = [zeta_2, sigma_1, kappa_1]: a2 is held at 0.
            Template::Altitude => vec![1, n, 2 * n],
            Template::Ct => {
                let mut c: Vec<usize> = (0..n).rev().collect();
                c.extend((0..=p.m).rev().map(|j| n + j));
                if p.constant {
                    c.push(2 * n);
                }
                c
            }
        };
        let dim = cols.len();
        let alpha = p.alpha;
        let (c0, c1) = trapezoid_weights(alpha, ts);
        Ok(Recursion {
            filter,
            n,
            cols,
            x: vec![0.0; 3 * n],
            scratch: vec![0.0; 3 * n],
            rho: vec![0.0; dim],
            y: 0.0,
            info: vec![0.0; dim * dim],
            q: vec![0.0; dim],
            r: 0.0,
            decay: 1.0,
            weight: 0.0,
            prior: 1.0 / p.gamma0,
            alpha,
            step_decay: (-alpha * ts).exp(),
            step_weight: -(-alpha * ts).exp_m1() / alpha,
            c0,
            c1,
            time: 0.0,
            pending: false,
        })
    }

    /// Number of estimated parameters.
    pub fn dim(&self) -> usize {
        self.cols.len()
    }

    /// Time since the start (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Advances one sample interval: output `y0` at its start and `y1` at its end (linear in
    /// between), input `u0` held over it.
    pub fn step(&mut self, y0: f64, y1: f64, u0: f64) {
        let dim = self.cols.len();
        // The start sample's regressor, with the output given for it.
        for (r, &c) in self.rho.iter_mut().zip(&self.cols) {
            *r = self.x[c];
        }
        let target = self.filter.top(&self.x[..self.n], y0);
        // info_(k+1) = e info_k + (e c1 + c0) rho_k rho_k^T: the end weight c1 of sample k,
        // carried over one interval, joins its start weight c0.
        let e = self.step_decay;
        let w = e * self.c1 + self.c0;
        for a in 0..dim {
            let wa = w * self.rho[a];
            let row = &mut self.info[a * dim + a..(a + 1) * dim];
            for (v, r) in row.iter_mut().zip(&self.rho[a..]) {
                *v = e * *v + wa * r;
            }
            self.q[a] = e * self.q[a] + wa * target;
        }
        self.r = e * self.r + w * target * target;
        self.advance(y0, y1, u0);
        self.decay *= e;
        self.weight = self.weight * e + self.step_weight;
        self.pending = true;
    }

    fn advance(&mut self, y0: f64, y1: f64, u0: f64) {
        self.advance_filters(y0, y1, u0);
        self.time += self.filter.ts;
    }

    fn advance_filters(&mut self, y0: f64, y1: f64, u0: f64) {
        let n = self.n;
        let slope = (y1 - y0) / self.filter.ts;
        let map = &self.filter.step;
        let (x_y, rest) = self.x.split_at(n);
        let (x_u, x_c) = rest.split_at(n);
        let (s_y, rest) = self.scratch.split_at_mut(n);
        let (s_u, s_c) = rest.split_at_mut(n);
        map.apply(x_y, y0, slope, s_y);
        map.apply(x_u, u0, 0.0, s_u);
        map.apply(x_c, 1.0, 0.0, s_c);
        std::mem::swap(&mut self.x, &mut self.scratch);
        self.y = y1;
    }

    /// Advances the filters only, over one sample interval, leaving the estimator as it is:
    /// the warm-up that lets initial-condition transients of the filters die out.
    pub fn step_filters(&mut self, y0: f64, y1: f64, u0: f64) {
        self.advance(y0, y1, u0);
    }

    /// Starts a new segment (a separate experiment, e.g. after a logging gap): the current
    /// sample's pending end weight is added to the sums, the filters are put at rest and the
    /// estimator keeps what it has learnt. No time passes for the estimator: the gap carries
    /// no data and forgets nothing. Warm the filters up on the new segment with
    /// [`Recursion::warm_filters`] before estimating again.
    pub fn restart_filters(&mut self) {
        if self.pending {
            let (info, q, r) = self.sums();
            self.info = info;
            self.q = q;
            self.r = r;
            self.pending = false;
        }
        self.x.fill(0.0);
        self.y = 0.0;
    }

    /// Advances the filters only, like [`Recursion::step_filters`], without advancing the
    /// estimator's clock: the warm-up of a segment after [`Recursion::restart_filters`].
    pub fn warm_filters(&mut self, y0: f64, y1: f64, u0: f64) {
        self.advance_filters(y0, y1, u0);
    }

    /// `Omega` without the prior: `D^-1 q` with `D` the data part of `P`, or `None` when the
    /// data alone do not determine it. Compared with [`Recursion::omega`] it shows how much
    /// `Gamma(0)` still pulls the estimate toward `Omega(0) = 0`.
    pub fn omega_without_prior(&self) -> Option<Vec<f64>> {
        let p = self.data_information();
        let dim = self.dim();
        let s: Vec<f64> = (0..dim)
            .map(|i| {
                let v = p[(i, i)];
                if v > 0.0 && v.is_finite() {
                    1.0 / v.sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        if s.contains(&0.0) {
            return None;
        }
        let scaled = DMatrix::from_fn(dim, dim, |i, j| p[(i, j)] * s[i] * s[j]);
        let chol = scaled.cholesky()?;
        let (_, q, _) = self.sums();
        let rhs = DVector::from_iterator(dim, q.iter().zip(&s).map(|(q, s)| q * s));
        let z = chol.solve(&rhs);
        Some(z.iter().zip(&s).map(|(z, s)| z * s).collect())
    }

    /// The regressor `rho~` and the filtered derivative `zeta~` at the current sample.
    pub fn regressor(&self) -> (Vec<f64>, f64) {
        let rho = self.cols.iter().map(|&c| self.x[c]).collect();
        (rho, self.filter.top(&self.x[..self.n], self.y))
    }

    /// `(info, q, r)` with the current sample's end weight added: the data sums up to now.
    fn sums(&self) -> (Vec<f64>, Vec<f64>, f64) {
        let dim = self.cols.len();
        let (rho, target) = self.regressor();
        let mut info = self.info.clone();
        let mut q = self.q.clone();
        if self.pending {
            for a in 0..dim {
                for b in a..dim {
                    info[a * dim + b] += self.c1 * rho[a] * rho[b];
                }
                q[a] += self.c1 * rho[a] * target;
            }
        }
        let r = if self.pending {
            self.r + self.c1 * target * target
        } else {
            self.r
        };
        (info, q, r)
    }

    /// The accumulated sums now.
    pub fn snapshot(&self) -> Snapshot {
        let (info, q, _) = self.sums();
        Snapshot {
            time: self.time,
            info,
            q,
        }
    }

    /// Forgetting rate alpha (1/s).
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// True while every accumulated quantity is finite.
    pub fn is_finite(&self) -> bool {
        self.info.iter().all(|v| v.is_finite())
            && self.q.iter().all(|v| v.is_finite())
            && self.r.is_finite()
            && self.x.iter().all(|v| v.is_finite())
    }

    /// `P = Gamma^-1` (symmetric, full).
    pub fn information(&self) -> DMatrix<f64> {
        let mut p = self.data_information();
        let prior = self.decay * self.prior;
        for i in 0..p.nrows() {
            p[(i, i)] += prior;
        }
        p
    }

    /// The data part of `P` (without the decayed `Gamma(0)^-1`), symmetric, full.
    pub fn data_information(&self) -> DMatrix<f64> {
        let dim = self.cols.len();
        let (info, _, _) = self.sums();
        DMatrix::from_fn(dim, dim, |i, j| {
            let (a, b) = if i <= j { (i, j) } else { (j, i) };
            info[a * dim + b]
        })
    }

    /// `Omega = P^-1 q`, by a Cholesky solve of the diagonally scaled `P`.
    pub fn omega(&self) -> Result<Vec<f64>> {
        let (chol, s) = self.factor()?;
        let (_, q, _) = self.sums();
        let rhs = DVector::from_iterator(self.dim(), q.iter().zip(&s).map(|(q, s)| q * s));
        let z = chol.solve(&rhs);
        Ok(z.iter().zip(&s).map(|(z, s)| z * s).collect())
    }

    /// `Gamma = P^-1` (symmetrised).
    pub fn gamma(&self) -> Result<DMatrix<f64>> {
        let (chol, s) = self.factor()?;
        let dim = self.dim();
        let inv = chol.inverse();
        let g = DMatrix::from_fn(dim, dim, |i, j| {
            // The product s_i s_j first, so that (i, j) and (j, i) round identically.
            0.5 * (inv[(i, j)] + inv[(j, i)]) * (s[i] * s[j])
        });
        Ok(g)
    }

    /// `(J, W)`: the weighted integral of the squared filtered-equation error at `omega`,
    /// `J = int e^(-alpha (t-s)) (zeta~ - rho^T omega)^2 ds`, and the total weight
    /// `W = int e^(-alpha (t-s)) ds`.
    pub fn residual_integral(&self, omega: &[f64]) -> (f64, f64) {
        let dim = self.dim();
        let (info, q, r) = self.sums();
        let mut quad = 0.0;
        for a in 0..dim {
            for b in 0..dim {
                let (i, j) = if a <= b { (a, b) } else { (b, a) };
                quad += omega[a] * info[i * dim + j] * omega[b];
            }
        }
        let lin: f64 = omega.iter().zip(&q).map(|(o, q)| o * q).sum();
        ((r - 2.0 * lin + quad).max(0.0), self.weight)
    }

    fn factor(&self) -> Result<(nalgebra::Cholesky<f64, nalgebra::Dyn>, Vec<f64>)> {
        let p = self.information();
        if !self.is_finite() || p.iter().any(|v| !v.is_finite()) {
            return Err(overflow(self.time));
        }
        let s: Vec<f64> = (0..self.dim())
            .map(|i| {
                let v = p[(i, i)];
                if v > 0.0 && v.is_finite() {
                    1.0 / v.sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        let lost = || {
            Error::data(format!(
                "the information matrix Gamma^-1 lost positive definiteness at t = {:.3} s: \
                 the data stopped exciting the model while alpha forgot the past; lower \
                 `alpha` or choose a window where the input moves",
                self.time
            ))
        };
        if s.contains(&0.0) {
            return Err(lost());
        }
        let scaled = DMatrix::from_fn(self.dim(), self.dim(), |i, j| p[(i, j)] * s[i] * s[j]);
        let chol = scaled.cholesky().ok_or_else(lost)?;
        Ok((chol, s))
    }
}

/// Exact weights of the start and end values of an integrand linear over `[0, h]` in
/// `int_0^h e^(-alpha (h - tau)) f(tau) dtau = c0 f(0) + c1 f(h)`:
/// `c0 = h (1 - e^-b (1 + b)) / b^2`, `c1 = h (b - 1 + e^-b) / b^2`, `b = alpha h` (series for
/// small b, where the closed forms cancel).
pub fn trapezoid_weights(alpha: f64, h: f64) -> (f64, f64) {
    let b = alpha * h;
    if b < 1e-3 {
        (
            h * (0.5 - b / 3.0 + b * b / 8.0 - b * b * b / 30.0),
            h * (0.5 - b / 6.0 + b * b / 24.0 - b * b * b / 120.0),
        )
    } else {
        let e = (-b).exp();
        (
            h * (1.0 - e * (1.0 + b)) / (b * b),
            h * (b - 1.0 + e) / (b * b),
        )
    }
}

/// The error for sums that left the range of double precision.
pub(crate) fn overflow(t: f64) -> Error {
    Error::data(format!(
        "numerical overflow in the filters or the estimator by t = {t:.3} s: the signals are \
         too large; rescale the input or output (e.g. a channel expression with a factor)"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trapezoid_weights_integrate_linear_functions_exactly() {
        // int_0^h e^(-a (h - t)) (p + r t) dt = p (1 - e^(-ah))/a + r (h/a - (1 - e^(-ah))/a^2).
        // (alpha h = 2e-6 takes the series, 1e-3 and up the closed form.)
        for (a, h) in [(1e-4, 0.02), (2e-3, 0.5), (0.5, 0.1), (3.0, 1.0)] {
            let (c0, c1) = trapezoid_weights(a, h);
            let (p, r) = (1.3, -0.7);
            let e = (-a * h).exp();
            let one = -(-a * h).exp_m1() / a;
            let want = p * one + r * (h / a - one / a);
            let got = c0 * p + c1 * (p + r * h);
            assert!(
                (got - want).abs() < 1e-9 * want.abs(),
                "a {a} h {h}: {got} vs {want}"
            );
            assert!(c0 > 0.0 && c1 > 0.0 && e > 0.0);
        }
    }
}
