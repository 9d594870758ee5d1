//! The fit report: DESIGN.md's `--json` shape, assembled from a [`FittedModel`] and the
//! estimation (and optional validation) datasets. The CLI and the server both use it, so a
//! local fit and a server job print the same thing.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::metrics::{self, Metrics, ResidualTests};
use crate::model::{Diagnostics, FittedModel, Model, Parameter};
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
    /// Number of segments, present only when the data were split at gaps into more than one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segments: Option<usize>,
    /// Validation window, when one was given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation: Option<ValidationSummary>,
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
    /// Plot-ready series.
    pub series: BTreeMap<String, serde_json::Value>,
}

struct Evaluated {
    metrics: Metrics,
    residuals: ResidualTests,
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

/// One-step prediction and free-run simulation (`None` for a model that cannot be simulated).
type Predicted = (Vec<f64>, Option<Vec<f64>>);

/// Prediction and simulation of `model` on `ds`, each segment from its own initial
/// conditions (a simulation never runs across a gap). `None` without a time-domain predictor.
fn predict_and_simulate(model: &Model, ds: &Dataset) -> Result<Option<Predicted>> {
    let ts = ds.sample_time;
    if ds.segments().len() <= 1 {
        let Some(yp) = sim::predict(model, &ds.inputs, &ds.output, ts)? else {
            return Ok(None);
        };
        let ys = sim::simulate(model, &ds.inputs, &ds.output, ts)?;
        return Ok(Some((yp, ys)));
    }
    let mut yp = Vec::with_capacity(ds.len());
    let mut ys = Some(Vec::with_capacity(ds.len()));
    for seg in ds.segments() {
        let r = seg.rows();
        let u: Vec<Vec<f64>> = ds.inputs.iter().map(|u| u[r.clone()].to_vec()).collect();
        let y = &ds.output[r];
        let Some(p) = sim::predict(model, &u, y, ts)? else {
            return Ok(None);
        };
        yp.extend(p);
        match (sim::simulate(model, &u, y, ts)?, ys.as_mut()) {
            (Some(s), Some(acc)) => acc.extend(s),
            _ => ys = None,
        }
    }
    Ok(Some((yp, ys)))
}

/// `x` restricted to `rows`, concatenated.
fn gather(x: &[f64], rows: &[std::ops::Range<usize>]) -> Vec<f64> {
    rows.iter()
        .flat_map(|r| x[r.clone()].iter().copied())
        .collect()
}

fn evaluate(model: &Model, ds: &Dataset, d: usize) -> Result<Option<Evaluated>> {
    let Some((yp, ys)) = predict_and_simulate(model, ds)? else {
        return Ok(None);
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
    let (mut metrics, residuals) = if ds.segments().len() <= 1 {
        let metrics = metrics::compute(&ds.output, &yp, ys.as_deref(), k0, d);
        let e: Vec<f64> = ds.output.iter().zip(&yp).map(|(a, b)| a - b).collect();
        let residuals = metrics::residual_tests(&e, &ds.inputs, k0, RESIDUAL_MAX_LAG);
        (metrics, residuals)
    } else {
        // Every segment's first k0 samples are initial conditions, not predictions: the
        // metrics and residual tests run over the other samples of all segments together.
        let y = gather(&ds.output, &rows);
        let p = gather(&yp, &rows);
        let s = ys.as_deref().map(|s| gather(s, &rows));
        let metrics = metrics::compute(&y, &p, s.as_deref(), 0, d);
        let e: Vec<f64> = y.iter().zip(&p).map(|(a, b)| a - b).collect();
        let u: Vec<Vec<f64>> = ds.inputs.iter().map(|u| gather(u, &rows)).collect();
        let residuals = metrics::residual_tests(&e, &u, 0, RESIDUAL_MAX_LAG);
        (metrics, residuals)
    };
    if ds.segments().len() > 1 {
        let per: Vec<SegmentFit> = ds
            .segments()
            .iter()
            .map(|seg| {
                let r = seg.rows();
                let m = (seg.len > k0 + 1).then(|| {
                    metrics::compute(
                        &ds.output[r.clone()],
                        &yp[r.clone()],
                        ys.as_deref().map(|s| &s[r.clone()]),
                        k0,
                        d,
                    )
                });
                SegmentFit {
                    start: ds.time(seg.start),
                    end: ds.time(seg.end() - 1),
                    samples: m.as_ref().map_or(0, |m| m.samples),
                    fit_percent: m.as_ref().map(|m| m.fit_percent),
                    fit_percent_sim: m.as_ref().and_then(|m| m.fit_percent_sim),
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
        "predicted": decimate(&yp, step),
        "simulated": ys.as_deref().map(|s| decimate(s, step)),
    });
    Ok(Some(Evaluated {
        metrics,
        residuals,
        series,
    }))
}

impl FitReport {
    /// Computes metrics and residual tests of `fitted` on `est` and, when given, on `val`.
    pub fn assemble(fitted: FittedModel, est: &Dataset, val: Option<&Dataset>) -> Result<Self> {
        let d = fitted.parameters.len();
        let mut series = fitted.series;
        let (est_metrics, residuals) = match evaluate(&fitted.model, est, d)? {
            Some(ev) => {
                series.insert("fit_estimation".into(), ev.series);
                (ev.metrics, Some(ev.residuals))
            }
            None => (Metrics::default(), None),
        };
        let validation = match val {
            Some(v) => evaluate(&fitted.model, v, d)?.map(|ev| {
                series.insert("fit_validation".into(), ev.series);
                ev.metrics
            }),
            None => None,
        };
        let mut est_metrics = est_metrics;
        // Estimator-specific metrics (e.g. NAVFIT cost) ride in the diagnostics extras under
        // `metrics.estimation`: move them where DESIGN.md puts them.
        let mut diagnostics = fitted.diagnostics;
        if let Some(serde_json::Value::Object(extra)) = diagnostics.extra.remove("metrics") {
            est_metrics.extra.extend(extra);
        }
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
        Ok(FitReport {
            estimator: fitted.estimator,
            estimator_version: fitted.estimator_version,
            data: DataSummary {
                samples: est.len(),
                sample_time: est.sample_time,
                start: est.start,
                end: est.end(),
                inputs: est.input_names.clone(),
                output: est.output_name.clone(),
                segments: segments(est),
                validation: val.map(|v| ValidationSummary {
                    samples: v.len(),
                    start: v.start,
                    end: v.end(),
                }),
            },
            model: fitted.model,
            parameters: fitted.parameters,
            metrics: SegmentMetrics {
                estimation: est_metrics,
                validation,
            },
            residuals,
            diagnostics,
            series,
        })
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
