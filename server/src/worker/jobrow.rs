//! The `jobs` row as both the API calls and the workers see it: the row type, its states, the
//! request stored with it, and the conversion to the API message.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use sqlx::SqlitePool;
use sysid_core::{DatasetSpec, Detrend, Interp, RawParams, Window};
use sysid_plugins::FitRequest;

use crate::app::pb;
use crate::error::{ApiError, ApiResult};

/// The columns of [`JobRow`] on `jobs j JOIN vehicles v`; append a `WHERE`.
macro_rules! select_jobs {
    () => {
        "SELECT j.id, j.seq, j.fleet_id, j.vehicle_id, v.name AS vehicle, j.log_id, j.name, \
         j.estimator, j.request_json, j.state, j.attempts, j.max_attempts, j.cancel_requested, \
         j.progress, j.stage, j.error, j.model_id, j.created_at, j.updated_at \
         FROM jobs j JOIN vehicles v ON v.id = j.vehicle_id "
    };
}
pub(crate) use select_jobs;

/// A `jobs` row with its vehicle's name.
#[derive(Debug, Clone, sqlx::FromRow)]
pub(crate) struct JobRow {
    pub id: String,
    pub seq: i64,
    pub fleet_id: i64,
    pub vehicle_id: i64,
    pub vehicle: String,
    pub log_id: String,
    pub name: String,
    pub estimator: String,
    pub request_json: String,
    pub state: String,
    pub attempts: i64,
    pub max_attempts: i64,
    pub cancel_requested: bool,
    pub progress: f64,
    pub stage: String,
    pub error: String,
    pub model_id: Option<String>,
    pub created_at: String,
    pub updated_at: String,
}

/// The stored state names.
pub(crate) const QUEUED: &str = "queued";
pub(crate) const RUNNING: &str = "running";
pub(crate) const SUCCEEDED: &str = "succeeded";
pub(crate) const FAILED: &str = "failed";
pub(crate) const CANCELLED: &str = "cancelled";

/// Every stored state, for the per-state counts.
pub(crate) const STATES: [&str; 5] = [QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED];

/// The API enum of a stored state.
pub(crate) fn state_to_pb(state: &str) -> pb::JobState {
    match state {
        QUEUED => pb::JobState::Queued,
        RUNNING => pb::JobState::Running,
        SUCCEEDED => pb::JobState::Succeeded,
        FAILED => pb::JobState::Failed,
        CANCELLED => pb::JobState::Cancelled,
        _ => pb::JobState::Unspecified,
    }
}

/// The stored name of an API state; `None` for `UNSPECIFIED` (no filter).
pub(crate) fn state_from_pb(state: pb::JobState) -> Option<&'static str> {
    match state {
        pb::JobState::Unspecified => None,
        pb::JobState::Queued => Some(QUEUED),
        pb::JobState::Running => Some(RUNNING),
        pb::JobState::Succeeded => Some(SUCCEEDED),
        pb::JobState::Failed => Some(FAILED),
        pb::JobState::Cancelled => Some(CANCELLED),
    }
}

impl JobRow {
    /// The API message.
    pub fn to_pb(&self) -> pb::Job {
        pb::Job {
            job_id: self.id.clone(),
            state: state_to_pb(&self.state) as i32,
            estimator: self.estimator.clone(),
            log_id: self.log_id.clone(),
            model_id: self.model_id.clone().unwrap_or_default(),
            attempts: u32::try_from(self.attempts).unwrap_or(0),
            error: self.error.clone(),
            progress: self.progress,
            stage: self.stage.clone(),
            created_at: self.created_at.clone(),
            updated_at: self.updated_at.clone(),
            vehicle: self.vehicle.clone(),
            name: self.name.clone(),
        }
    }

    /// The request the job was submitted with.
    pub fn request(&self) -> ApiResult<StoredRequest> {
        serde_json::from_str(&self.request_json).map_err(|e| {
            ApiError::internal(format!(
                "job `{}` has an unreadable stored request ({e}); submit it again",
                self.id
            ))
        })
    }
}

/// The job `id` of any fleet (workers) or `None`.
pub(crate) async fn fetch(db: &SqlitePool, id: &str) -> ApiResult<Option<JobRow>> {
    Ok(
        sqlx::query_as::<_, JobRow>(concat!(select_jobs!(), "WHERE j.id = ?"))
            .bind(id)
            .fetch_optional(db)
            .await?,
    )
}

/// A validated job request as stored in `request_json`: everything the worker needs to run the
/// fit again after a restart, with defaults resolved at submission (so a later change of a
/// default never changes what a queued job does).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct StoredRequest {
    pub log_id: String,
    pub estimator: String,
    pub params: BTreeMap<String, String>,
    pub inputs: Vec<String>,
    pub output: String,
    pub window: Window,
    pub validation: Option<Window>,
    pub sample_time: Option<f64>,
    pub vehicle: String,
    pub name: String,
    pub mode: Option<String>,
    pub seed: u64,
    pub split_gaps: bool,
    pub input_interp: Interp,
    pub output_interp: Interp,
    pub detrend: Detrend,
    /// The closed loop's reference expression (absent in requests stored before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
    #[serde(default)]
    pub trim_unsafe: bool,
}

impl StoredRequest {
    /// The plugin layer's request.
    pub fn fit_request(&self) -> FitRequest {
        let mut spec = DatasetSpec::new(self.inputs.clone(), self.output.clone());
        spec.window = self.window;
        spec.sample_time = self.sample_time;
        spec.detrend = self.detrend;
        spec.input_interp = self.input_interp;
        spec.output_interp = self.output_interp;
        spec.split_gaps = self.split_gaps;
        spec.reference = self.reference.clone();
        FitRequest {
            method: self.estimator.clone(),
            params: RawParams(self.params.clone()),
            spec,
            validation: self.validation.map(|w| (w.start, w.end)),
            mode: self.mode.clone(),
            trim_unsafe: self.trim_unsafe,
        }
    }
}
