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
//! # The measured response and the band
//!
//! Open loop (no reference): `H = Gxx^-1 Gxy` per frequency ([`crate::miso`]). With
//! `Dataset::reference` (the CLI's `--reference`, the job field `reference`): the plant from
//! the closed loop's external input, `G = S_ry / S_ru` ([`crate::reference`], one input only).
//! Without `w_min`/`w_max` the fit band is the widest contiguous range where the coherence
//! reaches `coherence_min` ([`crate::band`]); explicit `w_min`/`w_max` win (one given end
//! keeps the other from coherence). Without a reference the estimator looks for the feedback
//! signature and, when the band came from coherence, starts it above the low stretch whose
//! phase no stable positive-gain model of these orders can have. The report states the band:
//! `metrics.estimation.fit_band_min`/`fit_band_max` (rad/s), `band_source`
//! (`coherence|given|mixed`), `coherent_band_min`/`coherent_band_max` when the low end was
//! raised, `response_method` (`input_output|reference_ratio`) and `reference`.
//!
//! # Findings
//!
//! `diagnostics.findings` ([`crate::findings`]): `fit_cost_poor` (J > 100), `low_coherence`
//! (mean coherence over the fit frequencies below the threshold, or fewer than half of them
//! reach it), `closed_loop_suspected` (no reference and the feedback signature; the message
//! advises `--reference`).
//!
//! # Parameters
//!
//! | Name | Default | Purpose | Range |
//! |---|---|---|---|
//! | `num` | 0 | numerator order | 0..=8, `num <= den` |
//! | `den` | 2 | denominator order | 0..=8 |
//! | `delay_min` | 0 | lower delay bound (s) | [0, 10] |
//! | `delay_max` | 0.1 | upper delay bound (s); equal bounds fix the delay; also bounds the phase the feedback check allows | [0, 10] |
//! | `w_min` | coherent band | low end of the fit band (rad/s); the analysis starts at two periods of the longest window with 8 averages | > 0 |
//! | `w_max` | coherent band | high end of the fit band (rad/s); the analysis ends at `pi / (2 Ts)` | <= `pi / Ts` |
//! | `coherence_min` | 0.6 | band and fit points need at least this coherence (partial with several inputs; with a reference both `gamma_ru^2` and `gamma_ry^2`) | [0, 1) |
//! | `windows` | 5 | number of composite window lengths (automatic lengths) | 1..=10 |
//! | `window_lengths` | automatic | window lengths (s), overrides `windows` | each <= record |
//! | `overlap` | 0.5 | window overlap fraction | [0, 0.9] |
//! | `fit_points` | 20 | `n_omega`, log-spaced fit frequencies over the band | 4..=200 |
//! | `grid_points` | 200 | log-spaced frequencies of the reported response (over the analysed range) | 8..=2000 |
//! | `coherence_weight` | `book` | `book`: `exp(-gamma^2)`; `compat`: `exp(-gamma^4)` | book\|compat |
//! | `starts` | 8 | random restarts around the best seed | 0..=100 |
//! | `max_iter` | 200 | Levenberg-Marquardt iterations per start | 1..=10000 |
//! | `stable` | true | keep the denominator stable (an unstable start reflected, steps out of the stable region refused); `false` fits freely | true\|false |
//!
//! Automatic windows: with `w_min` given, [`crate::composite::auto_windows`] (CIFER: the
//! longest at most half the record); without, [`crate::band::analysis_windows`] (the longest
//! with at least 8 averages, so that the coherence that chooses the band means something).
//!
//! # Errors
//!
//! Invalid parameters (unknown keys, out of range, `num > den`, `delay_min > delay_max`,
//! `w_min >= w_max`) at check time; at fit time: `w_max` above the Nyquist frequency, a record
//! too short for `w_min` or for 8 averaged windows, a window longer than the record, a
//! constant input, no usable band (no coherent frequency, e.g. an output unrelated to the
//! input, or a coherent range narrower than an octave), no fit point with enough coherence,
//! orders needing more parameters than the fit points can determine, a fit that diverges
//! (non-finite coefficients), and with a reference: several inputs, a constant or
//! non-finite reference (`--reference`). Each error names the parameter and the fix; no
//! non-finite number reaches the model.

use std::f64::consts::PI;

use sysid_core::quality::Reason;
use sysid_core::{
    Dataset, Error, Estimator, EstimatorInfo, FitContext, FittedModel, Parameter, Pole, RawParams,
    Result, TransferFunction,
};

use crate::band::{self, Band, BandSource, FeedbackCheck};
use crate::composite;
use crate::findings;
use crate::measure::{self, Method};
use crate::navfit::{self, FitPoints, Problem};
use crate::params::{FreqParams, FreqValidParams, param_specs};
use crate::{output, reference, solve};

/// Stable estimator id.
pub const ID: &str = "freq";
/// Estimator version: bump when the same input can give a different model. 2: the band
/// defaults to the coherent range (was `[8 pi / T, pi / (2 Ts)]`), windows of the default
/// band keep at least 8 averages, the reference-ratio estimate in closed loop.
pub const VERSION: u32 = 3;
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
    /// The coherence threshold of the fit points (`coherence_min`).
    pub coherence_min: f64,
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
            reference::check_reference(r, n, n_in, &ref_name)?;
        }
        let mut named: Vec<(&str, &[f64])> = data
            .input_names
            .iter()
            .map(String::as_str)
            .zip(data.inputs.iter().map(Vec::as_slice))
            .collect();
        named.push((&data.output_name, &data.output));
        if let Some(r) = reference {
            named.push((&ref_name, r));
        }
        for (nm, x) in named {
            check_scale(nm, x)?;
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
        if w_lo >= w_hi {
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
        let measure_on =
            |w: &[f64]| measure::measure(&signals, method, ts, &windows_s, p.overlap, w, &ranges);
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
                        Method::Reference =>
                            format!(", coherence min(r->u, r->y) with reference `{ref_name}`"),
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
                let pts = measure::band_points(&agrid, &am.points, &am.composite.random_error);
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
            if band.lo >= band.hi {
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
            let pts = measure::band_points(&grid, grid_m, &comp.random_error);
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
        )
        .with_stability(p.stable);
        let best = solve::minimise(p, &problem, &points, data, ctx)?;
        let (den, num, tau, scale) = problem.to_physical(&best.x);
        let all_finite = den
            .iter()
            .chain(num.iter().flatten())
            .all(|v| v.is_finite())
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
            let pts = measure::band_points(&grid, grid_m, &comp.random_error);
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
            .map(|r| output::series(&problem, &best.x, r, &grid, grid_m))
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
            coherence_min: p.coherence_min,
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
}

/// Signals whose RMS lies outside this range (or its inverse) are refused: products of four
/// of their spectra would over- or underflow.
pub const SCALE_LIMIT: f64 = 1e75;

/// Refuses a signal whose magnitude would make the spectra overflow or underflow.
fn check_scale(name: &str, x: &[f64]) -> Result<()> {
    let n = x.len().max(1) as f64;
    let m = x.iter().sum::<f64>() / n;
    // Scaled by the largest deviation so that the sum of squares cannot overflow.
    let big = x.iter().fold(0.0f64, |a, v| a.max((v - m).abs()));
    let rms = if big > 0.0 && big.is_finite() {
        big * (x.iter().map(|v| ((v - m) / big).powi(2)).sum::<f64>() / n).sqrt()
    } else {
        big
    };
    if rms.is_finite() && (rms == 0.0 || (1.0 / SCALE_LIMIT..=SCALE_LIMIT).contains(&rms)) {
        return Ok(());
    }
    Err(Error::data(format!(
        "`{name}` varies by {rms:e} (RMS about its mean), outside {:e}..{SCALE_LIMIT:e}, where \
         its spectra over- or underflow; rescale it in the channel expression (e.g. \
         `1e-3*{name}`)",
        1.0 / SCALE_LIMIT
    )))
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

    /// With a reference the plant is `S_ry / S_ru` (see [`crate::reference`]).
    fn uses_reference(&self) -> bool {
        true
    }
}
