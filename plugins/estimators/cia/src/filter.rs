//! The state-variable filter `x' = Ad x + bd w(t)` of METHODS.md 2 and its exact
//! discretisation between two samples.
//!
//! `(Ad, bd)` is the controllable canonical pair of `D(s) = s^n + d1 s^(n-1) + ... + dn`, so the
//! state holds `x_i = s^(i-1) w / D(s)`. Between samples `k` and `k+1` the driving signal is
//! taken as `w(t_k + tau) = w0 + w1 tau`: `w1 = 0` is a zero-order hold (inputs, the constant),
//! `w1 = (w(k+1) - w(k)) / Ts` a first-order hold (the measured output). For such a signal the
//! state at any `tau` is exactly `F(tau) x_k + g0(tau) w0 + g1(tau) w1`, the blocks of the
//! matrix exponential of `[[Ad, bd, 0], [0, 0, 1], [0, 0, 0]] tau` (Van Loan), evaluated at
//! `tau = Ts`.

use nalgebra::DMatrix;
use sysid_core::{Error, Result};

/// Largest filter (and model) order accepted.
pub const MAX_ORDER: usize = 8;

/// `D(s) = (s + lambda)^n` as `[d1, .., dn]` (binomial coefficients times powers of lambda).
pub fn bandwidth_polynomial(n: usize, lambda: f64) -> Vec<f64> {
    let mut c = vec![1.0];
    for _ in 0..n {
        let mut next = vec![0.0; c.len() + 1];
        for (i, v) in c.iter().enumerate() {
            next[i] += v;
            next[i + 1] += v * lambda;
        }
        c = next;
    }
    c.split_off(1)
}

/// Refuses `[d1, .., dn]` unless `s^n + d1 s^(n-1) + ... + dn` is Hurwitz (every root in the
/// open left half plane); `key` names the parameter in the error.
pub fn check_hurwitz(key: &str, d: &[f64]) -> Result<()> {
    if d.iter().any(|v| !v.is_finite()) {
        return Err(Error::param(
            key,
            "filter coefficients must be finite numbers",
        ));
    }
    // All coefficients positive is necessary; it also catches the common sign slip early
    // with a precise message.
    if let Some(i) = d.iter().position(|v| *v <= 0.0) {
        return Err(Error::param(
            key,
            format!(
                "D(s) = {} is not Hurwitz: coefficient d{} = {} is not positive (every \
                 coefficient of a Hurwitz polynomial is); give coefficients of a stable \
                 polynomial such as (s + lambda)^n, or use `lambda`",
                describe(d),
                i + 1,
                d[i]
            ),
        ));
    }
    let mut poly = Vec::with_capacity(d.len() + 1);
    poly.push(1.0);
    poly.extend_from_slice(d);
    let roots = sysid_core::poles::roots(&poly);
    if let Some((re, im)) = roots.iter().find(|(re, _)| re.is_nan() || *re >= 0.0) {
        return Err(Error::param(
            key,
            format!(
                "D(s) = {} is not Hurwitz: it has the root {re:.6} {} {:.6}j outside the open \
                 left half plane; give coefficients of a stable polynomial such as \
                 (s + lambda)^n, or use `lambda`",
                describe(d),
                if *im < 0.0 { '-' } else { '+' },
                im.abs()
            ),
        ));
    }
    Ok(())
}

fn describe(d: &[f64]) -> String {
    let n = d.len();
    let mut s = format!("s^{n}");
    for (i, v) in d.iter().enumerate() {
        let p = n - 1 - i;
        let term = match p {
            0 => format!("{v}"),
            1 => format!("{v} s"),
            _ => format!("{v} s^{p}"),
        };
        s.push_str(" + ");
        s.push_str(&term);
    }
    s
}

/// The largest root modulus of `D(s)`: the filter's fastest rate (rad/s).
pub fn fastest_rate(d: &[f64]) -> f64 {
    let mut poly = Vec::with_capacity(d.len() + 1);
    poly.push(1.0);
    poly.extend_from_slice(d);
    sysid_core::poles::roots(&poly)
        .iter()
        .map(|(re, im)| re.hypot(*im))
        .fold(0.0, f64::max)
}

/// The smallest root modulus of `D(s)`: the filter's slowest rate (rad/s), which sets how
/// long initial-condition transients last.
pub fn slowest_rate(d: &[f64]) -> f64 {
    let mut poly = Vec::with_capacity(d.len() + 1);
    poly.push(1.0);
    poly.extend_from_slice(d);
    sysid_core::poles::roots(&poly)
        .iter()
        .map(|(re, im)| re.hypot(*im))
        .fold(f64::INFINITY, f64::min)
}

/// The state map over `tau` seconds: `x(tau) = f x(0) + g0 w0 + g1 w1` (`f` row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct StateMap {
    /// `n x n`, row-major.
    pub f: Vec<f64>,
    /// Response to the held part `w0`.
    pub g0: Vec<f64>,
    /// Response to the slope `w1` (per second).
    pub g1: Vec<f64>,
}

impl StateMap {
    /// `out = f x + g0 w0 + g1 w1`.
    #[inline]
    pub fn apply(&self, x: &[f64], w0: f64, w1: f64, out: &mut [f64]) {
        let n = x.len();
        for (i, o) in out.iter_mut().enumerate().take(n) {
            let row = &self.f[i * n..(i + 1) * n];
            let mut v = self.g0[i] * w0 + self.g1[i] * w1;
            for (a, b) in row.iter().zip(x) {
                v += a * b;
            }
            *o = v;
        }
    }
}

/// The filter `D(s)` discretised for one sample time.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteFilter {
    /// `[d1, .., dn]`.
    pub d: Vec<f64>,
    /// Sample time (s).
    pub ts: f64,
    /// Map over one sample interval.
    pub step: StateMap,
}

impl DiscreteFilter {
    /// Discretises `D(s)` for sample time `ts`.
    pub fn new(d: &[f64], ts: f64) -> Result<Self> {
        let n = d.len();
        if n == 0 || n > MAX_ORDER {
            return Err(Error::Internal(format!(
                "filter order {n} outside 1..={MAX_ORDER}"
            )));
        }
        Ok(DiscreteFilter {
            d: d.to_vec(),
            ts,
            step: map(d, ts)?,
        })
    }

    /// Filter order n.
    pub fn order(&self) -> usize {
        self.d.len()
    }

    /// `s^n w / D(s) = w - sum_i d_(n-i+1) x_i`: the filtered n-th derivative.
    #[inline]
    pub fn top(&self, x: &[f64], w: f64) -> f64 {
        let n = self.d.len();
        let mut v = w;
        for (i, xi) in x.iter().enumerate() {
            v -= self.d[n - 1 - i] * xi;
        }
        v
    }
}

fn map(d: &[f64], tau: f64) -> Result<StateMap> {
    let n = d.len();
    let mut aug = DMatrix::<f64>::zeros(n + 2, n + 2);
    for i in 0..n - 1 {
        aug[(i, i + 1)] = tau;
    }
    for j in 0..n {
        aug[(n - 1, j)] = -d[n - 1 - j] * tau;
    }
    aug[(n - 1, n)] = tau;
    aug[(n, n + 1)] = tau;
    let e = aug.exp();
    if e.iter().any(|v| !v.is_finite()) {
        return Err(Error::Internal(
            "the filter's discretisation overflowed".to_string(),
        ));
    }
    let mut f = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            f.push(e[(i, j)]);
        }
    }
    let g0 = (0..n).map(|i| e[(i, n)]).collect();
    let g1 = (0..n).map(|i| e[(i, n + 1)]).collect();
    Ok(StateMap { f, g0, g1 })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn bandwidth_polynomial_is_the_binomial_expansion() {
        assert_eq!(bandwidth_polynomial(2, 3.0), vec![6.0, 9.0]);
        assert_eq!(bandwidth_polynomial(3, 2.0), vec![6.0, 12.0, 8.0]);
        assert_eq!(bandwidth_polynomial(1, 5.0), vec![5.0]);
    }

    #[test]
    fn hurwitz_check_accepts_stable_and_refuses_unstable_polynomials() {
        check_hurwitz("d", &[6.0, 12.0, 8.0]).unwrap();
        check_hurwitz("d", &[bandwidth_polynomial(8, 50.0)].concat()).unwrap();
        // s^2 + 0 s + 4: roots on the imaginary axis.
        let e = check_hurwitz("d", &[0.0, 4.0]).unwrap_err().to_string();
        assert!(e.contains("not Hurwitz") && e.contains("d1"), "{e}");
        // s^3 + s^2 + s + 6: positive coefficients, yet two roots in the right half plane.
        let e = check_hurwitz("d", &[1.0, 1.0, 6.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("not Hurwitz") && e.contains("root"), "{e}");
        assert!(check_hurwitz("d", &[f64::NAN]).is_err());
    }

    #[test]
    fn first_order_filter_of_a_ramp_matches_the_closed_form() {
        // x' = -l x + (w0 + w1 t), x(0) = x0:
        // x(t) = x0 e^(-lt) + w0 (1 - e^(-lt))/l + w1 (t/l - (1 - e^(-lt))/l^2).
        let l = 3.0;
        let tau = 0.1;
        let f = DiscreteFilter::new(&[l], tau).unwrap();
        let (x0, w0, w1) = (0.7, 2.0, -5.0);
        let mut out = [0.0];
        f.step.apply(&[x0], w0, w1, &mut out);
        let e = (-l * tau).exp();
        let want = x0 * e + w0 * (1.0 - e) / l + w1 * (tau / l - (1.0 - e) / (l * l));
        assert!((out[0] - want).abs() < 1e-14, "{} vs {want}", out[0]);
    }

    #[test]
    fn second_order_filter_step_response_matches_the_closed_form() {
        // 1/(s+l)^2 step: x1 = (1 - e^(-lt) (1 + l t))/l^2, x2 = x1' = t e^(-lt).
        let l = 2.0;
        let ts = 0.25;
        let f = DiscreteFilter::new(&bandwidth_polynomial(2, l), ts).unwrap();
        let mut x = vec![0.0, 0.0];
        let mut next = vec![0.0, 0.0];
        for k in 1..=20 {
            f.step.apply(&x, 1.0, 0.0, &mut next);
            std::mem::swap(&mut x, &mut next);
            let t = k as f64 * ts;
            let e = (-l * t).exp();
            let x1 = (1.0 - e * (1.0 + l * t)) / (l * l);
            let x2 = t * e;
            assert!(
                (x[0] - x1).abs() < 1e-14 && (x[1] - x2).abs() < 1e-14,
                "k {k}"
            );
            // The top of the chain is x2' = 1 - 4 x1 - 4 x2 ... = s^2/D applied to the step.
            let top = f.top(&x, 1.0);
            let want = e * (1.0 - l * t);
            assert!((top - want).abs() < 1e-13, "k {k}: {top} vs {want}");
        }
    }
}
