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

fn evaluate(model: &Model, ds: &Dataset, d: usize) -> Result<Option<Evaluated>> {
    let ts = ds.sample_time;
    let Some(yp) = sim::predict(model, &ds.inputs, &ds.output, ts)? else {
        return Ok(None);
    };
    let ys = sim::simulate(model, &ds.inputs, &ds.output, ts)?;
    let k0 = match model {
        Model::Polynomial(p) => p.k0(),
        _ => 0,
    };
    if ds.len() <= k0 + 1 {
        return Err(Error::data(format!(
            "{} samples are too few to evaluate a model that needs {k0} samples of history",
            ds.len()
        )));
    }
    let metrics = metrics::compute(&ds.output, &yp, ys.as_deref(), k0, d);
    let e: Vec<f64> = ds.output.iter().zip(&yp).map(|(a, b)| a - b).collect();
    let residuals = metrics::residual_tests(&e, &ds.inputs, k0, RESIDUAL_MAX_LAG);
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
