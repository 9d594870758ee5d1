//! Job calls: submit (validated against the stored log before queuing), get, list, cancel,
//! watch; and the per-state job counts for `/metrics`. The workers live in `crate::worker`.
//!
//! Submission checks everything a fit would check except the fit itself, in this order, and
//! refuses with the request field at fault (nothing is queued then):
//!
//! | Field | Checked |
//! |---|---|
//! | `log_id` | a log of the caller's fleet (`NotFound`) |
//! | `name` | 1 to 64 letters, digits, `-`, `_`, `.` |
//! | `vehicle` | a vehicle of the fleet; empty means the log's vehicle |
//! | `estimator`, `params.<key>` | a registered estimator; its `check_params` |
//! | `inputs`, `inputs[i]`, `output` | channel expressions over the log's channels |
//! | `sample_time`, `input_interp`, `output_interp`, `detrend`, `mode` | values and the log's modes |
//! | `window`, `validation` | inside the data, with enough samples (the plugin's `prepare`, on the CPU pool) |
//!
//! The stored request (`request_json`) has every default resolved, so a queued job runs the
//! same way whatever later changes to defaults.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use futures::StreamExt;
use sysid_core::{ChannelExpr, Detrend, ErrorKind, FlightLog, Interp, RawParams, Window};
use tokio::sync::{broadcast, oneshot};

use super::fleet::check_vehicle_name;
use super::{ApiStream, App, now_rfc3339, pb};
use crate::auth::{Principal, Role};
use crate::error::{ApiError, ApiResult, Code};
use crate::worker::jobrow::{self, JobRow, StoredRequest, select_jobs};

/// A watcher re-reads the job this often, so it also follows jobs run by another process on
/// the same data directory (whose events this process never sees).
const WATCH_REREAD: Duration = Duration::from_secs(1);

/// Jobs per page when the request gives no limit, and at most.
const DEFAULT_LIMIT: u32 = 50;
const MAX_LIMIT: u32 = 1000;

/// The opaque cursor after the job with `seq` (hex, so clients do not take it for a number).
fn encode_cursor(seq: i64) -> String {
    hex::encode(format!("jobs:{seq}"))
}

/// The `seq` a cursor of [`encode_cursor`] stands for; `None` for the first page.
fn decode_cursor(page: Option<&pb::Page>) -> ApiResult<Option<i64>> {
    let Some(cursor) = page.map(|p| p.cursor.as_str()).filter(|c| !c.is_empty()) else {
        return Ok(None);
    };
    let seq = (cursor.len() <= 64)
        .then(|| hex::decode(cursor).ok())
        .flatten()
        .and_then(|b| String::from_utf8(b).ok())
        .and_then(|s| s.strip_prefix("jobs:").and_then(|n| n.parse::<i64>().ok()));
    match seq {
        Some(seq) => Ok(Some(seq)),
        None => Err(ApiError::invalid(
            "page.cursor",
            "this cursor was not returned by ListJobs; pass back `next_cursor` of the previous \
             page unchanged, or leave it empty for the first page",
        )),
    }
}

/// Longest model name.
const MAX_NAME_LEN: usize = 64;

/// Model names are 1 to 64 letters, digits, `-`, `_` and `.`, like vehicle names.
fn check_model_name(name: &str) -> ApiResult<()> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(ApiError::invalid(
            "name",
            format!(
                "model name `{}` must be 1 to 64 letters, digits, `-`, `_` or `.` (such as `roll`)",
                name.chars().take(80).collect::<String>()
            ),
        ))
    }
}

fn parse_interp(field: &str, value: Option<&str>, default: Interp) -> ApiResult<Interp> {
    match value.map(str::trim) {
        None | Some("") => Ok(default),
        Some("zoh") => Ok(Interp::Zoh),
        Some("linear") => Ok(Interp::Linear),
        Some(other) => Err(ApiError::invalid(
            field,
            format!("unknown interpolation `{other}`; use zoh or linear"),
        )),
    }
}

fn parse_detrend(value: Option<&str>) -> ApiResult<Detrend> {
    match value.map(str::trim) {
        None | Some("") | Some("none") => Ok(Detrend::None),
        Some("mean") => Ok(Detrend::Mean),
        Some("linear") => Ok(Detrend::Linear),
        Some(other) => Err(ApiError::invalid(
            "detrend",
            format!("unknown detrend `{other}`; use none, mean or linear"),
        )),
    }
}

fn check_window(field: &str, w: &Window) -> ApiResult<()> {
    for (end, v) in [("start", w.start), ("end", w.end)] {
        if let Some(v) = v
            && !v.is_finite()
        {
            return Err(ApiError::invalid(
                format!("{field}.{end}"),
                format!("{v} is not a finite number of seconds"),
            ));
        }
    }
    Ok(())
}

/// A plugin error as the API reports it: its kind's code, and for argument errors the reason
/// alone (the plugin's field is a CLI flag such as `--start/--end`, meaningless to API callers).
fn plugin_error(e: sysid_core::Error) -> ApiError {
    let reason = match &e {
        sysid_core::Error::InvalidArgument { reason, .. } => Some(reason.clone()),
        _ => None,
    };
    let mut api = ApiError::from(e);
    if let Some(reason) = reason {
        api.message = reason;
    }
    api
}

/// The request field of a plugin error raised while preparing the datasets; a data error that
/// only the validation window has names `validation`.
fn prepare_error(e: sysid_core::Error, in_validation: bool) -> ApiError {
    let mut api = plugin_error(e);
    if in_validation && api.field.is_none() {
        api.field = Some("validation".into());
    }
    api
}

impl App {
    /// Validates and queues a job.
    pub async fn submit_job(&self, p: &Principal, req: pb::SubmitJobRequest) -> ApiResult<pb::Job> {
        p.require(Role::Write)?;
        let db = &self.inner.db;
        if req.log_id.is_empty() {
            return Err(ApiError::invalid(
                "log_id",
                "give the id of a stored log (ListLogs shows them)",
            ));
        }
        let log_vehicle: Option<i64> =
            sqlx::query_scalar("SELECT vehicle_id FROM logs WHERE id = ? AND fleet_id = ?")
                .bind(&req.log_id)
                .bind(p.fleet_id)
                .fetch_optional(db)
                .await?;
        let Some(log_vehicle) = log_vehicle else {
            return Err(ApiError::not_found("log_id", "log", &req.log_id));
        };
        check_model_name(&req.name)?;
        let (vehicle_id, vehicle): (i64, String) = if req.vehicle.is_empty() {
            sqlx::query_as("SELECT id, name FROM vehicles WHERE id = ?")
                .bind(log_vehicle)
                .fetch_one(db)
                .await?
        } else {
            check_vehicle_name(&req.vehicle)?;
            sqlx::query_as("SELECT id, name FROM vehicles WHERE fleet_id = ? AND name = ?")
                .bind(p.fleet_id)
                .bind(&req.vehicle)
                .fetch_optional(db)
                .await?
                .ok_or_else(|| ApiError::not_found("vehicle", "vehicle", &req.vehicle))?
        };
        if req.inputs.is_empty() {
            return Err(ApiError::invalid(
                "inputs",
                "give at least one input channel or expression",
            ));
        }
        let params = RawParams(
            req.params
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
        );
        {
            let registry = sysid_plugins::estimators();
            let est = sysid_core::estimator::find(&registry, &req.estimator)
                .map_err(|e| plugin_error(e).with_field("estimator"))?;
            est.check_params(&params, req.inputs.len())
                .map_err(plugin_error)?;
        }
        if let Some(ts) = req.sample_time
            && !(ts.is_finite() && ts > 0.0)
        {
            return Err(ApiError::invalid(
                "sample_time",
                format!(
                    "{ts} is not a positive number of seconds; omit it to use the output's own period"
                ),
            ));
        }
        let window = req.window.map_or(
            Window {
                start: None,
                end: None,
            },
            |w| Window {
                start: w.start,
                end: w.end,
            },
        );
        check_window("window", &window)?;
        // As in the CLI, a validation window is given by giving either of its ends.
        let validation = req
            .validation
            .filter(|w| w.start.is_some() || w.end.is_some())
            .map(|w| Window {
                start: w.start,
                end: w.end,
            });
        if let Some(v) = &validation {
            check_window("validation", v)?;
        }
        let stored = StoredRequest {
            log_id: req.log_id.clone(),
            estimator: req.estimator.clone(),
            params: params.0.clone().into_iter().collect::<BTreeMap<_, _>>(),
            inputs: req.inputs.clone(),
            output: req.output.clone(),
            window,
            validation,
            sample_time: req.sample_time,
            vehicle: vehicle.clone(),
            name: req.name.clone(),
            mode: Some(req.mode.trim().to_string()).filter(|m| !m.is_empty()),
            seed: req.seed,
            split_gaps: req.split_gaps,
            input_interp: parse_interp("input_interp", req.input_interp.as_deref(), Interp::Zoh)?,
            output_interp: parse_interp(
                "output_interp",
                req.output_interp.as_deref(),
                Interp::Linear,
            )?,
            detrend: parse_detrend(req.detrend.as_deref())?,
            reference: req
                .reference
                .as_deref()
                .map(str::trim)
                .filter(|r| !r.is_empty())
                .map(str::to_string),
            trim_unsafe: req.trim_unsafe,
        };
        let log = self.load_log(p.fleet_id, &req.log_id).await?;
        for (i, input) in req.inputs.iter().enumerate() {
            ChannelExpr::parse(input, &log)
                .map_err(|e| plugin_error(e).with_field(format!("inputs[{i}]")))?;
        }
        ChannelExpr::parse(&req.output, &log).map_err(|e| plugin_error(e).with_field("output"))?;
        if let Some(r) = &stored.reference {
            ChannelExpr::parse(r, &log).map_err(|e| plugin_error(e).with_field("reference"))?;
        }
        self.prepare_on_cpu(log, &stored).await?;

        let request_json = serde_json::to_string(&stored)
            .map_err(|e| ApiError::internal(format!("cannot serialise the job request: {e}")))?;
        let id = super::new_id();
        let now = now_rfc3339();
        sqlx::query(
            "INSERT INTO jobs (id, seq, fleet_id, vehicle_id, log_id, name, estimator, \
               request_json, state, max_attempts, created_at, updated_at) \
             VALUES (?, (SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs), ?, ?, ?, ?, ?, ?, 'queued', \
               ?, ?, ?)",
        )
        .bind(&id)
        .bind(p.fleet_id)
        .bind(vehicle_id)
        .bind(&req.log_id)
        .bind(&req.name)
        .bind(&req.estimator)
        .bind(&request_json)
        .bind(i64::from(self.inner.config.max_attempts))
        .bind(&now)
        .bind(&now)
        .execute(db)
        .await?;
        let job = jobrow::fetch(db, &id)
            .await?
            .ok_or_else(|| ApiError::internal(format!("job `{id}` vanished after insertion")))?;
        // Also wakes this process's workers.
        self.publish_job(&job);
        tracing::info!(job = %id, estimator = %job.estimator, vehicle = %job.vehicle, "job queued");
        Ok(job.to_pb())
    }

    /// Builds the estimation and validation datasets on the CPU pool, as the fit will: windows,
    /// sample time, gaps, modes and lengths. An error of the data in the validation window only
    /// names `validation`.
    async fn prepare_on_cpu(&self, log: Arc<FlightLog>, stored: &StoredRequest) -> ApiResult<()> {
        let fit_req = stored.fit_request();
        let (tx, rx) = oneshot::channel();
        self.inner.cpu.spawn(move || {
            let result = match sysid_plugins::prepare(&log, &fit_req) {
                Ok(_) => Ok(()),
                Err(e)
                    if fit_req.validation.is_some()
                        && e.kind() == ErrorKind::FailedPrecondition =>
                {
                    let mut est_only = fit_req.clone();
                    est_only.validation = None;
                    let in_validation = sysid_plugins::prepare(&log, &est_only).is_ok();
                    Err(prepare_error(e, in_validation))
                }
                Err(e) => Err(prepare_error(e, false)),
            };
            let _ = tx.send(result);
        });
        rx.await
            .map_err(|_| ApiError::internal("the CPU pool dropped a validation task"))?
    }

    /// One job by id.
    pub async fn get_job(&self, p: &Principal, req: pb::GetJobRequest) -> ApiResult<pb::Job> {
        p.require(Role::Read)?;
        Ok(self.job_in_fleet(p.fleet_id, &req.job_id).await?.to_pb())
    }

    async fn job_in_fleet(&self, fleet_id: i64, id: &str) -> ApiResult<JobRow> {
        sqlx::query_as::<_, JobRow>(concat!(select_jobs!(), "WHERE j.id = ? AND j.fleet_id = ?"))
            .bind(id)
            .bind(fleet_id)
            .fetch_optional(&self.inner.db)
            .await?
            .ok_or_else(|| ApiError::not_found("job_id", "job", id))
    }

    /// Jobs of the caller's fleet, newest first, paged, optionally of one state or vehicle.
    pub async fn list_jobs(
        &self,
        p: &Principal,
        req: pb::ListJobsRequest,
    ) -> ApiResult<pb::ListJobsResponse> {
        p.require(Role::Read)?;
        let state = pb::JobState::try_from(req.state)
            .map_err(|_| ApiError::invalid("state", format!("unknown job state {}", req.state)))?;
        let state = jobrow::state_from_pb(state);
        let vehicle = (!req.vehicle.is_empty()).then_some(req.vehicle.as_str());
        if let Some(v) = vehicle {
            check_vehicle_name(v)?;
        }
        let limit = match req.page.as_ref().map(|p| p.limit) {
            None | Some(0) => DEFAULT_LIMIT,
            Some(n) => n.min(MAX_LIMIT),
        };
        let after = decode_cursor(req.page.as_ref())?;
        let rows = sqlx::query_as::<_, JobRow>(concat!(
            select_jobs!(),
            "WHERE j.fleet_id = ?1 AND (?2 IS NULL OR j.state = ?2) AND (?3 IS NULL OR v.name = ?3) \
             AND (?4 IS NULL OR j.seq < ?4) ORDER BY j.seq DESC LIMIT ?5"
        ))
        .bind(p.fleet_id)
        .bind(state)
        .bind(vehicle)
        .bind(after)
        .bind(i64::from(limit) + 1)
        .fetch_all(&self.inner.db)
        .await?;
        let more = rows.len() > limit as usize;
        let jobs: Vec<pb::Job> = rows
            .iter()
            .take(limit as usize)
            .map(JobRow::to_pb)
            .collect();
        let next_cursor = match (more, rows.get(limit as usize - 1)) {
            (true, Some(last)) => encode_cursor(last.seq),
            _ => String::new(),
        };
        Ok(pb::ListJobsResponse { jobs, next_cursor })
    }

    /// Cancels a queued job at once, or asks a running one to stop (its fit sees the plugin's
    /// cancellation flag; the worker then records `cancelled`). Finished jobs cannot be
    /// cancelled (`FailedPrecondition`).
    pub async fn cancel_job(&self, p: &Principal, req: pb::CancelJobRequest) -> ApiResult<pb::Job> {
        p.require(Role::Write)?;
        let db = &self.inner.db;
        // Two rounds: a queued job may be claimed between the read and the update.
        for _ in 0..2 {
            let job = self.job_in_fleet(p.fleet_id, &req.job_id).await?;
            let now = now_rfc3339();
            match job.state.as_str() {
                jobrow::QUEUED => {
                    let done = sqlx::query(
                        "UPDATE jobs SET state = 'cancelled', error = 'cancelled before it started', \
                         updated_at = ? WHERE id = ? AND state = 'queued'",
                    )
                    .bind(&now)
                    .bind(&job.id)
                    .execute(db)
                    .await?;
                    if done.rows_affected() == 1 {
                        let job = self.job_in_fleet(p.fleet_id, &job.id).await?;
                        self.publish_job(&job);
                        return Ok(job.to_pb());
                    }
                }
                jobrow::RUNNING => {
                    let done = sqlx::query(
                        "UPDATE jobs SET cancel_requested = 1, updated_at = ? \
                         WHERE id = ? AND state = 'running'",
                    )
                    .bind(&now)
                    .bind(&job.id)
                    .execute(db)
                    .await?;
                    if done.rows_affected() == 1 {
                        // A fit of this process stops at its next check; one of another
                        // process sees the flag at its next heartbeat.
                        if let Ok(running) = self.inner.running.lock()
                            && let Some(flag) = running.get(&job.id)
                        {
                            flag.store(true, Ordering::Relaxed);
                        }
                        let job = self.job_in_fleet(p.fleet_id, &job.id).await?;
                        self.publish_job(&job);
                        return Ok(job.to_pb());
                    }
                }
                state => {
                    return Err(ApiError::new(
                        Code::FailedPrecondition,
                        format!(
                            "job `{}` has already {} and cannot be cancelled; only queued or \
                             running jobs can",
                            job.id,
                            match state {
                                jobrow::SUCCEEDED => "succeeded",
                                jobrow::FAILED => "failed",
                                _ => "been cancelled",
                            }
                        ),
                    )
                    .with_field("job_id"));
                }
            }
        }
        Err(ApiError::new(
            Code::Unavailable,
            format!(
                "job `{}` changed state twice while being cancelled; try again",
                req.job_id
            ),
        ))
    }

    /// The job's current state, then every change until it is succeeded, failed or
    /// cancelled; the stream ends at once for a job that has already ended.
    pub async fn watch_job(
        &self,
        p: &Principal,
        req: pb::WatchJobRequest,
    ) -> ApiResult<ApiStream<pb::Job>> {
        p.require(Role::Read)?;
        // Subscribe before reading, so no change between the two is missed.
        let events = self.inner.job_events.subscribe();
        let first = self.job_in_fleet(p.fleet_id, &req.job_id).await?.to_pb();
        let watch = Watch {
            app: self.clone(),
            fleet_id: p.fleet_id,
            events,
            pending: Some(first),
            last: None,
            done: false,
        };
        Ok(futures::stream::unfold(watch, Watch::next).boxed())
    }

    /// Jobs by state over all fleets (every state, zeros included), for `/metrics`.
    pub async fn job_counts(&self) -> ApiResult<Vec<(String, i64)>> {
        let rows: Vec<(String, i64)> =
            sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state")
                .fetch_all(&self.inner.db)
                .await?;
        Ok(jobrow::STATES
            .iter()
            .map(|s| {
                let n = rows.iter().find(|(st, _)| st == s).map_or(0, |(_, n)| *n);
                (s.to_string(), n)
            })
            .collect())
    }
}

/// The state of one `WatchJob` stream.
struct Watch {
    app: App,
    fleet_id: i64,
    events: broadcast::Receiver<super::JobEvent>,
    /// The next message to send, if already known.
    pending: Option<pb::Job>,
    /// The last message sent: repeats are not sent again.
    last: Option<pb::Job>,
    done: bool,
}

fn job_ended(job: &pb::Job) -> bool {
    matches!(
        pb::JobState::try_from(job.state),
        Ok(pb::JobState::Succeeded | pb::JobState::Failed | pb::JobState::Cancelled)
    )
}

impl Watch {
    async fn next(mut self) -> Option<(ApiResult<pb::Job>, Watch)> {
        loop {
            if self.done {
                return None;
            }
            if let Some(job) = self.pending.take() {
                if self.last.as_ref() == Some(&job) {
                    continue;
                }
                self.done = job_ended(&job);
                self.last = Some(job.clone());
                return Some((Ok(job), self));
            }
            let id = match &self.last {
                Some(job) => job.job_id.clone(),
                None => return None,
            };
            let reread = tokio::select! {
                event = self.events.recv() => match event {
                    Ok(e) if e.fleet_id == self.fleet_id && e.job.job_id == id => {
                        self.pending = Some(e.job);
                        false
                    }
                    Ok(_) => false,
                    // Missed events: the row has the latest state.
                    Err(broadcast::error::RecvError::Lagged(_)) => true,
                    Err(broadcast::error::RecvError::Closed) => {
                        tokio::time::sleep(WATCH_REREAD).await;
                        true
                    }
                },
                _ = tokio::time::sleep(WATCH_REREAD) => true,
            };
            if reread {
                match self.app.job_in_fleet(self.fleet_id, &id).await {
                    Ok(row) => self.pending = Some(row.to_pb()),
                    Err(e) => {
                        self.done = true;
                        return Some((Err(e), self));
                    }
                }
            }
        }
    }
}
