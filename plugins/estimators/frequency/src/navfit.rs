//! The NAVFIT transfer-function fit (METHODS.md 6; Tischler and Remple): the cost, its
//! Jacobian and a bounded Levenberg-Marquardt minimiser.
//!
//! The model of response `r` (one per input, all over one denominator and one delay) is
//! `T_r(s) = N_r(s) / D(s) exp(-tau s)`, `D` monic. For `n_r` fit points with measured
//! response `H`, coherence `gamma^2`:
//!
//! ```text
//! J_r = (20 / n_r) sum_k W_gamma(k) [ W_g (|T_r|dB - |H|dB)^2 + W_p (angle T_r - angle H)^2 ]
//! W_g = 1, W_p = 0.01745 (per deg^2), W_gamma = [1.58 (1 - exp(-gamma^2))]^2
//! ```
//!
//! (`CoherenceWeight::Compat` uses `exp(-gamma^4)` as an open re-implementation does). Phase
//! differences are wrapped to (-180, 180]. The minimised quantity is `sum_r J_r`; the reported
//! cost is the mean `J` over the responses.
//!
//! Internally the frequency is normalised, `s^ = s / w0` with `w0` the geometric mean of the fit
//! range, so that the coefficients are of comparable size; [`Problem::to_physical`] converts
//! back. The residuals are linear in `ln T`, whose derivatives are simple:
//! `d ln T / d b_j = s^j / N`, `d ln T / d a_i = -s^i / D`, `d ln T / d tau = -s`.

use std::f64::consts::{LN_10, PI};

use nalgebra::{DMatrix, DVector};
use realfft::num_complex::Complex64;

/// Magnitude weight `W_g`.
pub const W_G: f64 = 1.0;
/// Phase weight `W_p` (per degree squared).
pub const W_P: f64 = 0.01745;

/// Which coherence weighting the cost uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CoherenceWeight {
    /// Tischler and Remple: `[1.58 (1 - exp(-gamma^2))]^2`.
    #[default]
    Book,
    /// Compatibility with an open re-implementation: `[1.58 (1 - exp(-gamma^4))]^2`.
    Compat,
}

impl CoherenceWeight {
    /// `W_gamma` for a coherence `g2 = gamma^2`.
    pub fn weight(self, g2: f64) -> f64 {
        let e = match self {
            CoherenceWeight::Book => (-g2).exp(),
            CoherenceWeight::Compat => (-g2 * g2).exp(),
        };
        (1.58 * (1.0 - e)).powi(2)
    }
}

/// The measured response of one input at its fit points.
#[derive(Debug, Clone, PartialEq)]
pub struct FitPoints {
    /// Frequencies (rad/s).
    pub w: Vec<f64>,
    /// Measured (conditioned) response.
    pub h: Vec<Complex64>,
    /// Coherence used for the weighting (partial coherence with several inputs).
    pub coherence: Vec<f64>,
}

#[derive(Debug, Clone)]
struct Prepared {
    s: Vec<Complex64>,
    ln_mag: Vec<f64>,
    phase: Vec<f64>,
    /// sqrt((20 / n) W_gamma) per point.
    c: Vec<f64>,
}

/// A fit problem: responses, orders, delay bounds, in normalised frequency.
#[derive(Debug, Clone)]
pub struct Problem {
    /// Normalising frequency (rad/s).
    pub w0: f64,
    /// Denominator order.
    pub den: usize,
    /// Numerator order of each response (`0` for an input whose response is not fitted:
    /// its numerator is fixed at zero).
    pub num: Vec<usize>,
    /// Which responses take part (false: no fit point passed the coherence threshold).
    pub active: Vec<bool>,
    /// Delay bounds in normalised units (`tau w0`).
    pub tau_lo: f64,
    /// Upper delay bound in normalised units.
    pub tau_hi: f64,
    /// Keep the denominator stable (every root in the closed left half plane): steps that
    /// leave it are refused, unstable starts are reflected into it.
    pub stable: bool,
    resp: Vec<Prepared>,
}

/// Result of one minimisation.
#[derive(Debug, Clone, PartialEq)]
pub struct LmResult {
    /// Parameters (normalised).
    pub x: Vec<f64>,
    /// `sum_r J_r`.
    pub cost: f64,
    /// Iterations used.
    pub iterations: usize,
    /// True when the relative cost change or the step fell below tolerance.
    pub converged: bool,
}

fn wrap_deg(d: f64) -> f64 {
    let mut v = (d + 180.0).rem_euclid(360.0) - 180.0;
    if v == -180.0 {
        v = 180.0;
    }
    v
}

/// `sum_i c[i] s^i` (ascending coefficients), plus `s^lead_pow` when `monic`.
fn poly(c: &[f64], s: Complex64, monic: bool) -> Complex64 {
    let mut v = if monic {
        Complex64::new(1.0, 0.0)
    } else {
        Complex64::new(0.0, 0.0)
    };
    for ci in c.iter().rev() {
        v = v * s + ci;
    }
    if !monic && c.is_empty() {
        return Complex64::new(0.0, 0.0);
    }
    v
}

impl Problem {
    /// A problem from the fit points of each input. `tau` bounds are in seconds.
    pub fn new(
        points: &[FitPoints],
        den: usize,
        num: usize,
        tau: (f64, f64),
        weight: CoherenceWeight,
    ) -> Self {
        let all_w: Vec<f64> = points.iter().flat_map(|p| p.w.iter().copied()).collect();
        let w0 = if all_w.is_empty() {
            1.0
        } else {
            let lo = all_w.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = all_w.iter().copied().fold(0.0, f64::max);
            (lo * hi).sqrt().max(f64::MIN_POSITIVE)
        };
        let resp: Vec<Prepared> = points
            .iter()
            .map(|p| {
                let n = p.w.len().max(1) as f64;
                Prepared {
                    s: p.w.iter().map(|w| Complex64::new(0.0, w / w0)).collect(),
                    ln_mag: p.h.iter().map(|h| h.norm().ln()).collect(),
                    phase: p.h.iter().map(|h| h.arg()).collect(),
                    c: p.coherence
                        .iter()
                        .map(|g| (20.0 / n * weight.weight(*g)).sqrt())
                        .collect(),
                }
            })
            .collect();
        let active = points.iter().map(|p| !p.w.is_empty()).collect();
        Problem {
            w0,
            den,
            num: vec![num; points.len()],
            active,
            tau_lo: tau.0 * w0,
            tau_hi: tau.1 * w0,
            stable: false,
            resp,
        }
    }

    /// The same problem with the denominator kept stable (see [`Problem::stable`]).
    pub fn with_stability(mut self, stable: bool) -> Self {
        self.stable = stable;
        self
    }

    /// The roots of the (normalised) denominator of `x`.
    fn den_roots(&self, x: &[f64]) -> Vec<(f64, f64)> {
        let (a, _) = self.split(x);
        // Ascending and monic: descending is 1, a[n-1], ..., a[0].
        let mut desc = vec![1.0];
        desc.extend(a.iter().rev());
        sysid_core::poles::roots(&desc)
    }

    /// Whether `x` satisfies the stability constraint (always, without it). A root on the
    /// imaginary axis (an integrator) is allowed.
    pub fn admissible(&self, x: &[f64]) -> bool {
        !self.stable || self.den_roots(x).iter().all(|(re, _)| *re <= 0.0)
    }

    /// `x` with every denominator root in the right half plane reflected into the left one
    /// (the numerators and delay kept): a stable start from an unstable seed.
    pub fn reflect(&self, x: &[f64]) -> Vec<f64> {
        if self.admissible(x) {
            return x.to_vec();
        }
        let roots = self.den_roots(x);
        // Expand prod (s - r) with every root's real part made non-positive.
        let mut desc: Vec<Complex64> = vec![Complex64::new(1.0, 0.0)];
        for (re, im) in roots {
            let r = Complex64::new(-re.abs(), im);
            let mut next = vec![Complex64::new(0.0, 0.0); desc.len() + 1];
            for (i, c) in desc.iter().enumerate() {
                next[i] += c;
                next[i + 1] -= c * r;
            }
            desc = next;
        }
        let mut out = x.to_vec();
        // Descending [1, c1, .., cn] to the ascending a[0..n] of `x`.
        for i in 0..self.den {
            out[i] = desc[self.den - i].re;
        }
        out
    }

    /// Whether the delay is a free parameter.
    pub fn fits_delay(&self) -> bool {
        self.tau_hi > self.tau_lo
    }

    fn num_offset(&self, r: usize) -> usize {
        self.den
            + (0..r)
                .filter(|&q| self.active[q])
                .map(|q| self.num[q] + 1)
                .sum::<usize>()
    }

    /// Number of free parameters.
    pub fn n_params(&self) -> usize {
        self.num_offset(self.resp.len()) + usize::from(self.fits_delay())
    }

    /// Number of residuals (two per fit point).
    pub fn n_residuals(&self) -> usize {
        self.resp.iter().map(|p| 2 * p.s.len()).sum()
    }

    /// The delay (normalised) in `x`.
    pub fn tau(&self, x: &[f64]) -> f64 {
        if self.fits_delay() {
            x[x.len() - 1]
        } else {
            self.tau_lo
        }
    }

    /// Denominator (ascending, monic implied) and numerators (ascending, `None` for inactive
    /// responses) in normalised units.
    pub fn split<'a>(&self, x: &'a [f64]) -> (&'a [f64], Vec<Option<&'a [f64]>>) {
        let a = &x[..self.den];
        let b = (0..self.resp.len())
            .map(|r| {
                self.active[r].then(|| {
                    let o = self.num_offset(r);
                    &x[o..o + self.num[r] + 1]
                })
            })
            .collect();
        (a, b)
    }

    /// Packs normalised coefficients into a parameter vector.
    pub fn pack(&self, a: &[f64], b: &[Vec<f64>], tau: f64) -> Vec<f64> {
        let mut x = a.to_vec();
        for (r, br) in b.iter().enumerate() {
            if self.active[r] {
                x.extend_from_slice(br);
            }
        }
        if self.fits_delay() {
            x.push(tau.clamp(self.tau_lo, self.tau_hi));
        }
        x
    }

    /// Residuals into `out` (length [`Self::n_residuals`]); false when one is not finite.
    pub fn residuals(&self, x: &[f64], out: &mut [f64]) -> bool {
        let (a, b) = self.split(x);
        let tau = self.tau(x);
        let mut i = 0;
        for (r, p) in self.resp.iter().enumerate() {
            let Some(br) = b[r] else {
                continue;
            };
            for k in 0..p.s.len() {
                let s = p.s[k];
                let lt = poly(br, s, false).ln() - poly(a, s, true).ln() - s * tau;
                out[i] = p.c[k] * (20.0 / LN_10) * (lt.re - p.ln_mag[k]);
                out[i + 1] = p.c[k] * W_P.sqrt() * wrap_deg((lt.im - p.phase[k]) * 180.0 / PI);
                i += 2;
            }
        }
        out[..i].iter().all(|v| v.is_finite())
    }

    /// The Jacobian of [`Self::residuals`], row-major `n_residuals x n_params`.
    pub fn jacobian(&self, x: &[f64], jac: &mut DMatrix<f64>) {
        let (a, b) = self.split(x);
        jac.fill(0.0);
        let mag = 20.0 / LN_10;
        let ph = W_P.sqrt() * 180.0 / PI;
        let mut row = 0;
        for (r, p) in self.resp.iter().enumerate() {
            let Some(br) = b[r] else {
                continue;
            };
            let off = self.num_offset(r);
            for k in 0..p.s.len() {
                let s = p.s[k];
                let dinv = 1.0 / poly(a, s, true);
                let ninv = 1.0 / poly(br, s, false);
                let c = p.c[k];
                let mut sp = Complex64::new(1.0, 0.0);
                for i in 0..self.den {
                    let d = -sp * dinv;
                    jac[(row, i)] = c * mag * d.re;
                    jac[(row + 1, i)] = c * ph * d.im;
                    sp *= s;
                }
                let mut sp = Complex64::new(1.0, 0.0);
                for j in 0..=self.num[r] {
                    let d = sp * ninv;
                    jac[(row, off + j)] = c * mag * d.re;
                    jac[(row + 1, off + j)] = c * ph * d.im;
                    sp *= s;
                }
                if self.fits_delay() {
                    let col = jac.ncols() - 1;
                    let d = -s;
                    jac[(row, col)] = c * mag * d.re;
                    jac[(row + 1, col)] = c * ph * d.im;
                }
                row += 2;
            }
        }
    }

    /// `J_r` of each response (`None` for inactive ones).
    pub fn costs(&self, x: &[f64]) -> Vec<Option<f64>> {
        let mut res = vec![0.0; self.n_residuals()];
        self.residuals(x, &mut res);
        let mut i = 0;
        self.resp
            .iter()
            .enumerate()
            .map(|(r, p)| {
                if !self.active[r] {
                    return None;
                }
                let n = 2 * p.s.len();
                let j = res[i..i + n].iter().map(|v| v * v).sum();
                i += n;
                Some(j)
            })
            .collect()
    }

    /// `sum_r J_r`, infinite where a residual is not finite.
    pub fn cost(&self, x: &[f64]) -> f64 {
        let mut res = vec![0.0; self.n_residuals()];
        if self.residuals(x, &mut res) {
            res.iter().map(|v| v * v).sum()
        } else {
            f64::INFINITY
        }
    }

    /// Model response of input `r` at `w` (rad/s) for parameters `x`.
    pub fn response(&self, x: &[f64], r: usize, w: f64) -> Complex64 {
        let (a, b) = self.split(x);
        let s = Complex64::new(0.0, w / self.w0);
        match b[r] {
            Some(br) => poly(br, s, false) / poly(a, s, true) * (-s * self.tau(x)).exp(),
            None => Complex64::new(0.0, 0.0),
        }
    }

    /// Physical coefficients: denominator (descending, leading 1), numerators (descending,
    /// `[0]` for inactive inputs) and delay (s), plus the scale of each parameter of `x`
    /// (physical = scale * normalised).
    pub fn to_physical(&self, x: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>, f64, Vec<f64>) {
        let (a, b) = self.split(x);
        let n = self.den as i32;
        let mut scale = Vec::with_capacity(x.len());
        let mut den = vec![1.0];
        for (i, ai) in a.iter().enumerate().rev() {
            den.push(ai * self.w0.powi(n - i as i32));
        }
        scale.extend((0..a.len()).map(|i| self.w0.powi(n - i as i32)));
        let mut nums = Vec::with_capacity(b.len());
        for br in &b {
            match br {
                Some(br) => {
                    nums.push(
                        br.iter()
                            .enumerate()
                            .rev()
                            .map(|(j, bj)| bj * self.w0.powi(n - j as i32))
                            .collect(),
                    );
                    scale.extend((0..br.len()).map(|j| self.w0.powi(n - j as i32)));
                }
                None => nums.push(vec![0.0]),
            }
        }
        if self.fits_delay() {
            scale.push(1.0 / self.w0);
        }
        (den, nums, self.tau(x) / self.w0, scale)
    }
}

/// Levenberg-Marquardt with Marquardt's diagonal scaling, the delay kept in its bounds by
/// projection (and fixed for a step that would push it out of a bound it sits on), and with
/// [`Problem::stable`] the denominator kept stable (an unstable start reflected, a step that
/// would leave the stable region refused like one that raises the cost).
pub fn levenberg_marquardt(problem: &Problem, x0: &[f64], max_iter: usize) -> LmResult {
    let np = problem.n_params();
    let nr = problem.n_residuals();
    let mut x = problem.reflect(x0);
    if problem.fits_delay() {
        let t = x[np - 1].clamp(problem.tau_lo, problem.tau_hi);
        x[np - 1] = t;
    }
    let mut res = vec![0.0; nr];
    let mut cost = if problem.residuals(&x, &mut res) {
        res.iter().map(|v| v * v).sum()
    } else {
        return LmResult {
            x,
            cost: f64::INFINITY,
            iterations: 0,
            converged: false,
        };
    };
    let mut jac = DMatrix::<f64>::zeros(nr, np);
    let mut lambda = 1e-3;
    let mut trial = vec![0.0; np];
    let mut res_new = vec![0.0; nr];
    let mut converged = false;
    let mut iterations = 0;
    while iterations < max_iter {
        iterations += 1;
        problem.jacobian(&x, &mut jac);
        let r = DVector::from_column_slice(&res);
        let jtj = jac.tr_mul(&jac);
        let g = jac.tr_mul(&r);
        let dmax = (0..np).map(|i| jtj[(i, i)]).fold(0.0, f64::max);
        let floor = (dmax * 1e-12).max(1e-300);
        let mut improved = false;
        while lambda < 1e16 {
            let Some(step) = lm_step(&jtj, &g, lambda, floor, problem, &x) else {
                lambda *= 10.0;
                continue;
            };
            for i in 0..np {
                trial[i] = x[i] + step[i];
            }
            if problem.fits_delay() {
                trial[np - 1] = trial[np - 1].clamp(problem.tau_lo, problem.tau_hi);
            }
            let ok = problem.admissible(&trial) && problem.residuals(&trial, &mut res_new);
            let new_cost: f64 = if ok {
                res_new.iter().map(|v| v * v).sum()
            } else {
                f64::INFINITY
            };
            if new_cost < cost {
                let rel = (cost - new_cost) / cost.max(f64::MIN_POSITIVE);
                let xnorm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
                let snorm = (0..np)
                    .map(|i| (trial[i] - x[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                x.copy_from_slice(&trial);
                std::mem::swap(&mut res, &mut res_new);
                cost = new_cost;
                lambda = (lambda / 3.0).max(1e-12);
                improved = true;
                if rel < 1e-12 || snorm <= 1e-10 * (xnorm + 1e-10) {
                    converged = true;
                }
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            // No step lowers the cost at any damping: a (local) minimum to working precision.
            converged = true;
        }
        if converged || cost == 0.0 {
            converged = true;
            break;
        }
    }
    LmResult {
        x,
        cost,
        iterations,
        converged,
    }
}

fn lm_step(
    jtj: &DMatrix<f64>,
    g: &DVector<f64>,
    lambda: f64,
    floor: f64,
    problem: &Problem,
    x: &[f64],
) -> Option<Vec<f64>> {
    let np = jtj.nrows();
    let solve = |fixed_tau: bool| -> Option<DVector<f64>> {
        let mut m = jtj.clone();
        for i in 0..np {
            m[(i, i)] += lambda * jtj[(i, i)].max(floor);
        }
        let mut rhs = -g.clone();
        if fixed_tau {
            let t = np - 1;
            for j in 0..np {
                m[(t, j)] = 0.0;
                m[(j, t)] = 0.0;
            }
            m[(t, t)] = 1.0;
            rhs[t] = 0.0;
        }
        m.cholesky().map(|c| c.solve(&rhs))
    };
    let mut step = solve(false)?;
    if problem.fits_delay() {
        let t = np - 1;
        let at_lo = x[t] <= problem.tau_lo && step[t] < 0.0;
        let at_hi = x[t] >= problem.tau_hi && step[t] > 0.0;
        if at_lo || at_hi {
            step = solve(true)?;
        }
    }
    step.iter()
        .all(|v| v.is_finite())
        .then(|| step.iter().copied().collect())
}

/// Asymptotic standard errors of the normalised parameters at `x`:
/// `sqrt(diag((J^T J)^-1) SSR / (n_res - n_par))`; `None` where `J^T J` is singular or
/// there are no spare residuals.
pub fn standard_errors(problem: &Problem, x: &[f64]) -> Option<Vec<f64>> {
    let np = problem.n_params();
    let nr = problem.n_residuals();
    if nr <= np {
        return None;
    }
    let mut jac = DMatrix::<f64>::zeros(nr, np);
    problem.jacobian(x, &mut jac);
    let cost = problem.cost(x);
    let sigma2 = cost / (nr - np) as f64;
    let inv = jac.tr_mul(&jac).try_inverse()?;
    let out: Vec<f64> = (0..np).map(|i| (inv[(i, i)] * sigma2).sqrt()).collect();
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn second_order(w: f64) -> Complex64 {
        // 100 / (s^2 + 6 s + 100) e^{-0.06 s}
        let s = Complex64::new(0.0, w);
        Complex64::new(100.0, 0.0) / (s * s + 6.0 * s + 100.0) * (-s * 0.06).exp()
    }

    fn points() -> FitPoints {
        let w: Vec<f64> = (0..20)
            .map(|k| 1.0 * (40.0f64).powf(k as f64 / 19.0))
            .collect();
        FitPoints {
            h: w.iter().map(|w| second_order(*w)).collect(),
            coherence: vec![0.95; w.len()],
            w,
        }
    }

    #[test]
    fn the_exact_model_has_zero_cost_and_the_jacobian_matches_finite_differences() {
        let p = Problem::new(&[points()], 2, 0, (0.0, 0.1), CoherenceWeight::Book);
        let w0 = p.w0;
        let exact = p.pack(
            &[100.0 / (w0 * w0), 6.0 / w0],
            &[vec![100.0 / (w0 * w0)]],
            0.06 * w0,
        );
        assert!(p.cost(&exact) < 1e-20, "{}", p.cost(&exact));
        let x: Vec<f64> = exact.iter().map(|v| v * 1.1).collect();
        let mut jac = DMatrix::zeros(p.n_residuals(), p.n_params());
        p.jacobian(&x, &mut jac);
        let mut r0 = vec![0.0; p.n_residuals()];
        let mut r1 = r0.clone();
        for j in 0..p.n_params() {
            let h = 1e-7 * x[j].abs().max(1e-3);
            let mut xp = x.clone();
            xp[j] += h;
            let mut xm = x.clone();
            xm[j] -= h;
            p.residuals(&xp, &mut r1);
            p.residuals(&xm, &mut r0);
            for i in 0..p.n_residuals() {
                let fd = (r1[i] - r0[i]) / (2.0 * h);
                assert!(
                    (fd - jac[(i, j)]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "{i},{j}"
                );
            }
        }
    }

    #[test]
    fn levenberg_marquardt_recovers_the_model_from_a_perturbed_start() {
        let p = Problem::new(&[points()], 2, 0, (0.0, 0.1), CoherenceWeight::Book);
        let w0 = p.w0;
        let x0 = p.pack(
            &[80.0 / (w0 * w0), 9.0 / w0],
            &[vec![70.0 / (w0 * w0)]],
            0.02 * w0,
        );
        let r = levenberg_marquardt(&p, &x0, 200);
        let (den, num, tau, _) = p.to_physical(&r.x);
        assert!(r.cost < 1e-10, "{r:?}");
        assert!(
            (den[1] - 6.0).abs() < 1e-6 && (den[2] - 100.0).abs() < 1e-5,
            "{den:?}"
        );
        assert!((num[0][0] - 100.0).abs() < 1e-5 && (tau - 0.06).abs() < 1e-8);
    }

    #[test]
    fn with_stability_enforced_a_pole_below_the_band_cannot_cross_into_the_right_half_plane() {
        // 2 / (s - 0.5), measured over 5-50 rad/s only: the free fit finds the unstable pole,
        // the constrained one stops on the imaginary axis and keeps the in-band gain.
        let w: Vec<f64> = (0..20).map(|k| 5.0 * 10f64.powf(k as f64 / 19.0)).collect();
        let pts = FitPoints {
            h: w.iter()
                .map(|w| Complex64::new(2.0, 0.0) / Complex64::new(-0.5, *w))
                .collect(),
            coherence: vec![0.95; w.len()],
            w,
        };
        let free = Problem::new(
            std::slice::from_ref(&pts),
            1,
            0,
            (0.0, 0.0),
            CoherenceWeight::Book,
        );
        let w0 = free.w0;
        let x0 = free.pack(&[1.0 / w0], &[vec![1.0 / w0]], 0.0);
        let r = levenberg_marquardt(&free, &x0, 500);
        let (den, _, _, _) = free.to_physical(&r.x);
        assert!((den[1] + 0.5).abs() < 1e-6, "{den:?}");
        let stable = free.with_stability(true);
        assert!(!stable.admissible(&r.x));
        let r = levenberg_marquardt(&stable, &r.x, 500);
        assert!(stable.admissible(&r.x));
        let (den, num, _, _) = stable.to_physical(&r.x);
        assert!(den[1] >= 0.0 && den[1] < 0.5, "{den:?}");
        assert!((num[0][0] - 2.0).abs() < 0.1, "{num:?}");
    }

    #[test]
    fn the_delay_stays_inside_its_bounds() {
        let p = Problem::new(&[points()], 2, 0, (0.0, 0.03), CoherenceWeight::Book);
        let w0 = p.w0;
        let x0 = p.pack(&[1.0, 0.1], &[vec![1.0]], 0.0);
        let r = levenberg_marquardt(&p, &x0, 300);
        let tau = p.tau(&r.x) / w0;
        assert!((0.0..=0.03 + 1e-15).contains(&tau), "{tau}");
    }

    #[test]
    fn coherence_weights_follow_the_book_and_the_compatibility_switch() {
        let g2 = 0.64f64;
        let book = (1.58 * (1.0 - (-0.64f64).exp())).powi(2);
        let compat = (1.58 * (1.0 - (-(0.64f64 * 0.64)).exp())).powi(2);
        assert!((CoherenceWeight::Book.weight(g2) - book).abs() < 1e-15);
        assert!((CoherenceWeight::Compat.weight(g2) - compat).abs() < 1e-15);
        assert!((CoherenceWeight::Book.weight(1.0) - 0.9980).abs() < 1e-3);
    }

    #[test]
    fn phase_differences_wrap_into_the_half_open_interval() {
        assert_eq!(wrap_deg(190.0), -170.0);
        assert_eq!(wrap_deg(-180.0), 180.0);
        assert_eq!(wrap_deg(540.0), 180.0);
        assert!((wrap_deg(-359.0) - 1.0).abs() < 1e-12);
    }
}
