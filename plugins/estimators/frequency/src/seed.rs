//! Starting points for the NAVFIT minimiser.
//!
//! - **ARX seed** (METHODS.md 6: "seed the optimiser from a time-domain fit, as the ArduPilot
//!   tool does"): a discrete ARX model `A(q) y = sum_i B_i(q) u_i` with `na = den`,
//!   `nb = den + 1`, the delay's `nk` and an intercept is fitted by least squares
//!   (`sysid-linalg`, QR); its poles map to the s-plane by `s = ln(z) / Ts` and give the
//!   denominator. The numerators then follow from the measured response by linear least
//!   squares with that denominator and delay fixed.
//! - **Levy / Sanathanan-Koerner seed**: the linearised fit `N(s) - H e^{s tau} D(s) = 0`,
//!   reweighted by `1 / |D_prev|` a few times, for each candidate delay.
//!
//! Seeds only need to be in the right basin; a failed seed is skipped, never an error.

use std::ops::Range;

use nalgebra::{DMatrix, DVector};
use realfft::num_complex::Complex64;
use sysid_linalg::LeastSquares;

use crate::navfit::{FitPoints, Problem};

/// At most this many regression rows feed the ARX seed (a seed needs no more, and the cost
/// stays bounded on long records).
pub const ARX_MAX_ROWS: usize = 100_000;

fn weighted_lstsq(rows: &DMatrix<f64>, rhs: &DVector<f64>) -> Option<DVector<f64>> {
    let svd = rows.clone().svd(true, true);
    let smax = svd.singular_values.max();
    if !(smax > 0.0 && smax.is_finite()) {
        return None;
    }
    let x = svd.solve(rhs, 1e-12 * smax).ok()?;
    x.iter().all(|v| v.is_finite()).then_some(x)
}

fn powers(s: Complex64, n: usize) -> Vec<Complex64> {
    let mut out = Vec::with_capacity(n + 1);
    let mut p = Complex64::new(1.0, 0.0);
    for _ in 0..=n {
        out.push(p);
        p *= s;
    }
    out
}

/// Sanathanan-Koerner iterations on the linearised fit for a fixed (normalised) delay;
/// returns packed normalised parameters.
pub fn sk_seed(
    problem: &Problem,
    points: &[FitPoints],
    tau: f64,
    iters: usize,
) -> Option<Vec<f64>> {
    let n = problem.den;
    let active: Vec<usize> = (0..points.len()).filter(|&r| problem.active[r]).collect();
    let n_b: usize = active.iter().map(|&r| problem.num[r] + 1).sum();
    let n_unk = n + n_b;
    let n_rows: usize = active.iter().map(|&r| 2 * points[r].w.len()).sum();
    if n_rows < n_unk {
        return None;
    }
    let mut a = vec![0.0; n];
    let mut b: Vec<Vec<f64>> = (0..points.len())
        .map(|r| vec![0.0; problem.num[r] + 1])
        .collect();
    let mut first = true;
    for _ in 0..iters.max(1) {
        let mut m = DMatrix::<f64>::zeros(n_rows, n_unk);
        let mut rhs = DVector::<f64>::zeros(n_rows);
        let mut row = 0;
        let mut boff = n;
        for &r in &active {
            let p = &points[r];
            let nr = problem.num[r];
            for k in 0..p.w.len() {
                let s = Complex64::new(0.0, p.w[k] / problem.w0);
                let hd = p.h[k] * (s * tau).exp();
                let sp = powers(s, n.max(nr));
                let dprev = if first {
                    Complex64::new(1.0, 0.0)
                } else {
                    a.iter()
                        .zip(&sp)
                        .map(|(ai, si)| si * *ai)
                        .sum::<Complex64>()
                        + sp[n]
                };
                let wgt = crate::navfit::CoherenceWeight::Book
                    .weight(p.coherence[k])
                    .sqrt()
                    / (hd.norm() * dprev.norm()).max(1e-300);
                for i in 0..n {
                    let v = -hd * sp[i] * wgt;
                    m[(row, i)] = v.re;
                    m[(row + 1, i)] = v.im;
                }
                for j in 0..=nr {
                    let v = sp[j] * wgt;
                    m[(row, boff + j)] = v.re;
                    m[(row + 1, boff + j)] = v.im;
                }
                let t = hd * sp[n] * wgt;
                rhs[row] = t.re;
                rhs[row + 1] = t.im;
                row += 2;
            }
            boff += nr + 1;
        }
        let x = weighted_lstsq(&m, &rhs)?;
        a = x.as_slice()[..n].to_vec();
        let mut off = n;
        for &r in &active {
            let nr = problem.num[r];
            b[r] = x.as_slice()[off..off + nr + 1].to_vec();
            off += nr + 1;
        }
        first = false;
    }
    Some(problem.pack(&a, &b, tau))
}

/// Numerators by linear least squares for a fixed normalised denominator `a` (ascending,
/// monic implied) and delay: minimises `sum W |N/D e^{-s tau} - H|^2 / |H|^2` per response.
pub fn numerators_for(
    problem: &Problem,
    points: &[FitPoints],
    a: &[f64],
    tau: f64,
) -> Option<Vec<f64>> {
    let n = problem.den;
    let mut b = Vec::with_capacity(points.len());
    for (r, p) in points.iter().enumerate() {
        let nr = problem.num[r];
        if !problem.active[r] {
            b.push(vec![0.0; nr + 1]);
            continue;
        }
        let rows = 2 * p.w.len();
        if rows < nr + 1 {
            return None;
        }
        let mut m = DMatrix::<f64>::zeros(rows, nr + 1);
        let mut rhs = DVector::<f64>::zeros(rows);
        for k in 0..p.w.len() {
            let s = Complex64::new(0.0, p.w[k] / problem.w0);
            let sp = powers(s, n.max(nr));
            let d = a
                .iter()
                .zip(&sp)
                .map(|(ai, si)| si * *ai)
                .sum::<Complex64>()
                + sp[n];
            let g = (-s * tau).exp() / d;
            let wgt = crate::navfit::CoherenceWeight::Book
                .weight(p.coherence[k])
                .sqrt()
                / p.h[k].norm().max(1e-300);
            for j in 0..=nr {
                let v = sp[j] * g * wgt;
                m[(2 * k, j)] = v.re;
                m[(2 * k + 1, j)] = v.im;
            }
            rhs[2 * k] = p.h[k].re * wgt;
            rhs[2 * k + 1] = p.h[k].im * wgt;
        }
        b.push(weighted_lstsq(&m, &rhs)?.iter().copied().collect());
    }
    Some(problem.pack(a, &b, tau))
}

/// The continuous denominator (descending powers of s, leading 1) of an ARX fit with
/// `na = den`, `nb = den + 1` per input and delay `nk` samples, poles mapped by
/// `s = ln(z) / ts`. `None` when the regression is rank deficient or too short.
pub fn arx_denominator(
    inputs: &[Vec<f64>],
    y: &[f64],
    ts: f64,
    den: usize,
    nk: usize,
) -> Option<Vec<f64>> {
    arx_denominator_in(inputs, y, ts, den, nk, std::slice::from_ref(&(0..y.len())))
}

/// [`arx_denominator`] on a record in segments (`ranges`, e.g. split at gaps): the rows are
/// those of every segment whose lags stay inside it, and each segment has its own intercept
/// (its own operating point).
pub fn arx_denominator_in(
    inputs: &[Vec<f64>],
    y: &[f64],
    ts: f64,
    den: usize,
    nk: usize,
    ranges: &[Range<usize>],
) -> Option<Vec<f64>> {
    if den == 0 {
        return Some(vec![1.0]);
    }
    let na = den;
    let nb = den + 1;
    let k0 = na.max(nk + nb - 1);
    let usable: Vec<&Range<usize>> = ranges
        .iter()
        .filter(|r| r.end <= y.len() && r.len() > k0)
        .collect();
    let rows: usize = usable.iter().map(|r| r.len() - k0).sum();
    if usable.is_empty() || rows <= 4 * (na + nb * inputs.len()) {
        return None;
    }
    // The rows, at most ARX_MAX_ROWS of them, taken segment by segment.
    let mut budget = ARX_MAX_ROWS;
    let mut blocks: Vec<Range<usize>> = Vec::with_capacity(usable.len());
    for r in usable {
        if budget == 0 {
            break;
        }
        let start = r.start + k0;
        let end = r.end.min(start + budget);
        budget -= end - start;
        blocks.push(start..end);
    }
    // An intercept column rather than mean removal: record means do not satisfy the
    // steady-state relation of the model exactly, and the mismatch would bias the poles.
    let d0 = na + nb * inputs.len();
    let d = d0 + blocks.len();
    let mut ls = LeastSquares::new(d);
    let mut phi = vec![0.0; d];
    for (s, rows) in blocks.into_iter().enumerate() {
        phi[d0..].fill(0.0);
        phi[d0 + s] = 1.0;
        for k in rows {
            for i in 0..na {
                phi[i] = -y[k - 1 - i];
            }
            for (j, u) in inputs.iter().enumerate() {
                for l in 0..nb {
                    phi[na + j * nb + l] = u[k - nk - l];
                }
            }
            ls.push_row(&phi, y[k]);
        }
    }
    let sol = ls.finish().ok()?;
    let mut a = vec![1.0];
    a.extend_from_slice(&sol.theta[..na]);
    let roots = sysid_core::poles::roots(&a);
    // Multiply out prod (s - s_i) with complex arithmetic; conjugate pairs keep it real.
    let mut poly = vec![Complex64::new(1.0, 0.0)];
    for (re, im) in roots {
        let z = Complex64::new(re, im);
        let r = z.norm().max(1e-8);
        let s = if im.abs() <= 1e-12 * r && re < 0.0 {
            // A negative real z has no real logarithm: keep its decay rate only.
            Complex64::new(r.ln() / ts, 0.0)
        } else if im.abs() <= 1e-12 * r {
            Complex64::new(r.ln() / ts, 0.0)
        } else {
            Complex64::new(r.ln(), z.arg()) / ts
        };
        let mut next = vec![Complex64::new(0.0, 0.0); poly.len() + 1];
        for (i, c) in poly.iter().enumerate() {
            next[i] += c;
            next[i + 1] -= c * s;
        }
        poly = next;
    }
    let out: Vec<f64> = poly.iter().map(|c| c.re).collect();
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Normalised ascending denominator coefficients from a physical descending one.
pub fn normalise_den(problem: &Problem, den_desc: &[f64]) -> Vec<f64> {
    let n = problem.den;
    (0..n)
        .map(|i| den_desc[n - i] / problem.w0.powi((n - i) as i32))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navfit::CoherenceWeight;

    #[test]
    fn arx_poles_map_back_to_the_continuous_ones() {
        // Discrete samples of a continuous second-order system (wn = 5, zeta = 0.4),
        // exactly discretised: poles z = exp(s ts).
        let ts = 0.02;
        let (wn, zeta) = (5.0f64, 0.4f64);
        let sr = -zeta * wn;
        let si = wn * (1.0 - zeta * zeta).sqrt();
        let zr = (sr * ts).exp() * (si * ts).cos();
        let zabs2 = (2.0 * sr * ts).exp();
        let (a1, a2) = (-2.0 * zr, zabs2);
        let mut rng = sysid_core::signal::Rng::new(5);
        let u = rng.prbs(3000, 1.0, 3);
        let mut y = vec![0.0; 3000];
        for k in 2..3000 {
            y[k] = -a1 * y[k - 1] - a2 * y[k - 2] + 0.01 * u[k - 1] + 0.009 * u[k - 2];
        }
        let den = arx_denominator(&[u], &y, ts, 2, 1).unwrap();
        assert!((den[1] - 2.0 * zeta * wn).abs() < 1e-6, "{den:?}");
        assert!((den[2] - wn * wn).abs() < 1e-5, "{den:?}");
    }

    #[test]
    fn sk_seed_of_an_exact_response_is_exact() {
        let w: Vec<f64> = (0..20).map(|k| 0.5 * 80f64.powf(k as f64 / 19.0)).collect();
        let h: Vec<Complex64> = w
            .iter()
            .map(|w| {
                let s = Complex64::new(0.0, *w);
                (s * 2.0 + 30.0) / (s * s + s * 4.0 + 25.0) * (-s * 0.05).exp()
            })
            .collect();
        let pts = vec![FitPoints {
            w,
            h,
            coherence: vec![0.9; 20],
        }];
        let p = Problem::new(&pts, 2, 1, (0.0, 0.1), CoherenceWeight::Book);
        let x = sk_seed(&p, &pts, 0.05 * p.w0, 4).unwrap();
        let (den, num, _, _) = p.to_physical(&x);
        assert!(
            (den[1] - 4.0).abs() < 1e-8 && (den[2] - 25.0).abs() < 1e-7,
            "{den:?}"
        );
        assert!((num[0][0] - 2.0).abs() < 1e-8 && (num[0][1] - 30.0).abs() < 1e-7);
        assert!(p.cost(&x) < 1e-12);
    }
}
