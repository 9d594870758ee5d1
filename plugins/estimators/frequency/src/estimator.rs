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

use std::f64::consts::PI;

use sysid_core::quality::Reason;
use sysid_core::{
    Dataset, Error, Estimator, EstimatorInfo, FitContext, FittedModel, Parameter, Pole,
    RawParams, Result, TransferFunction,
};

use crate::band::{self, Band, BandSource, FeedbackCheck};
use crate::composite;
use crate::findings;
use crate::measure::{self, Measured, Method};
use crate::navfit::{self, FitPoints, Problem};
use crate::params::{FreqParams, FreqValidParams, param_specs};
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


/// The measured and fitted response of one input on the reporting grid.
#[derive(Debug, Clone, PartialEq, Default)]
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
    /// With a reference: coherence of the reference with the input, `gamma_ru^2`.
    pub coherence_ru: Vec<f64>,
    /// With a reference: coherence of the reference with the output, `gamma_ry^2`.
    pub coherence_ry: Vec<f64>,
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
    /// Mean selection coherence of the first input over the fit frequencies (0 where no
    /// response could be computed).
    pub coherence_mean: f64,
    /// Poles with natural frequency and damping.
    pub poles: Vec<Pole>,
    /// Named parameters (`a1..`, `b0..` or `b0[u2]..`, `tau`) with standard errors.
    pub parameters: Vec<Parameter>,
    /// Measured and fitted responses, one per input.
    pub responses: Vec<ResponseSeries>,
    /// Fit frequencies used per input.
    pub fit_w: Vec<Vec<f64>>,
    /// The fit band and how it was chosen.
    pub band: Band,
    /// How the response was estimated (directly, or from the reference).
    pub method: Method,
    /// The reference's name, with [`Method::Reference`].
    pub reference: Option<String>,
    /// What the feedback check found (without a reference).
    pub feedback: Option<FeedbackCheck>,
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
    /// Quality findings (`fit_cost_poor`, `low_coherence`, `closed_loop_suspected`).
    pub findings: Vec<Reason>,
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

pub(crate) fn input_tag(r: usize) -> String {
    format!("u{}", r + 1)
}

impl Freq {
    /// An estimator from checked parameters.
    pub fn new(params: FreqValidParams) -> Self {
        Freq { params }
    }

    /// Fits the model to `data` (inputs and one output on a uniform grid; with
    /// `data.reference`, the plant from the closed loop's reference, see
    /// [`crate::reference`]).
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
        let name = |r: usize| {
            data.input_names
                .get(r)
                .cloned()
                .unwrap_or_else(|| input_tag(r))
        };
        let reference = data.reference.as_deref();
        let ref_name = data
            .reference_name
            .clone()
            .unwrap_or_else(|| "reference".into());
        let method = if reference.is_some() {
            Method::Reference
        } else {
            Method::Direct
        };
        if let Some(r) = reference {
            check_reference(r, n, n_in, &ref_name)?;
        }
        // Windows never span a gap: with segments, the record they fit in is the longest one.
        let ranges: Vec<std::ops::Range<usize>> =
            data.segments().iter().map(|s| s.rows()).collect();
        let longest = ranges.iter().map(|r| r.len()).max().unwrap_or(n);
        let record = longest as f64 * ts;
        let nyquist = PI / ts;
        let w_hi = p.w_max.unwrap_or(nyquist / 2.0);
        if w_hi > nyquist * (1.0 + 1e-12) {
            return Err(Error::param(
                "w_max",
                format!(
                    "{w_hi} rad/s is above the Nyquist frequency {nyquist:.4} rad/s of \
                     Ts = {ts} s; choose w_max <= {nyquist:.4}"
                ),
            ));
        }
        let mut warnings = Vec::new();
        let windows_s = self.windows(&ranges, ts, record, w_hi, &mut warnings)?;
        let t_long = windows_s.iter().copied().fold(0.0, f64::max);
        let w_lo = p.w_min.unwrap_or(4.0 * PI / t_long);
        if !(w_lo < w_hi) {
            return Err(Error::param(
                "w_min",
                format!(
                    "w_min = {w_lo:.4} rad/s is not below w_max = {w_hi:.4} rad/s{}",
                    if p.w_min.is_none() {
                        " (the default w_min is two periods of the longest window with \
                         enough averages: use a longer record or give w_min)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let mut signals: Vec<&[f64]> = data.inputs.iter().map(Vec::as_slice).collect();
        signals.push(&data.output);
        if let Some(r) = reference {
            signals.push(r);
        }
        let measure_on = |w: &[f64]| {
            measure::measure(&signals, method, ts, &windows_s, p.overlap, w, &ranges)
        };
        ctx.check()?;
        ctx.progress(0.05, "composite spectra");

        // The band: given, or from coherence on the analysis grid.
        let from_data = p.w_min.is_none() || p.w_max.is_none();
        let mut feedback = None;
        let band = if from_data {
            let agrid = band::analysis_grid(w_lo, w_hi);
            let am = measure_on(&agrid)?;
            let sel: Vec<f64> = am.points.iter().map(|m| m.select[0]).collect();
            let (a, b) = band::coherent_band(&agrid, &sel, p.coherence_min).map_err(|e| {
                Error::data(format!(
                    "{} (input `{}`{})",
                    e,
                    name(0),
                    match method {
                        Method::Direct => String::new(),
                        Method::Reference => format!(
                            ", coherence min(r->u, r->y) with reference `{ref_name}`"
                        ),
                    }
                ))
            })?;
            let lo = p.w_min.unwrap_or(agrid[a]);
            let hi = p.w_max.unwrap_or(agrid[b]);
            let source = if p.w_min.is_none() && p.w_max.is_none() {
                BandSource::Coherence
            } else {
                BandSource::Mixed
            };
            let mut band = Band {
                lo,
                hi,
                source,
                coherent: None,
            };
            if method == Method::Direct {
                let pts = band_points(&agrid, &am.points, &am.composite.random_error);
                let fb =
                    band::feedback_check(&pts, (a, b), p.coherence_min, p.num, p.den, p.delay_max);
                if p.w_min.is_none()
                    && let Some(r) = fb.raise_to
                    && hi / r >= band::MIN_BAND_RATIO
                {
                    band.coherent = Some((lo, hi));
                    band.lo = r;
                }
                feedback = Some(fb);
            }
            if !(band.lo < band.hi) {
                return Err(Error::data(format!(
                    "no usable fit band: the given end and the coherent range leave \
                     [{:.4}, {:.4}] rad/s; give both w_min and w_max, or neither",
                    band.lo, band.hi
                )));
            }
            band
        } else {
            Band {
                lo: w_lo,
                hi: w_hi,
                source: BandSource::Given,
                coherent: None,
            }
        };

        ctx.check()?;
        ctx.progress(0.25, "composite spectra");
        let (g_lo, g_hi) = if from_data {
            (w_lo.min(band.lo), w_hi.max(band.hi))
        } else {
            (band.lo, band.hi)
        };
        let grid = log_grid(g_lo, g_hi, p.grid_points);
        let fit_w = log_grid(band.lo, band.hi, p.fit_points);
        let mut w_all = grid.clone();
        w_all.extend_from_slice(&fit_w);
        let meas = measure_on(&w_all)?;
        let comp = &meas.composite;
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
        let (grid_m, fit_m) = meas.points.split_at(grid.len());
        measure::conditioning_warnings(grid_m, &grid, &mut warnings);
        if feedback.is_none() && method == Method::Direct {
            // A given band: look for the signature over it, on the reporting grid.
            let pts = band_points(&grid, grid_m, &comp.random_error);
            feedback = Some(band::feedback_check(
                &pts,
                (0, grid.len() - 1),
                p.coherence_min,
                p.num,
                p.den,
                p.delay_max,
            ));
        }

        // Fit points per input: valid frequencies with enough coherence.
        let mut points: Vec<FitPoints> = Vec::with_capacity(n_in);
        for r in 0..n_in {
            let mut fp = FitPoints {
                w: Vec::new(),
                h: Vec::new(),
                coherence: Vec::new(),
            };
            for (w, c) in fit_w.iter().zip(fit_m) {
                let h = c.h[r];
                if c.valid
                    && c.select[r] >= p.coherence_min
                    && h.norm() > 0.0
                    && h.norm().is_finite()
                {
                    fp.w.push(*w);
                    fp.h.push(h);
                    fp.coherence.push(c.weight[r]);
                }
            }
            points.push(fp);
        }
        let best_coh = |r: usize| -> (f64, f64) {
            grid.iter()
                .zip(grid_m)
                .filter(|(_, c)| c.valid)
                .map(|(w, c)| (c.select[r], *w))
                .fold((0.0, band.lo), |a, b| if b.0 > a.0 { b } else { a })
        };
        let n_fit0 = points[0].w.len();
        let n_par_resp = p.num + 1;
        let n_par_shared = p.den + usize::from(p.delay_max > p.delay_min);
        if n_fit0 == 0 {
            let (g, w) = best_coh(0);
            return Err(Error::data(format!(
                "no fit frequency in [{:.4}, {:.4}] rad/s reaches coherence_min = {} for input \
                 `{}` (the best coherence is {g:.3} at {w:.3} rad/s); the output does not \
                 respond linearly to the input there: choose a range where the input excites \
                 the output, or lower coherence_min",
                band.lo,
                band.hi,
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
        let coherence_mean =
            fit_m.iter().map(|c| c.select[0]).sum::<f64>() / fit_m.len().max(1) as f64;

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
        let all_finite = den.iter().chain(num.iter().flatten()).all(|v| v.is_finite())
            && tau.is_finite();
        if !all_finite {
            return Err(Error::data(format!(
                "the transfer-function fit over [{:.4}, {:.4}] rad/s diverged (non-finite \
                 coefficients): the measured response does not support num = {}, den = {}; \
                 lower the orders or narrow the band",
                band.lo, band.hi, p.num, p.den
            )));
        }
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
        if !cost.is_finite() {
            return Err(Error::data(
                "the NAVFIT cost of the best fit is not finite; lower the orders or check the \
                 data",
            ));
        }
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
        let tol = 1e-6 * (p.delay_max - p.delay_min).max(1e-9);
        if p.delay_max > p.delay_min
            && ((tau - p.delay_min).abs() < tol || (p.delay_max - tau).abs() < tol)
        {
            warnings.push(format!(
                "the delay {tau:.4} s sits on its bound [{}, {}] s: widen the bounds",
                p.delay_min, p.delay_max
            ));
        }
        let poles: Vec<Pole> = sysid_core::poles::continuous_poles(&den)
            .into_iter()
            .filter(|pl| pl.re.is_finite() && pl.im.is_finite())
            .collect();
        for pole in &poles {
            if let Some(wn) = pole.wn
                && (wn < band.lo / 2.0 || wn > 2.0 * band.hi)
            {
                warnings.push(format!(
                    "a pole with natural frequency {wn:.3} rad/s lies well outside the fit \
                     band [{:.3}, {:.3}] rad/s: the data do not determine it",
                    band.lo, band.hi
                ));
            }
        }
        if let Some(fb) = feedback.as_mut() {
            let pts = band_points(&grid, grid_m, &comp.random_error);
            let model = |w: f64| problem.response(&best.x, 0, w);
            (fb.rising_low, fb.rising_high) =
                band::edge_slopes(&pts, (band.lo, band.hi), p.coherence_min, &model);
        }
        let findings = findings::findings(&findings::Judged {
            cost,
            coherence_mean,
            passed: n_fit0,
            fit_points: p.fit_points,
            threshold: p.coherence_min,
            band: &band,
            feedback: feedback.as_ref(),
            input: &name(0),
        });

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
        for prm in &mut parameters {
            if prm.std.is_some_and(|s| !s.is_finite()) {
                prm.std = None;
            }
        }

        // Plot-ready responses on the grid.
        let responses: Vec<ResponseSeries> = (0..n_in)
            .map(|r| series(&problem, &best.x, r, &grid, grid_m))
            .collect();
        let dropped = grid_m.iter().filter(|c| !c.valid).count();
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
            band,
            method,
            reference: reference.map(|_| ref_name),
            feedback,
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
            findings,
        })
    }

    /// Window lengths (s): given, CIFER's automatic lengths for a given low end, or the
    /// band analysis's (enough averages for an honest coherence, [`crate::band`]).
    fn windows(
        &self,
        ranges: &[std::ops::Range<usize>],
        ts: f64,
        record: f64,
        w_hi: f64,
        warnings: &mut Vec<String>,
    ) -> Result<Vec<f64>> {
        let p = self.params.get();
        if let Some(wl) = &p.window_lengths {
            for t in wl {
                if *t > record / 2.0 && *t <= record {
                    warnings.push(format!(
                        "the window of {t} s is longer than half the record ({:.3} s): few \
                         averages, a large random error (CIFER's guideline is at most half)",
                        record / 2.0
                    ));
                }
            }
            return Ok(wl.clone());
        }
        let Some(w_min) = p.w_min else {
            return band::analysis_windows(ranges, ts, p.overlap, w_hi, p.windows);
        };
        if w_min >= w_hi {
            return Err(Error::param(
                "w_min",
                format!("w_min = {w_min:.4} rad/s is not below w_max = {w_hi:.4} rad/s"),
            ));
        }
        let w = composite::auto_windows(record, ts, w_min, w_hi, p.windows)?;
        if w[0] > record / 2.0 * (1.0 + 1e-9) {
            warnings.push(format!(
                "the record ({record:.3} s) is short for w_min = {w_min} rad/s: the longest \
                 window ({:.3} s) needs more than half of it, so the lowest frequencies rest on \
                 very few averages",
                w[0]
            ));
        }
        Ok(w)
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
            if r.cost.is_finite()
                && r.x.iter().all(|v| v.is_finite())
                && best.as_ref().is_none_or(|b| r.cost < b.cost)
            {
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

/// Refuses a reference that cannot identify the plant.
fn check_reference(r: &[f64], n: usize, n_in: usize, name: &str) -> Result<()> {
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
            format!("the reference `{name}` has {} samples, the output {n}", r.len()),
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

/// The first input's measured points for the band and feedback checks.
fn band_points(w: &[f64], m: &[Measured], random_error: &[f64]) -> Vec<band::Point> {
    w.iter()
        .zip(m)
        .zip(random_error)
        .map(|((w, c), e)| band::Point {
            w: *w,
            h: c.h[0],
            coherence: if c.valid { c.select[0] } else { 0.0 },
            random_error: *e,
            input_power: c.input_power,
        })
        .collect()
}

/// The measured and fitted response of input `r` on the reporting grid.
fn series(problem: &Problem, x: &[f64], r: usize, grid: &[f64], m: &[Measured]) -> ResponseSeries {
    let mut s = ResponseSeries::default();
    let mut fit_ph = Vec::new();
    let mut meas_ph = Vec::new();
    for (w, c) in grid.iter().zip(m) {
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
        s.coherence.push(c.select[r]);
        s.ordinary_coherence.push(c.ordinary[r]);
        s.multiple_coherence.push(c.multiple);
        s.input_coherence.push(c.input_coherence[r]);
        if let Some((ru, ry)) = c.reference {
            s.coherence_ru.push(ru);
            s.coherence_ry.push(ry);
        }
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

struct Best {
    x: Vec<f64>,
    converged: bool,
    iterations: usize,
    starts: usize,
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
