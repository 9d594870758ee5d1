//! Multiple-input conditioning (METHODS.md 6; Bendat and Piersol): conditioned frequency
//! responses, partial and multiple coherence from the spectral matrix, for any number of
//! inputs.
//!
//! With the input spectral matrix `Gxx` (m x m), the input/output cross spectra `Gxy`
//! (`G_iy = E[conj(X_i) Y]`) and the output spectrum `Gyy`, at each frequency:
//!
//! ```text
//! H          = Gxx^-1 Gxy                                  (conditioned responses)
//! gamma_y:x  = Gxy^H Gxx^-1 Gxy / Gyy = 1 - Gnn / Gyy      (multiple coherence)
//! G_ii.o     = 1 / (Gxx^-1)_ii                             (input i conditioned on the others)
//! G_iy.o     = H_i G_ii.o
//! G_yy.o     = Gyy - G_yo G_oo^-1 G_oy                     (o: the other inputs)
//! gamma_iy.o = |G_iy.o|^2 / (G_ii.o G_yy.o)                (partial coherence)
//! rho_i      = 1 - G_ii.o / G_ii                           (coherence of input i with the others)
//! ```
//!
//! For two inputs these are METHODS.md's `G22.1 = G22 (1 - gamma12^2)`,
//! `G2y.1 = G2y - (G21/G11) G1y`, `Gyy.1 = Gyy (1 - gamma1y^2)`; for one input `H = Gxy/Gxx`
//! and the partial coherence is the ordinary one. `rho_i` near 1 means input `i` is (nearly) a
//! linear function of the others at that frequency: the conditioned responses then rest on a
//! small remainder and their random error grows like `1 / (1 - rho_i)`.

use nalgebra::{DMatrix, DVector};
use realfft::num_complex::Complex64;

/// Inputs whose coherence with the other inputs reaches this are too correlated to condition
/// on reliably (frequencies where it happens are reported).
pub const INPUT_COHERENCE_WARN: f64 = 0.5;

/// Beyond this the input matrix is treated as singular at that frequency.
const SINGULAR: f64 = 1.0 - 1e-10;

/// Conditioned quantities at one frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct Conditioned {
    /// Conditioned frequency response of the output to each input.
    pub h: Vec<Complex64>,
    /// Partial coherence of each input with the output, the other inputs removed.
    pub partial: Vec<f64>,
    /// Ordinary coherence of each input with the output.
    pub ordinary: Vec<f64>,
    /// Multiple coherence of the output with all inputs.
    pub multiple: f64,
    /// Coherence of each input with the other inputs (0 for a single input).
    pub input_coherence: Vec<f64>,
    /// False where the responses cannot be computed: an input without power, inputs linearly
    /// dependent at this frequency, or an output without power.
    pub valid: bool,
}

fn to_matrix(block: &[Complex64], p: usize, idx: &[usize]) -> DMatrix<Complex64> {
    DMatrix::from_fn(idx.len(), idx.len(), |r, c| block[idx[r] * p + idx[c]])
}

/// Multiple coherence of the last signal with the first `n_in` ones, from a `p x p` block
/// (`p = n_in + 1`); 0 where it cannot be computed.
pub fn multiple_coherence(block: &[Complex64], n_in: usize) -> f64 {
    let p = n_in + 1;
    let gyy = block[p * p - 1].re;
    if gyy.is_nan() || gyy <= 0.0 {
        return 0.0;
    }
    if n_in == 1 {
        let gxx = block[0].re;
        return crate::spectra::coherence_of(gxx, gyy, block[1]);
    }
    let c = condition(block, n_in);
    if c.valid { c.multiple } else { 0.0 }
}

/// Conditions the output (last signal) on the `n_in` inputs of a `p x p` spectral block.
pub fn condition(block: &[Complex64], n_in: usize) -> Conditioned {
    let p = n_in + 1;
    let y = n_in;
    let zero = Complex64::new(0.0, 0.0);
    let gyy = block[y * p + y].re;
    let gii: Vec<f64> = (0..n_in).map(|i| block[i * p + i].re).collect();
    let ordinary: Vec<f64> = (0..n_in)
        .map(|i| crate::spectra::coherence_of(gii[i], gyy, block[i * p + y]))
        .collect();
    let invalid = |ordinary: Vec<f64>| Conditioned {
        h: vec![zero; n_in],
        partial: vec![0.0; n_in],
        ordinary,
        multiple: 0.0,
        input_coherence: vec![0.0; n_in],
        valid: false,
    };
    if gii.iter().any(|g| !(*g > 0.0 && g.is_finite())) || !(gyy > 0.0 && gyy.is_finite()) {
        return invalid(ordinary);
    }
    // Normalise the input matrix to unit diagonal so that the singularity test is about
    // correlation, not units.
    let d: Vec<f64> = gii.iter().map(|g| 1.0 / g.sqrt()).collect();
    let inputs: Vec<usize> = (0..n_in).collect();
    let mut r = to_matrix(block, p, &inputs);
    for i in 0..n_in {
        for j in 0..n_in {
            r[(i, j)] *= d[i] * d[j];
        }
    }
    let Some(chol) = r.clone().cholesky() else {
        return invalid(ordinary);
    };
    let rinv = chol.inverse();
    let input_coherence: Vec<f64> = (0..n_in)
        .map(|i| (1.0 - 1.0 / rinv[(i, i)].re).clamp(0.0, 1.0))
        .collect();
    if input_coherence
        .iter()
        .any(|c| *c > SINGULAR || !c.is_finite())
    {
        return invalid(ordinary);
    }
    let gxy = DVector::from_fn(n_in, |i, _| block[i * p + y] * d[i]);
    let hn = chol.solve(&gxy);
    let h: Vec<Complex64> = (0..n_in).map(|i| hn[i] * d[i]).collect();
    let explained: f64 = (0..n_in).map(|i| (block[i * p + y].conj() * h[i]).re).sum();
    let multiple = (explained / gyy).clamp(0.0, 1.0);
    let partial = (0..n_in)
        .map(|i| {
            if n_in == 1 {
                return ordinary[0];
            }
            let g_ii_o = gii[i] / rinv[(i, i)].re;
            let g_iy_o = h[i] * g_ii_o;
            let others: Vec<usize> = (0..n_in).filter(|&j| j != i).collect();
            let goo = to_matrix(block, p, &others);
            let goy = DVector::from_fn(others.len(), |r, _| block[others[r] * p + y]);
            let Some(c) = goo.cholesky() else {
                return 0.0;
            };
            let x = c.solve(&goy);
            let g_yy_o = gyy
                - goy
                    .iter()
                    .zip(x.iter())
                    .map(|(a, b)| (a.conj() * b).re)
                    .sum::<f64>();
            let den = g_ii_o * g_yy_o;
            if den > 0.0 && den.is_finite() {
                (g_iy_o.norm_sqr() / den).clamp(0.0, 1.0)
            } else {
                0.0
            }
        })
        .collect();
    let valid = h.iter().all(|v| v.re.is_finite() && v.im.is_finite());
    Conditioned {
        h,
        partial,
        ordinary,
        multiple,
        input_coherence,
        valid,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn c(re: f64, im: f64) -> Complex64 {
        Complex64::new(re, im)
    }

    /// A valid 3x3 spectral matrix: G = A^H A for a random-ish A.
    fn block() -> Vec<Complex64> {
        let a = [
            [c(1.0, 0.2), c(0.4, -0.3), c(0.7, 0.1)],
            [c(-0.2, 0.5), c(1.1, 0.0), c(0.3, 0.6)],
            [c(0.3, -0.1), c(0.2, 0.2), c(0.9, -0.4)],
            [c(0.1, 0.1), c(-0.5, 0.3), c(0.2, 0.0)],
        ];
        let mut g = vec![c(0.0, 0.0); 9];
        for i in 0..3 {
            for j in 0..3 {
                g[i * 3 + j] = a.iter().map(|row| row[i].conj() * row[j]).sum();
            }
        }
        g
    }

    #[test]
    fn two_input_conditioning_matches_the_textbook_formulas() {
        let g = block();
        let at = |i: usize, j: usize| g[i * 3 + j];
        let cnd = condition(&g, 2);
        assert!(cnd.valid);
        // METHODS.md 6, input 1 = index 0, input 2 = index 1, output = index 2.
        let g11 = at(0, 0).re;
        let g22 = at(1, 1).re;
        let gyy = at(2, 2).re;
        let g12sq = at(0, 1).norm_sqr() / (g11 * g22);
        let g1ysq = at(0, 2).norm_sqr() / (g11 * gyy);
        let g22_1 = g22 * (1.0 - g12sq);
        let g2y_1 = at(1, 2) - at(1, 0) / g11 * at(0, 2);
        let gyy_1 = gyy * (1.0 - g1ysq);
        let partial2 = g2y_1.norm_sqr() / (g22_1 * gyy_1);
        assert!(
            (cnd.partial[1] - partial2).abs() < 1e-12,
            "{} {partial2}",
            cnd.partial[1]
        );
        assert!((cnd.input_coherence[1] - g12sq).abs() < 1e-12);
        // H2 = G2y.1 / G22.1
        assert!((cnd.h[1] - g2y_1 / g22_1).norm() < 1e-12);
        // Multiple coherence = 1 - Gnn / Gyy with Gnn = Gyy - Gxy^H H.
        let gnn = gyy - (at(0, 2).conj() * cnd.h[0] + at(1, 2).conj() * cnd.h[1]).re;
        assert!((cnd.multiple - (1.0 - gnn / gyy)).abs() < 1e-12);
    }

    #[test]
    fn identical_inputs_are_reported_as_not_conditionable() {
        // x2 = x1: the input matrix is singular.
        let g = vec![
            c(1.0, 0.0),
            c(1.0, 0.0),
            c(0.5, 0.1),
            c(1.0, 0.0),
            c(1.0, 0.0),
            c(0.5, 0.1),
            c(0.5, -0.1),
            c(0.5, -0.1),
            c(2.0, 0.0),
        ];
        let cnd = condition(&g, 2);
        assert!(!cnd.valid);
        assert!(cnd.h.iter().all(|h| h.re.is_finite()));
    }

    #[test]
    fn single_input_partial_coherence_is_the_ordinary_one() {
        let g = vec![c(2.0, 0.0), c(0.6, 0.8), c(0.6, -0.8), c(1.0, 0.0)];
        let cnd = condition(&g, 1);
        assert!((cnd.partial[0] - 0.5).abs() < 1e-15);
        assert!((cnd.multiple - 0.5).abs() < 1e-15);
        assert!((cnd.h[0] - c(0.3, 0.4)).norm() < 1e-15);
    }
}
