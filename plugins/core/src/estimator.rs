//! The estimator plugin contract.
//!
//! A plugin writes a typed estimator (typed parameters: unchecked -> checked, as linfa's
//! `ParamGuard`, and a separate fitted type) and a thin adapter that implements [`Estimator`]
//! on raw `KEY=VALUE` parameters, so the CLI, the server and tests all see one object-safe type.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::model::FittedModel;
use crate::params::{ParamSpec, RawParams};

/// What an estimator publishes about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorInfo {
    /// Stable id (`arx`, `armax`, `lse`, `cia`, `freq`); never renamed.
    pub id: String,
    /// Bumped whenever the same input can give a different model.
    pub version: u32,
    /// One line for listings.
    pub summary: String,
    /// The parameter table.
    pub params: Vec<ParamSpec>,
}

/// Progress callback: a fraction in [0, 1] and a short stage description.
pub type ProgressFn = Arc<dyn Fn(f64, &str) + Send + Sync>;

/// Cancellation, progress reporting and the seed, handed to every fit.
#[derive(Clone)]
pub struct FitContext {
    cancel: Arc<AtomicBool>,
    progress: Option<ProgressFn>,
    /// Seed for anything random (multi-start optimisers): fits are deterministic given it.
    pub seed: u64,
}

impl Default for FitContext {
    fn default() -> Self {
        FitContext {
            cancel: Arc::new(AtomicBool::new(false)),
            progress: None,
            seed: 0,
        }
    }
}

impl std::fmt::Debug for FitContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FitContext")
            .field("cancelled", &self.is_cancelled())
            .field("seed", &self.seed)
            .finish()
    }
}

impl FitContext {
    /// A context with a shared cancellation flag and an optional progress callback.
    pub fn new(cancel: Arc<AtomicBool>, progress: Option<ProgressFn>, seed: u64) -> Self {
        FitContext {
            cancel,
            progress,
            seed,
        }
    }

    /// A context that is never cancelled and reports nowhere, with `seed`.
    pub fn with_seed(seed: u64) -> Self {
        FitContext {
            seed,
            ..FitContext::default()
        }
    }

    /// True once cancellation was requested.
    pub fn is_cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// `Err(Cancelled)` once cancellation was requested: call it between iterations.
    pub fn check(&self) -> Result<()> {
        if self.is_cancelled() {
            Err(Error::Cancelled)
        } else {
            Ok(())
        }
    }

    /// Reports progress.
    pub fn progress(&self, fraction: f64, stage: &str) {
        if let Some(p) = &self.progress {
            p(fraction.clamp(0.0, 1.0), stage);
        }
    }
}

/// An estimator plugin (object-safe).
pub trait Estimator: Send + Sync {
    /// Id, version, summary and parameter table.
    fn info(&self) -> EstimatorInfo;

    /// Checks raw parameters for `n_inputs` inputs without data (runs at submit time): unknown
    /// keys, types, ranges and combinations.
    fn check_params(&self, params: &RawParams, n_inputs: usize) -> Result<()>;

    /// Fits a model to `data`.
    fn fit(&self, data: &Dataset, params: &RawParams, ctx: &FitContext) -> Result<FittedModel>;

    /// True when the estimator handles the dataset's closed-loop reference
    /// ([`Dataset::reference`]) itself: uses it, or says in its warnings why not. For the
    /// others the pipeline warns that a given reference was ignored.
    fn uses_reference(&self) -> bool {
        false
    }
}

/// Finds an estimator by id in a registry list, with the known ids in the error.
pub fn find<'a>(registry: &'a [Box<dyn Estimator>], id: &str) -> Result<&'a dyn Estimator> {
    registry
        .iter()
        .find(|e| e.info().id == id)
        .map(|e| e.as_ref())
        .ok_or_else(|| {
            let known: Vec<String> = registry.iter().map(|e| e.info().id).collect();
            Error::arg(
                "--method",
                format!("unknown estimator `{id}`; known: {}", known.join(", ")),
            )
        })
}
