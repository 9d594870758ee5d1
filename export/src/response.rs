//! Frequency responses of models: the model's own response at given frequencies, a log grid
//! that covers its dynamics, and phase unwrapping. The CSV export and the Bode plot use them.

use nalgebra::Complex;
use sysid_core::Model;
use sysid_core::poles::roots;

use crate::ExportError;

/// A complex number.
pub type C64 = Complex<f64>;

/// `c[0] x^n + .. + c[n]` (descending powers) at `x`, by Horner's rule.
pub fn polyval_desc(c: &[f64], x: C64) -> C64 {
    c.iter()
        .fold(C64::new(0.0, 0.0), |acc, v| acc * x + C64::new(*v, 0.0))
}

/// `c[0] + c[1] x + .. + c[n] x^n` (ascending powers) at `x`.
pub fn polyval_asc(c: &[f64], x: C64) -> C64 {
    c.iter()
        .rev()
        .fold(C64::new(0.0, 0.0), |acc, v| acc * x + C64::new(*v, 0.0))
}

/// How many inputs the model has.
pub fn n_inputs(model: &Model) -> usize {
    match model {
        Model::Polynomial(p) => p.b.len(),
        Model::TransferFunction(tf) => tf.num.len(),
        Model::Physical(ph) => ph.dynamics.num.len(),
        Model::FrequencyResponse(_) => 1,
    }
}

/// The response of input `input` to the output at `w` rad/s.
///
/// Discrete polynomial models are evaluated on the unit circle, `B(q)/A(q)` at
/// `q^-1 = exp(-j w Ts)` (meaningful up to the Nyquist frequency `pi/Ts`); continuous models at
/// `s = j w`, with the delay's phase. A measured frequency response has no formula: it is
/// refused here (use its own `w`).
pub fn evaluate(model: &Model, input: usize, w: f64) -> Result<C64, ExportError> {
    let missing = || ExportError::BadModel(format!("the model has no input number {}", input + 1));
    match model {
        Model::Polynomial(p) => {
            let b = p.b.get(input).ok_or_else(missing)?;
            let qinv = C64::from_polar(1.0, -w * p.sample_time);
            Ok(polyval_asc(b, qinv) / polyval_asc(&p.a, qinv))
        }
        Model::TransferFunction(tf) => {
            let num = tf.num.get(input).ok_or_else(missing)?;
            let s = C64::new(0.0, w);
            Ok(polyval_desc(num, s) / polyval_desc(&tf.den, s)
                * C64::from_polar(1.0, -w * tf.delay))
        }
        Model::Physical(ph) => {
            let num = ph.dynamics.num.get(input).ok_or_else(missing)?;
            let s = C64::new(0.0, w);
            Ok(polyval_desc(num, s) / polyval_desc(&ph.dynamics.den, s)
                * C64::from_polar(1.0, -w * ph.dynamics.delay))
        }
        Model::FrequencyResponse(_) => Err(ExportError::Unsupported(
            "a measured frequency response has values only at its own frequencies, no formula \
             to evaluate elsewhere: use its `w` grid"
                .into(),
        )),
    }
}

/// The responses of every input at every frequency of `w`: `out[input][k]`.
pub fn responses(model: &Model, w: &[f64]) -> Result<Vec<Vec<C64>>, ExportError> {
    (0..n_inputs(model))
        .map(|i| w.iter().map(|wk| evaluate(model, i, *wk)).collect())
        .collect()
}

/// `n` frequencies (rad/s), evenly spaced in log, from `lo` to `hi` inclusive.
pub fn logspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let (l0, l1) = (lo.log10(), hi.log10());
    match n {
        0 => Vec::new(),
        1 => vec![lo],
        _ => (0..n)
            .map(|k| 10f64.powf(l0 + (l1 - l0) * k as f64 / (n - 1) as f64))
            .collect(),
    }
}

/// Natural frequencies (rad/s) of the nonzero roots of a polynomial in s.
fn corners_continuous(c: &[f64]) -> Vec<f64> {
    roots(c)
        .into_iter()
        .map(|(re, im)| re.hypot(im))
        .filter(|w| *w > 0.0 && w.is_finite())
        .collect()
}

/// A log grid of `n` frequencies covering the model's dynamics: two decades around its pole
/// and zero frequencies for continuous models (0.1 to 100 rad/s without any), and up to the
/// Nyquist frequency `pi/Ts` for discrete ones (three decades below it, or lower when a pole is
/// slower). For a measured frequency response, its own frequencies.
pub fn log_grid(model: &Model, n: usize) -> Vec<f64> {
    let continuous = |num: &[Vec<f64>], den: &[f64]| {
        let mut c = corners_continuous(den);
        for nu in num {
            c.extend(corners_continuous(nu));
        }
        let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = c.iter().copied().fold(0.0, f64::max);
        if lo.is_finite() && hi > 0.0 {
            logspace(lo / 10.0, hi * 10.0, n)
        } else {
            logspace(0.1, 100.0, n)
        }
    };
    match model {
        Model::Polynomial(p) => {
            let ts = p.sample_time;
            if !(ts.is_finite() && ts > 0.0) {
                return logspace(0.01, 100.0, n);
            }
            let nyq = std::f64::consts::PI / ts;
            let slow = sysid_core::poles::discrete_poles(&p.a, ts)
                .iter()
                .filter_map(|pl| pl.wn)
                .filter(|w| *w > 0.0 && w.is_finite())
                .fold(f64::INFINITY, f64::min);
            let lo = (nyq * 1e-3).min(slow / 10.0).max(nyq * 1e-6);
            logspace(lo, nyq, n)
        }
        Model::TransferFunction(tf) => continuous(&tf.num, &tf.den),
        Model::Physical(ph) => continuous(&ph.dynamics.num, &ph.dynamics.den),
        Model::FrequencyResponse(fr) => fr.w.clone(),
    }
}

/// Phase in degrees with the 360-degree jumps removed (as numpy's `unwrap`).
pub fn unwrap_deg(phase: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(phase.len());
    let mut shift = 0.0;
    let mut prev: Option<f64> = None;
    for p in phase {
        if let Some(q) = prev {
            let d = p + shift - q;
            shift -= 360.0 * (d / 360.0).round();
        }
        let v = p + shift;
        out.push(v);
        prev = Some(v);
    }
    out
}

/// Magnitude (dB) and unwrapped phase (deg) of a response.
pub fn bode(h: &[C64]) -> (Vec<f64>, Vec<f64>) {
    let mag = h.iter().map(|v| 20.0 * v.norm().log10()).collect();
    let ph: Vec<f64> = h.iter().map(|v| v.arg().to_degrees()).collect();
    (mag, unwrap_deg(&ph))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use sysid_core::{Polynomial, TransferFunction};

    #[test]
    fn first_order_lag_is_minus_three_db_and_minus_45_degrees_at_its_corner() {
        let m = Model::TransferFunction(TransferFunction {
            num: vec![vec![1.0]],
            den: vec![1.0, 1.0],
            delay: 0.0,
        });
        let h = evaluate(&m, 0, 1.0).unwrap();
        assert!((20.0 * h.norm().log10() + 10.0 * 2f64.log10()).abs() < 1e-12);
        assert!((h.arg().to_degrees() + 45.0).abs() < 1e-12);
    }

    #[test]
    fn discrete_integrator_response_matches_its_closed_form() {
        // 1/(1 - q^-1) at w: 1/(1 - exp(-j w Ts)).
        let m = Model::Polynomial(Polynomial {
            sample_time: 0.1,
            a: vec![1.0, -1.0],
            b: vec![vec![1.0]],
            c: vec![1.0],
            nk: vec![0],
        });
        let w = 3.0;
        let want = C64::new(1.0, 0.0) / (C64::new(1.0, 0.0) - C64::from_polar(1.0, -w * 0.1));
        assert!((evaluate(&m, 0, w).unwrap() - want).norm() < 1e-12);
    }

    #[test]
    fn unwrapping_removes_jumps_of_360_degrees() {
        let u = unwrap_deg(&[170.0, -170.0, -150.0, 170.0]);
        assert_eq!(u, vec![170.0, 190.0, 210.0, 170.0]);
    }

    #[test]
    fn log_grid_spans_two_decades_around_the_poles() {
        let m = Model::TransferFunction(TransferFunction {
            num: vec![vec![1.0]],
            den: vec![1.0, 11.0, 10.0],
            delay: 0.0,
        });
        let g = log_grid(&m, 50);
        assert_eq!(g.len(), 50);
        assert!(
            (g[0] - 0.1).abs() < 1e-9 && (g[49] - 100.0).abs() < 1e-9,
            "{g:?}"
        );
    }
}
