//! Closed-loop identification with a reference: the plant as the ratio of the two responses
//! to the loop's external input (the joint input-output, or indirect spectral, method;
//! Ljung, *System Identification*, 2nd ed., section 13.5; Akaike 1967; Tischler and Remple
//! on piloted closed-loop sweeps).
//!
//! # Equations
//!
//! The loop: plant `y = G u + v` (`v`: turbulence, sensor noise and everything else not
//! caused by `u`), controller `u = C (r - y) + w` with the reference `r` (pilot stick, rate or
//! attitude target, an injected sweep). With the sensitivity `S = 1 / (1 + G C)`:
//!
//! ```text
//! u = S C r + S (w - C v)          y = G S C r + S (v + G w)
//! ```
//!
//! Cross spectra with the reference (`S_ab = E[conj(A) B]`, Welch estimates): when `r` is
//! independent of `v` and `w`, the noise terms average out of
//!
//! ```text
//! S_ru = S C S_rr        S_ry = G S C S_rr        =>     G = S_ry / S_ru
//! ```
//!
//! whatever `C` is (linear, possibly unknown, with its own dynamics). The direct estimate
//! `S_uy / S_uu` instead mixes `G` with `-1/C` where `v` dominates (see [`crate::band`]).
//!
//! Coherences: `gamma_ru^2 = |S_ru|^2 / (S_rr S_uu)` and `gamma_ry^2 = |S_ry|^2 / (S_rr S_yy)`.
//! A frequency is usable when **both** reach `coherence_min` (the band and the fit points are
//! chosen on `min(gamma_ru^2, gamma_ry^2)`). The ratio's relative random error is
//! `eps^2 = eps_ry^2 + eps_ru^2` with `eps_x^2 = (1 - gamma_x^2) / (gamma_x^2 2 n_d)`, the error
//! of a single response of coherence
//!
//! ```text
//! gamma_eff^2 = 1 / (1 / gamma_ry^2 + 1 / gamma_ru^2 - 1)
//! ```
//!
//! which weights the composite windows and the NAVFIT cost (`W_gamma` of `gamma_eff^2`).
//!
//! # Assumptions and limits
//!
//! - The reference is measured without error and is **independent of the noise** `v` (and of
//!   any input disturbance `w`): a pilot reacting to turbulence, or a "reference" computed from
//!   the measured output (an attitude-loop output feeding the rate loop), breaks it, and the
//!   estimate then drifts towards `-1/C` again.
//! - The loop is linear over the record: saturation (motors at their limits) and integrator
//!   wind-up are not.
//! - One reference determines one plant input. With several inputs the cross spectra with one
//!   `r` give one equation per frequency for several unknowns: the fit is refused, naming
//!   `--reference` (fit one input at a time, or give as many independent references as inputs,
//!   which this crate does not take).
//! - Where the reference does not excite the loop (`gamma_ru^2` low), the ratio is noise:
//!   those frequencies are outside the band.

use realfft::num_complex::Complex64;
use sysid_core::{Error, Result};

use crate::spectra::coherence_of;

/// Indices of the three signals in a spectral block `[u, y, r]`.
const U: usize = 0;
const Y: usize = 1;
const R: usize = 2;
const P: usize = 3;

/// The reference-ratio response at one frequency of a 3x3 block `[u, y, r]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefResponse {
    /// `G = S_ry / S_ru`.
    pub g: Complex64,
    /// `gamma_ru^2`.
    pub coherence_ru: f64,
    /// `gamma_ry^2`.
    pub coherence_ry: f64,
    /// `gamma_uy^2` (the direct estimate's coherence, for the record).
    pub coherence_uy: f64,
    /// `gamma_eff^2` (see the module docs).
    pub coherence_eff: f64,
    /// False where a spectrum has no power or the ratio is not finite.
    pub valid: bool,
}

impl RefResponse {
    /// The coherence that selects band and fit points: `min(gamma_ru^2, gamma_ry^2)`.
    pub fn select(&self) -> f64 {
        self.coherence_ru.min(self.coherence_ry)
    }
}

/// `gamma_eff^2` of two coherences (0 when either is 0).
pub fn effective_coherence(ry: f64, ru: f64) -> f64 {
    if !(ry > 0.0 && ru > 0.0) {
        return 0.0;
    }
    let v = 1.0 / (1.0 / ry + 1.0 / ru - 1.0);
    if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The response from a `[u, y, r]` spectral block.
pub fn respond(block: &[Complex64]) -> RefResponse {
    let at = |i: usize, j: usize| block[i * P + j];
    let (suu, syy, srr) = (at(U, U).re, at(Y, Y).re, at(R, R).re);
    let (sru, sry) = (at(R, U), at(R, Y));
    let coherence_ru = coherence_of(srr, suu, sru);
    let coherence_ry = coherence_of(srr, syy, sry);
    let coherence_uy = coherence_of(suu, syy, at(U, Y));
    let powered = [suu, syy, srr].iter().all(|v| *v > 0.0 && v.is_finite());
    let g = if powered && sru.norm() > 0.0 {
        sry / sru
    } else {
        Complex64::new(0.0, 0.0)
    };
    let valid = powered && g.re.is_finite() && g.im.is_finite() && g.norm() > 0.0;
    RefResponse {
        g: if valid { g } else { Complex64::new(0.0, 0.0) },
        coherence_ru: if valid { coherence_ru } else { 0.0 },
        coherence_ry: if valid { coherence_ry } else { 0.0 },
        coherence_uy,
        coherence_eff: if valid {
            effective_coherence(coherence_ry, coherence_ru)
        } else {
            0.0
        },
        valid,
    }
}

/// The composite-window weighting coherence of a `[u, y, r]` block: `gamma_eff^2`.
pub fn weighting_coherence(block: &[Complex64]) -> f64 {
    respond(block).coherence_eff
}

/// Refuses a reference that cannot identify the plant.
pub(crate) fn check_reference(r: &[f64], n: usize, n_in: usize, name: &str) -> Result<()> {
    if n_in > 1 {
        return Err(Error::arg(
            "--reference",
            format!(
                "one reference (`{name}`) cannot separate {n_in} inputs: its cross spectra give \
                 one equation per frequency for {n_in} unknown responses; fit one input at a \
                 time with --reference, or leave --reference out to condition the inputs on \
                 each other (open loop)"
            ),
        ));
    }
    if r.len() != n {
        return Err(Error::arg(
            "--reference",
            format!(
                "the reference `{name}` has {} samples, the output {n}",
                r.len()
            ),
        ));
    }
    if let Some(k) = r.iter().position(|v| !v.is_finite()) {
        return Err(Error::arg(
            "--reference",
            format!("the reference `{name}` is not finite at sample {k}"),
        ));
    }
    let (lo, hi) = r
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        });
    if hi - lo <= 1e-12 * lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE) {
        return Err(Error::arg(
            "--reference",
            format!(
                "the reference `{name}` is constant over the window: it does not excite the \
                 loop; choose a window where it moves or another reference channel"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn c(re: f64, im: f64) -> Complex64 {
        Complex64::new(re, im)
    }

    #[test]
    fn the_ratio_of_the_reference_responses_is_the_plant_whatever_the_controller() {
        // One frequency, exact spectra of r -> u = S C r, y = G u, no noise.
        let g = c(0.2, -0.5);
        let ctl = c(3.0, 1.0);
        let s = c(1.0, 0.0) / (c(1.0, 0.0) + g * ctl);
        let (tu, ty) = (s * ctl, g * s * ctl);
        let srr = 2.0;
        // Block of [u, y, r] with X = T r: S_ab = conj(T_a) T_b S_rr.
        let t = [tu, ty, c(1.0, 0.0)];
        let block: Vec<Complex64> = (0..9).map(|k| t[k / 3].conj() * t[k % 3] * srr).collect();
        let r = respond(&block);
        assert!(r.valid);
        assert!((r.g - g).norm() < 1e-12, "{:?}", r.g);
        assert!((r.coherence_ru - 1.0).abs() < 1e-12 && (r.coherence_ry - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_effective_coherence_adds_the_random_errors_of_both_paths() {
        assert!((effective_coherence(1.0, 0.7) - 0.7).abs() < 1e-12);
        let (a, b) = (0.9f64, 0.8f64);
        let e = effective_coherence(a, b);
        let err = |g: f64| (1.0 - g) / g;
        assert!((err(e) - (err(a) + err(b))).abs() < 1e-12);
        assert_eq!(effective_coherence(0.0, 0.9), 0.0);
    }

    #[test]
    fn a_reference_without_power_gives_an_invalid_point_not_a_nan() {
        let block = vec![
            c(1.0, 0.0),
            c(0.1, 0.0),
            c(0.0, 0.0),
            c(0.1, 0.0),
            c(1.0, 0.0),
            c(0.0, 0.0),
            c(0.0, 0.0),
            c(0.0, 0.0),
            c(0.0, 0.0),
        ];
        let r = respond(&block);
        assert!(!r.valid);
        assert_eq!(r.g, c(0.0, 0.0));
        assert_eq!(r.coherence_eff, 0.0);
    }
}
