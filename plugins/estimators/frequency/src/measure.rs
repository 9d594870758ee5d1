//! Measured frequency responses on a set of frequencies: the composite spectra of the record
//! turned into one response per input with the coherences that select and weight it, either
//! directly (`H = Gxx^-1 Gxy`, [`crate::miso`]) or from the closed loop's reference
//! (`G = S_ry / S_ru`, [`crate::reference`]).

use std::ops::Range;

use realfft::num_complex::Complex64;
use sysid_core::Result;

use crate::composite::{self, Composite};
use crate::miso::{self, INPUT_COHERENCE_WARN};
use crate::reference;

/// How the response is estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// From inputs and output: `H = Gxx^-1 Gxy`.
    Direct,
    /// From the reference: `G = S_ry / S_ru` (one input).
    Reference,
}

impl Method {
    /// `input_output` or `reference_ratio` (the report's `response_method`).
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Direct => "input_output",
            Method::Reference => "reference_ratio",
        }
    }
}

/// The measured response at one frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// Response of the output to each input.
    pub h: Vec<Complex64>,
    /// Coherence that selects band and fit points, per input (partial coherence; with a
    /// reference `min(gamma_ru^2, gamma_ry^2)`).
    pub select: Vec<f64>,
    /// Coherence that weights the fit, per input (partial coherence; with a reference
    /// `gamma_eff^2`).
    pub weight: Vec<f64>,
    /// Ordinary coherence of each input with the output.
    pub ordinary: Vec<f64>,
    /// Multiple coherence of the output with all inputs.
    pub multiple: f64,
    /// Coherence of each input with the other inputs.
    pub input_coherence: Vec<f64>,
    /// `(gamma_ru^2, gamma_ry^2)` with a reference.
    pub reference: Option<(f64, f64)>,
    /// Autospectrum of the first input.
    pub input_power: f64,
    /// False where no response could be computed.
    pub valid: bool,
}

/// Composite spectra and the responses on `w`.
pub struct Measurement {
    /// The composite (window weights, random errors).
    pub composite: Composite,
    /// One response per frequency of `w`.
    pub points: Vec<Measured>,
}

/// Measures the responses on `w`. `signals`: inputs then the output, then the reference for
/// [`Method::Reference`] (one input).
pub fn measure(
    signals: &[&[f64]],
    method: Method,
    ts: f64,
    windows_s: &[f64],
    overlap: f64,
    w: &[f64],
    ranges: &[Range<usize>],
) -> Result<Measurement> {
    let comp = match method {
        Method::Direct => composite::composite_in(signals, ts, windows_s, overlap, w, ranges)?,
        Method::Reference => composite::composite_weighted(
            signals,
            ts,
            windows_s,
            overlap,
            w,
            ranges,
            &reference::weighting_coherence,
        )?,
    };
    let points = (0..w.len())
        .map(|k| {
            let block = comp.matrix.block(k);
            match method {
                Method::Direct => direct(block, signals.len() - 1),
                Method::Reference => with_reference(block),
            }
        })
        .collect();
    Ok(Measurement {
        composite: comp,
        points,
    })
}

fn direct(block: &[Complex64], n_in: usize) -> Measured {
    let c = miso::condition(block, n_in);
    let finite = c.h.iter().all(|h| h.re.is_finite() && h.im.is_finite());
    let valid = c.valid && finite;
    let clean = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .map(|x| if x.is_finite() && valid { *x } else { 0.0 })
            .collect()
    };
    Measured {
        select: clean(&c.partial),
        weight: clean(&c.partial),
        ordinary: c
            .ordinary
            .iter()
            .map(|x| if x.is_finite() { *x } else { 0.0 })
            .collect(),
        multiple: if c.multiple.is_finite() {
            c.multiple
        } else {
            0.0
        },
        input_coherence: clean(&c.input_coherence),
        h: if valid {
            c.h
        } else {
            vec![Complex64::new(0.0, 0.0); n_in]
        },
        reference: None,
        input_power: finite_or_zero(block[0].re),
        valid,
    }
}

fn with_reference(block: &[Complex64]) -> Measured {
    let r = reference::respond(block);
    Measured {
        h: vec![r.g],
        select: vec![r.select()],
        weight: vec![r.coherence_eff],
        ordinary: vec![r.coherence_uy],
        multiple: r.coherence_uy,
        input_coherence: vec![0.0],
        reference: Some((r.coherence_ru, r.coherence_ry)),
        input_power: finite_or_zero(block[0].re),
        valid: r.valid,
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

/// Warnings about correlated or dependent inputs on the reporting grid (MISO only).
pub fn conditioning_warnings(points: &[Measured], grid: &[f64], warnings: &mut Vec<String>) {
    let n_in = points.first().map_or(0, |m| m.h.len());
    if n_in < 2 {
        return;
    }
    let mut high = 0;
    let mut worst = (0.0, 0.0);
    for (c, w) in points.iter().zip(grid) {
        let m = c.input_coherence.iter().copied().fold(0.0, f64::max);
        if m >= INPUT_COHERENCE_WARN {
            high += 1;
        }
        if m > worst.0 {
            worst = (m, *w);
        }
    }
    let singular = points.iter().filter(|c| !c.valid).count();
    if high > 0 {
        warnings.push(format!(
            "the inputs are strongly correlated at {high} of {} frequencies (input coherence \
             >= {INPUT_COHERENCE_WARN}, up to {:.3} at {:.3} rad/s): the conditioned responses \
             there rest on a small independent part of the inputs and cannot be fully \
             trusted; excite the axes separately",
            grid.len(),
            worst.0,
            worst.1
        ));
    }
    if singular > 0 {
        warnings.push(format!(
            "at {singular} frequencies the inputs are linearly dependent (or carry no power): \
             their effects cannot be separated there"
        ));
    }
}

/// The first input's measured points for the band and feedback checks.
pub(crate) fn band_points(
    w: &[f64],
    m: &[Measured],
    random_error: &[f64],
) -> Vec<crate::band::Point> {
    w.iter()
        .zip(m)
        .zip(random_error)
        .map(|((w, c), e)| crate::band::Point {
            w: *w,
            h: c.h[0],
            coherence: if c.valid { c.select[0] } else { 0.0 },
            random_error: *e,
            input_power: c.input_power,
        })
        .collect()
}
