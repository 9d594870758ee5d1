//! `sysid-plot`: SVG pictures of a fit report, for the CLI's `--plot FILE.svg`, the HTTP API's
//! `/api/v1/models/{id}/plots/{kind}.svg` and the fleet web page.
//!
//! What it is: five plots drawn with plotters' SVG backend, from what a [`FitReport`] carries
//! (its `series`, residual tests and model), each a self-contained `<svg>` document with a
//! title, labelled axes with units and a legend, readable at 800x600:
//!
//! | kind | shows | needs |
//! |---|---|---|
//! | `fit` | measured, simulated and one-step predicted output over time, estimation and validation windows | `series.fit_estimation` (every model with a time-domain predictor) |
//! | `bode` | magnitude (dB) and phase (deg) against frequency (rad/s, log axis), coherence beneath; the fitted model over the measured response | any model; `series.frequency_response*` for the measured part |
//! | `trajectories` | parameter estimates against time | `series.trajectories` (cia) |
//! | `residuals` | residual autocorrelation and cross-correlation with each input, with the 95 % bands | `residuals` (the report's residual tests) |
//! | `history` | a parameter across model versions with its standard error | [`history_plot`] with the versions' values |
//! | channel | one logged channel over time | [`channel_plot`] with its samples |
//!
//! What it is not: no raster output, no fonts (the SVG names `sans-serif` and the viewer draws
//! the text; text widths are estimated for layout), no computation of fits: a report without a
//! series gives [`PlotError::NoSeries`] saying what is missing.

mod bode;
mod draw;
mod fit;
mod history;
mod residuals;
mod series;
mod trajectories;

use std::fmt;
use std::str::FromStr;

use sysid_core::FitReport;

/// The plots this crate draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlotKind {
    /// Measured vs simulated and predicted output.
    Fit,
    /// Bode magnitude and phase with coherence.
    Bode,
    /// CIA parameter trajectories.
    Trajectories,
    /// Residual auto- and cross-correlation.
    Residuals,
    /// A parameter across model versions.
    History,
}

impl PlotKind {
    /// Every kind, in the order the docs list them.
    pub const ALL: [PlotKind; 5] = [
        PlotKind::Fit,
        PlotKind::Bode,
        PlotKind::Trajectories,
        PlotKind::Residuals,
        PlotKind::History,
    ];

    /// `fit|bode|trajectories|residuals|history` (case-insensitive, a trailing `.svg` allowed).
    pub fn parse(s: &str) -> Result<PlotKind, PlotError> {
        let k = s.trim().to_ascii_lowercase();
        let k = k.strip_suffix(".svg").unwrap_or(&k);
        PlotKind::ALL
            .into_iter()
            .find(|p| p.name() == k)
            .ok_or_else(|| PlotError::UnknownKind(s.to_string()))
    }

    /// The name `parse` takes.
    pub fn name(self) -> &'static str {
        match self {
            PlotKind::Fit => "fit",
            PlotKind::Bode => "bode",
            PlotKind::Trajectories => "trajectories",
            PlotKind::Residuals => "residuals",
            PlotKind::History => "history",
        }
    }

    /// The kinds [`plot`] can draw for `report` (never `History`, which needs several versions).
    pub fn available(report: &FitReport) -> Vec<PlotKind> {
        PlotKind::ALL
            .into_iter()
            .filter(|k| missing(report, *k).is_none())
            .collect()
    }
}

impl FromStr for PlotKind {
    type Err = PlotError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PlotKind::parse(s)
    }
}

impl fmt::Display for PlotKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What went wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// Not one of the plot names.
    #[error("unknown plot kind {0:?}: use one of fit, bode, trajectories, residuals, history")]
    UnknownKind(String),
    /// The report lacks what this plot draws.
    #[error("no {kind} plot for this model: {reason}")]
    NoSeries {
        /// The plot asked for.
        kind: PlotKind,
        /// What is missing and what to do.
        reason: String,
    },
    /// A series is present but unusable (wrong shape, no finite values).
    #[error("the report's {series} series cannot be plotted: {reason}")]
    BadSeries {
        /// The series' name.
        series: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The drawing backend failed.
    #[error("drawing the plot failed: {0}")]
    Draw(String),
}

/// Size and labelling choices.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// Width in pixels (clamped to 200..=8000).
    pub width: u32,
    /// Height in pixels (clamped to 200..=8000); plots with many panels grow taller.
    pub height: u32,
    /// Unit of the output channel, for the fit plot's axis (e.g. `rad/s`).
    pub output_unit: Option<String>,
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions {
            width: 800,
            height: 600,
            output_unit: None,
        }
    }
}

impl PlotOptions {
    fn size(&self) -> (u32, u32) {
        (self.width.clamp(200, 8000), self.height.clamp(200, 8000))
    }
}

/// One model version's value of a parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistoryPoint {
    /// Model version number.
    pub version: u32,
    /// The estimate.
    pub value: f64,
    /// Its standard error, where the estimator states one.
    pub std: Option<f64>,
}

/// Why `report` has no `kind` plot, or `None` when it has one.
fn missing(report: &FitReport, kind: PlotKind) -> Option<String> {
    match kind {
        PlotKind::Fit => (!report.series.contains_key("fit_estimation")).then(|| {
            "the report has no time-domain fit (series.fit_estimation): a measured frequency \
             response has no predictor; plot bode instead"
                .to_string()
        }),
        PlotKind::Bode => None,
        PlotKind::Trajectories => (!report.series.contains_key("trajectories")).then(|| {
            format!(
                "only the cia estimator records parameter trajectories (series.trajectories); \
                 this model comes from {}",
                report.estimator
            )
        }),
        PlotKind::Residuals => match &report.residuals {
            Some(r) if !r.autocorr.is_empty() => None,
            Some(_) => Some(
                "the residual tests have no lags (the record is too short for them)".to_string(),
            ),
            None => Some(
                "the report has no residual tests: the model has no time-domain predictor"
                    .to_string(),
            ),
        },
        PlotKind::History => Some(
            "a parameter's history spans several model versions, not one report: use \
             history_plot with the versions' values (models history)"
                .to_string(),
        ),
    }
}

/// The `kind` plot of `report` as SVG text, 800x600.
pub fn plot(report: &FitReport, kind: PlotKind) -> Result<String, PlotError> {
    plot_with(report, kind, &PlotOptions::default())
}

/// [`plot`] with a chosen size and output unit.
pub fn plot_with(
    report: &FitReport,
    kind: PlotKind,
    options: &PlotOptions,
) -> Result<String, PlotError> {
    if let Some(reason) = missing(report, kind) {
        return Err(PlotError::NoSeries { kind, reason });
    }
    match kind {
        PlotKind::Fit => fit::draw(report, options),
        PlotKind::Bode => bode::draw(report, options),
        PlotKind::Trajectories => trajectories::draw(report, options),
        PlotKind::Residuals => residuals::draw(report, options),
        PlotKind::History => Err(PlotError::NoSeries {
            kind,
            reason: missing(report, kind).unwrap_or_default(),
        }),
    }
}

/// A parameter's value across model versions with `±1` standard-error bars, 800x600.
/// `unit` labels the value axis (empty when the parameter has none).
pub fn history_plot(
    points: &[HistoryPoint],
    parameter: &str,
    unit: &str,
) -> Result<String, PlotError> {
    history::draw(points, parameter, unit, &PlotOptions::default())
}

/// One channel's values over time (gaps of more than five sample periods left open), with
/// `unit` on the value axis (empty when unknown).
pub fn channel_plot(
    time: &[f64],
    values: &[f64],
    name: &str,
    unit: &str,
    options: &PlotOptions,
) -> Result<String, PlotError> {
    series::draw(time, values, name, unit, options)
}

/// [`history_plot`] with a chosen size.
pub fn history_plot_with(
    points: &[HistoryPoint],
    parameter: &str,
    unit: &str,
    options: &PlotOptions,
) -> Result<String, PlotError> {
    history::draw(points, parameter, unit, options)
}
