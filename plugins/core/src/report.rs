//! The fit report: DESIGN.md's `--json` shape, assembled from a [`FittedModel`] and the
//! estimation (and optional validation) datasets. The CLI and the server both use it, so a
//! local fit and a server job print the same thing.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::baseline::ArBaseline;
use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::metrics::{self, Metrics, ResidualTests};
use crate::model::{Diagnostics, FittedModel, Model, Parameter, Pole};
use crate::poles;
use crate::quality::{Quality, Reason};
use crate::sim;

/// Lags of the residual tests (METHODS.md 5).
pub const RESIDUAL_MAX_LAG: usize = 25;
/// At most this many points per plot series.
pub const MAX_SERIES_POINTS: usize = 2000;

/// Which samples and channels a fit used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataSummary {
    /// Samples in the estimation window.
    pub samples: usize,
    /// Grid period (s).
    pub sample_time: f64,
    /// Window start (s).
    pub start: f64,
    /// Window end (s).
    pub end: f64,
    /// Input channels or expressions.
    pub inputs: Vec<String>,
    /// Output channel or expression.
    pub output: String,
    /// The closed loop's reference, when the fit used one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
    /// Number of segments, present only when the data were split at gaps into more than one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segments: Option<usize>,
    /// Validation window, when one was given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation: Option<ValidationSummary>,
    /// Units of the output and inputs where the log states them (an expression has its
    /// channels' unit when they all share one); absent when none is known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<Units>,
}

/// Units of a fit's signals ([`DataSummary::units`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Units {
    /// The output's unit.
    pub output: Option<String>,
    /// Each input's unit, in input order.
    pub inputs: Vec<Option<String>>,
}

/// The validation window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationSummary {
    /// Samples.
    pub samples: usize,
    /// Start (s).
    pub start: f64,
    /// End (s).
    pub end: f64,
}

/// Metrics on both segments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentMetrics {
    /// On the estimation window.
    pub estimation: Metrics,
    /// On the validation window, when given.
    pub validation: Option<Metrics>,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Estimator id.
    pub estimator: String,
    /// Estimator version.
    pub estimator_version: u32,
    /// Data used.
    pub data: DataSummary,
    /// The model.
    pub model: Model,
    /// Parameters with standard errors.
    pub parameters: Vec<Parameter>,
    /// Metrics.
    pub metrics: SegmentMetrics,
    /// Residual tests on the estimation window (`None` for models without a time-domain
    /// predictor).
    pub residuals: Option<ResidualTests>,
    /// Diagnostics.
    pub diagnostics: Diagnostics,
    /// How far the model can be trusted and why ([`crate::quality`]); `None` only in reports
    /// stored before verdicts existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<Quality>,
    /// Plot-ready series.
    pub series: BTreeMap<String, serde_json::Value>,
}

struct Evaluated {
    metrics: Metrics,
    residuals: Option<ResidualTests>,
    series: serde_json::Value,
}

fn decimate(x: &[f64], step: usize) -> Vec<f64> {
    x.iter().step_by(step).copied().collect()
}

/// Per-segment metrics of a dataset split at gaps (`metrics.<window>.segments`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentFit {
    /// Time of the segment's first sample (s).
    pub start: f64,
    /// Time of its last sample (s).
    pub end: f64,
    /// Samples the metrics are computed over (the segment's length less the model's history).
    pub samples: usize,
    /// MATLAB `compare` fit of the one-step prediction on the segment, percent (`None` when
    /// the segment is too short for the model's history).
    pub fit_percent: Option<f64>,
    /// The same for the free-run simulation.
    pub fit_percent_sim: Option<f64>,
}

/// `x` restricted to `rows`, concatenated.
fn gather(x: &[f64], rows: &[std::ops::Range<usize>]) -> Vec<f64> {
    rows.iter()
        .flat_map(|r| x[r.clone()].iter().copied())
        .collect()
}

/// What is known before evaluating a window: whether to simulate at all, and the baseline.
struct Plan<'a> {
    /// Why the model is not simulated (it diverges, or its frequency-domain cost is poor).
    skip_simulation: Option<String>,
    /// The input-free AR model fitted on the estimation window.
    baseline: Option<&'a ArBaseline>,
    /// Number of parameters (for the information criteria).
    d: usize,
}

/// Runs `f` on every segment of `ds` and concatenates the results; `Ok(None)` as soon as one
/// segment gives none.
fn per_segment(
    ds: &Dataset,
    mut f: impl FnMut(&[Vec<f64>], &[f64]) -> Result<Option<Vec<f64>>>,
) -> Result<Option<Vec<f64>>> {
    if ds.segments().len() <= 1 {
        return f(&ds.inputs, &ds.output);
    }
    let mut out = Vec::with_capacity(ds.len());
    for seg in ds.segments() {
        let r = seg.rows();
        let u: Vec<Vec<f64>> = ds.inputs.iter().map(|u| u[r.clone()].to_vec()).collect();
        match f(&u, &ds.output[r])? {
            Some(v) => out.extend(v),
            None => return Ok(None),
        }
    }
    Ok(Some(out))
}

/// Inputs replaced by their means (the baseline's "input-free" response: the operating point
/// without its variation).
fn held_at_mean(inputs: &[Vec<f64>]) -> Vec<Vec<f64>> {
    inputs
        .iter()
        .map(|u| {
            let m = u.iter().sum::<f64>() / u.len().max(1) as f64;
            vec![m; u.len()]
        })
        .collect()
}

fn evaluate(model: &Model, ds: &Dataset, plan: &Plan<'_>) -> Result<Option<Evaluated>> {
    let ts = ds.sample_time;
    if matches!(model, Model::FrequencyResponse(_)) {
        return Ok(None);
    }
    let polynomial = matches!(model, Model::Polynomial(_));
    // Free-run simulation under the initial-condition rule, unless the plan says why not; a
    // failure is recorded, never fatal.
    let mut sim_note = plan.skip_simulation.clone();
    let ys = match &sim_note {
        Some(_) => None,
        None => match per_segment(ds, |u, y| sim::simulate(model, u, y, ts)) {
            Ok(v) => v,
            Err(e) => {
                sim_note = Some(format!("the simulation failed: {e}"));
                None
            }
        },
    };
    // One-step prediction: the noise model's predictor for polynomial models, the simulation
    // for the others.
    let yp = if polynomial {
        per_segment(ds, |u, y| sim::predict(model, u, y, ts))?
    } else {
        ys.clone()
    };
    let k0 = match model {
        Model::Polynomial(p) => p.k0(),
        _ => 0,
    };
    let rows = ds.rows_with_history(k0);
    let usable: usize = rows.iter().map(|r| r.len()).sum();
    if usable <= 1 {
        return Err(Error::data(format!(
            "{} samples are too few to evaluate a model that needs {k0} samples of history{}",
            ds.len(),
            if ds.segments().len() > 1 {
                " in every segment"
            } else {
                ""
            }
        )));
    }
    let y = gather(&ds.output, &rows);
    let (mut metrics, residuals) = match &yp {
        Some(yp) => {
            let p = gather(yp, &rows);
            let metrics = metrics::compute(&y, &p, None, 0, plan.d);
            let e: Vec<f64> = y.iter().zip(&p).map(|(a, b)| a - b).collect();
            let u: Vec<Vec<f64>> = ds.inputs.iter().map(|u| gather(u, &rows)).collect();
            let residuals = metrics::residual_tests(&e, &u, 0, RESIDUAL_MAX_LAG);
            (metrics, Some(residuals))
        }
        None => (
            Metrics {
                samples: usable,
                sse: f64::NAN,
                r2: f64::NAN,
                fit_percent: f64::NAN,
                mse: f64::NAN,
                aic: f64::NAN,
                fpe: f64::NAN,
                bic: f64::NAN,
                ..Metrics::default()
            },
            None,
        ),
    };
    // The simulation is scored after each segment's initial-state prefix.
    let prefix = |len: usize| sim::initial_state_samples(model, len);
    let sim_rows: Vec<std::ops::Range<usize>> = ds
        .segments()
        .iter()
        .filter(|s| s.len > prefix(s.len))
        .map(|s| s.start + prefix(s.len)..s.end())
        .collect();
    let ysim_meas = gather(&ds.output, &sim_rows);
    if let Some(ys) = &ys {
        let f = metrics::sim_fit(&ysim_meas, &gather(ys, &sim_rows));
        metrics.fit_percent_sim = Some(f.fit_percent);
        metrics.j_rms = Some(f.j_rms);
        metrics.tic = Some(f.tic);
        metrics.initial_state_samples = ds.segments().first().map(|s| prefix(s.len));
        // Baseline: the model's own response with every input held at its mean.
        let held = per_segment(ds, |u, y| sim::simulate(model, &held_at_mean(u), y, ts))
            .ok()
            .flatten();
        let base = held
            .map(|h| metrics::fit_percent(&ysim_meas, &gather(&h, &sim_rows)))
            .filter(|v| v.is_finite())
            .map_or(0.0, |v| v.max(0.0));
        metrics.baseline_fit_percent_sim = Some(base);
        metrics.skill_sim = Some(f.fit_percent - base).filter(|v| v.is_finite());
    }
    metrics.simulation = sim_note;
    if let Some(b) = plan.baseline {
        let hist = ds.rows_with_history(k0.max(b.order()));
        let pred = per_segment(ds, |_, y| Ok(Some(b.predict(y))))?;
        if let Some(pred) = pred {
            let fit = metrics::fit_percent(&gather(&ds.output, &hist), &gather(&pred, &hist));
            if fit.is_finite() {
                metrics.baseline_fit_percent = Some(fit);
                if polynomial && yp.is_some() {
                    metrics.skill = Some(metrics.fit_percent - fit).filter(|v| v.is_finite());
                }
            }
        }
    }
    if ds.segments().len() > 1 {
        let per: Vec<SegmentFit> = ds
            .segments()
            .iter()
            .map(|seg| {
                let r = seg.rows();
                let pre = prefix(seg.len);
                let m = match &yp {
                    Some(yp) if seg.len > k0 + 1 => Some(metrics::compute(
                        &ds.output[r.clone()],
                        &yp[r.clone()],
                        None,
                        k0,
                        plan.d,
                    )),
                    _ => None,
                };
                let sim = ys.as_deref().filter(|_| seg.len > pre + 1).map(|s| {
                    metrics::fit_percent(
                        &ds.output[seg.start + pre..seg.end()],
                        &s[seg.start + pre..seg.end()],
                    )
                });
                SegmentFit {
                    start: ds.time(seg.start),
                    end: ds.time(seg.end() - 1),
                    samples: m.as_ref().map_or(0, |m| m.samples),
                    fit_percent: m.as_ref().map(|m| m.fit_percent),
                    fit_percent_sim: sim,
                }
            })
            .collect();
        metrics.extra.insert(
            "segments".into(),
            serde_json::to_value(&per).unwrap_or(serde_json::Value::Null),
        );
    }
    let step = ds.len().div_ceil(MAX_SERIES_POINTS).max(1);
    let t: Vec<f64> = (0..ds.len()).step_by(step).map(|k| ds.time(k)).collect();
    let series = serde_json::json!({
        "t": t,
        "measured": decimate(&ds.output, step),
        "predicted": yp.as_deref().map(|p| decimate(p, step)),
        "simulated": ys.as_deref().map(|s| decimate(s, step)),
    });
    Ok(Some(Evaluated {
        metrics,
        residuals,
        series,
    }))
}

/// Why a model must not be simulated over `n` samples, if it must not: a pole whose growth
/// over the window exceeds [`MAX_SIMULATION_GROWTH`].
fn divergence(model: &Model, poles: &[Pole], n: usize, ts: f64) -> Option<String> {
    let discrete = matches!(model, Model::Polynomial(_));
    let growth = |p: &Pole| {
        if discrete {
            p.abs().ln() * n as f64
        } else {
            p.re * ts * n as f64
        }
    };
    let worst = poles
        .iter()
        .filter(|p| p.re.is_finite() && p.im.is_finite())
        .max_by(|a, b| growth(a).total_cmp(&growth(b)))?;
    let g = growth(worst);
    (g > MAX_SIMULATION_GROWTH.ln()).then(|| {
        format!(
            "not simulated: the model is unstable (pole at {:.4}{:+.4}i) and a free-run \
             simulation would grow by a factor of 1e{:.0} over the {n} samples of the window",
            worst.re,
            worst.im,
            g / std::f64::consts::LN_10
        )
    })
}

/// A free-run simulation is skipped when an unstable pole would grow by more than this factor
/// over the window: its fit would only measure the divergence.
pub const MAX_SIMULATION_GROWTH: f64 = 10.0;

/// The poles core judges stability by: the estimator's, or the model's own when it gave none.
fn model_poles(model: &Model, diagnostics: &Diagnostics) -> Vec<Pole> {
    if !diagnostics.poles.is_empty() {
        return diagnostics.poles.clone();
    }
    match model {
        Model::Polynomial(p) => poles::discrete_poles(&p.a, p.sample_time),
        Model::TransferFunction(tf) => poles::continuous_poles(&tf.den),
        Model::Physical(ph) => poles::continuous_poles(&ph.dynamics.den),
        Model::FrequencyResponse(_) => Vec::new(),
    }
}

impl FitReport {
    /// Computes metrics and residual tests of `fitted` on `est` and, when given, on `val`,
    /// and judges its quality (see [`crate::quality`]).
    pub fn assemble(fitted: FittedModel, est: &Dataset, val: Option<&Dataset>) -> Result<Self> {
        FitReport::assemble_with_findings(fitted, est, val, Vec::new())
    }

    /// [`FitReport::assemble`] with reasons found before the fit (the flight-segment checks of
    /// the data) added to the quality judgement.
    pub fn assemble_with_findings(
        fitted: FittedModel,
        est: &Dataset,
        val: Option<&Dataset>,
        findings: Vec<Reason>,
    ) -> Result<Self> {
        let d = fitted.parameters.len();
        let mut series = fitted.series;
        let mut diagnostics = fitted.diagnostics;
        // Estimator-specific metrics (e.g. NAVFIT cost) ride in the diagnostics extras under
        // `metrics.estimation`: move them where DESIGN.md puts them.
        let est_extra = match diagnostics.extra.remove("metrics") {
            Some(serde_json::Value::Object(extra)) => extra,
            _ => serde_json::Map::new(),
        };
        let cost = est_extra.get("cost").and_then(serde_json::Value::as_f64);
        let poles = model_poles(&fitted.model, &diagnostics);
        let longest = est.len().max(val.map_or(0, Dataset::len));
        let skip_simulation = match cost {
            Some(j) if j > crate::quality::COST_POOR => Some(format!(
                "not simulated: the frequency-domain cost J = {j:.1} exceeds {}, so the \
                 transfer function does not describe the measured response",
                crate::quality::COST_POOR
            )),
            _ => divergence(&fitted.model, &poles, longest, est.sample_time),
        };
        // The baseline has the model's output order (at least 1).
        let order = match &fitted.model {
            Model::Polynomial(p) => p.na(),
            m => sim::model_states(m),
        }
        .max(1);
        let baseline = ArBaseline::fit(est, order);
        let plan = Plan {
            skip_simulation,
            baseline: baseline.as_ref(),
            d,
        };
        let (mut est_metrics, residuals) = match evaluate(&fitted.model, est, &plan)? {
            Some(ev) => {
                series.insert("fit_estimation".into(), ev.series);
                (ev.metrics, ev.residuals)
            }
            None => (Metrics::default(), None),
        };
        let validation = match val {
            Some(v) => evaluate(&fitted.model, v, &plan)?.map(|ev| {
                series.insert("fit_validation".into(), ev.series);
                ev.metrics
            }),
            None => None,
        };
        est_metrics.extra.extend(est_extra);
        // How the data were built (pieces dropped between gaps) is part of what the user
        // should know about the fit.
        diagnostics.warnings.extend(est.warnings().iter().cloned());
        if let Some(v) = val {
            diagnostics.warnings.extend(
                v.warnings()
                    .iter()
                    .map(|w| format!("validation window: {w}")),
            );
        }
        let segments = |ds: &Dataset| (ds.segments().len() > 1).then_some(ds.segments().len());
        let mut report = FitReport {
            estimator: fitted.estimator,
            estimator_version: fitted.estimator_version,
            data: DataSummary {
                samples: est.len(),
                sample_time: est.sample_time,
                start: est.start,
                end: est.end(),
                inputs: est.input_names.clone(),
                output: est.output_name.clone(),
                reference: est.reference_name.clone(),
                segments: segments(est),
                validation: val.map(|v| ValidationSummary {
                    samples: v.len(),
                    start: v.start,
                    end: v.end(),
                }),
                units: None,
            },
            model: fitted.model,
            parameters: fitted.parameters,
            metrics: SegmentMetrics {
                estimation: est_metrics,
                validation,
            },
            residuals,
            diagnostics,
            quality: None,
            series,
        };
        report.quality = Some(crate::quality::judge(&report, &poles, findings));
        Ok(report)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::model::Polynomial;
    use crate::signal::Rng;

    /// y(k) = 0.8 y(k-1) + 0.5 u(k-1), noise-free, from y(0) = y0.
    fn run(seed: u64, n: usize, y0: f64) -> Dataset {
        let mut rng = Rng::new(seed);
        let u = rng.prbs(n, 1.0, 2);
        let mut y = vec![y0; n];
        for k in 1..n {
            y[k] = 0.8 * y[k - 1] + 0.5 * u[k - 1];
        }
        Dataset::new(0.1, vec![u], y, vec!["u".into()], "y".into()).unwrap()
    }

    fn fitted() -> FittedModel {
        FittedModel {
            estimator: "test".into(),
            estimator_version: 1,
            model: Model::Polynomial(Polynomial {
                sample_time: 0.1,
                a: vec![1.0, -0.8],
                b: vec![vec![0.0, 0.5]],
                c: vec![1.0],
                nk: vec![1],
            }),
            parameters: Vec::new(),
            diagnostics: Diagnostics::default(),
            series: BTreeMap::new(),
        }
    }

    #[test]
    fn one_segment_report_has_no_segment_fields() {
        let ds = run(1, 300, 0.0);
        let r = FitReport::assemble(fitted(), &ds, None).unwrap();
        let v = serde_json::to_value(&r).unwrap();
        assert!(v["data"].get("segments").is_none(), "{}", v["data"]);
        assert!(v["metrics"]["estimation"].get("segments").is_none());
        assert!((r.metrics.estimation.fit_percent - 100.0).abs() < 1e-9);
    }

    #[test]
    fn each_segment_is_simulated_from_its_own_initial_conditions() {
        let a = run(1, 300, 0.0);
        let mut b = run(2, 200, 40.0);
        b.start = 100.0;
        let ds = Dataset::concat(&[a, b]).unwrap();
        let r = FitReport::assemble(fitted(), &ds, None).unwrap();
        // The second run starts far from the first run's final state: only a simulation
        // restarted at the boundary follows it exactly.
        let sim = r.metrics.estimation.fit_percent_sim.unwrap();
        assert!((sim - 100.0).abs() < 1e-9, "{sim}");
        assert_eq!(r.metrics.estimation.samples, 299 + 199);
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(v["data"]["segments"], 2);
        let segs = v["metrics"]["estimation"]["segments"].as_array().unwrap();
        assert_eq!(segs.len(), 2);
        assert_eq!(segs[1]["samples"], 199);
        assert!((segs[1]["start"].as_f64().unwrap() - 100.0).abs() < 1e-12);
        assert!((segs[1]["end"].as_f64().unwrap() - 119.9).abs() < 1e-9);
        assert!((segs[0]["fit_percent_sim"].as_f64().unwrap() - 100.0).abs() < 1e-9);
        // One simulation across the boundary would carry the first run's state into the
        // second and miss its start at y = 40.
        let whole = sim::simulate_polynomial(
            match &r.model {
                Model::Polynomial(p) => p,
                _ => unreachable!(),
            },
            &ds.inputs,
            &ds.output,
        );
        assert!((whole[300] - ds.output[300]).abs() > 10.0);
    }
}
