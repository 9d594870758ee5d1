//! The `freq` estimator: composite spectra, MISO conditioning and the NAVFIT transfer-function
//! fit, with typed parameters (unchecked [`FreqParams`] -> [`FreqParams::check`] ->
//! [`FreqValidParams`]), the estimator [`Freq`], its result [`FittedFreq`] and the adapter
//! [`FreqEstimator`] on raw `KEY=VALUE` parameters.
//!
//! # Model
//!
//! `T_i(s) = N_i(s) / D(s) exp(-tau s)` for each input `i`, one monic denominator and one delay
//! for all inputs (the shape of `sysid_core::TransferFunction`), fitted to the conditioned
//! responses by minimising the sum of their NAVFIT costs (see [`crate::navfit`]). With one input
//! that is the textbook single-response fit.
//!
//! # Parameters
//!
//! | Name | Default | Purpose | Range |
//! |---|---|---|---|
//! | `num` | 0 | numerator order | 0..=8, `num <= den` |
//! | `den` | 2 | denominator order | 0..=8 |
//! | `delay_min` | 0 | lower delay bound (s) | [0, 10] |
//! | `delay_max` | 0.1 | upper delay bound (s); equal bounds fix the delay | [0, 10] |
//! | `w_min` | `8 pi / T` | low end of the fit range (rad/s) | > 0 |
//! | `w_max` | `pi / (2 Ts)` | high end of the fit range (rad/s) | <= `pi / Ts` |
//! | `coherence_min` | 0.6 | fit points need at least this (partial) coherence | [0, 1) |
//! | `windows` | 5 | number of composite window lengths (automatic lengths) | 1..=10 |
//! | `window_lengths` | automatic | window lengths (s), overrides `windows` | each <= record |
//! | `overlap` | 0.5 | window overlap fraction | [0, 0.9] |
//! | `fit_points` | 20 | `n_omega`, log-spaced fit frequencies | 4..=200 |
//! | `grid_points` | 200 | log-spaced frequencies of the reported response | 8..=2000 |
//! | `coherence_weight` | `book` | `book`: `exp(-gamma^2)`; `compat`: `exp(-gamma^4)` | book\|compat |
//! | `starts` | 8 | random restarts around the best seed | 0..=100 |
//! | `max_iter` | 200 | Levenberg-Marquardt iterations per start | 1..=10000 |
//!
//! Automatic windows: see [`crate::composite::auto_windows`].
//!
//! # Errors
//!
//! Invalid parameters (unknown keys, out of range, `num > den`, `delay_min > delay_max`,
//! `w_min >= w_max`) at check time; at fit time: `w_max` above the Nyquist frequency, a record
//! too short for `w_min`, a window longer than the record, a constant input, no fit point with
//! enough coherence (e.g. an output unrelated to the input), and orders needing more
//! parameters than the fit points can determine. Each error names the parameter and the fix.

use std::collections::BTreeMap;
use std::f64::consts::PI;

use serde_json::json;
use sysid_core::{
    Dataset, Diagnostics, Error, Estimator, EstimatorInfo, FitContext, FittedModel, Model,
    ParamKind, ParamSpec, Parameter, Pole, RawParams, Result, TransferFunction,
};

use crate::composite;
use crate::miso::{self, Conditioned, INPUT_COHERENCE_WARN};
use crate::navfit::{self, CoherenceWeight, FitPoints, Problem};
use crate::seed;

/// Stable estimator id.
pub const ID: &str = "freq";
/// Estimator version: bump when the same input can give a different model.
pub const VERSION: u32 = 1;
/// Highest numerator or denominator order.
pub const MAX_ORDER: usize = 8;

/// The cost guideline (METHODS.md 6): `J <= 50` excellent, `J <= 100` acceptable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// `J <= 50`.
    Excellent,
    /// `50 < J <= 100`.
    Acceptable,
    /// `J > 100`.
    Poor,
}

impl Verdict {
    /// The verdict of a cost.
    pub fn of(cost: f64) -> Self {
        if cost <= 50.0 {
            Verdict::Excellent
        } else if cost <= 100.0 {
            Verdict::Acceptable
        } else {
            Verdict::Poor
        }
    }

    /// `excellent`, `acceptable` or `poor`.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Excellent => "excellent",
            Verdict::Acceptable => "acceptable",
            Verdict::Poor => "poor",
        }
    }
}

/// Unchecked parameters (see the module docs for the table).
#[derive(Debug, Clone, PartialEq)]
pub struct FreqParams {
    /// Numerator order.
    pub num: usize,
    /// Denominator order.
    pub den: usize,
    /// Lower delay bound (s).
    pub delay_min: f64,
    /// Upper delay bound (s).
    pub delay_max: f64,
    /// Low end of the fit range (rad/s); `None`: `8 pi / T`.
    pub w_min: Option<f64>,
    /// High end of the fit range (rad/s); `None`: half the Nyquist frequency.
    pub w_max: Option<f64>,
    /// Coherence threshold of the fit points.
    pub coherence_min: f64,
    /// Number of automatic window lengths.
    pub windows: usize,
    /// Explicit window lengths (s).
    pub window_lengths: Option<Vec<f64>>,
    /// Overlap fraction of consecutive windows.
    pub overlap: f64,
    /// Number of fit frequencies `n_omega`.
    pub fit_points: usize,
    /// Number of reported frequencies.
    pub grid_points: usize,
    /// Coherence weighting of the cost.
    pub coherence_weight: CoherenceWeight,
    /// Random restarts.
    pub starts: usize,
    /// Iterations per start.
    pub max_iter: usize,
}

impl Default for FreqParams {
    fn default() -> Self {
        FreqParams {
            num: 0,
            den: 2,
            delay_min: 0.0,
            delay_max: 0.1,
            w_min: None,
            w_max: None,
            coherence_min: 0.6,
            windows: 5,
            window_lengths: None,
            overlap: 0.5,
            fit_points: 20,
            grid_points: 200,
            coherence_weight: CoherenceWeight::Book,
            starts: 8,
            max_iter: 200,
        }
    }
}

/// Parameters that passed [`FreqParams::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct FreqValidParams(FreqParams);

impl FreqValidParams {
    /// The checked values.
    pub fn get(&self) -> &FreqParams {
        &self.0
    }
}

impl FreqParams {
    /// Checks ranges and combinations that need no data.
    pub fn check(self) -> Result<FreqValidParams> {
        let p = &self;
        if p.den > MAX_ORDER {
            return Err(Error::param(
                "den",
                format!("{} is above the highest order {MAX_ORDER}", p.den),
            ));
        }
        if p.num > p.den {
            return Err(Error::param(
                "num",
                format!(
                    "num = {} exceeds den = {}: the transfer function would be improper; \
                     choose num <= den",
                    p.num, p.den
                ),
            ));
        }
        for (name, v) in [("delay_min", p.delay_min), ("delay_max", p.delay_max)] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(Error::param(
                    name,
                    format!("{v} s is outside [0, 10] s: a delay cannot be negative"),
                ));
            }
        }
        if p.delay_min > p.delay_max {
            return Err(Error::param(
                "delay_min",
                format!(
                    "delay_min = {} s is above delay_max = {} s; swap them",
                    p.delay_min, p.delay_max
                ),
            ));
        }
        for (name, v) in [("w_min", p.w_min), ("w_max", p.w_max)] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(Error::param(
                    name,
                    format!("{v} rad/s is not a positive frequency"),
                ));
            }
        }
        if let (Some(lo), Some(hi)) = (p.w_min, p.w_max)
            && lo >= hi
        {
            return Err(Error::param(
                "w_min",
                format!("w_min = {lo} rad/s is not below w_max = {hi} rad/s"),
            ));
        }
        if !(0.0..1.0).contains(&p.coherence_min) {
            return Err(Error::param(
                "coherence_min",
                format!("{} is outside [0, 1)", p.coherence_min),
            ));
        }
        if !(1..=10).contains(&p.windows) {
            return Err(Error::param(
                "windows",
                format!("{} is outside 1..=10", p.windows),
            ));
        }
        if let Some(wl) = &p.window_lengths {
            if wl.is_empty() || wl.len() > 10 {
                return Err(Error::param(
                    "window_lengths",
                    "give 1 to 10 window lengths",
                ));
            }
            if let Some(bad) = wl.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(Error::param(
                    "window_lengths",
                    format!("{bad} s is not a positive window length"),
                ));
            }
        }
        if !(0.0..=0.9).contains(&p.overlap) {
            return Err(Error::param(
                "overlap",
                format!("{} is outside [0, 0.9]", p.overlap),
            ));
        }
        if !(4..=200).contains(&p.fit_points) {
            return Err(Error::param(
                "fit_points",
                format!("{} is outside 4..=200", p.fit_points),
            ));
        }
        if !(8..=2000).contains(&p.grid_points) {
            return Err(Error::param(
                "grid_points",
                format!("{} is outside 8..=2000", p.grid_points),
            ));
        }
        if p.starts > 100 {
            return Err(Error::param("starts", format!("{} is above 100", p.starts)));
        }
        if !(1..=10_000).contains(&p.max_iter) {
            return Err(Error::param(
                "max_iter",
                format!("{} is outside 1..=10000", p.max_iter),
            ));
        }
        // Every parameter of the fit needs half a fit point (two residuals each) at least.
        let n_params = p.den + p.num + 1 + usize::from(p.delay_max > p.delay_min);
        if 2 * p.fit_points <= n_params {
            return Err(Error::param(
                "fit_points",
                format!(
                    "{} fit points give {} residuals, not more than the {n_params} parameters of \
                     num = {}, den = {}; raise fit_points or lower the orders",
                    p.fit_points,
                    2 * p.fit_points,
                    p.num,
                    p.den
                ),
            ));
        }
        Ok(FreqValidParams(self))
    }

    /// Typed parameters from raw `KEY=VALUE` pairs (unknown keys refused).
    pub fn from_raw(raw: &RawParams) -> Result<Self> {
        raw.check_against(ID, &param_specs())?;
        let d = FreqParams::default();
        let weight = match raw
            .choice("coherence_weight", &["book", "compat"])?
            .as_deref()
        {
            Some("compat") => CoherenceWeight::Compat,
            _ => CoherenceWeight::Book,
        };
        Ok(FreqParams {
            num: raw.usize("num", MAX_ORDER)?.unwrap_or(d.num),
            den: raw.usize("den", MAX_ORDER)?.unwrap_or(d.den),
            delay_min: raw.float("delay_min", 0.0, 10.0)?.unwrap_or(d.delay_min),
            delay_max: raw.float("delay_max", 0.0, 10.0)?.unwrap_or(d.delay_max),
            w_min: raw.float("w_min", f64::MIN_POSITIVE, f64::MAX)?,
            w_max: raw.float("w_max", f64::MIN_POSITIVE, f64::MAX)?,
            coherence_min: raw
                .float("coherence_min", 0.0, 1.0)?
                .unwrap_or(d.coherence_min),
            windows: raw.usize("windows", 10)?.unwrap_or(d.windows),
            window_lengths: raw.float_list("window_lengths")?,
            overlap: raw.float("overlap", 0.0, 0.9)?.unwrap_or(d.overlap),
            fit_points: raw.usize("fit_points", 200)?.unwrap_or(d.fit_points),
            grid_points: raw.usize("grid_points", 2000)?.unwrap_or(d.grid_points),
            coherence_weight: weight,
            starts: raw.usize("starts", 100)?.unwrap_or(d.starts),
            max_iter: raw.usize("max_iter", 10_000)?.unwrap_or(d.max_iter),
        })
    }
}

/// The parameter table as published by [`FreqEstimator::info`].
pub fn param_specs() -> Vec<ParamSpec> {
    let int = |min, max| ParamKind::Int { min, max };
    let float = |min, max| ParamKind::Float { min, max };
    vec![
        ParamSpec::new("num", Some("0"), int(0, 8), "numerator order (num <= den)"),
        ParamSpec::new("den", Some("2"), int(0, 8), "denominator order"),
        ParamSpec::new(
            "delay_min",
            Some("0"),
            float(0.0, 10.0),
            "lower bound of the delay (s)",
        ),
        ParamSpec::new(
            "delay_max",
            Some("0.1"),
            float(0.0, 10.0),
            "upper bound of the delay (s); equal bounds fix it",
        ),
        ParamSpec::new(
            "w_min",
            None,
            float(0.0, f64::MAX),
            "low end of the fit range (rad/s); default 8 pi / record length",
        ),
        ParamSpec::new(
            "w_max",
            None,
            float(0.0, f64::MAX),
            "high end of the fit range (rad/s), at most Nyquist; default half of Nyquist",
        ),
        ParamSpec::new(
            "coherence_min",
            Some("0.6"),
            float(0.0, 0.999_999),
            "fit points need at least this (partial) coherence",
        ),
        ParamSpec::new(
            "windows",
            Some("5"),
            int(1, 10),
            "number of composite window lengths",
        ),
        ParamSpec::new(
            "window_lengths",
            None,
            ParamKind::FloatList,
            "explicit window lengths (s), overriding the automatic ones",
        ),
        ParamSpec::new(
            "overlap",
            Some("0.5"),
            float(0.0, 0.9),
            "window overlap fraction",
        ),
        ParamSpec::new(
            "fit_points",
            Some("20"),
            int(4, 200),
            "number of log-spaced fit points",
        ),
        ParamSpec::new(
            "grid_points",
            Some("200"),
            int(8, 2000),
            "number of log-spaced frequencies of the reported response",
        ),
        ParamSpec::new(
            "coherence_weight",
            Some("book"),
            ParamKind::Choice {
                options: vec!["book".into(), "compat".into()],
            },
            "W_gamma with exp(-gamma^2) (book) or exp(-gamma^4) (compat)",
        ),
        ParamSpec::new(
            "starts",
            Some("8"),
            int(0, 100),
            "random restarts of the optimiser",
        ),
        ParamSpec::new(
            "max_iter",
            Some("200"),
            int(1, 10_000),
            "Levenberg-Marquardt iterations per start",
        ),
    ]
}

/// The measured and fitted response of one input on the reporting grid.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseSeries {
    /// Frequencies (rad/s) where the response could be computed.
    pub w: Vec<f64>,
    /// Measured magnitude (dB).
    pub mag_db: Vec<f64>,
    /// Measured phase (deg), unwrapped along the grid.
    pub phase_deg: Vec<f64>,
    /// Coherence (partial coherence with several inputs).
    pub coherence: Vec<f64>,
    /// Ordinary coherence of this input with the output.
    pub ordinary_coherence: Vec<f64>,
    /// Multiple coherence of the output with all inputs.
    pub multiple_coherence: Vec<f64>,
    /// Coherence of this input with the other inputs.
    pub input_coherence: Vec<f64>,
    /// Fitted magnitude (dB).
    pub fit_mag_db: Vec<f64>,
    /// Fitted phase (deg), unwrapped and aligned with the measured phase.
    pub fit_phase_deg: Vec<f64>,
}

/// What a `freq` fit produced.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedFreq {
    /// The transfer functions (one numerator per input) with delay.
    pub tf: TransferFunction,
    /// Mean NAVFIT cost over the fitted responses.
    pub cost: f64,
    /// NAVFIT cost of each input's response (`None`: not fitted for lack of coherence).
    pub costs: Vec<Option<f64>>,
    /// Verdict of `cost`.
    pub verdict: Verdict,
    /// Mean coherence of the first input over the fit range.
    pub coherence_mean: f64,
    /// Poles with natural frequency and damping.
    pub poles: Vec<Pole>,
    /// Named parameters (`a1..`, `b0..` or `b0[u2]..`, `tau`) with standard errors.
    pub parameters: Vec<Parameter>,
    /// Measured and fitted responses, one per input.
    pub responses: Vec<ResponseSeries>,
    /// Fit frequencies used per input.
    pub fit_w: Vec<Vec<f64>>,
    /// Fit range (rad/s).
    pub range: (f64, f64),
    /// Window lengths (s) and segments averaged.
    pub windows: Vec<(f64, usize)>,
    /// Whether the best start converged.
    pub converged: bool,
    /// Iterations of the best start.
    pub iterations: usize,
    /// Starts run.
    pub starts: usize,
    /// Things the user should know.
    pub warnings: Vec<String>,
}

/// The estimator with checked parameters.
#[derive(Debug, Clone)]
pub struct Freq {
    params: FreqValidParams,
}

fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![lo];
    }
    let r = (hi / lo).ln();
    (0..n)
        .map(|k| lo * (r * k as f64 / (n - 1) as f64).exp())
        .collect()
}

fn unwrap_deg(p: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(p.len());
    let mut offset = 0.0;
    for (i, v) in p.iter().enumerate() {
        if i > 0 {
            let prev = p[i - 1];
            let d = v - prev;
            offset -= 360.0 * (d / 360.0).round();
        }
        out.push(v + offset);
    }
    out
}

fn input_tag(r: usize) -> String {
    format!("u{}", r + 1)
}

impl Freq {
    /// An estimator from checked parameters.
    pub fn new(params: FreqValidParams) -> Self {
        Freq { params }
    }

    /// Fits the model to `data` (inputs and one output on a uniform grid).
    pub fn fit(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedFreq> {
        let p = self.params.get();
        let ts = data.sample_time;
        let n = data.len();
        let n_in = data.n_inputs();
        if n_in == 0 {
            return Err(Error::arg(
                "--input",
                "the freq estimator needs at least one input",
            ));
        }
        if n < 64 {
            return Err(Error::data(format!(
                "{n} samples are too few for spectral analysis; use a record of at least 64 \
                 samples (many more for low frequencies)"
            )));
        }
        data.require_excited_inputs()?;
        // Windows never span a gap: with segments, the record they fit in is the longest one.
        let ranges: Vec<std::ops::Range<usize>> =
            data.segments().iter().map(|s| s.rows()).collect();
        let longest = ranges.iter().map(|r| r.len()).max().unwrap_or(n);
        let record = longest as f64 * ts;
        let nyquist = PI / ts;
        let w_max = p.w_max.unwrap_or(nyquist / 2.0);
        if w_max > nyquist * (1.0 + 1e-12) {
            return Err(Error::param(
                "w_max",
                format!(
                    "{w_max} rad/s is above the Nyquist frequency {nyquist:.4} rad/s of \
                     Ts = {ts} s; choose w_max <= {nyquist:.4}"
                ),
            ));
        }
        let w_min = p.w_min.unwrap_or(8.0 * PI / record);
        if w_min >= w_max {
            return Err(Error::param(
                "w_min",
                format!(
                    "w_min = {w_min:.4} rad/s is not below w_max = {w_max:.4} rad/s{}",
                    if p.w_min.is_none() {
                        " (the default w_min is 8 pi / record length: use a longer record or \
                         give w_min)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let mut warnings = Vec::new();
        let windows_s = match &p.window_lengths {
            Some(wl) => {
                for t in wl {
                    if *t > record / 2.0 && *t <= record {
                        warnings.push(format!(
                            "the window of {t} s is longer than half the record ({:.3} s): few \
                             averages, a large random error (CIFER's guideline is at most half)",
                            record / 2.0
                        ));
                    }
                }
                wl.clone()
            }
            None => {
                let w = composite::auto_windows(record, ts, w_min, w_max, p.windows)?;
                if w[0] > record / 2.0 * (1.0 + 1e-9) {
                    warnings.push(format!(
                        "the record ({record:.3} s) is short for w_min = {w_min} rad/s: the \
                         longest window ({:.3} s) needs more than half of it, so the lowest \
                         frequencies rest on very few averages",
                        w[0]
                    ));
                }
                w
            }
        };
        ctx.check()?;
        ctx.progress(0.05, "composite spectra");
        let grid = log_grid(w_min, w_max, p.grid_points);
        let fit_w = log_grid(w_min, w_max, p.fit_points);
        let mut w_all = grid.clone();
        w_all.extend_from_slice(&fit_w);
        let mut signals: Vec<&[f64]> = data.inputs.iter().map(Vec::as_slice).collect();
        signals.push(&data.output);
        let comp = composite::composite_in(&signals, ts, &windows_s, p.overlap, &w_all, &ranges)?;
        if comp.below_two_periods > 0 {
            warnings.push(format!(
                "{} of the frequencies lie below two periods of the longest window ({:.3} s): \
                 they rest on that window alone and may carry leakage bias",
                comp.below_two_periods,
                comp.window_lens[0] as f64 * ts
            ));
        }
        ctx.check()?;
        ctx.progress(0.4, "conditioning");
        let cond: Vec<Conditioned> = (0..w_all.len())
            .map(|k| miso::condition(comp.matrix.block(k), n_in))
            .collect();
        let (grid_cond, fit_cond) = cond.split_at(grid.len());
        self.check_conditioning(grid_cond, &grid, n_in, &mut warnings);

        // Fit points per input: valid frequencies with enough partial coherence.
        let mut points: Vec<FitPoints> = Vec::with_capacity(n_in);
        for r in 0..n_in {
            let mut fp = FitPoints {
                w: Vec::new(),
                h: Vec::new(),
                coherence: Vec::new(),
            };
            for (w, c) in fit_w.iter().zip(fit_cond) {
                let h = c.h[r];
                if c.valid
                    && c.partial[r] >= p.coherence_min
                    && h.norm() > 0.0
                    && h.norm().is_finite()
                {
                    fp.w.push(*w);
                    fp.h.push(h);
                    fp.coherence.push(c.partial[r]);
                }
            }
            points.push(fp);
        }
        let best_coh = |r: usize| -> (f64, f64) {
            grid.iter()
                .zip(grid_cond)
                .filter(|(_, c)| c.valid)
                .map(|(w, c)| (c.partial[r], *w))
                .fold((0.0, w_min), |a, b| if b.0 > a.0 { b } else { a })
        };
        let name = |r: usize| {
            data.input_names
                .get(r)
                .cloned()
                .unwrap_or_else(|| input_tag(r))
        };
        let n_fit0 = points[0].w.len();
        let n_par_resp = p.num + 1;
        let n_par_shared = p.den + usize::from(p.delay_max > p.delay_min);
        if n_fit0 == 0 {
            let (g, w) = best_coh(0);
            return Err(Error::data(format!(
                "no fit frequency in [{w_min:.4}, {w_max:.4}] rad/s reaches coherence_min = {} \
                 for input `{}` (the best coherence is {g:.3} at {w:.3} rad/s); the output does \
                 not respond linearly to the input there: choose a range where the input \
                 excites the output, or lower coherence_min",
                p.coherence_min,
                name(0)
            )));
        }
        for (r, fp) in points.iter().enumerate().skip(1) {
            if fp.w.is_empty() {
                let (g, _) = best_coh(r);
                warnings.push(format!(
                    "input `{}` has no fit point with partial coherence >= {} (best {g:.3}): \
                     its numerator is fixed at 0",
                    name(r),
                    p.coherence_min
                ));
            }
        }
        let n_active = points.iter().filter(|f| !f.w.is_empty()).count();
        let n_params = n_par_shared + n_active * n_par_resp;
        let n_res: usize = points.iter().map(|f| 2 * f.w.len()).sum();
        if n_res <= n_params {
            return Err(Error::param(
                "den",
                format!(
                    "only {} of the {} fit points reach coherence_min = {} ({n_res} residuals) \
                     for the {n_params} parameters of num = {}, den = {}: the data cannot \
                     support these orders; lower num/den, fix the delay, lower coherence_min or \
                     widen [w_min, w_max]",
                    points.iter().map(|f| f.w.len()).sum::<usize>(),
                    p.fit_points * n_in,
                    p.coherence_min,
                    p.num,
                    p.den
                ),
            ));
        }
        let skipped = p.fit_points - n_fit0;
        if skipped > 0 {
            warnings.push(format!(
                "{skipped} of the {} fit points of input `{}` fall below coherence_min = {} and \
                 are not fitted",
                p.fit_points,
                name(0),
                p.coherence_min
            ));
        }

        ctx.check()?;
        ctx.progress(0.5, "transfer-function fit");
        let problem = Problem::new(
            &points,
            p.den,
            p.num,
            (p.delay_min, p.delay_max),
            p.coherence_weight,
        );
        let best = self.minimise(&problem, &points, data, ctx)?;
        let (den, num, tau, scale) = problem.to_physical(&best.x);
        let std = navfit::standard_errors(&problem, &best.x);
        if std.is_none() {
            warnings.push(
                "the parameters are not all determined by the fit points (singular \
                 information matrix): lower num/den or widen the fit range"
                    .into(),
            );
        }
        let costs = problem.costs(&best.x);
        let active_costs: Vec<f64> = costs.iter().flatten().copied().collect();
        let cost = active_costs.iter().sum::<f64>() / active_costs.len().max(1) as f64;
        let verdict = Verdict::of(cost);
        if n_in > 1 {
            for (r, c) in costs.iter().enumerate() {
                if let Some(c) = c
                    && *c > 150.0
                {
                    warnings.push(format!(
                        "the response to input `{}` has J = {c:.1}, above the 150-200 CIFER \
                         allows for one response of a joint fit",
                        name(r)
                    ));
                }
            }
        }
        if verdict == Verdict::Poor {
            warnings.push(format!(
                "NAVFIT cost J = {cost:.1} is above 100 (poor): the model does not follow the \
                 measured response; try other orders, delay bounds or fit range"
            ));
        }
        let tol = 1e-6 * (p.delay_max - p.delay_min).max(1e-9);
        if p.delay_max > p.delay_min
            && ((tau - p.delay_min).abs() < tol || (p.delay_max - tau).abs() < tol)
        {
            warnings.push(format!(
                "the delay {tau:.4} s sits on its bound [{}, {}] s: widen the bounds",
                p.delay_min, p.delay_max
            ));
        }
        let poles = sysid_core::poles::continuous_poles(&den);
        for pole in &poles {
            if let Some(wn) = pole.wn
                && (wn < w_min / 2.0 || wn > 2.0 * w_max)
            {
                warnings.push(format!(
                    "a pole with natural frequency {wn:.3} rad/s lies well outside the fit \
                     range [{w_min:.3}, {w_max:.3}] rad/s: the data do not determine it"
                ));
            }
        }

        // Parameters by METHODS.md 0 names.
        let mut parameters = Vec::new();
        let std_of = |i: usize| std.as_ref().map(|s| s[i] * scale[i]);
        // Normalised x layout: a_0..a_{n-1} ascending; den[k] (k = 1..n) is a_{n-k}.
        for (k, v) in den.iter().enumerate().skip(1) {
            parameters.push(Parameter {
                name: format!("a{k}"),
                value: *v,
                std: std_of(p.den - k),
            });
        }
        let mut off = p.den;
        for (r, nr) in num.iter().enumerate() {
            if !problem.active[r] {
                continue;
            }
            for (k, v) in nr.iter().enumerate() {
                let nm = if n_in == 1 {
                    format!("b{k}")
                } else {
                    format!("b{k}[{}]", input_tag(r))
                };
                parameters.push(Parameter {
                    name: nm,
                    value: *v,
                    std: std_of(off + p.num - k),
                });
            }
            off += p.num + 1;
        }
        parameters.push(Parameter {
            name: "tau".into(),
            value: tau,
            std: if problem.fits_delay() {
                std_of(problem.n_params() - 1)
            } else {
                None
            },
        });

        // Plot-ready responses on the grid.
        let responses: Vec<ResponseSeries> = (0..n_in)
            .map(|r| Self::series(&problem, &best.x, r, &grid, grid_cond))
            .collect();
        let on_axis: Vec<f64> = grid_cond
            .iter()
            .filter(|c| c.valid)
            .map(|c| c.partial[0])
            .collect();
        let coherence_mean = on_axis.iter().sum::<f64>() / on_axis.len().max(1) as f64;
        let dropped = grid_cond.iter().filter(|c| !c.valid).count();
        if dropped > 0 {
            warnings.push(format!(
                "{dropped} of the {} reported frequencies have no response (an input without \
                 power or inputs linearly dependent there) and are left out",
                grid.len()
            ));
        }
        ctx.progress(1.0, "done");
        Ok(FittedFreq {
            tf: TransferFunction {
                num,
                den,
                delay: tau,
            },
            cost,
            costs,
            verdict,
            coherence_mean,
            poles,
            parameters,
            responses,
            fit_w: points.iter().map(|f| f.w.clone()).collect(),
            range: (w_min, w_max),
            windows: comp
                .window_lens
                .iter()
                .zip(&comp.segments)
                .map(|(l, s)| (*l as f64 * ts, *s))
                .collect(),
            converged: best.converged,
            iterations: best.iterations,
            starts: best.starts,
            warnings,
        })
    }

    fn check_conditioning(
        &self,
        grid_cond: &[Conditioned],
        grid: &[f64],
        n_in: usize,
        warnings: &mut Vec<String>,
    ) {
        if n_in < 2 {
            return;
        }
        let mut high = 0;
        let mut worst = (0.0, 0.0);
        for (c, w) in grid_cond.iter().zip(grid) {
            let m = c.input_coherence.iter().copied().fold(0.0, f64::max);
            if m >= INPUT_COHERENCE_WARN {
                high += 1;
            }
            if m > worst.0 {
                worst = (m, *w);
            }
        }
        let singular = grid_cond.iter().filter(|c| !c.valid).count();
        if high > 0 {
            warnings.push(format!(
                "the inputs are strongly correlated at {high} of {} frequencies (input \
                 coherence >= {INPUT_COHERENCE_WARN}, up to {:.3} at {:.3} rad/s): the \
                 conditioned responses there rest on a small independent part of the inputs \
                 and cannot be fully trusted; excite the axes separately",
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

    fn series(
        problem: &Problem,
        x: &[f64],
        r: usize,
        grid: &[f64],
        cond: &[Conditioned],
    ) -> ResponseSeries {
        let mut s = ResponseSeries {
            w: Vec::new(),
            mag_db: Vec::new(),
            phase_deg: Vec::new(),
            coherence: Vec::new(),
            ordinary_coherence: Vec::new(),
            multiple_coherence: Vec::new(),
            input_coherence: Vec::new(),
            fit_mag_db: Vec::new(),
            fit_phase_deg: Vec::new(),
        };
        let mut fit_ph = Vec::new();
        let mut meas_ph = Vec::new();
        for (w, c) in grid.iter().zip(cond) {
            let h = c.h[r];
            let t = problem.response(x, r, *w);
            let ok = c.valid && h.norm() > 0.0 && h.norm().is_finite();
            let fit_ok = t.norm() > 0.0 && t.norm().is_finite();
            if !(ok && (fit_ok || !problem.active[r])) {
                continue;
            }
            s.w.push(*w);
            s.mag_db.push(20.0 * h.norm().log10());
            meas_ph.push(h.arg().to_degrees());
            s.coherence.push(c.partial[r]);
            s.ordinary_coherence.push(c.ordinary[r]);
            s.multiple_coherence.push(c.multiple);
            s.input_coherence.push(c.input_coherence[r]);
            if fit_ok {
                s.fit_mag_db.push(20.0 * t.norm().log10());
                fit_ph.push(t.arg().to_degrees());
            }
        }
        s.phase_deg = unwrap_deg(&meas_ph);
        let mut f = unwrap_deg(&fit_ph);
        if let (Some(m0), Some(f0)) = (s.phase_deg.first(), f.first()) {
            let shift = 360.0 * ((m0 - f0) / 360.0).round();
            f.iter_mut().for_each(|v| *v += shift);
        }
        s.fit_phase_deg = f;
        s
    }

    fn minimise(
        &self,
        problem: &Problem,
        points: &[FitPoints],
        data: &Dataset,
        ctx: &FitContext,
    ) -> Result<Best> {
        let p = self.params.get();
        let ts = data.sample_time;
        let taus: Vec<f64> = if problem.fits_delay() {
            (0..5)
                .map(|i| p.delay_min + (p.delay_max - p.delay_min) * i as f64 / 4.0)
                .collect()
        } else {
            vec![p.delay_min]
        };
        let mut seeds: Vec<Vec<f64>> = Vec::new();
        for &tau in &taus {
            let tn = tau * problem.w0;
            if let Some(x) = seed::sk_seed(problem, points, tn, 5) {
                seeds.push(x);
            }
            let nk = 1 + (tau / ts).floor() as usize;
            let ranges: Vec<std::ops::Range<usize>> =
                data.segments().iter().map(|s| s.rows()).collect();
            let seed_den =
                seed::arx_denominator_in(&data.inputs, &data.output, ts, p.den, nk, &ranges);
            if let Some(den) = seed_den {
                let a = seed::normalise_den(problem, &den);
                if let Some(x) = seed::numerators_for(problem, points, &a, tn) {
                    seeds.push(x);
                }
            }
        }
        if seeds.is_empty() {
            // Always have a start: a first-order-like denominator and a unit numerator.
            let a = vec![1.0; p.den];
            let b: Vec<Vec<f64>> = (0..points.len()).map(|_| vec![1.0; p.num + 1]).collect();
            seeds.push(problem.pack(&a, &b, taus[0] * problem.w0));
        }
        let mut best: Option<navfit::LmResult> = None;
        let mut runs = 0;
        let total = seeds.len() + p.starts;
        let consider = |r: navfit::LmResult, best: &mut Option<navfit::LmResult>| {
            if r.cost.is_finite() && best.as_ref().is_none_or(|b| r.cost < b.cost) {
                *best = Some(r);
            }
        };
        for x0 in &seeds {
            ctx.check()?;
            let r = navfit::levenberg_marquardt(problem, x0, p.max_iter);
            runs += 1;
            ctx.progress(
                0.5 + 0.5 * runs as f64 / total as f64,
                "transfer-function fit",
            );
            consider(r, &mut best);
        }
        let mut rng = sysid_core::signal::Rng::new(ctx.seed ^ 0x5eed_f0e1);
        for _ in 0..p.starts {
            ctx.check()?;
            let Some(b) = best.as_ref() else {
                break;
            };
            let mut x0: Vec<f64> = b.x.iter().map(|v| v * (0.5 * rng.normal()).exp()).collect();
            if problem.fits_delay() {
                let last = x0.len() - 1;
                x0[last] = problem.tau_lo + (problem.tau_hi - problem.tau_lo) * rng.uniform();
            }
            let r = navfit::levenberg_marquardt(problem, &x0, p.max_iter);
            runs += 1;
            ctx.progress(
                0.5 + 0.5 * runs as f64 / total as f64,
                "transfer-function fit",
            );
            consider(r, &mut best);
        }
        let b = best.ok_or_else(|| {
            Error::data(
                "the transfer-function fit failed from every start (non-finite cost); lower \
                 the orders or check the data",
            )
        })?;
        Ok(Best {
            x: b.x,
            converged: b.converged,
            iterations: b.iterations,
            starts: runs,
        })
    }
}

struct Best {
    x: Vec<f64>,
    converged: bool,
    iterations: usize,
    starts: usize,
}

fn finite(v: &[f64]) -> Vec<f64> {
    v.iter()
        .map(|x| if x.is_finite() { *x } else { 0.0 })
        .collect()
}

impl FittedFreq {
    /// The core representation: a `transfer_function` model, the NAVFIT metrics in
    /// `diagnostics.extra["metrics"]` (moved to `metrics.estimation` by
    /// `sysid_core::FitReport`), and `series.frequency_response` (first input; further inputs
    /// as `frequency_response_u2`, ...).
    pub fn into_fitted_model(self) -> FittedModel {
        let unstable = self.poles.iter().any(|p| p.re > 0.0);
        let mut extra = BTreeMap::new();
        extra.insert(
            "metrics".into(),
            json!({
                "cost": self.cost,
                "cost_verdict": self.verdict.as_str(),
                "coherence_mean": self.coherence_mean,
            }),
        );
        extra.insert(
            "navfit".into(),
            json!({
                "cost_per_input": self.costs,
                "fit_range": [self.range.0, self.range.1],
                "fit_points_used": self.fit_w.iter().map(Vec::len).collect::<Vec<_>>(),
                "starts": self.starts,
            }),
        );
        extra.insert(
            "windows".into(),
            serde_json::Value::Array(
                self.windows
                    .iter()
                    .map(|(t, s)| json!({"length_s": t, "segments": s}))
                    .collect(),
            ),
        );
        let mut series = BTreeMap::new();
        for (r, s) in self.responses.iter().enumerate() {
            let key = if r == 0 {
                "frequency_response".to_string()
            } else {
                format!("frequency_response_{}", input_tag(r))
            };
            series.insert(
                key,
                json!({
                    "w": finite(&s.w),
                    "mag_db": finite(&s.mag_db),
                    "phase_deg": finite(&s.phase_deg),
                    "coherence": finite(&s.coherence),
                    "ordinary_coherence": finite(&s.ordinary_coherence),
                    "multiple_coherence": finite(&s.multiple_coherence),
                    "input_coherence": finite(&s.input_coherence),
                    "fit_mag_db": finite(&s.fit_mag_db),
                    "fit_phase_deg": finite(&s.fit_phase_deg),
                    "fit_w": finite(&self.fit_w[r]),
                }),
            );
        }
        FittedModel {
            estimator: ID.into(),
            estimator_version: VERSION,
            model: Model::TransferFunction(self.tf),
            parameters: self.parameters,
            diagnostics: Diagnostics {
                converged: Some(self.converged),
                iterations: Some(self.iterations),
                condition_number: None,
                poles: self.poles,
                unstable,
                warnings: self.warnings,
                extra,
                findings: Vec::new(),
            },
            series,
        }
    }
}

/// The `freq` estimator on raw parameters (the object-safe plugin).
#[derive(Debug, Clone, Copy, Default)]
pub struct FreqEstimator;

impl Estimator for FreqEstimator {
    fn info(&self) -> EstimatorInfo {
        EstimatorInfo {
            id: ID.into(),
            version: VERSION,
            summary: "frequency response (composite windows, MISO conditioning) and NAVFIT \
                      transfer-function fit with delay"
                .into(),
            params: param_specs(),
        }
    }

    fn check_params(&self, params: &RawParams, n_inputs: usize) -> Result<()> {
        if n_inputs == 0 {
            return Err(Error::arg(
                "--input",
                "the freq estimator needs at least one input",
            ));
        }
        FreqParams::from_raw(params)?.check().map(|_| ())
    }

    fn fit(&self, data: &Dataset, params: &RawParams, ctx: &FitContext) -> Result<FittedModel> {
        let checked = FreqParams::from_raw(params)?.check()?;
        Ok(Freq::new(checked).fit(data, ctx)?.into_fitted_model())
    }
}
