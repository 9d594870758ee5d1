//! `sysid-core`: the shared vocabulary and the plugin contracts of sysid.
//!
//! What it is: flight logs and channels ([`FlightLog`]), channel expressions, the uniformly
//! sampled [`Dataset`] an estimator sees, the [`Decoder`] and [`Estimator`] traits, parameter
//! specs and their checks, the closed set of model representations ([`Model`]), simulation and
//! prediction, poles, and the validation metrics and residual tests every estimator is judged by
//! ([`FitReport`]).
//!
//! What it is not: no decoder, no estimator, no I/O beyond `Read`, no async runtime, no
//! database. It depends on numeric and serde crates only (DESIGN.md dependency rules).

pub mod baseline;
pub mod checks;
pub mod dataset;
pub mod error;
pub mod estimator;
pub mod expr;
pub mod io;
pub mod log;
pub mod metrics;
pub mod model;
pub mod modes;
pub mod params;
pub mod poles;
pub mod quality;
pub mod report;
pub mod signal;
pub mod sim;
pub mod time;

pub use dataset::{Dataset, DatasetSpec, Detrend, Interp, Segment, Window};
pub use error::{Error, ErrorKind, Result};
pub use estimator::{Estimator, EstimatorInfo, FitContext};
pub use expr::ChannelExpr;
pub use log::{Channel, DecodeOptions, Decoder, FlightLog, Metadata, ModeSegment, Times};
pub use metrics::{Metrics, ResidualTests};
pub use model::{
    Diagnostics, FittedModel, FrequencyResponse, Model, Parameter, Physical, Pole, Polynomial,
    TransferFunction,
};
pub use params::{ParamKind, ParamSpec, RawParams};
pub use quality::{Quality, Reason, Verdict};
pub use report::{FitReport, Units};
