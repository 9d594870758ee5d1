//! Polynomial roots and poles with natural frequency and damping (MATLAB's `damp`).
//!
//! Roots come from the eigenvalues of the companion matrix (nalgebra's real Schur form), the
//! standard backward-stable way for the low orders identification uses.

use nalgebra::DMatrix;

use crate::model::Pole;

/// Roots of `c[0] x^n + c[1] x^(n-1) + ... + c[n]` (descending powers), as `(re, im)`.
/// Leading zeros are dropped; a constant polynomial has no roots.
pub fn roots(c: &[f64]) -> Vec<(f64, f64)> {
    let first = c.iter().position(|v| *v != 0.0);
    let Some(first) = first else {
        return Vec::new();
    };
    let c = &c[first..];
    // Trailing zero coefficients are roots at the origin.
    let last = c.iter().rposition(|v| *v != 0.0).unwrap_or(0);
    let zeros_at_origin = c.len() - 1 - last;
    let c = &c[..=last];
    let n = c.len() - 1;
    let mut out = vec![(0.0, 0.0); zeros_at_origin];
    if n == 0 {
        return out;
    }
    let lead = c[0];
    let mut m = DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        m[(0, j)] = -c[j + 1] / lead;
    }
    for i in 1..n {
        m[(i, i - 1)] = 1.0;
    }
    let ev = m.complex_eigenvalues();
    out.extend(ev.iter().map(|z| (z.re, z.im)));
    out.sort_by(|a, b| {
        b.0.hypot(b.1)
            .total_cmp(&a.0.hypot(a.1))
            .then(a.1.total_cmp(&b.1))
    });
    out
}

/// Poles of a discrete model with denominator `a = [1, a1, .., an]` (powers of q^-1), with the
/// natural frequency and damping of `ln(z)/ts`.
pub fn discrete_poles(a: &[f64], ts: f64) -> Vec<Pole> {
    roots(a)
        .into_iter()
        .map(|(re, im)| {
            let r = re.hypot(im);
            let (wn, zeta) = if r > 0.0 && ts > 0.0 {
                let sre = r.ln() / ts;
                let sim = im.atan2(re) / ts;
                let wn = sre.hypot(sim);
                (Some(wn), (wn > 0.0).then(|| -sre / wn))
            } else {
                (None, None)
            };
            Pole { re, im, wn, zeta }
        })
        .collect()
}

/// Poles of a continuous model with denominator `den` in descending powers of s.
pub fn continuous_poles(den: &[f64]) -> Vec<Pole> {
    roots(den)
        .into_iter()
        .map(|(re, im)| {
            let wn = re.hypot(im);
            Pole {
                re,
                im,
                wn: Some(wn),
                zeta: (wn > 0.0).then(|| -re / wn),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_of_a_quadratic_with_complex_pair() {
        // s^2 + 2 s + 5: -1 +- 2j
        let r = roots(&[1.0, 2.0, 5.0]);
        assert_eq!(r.len(), 2);
        for (re, im) in r {
            assert!((re + 1.0).abs() < 1e-12 && (im.abs() - 2.0).abs() < 1e-12);
        }
    }

    #[test]
    fn continuous_pair_reports_natural_frequency_and_damping() {
        // wn = 10, zeta = 0.3
        let p = continuous_poles(&[1.0, 6.0, 100.0]);
        for pole in p {
            assert!((pole.wn.unwrap() - 10.0).abs() < 1e-10);
            assert!((pole.zeta.unwrap() - 0.3).abs() < 1e-10);
        }
    }

    #[test]
    #[allow(clippy::approx_constant)] // 0.6931 is the paper's a2, not ln 2
    fn published_altitude_model_has_a_pole_outside_the_unit_circle() {
        // METHODS.md 4: A = 1 - 1.696 q^-1 + 0.6931 q^-2 has a root at 1.00926.
        let p = discrete_poles(&[1.0, -1.696, 0.6931], 0.065);
        let max = p.iter().map(Pole::abs).fold(0.0, f64::max);
        assert!((max - 1.00926).abs() < 1e-4, "{max}");
    }

    #[test]
    fn zero_roots_at_the_origin_are_kept() {
        let r = roots(&[1.0, 3.0, 0.0]);
        assert_eq!(r.len(), 2);
        assert!(r.iter().any(|(re, im)| *re == 0.0 && *im == 0.0));
    }
}
