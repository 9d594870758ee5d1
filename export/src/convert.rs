//! Continuous <-> discrete conversion by zero-order hold (MATLAB's `c2d`/`d2c` with `'zoh'`).
//!
//! **c2d.** Each numerator over the common denominator is realised in controllable canonical
//! form `(A, B, C, D)` and held over a sample: `[Phi Gamma; 0 I] = expm([A B; 0 0] Ts)` (exact
//! for a piecewise-constant input). The discrete denominator has the poles `exp(p Ts)`; the
//! numerator is `B(q) = A(q) H(q)` truncated to its degree, from the impulse response `h` of the
//! held system (`b_j = sum_i a_i h_(j-i)`), which is exact because the product is a polynomial.
//! A delay `tau = m Ts + delta` becomes `m` leading zeros of `B` plus, for `0 < delta < Ts`, one
//! more coefficient: the input switches inside the sample, so the state update sees
//! `u(k-1)` for `delta` seconds and `u(k)` for the rest (the modified z-transform; exact, as
//! MATLAB's `c2d` with a fractional delay).
//!
//! **d2c.** Leading zeros of `B` beyond what its length needs become an integer delay; the
//! remaining `B/A` is realised in controllable canonical form `(Phi, e_n, C, D)`, and
//! `[A B; 0 0] = logm([Phi e_n; 0 1]) / Ts` (principal matrix logarithm by inverse scaling and
//! squaring: Denman-Beavers square roots until the matrix is near I, then the Gauss-Legendre
//! form of the diagonal Pade approximant of `log(I + E)`). The continuous numerator follows from
//! the Markov parameters `C A^(k-1) B` as `N(s) = D(s) H(s)` truncated to a polynomial.
//! A pole on the closed negative real axis (including `z = 0`) has no real continuous
//! equivalent under a zero-order hold: refused. Fractional delays do not come back: the inverse
//! of the zero-order hold is not unique there, and the result is an integer delay with a
//! numerator one degree higher that has the same discrete model.

use nalgebra::{DMatrix, DVector};
use sysid_core::poles::roots;
use sysid_core::{Polynomial, TransferFunction};

use crate::ExportError;
use crate::response::C64;

/// A converted model and what the user should know about the conversion.
#[derive(Debug, Clone, PartialEq)]
pub struct Converted<T> {
    /// The converted model.
    pub model: T,
    /// Notes (delays rounded, noise model dropped, ...).
    pub notes: Vec<String>,
}

fn check_ts(ts: f64) -> Result<(), ExportError> {
    if ts.is_finite() && ts > 0.0 {
        Ok(())
    } else {
        Err(ExportError::BadSampleTime(format!(
            "the sample time must be a positive number of seconds, got {ts}"
        )))
    }
}

fn check_finite(what: &str, v: &[f64]) -> Result<(), ExportError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(ExportError::BadModel(format!(
            "{what} coefficient {i} is {}: the model cannot be converted or exported",
            v[i]
        ))),
        None => Ok(()),
    }
}

/// Monic polynomial with the given roots (complex conjugates in pairs), real coefficients.
fn poly_from_roots(r: &[C64]) -> Vec<f64> {
    let mut c = vec![C64::new(1.0, 0.0)];
    for z in r {
        let mut next = vec![C64::new(0.0, 0.0); c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i] += ci;
            next[i + 1] -= ci * z;
        }
        c = next;
    }
    c.iter().map(|v| v.re).collect()
}

fn complex_roots(c: &[f64]) -> Vec<C64> {
    roots(c)
        .into_iter()
        .map(|(re, im)| C64::new(re, im))
        .collect()
}

/// Controllable canonical form of `num/den` (descending powers, `den` monic of degree n,
/// `num` of length <= n + 1): `x' = A x + e_n u`, `y = C x + D u`.
fn canonical(num: &[f64], den: &[f64]) -> (DMatrix<f64>, DVector<f64>, f64) {
    let n = den.len() - 1;
    let mut b = vec![0.0; n + 1];
    let off = n + 1 - num.len();
    b[off..].copy_from_slice(num);
    let d = b[0];
    let mut a = DMatrix::<f64>::zeros(n, n);
    for i in 0..n.saturating_sub(1) {
        a[(i, i + 1)] = 1.0;
    }
    for j in 0..n {
        a[(n - 1, j)] = -den[n - j];
    }
    let c = DVector::from_iterator(n, (0..n).map(|j| b[n - j] - den[n - j] * d));
    (a, c, d)
}

/// `(Phi, Gamma)` of `x' = A x + e_n u` held for `t` seconds.
fn zoh(a: &DMatrix<f64>, t: f64) -> Result<(DMatrix<f64>, DVector<f64>), ExportError> {
    let n = a.nrows();
    if n == 0 {
        return Ok((DMatrix::zeros(0, 0), DVector::zeros(0)));
    }
    let mut aug = DMatrix::<f64>::zeros(n + 1, n + 1);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * t));
    aug[(n - 1, n)] = t;
    let e = aug.exp();
    if e.iter().any(|v| !v.is_finite()) {
        return Err(ExportError::Numerical(
            "the model's poles are too fast for the sample time: the zero-order hold overflows; \
             choose a smaller sample time"
                .into(),
        ));
    }
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, 1)).column(0).into_owned(),
    ))
}

/// Drops leading zeros and makes the polynomial monic; returns it and the leading coefficient.
fn normalise_den(den: &[f64]) -> Result<(Vec<f64>, f64), ExportError> {
    let lead = den.iter().position(|v| *v != 0.0).ok_or_else(|| {
        ExportError::BadModel("the transfer function's denominator is zero".into())
    })?;
    let a0 = den[lead];
    Ok((den[lead..].iter().map(|v| v / a0).collect(), a0))
}

/// Splits a delay into whole samples and the remaining seconds `0 <= delta < ts`, treating a
/// delay within 1e-9 samples of a whole number as whole (0.3 s at 0.1 s is 3 samples, not
/// 2 samples and 0.0999... s).
fn split_delay(delay: f64, ts: f64) -> (usize, f64) {
    let d = delay / ts;
    let r = d.round();
    if (d - r).abs() <= 1e-9 * r.max(1.0) {
        (r as usize, 0.0)
    } else {
        let m = d.floor();
        (m as usize, (d - m) * ts)
    }
}

/// Zero-order-hold discretisation of a continuous transfer function with delay (MATLAB's
/// `c2d(G, Ts, 'zoh')`), in the idpoly convention (`b` per input padded with the delay's
/// leading zeros, `c = [1]`).
pub fn c2d(tf: &TransferFunction, ts: f64) -> Result<Converted<Polynomial>, ExportError> {
    check_ts(ts)?;
    check_finite("denominator", &tf.den)?;
    for num in &tf.num {
        check_finite("numerator", num)?;
    }
    if !(tf.delay.is_finite() && tf.delay >= 0.0) {
        return Err(ExportError::BadModel(format!(
            "the delay must be a non-negative number of seconds, got {}",
            tf.delay
        )));
    }
    // A delay of more than a million samples would make `b` that long: refuse instead.
    if tf.delay / ts > 1e6 {
        return Err(ExportError::BadSampleTime(format!(
            "a delay of {} s is more than a million samples of {ts} s: choose a larger sample time",
            tf.delay
        )));
    }
    let (den, den0) = normalise_den(&tf.den)?;
    let n = den.len() - 1;
    let zpoles: Vec<C64> = complex_roots(&den)
        .into_iter()
        .map(|p| (p * ts).exp())
        .collect();
    let a = poly_from_roots(&zpoles);
    check_finite(
        "discrete denominator (the poles are too fast for the sample time)",
        &a,
    )?;
    let (m, delta) = split_delay(tf.delay, ts);
    let mut notes = vec![format!("zero-order hold at Ts = {ts} s")];
    if tf.delay > 0.0 {
        notes.push(if delta > 0.0 {
            format!(
                "delay {} s = {m} whole samples (leading zeros of b) + {delta} s, represented \
                 exactly by one more b coefficient",
                tf.delay
            )
        } else {
            format!("delay {} s = {m} samples (leading zeros of b)", tf.delay)
        });
    }
    let mut bs = Vec::with_capacity(tf.num.len());
    for num in &tf.num {
        let lead = num.iter().position(|v| *v != 0.0).unwrap_or(num.len());
        let num: Vec<f64> = num[lead..].iter().map(|v| v / den0).collect();
        if num.len() > n + 1 {
            return Err(ExportError::BadModel(format!(
                "a numerator of degree {} over a denominator of degree {n} is improper: no \
                 zero-order-hold equivalent exists",
                num.len() - 1
            )));
        }
        let (ac, c, d) = canonical(&num, &den);
        // Impulse response h of the held system, n + 1 (or n + 2 with a fractional delay)
        // samples.
        let mut h = Vec::new();
        if delta == 0.0 {
            let (phi, gamma) = zoh(&ac, ts)?;
            h.push(d);
            let mut x = gamma;
            for _ in 1..=n {
                h.push(c.dot(&x));
                x = &phi * x;
            }
        } else {
            let (phi_rest, gamma0) = zoh(&ac, ts - delta)?;
            let (_, gamma_delta) = zoh(&ac, delta)?;
            let (phi, _) = zoh(&ac, ts)?;
            let gamma1 = &phi_rest * gamma_delta;
            h.push(0.0);
            let mut x = gamma0;
            h.push(c.dot(&x) + d);
            x = &phi * x + gamma1;
            for _ in 2..=n + 1 {
                h.push(c.dot(&x));
                x = &phi * x;
            }
        }
        let mut b = vec![0.0; m];
        for j in 0..h.len() {
            let s: f64 = (0..=j.min(n)).map(|i| a[i] * h[j - i]).sum();
            b.push(s);
        }
        check_finite("discrete numerator", &b)?;
        bs.push(b);
    }
    let nk = bs
        .iter()
        .map(|b| b.iter().position(|v| *v != 0.0).unwrap_or(0))
        .collect();
    Ok(Converted {
        model: Polynomial {
            sample_time: ts,
            a,
            b: bs,
            c: vec![1.0],
            nk,
        },
        notes,
    })
}

fn frobenius(m: &DMatrix<f64>) -> f64 {
    m.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn inverse(m: &DMatrix<f64>) -> Result<DMatrix<f64>, ExportError> {
    m.clone().try_inverse().ok_or_else(|| {
        ExportError::Numerical(
            "a matrix in the logarithm iteration is singular: the model has a pole at or near \
             z = 0 and no continuous equivalent"
                .into(),
        )
    })
}

/// Principal square root by the Denman-Beavers iteration.
fn sqrtm(x: &DMatrix<f64>) -> Result<DMatrix<f64>, ExportError> {
    let n = x.nrows();
    let mut y = x.clone();
    let mut z = DMatrix::<f64>::identity(n, n);
    for _ in 0..100 {
        let yi = inverse(&y)?;
        let zi = inverse(&z)?;
        let y1 = (&y + zi) * 0.5;
        let z1 = (&z + yi) * 0.5;
        let change = frobenius(&(&y1 - &y));
        y = y1;
        z = z1;
        if change <= 1e-15 * frobenius(&y) {
            return Ok(y);
        }
    }
    Err(ExportError::Numerical(
        "the matrix square root did not converge: the model has a pole near the negative real \
         axis and no well-defined continuous equivalent"
            .into(),
    ))
}

/// Gauss-Legendre nodes and weights on [0, 1] (Newton on the Legendre polynomial).
fn gauss_legendre(m: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(m);
    for i in 0..m {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (m as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=m {
                let kf = k as f64;
                let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
                p0 = p1;
                p1 = p2;
            }
            dp = m as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        out.push(((x + 1.0) / 2.0, w / 2.0));
    }
    out
}

/// Principal matrix logarithm (inverse scaling and squaring).
pub(crate) fn logm(m: &DMatrix<f64>) -> Result<DMatrix<f64>, ExportError> {
    let n = m.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let mut x = m.clone();
    let mut k = 0u32;
    while frobenius(&(&x - &eye)) > 0.2 {
        if k >= 60 {
            return Err(ExportError::Numerical(
                "the matrix logarithm did not converge".into(),
            ));
        }
        x = sqrtm(&x)?;
        k += 1;
    }
    let e = &x - &eye;
    // log(I + E) = sum_j w_j E (I + t_j E)^-1: the [8/8] Pade approximant, accurate to round-off
    // for |E| <= 0.2.
    let mut l = DMatrix::<f64>::zeros(n, n);
    for (t, w) in gauss_legendre(8) {
        let inv = inverse(&(&eye + &e * t))?;
        l += (&e * inv) * w;
    }
    Ok(l * 2f64.powi(k as i32))
}

/// Inverse zero-order hold (MATLAB's `d2c(sys, 'zoh')`) of the input-output part `B/A` of a
/// polynomial model. The noise polynomial `C` is not converted (noted).
pub fn d2c(p: &Polynomial) -> Result<Converted<TransferFunction>, ExportError> {
    let ts = p.sample_time;
    check_ts(ts)?;
    check_finite("A", &p.a)?;
    for b in &p.b {
        check_finite("B", b)?;
    }
    let a0 =
        *p.a.first()
            .ok_or_else(|| ExportError::BadModel("A is empty".into()))?;
    if a0 == 0.0 {
        return Err(ExportError::BadModel(
            "A starts with 0: a polynomial model's A must start with 1".into(),
        ));
    }
    // Trailing zeros of A(q^-1) add no dynamics.
    let last = p.a.iter().rposition(|v| *v != 0.0).unwrap_or(0);
    let a: Vec<f64> = p.a[..=last].iter().map(|v| v / a0).collect();
    let n = a.len() - 1;
    let zpoles = complex_roots(&a);
    for z in &zpoles {
        if z.im.abs() <= 1e-12 * z.norm().max(1e-300) && z.re <= 0.0 {
            return Err(ExportError::NoContinuousEquivalent(format!(
                "the discrete model has a pole at z = {:.6} on the negative real axis (or at \
                 the origin): no continuous system has it as its zero-order-hold image; keep \
                 the model discrete, or refit with another order or sample time",
                z.re
            )));
        }
    }
    // Whole-sample delays: leading zeros beyond what B/A needs.
    let mut delays = Vec::with_capacity(p.b.len());
    let mut rational = Vec::with_capacity(p.b.len());
    for (i, b) in p.b.iter().enumerate() {
        let blast = b.iter().rposition(|v| *v != 0.0);
        let Some(blast) = blast else {
            delays.push(None);
            rational.push(vec![0.0; n + 1]);
            continue;
        };
        let b = &b[..=blast];
        let extra = b.len().saturating_sub(n + 1);
        if b[..extra].iter().any(|v| *v != 0.0) {
            return Err(ExportError::NoContinuousEquivalent(format!(
                "B of input {} has {} coefficients after its delay but A has only {} (nb + nk - 1 \
                 > na): the model has poles at z = 0 and no continuous equivalent; refit with \
                 na >= nb + nk - 1 or keep the model discrete",
                i + 1,
                b.len() - b.iter().position(|v| *v != 0.0).unwrap_or(0),
                n + 1
            )));
        }
        let mut r = vec![0.0; n + 1];
        r[..b.len() - extra].copy_from_slice(&b[extra..]);
        delays.push(Some(extra));
        rational.push(r.iter().map(|v| v / a0).collect::<Vec<f64>>());
    }
    let known: Vec<usize> = delays.iter().flatten().copied().collect();
    let delay = known.first().copied().unwrap_or(0);
    if known.iter().any(|d| *d != delay) {
        return Err(ExportError::Unsupported(format!(
            "the inputs have different whole-sample delays ({known:?} samples beyond the hold's \
             own): a continuous transfer function here has one delay for all inputs; export the \
             inputs as separate models or refit with equal nk"
        )));
    }
    // Discrete realisation (Phi, e_n) shared by all inputs; logm of the augmented matrix.
    let (phi, _, _) = canonical(&[0.0], &a);
    let mut aug = DMatrix::<f64>::zeros(n + 1, n + 1);
    aug.view_mut((0, 0), (n, n)).copy_from(&phi);
    if n > 0 {
        aug[(n - 1, n)] = 1.0;
    }
    aug[(n, n)] = 1.0;
    let l = logm(&aug)? / ts;
    let ac = l.view((0, 0), (n, n)).into_owned();
    let bc = l.view((0, n), (n, 1)).column(0).into_owned();
    let spoles: Vec<C64> = zpoles.iter().map(|z| z.ln() / ts).collect();
    let den = poly_from_roots(&spoles);
    let mut nums = Vec::with_capacity(rational.len());
    for r in &rational {
        let (_, c, d) = canonical(r, &a);
        // Markov parameters M_0 = D, M_k = C A^(k-1) B.
        let mut markov = vec![d];
        let mut v = bc.clone();
        for _ in 1..=n {
            markov.push(c.dot(&v));
            v = &ac * v;
        }
        let mut num: Vec<f64> = (0..=n)
            .map(|j| (0..=j).map(|i| den[i] * markov[j - i]).sum())
            .collect();
        // Leading coefficients at round-off level come from a relative degree above one.
        let scale = num.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for v in num.iter_mut() {
            if v.abs() <= 1e-10 * scale {
                *v = 0.0;
            } else {
                break;
            }
        }
        let lead = num.iter().position(|v| *v != 0.0).unwrap_or(num.len() - 1);
        let num = num[lead..].to_vec();
        check_finite("continuous numerator", &num)?;
        nums.push(num);
    }
    check_finite("continuous denominator", &den)?;
    let mut notes = vec![format!("inverse zero-order hold from Ts = {ts} s")];
    if delay > 0 {
        notes.push(format!(
            "{delay} leading zero(s) of b beyond the hold's own become a delay of {} s",
            delay as f64 * ts
        ));
    }
    if p.c.len() > 1 {
        notes.push("the noise polynomial C is not converted (input-output part B/A only)".into());
    }
    Ok(Converted {
        model: TransferFunction {
            num: nums,
            den,
            delay: delay as f64 * ts,
        },
        notes,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        let nodes = gauss_legendre(8);
        // int_0^1 x^15 dx = 1/16 (degree 2m - 1 is exact).
        let s: f64 = nodes.iter().map(|(t, w)| w * t.powi(15)).sum();
        assert!((s - 1.0 / 16.0).abs() < 1e-15, "{s}");
    }

    #[test]
    fn matrix_logarithm_inverts_the_exponential_of_a_jordan_block() {
        // A defective matrix (repeated eigenvalue) where eigendecomposition would fail.
        let a = DMatrix::from_row_slice(3, 3, &[-1.0, 1.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, -1.0]);
        let l = logm(&(a.clone() * 0.3).exp()).unwrap();
        assert!(frobenius(&(l - a * 0.3)) < 1e-13);
    }

    #[test]
    fn delay_splits_into_whole_samples_without_round_off_surprises() {
        assert_eq!(split_delay(0.3, 0.1), (3, 0.0));
        let (m, d) = split_delay(0.25, 0.1);
        assert_eq!(m, 2);
        assert!((d - 0.05).abs() < 1e-15);
    }
}
