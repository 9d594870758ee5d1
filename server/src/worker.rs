//! Job workers: claim with a lease, heartbeat, run the fit on the CPU pool, write the model.
//!
//! One claim loop per process keeps at most `config.workers` fits in flight. A claim is one
//! `UPDATE ... RETURNING` statement: SQLite runs it under its write lock, so two workers (in
//! one process or in two processes on the same data directory) can never claim the same job.
//! The claimed job's `lease_owner` is unique to this attempt; every later write of the attempt
//! (heartbeat, progress, the success transaction, failure) is conditioned on it, so a worker
//! whose lease expired and was taken over can write nothing.
//!
//! | Event | What happens |
//! |---|---|
//! | fit succeeds | model, parameters, metrics, drift and `succeeded` in one transaction ([`commit`]) |
//! | parameter, channel or data error | `failed` at once with the message (a retry would fail the same way) |
//! | other error (I/O, internal, panic) | back to `queued` for another attempt, `failed` after `max_attempts` |
//! | `CancelJob` | the plugin's [`FitContext`] flag is set; the attempt ends `cancelled` |
//! | worker killed | the lease expires; the next claim takes the job over, up to `max_attempts` |
//! | graceful shutdown | no new claims; a fit not done within the grace period is released: `queued`, lease cleared, the attempt not counted |
//!
//! `history_json` holds one object per attempt: `attempt` (1-based), `worker` (the process's
//! id), `started_at`, `ended_at` (RFC 3339; `null` while running or when the worker died),
//! `outcome` (`running`, `succeeded`, `failed`, `cancelled`, `retry`, `released`,
//! `lease expired`) and `error`.
//!
//! Fits run on the app's rayon pool, never on the async runtime's threads; the async side only
//! waits for the result while it renews the lease every `heartbeat_secs` and writes progress at
//! most every [`WorkerOptions::progress_every`].

mod commit;
pub(crate) mod jobrow;

use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use sqlx::SqlitePool;
use sysid_core::{FitContext, FitReport, FlightLog};
use sysid_plugins::FitRequest;
use tokio::sync::{OwnedSemaphorePermit, Semaphore, broadcast, oneshot, watch};
use tokio::task::JoinSet;

use crate::app::{App, JobEvent, ModelEvent, new_id, now_ms, now_rfc3339, pb};
use crate::error::{ApiError, ApiResult, Code};
use commit::Committed;
use jobrow::JobRow;

/// The fit step: the plugin pipeline in production, a stand-in in tests.
pub(crate) type FitFn = fn(&FlightLog, &FitRequest, &FitContext) -> sysid_core::Result<FitReport>;

/// Knobs of the claim loop that are not configuration (tests shorten them).
#[derive(Clone)]
pub(crate) struct WorkerOptions {
    /// The fit step.
    pub fit: FitFn,
    /// How long an idle loop sleeps before looking for claimable jobs again (other processes'
    /// submissions and expired leases are found this way; this process's submissions wake it
    /// at once).
    pub poll: Duration,
    /// How long a running fit may go on after shutdown began before it is released.
    pub grace: Duration,
    /// Progress is written to the database and broadcast at most this often.
    pub progress_every: Duration,
}

impl Default for WorkerOptions {
    fn default() -> Self {
        WorkerOptions {
            fit: sysid_plugins::fit,
            poll: Duration::from_millis(250),
            grace: Duration::from_secs(10),
            progress_every: Duration::from_millis(250),
        }
    }
}

impl App {
    /// Starts the workers; they stop claiming when `shutdown` turns true (or its sender is
    /// dropped) and finish or release the jobs they hold. The handle completes when they have.
    pub fn start_workers(&self, shutdown: watch::Receiver<bool>) -> tokio::task::JoinHandle<()> {
        self.start_workers_with(shutdown, WorkerOptions::default())
    }

    /// [`App::start_workers`] with other options.
    pub(crate) fn start_workers_with(
        &self,
        shutdown: watch::Receiver<bool>,
        options: WorkerOptions,
    ) -> tokio::task::JoinHandle<()> {
        tokio::spawn(claim_loop(self.clone(), shutdown, options))
    }

    /// Broadcasts the job's current row (best effort: no subscriber is fine).
    pub(crate) fn publish_job(&self, job: &JobRow) {
        let _ = self.inner.job_events.send(JobEvent {
            fleet_id: job.fleet_id,
            job: job.to_pb(),
        });
    }
}

/// Resolves when `shutdown` is true or its sender is gone.
async fn stopped(mut shutdown: watch::Receiver<bool>) {
    let _ = shutdown.wait_for(|stop| *stop).await;
}

async fn claim_loop(app: App, shutdown: watch::Receiver<bool>, options: WorkerOptions) {
    let slots = Arc::new(Semaphore::new(app.inner.config.workers));
    let mut wake = app.inner.job_events.subscribe();
    let mut tasks = JoinSet::new();
    let stop = stopped(shutdown.clone());
    tokio::pin!(stop);
    loop {
        while tasks.try_join_next().is_some() {}
        let permit = tokio::select! {
            biased;
            _ = &mut stop => break,
            permit = slots.clone().acquire_owned() => match permit {
                Ok(permit) => permit,
                Err(_) => break,
            },
        };
        // Submissions before this point are seen by the claim below; only later ones matter.
        while !matches!(wake.try_recv(), Err(broadcast::error::TryRecvError::Empty)) {}
        match claim(&app).await {
            Ok(Some((job, lease))) => {
                tasks.spawn(run_job(
                    app.clone(),
                    job,
                    lease,
                    permit,
                    options.clone(),
                    shutdown.clone(),
                ));
            }
            Ok(None) => {
                drop(permit);
                tokio::select! {
                    biased;
                    _ = &mut stop => break,
                    _ = wait_for_submission(&mut wake, options.poll) => {}
                }
            }
            Err(e) => {
                drop(permit);
                tracing::warn!(error = %e, "claiming a job failed; retrying");
                tokio::select! {
                    biased;
                    _ = &mut stop => break,
                    _ = tokio::time::sleep(options.poll) => {}
                }
            }
        }
    }
    while tasks.join_next().await.is_some() {}
}

/// Returns when a job is queued in this process or after `poll`.
async fn wait_for_submission(wake: &mut broadcast::Receiver<JobEvent>, poll: Duration) {
    let deadline = tokio::time::Instant::now() + poll;
    loop {
        tokio::select! {
            event = wake.recv() => match event {
                Ok(e) if e.job.state == pb::JobState::Queued as i32 => return,
                Ok(_) => {}
                Err(broadcast::error::RecvError::Lagged(_)) => return,
                Err(broadcast::error::RecvError::Closed) => {
                    tokio::time::sleep_until(deadline).await;
                    return;
                }
            },
            _ = tokio::time::sleep_until(deadline) => return,
        }
    }
}

/// Ends the attempts whose worker died on their last allowed attempt (`failed`) or after
/// cancellation was requested (`cancelled`), then claims the oldest claimable job: one whose
/// lease expired, else the first queued one.
async fn claim(app: &App) -> ApiResult<Option<(JobRow, String)>> {
    let db = &app.inner.db;
    let now = now_ms();
    let stamp = now_rfc3339();
    let ended: Vec<String> = sqlx::query_scalar(
        "UPDATE jobs SET \
           state = CASE WHEN cancel_requested = 1 THEN 'cancelled' ELSE 'failed' END, \
           error = CASE WHEN cancel_requested = 1 \
             THEN 'cancelled; its worker stopped before it could record the cancellation' \
             ELSE printf('gave up after %d attempts: the worker of every attempt stopped (killed, \
                or lost its lease) before finishing; see the attempt history', attempts) END, \
           lease_owner = NULL, lease_expires_ms = NULL, updated_at = ?1, \
           history_json = json_set(history_json, '$[#-1].ended_at', ?1, \
                                   '$[#-1].outcome', 'lease expired') \
         WHERE state = 'running' AND lease_expires_ms < ?2 \
           AND (attempts >= max_attempts OR cancel_requested = 1) \
         RETURNING id",
    )
    .bind(&stamp)
    .bind(now)
    .fetch_all(db)
    .await?;
    for id in ended {
        if let Some(job) = jobrow::fetch(db, &id).await? {
            tracing::warn!(job = %job.id, state = %job.state, "ended a job whose worker died");
            app.publish_job(&job);
        }
    }
    let lease = format!("{}/{}", app.inner.worker_id, new_id());
    let lease_until = now + lease_ms(app);
    let claimed: Option<String> = sqlx::query_scalar(
        "UPDATE jobs SET state = 'running', lease_owner = ?1, lease_expires_ms = ?2, \
           attempts = attempts + 1, progress = 0, stage = '', error = '', updated_at = ?3, \
           history_json = json_insert( \
             CASE WHEN state = 'running' \
               THEN json_set(history_json, '$[#-1].ended_at', ?3, '$[#-1].outcome', 'lease expired') \
               ELSE history_json END, \
             '$[#]', json_object('attempt', attempts + 1, 'worker', ?4, 'started_at', ?3, \
                                 'ended_at', NULL, 'outcome', 'running')) \
         WHERE id = COALESCE( \
           (SELECT id FROM jobs WHERE state = 'running' AND lease_expires_ms < ?5 \
              AND attempts < max_attempts AND cancel_requested = 0 ORDER BY seq LIMIT 1), \
           (SELECT id FROM jobs WHERE state = 'queued' ORDER BY seq LIMIT 1)) \
         RETURNING id",
    )
    .bind(&lease)
    .bind(lease_until)
    .bind(&stamp)
    .bind(&app.inner.worker_id)
    .bind(now)
    .fetch_optional(db)
    .await?;
    let Some(id) = claimed else {
        return Ok(None);
    };
    let job = jobrow::fetch(db, &id)
        .await?
        .ok_or_else(|| ApiError::internal(format!("claimed job `{id}` vanished")))?;
    Ok(Some((job, lease)))
}

fn lease_ms(app: &App) -> i64 {
    i64::try_from(app.inner.config.lease_secs.saturating_mul(1000)).unwrap_or(i64::MAX / 4)
}

/// How an attempt ended, before it is recorded.
enum Outcome {
    /// The success transaction committed.
    Succeeded { model_id: String },
    /// Cancellation seen by the success transaction (already recorded).
    CancelledRecorded,
    /// The fit stopped because cancellation was requested.
    Cancelled,
    /// A deterministic failure: retrying would fail the same way.
    Failed(String),
    /// A failure another attempt may not meet.
    Retry(String),
    /// Shutdown outlasted the grace period.
    Released,
    /// Another worker holds the job now; nothing may be written.
    LeaseLost,
}

async fn run_job(
    app: App,
    job: JobRow,
    lease: String,
    permit: OwnedSemaphorePermit,
    options: WorkerOptions,
    shutdown: watch::Receiver<bool>,
) {
    let _permit = permit;
    let started = Instant::now();
    let cancel = Arc::new(AtomicBool::new(job.cancel_requested));
    if let Ok(mut running) = app.inner.running.lock() {
        running.insert(job.id.clone(), cancel.clone());
    }
    app.publish_job(&job);
    tracing::info!(job = %job.id, attempt = job.attempts, estimator = %job.estimator, "job started");
    let outcome = attempt(&app, &job, &lease, &cancel, &options, shutdown).await;
    if let Ok(mut running) = app.inner.running.lock()
        && running
            .get(&job.id)
            .is_some_and(|c| Arc::ptr_eq(c, &cancel))
    {
        running.remove(&job.id);
    }
    let label = match &outcome {
        Outcome::Succeeded { .. } => "succeeded",
        Outcome::CancelledRecorded | Outcome::Cancelled => "cancelled",
        Outcome::Failed(_) => "failed",
        Outcome::Retry(_) if job.attempts >= job.max_attempts => "failed",
        Outcome::Retry(_) => "retry",
        Outcome::Released => "released",
        Outcome::LeaseLost => "lease_lost",
    };
    if let Err(e) = record(&app, &job, &lease, &outcome).await {
        // The lease runs out and the job is claimed again: nothing is lost.
        tracing::error!(job = %job.id, error = %e, "recording the end of an attempt failed");
    }
    app.metrics()
        .fit_finished(&job.estimator, label, started.elapsed().as_secs_f64());
    tracing::info!(job = %job.id, outcome = label, seconds = started.elapsed().as_secs_f64(), "job attempt ended");
    if let Ok(Some(row)) = jobrow::fetch(&app.inner.db, &job.id).await {
        app.publish_job(&row);
    }
    if let Outcome::Succeeded { model_id } = &outcome {
        match app.model_by_id(job.fleet_id, model_id).await {
            Ok(model) => {
                let _ = app.inner.model_events.send(ModelEvent {
                    fleet_id: job.fleet_id,
                    model,
                });
            }
            Err(e) => tracing::warn!(model = %model_id, error = %e, "cannot broadcast a new model"),
        }
    }
}

/// Writes the end of the attempt (the success transaction has already written its own).
async fn record(app: &App, job: &JobRow, lease: &str, outcome: &Outcome) -> ApiResult<()> {
    let db = &app.inner.db;
    let now = now_rfc3339();
    let mut conn = db.acquire().await?;
    match outcome {
        Outcome::Succeeded { .. } | Outcome::CancelledRecorded | Outcome::LeaseLost => {}
        Outcome::Cancelled => {
            commit::finish(
                &mut conn,
                job,
                lease,
                "cancelled",
                "cancelled while running",
                None,
                &now,
            )
            .await?;
        }
        Outcome::Failed(msg) => {
            commit::finish(&mut conn, job, lease, "failed", msg, None, &now).await?;
        }
        Outcome::Retry(msg) if job.attempts >= job.max_attempts => {
            let msg = format!(
                "{msg} (attempt {} of {}; no attempts left)",
                job.attempts, job.max_attempts
            );
            commit::finish(&mut conn, job, lease, "failed", &msg, None, &now).await?;
        }
        Outcome::Retry(msg) => {
            requeue(db, job, lease, "retry", msg, false, &now).await?;
        }
        Outcome::Released => {
            requeue(db, job, lease, "released", "", true, &now).await?;
        }
    }
    Ok(())
}

/// Puts the attempt's job back in the queue; a released attempt is not counted.
async fn requeue(
    db: &SqlitePool,
    job: &JobRow,
    lease: &str,
    outcome: &str,
    error: &str,
    uncount: bool,
    now: &str,
) -> ApiResult<()> {
    sqlx::query(
        "UPDATE jobs SET state = 'queued', lease_owner = NULL, lease_expires_ms = NULL, \
           attempts = attempts - ?1, error = ?2, updated_at = ?3, \
           history_json = json_set(history_json, '$[#-1].ended_at', ?3, '$[#-1].outcome', ?4, \
                                   '$[#-1].error', ?2) \
         WHERE id = ?5 AND lease_owner = ?6 AND state = 'running'",
    )
    .bind(i64::from(uncount))
    .bind(error)
    .bind(now)
    .bind(outcome)
    .bind(&job.id)
    .bind(lease)
    .execute(db)
    .await?;
    Ok(())
}

/// True for plugin errors that another attempt would meet again.
fn deterministic(code: Code) -> bool {
    matches!(
        code,
        Code::InvalidArgument | Code::FailedPrecondition | Code::NotFound
    )
}

/// Runs one attempt: load the log, fit on the CPU pool while renewing the lease and writing
/// progress, then the success transaction.
async fn attempt(
    app: &App,
    job: &JobRow,
    lease: &str,
    cancel: &Arc<AtomicBool>,
    options: &WorkerOptions,
    shutdown: watch::Receiver<bool>,
) -> Outcome {
    let req = match job.request() {
        Ok(req) => req,
        Err(e) => return Outcome::Failed(e.message),
    };
    let log = match app.load_log(job.fleet_id, &job.log_id).await {
        Ok(log) => log,
        Err(e) if deterministic(e.code) => {
            return Outcome::Failed(format!("cannot load log `{}`: {e}", job.log_id));
        }
        Err(e) => return Outcome::Retry(format!("cannot load log `{}`: {e}", job.log_id)),
    };
    let (done_tx, mut done_rx) = oneshot::channel();
    let (progress_tx, mut progress_rx) = watch::channel((0.0f64, String::new()));
    let progress: sysid_core::estimator::ProgressFn = Arc::new(move |fraction, stage| {
        progress_tx.send_replace((fraction, stage.to_string()));
    });
    let ctx = FitContext::new(cancel.clone(), Some(progress), req.seed);
    let fit_req = req.fit_request();
    let fit = options.fit;
    app.inner.cpu.spawn(move || {
        let result = std::panic::catch_unwind(AssertUnwindSafe(|| fit(&log, &fit_req, &ctx)));
        let _ = done_tx.send(result);
    });

    let start = tokio::time::Instant::now();
    let heartbeat_every = Duration::from_secs(app.inner.config.heartbeat_secs);
    let mut heartbeat = tokio::time::interval_at(start + heartbeat_every, heartbeat_every);
    let mut progress_tick =
        tokio::time::interval_at(start + options.progress_every, options.progress_every);
    let stop = stopped(shutdown);
    tokio::pin!(stop);
    let grace = tokio::time::sleep(Duration::from_secs(365 * 24 * 3600));
    tokio::pin!(grace);
    let mut stopping = false;
    let result = loop {
        tokio::select! {
            result = &mut done_rx => break result,
            _ = heartbeat.tick() => match renew(&app.inner.db, &job.id, lease, lease_ms(app)).await {
                Ok(Some(cancel_requested)) => {
                    if cancel_requested {
                        cancel.store(true, Ordering::Relaxed);
                    }
                }
                Ok(None) => {
                    cancel.store(true, Ordering::Relaxed);
                    tracing::warn!(job = %job.id, "lost the lease of a running job; abandoning it");
                    return Outcome::LeaseLost;
                }
                Err(e) => tracing::warn!(job = %job.id, error = %e, "lease renewal failed"),
            },
            _ = progress_tick.tick() => {
                if progress_rx.has_changed().unwrap_or(false) {
                    let (fraction, stage) = progress_rx.borrow_and_update().clone();
                    write_progress(app, job, lease, fraction, &stage).await;
                }
            }
            _ = &mut stop, if !stopping => {
                stopping = true;
                grace.as_mut().reset(tokio::time::Instant::now() + options.grace);
            }
            _ = &mut grace, if stopping => {
                cancel.store(true, Ordering::Relaxed);
                return Outcome::Released;
            }
        }
    };
    let report = match result {
        Ok(Ok(Ok(report))) => report,
        Ok(Ok(Err(sysid_core::Error::Cancelled))) => return Outcome::Cancelled,
        Ok(Ok(Err(e))) => {
            let e = ApiError::from(e);
            return if deterministic(e.code) {
                Outcome::Failed(e.to_string())
            } else {
                Outcome::Retry(e.to_string())
            };
        }
        Ok(Err(panic)) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            return Outcome::Retry(format!("the estimator panicked (a bug): {what}"));
        }
        Err(_) => return Outcome::Retry("the fit ended without a result".into()),
    };
    match commit_report(app, job, lease, &req, &report).await {
        Ok(Committed::Model { model_id }) => Outcome::Succeeded { model_id },
        Ok(Committed::Cancelled) => Outcome::CancelledRecorded,
        Ok(Committed::LeaseLost) => Outcome::LeaseLost,
        Err(e) if deterministic(e.code) => Outcome::Failed(e.to_string()),
        Err(e) => Outcome::Retry(format!("writing the model failed: {e}")),
    }
}

async fn commit_report(
    app: &App,
    job: &JobRow,
    lease: &str,
    req: &jobrow::StoredRequest,
    report: &FitReport,
) -> ApiResult<Committed> {
    // Bracketed so that GetLatestModel never answers from memory across this commit (see
    // `app::memo`).
    app.inner.memo.commit_started();
    let result = commit_in_transaction(app, job, lease, req, report).await;
    app.inner.memo.commit_finished();
    result
}

async fn commit_in_transaction(
    app: &App,
    job: &JobRow,
    lease: &str,
    req: &jobrow::StoredRequest,
    report: &FitReport,
) -> ApiResult<Committed> {
    let mut tx = app.inner.db.begin_with("BEGIN IMMEDIATE").await?;
    let committed = commit::commit_success(&mut tx, job, lease, req, report).await?;
    match committed {
        Committed::LeaseLost => tx.rollback().await?,
        _ => tx.commit().await?,
    }
    Ok(committed)
}

/// Extends the lease; `Some(cancel_requested)` while it is still ours, `None` once it is not.
async fn renew(db: &SqlitePool, id: &str, lease: &str, lease_ms: i64) -> ApiResult<Option<bool>> {
    Ok(sqlx::query_scalar(
        "UPDATE jobs SET lease_expires_ms = ? WHERE id = ? AND lease_owner = ? AND state = 'running' \
         RETURNING cancel_requested",
    )
    .bind(now_ms() + lease_ms)
    .bind(id)
    .bind(lease)
    .fetch_optional(db)
    .await?)
}

async fn write_progress(app: &App, job: &JobRow, lease: &str, fraction: f64, stage: &str) {
    let now = now_rfc3339();
    let written = sqlx::query(
        "UPDATE jobs SET progress = ?, stage = ?, updated_at = ? \
         WHERE id = ? AND lease_owner = ? AND state = 'running'",
    )
    .bind(fraction)
    .bind(stage)
    .bind(&now)
    .bind(&job.id)
    .bind(lease)
    .execute(&app.inner.db)
    .await;
    match written {
        Ok(done) if done.rows_affected() == 1 => {
            let mut row = job.clone();
            row.progress = fraction;
            row.stage = stage.to_string();
            row.updated_at = now;
            row.state = jobrow::RUNNING.into();
            app.publish_job(&row);
        }
        Ok(_) => {}
        Err(e) => tracing::warn!(job = %job.id, error = %e, "writing progress failed"),
    }
}

#[cfg(test)]
mod tests;
