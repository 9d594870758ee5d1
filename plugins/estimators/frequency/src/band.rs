//! The fit band: where the measured response is worth fitting.
//!
//! # The coherent band
//!
//! Without `w_min`/`w_max` the band is the widest contiguous range (in log frequency) where
//! the coherence that selects fit points (the ordinary or partial coherence; with a reference
//! both reference coherences, see [`crate::reference`]) reaches `coherence_min`, on a grid of
//! [`POINTS_PER_DECADE`] log-spaced frequencies from the lowest analysable frequency to the
//! default (or given) upper end. Two details make it robust on real records:
//!
//! - **Enough averages.** A coherence estimate of `n_d` averaged windows is biased upwards by
//!   about `(1 - gamma^2) / n_d` (two independent signals show `~1/n_d`), and with three
//!   averages, CIFER's "half the record" longest window, its 95 % significance level for zero
//!   coherence is `1 - 0.05^(1/(n_d-1)) = 0.78`: a record's lowest frequencies then look
//!   coherent whatever the data. The band analysis therefore uses windows with at least
//!   [`MIN_AVERAGES`] averages each (significance level about 0.35 with 50 % overlap, well
//!   below the usual threshold 0.6), and the lowest analysable frequency is two periods of the
//!   longest such window (CIFER's rule).
//! - **Isolated dips.** One grid frequency below the threshold between two passing stretches
//!   (a notch of the excitation, a random dip) does not split the band; its fit points are
//!   still dropped by the coherence filter.
//!
//! A band narrower than [`MIN_BAND_RATIO`] (an octave) cannot determine a transfer function
//! and is refused with the best range found; so is a record with no coherent frequency.
//!
//! # The feedback signature (no reference)
//!
//! In a closed loop `u = C (r - y)` with output disturbance `d`, the direct estimate is
//! `H = G_uy / G_uu = (G Phi_r - Phi_d / C) / (Phi_r + Phi_d)`: the plant where the reference
//! dominates, the *negative inverse controller* `-1/C` where the disturbance does (Bendat and
//! Piersol; Ljung, ch. 13), and the coherence is high in both regimes, low only where they mix.
//! Coherence alone cannot tell them apart; the model structure can. A stable model with
//! positive gain, `den - num` excess poles, zeros anywhere and a delay at most `delay_max` has
//! a phase in `[-90 den - w delay_max, 90 num]` degrees (mod 360): the phase of `-1/C` of a PI
//! or PID controller (near +-180 deg in its proportional range) lies outside it for low-order
//! models. [`FeedbackCheck`] looks at the low end of the coherent band for
//!
//! - phase lag the model structure cannot produce, beyond twice the phase's random error
//!   (`eps` of the composite, in radians): "phase near +-180 deg, a negative gain";
//! - after the fit, a magnitude that does not fall over the lowest or the highest octave of
//!   the band (least-squares slope above `-`[`RISING_DB_PER_DECADE`], at least
//!   [`SLOPE_EXCESS`] steeper than the fitted model's there) with a negative real part
//!   (phase lag beyond 90 deg), where the fitted plant falls: the `-s/K_i` of an integral
//!   controller at the low end, the plateau `-1/(K_p + K_d s)` of the controller where sensor
//!   noise drives the input at the high end ([`edge_slopes`]);
//! - coherence low just below the band although the input has power there, where the
//!   controller and the disturbance mix.
//!
//! The first two raise `closed_loop_suspected` (the third only supports it). When the band
//! came from coherence and the stretch of inadmissible phase at its low end leaves at least
//! an octave above it, the band starts above that stretch: those frequencies describe the
//! controller, not the plant. The finding says so and advises `--reference`, which removes the
//! ambiguity instead of guessing (see [`crate::reference`]).

use std::f64::consts::PI;
use std::ops::Range;

use realfft::num_complex::Complex64;
use sysid_core::{Error, Result};

use crate::spectra::{SegmentDetrend, Segmenting};

/// Fewest averaged windows of the coherence that chooses a band.
pub const MIN_AVERAGES: usize = 8;
/// Density of the band-analysis grid.
pub const POINTS_PER_DECADE: f64 = 40.0;
/// Narrowest band (`w_max / w_min`) a transfer function is fitted over.
pub const MIN_BAND_RATIO: f64 = 2.0;
/// Magnitude slope (dB per decade) at an end of the band above which the magnitude counts
/// as not falling (`-RISING_DB_PER_DECADE`) or rising.
pub const RISING_DB_PER_DECADE: f64 = 6.0;
/// How much steeper (dB per decade) a rising measured magnitude must be than the fitted
/// model's at an end of the band to count as the feedback signature.
pub const SLOPE_EXCESS: f64 = 12.0;

/// Where the fit band came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BandSource {
    /// Both ends given (`w_min` and `w_max`).
    Given,
    /// Both ends from coherence.
    Coherence,
    /// One end given, the other from coherence.
    Mixed,
}

impl BandSource {
    /// `given`, `coherence` or `mixed` (the report's `band_source`).
    pub fn as_str(self) -> &'static str {
        match self {
            BandSource::Given => "given",
            BandSource::Coherence => "coherence",
            BandSource::Mixed => "mixed",
        }
    }
}

/// The chosen fit band.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Low end (rad/s).
    pub lo: f64,
    /// High end (rad/s).
    pub hi: f64,
    /// How it was chosen.
    pub source: BandSource,
    /// The coherent range before the low end was raised past the feedback signature
    /// (`None` when not raised).
    pub coherent: Option<(f64, f64)>,
}

/// Windows (samples) of length `len` over `ranges` with `overlap` (fraction).
fn averages(ranges: &[Range<usize>], len: usize, overlap: f64) -> usize {
    let ov = ((len as f64) * overlap).round() as usize;
    let seg = Segmenting {
        window_len: len,
        overlap: ov.min(len.saturating_sub(1)),
        detrend: SegmentDetrend::Constant,
    };
    seg.window_starts(ranges).map_or(0, |s| s.len())
}

/// The longest window (samples, at least 8) giving at least [`MIN_AVERAGES`] averages over
/// `ranges`; `None` when even 8-sample windows give fewer.
pub fn longest_window(ranges: &[Range<usize>], overlap: f64) -> Option<usize> {
    let longest = ranges.iter().map(|r| r.len()).max().unwrap_or(0);
    let mut len = longest;
    while len >= 8 {
        if averages(ranges, len, overlap) >= MIN_AVERAGES {
            return Some(len);
        }
        // Shrink by about 2 % per step: a handful of spectral estimates, no more.
        len = (len as f64 * 0.98).floor() as usize;
    }
    None
}

/// Window lengths (s) of the band analysis, longest first: `count` geometrically spaced from
/// the longest window with [`MIN_AVERAGES`] averages down to
/// `max(10 * 2 pi / w_hi, 32 ts)` (as [`crate::composite::auto_windows`]).
pub fn analysis_windows(
    ranges: &[Range<usize>],
    ts: f64,
    overlap: f64,
    w_hi: f64,
    count: usize,
) -> Result<Vec<f64>> {
    let Some(len) = longest_window(ranges, overlap) else {
        let n: usize = ranges.iter().map(|r| r.len()).sum();
        return Err(Error::data(format!(
            "{n} samples are too few to estimate coherence with {MIN_AVERAGES} averaged \
             windows; use a longer record, or give w_min, w_max and window_lengths"
        )));
    };
    let t_max = len as f64 * ts;
    let t_min = (10.0 * 2.0 * PI / w_hi).max(32.0 * ts).min(t_max);
    let count = count.max(1);
    if count == 1 || t_max <= t_min * (1.0 + 1e-9) {
        return Ok(vec![t_max]);
    }
    let r = (t_min / t_max).powf(1.0 / (count - 1) as f64);
    Ok((0..count).map(|i| t_max * r.powi(i as i32)).collect())
}

/// A log grid over `[lo, hi]` with [`POINTS_PER_DECADE`] (at least 16 points).
pub fn analysis_grid(lo: f64, hi: f64) -> Vec<f64> {
    let n = ((hi / lo).log10() * POINTS_PER_DECADE).ceil().max(15.0) as usize + 1;
    let r = (hi / lo).ln();
    (0..n)
        .map(|k| lo * (r * k as f64 / (n - 1) as f64).exp())
        .collect()
}

/// Runs of passing points as inclusive index pairs, isolated single failing points bridged.
fn runs(pass: &[bool]) -> Vec<(usize, usize)> {
    let mut raw: Vec<(usize, usize)> = Vec::new();
    let mut start = None;
    for (k, p) in pass.iter().enumerate() {
        match (p, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                raw.push((s, k - 1));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        raw.push((s, pass.len() - 1));
    }
    let mut merged: Vec<(usize, usize)> = Vec::new();
    for r in raw {
        match merged.last_mut() {
            Some(last) if r.0 == last.1 + 2 => last.1 = r.1,
            _ => merged.push(r),
        }
    }
    merged
}

/// The widest run (in log frequency) of `pass` on the grid `w`, as inclusive indices.
pub fn widest_run(w: &[f64], pass: &[bool]) -> Option<(usize, usize)> {
    runs(pass)
        .into_iter()
        .map(|(a, b)| ((a, b), (w[b] / w[a]).ln()))
        .fold(
            None,
            |best: Option<((usize, usize), f64)>, (r, width)| match best {
                Some((_, bw)) if bw >= width => best,
                _ => Some((r, width)),
            },
        )
        .map(|(r, _)| r)
}

/// Chooses the coherent band on the analysis grid `w` with selection coherence `coh` (0
/// where the response could not be computed): the widest run, as inclusive indices.
/// Errors when no frequency passes or the widest run is narrower than [`MIN_BAND_RATIO`].
pub fn coherent_band(w: &[f64], coh: &[f64], threshold: f64) -> Result<(usize, usize)> {
    let pass: Vec<bool> = coh.iter().map(|c| *c >= threshold).collect();
    let (best_c, best_w) =
        coh.iter()
            .zip(w)
            .fold((0.0, w.first().copied().unwrap_or(0.0)), |a, (c, w)| {
                if *c > a.0 { (*c, *w) } else { a }
            });
    let lo = w.first().copied().unwrap_or(0.0);
    let hi = w.last().copied().unwrap_or(0.0);
    let Some((a, b)) = widest_run(w, &pass) else {
        return Err(Error::data(format!(
            "no usable fit band: the coherence reaches coherence_min = {threshold} nowhere in \
             [{lo:.4}, {hi:.4}] rad/s (the best is {best_c:.3} at {best_w:.3} rad/s); the \
             output does not respond linearly to the input there: check the channels, choose \
             a window with excitation, or give w_min and w_max to fit anyway"
        )));
    };
    if w[b] / w[a] < MIN_BAND_RATIO * (1.0 - 1e-9) {
        return Err(Error::data(format!(
            "no usable fit band: the widest range where the coherence reaches coherence_min = \
             {threshold} is [{:.4}, {:.4}] rad/s, narrower than an octave, too narrow to \
             determine a transfer function; give w_min and w_max to fit anyway, lower \
             coherence_min, or use a record with broader excitation",
            w[a], w[b]
        )));
    }
    Ok((a, b))
}

/// Phase range (deg) a stable model with positive gain, `den` poles, `num` zeros and a delay
/// at most `delay_max` can have at `w` (before the mod-360 ambiguity): `[lo, hi]`.
pub fn phase_range(w: f64, num: usize, den: usize, delay_max: f64) -> (f64, f64) {
    let lo = -90.0 * den as f64 - (w * delay_max).to_degrees();
    let hi = 90.0 * num as f64;
    (lo, hi)
}

/// Whether the measured phase `phase_deg` (any branch) lies within `margin` degrees of the
/// range a model can reach at `w`.
pub fn phase_admissible(
    phase_deg: f64,
    w: f64,
    num: usize,
    den: usize,
    delay_max: f64,
    margin: f64,
) -> bool {
    let (lo, hi) = phase_range(w, num, den, delay_max);
    let (lo, hi) = (lo - margin, hi + margin);
    if hi - lo >= 360.0 || !phase_deg.is_finite() {
        return true;
    }
    // The branch of the phase just above lo.
    let k = ((lo - phase_deg) / 360.0).ceil();
    let p = phase_deg + 360.0 * k;
    p <= hi
}

/// What the feedback check found at the low end of the band.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FeedbackCheck {
    /// Inadmissible phase from the band's low end up to this frequency (rad/s), and how many
    /// points of that stretch were inadmissible.
    pub phase_stretch: Option<(f64, usize)>,
    /// The first admissible frequency above the stretch (rad/s), where the band may start.
    pub raise_to: Option<f64>,
    /// Measured and fitted magnitude slopes (dB/decade) over the lowest octave of the band,
    /// when the measured one rises with a negative real part and the model's falls well below
    /// it (see [`edge_slopes`]).
    pub rising_low: Option<(f64, f64)>,
    /// The same over the highest octave.
    pub rising_high: Option<(f64, f64)>,
    /// Mean coherence just below the band while the input has power there.
    pub low_coherence_below: Option<f64>,
}

impl FeedbackCheck {
    /// True when the response shows the feedback signature.
    pub fn suspected(&self) -> bool {
        self.phase_stretch.is_some() || self.rising_low.is_some() || self.rising_high.is_some()
    }
}

/// One analysis frequency: measured response and what it rests on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Frequency (rad/s).
    pub w: f64,
    /// Measured response.
    pub h: Complex64,
    /// Selection coherence (0 where invalid).
    pub coherence: f64,
    /// Random error of the composite (relative; about the phase error in radians).
    pub random_error: f64,
    /// Input autospectrum.
    pub input_power: f64,
}

/// Looks for the feedback signature on the points `pts` (the analysis grid) of the band
/// `[a, b]` (inclusive indices), for a model with orders `num`/`den` and delay bound
/// `delay_max`.
pub fn feedback_check(
    pts: &[Point],
    (a, b): (usize, usize),
    threshold: f64,
    num: usize,
    den: usize,
    delay_max: f64,
) -> FeedbackCheck {
    let mut out = FeedbackCheck::default();
    if b <= a || b >= pts.len() {
        return out;
    }
    let coherent = |p: &Point| p.coherence >= threshold && p.h.norm().is_finite();
    let inadmissible = |p: &Point| {
        let margin = (2.0 * p.random_error.to_degrees()).clamp(5.0, 30.0);
        !phase_admissible(p.h.arg().to_degrees(), p.w, num, den, delay_max, margin)
    };
    // The stretch of inadmissible phase at the low end: it starts within the band's first
    // two coherent points and may hold single admissible points (noise); it ends before two
    // admissible points in a row.
    let band: Vec<(usize, &Point)> = (a..=b)
        .map(|k| (k, &pts[k]))
        .filter(|(_, p)| coherent(p))
        .collect();
    let flags: Vec<bool> = band.iter().map(|(_, p)| inadmissible(p)).collect();
    if flags.iter().take(2).any(|f| *f) {
        let mut last_bad = None;
        let mut good_run = 0;
        let mut bad = 0;
        for (i, f) in flags.iter().enumerate() {
            if *f {
                last_bad = Some(i);
                good_run = 0;
                bad += 1;
            } else {
                good_run += 1;
                if good_run >= 2 && last_bad.is_some() {
                    break;
                }
            }
        }
        if let Some(i) = last_bad
            && bad >= 2
        {
            out.phase_stretch = Some((band[i].1.w, bad));
            out.raise_to = band.get(i + 1).map(|(_, p)| p.w);
        }
    }
    // Coherence below the band while the input carries power there.
    if a > 0 {
        let in_band_power =
            band.iter().map(|(_, p)| p.input_power).sum::<f64>() / band.len().max(1) as f64;
        let below: Vec<&Point> = pts[..a].iter().filter(|p| p.w >= pts[a].w / 2.0).collect();
        if !below.is_empty() {
            let mean_c = below.iter().map(|p| p.coherence).sum::<f64>() / below.len() as f64;
            let mean_p = below.iter().map(|p| p.input_power).sum::<f64>() / below.len() as f64;
            if mean_c < threshold && mean_p >= in_band_power && mean_p.is_finite() {
                out.low_coherence_below = Some(mean_c);
            }
        }
    }
    out
}

/// Least-squares slope (dB/decade) of `db` against `log10 w`.
fn slope(w: &[f64], db: &[f64]) -> f64 {
    let n = w.len() as f64;
    let xs: Vec<f64> = w.iter().map(|w| w.log10()).collect();
    let mx = xs.iter().sum::<f64>() / n;
    let my = db.iter().sum::<f64>() / n;
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let sxy: f64 = xs.iter().zip(db).map(|(x, y)| (x - mx) * (y - my)).sum();
    sxy / sxx
}

/// After the fit: the magnitude at the ends of the band. Over the lowest and the highest
/// octave of `[lo, hi]`, on the coherent points of `pts` with the fitted response `model(w)`:
/// flagged when the measured magnitude does not fall (slope above
/// `-`[`RISING_DB_PER_DECADE`]) with a negative real part on most points (phase lag beyond
/// 90 deg) and the fitted model's slope is at least [`SLOPE_EXCESS`] lower. At the low end that is the `-s / K_i` of an integral
/// controller where the disturbance dominates; at the high end the `-1 / (K_p + K_d s)` of
/// the controller where sensor noise drives the input. Returns `(low, high)`, each
/// `(measured, model)` slopes.
#[allow(clippy::type_complexity)]
pub fn edge_slopes(
    pts: &[Point],
    (lo, hi): (f64, f64),
    threshold: f64,
    model: &dyn Fn(f64) -> Complex64,
) -> (Option<(f64, f64)>, Option<(f64, f64)>) {
    let check = |a: f64, b: f64| -> Option<(f64, f64)> {
        let sel: Vec<&Point> = pts
            .iter()
            .filter(|p| p.w >= a && p.w <= b && p.coherence >= threshold)
            .filter(|p| p.h.norm() > 0.0 && p.h.norm().is_finite())
            .collect();
        if sel.len() < 4 {
            return None;
        }
        let w: Vec<f64> = sel.iter().map(|p| p.w).collect();
        let meas: Vec<f64> = sel.iter().map(|p| 20.0 * p.h.norm().log10()).collect();
        let fit: Vec<f64> = w.iter().map(|w| 20.0 * model(*w).norm().log10()).collect();
        if fit.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let (sm, sf) = (slope(&w, &meas), slope(&w, &fit));
        let negative_real = sel.iter().filter(|p| p.h.re < 0.0).count() * 2 > sel.len();
        (sm.is_finite() && sm > -RISING_DB_PER_DECADE && sm - sf >= SLOPE_EXCESS && negative_real)
            .then_some((sm, sf))
    };
    if hi / lo < 2.0 {
        return (None, None);
    }
    (check(lo, 2.0 * lo), check(hi / 2.0, hi))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_widest_run_bridges_single_dips_but_not_double_ones() {
        let w: Vec<f64> = (0..12).map(|k| 2f64.powi(k)).collect();
        let pass = [
            true, true, false, true, true, false, false, true, true, true, true, true,
        ];
        // 0..=4 (one dip bridged) spans 2^4, 7..=11 spans 2^4: the first found wins a tie.
        assert_eq!(widest_run(&w, &pass), Some((0, 4)));
        let pass = [
            false, true, true, false, false, true, true, true, false, true, true, true,
        ];
        assert_eq!(widest_run(&w, &pass), Some((5, 11)));
        assert_eq!(widest_run(&w, &[false; 12]), None);
    }

    #[test]
    fn a_band_narrower_than_an_octave_is_refused_with_the_range_found() {
        let w = analysis_grid(1.0, 100.0);
        let coh: Vec<f64> = w
            .iter()
            .map(|w| if (10.0..15.0).contains(w) { 0.9 } else { 0.2 })
            .collect();
        let err = coherent_band(&w, &coh, 0.6).unwrap_err().to_string();
        assert!(err.contains("narrower than an octave"), "{err}");
        let none = coherent_band(&w, &vec![0.1; w.len()], 0.6)
            .unwrap_err()
            .to_string();
        assert!(
            none.contains("reaches coherence_min = 0.6 nowhere"),
            "{none}"
        );
    }

    #[test]
    fn the_phase_of_a_negative_gain_is_outside_what_a_first_order_model_reaches() {
        // K/(s + a) e^{-0.02 s} at 5 rad/s: phase about -84 - 6 deg.
        assert!(phase_admissible(-90.0, 5.0, 0, 1, 0.1, 10.0));
        // -1/Kp: +-180 deg.
        assert!(!phase_admissible(180.0, 5.0, 0, 1, 0.1, 10.0));
        assert!(!phase_admissible(-175.0, 5.0, 0, 1, 0.1, 10.0));
        // A second-order model reaches -180 deg; a delay of 0.1 s at 40 rad/s adds 229 deg.
        assert!(phase_admissible(180.0, 5.0, 0, 2, 0.1, 10.0));
        assert!(phase_admissible(170.0, 40.0, 0, 1, 0.1, 10.0));
    }

    #[test]
    fn the_longest_window_keeps_eight_averages() {
        let len = longest_window(std::slice::from_ref(&(0..1066)), 0.5).unwrap();
        assert!(averages(std::slice::from_ref(&(0..1066)), len, 0.5) >= MIN_AVERAGES);
        assert!(averages(std::slice::from_ref(&(0..1066)), len + 8, 0.5) < MIN_AVERAGES);
        assert!(longest_window(std::slice::from_ref(&(0..30)), 0.5).is_none());
    }
}
