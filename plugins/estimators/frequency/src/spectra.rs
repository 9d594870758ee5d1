//! Auto and cross spectral densities by Welch's method: Hann windows with overlap, averaged
//! over segments (METHODS.md 6).
//!
//! Two evaluations of the same estimate:
//!
//! - [`welch`]: at the FFT bins `f_k = k fs / L`, with scipy's conventions
//!   (`scipy.signal.welch` / `csd` / `coherence`: one-sided density scaling
//!   `2 / (fs sum w^2)`, Hann "periodic" window, per-segment detrending, `noverlap = L/2` by
//!   default), so the numbers can be checked against scipy to rounding.
//! - [`spectral_matrix`]: the same averaged densities for any number of signals at
//!   *arbitrary* frequencies (a log-spaced grid), exactly, not interpolated between bins.
//!
//! How the arbitrary-frequency evaluation stays fast: for one segment with windowed signals
//! `a = w x`, `b = w y` (length L), `conj(A(theta)) B(theta) = sum_tau c(tau) e^{-j theta tau}`
//! with the cross-correlation `c(tau) = sum_n a(n) b(n + tau)`, `|tau| < L`. Summing over
//! segments commutes with that, so each window length needs one FFT of size `P >= 2L - 1` per
//! segment and signal (the correlations accumulate in the FFT domain, where the circular
//! correlation equals the linear one because `P >= 2L - 1`), one inverse FFT per signal pair,
//! and then a direct DTFT of the `2L - 1` correlation lags at each requested frequency. The
//! cost is `O(N log L)` for the record plus `O(M L)` per pair for `M` frequencies, instead of
//! `O(N M)` for a per-segment direct DFT. A chirp-z transform would only give linearly spaced
//! frequencies; this gives any set.

use std::f64::consts::PI;
use std::ops::Range;

use realfft::RealFftPlanner;
use realfft::num_complex::Complex64;
use sysid_core::{Error, Result};

/// Trend removed from each segment before windowing (scipy's `detrend` argument).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SegmentDetrend {
    /// Keep the samples as they are (scipy `detrend=False`).
    None,
    /// Subtract the segment mean (scipy's default `detrend='constant'`).
    #[default]
    Constant,
    /// Subtract the segment's least-squares straight line (scipy `detrend='linear'`).
    Linear,
}

/// Segmenting of a record: window length, overlap and detrending, all in samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segmenting {
    /// Window (segment) length `L` in samples.
    pub window_len: usize,
    /// Samples shared by consecutive segments (`< window_len`).
    pub overlap: usize,
    /// Per-segment detrending.
    pub detrend: SegmentDetrend,
}

impl Segmenting {
    /// scipy's defaults for a window length: `noverlap = L / 2`, constant detrending.
    pub fn scipy_default(window_len: usize) -> Self {
        Segmenting {
            window_len,
            overlap: window_len / 2,
            detrend: SegmentDetrend::Constant,
        }
    }

    /// Number of whole segments in a record of `n` samples (trailing samples are dropped, as
    /// scipy does). Errors when the window does not fit.
    pub fn segments(&self, n: usize) -> Result<usize> {
        let l = self.window_len;
        if l < 2 {
            return Err(Error::param(
                "window_lengths",
                format!("a window of {l} samples is too short; use at least 2 samples"),
            ));
        }
        if self.overlap >= l {
            return Err(Error::param(
                "overlap",
                format!(
                    "an overlap of {} samples is not shorter than the {l}-sample window",
                    self.overlap
                ),
            ));
        }
        if l > n {
            return Err(Error::data(format!(
                "the window of {l} samples is longer than the record of {n} samples; \
                 choose a shorter window or a longer record"
            )));
        }
        Ok((n - l) / (l - self.overlap) + 1)
    }

    /// First samples of the windows that lie wholly inside one of `ranges` (the segments of
    /// a record split at gaps; `[0..n]` for one record): no window spans two segments, and a
    /// segment shorter than the window gives none. Errors when the window fits in none.
    pub fn window_starts(&self, ranges: &[Range<usize>]) -> Result<Vec<usize>> {
        let hop = self.window_len.saturating_sub(self.overlap).max(1);
        if let [r] = ranges {
            let n_seg = self.segments(r.len())?;
            return Ok((0..n_seg).map(|s| r.start + s * hop).collect());
        }
        let longest = ranges.iter().map(|r| r.len()).max().unwrap_or(0);
        if self.window_len > longest {
            // The same checks of the window and overlap first, then the segment-aware refusal.
            self.segments(self.window_len)?;
            return Err(Error::data(format!(
                "the window of {} samples is longer than every segment of the record (the \
                 longest has {longest} samples); choose a shorter window or longer segments",
                self.window_len
            )));
        }
        let mut starts = Vec::new();
        for r in ranges.iter().filter(|r| r.len() >= self.window_len) {
            let n_seg = self.segments(r.len())?;
            starts.extend((0..n_seg).map(|s| r.start + s * hop));
        }
        Ok(starts)
    }
}

/// scipy's `get_window('hann', L)` (periodic, for spectral analysis):
/// `w(n) = 0.5 - 0.5 cos(2 pi n / L)`.
pub fn hann_periodic(len: usize) -> Vec<f64> {
    let l = len as f64;
    (0..len)
        .map(|n| 0.5 - 0.5 * (2.0 * PI * n as f64 / l).cos())
        .collect()
}

fn detrend_into(src: &[f64], mode: SegmentDetrend, dst: &mut [f64]) {
    dst[..src.len()].copy_from_slice(src);
    let n = src.len();
    match mode {
        SegmentDetrend::None => {}
        SegmentDetrend::Constant => {
            let m = src.iter().sum::<f64>() / n as f64;
            dst[..n].iter_mut().for_each(|v| *v -= m);
        }
        SegmentDetrend::Linear => {
            let nf = n as f64;
            let tm = (nf - 1.0) / 2.0;
            let xm = src.iter().sum::<f64>() / nf;
            let (mut sxy, mut sxx) = (0.0, 0.0);
            for (i, v) in src.iter().enumerate() {
                let d = i as f64 - tm;
                sxy += d * (v - xm);
                sxx += d * d;
            }
            let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
            for (i, v) in dst[..n].iter_mut().enumerate() {
                *v -= xm + slope * (i as f64 - tm);
            }
        }
    }
}

/// Auto and cross spectra of one input and one output at the FFT bins (scipy conventions).
#[derive(Debug, Clone, PartialEq)]
pub struct WelchSpectra {
    /// Bin frequencies (Hz), `k fs / L`, `k = 0..=L/2`.
    pub f_hz: Vec<f64>,
    /// Input auto-spectral density (one-sided, per Hz).
    pub gxx: Vec<f64>,
    /// Output auto-spectral density.
    pub gyy: Vec<f64>,
    /// Cross-spectral density `E[conj(X) Y]` (scipy's `csd(x, y)`).
    pub gxy: Vec<Complex64>,
    /// Coherence `|Gxy|^2 / (Gxx Gyy)` (0 where a density is zero).
    pub coherence: Vec<f64>,
    /// Number of averaged segments.
    pub segments: usize,
}

/// Welch auto/cross spectra and coherence of `x` (input) and `y` (output) at the FFT bins,
/// numerically what `scipy.signal.welch`, `csd` and `coherence` give with `window='hann'`,
/// the same `nperseg`, `noverlap` and `detrend`, `fs = 1/ts`.
pub fn welch(x: &[f64], y: &[f64], ts: f64, seg: &Segmenting) -> Result<WelchSpectra> {
    if x.len() != y.len() {
        return Err(Error::Internal(format!(
            "welch: input has {} samples, output {}",
            x.len(),
            y.len()
        )));
    }
    let n_seg = seg.segments(x.len())?;
    let l = seg.window_len;
    let hop = l - seg.overlap;
    let win = hann_periodic(l);
    let s2: f64 = win.iter().map(|w| w * w).sum();
    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(l);
    let nb = l / 2 + 1;
    let mut buf = vec![0.0; l];
    let mut xs = vec![Complex64::new(0.0, 0.0); nb];
    let mut ys = xs.clone();
    let mut scratch = fft.make_scratch_vec();
    let mut gxx = vec![0.0; nb];
    let mut gyy = vec![0.0; nb];
    let mut gxy = vec![Complex64::new(0.0, 0.0); nb];
    for s in 0..n_seg {
        let r = s * hop..s * hop + l;
        for (sig, out) in [(&x[r.clone()], &mut xs), (&y[r], &mut ys)] {
            detrend_into(sig, seg.detrend, &mut buf);
            buf.iter_mut().zip(&win).for_each(|(v, w)| *v *= w);
            fft.process_with_scratch(&mut buf, out, &mut scratch)
                .map_err(|e| Error::Internal(format!("fft: {e}")))?;
        }
        for k in 0..nb {
            gxx[k] += xs[k].norm_sqr();
            gyy[k] += ys[k].norm_sqr();
            gxy[k] += xs[k].conj() * ys[k];
        }
    }
    let fs = 1.0 / ts;
    let scale = 1.0 / (fs * s2 * n_seg as f64);
    let f_hz: Vec<f64> = (0..nb).map(|k| k as f64 * fs / l as f64).collect();
    for k in 0..nb {
        let nyquist = l.is_multiple_of(2) && k == nb - 1;
        let one_sided = if k == 0 || nyquist { 1.0 } else { 2.0 };
        gxx[k] *= scale * one_sided;
        gyy[k] *= scale * one_sided;
        gxy[k] *= scale * one_sided;
    }
    let coherence = (0..nb)
        .map(|k| coherence_of(gxx[k], gyy[k], gxy[k]))
        .collect();
    Ok(WelchSpectra {
        f_hz,
        gxx,
        gyy,
        gxy,
        coherence,
        segments: n_seg,
    })
}

/// `|gxy|^2 / (gxx gyy)`, clamped to [0, 1], and 0 when either density is zero.
pub fn coherence_of(gxx: f64, gyy: f64, gxy: Complex64) -> f64 {
    let d = gxx * gyy;
    let c = gxy.norm_sqr() / d;
    if d > 0.0 && d.is_finite() && c.is_finite() {
        c.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The averaged spectral matrix of `p` signals at a set of frequencies, one window length.
#[derive(Debug, Clone, PartialEq)]
pub struct SpectralMatrix {
    /// Frequencies (rad/s).
    pub w: Vec<f64>,
    /// Number of signals.
    pub p: usize,
    /// `g[k * p * p + i * p + j] = G_ij(w_k) = scale E[conj(X_i) X_j]`, one-sided density per
    /// Hz (scipy's scaling), Hermitian in `i, j`.
    pub g: Vec<Complex64>,
    /// Number of averaged segments.
    pub segments: usize,
    /// Window length (samples).
    pub window_len: usize,
}

impl SpectralMatrix {
    /// `G_ij` at frequency index `k`.
    pub fn at(&self, k: usize, i: usize, j: usize) -> Complex64 {
        self.g[k * self.p * self.p + i * self.p + j]
    }

    /// The `p x p` block at frequency index `k`, row-major.
    pub fn block(&self, k: usize) -> &[Complex64] {
        let pp = self.p * self.p;
        &self.g[k * pp..(k + 1) * pp]
    }
}

/// Smallest even `n >= min` whose only prime factors are 2, 3 and 5 (fast FFT sizes).
fn fft_size(min: usize) -> usize {
    let mut n = min.max(2);
    loop {
        if n.is_multiple_of(2) {
            let mut m = n;
            for f in [2, 3, 5] {
                while m.is_multiple_of(f) {
                    m /= f;
                }
            }
            if m == 1 {
                return n;
            }
        }
        n += 1;
    }
}

/// Welch spectral matrix of `signals` (all the same length, sample time `ts`) at the
/// frequencies `w` (rad/s, each in `[0, pi/ts]`), evaluated exactly at those frequencies
/// (see the module docs for how).
///
/// At a bin frequency `w = 2 pi k / (L ts)` this equals [`welch`] to rounding.
pub fn spectral_matrix(
    signals: &[&[f64]],
    ts: f64,
    seg: &Segmenting,
    w: &[f64],
) -> Result<SpectralMatrix> {
    let n = signals.first().map_or(0, |s| s.len());
    spectral_matrix_in(signals, ts, seg, w, std::slice::from_ref(&(0..n)))
}

/// [`spectral_matrix`] averaged over the windows that lie wholly inside one of `ranges` (the
/// segments of a record split at gaps, see [`Segmenting::window_starts`]).
pub fn spectral_matrix_in(
    signals: &[&[f64]],
    ts: f64,
    seg: &Segmenting,
    w: &[f64],
    ranges: &[Range<usize>],
) -> Result<SpectralMatrix> {
    let p = signals.len();
    let Some(n) = signals.first().map(|s| s.len()) else {
        return Err(Error::Internal("spectral_matrix: no signals".into()));
    };
    if ranges.iter().any(|r| r.start > r.end || r.end > n) {
        return Err(Error::Internal(
            "spectral_matrix: a segment lies outside the signals".into(),
        ));
    }
    if signals.iter().any(|s| s.len() != n) {
        return Err(Error::Internal(
            "spectral_matrix: signals of different lengths".into(),
        ));
    }
    let nyq = PI / ts;
    if let Some(bad) = w
        .iter()
        .find(|v| !(v.is_finite() && **v >= 0.0 && **v <= nyq * (1.0 + 1e-12)))
    {
        return Err(Error::param(
            "w_max",
            format!(
                "frequency {bad} rad/s is outside 0..{nyq:.4} rad/s (the Nyquist frequency of \
                 Ts = {ts} s); lower w_max"
            ),
        ));
    }
    let starts = seg.window_starts(ranges)?;
    let n_seg = starts.len();
    let l = seg.window_len;
    let win = hann_periodic(l);
    let s2: f64 = win.iter().map(|v| v * v).sum();
    let nfft = fft_size(2 * l - 1);
    let mut planner = RealFftPlanner::<f64>::new();
    let fwd = planner.plan_fft_forward(nfft);
    let inv = planner.plan_fft_inverse(nfft);
    let nb = nfft / 2 + 1;
    let zero = Complex64::new(0.0, 0.0);
    let mut buf = vec![0.0; nfft];
    let mut scratch = vec![zero; fwd.get_scratch_len().max(inv.get_scratch_len())];
    let mut spec: Vec<Vec<Complex64>> = vec![vec![zero; nb]; p];
    let pairs: Vec<(usize, usize)> = (0..p).flat_map(|i| (i..p).map(move |j| (i, j))).collect();
    let mut acc: Vec<Vec<Complex64>> = vec![vec![zero; nb]; pairs.len()];
    for &start in &starts {
        let r = start..start + l;
        for (sig, out) in signals.iter().zip(spec.iter_mut()) {
            detrend_into(&sig[r.clone()], seg.detrend, &mut buf);
            buf[..l].iter_mut().zip(&win).for_each(|(v, wv)| *v *= wv);
            buf[l..].iter_mut().for_each(|v| *v = 0.0);
            fwd.process_with_scratch(&mut buf, out, &mut scratch)
                .map_err(|e| Error::Internal(format!("fft: {e}")))?;
        }
        for (a, &(i, j)) in acc.iter_mut().zip(&pairs) {
            let (xi, xj) = (&spec[i], &spec[j]);
            for ((av, u), v) in a.iter_mut().zip(xi).zip(xj) {
                *av += u.conj() * v;
            }
        }
    }
    // Correlation lags of each pair: even part e(tau) = c(tau) + c(-tau), odd part
    // o(tau) = c(tau) - c(-tau), tau = 0..L-1 (e(0) = c(0), o(0) = 0), so that
    // G(theta) = sum_tau e(tau) cos(theta tau) - j o(tau) sin(theta tau).
    let mut even = Vec::with_capacity(pairs.len());
    let mut odd = Vec::with_capacity(pairs.len());
    let mut lag = vec![0.0; nfft];
    for (a, &(i, j)) in acc.iter_mut().zip(&pairs) {
        // The imaginary parts of the DC and Nyquist bins of a real signal's spectrum product
        // are rounding noise; realfft refuses them.
        a[0].im = 0.0;
        a[nb - 1].im = 0.0;
        inv.process_with_scratch(a, &mut lag, &mut scratch)
            .map_err(|e| Error::Internal(format!("inverse fft: {e}")))?;
        let norm = 1.0 / nfft as f64;
        let c = |tau: isize| -> f64 {
            let idx = if tau >= 0 {
                tau as usize
            } else {
                (nfft as isize + tau) as usize
            };
            lag[idx] * norm
        };
        let e: Vec<f64> = (0..l as isize)
            .map(|t| if t == 0 { c(0) } else { c(t) + c(-t) })
            .collect();
        even.push(e);
        odd.push(if i == j {
            Vec::new()
        } else {
            (0..l as isize)
                .map(|t| if t == 0 { 0.0 } else { c(t) - c(-t) })
                .collect::<Vec<f64>>()
        });
    }
    let fs = 1.0 / ts;
    let scale = 1.0 / (fs * s2 * n_seg as f64);
    let mut g = vec![zero; w.len() * p * p];
    let thetas: Vec<f64> = w.iter().map(|wk| wk * ts).collect();
    let all = dtft_even_odd(&even, &odd, &thetas);
    for (k, (theta, sums)) in thetas.iter().zip(&all).enumerate() {
        let theta = *theta;
        let interior = theta > 1e-12 && theta < PI * (1.0 - 1e-12);
        let f = scale * if interior { 2.0 } else { 1.0 };
        let blk = &mut g[k * p * p..(k + 1) * p * p];
        for (sum, &(i, j)) in sums.iter().zip(&pairs) {
            let v = sum * f;
            blk[i * p + j] = v;
            blk[j * p + i] = v.conj();
        }
        for i in 0..p {
            blk[i * p + i].im = 0.0;
        }
    }
    Ok(SpectralMatrix {
        w: w.to_vec(),
        p,
        g,
        segments: n_seg,
        window_len: l,
    })
}

/// Frequencies evaluated together in [`dtft_even_odd`]: independent phasor recurrences keep
/// the floating-point units busy instead of waiting on one chain.
const DTFT_BLOCK: usize = 4;

/// `out[f][q] = sum_tau even[q][tau] cos(theta_f tau) - j odd[q][tau] sin(theta_f tau)` for
/// every frequency `theta_f` of `thetas` and every pair `q`.
///
/// The phasors `e^{j theta tau}` advance by multiplication and are re-anchored on the exact
/// value every 256 lags, so rounding never accumulates over more than 256 steps.
// The lag index runs over several pairs' arrays at once: an index loop is the clear form.
#[allow(clippy::needless_range_loop)]
fn dtft_even_odd(even: &[Vec<f64>], odd: &[Vec<f64>], thetas: &[f64]) -> Vec<Vec<Complex64>> {
    const ANCHOR: usize = 256;
    let l = even.first().map_or(0, Vec::len);
    let nq = even.len();
    let mut out = Vec::with_capacity(thetas.len());
    for chunk in thetas.chunks(DTFT_BLOCK) {
        let mut th = [0.0; DTFT_BLOCK];
        th[..chunk.len()].copy_from_slice(chunk);
        let mut ds = [0.0; DTFT_BLOCK];
        let mut dc = [0.0; DTFT_BLOCK];
        for b in 0..DTFT_BLOCK {
            (ds[b], dc[b]) = th[b].sin_cos();
        }
        let mut re = vec![[0.0; DTFT_BLOCK]; nq];
        let mut im = vec![[0.0; DTFT_BLOCK]; nq];
        let mut start = 0;
        while start < l {
            let end = (start + ANCHOR).min(l);
            let mut sn = [0.0; DTFT_BLOCK];
            let mut cs = [0.0; DTFT_BLOCK];
            for b in 0..DTFT_BLOCK {
                (sn[b], cs[b]) = (th[b] * start as f64).sin_cos();
            }
            for t in start..end {
                for q in 0..nq {
                    let ev = even[q][t];
                    for b in 0..DTFT_BLOCK {
                        re[q][b] += ev * cs[b];
                    }
                    if let Some(ov) = odd[q].get(t) {
                        for b in 0..DTFT_BLOCK {
                            im[q][b] -= ov * sn[b];
                        }
                    }
                }
                for b in 0..DTFT_BLOCK {
                    let c2 = cs[b] * dc[b] - sn[b] * ds[b];
                    sn[b] = sn[b] * dc[b] + cs[b] * ds[b];
                    cs[b] = c2;
                }
            }
            start = end;
        }
        for b in 0..chunk.len() {
            out.push(
                (0..nq)
                    .map(|q| Complex64::new(re[q][b], im[q][b]))
                    .collect(),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn data(n: usize) -> (Vec<f64>, Vec<f64>) {
        let mut rng = sysid_core::signal::Rng::new(11);
        let u = rng.white(n, 1.0);
        let e = rng.white(n, 0.2);
        let mut y = vec![0.0; n];
        for k in 2..n {
            y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.3 * u[k - 1] + e[k] + 0.7;
        }
        (u, y)
    }

    #[test]
    fn arbitrary_frequency_spectra_equal_welch_at_the_fft_bins() {
        let (u, y) = data(3000);
        let ts = 0.02;
        for det in [
            SegmentDetrend::None,
            SegmentDetrend::Constant,
            SegmentDetrend::Linear,
        ] {
            let seg = Segmenting {
                window_len: 200,
                overlap: 100,
                detrend: det,
            };
            let wl = welch(&u, &y, ts, &seg).unwrap();
            let ks = [0usize, 1, 7, 50, 99, 100];
            let w: Vec<f64> = ks.iter().map(|k| 2.0 * PI * wl.f_hz[*k]).collect();
            let m = spectral_matrix(&[&u, &y], ts, &seg, &w).unwrap();
            for (q, k) in ks.iter().enumerate() {
                let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
                assert!(rel(m.at(q, 0, 0).re, wl.gxx[*k]) < 1e-9, "{det:?} k={k}");
                assert!(rel(m.at(q, 1, 1).re, wl.gyy[*k]) < 1e-9, "{det:?} k={k}");
                let d = (m.at(q, 0, 1) - wl.gxy[*k]).norm() / wl.gxy[*k].norm();
                assert!(
                    d < 1e-9,
                    "{det:?} k={k}: {} vs {}",
                    m.at(q, 0, 1),
                    wl.gxy[*k]
                );
            }
        }
    }

    #[test]
    fn a_window_longer_than_the_record_is_refused() {
        let (u, y) = data(100);
        let err = welch(&u, &y, 0.1, &Segmenting::scipy_default(256))
            .unwrap_err()
            .to_string();
        assert!(err.contains("longer than the record"), "{err}");
    }

    #[test]
    fn frequencies_above_nyquist_are_refused() {
        let (u, y) = data(1000);
        let err = spectral_matrix(&[&u, &y], 0.1, &Segmenting::scipy_default(100), &[40.0])
            .unwrap_err()
            .to_string();
        assert!(err.contains("Nyquist"), "{err}");
    }

    #[test]
    fn fft_sizes_have_small_prime_factors() {
        assert_eq!(fft_size(399), 400);
        assert_eq!(fft_size(401), 432);
        assert_eq!(fft_size(3), 4);
    }
}
