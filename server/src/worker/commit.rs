//! The success transaction: the model row with the next version of its (vehicle, name), its
//! parameters, metrics and drift rows, and the job's `succeeded` state, all or nothing, and only
//! while the worker still holds the job's lease.
//!
//! Exactly once: the transaction starts with `BEGIN IMMEDIATE`, so it holds SQLite's write lock
//! from its first statement and nothing can change between the lease check and the commit;
//! `models.job_id` is UNIQUE, so even a worker that somehow lost the race cannot write a second
//! model for the job.

use sqlx::SqliteConnection;
use sysid_core::FitReport;

use super::jobrow::{JobRow, StoredRequest};
use crate::app::{new_id, now_rfc3339};
use crate::error::{ApiError, ApiResult};

/// A parameter drifts when it moved more than this many combined standard errors.
pub(crate) const DRIFT_SIGMAS: f64 = 3.0;

/// What the success transaction did.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Committed {
    /// The model was written (or an earlier attempt had written it) and the job succeeded.
    Model {
        /// The model's id.
        model_id: String,
    },
    /// Cancellation was requested while the fit ran: the job is cancelled, no model written.
    Cancelled,
    /// The lease is no longer this worker's: nothing was written.
    LeaseLost,
}

/// One parameter of a model.
#[derive(sqlx::FromRow)]
struct Param {
    name: String,
    value: f64,
    std: Option<f64>,
}

/// `|cur - prev| / sqrt(std_cur^2 + std_prev^2)` when both standard errors are known and the
/// combined one is positive.
pub(crate) fn drift_sigmas(
    cur: f64,
    cur_std: Option<f64>,
    prev: f64,
    prev_std: Option<f64>,
) -> Option<f64> {
    let (a, b) = (cur_std?, prev_std?);
    let band = (a * a + b * b).sqrt();
    let sigmas = (cur - prev).abs() / band;
    (band > 0.0 && sigmas.is_finite()).then_some(sigmas)
}

/// The numeric entries of a metrics object (non-numbers such as verdict strings are skipped,
/// as are non-finite values, which serialise as `null`).
fn numeric_metrics(metrics: &impl serde::Serialize) -> Vec<(String, f64)> {
    match serde_json::to_value(metrics) {
        Ok(serde_json::Value::Object(map)) => map
            .into_iter()
            .filter_map(|(k, v)| v.as_f64().filter(|x| x.is_finite()).map(|x| (k, x)))
            .collect(),
        _ => Vec::new(),
    }
}

/// Runs the success transaction for `job` under `lease`.
pub(crate) async fn commit_success(
    conn: &mut SqliteConnection,
    job: &JobRow,
    lease: &str,
    req: &StoredRequest,
    report: &FitReport,
) -> ApiResult<Committed> {
    if let Some(p) = report.parameters.iter().find(|p| !p.value.is_finite()) {
        return Err(ApiError::new(
            crate::error::Code::FailedPrecondition,
            format!(
                "the estimator returned a non-finite value for parameter `{}`; the data cannot \
                 support this model: choose another window, channels or orders",
                p.name
            ),
        ));
    }
    let now = now_rfc3339();
    let cancel: Option<bool> = sqlx::query_scalar(
        "SELECT cancel_requested FROM jobs WHERE id = ? AND lease_owner = ? AND state = 'running'",
    )
    .bind(&job.id)
    .bind(lease)
    .fetch_optional(&mut *conn)
    .await?;
    match cancel {
        None => return Ok(Committed::LeaseLost),
        Some(true) => {
            finish(
                conn,
                job,
                lease,
                "cancelled",
                "cancelled while running",
                None,
                &now,
            )
            .await?;
            return Ok(Committed::Cancelled);
        }
        Some(false) => {}
    }
    let earlier: Option<String> = sqlx::query_scalar("SELECT id FROM models WHERE job_id = ?")
        .bind(&job.id)
        .fetch_optional(&mut *conn)
        .await?;
    if let Some(model_id) = earlier {
        finish(conn, job, lease, "succeeded", "", Some(&model_id), &now).await?;
        return Ok(Committed::Model { model_id });
    }
    let previous: Option<(String, i64)> = sqlx::query_as(
        "SELECT id, version FROM models WHERE vehicle_id = ? AND name = ? \
         ORDER BY version DESC LIMIT 1",
    )
    .bind(job.vehicle_id)
    .bind(&job.name)
    .fetch_optional(&mut *conn)
    .await?;
    let version = previous.as_ref().map_or(1, |(_, v)| v + 1);
    let model_id = new_id();
    let window = to_json(&req.window)?;
    let validation = to_json(&req.validation)?;
    let params = to_json(&req.params)?;
    let report_json = to_json(report)?;
    let inserted = sqlx::query(
        "INSERT INTO models (id, fleet_id, vehicle_id, name, version, job_id, log_id, estimator, \
         estimator_version, params_json, window_json, validation_json, report_json, created_at) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT (job_id) DO NOTHING",
    )
    .bind(&model_id)
    .bind(job.fleet_id)
    .bind(job.vehicle_id)
    .bind(&job.name)
    .bind(version)
    .bind(&job.id)
    .bind(&job.log_id)
    .bind(&report.estimator)
    .bind(i64::from(report.estimator_version))
    .bind(params)
    .bind(window)
    .bind(validation)
    .bind(report_json)
    .bind(&now)
    .execute(&mut *conn)
    .await?;
    if inserted.rows_affected() == 0 {
        return Err(ApiError::internal(format!(
            "job `{}` already has a model although none was found a moment ago",
            job.id
        )));
    }
    for (ord, p) in report.parameters.iter().enumerate() {
        sqlx::query(
            "INSERT INTO model_parameters (model_id, ord, name, value, std) VALUES (?, ?, ?, ?, ?)",
        )
        .bind(&model_id)
        .bind(ord as i64)
        .bind(&p.name)
        .bind(p.value)
        .bind(p.std.filter(|s| s.is_finite()))
        .execute(&mut *conn)
        .await?;
    }
    let segments = [
        ("estimation", Some(&report.metrics.estimation)),
        ("validation", report.metrics.validation.as_ref()),
    ];
    for (segment, metrics) in segments {
        let Some(metrics) = metrics else { continue };
        for (key, value) in numeric_metrics(metrics) {
            sqlx::query(
                "INSERT INTO model_metrics (model_id, segment, key, value) VALUES (?, ?, ?, ?)",
            )
            .bind(&model_id)
            .bind(segment)
            .bind(&key)
            .bind(value)
            .execute(&mut *conn)
            .await?;
        }
    }
    if let Some((previous_id, _)) = &previous {
        let before: Vec<Param> =
            sqlx::query_as("SELECT name, value, std FROM model_parameters WHERE model_id = ?")
                .bind(previous_id)
                .fetch_all(&mut *conn)
                .await?;
        for p in &report.parameters {
            let Some(b) = before.iter().find(|b| b.name == p.name) else {
                continue;
            };
            let Some(sigmas) = drift_sigmas(p.value, p.std, b.value, b.std) else {
                continue;
            };
            if sigmas > DRIFT_SIGMAS {
                sqlx::query(
                    "INSERT INTO drift (model_id, parameter, previous_model_id, previous, current, \
                     sigmas) VALUES (?, ?, ?, ?, ?, ?)",
                )
                .bind(&model_id)
                .bind(&p.name)
                .bind(previous_id)
                .bind(b.value)
                .bind(p.value)
                .bind(sigmas)
                .execute(&mut *conn)
                .await?;
            }
        }
    }
    finish(conn, job, lease, "succeeded", "", Some(&model_id), &now).await?;
    Ok(Committed::Model { model_id })
}

/// Ends the attempt held under `lease` in `state`, closing its history entry.
pub(crate) async fn finish(
    conn: &mut SqliteConnection,
    job: &JobRow,
    lease: &str,
    state: &str,
    error: &str,
    model_id: Option<&str>,
    now: &str,
) -> ApiResult<bool> {
    let done = sqlx::query(
        "UPDATE jobs SET state = ?1, error = ?2, model_id = COALESCE(?3, model_id), \
         progress = CASE WHEN ?1 = 'succeeded' THEN 1.0 ELSE progress END, \
         stage = CASE WHEN ?1 = 'succeeded' THEN 'done' ELSE stage END, \
         lease_owner = NULL, lease_expires_ms = NULL, updated_at = ?4, \
         history_json = json_set(history_json, '$[#-1].ended_at', ?4, '$[#-1].outcome', ?1, \
                                 '$[#-1].error', ?2) \
         WHERE id = ?5 AND lease_owner = ?6 AND state = 'running'",
    )
    .bind(state)
    .bind(error)
    .bind(model_id)
    .bind(now)
    .bind(&job.id)
    .bind(lease)
    .execute(&mut *conn)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// JSON text of a stored value.
fn to_json<T: serde::Serialize + ?Sized>(v: &T) -> ApiResult<String> {
    serde_json::to_string(v)
        .map_err(|e| ApiError::internal(format!("cannot serialise a model field: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drift_is_measured_in_combined_standard_errors_and_needs_both() {
        // |1.5 - 1.0| / sqrt(0.1^2 + 0.1^2) = 0.5 / 0.141421... = 3.5355...
        let s = drift_sigmas(1.5, Some(0.1), 1.0, Some(0.1)).unwrap_or(f64::NAN);
        assert!((s - 3.535_533_905_932_738).abs() < 1e-12, "{s}");
        assert_eq!(drift_sigmas(1.5, None, 1.0, Some(0.1)), None);
        assert_eq!(drift_sigmas(1.5, Some(0.0), 1.0, Some(0.0)), None);
    }
}
