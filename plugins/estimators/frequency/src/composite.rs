//! Composite windowing (METHODS.md 6, CIFER): spectral matrices of several window lengths
//! combined per frequency, each weighted by its random error.
//!
//! For window `i` with `n_d,i` averaged segments and coherence `gamma_i^2` at a frequency,
//!
//! ```text
//! eps_i = 0.7416 sqrt(1 - gamma_i^2) / (|gamma_i| sqrt(2 n_d,i))
//! G_c   = sum_i G_i / eps_i^2  /  sum_i 1 / eps_i^2          (inverse-variance weights)
//! eps_c = 1 / sqrt(sum_i 1 / eps_i^2)
//! ```
//!
//! The weights are common to every entry of the spectral matrix at that frequency, so the
//! composite matrix stays Hermitian positive semidefinite and the conditioning that follows is
//! well defined. `gamma^2` is the multiple coherence of the output with all inputs (the
//! ordinary coherence for one input). A window takes part only at frequencies with at least
//! two periods in it (`w >= 4 pi / T_window`): below that its estimate is leakage, whatever its
//! coherence says. The factor 0.7416 (overlap and taper, as an open re-implementation uses)
//! changes no weight, only the reported error.

use std::f64::consts::PI;
use std::ops::Range;

use realfft::num_complex::Complex64;
use sysid_core::{Error, Result};

use crate::miso;
use crate::spectra::{SegmentDetrend, Segmenting, SpectralMatrix, spectral_matrix_in};

/// Random-error factor for Hann windows with overlap.
pub const RANDOM_ERROR_FACTOR: f64 = 0.7416;

/// Coherence is clamped below this so that a noise-free record gets a large, finite weight.
const COHERENCE_CAP: f64 = 1.0 - 1e-12;

/// The composite spectral matrix and what went into it.
#[derive(Debug, Clone, PartialEq)]
pub struct Composite {
    /// The combined spectral matrix (its `segments` and `window_len` are those of the
    /// longest window).
    pub matrix: SpectralMatrix,
    /// Window lengths used (samples), longest first.
    pub window_lens: Vec<usize>,
    /// Segments averaged per window.
    pub segments: Vec<usize>,
    /// `weights[k][i]`: normalised weight of window `i` at frequency `k`.
    pub weights: Vec<Vec<f64>>,
    /// Random error of the composite at each frequency (`f64::INFINITY` where every window
    /// has zero coherence).
    pub random_error: Vec<f64>,
    /// Frequencies below two periods of the longest window (only the longest window is used
    /// there).
    pub below_two_periods: usize,
}

/// Automatic window lengths (seconds), longest first: `count` lengths spaced geometrically
/// from `T_max = min(T/2, 20 * 2 pi / w_min)` (half the record at most, CIFER's guideline;
/// twenty periods of the lowest frequency is enough) down to
/// `T_min = max(10 * 2 pi / w_max, 32 ts)` (ten periods of the highest frequency).
/// Errors when the record cannot hold two periods of `w_min`.
pub fn auto_windows(
    record: f64,
    ts: f64,
    w_min: f64,
    w_max: f64,
    count: usize,
) -> Result<Vec<f64>> {
    let two_periods = 4.0 * PI / w_min;
    if record < two_periods {
        return Err(Error::param(
            "w_min",
            format!(
                "the record of {record:.3} s is too short for w_min = {w_min} rad/s: one window \
                 must hold two periods ({two_periods:.3} s) and the record at least that; \
                 raise w_min to {:.4} rad/s or more, or use a longer record",
                4.0 * PI / record
            ),
        ));
    }
    let t_max = (record / 2.0)
        .min(20.0 * 2.0 * PI / w_min)
        .max(two_periods.min(record));
    let t_min = (10.0 * 2.0 * PI / w_max).max(32.0 * ts).min(t_max);
    let count = count.max(1);
    if count == 1 || t_max <= t_min * (1.0 + 1e-9) {
        return Ok(vec![t_max]);
    }
    let r = (t_min / t_max).powf(1.0 / (count - 1) as f64);
    Ok((0..count).map(|i| t_max * r.powi(i as i32)).collect())
}

/// Composite spectral matrix of `signals` (inputs first, the output last) on the frequencies
/// `w` (rad/s) from the windows `windows_s` (seconds), Hann windows with `overlap` (fraction)
/// and per-segment mean removal.
pub fn composite(
    signals: &[&[f64]],
    ts: f64,
    windows_s: &[f64],
    overlap: f64,
    w: &[f64],
) -> Result<Composite> {
    let n = signals.first().map_or(0, |s| s.len());
    composite_in(
        signals,
        ts,
        windows_s,
        overlap,
        w,
        std::slice::from_ref(&(0..n)),
    )
}

/// [`composite`] over a record in segments (`ranges`, e.g. split at gaps): every window lies
/// wholly inside one segment, so no spectrum mixes samples from both sides of a gap. The
/// windows must fit in the longest segment.
pub fn composite_in(
    signals: &[&[f64]],
    ts: f64,
    windows_s: &[f64],
    overlap: f64,
    w: &[f64],
    ranges: &[Range<usize>],
) -> Result<Composite> {
    let n_in = signals.len().saturating_sub(1);
    composite_weighted(signals, ts, windows_s, overlap, w, ranges, &|block| {
        miso::multiple_coherence(block, n_in)
    })
}

/// [`composite_in`] with the windows weighted by `coherence` of each window's spectral block
/// instead of the output's multiple coherence (the reference-ratio response weights by its
/// effective coherence, [`crate::reference::weighting_coherence`]). A coherence that is not
/// finite counts as zero.
pub fn composite_weighted(
    signals: &[&[f64]],
    ts: f64,
    windows_s: &[f64],
    overlap: f64,
    w: &[f64],
    ranges: &[Range<usize>],
    coherence: &dyn Fn(&[Complex64]) -> f64,
) -> Result<Composite> {
    let coherence = |b: &[Complex64]| {
        let g = coherence(b);
        if g.is_finite() {
            g.clamp(0.0, 1.0)
        } else {
            0.0
        }
    };
    // The longest stretch a window can lie in: the record, or its longest segment.
    let n = ranges.iter().map(|r| r.len()).max().unwrap_or(0);
    let several = ranges.len() > 1;
    if windows_s.is_empty() {
        return Err(Error::param("windows", "at least one window is needed"));
    }
    let mut lens: Vec<usize> = Vec::with_capacity(windows_s.len());
    for t in windows_s {
        let l = (t / ts).round();
        if !(l.is_finite() && l >= 8.0) {
            return Err(Error::param(
                "window_lengths",
                format!(
                    "a window of {t} s is {l} samples at Ts = {ts} s; windows need at least 8 \
                     samples"
                ),
            ));
        }
        if l > n as f64 {
            let what = if several {
                "the longest segment of the record"
            } else {
                "the record"
            };
            return Err(Error::param(
                "window_lengths",
                format!(
                    "a window of {t} s ({l} samples) is longer than {what} ({:.3} s, {n} \
                     samples); choose shorter windows",
                    n as f64 * ts
                ),
            ));
        }
        lens.push(l as usize);
    }
    lens.sort_unstable_by(|a, b| b.cmp(a));
    lens.dedup();
    let mats = lens
        .iter()
        .map(|&l| {
            let ov = ((l as f64) * overlap).round() as usize;
            let seg = Segmenting {
                window_len: l,
                overlap: ov.min(l - 1),
                detrend: SegmentDetrend::Constant,
            };
            spectral_matrix_in(signals, ts, &seg, w, ranges)
        })
        .collect::<Result<Vec<_>>>()?;
    let p = signals.len();
    let pp = p * p;
    let zero = Complex64::new(0.0, 0.0);
    let mut g = vec![zero; w.len() * pp];
    let mut weights = Vec::with_capacity(w.len());
    let mut random_error = Vec::with_capacity(w.len());
    let mut below = 0;
    for (k, wk) in w.iter().enumerate() {
        let mut wt: Vec<f64> = Vec::with_capacity(mats.len());
        let mut any_valid = false;
        for (m, l) in mats.iter().zip(&lens) {
            let valid = *wk >= 4.0 * PI / (*l as f64 * ts) * (1.0 - 1e-9);
            any_valid |= valid;
            if !valid {
                wt.push(0.0);
                continue;
            }
            let g2 = coherence(m.block(k)).min(COHERENCE_CAP);
            let eps2 = RANDOM_ERROR_FACTOR.powi(2) * (1.0 - g2) / (g2 * 2.0 * m.segments as f64);
            wt.push(if g2 > 0.0 { 1.0 / eps2 } else { 0.0 });
        }
        if !any_valid {
            below += 1;
            wt.iter_mut().for_each(|v| *v = 0.0);
            let m = &mats[0];
            let g2 = coherence(m.block(k)).min(COHERENCE_CAP);
            wt[0] = if g2 > 0.0 {
                g2 * 2.0 * m.segments as f64 / (RANDOM_ERROR_FACTOR.powi(2) * (1.0 - g2))
            } else {
                0.0
            };
            if wt[0] == 0.0 {
                wt[0] = 1.0;
                random_error.push(f64::INFINITY);
            } else {
                random_error.push(1.0 / wt[0].sqrt());
            }
        } else {
            let total: f64 = wt.iter().sum();
            if total > 0.0 && total.is_finite() {
                random_error.push(1.0 / total.sqrt());
            } else {
                // No window sees any coherence here: average the valid ones plainly so the
                // spectra are still reported, and say the error is unbounded.
                for (v, l) in wt.iter_mut().zip(&lens) {
                    *v = if *wk >= 4.0 * PI / (*l as f64 * ts) * (1.0 - 1e-9) {
                        1.0
                    } else {
                        0.0
                    };
                }
                random_error.push(f64::INFINITY);
            }
        }
        let total: f64 = wt.iter().sum();
        wt.iter_mut().for_each(|v| *v /= total);
        let blk = &mut g[k * pp..(k + 1) * pp];
        for (m, wi) in mats.iter().zip(&wt) {
            if *wi == 0.0 {
                continue;
            }
            for (b, v) in blk.iter_mut().zip(m.block(k)) {
                *b += v * *wi;
            }
        }
        weights.push(wt);
    }
    let segments = mats.iter().map(|m| m.segments).collect();
    Ok(Composite {
        matrix: SpectralMatrix {
            w: w.to_vec(),
            p,
            g,
            segments: mats[0].segments,
            window_len: lens[0],
        },
        window_lens: lens,
        segments,
        weights,
        random_error,
        below_two_periods: below,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn auto_windows_span_the_frequency_range_longest_first() {
        let w = auto_windows(200.0, 0.025, 1.0, 40.0, 5).unwrap();
        assert_eq!(w.len(), 5);
        assert!((w[0] - 100.0).abs() < 1e-9, "{w:?}");
        assert!((w[4] - 10.0 * 2.0 * PI / 40.0).abs() < 1e-9, "{w:?}");
        assert!(w.windows(2).all(|p| p[0] > p[1]));
    }

    #[test]
    fn a_record_too_short_for_the_lowest_frequency_is_refused_with_the_fix() {
        let err = auto_windows(5.0, 0.01, 0.5, 20.0, 5).unwrap_err();
        assert_eq!(err.field(), Some("w_min"));
        assert!(err.to_string().contains("raise w_min to 2.5133"), "{err}");
    }
}
