//! State-variable filters `(s + lambda)^-n` and the filtered derivatives they give, discretised
//! exactly between samples.
//!
//! A signal x filtered by `lambda^n / (s + lambda)^n` has exactly known derivatives up to order
//! n: `f_k[x] = p^k / (p + 1)^n x` with `p = s / lambda` (time normalised by the filter's
//! bandwidth), k = 0..=n. Normalising time keeps the filter's coefficients binomial (at most
//! 252 for n = 10) whatever lambda is, so high orders and fast filters stay well conditioned;
//! the estimators undo the scaling on the parameters (`s^k = lambda^k p^k`).
//!
//! Realisation: controllable canonical form of `D(p) = (p + 1)^n = p^n + d1 p^(n-1) + .. + dn`,
//! states `x_i = p^(i-1)/D(p) x` (i = 1..n), so `f_k = x_(k+1)` for k < n and
//! `f_n = x - sum_i d_(n-i+1) x_i`. Between samples the input is either held (zero-order hold:
//! actuator commands, which is how inputs are resampled) or linear (first-order hold: smooth
//! measured outputs, resampled linearly); both are exact for such inputs, through the matrix
//! exponential of an augmented system.
//!
//! A held input delayed by `tau = (d + phi) Ts` (d whole samples, `0 <= phi < 1`) is again
//! piecewise constant, but switches `phi Ts` after each sample time: over `[t_k, t_k+1]` it is
//! `u(k-d-1)` for `phi Ts`, then `u(k-d)`. Its exact discretisation
//! `x(k+1) = Phi x(k) + Gamma(Ts) u(k-d-1) + Gamma((1 - phi) Ts) (u(k-d) - u(k-d-1))`
//! ([`Svf::delayed`], `Gamma(h)` the held-input response over `h`) has the shape of the
//! first-order hold's update, so the same [`Svf::step`] runs it. Filter and delay commute, so
//! this is the filtered command at `t - tau`, exactly, for any fractional delay.

use nalgebra::DMatrix;
use sysid_core::{Error, Result};

/// Highest filter order.
pub const MAX_ORDER: usize = 10;

/// How a sampled signal is taken to behave between samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hold {
    /// Held constant until the next sample (commands, zero-order hold).
    Zoh,
    /// Linear between samples (measured smooth signals, first-order hold).
    Foh,
    /// Held, but switching this fraction of a period (in `[0, 1)`) after each sample time: a
    /// held command delayed by a fraction of a sample ([`Svf::delayed`]). [`Svf::step`] takes
    /// the value in force at the sample time and the one it switches to.
    Delayed(f64),
}

/// A discretised state-variable filter of order n; see the module docs.
#[derive(Debug, Clone)]
pub struct Svf {
    n: usize,
    /// `d[j]` multiplies `p^(n-j)` in `(p + 1)^n`, `d[0] = 1`.
    d: [f64; MAX_ORDER + 1],
    /// State transition over one sample, row-major n x n.
    phi: [f64; MAX_ORDER * MAX_ORDER],
    /// Response to the sample value (held part).
    g0: [f64; MAX_ORDER],
    /// Response to the change to the next sample (ramp part, first-order hold only).
    g1: [f64; MAX_ORDER],
    hold: Hold,
}

/// The state of one filtered signal.
#[derive(Debug, Clone, Copy)]
pub struct SvfState {
    x: [f64; MAX_ORDER],
}

impl Default for SvfState {
    fn default() -> Self {
        SvfState {
            x: [0.0; MAX_ORDER],
        }
    }
}

impl Svf {
    /// The filter `(s + lambda)^-n` (normalised to unit DC gain) for samples `ts` apart.
    pub fn new(n: usize, lambda: f64, ts: f64, hold: Hold) -> Result<Self> {
        if n == 0 || n > MAX_ORDER {
            return Err(Error::param(
                "n",
                format!("filter order {n} is outside 1..={MAX_ORDER}"),
            ));
        }
        let h = lambda * ts;
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::param(
                "lambda",
                format!(
                    "lambda * Ts = {lambda} * {ts} must be a positive finite number; \
                     choose a positive lambda (rad/s)"
                ),
            ));
        }
        let mut d = [0.0; MAX_ORDER + 1];
        d[0] = 1.0;
        for j in 1..=n {
            // Binomial coefficients C(n, j) by the exact recurrence.
            d[j] = d[j - 1] * (n + 1 - j) as f64 / j as f64;
        }
        // Augmented [[A h, B h, 0], [0, 0, 1], [0, 0, 0]]: its exponential holds the transition,
        // the held-input response and the ramp response over one sample.
        let size = n + 2;
        let mut m = DMatrix::<f64>::zeros(size, size);
        for i in 0..n - 1 {
            m[(i, i + 1)] = h;
        }
        for j in 0..n {
            m[(n - 1, j)] = -d[n - j] * h;
        }
        m[(n - 1, n)] = h;
        m[(n, n + 1)] = 1.0;
        let e = m.exp();
        if e.iter().any(|v| !v.is_finite()) {
            return Err(Error::Internal(format!(
                "state-variable filter of order {n} with lambda * Ts = {h} did not discretise"
            )));
        }
        let mut phi = [0.0; MAX_ORDER * MAX_ORDER];
        let mut g0 = [0.0; MAX_ORDER];
        let mut g1 = [0.0; MAX_ORDER];
        for i in 0..n {
            for j in 0..n {
                phi[i * n + j] = e[(i, j)];
            }
            g0[i] = e[(i, n)];
            g1[i] = e[(i, n + 1)];
        }
        if let Hold::Delayed(fraction) = hold {
            if !(0.0..1.0).contains(&fraction) {
                return Err(Error::Internal(format!(
                    "delayed hold needs a fraction of a period in [0, 1), got {fraction}"
                )));
            }
            // The held-input response over the last (1 - fraction) of the period: the same
            // augmented exponential over the shorter time.
            let hs = (1.0 - fraction) * h;
            let mut ms = m.clone();
            for v in ms.iter_mut() {
                *v *= hs / h;
            }
            let es = ms.exp();
            for i in 0..n {
                g1[i] = es[(i, n)];
            }
            if g1.iter().any(|v| !v.is_finite()) {
                return Err(Error::Internal(format!(
                    "state-variable filter of order {n} did not discretise for a delay fraction \
                     {fraction}"
                )));
            }
        }
        Ok(Svf {
            n,
            d,
            phi,
            g0,
            g1,
            hold,
        })
    }

    /// The filter of a held input delayed by `fraction` of a period (`0 <= fraction < 1`; the
    /// whole samples of a delay are an index shift): see the module docs. Step it with
    /// `step(st, u(k-d-1), u(k-d))` and read it with `outputs(st, u(k-d-1), ..)`, the value in
    /// force at the sample time.
    pub fn delayed(n: usize, lambda: f64, ts: f64, fraction: f64) -> Result<Self> {
        Svf::new(n, lambda, ts, Hold::Delayed(fraction))
    }

    /// Filter order n.
    pub fn order(&self) -> usize {
        self.n
    }

    /// Writes `f_0..=f_n` of the signal at the current sample `x_k` into `out` (length n + 1).
    #[inline]
    pub fn outputs(&self, st: &SvfState, x_k: f64, out: &mut [f64]) {
        let n = self.n;
        let mut top = x_k;
        for (i, (o, x)) in out.iter_mut().zip(&st.x[..n]).enumerate() {
            *o = *x;
            top -= self.d[n - i] * x;
        }
        out[n] = top;
    }

    /// Advances the state from sample k (value `x_k`) to sample k + 1 (value `x_next`, used by
    /// the first-order and the delayed hold only).
    #[inline]
    pub fn step(&self, st: &mut SvfState, x_k: f64, x_next: f64) {
        let n = self.n;
        let ramp = match self.hold {
            Hold::Zoh => 0.0,
            Hold::Foh | Hold::Delayed(_) => x_next - x_k,
        };
        if n == 2 {
            // The altitude model's order, unrolled: this loop dominates long fits.
            let (a, b) = (st.x[0], st.x[1]);
            let p = &self.phi;
            st.x[0] = p[0] * a + p[1] * b + self.g0[0] * x_k + self.g1[0] * ramp;
            st.x[1] = p[2] * a + p[3] * b + self.g0[1] * x_k + self.g1[1] * ramp;
            return;
        }
        let mut next = [0.0; MAX_ORDER];
        for (i, v) in next.iter_mut().enumerate().take(n) {
            let row = &self.phi[i * n..(i + 1) * n];
            let mut acc = self.g0[i] * x_k + self.g1[i] * ramp;
            for (p, x) in row.iter().zip(&st.x[..n]) {
                acc += p * x;
            }
            *v = acc;
        }
        st.x = next;
    }

    /// Filters a whole signal: row k holds `f_0..=f_n` at sample k (for tests and small data;
    /// the estimators stream instead).
    pub fn filter(&self, x: &[f64]) -> Vec<Vec<f64>> {
        let mut st = SvfState::default();
        let mut out = Vec::with_capacity(x.len());
        for (k, xk) in x.iter().enumerate() {
            let mut row = vec![0.0; self.n + 1];
            self.outputs(&st, *xk, &mut row);
            out.push(row);
            let next = x.get(k + 1).copied().unwrap_or(*xk);
            self.step(&mut st, *xk, next);
        }
        out
    }
}

/// Samples dropped at the start so that the filters' unknown initial conditions have died out:
/// `(6 + 2n) / lambda` seconds (10 filter time constants for n = 2), rounded up to samples.
pub fn transient_samples(n: usize, lambda: f64, ts: f64) -> usize {
    let t = (6.0 + 2.0 * n as f64) / lambda;
    let k = (t / ts).ceil();
    if k.is_finite() && k >= 0.0 {
        // Saturates for absurd ratios; callers compare with the record length.
        if k >= usize::MAX as f64 {
            usize::MAX
        } else {
            k as usize
        }
    } else {
        usize::MAX
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn step_through_first_order_filter_matches_the_exponential() {
        // lambda/(s + lambda), unit step held: f0 = 1 - exp(-lambda t), f1 = exp(-lambda t).
        let (lambda, ts) = (3.0, 0.01);
        let f = Svf::new(1, lambda, ts, Hold::Zoh).unwrap();
        let out = f.filter(&vec![1.0; 200]);
        for k in [1usize, 10, 100, 199] {
            let t = k as f64 * ts;
            assert!((out[k][0] - (1.0 - (-lambda * t).exp())).abs() < 1e-13);
            assert!((out[k][1] - (-lambda * t).exp()).abs() < 1e-13);
        }
    }

    #[test]
    fn ramp_through_second_order_filter_is_exact_with_first_order_hold() {
        // x = t through 1/(p + 1)^2 in normalised time tau = lambda t:
        // f0 = tau - 2 + (tau + 2) e^-tau, f1 = p f0 = 1 - (1 + tau) e^-tau, f2 = tau e^-tau.
        let (lambda, ts) = (2.0, 0.05);
        let f = Svf::new(2, lambda, ts, Hold::Foh).unwrap();
        let x: Vec<f64> = (0..100).map(|k| k as f64 * ts * lambda).collect();
        let out = f.filter(&x);
        for k in [3usize, 40, 99] {
            let tau = k as f64 * ts * lambda;
            let e = (-tau).exp();
            assert!((out[k][0] - (tau - 2.0 + (tau + 2.0) * e)).abs() < 1e-12);
            assert!((out[k][1] - (1.0 - (1.0 + tau) * e)).abs() < 1e-12);
            assert!((out[k][2] - tau * e).abs() < 1e-12);
        }
    }

    #[test]
    fn high_order_filter_has_unit_dc_gain() {
        let f = Svf::new(10, 50.0, 0.002, Hold::Zoh).unwrap();
        let out = f.filter(&vec![2.5; 4000]);
        let last = &out[3999];
        assert!((last[0] - 2.5).abs() < 1e-10, "{}", last[0]);
        assert!(last[1..].iter().all(|v| v.abs() < 1e-10), "{last:?}");
    }

    #[test]
    fn delayed_hold_equals_the_filter_of_the_command_shifted_on_a_finer_grid() {
        // A held command delayed by 2.3 samples, filtered on the coarse grid with the delayed
        // hold, against the plain held filter on a grid ten times finer where the delay is
        // 23 whole fine samples: both are exact, so they agree to rounding.
        let (lambda, ts, m) = (7.0, 0.02, 10usize);
        let u: Vec<f64> = (0..300).map(|k| ((k * 7919) % 13) as f64 - 6.0).collect();
        let (d, frac) = (2usize, 0.3);
        let coarse = Svf::delayed(2, lambda, ts, frac).unwrap();
        let fine = Svf::new(2, lambda, ts / m as f64, Hold::Zoh).unwrap();
        let at = |k: isize| u[k.max(0) as usize];
        let mut sc = SvfState::default();
        let mut sf = SvfState::default();
        let (mut oc, mut of) = ([0.0; 3], [0.0; 3]);
        let shift = d * m + (frac * m as f64).round() as usize;
        let mut worst = 0.0f64;
        for k in 0..u.len() {
            let (prev, cur) = (at(k as isize - d as isize - 1), at(k as isize - d as isize));
            coarse.outputs(&sc, prev, &mut oc);
            for j in 0..m {
                let i = (k * m + j) as isize - shift as isize;
                let v = at(i.div_euclid(m as isize));
                if j == 0 {
                    fine.outputs(&sf, v, &mut of);
                }
                fine.step(&mut sf, v, v);
            }
            if k > 10 {
                worst = worst.max((oc[0] - of[0]).abs()).max((oc[1] - of[1]).abs());
            }
            coarse.step(&mut sc, prev, cur);
        }
        assert!(worst < 1e-12, "worst difference {worst:e}");
    }

    #[test]
    fn transient_covers_ten_time_constants_for_order_two() {
        assert_eq!(transient_samples(2, 5.0, 0.02), 100);
    }
}
