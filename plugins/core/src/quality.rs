//! Quality verdicts: whether a fitted model deserves trust, and why not.
//!
//! Every report carries `"quality": {"verdict": ..., "reasons": [{"code", "message"}]}`. The
//! reasons come from three places: estimators (in [`crate::Diagnostics::findings`], e.g. the
//! frequency-domain cost or coherence), the flight-segment checks run before a fit (time ranges
//! that are not clean flight), and core's own look at the model and its metrics against the
//! baselines a model must beat (see [`crate::metrics`]).
//!
//! # The rules
//!
//! The judged window is the validation window when there is one, else the estimation window.
//! Its simulation fit `s` (`fit_percent_sim`) and simulation skill `k` (`skill_sim`, the fit
//! minus the better of the output's mean and the model's own response with its inputs held at
//! their means) give the base verdict:
//!
//! | verdict | when |
//! |---|---|
//! | `good` | `s >= 50` and `k >= 25` |
//! | `usable` | `s >= 20` and `k >= 10` |
//! | `poor` | otherwise, or no simulation |
//!
//! Each reason then caps the verdict (the worse of the base and every cap wins):
//!
//! | code | found when | verdict at best |
//! |---|---|---|
//! | `no_input_information` | on the judged window `skill_sim <= 5` and `skill <= 1`; for models without a one-step predictor (continuous), `skill_sim <= 5` with a simulation fit of at least -20 %; without a simulation, `skill <= 1` | `useless` |
//! | `simulation_poor` | the judged simulation fit is below 0 % and the input is not found uninformative | `poor` |
//! | `window_not_airborne` | the log says landed or disarmed in the window (segment checks) | `useless` |
//! | `closed_loop_suspected` | no reference was given, the inputs are not themselves references (see [`is_reference_channel`]), and the model shows feedback: a negative gain, a numerator that changes sign and cancels at DC (`|B(1)| < 0.25 sum |b|`), a magnitude rising by more than 3 dB per octave at the lowest frequency the window resolves, or residuals that correlate with future inputs (Ljung's feedback test: the statistic over lags -25..-1 above 3x its 95 % chi-square limit and above that of the causal lags) | `poor` |
//! | `unstable_model` | a pole outside the unit circle or in the right half plane | `poor` |
//! | `fit_cost_poor` | the frequency-domain cost `J > 100` | `poor` |
//! | `low_coherence` | mean coherence over the fit range below 0.6 | `poor` |
//! | `window_input_saturated`, `window_output_outliers`, `window_extreme_attitude` | segment checks | `poor` |
//! | `simulation_unavailable` | the judged window has no simulation (diverging model, poor cost, failure) | `poor` |
//! | `negative_gain` | the steady-state (or integrating) gain from an input is negative | `usable` |
//! | `parameters_insignificant` | a parameter's standard error is at least its magnitude | `usable` |
//! | `validation_overlaps_estimation` | the two windows share samples | `usable` |
//!
//! Codes not in this table (from plugins) are listed and cap nothing.

use serde::{Deserialize, Serialize};

use crate::model::{Model, Pole};
use crate::report::FitReport;

/// The reason codes. Stable strings: clients match on them.
pub mod code {
    /// The input adds nothing to an input-free model of the output (skill at or below the
    /// margins of [`super::SKILL_MARGIN`] and [`super::SKILL_SIM_MARGIN`]).
    pub const NO_INPUT_INFORMATION: &str = "no_input_information";
    /// The fit carries a feedback signature (numerator sign change, negative gain, magnitude
    /// rising at low frequency) and no reference was given.
    pub const CLOSED_LOOP_SUSPECTED: &str = "closed_loop_suspected";
    /// A pole outside the unit circle (discrete) or in the right half plane (continuous).
    pub const UNSTABLE_MODEL: &str = "unstable_model";
    /// The steady-state (or integrating) gain from an input is negative.
    pub const NEGATIVE_GAIN: &str = "negative_gain";
    /// A parameter's standard error is at least its magnitude.
    pub const PARAMETERS_INSIGNIFICANT: &str = "parameters_insignificant";
    /// The frequency-domain cost J exceeds 100.
    pub const FIT_COST_POOR: &str = "fit_cost_poor";
    /// Coherence over the fit range is below its threshold.
    pub const LOW_COHERENCE: &str = "low_coherence";
    /// The validation window overlaps the estimation window: it is not validation.
    pub const VALIDATION_OVERLAPS_ESTIMATION: &str = "validation_overlaps_estimation";
    /// An input is held at its extreme (a saturated actuator or a stuck command).
    pub const WINDOW_INPUT_SATURATED: &str = "window_input_saturated";
    /// Output samples beyond a robust outlier bound.
    pub const WINDOW_OUTPUT_OUTLIERS: &str = "window_output_outliers";
    /// The log says the vehicle is on the ground (landed, disarmed).
    pub const WINDOW_NOT_AIRBORNE: &str = "window_not_airborne";
    /// Attitude beyond +-90 degrees, the vehicle inverted, or an impact.
    pub const WINDOW_EXTREME_ATTITUDE: &str = "window_extreme_attitude";
    /// The free-run simulation was not run or failed (the message says why).
    pub const SIMULATION_UNAVAILABLE: &str = "simulation_unavailable";
    /// The free-run simulation fits worse than the output's mean: the model drifts or is
    /// wrong (while the input does carry information, else `no_input_information`).
    pub const SIMULATION_POOR: &str = "simulation_poor";
}

/// One-step skill (percentage points) at or below which the input adds nothing.
pub const SKILL_MARGIN: f64 = 1.0;
/// Simulation skill (percentage points) at or below which the input adds nothing.
pub const SKILL_SIM_MARGIN: f64 = 5.0;

/// One reason a model is less than good, or a fact about the data the user should know.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reason {
    /// A stable code from [`code`] (plugins may add their own).
    pub code: String,
    /// What was found and what to do, for people.
    pub message: String,
    /// Start of the time range the reason is about (s from the log's origin), when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<f64>,
    /// End of that range (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<f64>,
}

impl Reason {
    /// A reason without a time range.
    pub fn new(code: &str, message: impl Into<String>) -> Self {
        Reason {
            code: code.to_string(),
            message: message.into(),
            start: None,
            end: None,
        }
    }

    /// A reason about the time range `start..end` (s).
    pub fn in_range(code: &str, message: impl Into<String>, start: f64, end: f64) -> Self {
        Reason {
            start: Some(start),
            end: Some(end),
            ..Reason::new(code, message)
        }
    }
}

/// How far a model can be trusted, best first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Reproduces held-out data well and nothing speaks against it.
    Good,
    /// Carries real input information; use with its reasons in mind.
    Usable,
    /// Little better than a baseline, or something speaks against it.
    Poor,
    /// No better than an input-free model, or fitted to data that are not flight.
    Useless,
}

impl Verdict {
    /// `good`, `usable`, `poor` or `useless`.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Good => "good",
            Verdict::Usable => "usable",
            Verdict::Poor => "poor",
            Verdict::Useless => "useless",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The verdict of a report and every reason behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    /// The verdict.
    pub verdict: Verdict,
    /// Why it is not better (empty for a good model without remarks).
    pub reasons: Vec<Reason>,
}

/// `v` with four significant digits, in scientific notation when it is very large or small.
fn sig(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.3e}")
    } else {
        let digits = if a == 0.0 {
            0
        } else {
            (3 - a.log10().floor() as i32).max(0) as usize
        };
        format!("{v:.digits$}")
    }
}

/// The frequency-domain cost above which a fit is poor (METHODS.md 6).
pub const COST_POOR: f64 = 100.0;
/// Coherence below which a frequency range does not support a fit (METHODS.md 6).
pub const COHERENCE_MIN: f64 = 0.6;

/// The best verdict a reason allows.
pub fn cap(code: &str) -> Option<Verdict> {
    use code::*;
    Some(match code {
        NO_INPUT_INFORMATION | WINDOW_NOT_AIRBORNE => Verdict::Useless,
        CLOSED_LOOP_SUSPECTED
        | UNSTABLE_MODEL
        | FIT_COST_POOR
        | LOW_COHERENCE
        | WINDOW_INPUT_SATURATED
        | WINDOW_OUTPUT_OUTLIERS
        | WINDOW_EXTREME_ATTITUDE
        | SIMULATION_UNAVAILABLE
        | SIMULATION_POOR => Verdict::Poor,
        NEGATIVE_GAIN | PARAMETERS_INSIGNIFICANT | VALIDATION_OVERLAPS_ESTIMATION => {
            Verdict::Usable
        }
        _ => return None,
    })
}

/// The gain of one input at DC, or its integrating gain when the model integrates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gain {
    /// The value.
    pub value: f64,
    /// True when it is the gain of an integrator (the model has a pole at DC).
    pub integrating: bool,
}

/// Coefficients of the lowest non-zero power, and how many zero powers precede it.
fn lowest(c: &[f64], tol: f64) -> Option<(usize, f64)> {
    c.iter()
        .rev()
        .enumerate()
        .find(|(_, v)| v.abs() > tol)
        .map(|(i, v)| (i, *v))
}

/// The DC (or integrating) gain of every input of `model`; `None` for an input whose gain is
/// not defined (a frequency response, a zero numerator).
pub fn dc_gains(model: &Model) -> Vec<Option<Gain>> {
    let continuous = |num: &[Vec<f64>], den: &[f64]| -> Vec<Option<Gain>> {
        let scale = den.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let Some((dz, dlow)) = lowest(den, 1e-12 * scale) else {
            return vec![None; num.len()];
        };
        num.iter()
            .map(|n| {
                let ns = n.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let (nz, nlow) = lowest(n, 1e-12 * ns)?;
                // Zeros at DC cancel poles at DC; a net zero at DC has no useful gain.
                (nz <= dz).then_some(())?;
                (nz == 0 || nz < dz).then_some(())?;
                Some(Gain {
                    value: nlow / dlow,
                    integrating: dz > nz,
                })
            })
            .collect()
    };
    match model {
        Model::Polynomial(p) => {
            let a1: f64 = p.a.iter().sum();
            let asum: f64 = p.a.iter().map(|v| v.abs()).sum();
            let da: f64 = p.a.iter().enumerate().map(|(i, v)| i as f64 * v).sum();
            p.b.iter()
                .map(|b| {
                    let b1: f64 = b.iter().sum();
                    if b.iter().all(|v| *v == 0.0) {
                        return None;
                    }
                    if a1.abs() > 1e-6 * asum {
                        Some(Gain {
                            value: b1 / a1,
                            integrating: false,
                        })
                    } else if da.abs() > 1e-12 {
                        Some(Gain {
                            value: b1 / -da,
                            integrating: true,
                        })
                    } else {
                        None
                    }
                })
                .collect()
        }
        Model::TransferFunction(tf) => continuous(&tf.num, &tf.den),
        Model::Physical(ph) => continuous(&ph.dynamics.num, &ph.dynamics.den),
        Model::FrequencyResponse(_) => Vec::new(),
    }
}

/// `|G_i(j w)|` of input `i` of a parametric model (delay ignored: it does not change the
/// magnitude).
fn magnitude(model: &Model, i: usize, w: f64) -> Option<f64> {
    use std::f64::consts::PI;
    let poly_at = |c: &[f64], re: f64, im: f64| {
        // c[0] + c[1] z + c[2] z^2 + ... with z = re + j im
        let (mut pr, mut pi) = (0.0, 0.0);
        for v in c.iter().rev() {
            let (nr, ni) = (pr * re - pi * im + v, pr * im + pi * re);
            pr = nr;
            pi = ni;
        }
        (pr * pr + pi * pi).sqrt()
    };
    match model {
        Model::Polynomial(p) => {
            let ts = p.sample_time;
            if !(w > 0.0 && w * ts < PI) {
                return None;
            }
            // z^-1 = exp(-j w ts)
            let (re, im) = ((w * ts).cos(), -(w * ts).sin());
            let b = p.b.get(i)?;
            Some(poly_at(b, re, im) / poly_at(&p.a, re, im))
        }
        Model::TransferFunction(_) | Model::Physical(_) => {
            let tf = match model {
                Model::TransferFunction(tf) => tf,
                Model::Physical(ph) => &ph.dynamics,
                _ => return None,
            };
            // Descending powers of s: reverse to ascending, evaluate at s = j w.
            let num: Vec<f64> = tf.num.get(i)?.iter().rev().copied().collect();
            let den: Vec<f64> = tf.den.iter().rev().copied().collect();
            Some(poly_at(&num, 0.0, w) / poly_at(&den, 0.0, w))
        }
        Model::FrequencyResponse(_) => None,
    }
}

/// [`dc_gains`] of a model whose poles are stable or integrating; none for an unstable model,
/// whose "DC gain" says nothing about its sign.
fn stable_gains(report: &FitReport, poles: &[Pole]) -> Vec<Option<Gain>> {
    let discrete = matches!(report.model, Model::Polynomial(_));
    let unstable = poles.iter().any(|p| {
        if discrete {
            p.abs() > 1.0 + 1e-9
        } else {
            p.re > 1e-6 * p.abs().max(1.0)
        }
    });
    if unstable {
        return Vec::new();
    }
    dc_gains(&report.model)
}

/// True for a channel that is a reference by its name, whose fit cannot suffer feedback bias
/// (nothing in the loop drives it): PX4 setpoint topics (`*_setpoint`, including
/// `manual_control_setpoint`, the sticks) and `input_rc`, ArduPilot desired values (fields
/// ending or starting with `Des`: `RATE/RDes`, `ATT/DesRoll`) and pilot inputs (`RCIN`),
/// MAVLink `RC_CHANNELS*` and `MANUAL_CONTROL`.
pub fn is_reference_channel(name: &str) -> bool {
    let (topic, field) = name.rsplit_once('/').unwrap_or(("", name));
    let topic = topic.split('[').next().unwrap_or(topic);
    let field = field.split('[').next().unwrap_or(field);
    topic.ends_with("_setpoint")
        || topic == "input_rc"
        || topic == "RCIN"
        || topic.starts_with("RC_CHANNELS")
        || topic == "MANUAL_CONTROL"
        || (field.len() > 3 && (field.ends_with("Des") || field.starts_with("Des")))
}

/// True when every channel named in every input expression is a reference
/// ([`is_reference_channel`]).
fn inputs_are_references(inputs: &[String]) -> bool {
    !inputs.is_empty()
        && inputs.iter().all(|e| {
            let names: Vec<&str> = e
                .split(['+', ' '])
                .flat_map(|t| t.split(" - "))
                .map(|t| {
                    t.rsplit('*')
                        .next()
                        .unwrap_or(t)
                        .trim()
                        .trim_start_matches('-')
                })
                .filter(|t| t.contains('/') || t.chars().any(char::is_alphabetic))
                .filter(|t| t.parse::<f64>().is_err())
                .collect();
            !names.is_empty() && names.iter().all(|n| is_reference_channel(n))
        })
}

/// The feedback signatures of a fitted model (see the module docs), as messages.
/// How far above its 95 % chi-square limit the statistic of the residuals' correlation with
/// future inputs must be (and above that with past inputs) to count as feedback: a margin
/// against misfits of strongly coloured inputs.
pub const FEEDBACK_FACTOR: f64 = 3.0;

fn feedback_signatures(report: &FitReport, poles: &[Pole]) -> Vec<String> {
    let model = &report.model;
    let mut out = Vec::new();
    let names = &report.data.inputs;
    let name = |i: usize| {
        names
            .get(i)
            .map_or_else(|| format!("input {i}"), |n| format!("`{n}`"))
    };
    for (i, g) in stable_gains(report, poles).iter().enumerate() {
        if let Some(g) = g
            && g.value < 0.0
        {
            out.push(format!(
                "the {} gain from {} is negative ({})",
                if g.integrating {
                    "integrating"
                } else {
                    "steady-state"
                },
                name(i),
                sig(g.value)
            ));
        }
    }
    if let Model::Polynomial(p) = model {
        for (i, b) in p.b.iter().enumerate() {
            let sum: f64 = b.iter().sum();
            let abs: f64 = b.iter().map(|v| v.abs()).sum();
            let top = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let pos = b.iter().filter(|v| **v > 0.25 * top).count();
            let neg = b.iter().filter(|v| **v < -0.25 * top).count();
            if pos > 0 && neg > 0 && sum.abs() < 0.25 * abs {
                out.push(format!(
                    "the numerator of {} changes sign and nearly cancels at DC (sum of b = \
                     {} against {} in magnitude): the shape of a controller's \
                     inverse, not of a plant",
                    name(i),
                    sig(sum),
                    sig(abs)
                ));
            }
        }
    }
    // Ljung's test for feedback: in open loop the residuals do not correlate with future
    // inputs; a controller makes the input answer the residual it sees.
    if let Some(rt) = &report.residuals {
        for (i, (r, bound)) in rt.crosscorr.iter().zip(&rt.crosscorr_bound_95).enumerate() {
            let lag = rt.max_lag;
            if r.len() != 2 * lag + 1 || lag == 0 || bound.is_nan() || *bound <= 0.0 {
                continue;
            }
            let var = (bound / 1.96).powi(2);
            let future: f64 = r[..lag].iter().map(|v| v * v).sum::<f64>() / var;
            let past: f64 = r[lag + 1..].iter().map(|v| v * v).sum::<f64>() / var;
            let limit = FEEDBACK_FACTOR * crate::metrics::chi2_95(lag);
            if future > limit && future > past {
                let peak = r[..lag].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                out.push(format!(
                    "the residuals correlate with future values of {} (peak {:.2}, statistic \
                     {:.0} against {:.0} for no feedback): the input answers the output noise",
                    name(i),
                    peak,
                    future,
                    limit
                ));
            }
        }
    }
    // The lowest frequency the window resolves: two periods in the window.
    let duration = (report.data.end - report.data.start).abs();
    if duration > 0.0 {
        let w0 = 2.0 * 2.0 * std::f64::consts::PI / duration;
        for i in 0..report.data.inputs.len() {
            if let (Some(a), Some(b)) = (magnitude(model, i, w0), magnitude(model, i, 2.0 * w0))
                && a.is_finite()
                && b.is_finite()
                && a > 0.0
                && b > a * 10f64.powf(3.0 / 20.0)
            {
                out.push(format!(
                    "the magnitude from {} rises by {:.1} dB per octave at {w0:.3} rad/s, the \
                     lowest frequency the window resolves, where a plant is flat or falling",
                    name(i),
                    20.0 * (b / a).log10()
                ));
            }
        }
    }
    out
}

/// Judges `report` (see the module docs): the base verdict from the judged window's metrics,
/// capped by every reason found by the estimator, the segment checks (`findings`) and here.
pub fn judge(report: &FitReport, poles: &[Pole], findings: Vec<Reason>) -> Quality {
    use code::*;
    let mut reasons: Vec<Reason> = report.diagnostics.findings.clone();
    reasons.extend(findings);
    let add = |reasons: &mut Vec<Reason>, r: Reason| {
        if !reasons.iter().any(|x| x.code == r.code) {
            reasons.push(r);
        }
    };
    let est = &report.metrics.estimation;
    let (window, judged) = match &report.metrics.validation {
        Some(v) => ("validation", v),
        None => ("estimation", est),
    };
    // Overlapping windows.
    if let Some(v) = &report.data.validation {
        let half = 0.5 * report.data.sample_time;
        if v.start < report.data.end - half && v.end > report.data.start + half {
            add(
                &mut reasons,
                Reason::new(
                    VALIDATION_OVERLAPS_ESTIMATION,
                    format!(
                        "the validation window {:.3}..{:.3} s overlaps the estimation window \
                         {:.3}..{:.3} s: data the fit saw are not validation; choose windows \
                         that do not overlap (--validate-start after --end)",
                        v.start, v.end, report.data.start, report.data.end
                    ),
                ),
            );
        }
    }
    // Input information against the baselines.
    let skill = judged.skill;
    let skill_sim = judged.skill_sim;
    let fit_sim = judged.fit_percent_sim;
    let no_info = match (skill_sim, skill) {
        (Some(ks), Some(k)) => ks <= SKILL_SIM_MARGIN && k <= SKILL_MARGIN,
        // Without a one-step predictor a simulation far worse than the mean says the model
        // drifts, not that the input is uninformative.
        (Some(ks), None) => ks <= SKILL_SIM_MARGIN && fit_sim.is_some_and(|f| f >= -20.0),
        (None, Some(k)) => k <= SKILL_MARGIN,
        (None, None) => false,
    };
    if !no_info && let Some(f) = fit_sim.filter(|f| *f < 0.0) {
        add(
            &mut reasons,
            Reason::new(
                SIMULATION_POOR,
                format!(
                    "on the {window} window the free-run simulation fits {f:.1} %, worse than \
                     the output's mean: the model drifts or is wrong; a plant identified in \
                     closed loop (near-integrating rate dynamics) is better checked in the \
                     frequency domain or on short windows"
                ),
            ),
        );
    }
    if no_info {
        let mut parts = Vec::new();
        if let (Some(f), Some(b)) = (judged.fit_percent_sim, judged.baseline_fit_percent_sim) {
            parts.push(format!(
                "its simulation fits {f:.1} % against {b:.1} % for the output's mean or the \
                 model with its inputs held constant"
            ));
        }
        if let (Some(b), Some(_)) = (judged.baseline_fit_percent, skill) {
            parts.push(format!(
                "its one-step prediction fits {:.1} % against {b:.1} % for an input-free AR \
                 model of the same order",
                judged.fit_percent
            ));
        }
        add(
            &mut reasons,
            Reason::new(
                NO_INPUT_INFORMATION,
                format!(
                    "on the {window} window the input adds nothing to an input-free model: {}; \
                     the data do not support a model of this input (choose a window where the \
                     input excites the output, or another input)",
                    parts.join(", and ")
                ),
            ),
        );
    }
    if judged.fit_percent_sim.is_none() && !matches!(report.model, Model::FrequencyResponse(_)) {
        let why = judged
            .simulation
            .clone()
            .unwrap_or_else(|| "the model was not simulated".into());
        add(
            &mut reasons,
            Reason::new(SIMULATION_UNAVAILABLE, format!("{window} window: {why}")),
        );
    }
    // Stability.
    let discrete = matches!(report.model, Model::Polynomial(_));
    let unstable: Vec<&Pole> = poles
        .iter()
        .filter(|p| {
            if discrete {
                p.abs() > 1.0 + 1e-9
            } else {
                p.re > 1e-6 * p.abs().max(1.0)
            }
        })
        .collect();
    if let Some(p) = unstable.first() {
        add(
            &mut reasons,
            Reason::new(
                UNSTABLE_MODEL,
                format!(
                    "the model is unstable: {} pole(s) {}, e.g. {:.4}{:+.4}i; a drone's \
                     open-loop rate dynamics are stable or integrating, so an unstable fit \
                     usually means too little excitation, feedback or the wrong orders",
                    unstable.len(),
                    if discrete {
                        "outside the unit circle"
                    } else {
                        "in the right half plane"
                    },
                    p.re,
                    p.im
                ),
            ),
        );
    }
    // Feedback signatures, when no reference took the feedback out.
    if report.data.reference.is_none() && !inputs_are_references(&report.data.inputs) {
        let sig = feedback_signatures(report, poles);
        if !sig.is_empty() {
            add(
                &mut reasons,
                Reason::new(
                    CLOSED_LOOP_SUSPECTED,
                    format!(
                        "the fit looks like feedback, not a plant: {}; in closed loop the \
                         controller correlates the input with the noise and a fit from the \
                         input alone is biased towards the controller's inverse; pass the \
                         loop's reference (rate or attitude target, pilot stick) with \
                         --reference",
                        sig.join("; ")
                    ),
                ),
            );
        }
    }
    for (i, g) in stable_gains(report, poles).iter().enumerate() {
        if let Some(g) = g
            && g.value < 0.0
        {
            let name = report.data.inputs.get(i).cloned().unwrap_or_default();
            add(
                &mut reasons,
                Reason::new(
                    NEGATIVE_GAIN,
                    format!(
                        "the {} gain from `{name}` is {}: negative; if the sign convention \
                         of input and output really differ, negate the input expression \
                         (`-1*{name}`), otherwise this is the signature of feedback",
                        if g.integrating {
                            "integrating"
                        } else {
                            "steady-state"
                        },
                        sig(g.value)
                    ),
                ),
            );
        }
    }
    // Parameter significance.
    let weak: Vec<&str> = report
        .parameters
        .iter()
        .filter(|p| p.std.is_some_and(|s| s.is_finite() && s >= p.value.abs()))
        .map(|p| p.name.as_str())
        .collect();
    if !weak.is_empty() {
        let shown: Vec<&str> = weak.iter().take(6).copied().collect();
        add(
            &mut reasons,
            Reason::new(
                PARAMETERS_INSIGNIFICANT,
                format!(
                    "{} of {} parameters have a standard error at least their magnitude ({}{}): \
                     the data do not determine them; lower the orders or excite more",
                    weak.len(),
                    report.parameters.len(),
                    shown.join(", "),
                    if weak.len() > shown.len() {
                        ", ..."
                    } else {
                        ""
                    }
                ),
            ),
        );
    }
    // Frequency-domain figures, when the estimator gave them and did not judge them itself.
    if let Some(j) = est.extra.get("cost").and_then(serde_json::Value::as_f64)
        && j > COST_POOR
    {
        add(
            &mut reasons,
            Reason::new(
                FIT_COST_POOR,
                format!("the frequency-domain cost J = {j:.1} exceeds {COST_POOR}"),
            ),
        );
    }
    if let Some(c) = est
        .extra
        .get("coherence_mean")
        .and_then(serde_json::Value::as_f64)
        && c < COHERENCE_MIN
    {
        add(
            &mut reasons,
            Reason::new(
                LOW_COHERENCE,
                format!(
                    "the mean coherence over the fit range is {c:.2}, below {COHERENCE_MIN}: \
                     the output there is mostly not explained by the input"
                ),
            ),
        );
    }
    // Base verdict from the judged window, then the caps.
    let base = match (judged.fit_percent_sim, skill_sim) {
        (Some(s), Some(k)) if s >= 50.0 && k >= 25.0 => Verdict::Good,
        (Some(s), Some(k)) if s >= 20.0 && k >= 10.0 => Verdict::Usable,
        _ => Verdict::Poor,
    };
    let verdict = reasons
        .iter()
        .filter_map(|r| cap(&r.code))
        .fold(base, Verdict::max);
    Quality { verdict, reasons }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setpoints_and_sticks_are_references_by_name_and_motor_commands_are_not() {
        for n in [
            "RATE/RDes",
            "ATT/DesRoll",
            "RCIN/C1",
            "vehicle_rates_setpoint/roll",
            "vehicle_rates_setpoint[0]/roll",
            "manual_control_setpoint/y",
            "RC_CHANNELS/chan1_raw",
        ] {
            assert!(is_reference_channel(n), "{n}");
        }
        for n in [
            "RCOU/Ch1",
            "IMU/GyrX",
            "actuator_controls_0/control[0]",
            "RATE/R",
            "u",
        ] {
            assert!(!is_reference_channel(n), "{n}");
        }
        assert!(inputs_are_references(&["RATE/RDes".into()]));
        assert!(inputs_are_references(&["0.5*RCIN/C1 - 750".into()]));
        assert!(!inputs_are_references(&[
            "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4".into()
        ]));
    }
}
