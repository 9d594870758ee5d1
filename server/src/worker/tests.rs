//! Tests of the job calls and the workers, on a temporary data directory with the dryer data
//! (DaISy 96-006, `tests/fixtures/datasets/daisy/dryer.dat`) as the log.
#![allow(clippy::unwrap_used)]

use std::sync::Arc;
use std::time::Duration;

use futures::StreamExt;
use sysid_core::{FitContext, FitReport, FlightLog};
use sysid_plugins::FitRequest;
use tokio::sync::watch;

use super::WorkerOptions;
use super::jobrow;
use crate::app::{App, now_ms, now_rfc3339, pb};
use crate::auth::{Principal, Role};
use crate::config::Config;
use crate::error::Code;

/// The dryer data as a CSV file with columns `t,u,y` (Ts = 0.08 s, 1000 rows, 0..79.92 s).
fn dryer_csv() -> Vec<u8> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/datasets/daisy/dryer.dat"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let mut csv = String::from("t,u,y\n");
    for (k, line) in text.lines().enumerate() {
        let mut cols = line.split_whitespace();
        let (u, y) = (cols.next().unwrap(), cols.next().unwrap());
        csv.push_str(&format!("{},{u},{y}\n", k as f64 * 0.08));
    }
    csv.into_bytes()
}

/// One entry of `history_json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Attempt {
    attempt: i64,
    worker: String,
    started_at: String,
    ended_at: Option<String>,
    outcome: String,
    #[serde(default)]
    error: String,
}

struct Env {
    app: App,
    /// A write token of fleet `f`.
    p: Principal,
    /// A write token of another fleet, `g`.
    other: Principal,
    log_id: String,
    _dir: Arc<tempfile::TempDir>,
}

impl Env {
    /// An app with a fleet `f` whose vehicle `drone-1` has the dryer log uploaded, and a
    /// second vehicle `drone-2`; and a fleet `g`.
    async fn new(tweak: impl FnOnce(&mut Config)) -> Env {
        let dir = Arc::new(tempfile::tempdir().unwrap());
        let mut config = Config {
            data_dir: dir.path().into(),
            workers: 2,
            ..Config::default()
        };
        tweak(&mut config);
        let app = App::open(config).await.unwrap();
        let mut principals = Vec::new();
        for fleet in ["f", "g"] {
            let token = app.bootstrap_token(fleet, Role::Write, "").await.unwrap();
            principals.push(app.authenticate(Some(&token.token)).await.unwrap());
        }
        let other = principals.pop().unwrap();
        let p = principals.pop().unwrap();
        let bytes = dryer_csv();
        let meta = pb::UploadMetadata {
            vehicle: "drone-1".into(),
            file_name: "dryer.csv".into(),
            size: bytes.len() as u64,
            sha256: hex::encode(<sha2::Sha256 as sha2::Digest>::digest(&bytes)),
            format: String::new(),
        };
        let chunks = futures::stream::iter([Ok(bytes::Bytes::from(bytes))]);
        let log_id = app.upload_log(&p, meta, chunks).await.unwrap().log_id;
        app.ensure_vehicle(p.fleet_id, "drone-2").await.unwrap();
        Env {
            app,
            p,
            other,
            log_id,
            _dir: dir,
        }
    }

    async fn vehicle_id(&self, name: &str) -> i64 {
        sqlx::query_scalar("SELECT id FROM vehicles WHERE fleet_id = ? AND name = ?")
            .bind(self.p.fleet_id)
            .bind(name)
            .fetch_one(self.app.db())
            .await
            .unwrap()
    }

    /// A second app on the same data directory (another server process).
    async fn twin(&self) -> App {
        App::open(self.app.config().clone()).await.unwrap()
    }

    fn options(&self) -> WorkerOptions {
        WorkerOptions {
            poll: Duration::from_millis(20),
            progress_every: Duration::from_millis(20),
            ..WorkerOptions::default()
        }
    }

    fn arx(&self) -> pb::SubmitJobRequest {
        pb::SubmitJobRequest {
            log_id: self.log_id.clone(),
            estimator: "arx".into(),
            params: [("na", "2"), ("nb", "2"), ("nk", "3")]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            inputs: vec!["u".into()],
            output: "y".into(),
            name: "dryer".into(),
            ..Default::default()
        }
    }

    async fn submit(&self, req: pb::SubmitJobRequest) -> crate::error::ApiResult<pb::Job> {
        self.app.submit_job(&self.p, req).await
    }

    async fn job(&self, id: &str) -> pb::Job {
        self.app
            .get_job(&self.p, pb::GetJobRequest { job_id: id.into() })
            .await
            .unwrap()
    }

    /// Polls until the job is in `state` (panics after 5 s).
    async fn wait_for(&self, id: &str, state: pb::JobState) -> pb::Job {
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        loop {
            let job = self.job(id).await;
            if job.state == state as i32 {
                return job;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "job {id} never reached {state:?}: {job:?}"
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    async fn count(&self, sql: &'static str) -> i64 {
        sqlx::query_scalar(sql)
            .fetch_one(self.app.db())
            .await
            .unwrap()
    }

    async fn history(&self, id: &str) -> Vec<Attempt> {
        let json: String = sqlx::query_scalar("SELECT history_json FROM jobs WHERE id = ?")
            .bind(id)
            .fetch_one(self.app.db())
            .await
            .unwrap();
        serde_json::from_str(&json).unwrap()
    }
}

fn start(app: &App, options: WorkerOptions) -> (watch::Sender<bool>, tokio::task::JoinHandle<()>) {
    let (tx, rx) = watch::channel(false);
    let handle = app.start_workers_with(rx, options);
    (tx, handle)
}

async fn stop(tx: watch::Sender<bool>, handle: tokio::task::JoinHandle<()>) {
    tx.send_replace(true);
    tokio::time::timeout(Duration::from_secs(5), handle)
        .await
        .unwrap()
        .unwrap();
}

/// A fit that runs until cancelled (at most 5 s), reporting progress as it goes.
fn fit_until_cancelled(
    _: &FlightLog,
    _: &FitRequest,
    ctx: &FitContext,
) -> sysid_core::Result<FitReport> {
    for k in 0..1000 {
        ctx.check()?;
        ctx.progress(k as f64 / 1000.0, "waiting");
        std::thread::sleep(Duration::from_millis(5));
    }
    Err(sysid_core::Error::Internal("never cancelled".into()))
}

/// A fit that ignores cancellation and takes 400 ms.
fn fit_slowly(
    log: &FlightLog,
    req: &FitRequest,
    ctx: &FitContext,
) -> sysid_core::Result<FitReport> {
    std::thread::sleep(Duration::from_millis(400));
    sysid_plugins::fit(log, req, ctx)
}

fn fit_internal_error(
    _: &FlightLog,
    _: &FitRequest,
    _: &FitContext,
) -> sysid_core::Result<FitReport> {
    Err(sysid_core::Error::Internal("disk on fire".into()))
}

fn fit_data_error(_: &FlightLog, _: &FitRequest, _: &FitContext) -> sysid_core::Result<FitReport> {
    Err(sysid_core::Error::data(
        "input `u` is constant over the window",
    ))
}

#[tokio::test]
async fn bad_submissions_name_the_field_and_queue_nothing() {
    let env = Env::new(|_| {}).await;
    type Edit = Box<dyn Fn(&mut pb::SubmitJobRequest)>;
    let cases: Vec<(&str, Code, Edit)> = vec![
        (
            "log_id",
            Code::NotFound,
            Box::new(|r| r.log_id = "nope".into()),
        ),
        (
            "log_id",
            Code::InvalidArgument,
            Box::new(|r| r.log_id.clear()),
        ),
        (
            "estimator",
            Code::InvalidArgument,
            Box::new(|r| r.estimator = "magic".into()),
        ),
        (
            "params.na",
            Code::InvalidArgument,
            Box::new(|r| {
                r.params.insert("na".into(), "-1".into());
            }),
        ),
        (
            "params.zeta",
            Code::InvalidArgument,
            Box::new(|r| {
                r.params.insert("zeta".into(), "1".into());
            }),
        ),
        (
            "inputs",
            Code::InvalidArgument,
            Box::new(|r| r.inputs.clear()),
        ),
        (
            "inputs[1]",
            Code::InvalidArgument,
            Box::new(|r| r.inputs.push("IMU/GyrX".into())),
        ),
        (
            "inputs[0]",
            Code::InvalidArgument,
            Box::new(|r| r.inputs[0] = "2*u - v".into()),
        ),
        (
            "output",
            Code::InvalidArgument,
            Box::new(|r| r.output = "yy".into()),
        ),
        (
            "window",
            Code::InvalidArgument,
            Box::new(|r| {
                r.window = Some(pb::Window {
                    start: Some(10.0),
                    end: Some(500.0),
                });
            }),
        ),
        (
            "window",
            Code::InvalidArgument,
            Box::new(|r| {
                r.window = Some(pb::Window {
                    start: Some(30.0),
                    end: Some(20.0),
                });
            }),
        ),
        (
            "window.start",
            Code::InvalidArgument,
            Box::new(|r| {
                r.window = Some(pb::Window {
                    start: Some(f64::NAN),
                    end: None,
                });
            }),
        ),
        (
            "validation",
            Code::InvalidArgument,
            Box::new(|r| {
                r.validation = Some(pb::Window {
                    start: Some(70.0),
                    end: Some(90.0),
                });
            }),
        ),
        // Three samples: too few, a data error attributed to the validation window.
        (
            "validation",
            Code::FailedPrecondition,
            Box::new(|r| {
                r.validation = Some(pb::Window {
                    start: Some(70.0),
                    end: Some(70.2),
                });
            }),
        ),
        (
            "sample_time",
            Code::InvalidArgument,
            Box::new(|r| r.sample_time = Some(-0.1)),
        ),
        (
            "mode",
            Code::InvalidArgument,
            Box::new(|r| r.mode = "LOITER".into()),
        ),
        ("name", Code::InvalidArgument, Box::new(|r| r.name.clear())),
        (
            "name",
            Code::InvalidArgument,
            Box::new(|r| r.name = "roll rate!".into()),
        ),
        (
            "vehicle",
            Code::NotFound,
            Box::new(|r| r.vehicle = "ghost".into()),
        ),
        (
            "vehicle",
            Code::InvalidArgument,
            Box::new(|r| r.vehicle = "a/b".into()),
        ),
        (
            "input_interp",
            Code::InvalidArgument,
            Box::new(|r| r.input_interp = Some("cubic".into())),
        ),
        (
            "output_interp",
            Code::InvalidArgument,
            Box::new(|r| r.output_interp = Some("spline".into())),
        ),
        (
            "detrend",
            Code::InvalidArgument,
            Box::new(|r| r.detrend = Some("quadratic".into())),
        ),
    ];
    for (field, code, edit) in &cases {
        let mut req = env.arx();
        edit(&mut req);
        let e = env.submit(req.clone()).await.unwrap_err();
        assert_eq!(e.field.as_deref(), Some(*field), "{req:?}: {e}");
        assert_eq!(e.code, *code, "{req:?}: {e}");
    }
    assert_eq!(env.count("SELECT COUNT(*) FROM jobs").await, 0);
    // The same request unedited is accepted.
    let job = env.submit(env.arx()).await.unwrap();
    assert_eq!(job.state, pb::JobState::Queued as i32);
    assert_eq!(
        (job.vehicle.as_str(), job.name.as_str()),
        ("drone-1", "dryer")
    );
    assert_eq!(env.count("SELECT COUNT(*) FROM jobs").await, 1);
}

#[tokio::test]
async fn submission_needs_a_write_token() {
    let env = Env::new(|_| {}).await;
    let reader = Principal {
        role: Role::Read,
        ..env.p.clone()
    };
    let e = env.app.submit_job(&reader, env.arx()).await.unwrap_err();
    assert_eq!(e.code, Code::PermissionDenied);
    let e = env.app.submit_job(&env.other, env.arx()).await.unwrap_err();
    assert_eq!(
        (e.code, e.field.as_deref()),
        (Code::NotFound, Some("log_id"))
    );
}

#[tokio::test]
async fn the_stored_request_resolves_every_default() {
    let env = Env::new(|_| {}).await;
    let job = env.submit(env.arx()).await.unwrap();
    let json: String = sqlx::query_scalar("SELECT request_json FROM jobs WHERE id = ?")
        .bind(&job.job_id)
        .fetch_one(env.app.db())
        .await
        .unwrap();
    let stored: jobrow::StoredRequest = serde_json::from_str(&json).unwrap();
    assert_eq!(stored.vehicle, "drone-1");
    assert_eq!(stored.detrend, sysid_core::Detrend::None);
    assert_eq!(stored.input_interp, sysid_core::Interp::Zoh);
    assert_eq!(stored.output_interp, sysid_core::Interp::Linear);
    assert_eq!(stored.params["nk"], "3");
    let seq: Vec<i64> = sqlx::query_scalar("SELECT seq FROM jobs ORDER BY seq")
        .fetch_all(env.app.db())
        .await
        .unwrap();
    assert_eq!(seq, [1]);
    // Explicit choices are kept as given.
    let mut req = env.arx();
    req.split_gaps = true;
    req.detrend = Some("none".into());
    req.input_interp = Some("linear".into());
    req.sample_time = Some(0.16);
    let job = env.submit(req).await.unwrap();
    assert_eq!(env.count("SELECT MAX(seq) FROM jobs").await, 2);
    let json: String = sqlx::query_scalar("SELECT request_json FROM jobs WHERE id = ?")
        .bind(&job.job_id)
        .fetch_one(env.app.db())
        .await
        .unwrap();
    let stored: jobrow::StoredRequest = serde_json::from_str(&json).unwrap();
    let spec = stored.fit_request().spec;
    assert!(spec.split_gaps);
    assert_eq!(spec.detrend, sysid_core::Detrend::None);
    assert_eq!(spec.input_interp, sysid_core::Interp::Linear);
    assert_eq!(spec.sample_time, Some(0.16));
}

#[tokio::test]
async fn a_job_succeeds_with_its_model_parameters_and_metrics_and_the_next_gives_version_two_with_drift()
 {
    let env = Env::new(|_| {}).await;
    let (tx, handle) = start(&env.app, env.options());
    let first = env.submit(env.arx()).await.unwrap();
    let first = env.wait_for(&first.job_id, pb::JobState::Succeeded).await;
    assert_eq!(first.attempts, 1);
    assert_eq!(first.progress, 1.0);
    let (version, model_job): (i64, String) =
        sqlx::query_as("SELECT version, job_id FROM models WHERE id = ?")
            .bind(&first.model_id)
            .fetch_one(env.app.db())
            .await
            .unwrap();
    assert_eq!((version, model_job.as_str()), (1, first.job_id.as_str()));
    let names: Vec<String> =
        sqlx::query_scalar("SELECT name FROM model_parameters WHERE model_id = ? ORDER BY ord")
            .bind(&first.model_id)
            .fetch_all(env.app.db())
            .await
            .unwrap();
    assert_eq!(names, ["a1", "a2", "b3", "b4"]);
    let r2: f64 = sqlx::query_scalar(
        "SELECT value FROM model_metrics WHERE model_id = ? AND segment = 'estimation' AND key = 'r2'",
    )
    .bind(&first.model_id)
    .fetch_one(env.app.db())
    .await
    .unwrap();
    // Ljung's dryer is nearly linear: an ARX(2,2,3) predicts it one step ahead almost exactly.
    assert!(r2 > 0.99, "r2 = {r2}");
    let history = env.history(&first.job_id).await;
    assert_eq!(history.len(), 1);
    assert_eq!(history[0].outcome, "succeeded");
    assert!(history[0].ended_at.is_some());

    // Twice the output: a1, a2 stay exactly, b3, b4 double while their standard errors double,
    // so they move |b| / (sqrt(5) std) ~ tens of combined standard errors: drift; a does not.
    let mut doubled = env.arx();
    doubled.output = "2*y".into();
    doubled.validation = Some(pb::Window {
        start: Some(60.0),
        end: None,
    });
    let second = env.submit(doubled).await.unwrap();
    let second = env.wait_for(&second.job_id, pb::JobState::Succeeded).await;
    let version: i64 = sqlx::query_scalar("SELECT version FROM models WHERE id = ?")
        .bind(&second.model_id)
        .fetch_one(env.app.db())
        .await
        .unwrap();
    assert_eq!(version, 2);
    let drift: Vec<(String, String, f64)> = sqlx::query_as(
        "SELECT parameter, previous_model_id, sigmas FROM drift WHERE model_id = ? ORDER BY parameter",
    )
    .bind(&second.model_id)
    .fetch_all(env.app.db())
    .await
    .unwrap();
    let flagged: Vec<&str> = drift.iter().map(|(p, _, _)| p.as_str()).collect();
    assert_eq!(flagged, ["b3", "b4"], "{drift:?}");
    for (_, previous, sigmas) in &drift {
        assert_eq!(previous, &first.model_id);
        assert!(*sigmas > 3.0);
    }
    let validation_metrics: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM model_metrics WHERE model_id = ? AND segment = 'validation'",
    )
    .bind(&second.model_id)
    .fetch_one(env.app.db())
    .await
    .unwrap();
    assert!(validation_metrics >= 8, "{validation_metrics}");
    // Another vehicle starts its own numbering.
    let mut other = env.arx();
    other.vehicle = "drone-2".into();
    let third = env.submit(other).await.unwrap();
    let third = env.wait_for(&third.job_id, pb::JobState::Succeeded).await;
    let version: i64 = sqlx::query_scalar("SELECT version FROM models WHERE id = ?")
        .bind(&third.model_id)
        .fetch_one(env.app.db())
        .await
        .unwrap();
    assert_eq!(version, 1);
    let (report_json, window_json, params_json): (String, String, String) =
        sqlx::query_as("SELECT report_json, window_json, params_json FROM models WHERE id = ?")
            .bind(&second.model_id)
            .fetch_one(env.app.db())
            .await
            .unwrap();
    let report: FitReport = serde_json::from_str(&report_json).unwrap();
    assert_eq!(report.estimator, "arx");
    assert!(report.metrics.validation.is_some());
    assert_eq!(window_json, r#"{"start":null,"end":null}"#);
    assert_eq!(params_json, r#"{"na":"2","nb":"2","nk":"3"}"#);
    stop(tx, handle).await;
}

#[tokio::test]
async fn the_latest_model_is_the_new_version_as_soon_as_its_job_shows_succeeded() {
    let env = Env::new(|_| {}).await;
    let (tx, handle) = start(&env.app, env.options());
    let latest = |include_series| pb::GetLatestModelRequest {
        vehicle: "drone-1".into(),
        name: "dryer".into(),
        include_series,
    };
    for version in 1..=3u32 {
        let job = env.submit(env.arx()).await.unwrap();
        let job = env.wait_for(&job.job_id, pb::JobState::Succeeded).await;
        // Asked twice, so the second answer comes from memory when the first was remembered.
        for _ in 0..2 {
            let m = env
                .app
                .get_latest_model(&env.p, latest(false))
                .await
                .unwrap();
            assert_eq!(
                (m.version, m.model_id.as_str()),
                (version, job.model_id.as_str())
            );
            let report: serde_json::Value = serde_json::from_str(&m.report_json).unwrap();
            assert!(report.get("series").is_none());
            assert_eq!(report["estimator"], "arx");
        }
        let whole = env
            .app
            .get_latest_model(&env.p, latest(true))
            .await
            .unwrap();
        assert_eq!(whole.model_id, job.model_id);
        let report: serde_json::Value = serde_json::from_str(&whole.report_json).unwrap();
        assert!(report["series"].is_object(), "{}", whole.report_json);
    }
    // Another fleet's token never sees it, remembered or not.
    let e = env
        .app
        .get_latest_model(&env.other, latest(false))
        .await
        .unwrap_err();
    assert_eq!(e.code, crate::error::Code::NotFound);
    stop(tx, handle).await;
}

#[tokio::test]
async fn a_new_model_is_broadcast_after_its_commit() {
    let env = Env::new(|_| {}).await;
    let mut models = env.app.inner.model_events.subscribe();
    let (tx, handle) = start(&env.app, env.options());
    let job = env.submit(env.arx()).await.unwrap();
    let event = tokio::time::timeout(Duration::from_secs(5), models.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(event.fleet_id, 1);
    assert_eq!(event.model.job_id, job.job_id);
    assert_eq!(event.model.version, 1);
    assert_eq!(event.model.parameters.len(), 4);
    stop(tx, handle).await;
}

#[tokio::test]
async fn a_submission_wakes_an_idle_worker_at_once() {
    let env = Env::new(|_| {}).await;
    let options = WorkerOptions {
        poll: Duration::from_secs(60),
        ..env.options()
    };
    let (tx, handle) = start(&env.app, options);
    tokio::time::sleep(Duration::from_millis(50)).await;
    let started = std::time::Instant::now();
    let job = env.submit(env.arx()).await.unwrap();
    env.wait_for(&job.job_id, pb::JobState::Succeeded).await;
    assert!(
        started.elapsed() < Duration::from_secs(3),
        "{:?}",
        started.elapsed()
    );
    stop(tx, handle).await;
}

#[tokio::test]
async fn a_queued_job_is_cancelled_at_once_and_never_runs() {
    let env = Env::new(|_| {}).await;
    let job = env.submit(env.arx()).await.unwrap();
    let cancel = pb::CancelJobRequest {
        job_id: job.job_id.clone(),
    };
    let cancelled = env.app.cancel_job(&env.p, cancel.clone()).await.unwrap();
    assert_eq!(cancelled.state, pb::JobState::Cancelled as i32);
    let again = env.app.cancel_job(&env.p, cancel).await.unwrap_err();
    assert_eq!(again.code, Code::FailedPrecondition);
    let (tx, handle) = start(&env.app, env.options());
    tokio::time::sleep(Duration::from_millis(100)).await;
    stop(tx, handle).await;
    assert_eq!(env.count("SELECT COUNT(*) FROM models").await, 0);
    assert_eq!(env.job(&job.job_id).await.attempts, 0);
}

#[tokio::test]
async fn a_running_fit_stops_through_its_cancellation_flag_and_the_watch_ends_cancelled() {
    let env = Env::new(|_| {}).await;
    let options = WorkerOptions {
        fit: fit_until_cancelled,
        ..env.options()
    };
    let (tx, handle) = start(&env.app, options);
    let job = env.submit(env.arx()).await.unwrap();
    let mut watch = env
        .app
        .watch_job(
            &env.p,
            pb::WatchJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap();
    // Wait for progress from the fit itself, then cancel.
    let mut seen = Vec::new();
    while let Some(update) = watch.next().await {
        let update = update.unwrap();
        seen.push(update.clone());
        if update.progress > 0.0 && update.stage == "waiting" {
            break;
        }
    }
    // The worker may claim the job before the watch reads it.
    assert_ne!(seen[0].state, pb::JobState::Succeeded as i32, "{seen:?}");
    let t0 = std::time::Instant::now();
    let running = env
        .app
        .cancel_job(
            &env.p,
            pb::CancelJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap();
    assert_eq!(running.state, pb::JobState::Running as i32);
    let rest: Vec<pb::Job> = watch.map(|u| u.unwrap()).collect().await;
    let last = rest.last().unwrap();
    assert_eq!(last.state, pb::JobState::Cancelled as i32, "{rest:?}");
    assert!(t0.elapsed() < Duration::from_secs(1), "{:?}", t0.elapsed());
    assert_eq!(env.count("SELECT COUNT(*) FROM models").await, 0);
    assert!(env.app.inner.running.lock().unwrap().is_empty());
    let history = env.history(&job.job_id).await;
    assert_eq!(history.len(), 1);
    assert_eq!(history[0].outcome, "cancelled");
    stop(tx, handle).await;
}

// Timing-dependent: on a quiet machine ARMAX by ELS with tol = 0 can reach an exact fixed point
// on the dryer data (1000 samples) before the cancel arrives, and the job then succeeds. The
// cancellation mechanism itself is covered deterministically by
// `a_running_fit_stops_through_its_cancellation_flag_and_the_watch_ends_cancelled`.
#[ignore = "timing-dependent; run with --ignored on a loaded machine"]
#[tokio::test]
async fn a_real_estimator_polling_its_context_is_cancelled_mid_fit() {
    let env = Env::new(|_| {}).await;
    let (tx, handle) = start(&env.app, env.options());
    // ARMAX by ELS with tolerance 0 iterates until max_iter; each pass is one sweep over the
    // data and the fit checks the flag between passes.
    let mut req = env.arx();
    req.estimator = "armax".into();
    req.params = [
        ("na", "2"),
        ("nb", "2"),
        ("nc", "2"),
        ("nk", "3"),
        ("tol", "0"),
        ("max_iter", "10000"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    let job = env.submit(req).await.unwrap();
    let job = env.wait_for(&job.job_id, pb::JobState::Running).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    env.app
        .cancel_job(
            &env.p,
            pb::CancelJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap();
    let done = env.wait_for(&job.job_id, pb::JobState::Cancelled).await;
    assert!(done.progress > 0.0, "{done:?}");
    assert_eq!(env.count("SELECT COUNT(*) FROM models").await, 0);
    stop(tx, handle).await;
}

/// Marks `id` as running under a dead worker whose lease ran out, after `attempts` attempts.
async fn orphan(env: &Env, id: &str, attempts: i64) {
    let history: Vec<Attempt> = (1..=attempts)
        .map(|n| Attempt {
            attempt: n,
            worker: "dead-worker".into(),
            started_at: now_rfc3339(),
            ended_at: None,
            outcome: "running".into(),
            error: String::new(),
        })
        .collect();
    sqlx::query(
        "UPDATE jobs SET state = 'running', lease_owner = 'dead-worker/1', lease_expires_ms = ?, \
         attempts = ?, history_json = ? WHERE id = ?",
    )
    .bind(now_ms() - 1000)
    .bind(attempts)
    .bind(serde_json::to_string(&history).unwrap())
    .bind(id)
    .execute(env.app.db())
    .await
    .unwrap();
}

#[tokio::test]
async fn a_job_whose_lease_expired_is_claimed_again_and_succeeds() {
    let env = Env::new(|_| {}).await;
    let job = env.submit(env.arx()).await.unwrap();
    orphan(&env, &job.job_id, 1).await;
    // A live lease of another worker is left alone.
    let live = env.submit(env.arx()).await.unwrap();
    sqlx::query(
        "UPDATE jobs SET state = 'running', lease_owner = 'alive/1', lease_expires_ms = ?, \
         attempts = 1 WHERE id = ?",
    )
    .bind(now_ms() + 60_000)
    .bind(&live.job_id)
    .execute(env.app.db())
    .await
    .unwrap();
    let (tx, handle) = start(&env.app, env.options());
    let done = env.wait_for(&job.job_id, pb::JobState::Succeeded).await;
    assert_eq!(done.attempts, 2);
    let history = env.history(&job.job_id).await;
    let outcomes: Vec<&str> = history.iter().map(|a| a.outcome.as_str()).collect();
    assert_eq!(outcomes, ["lease expired", "succeeded"]);
    assert_eq!(history[1].attempt, 2);
    assert_eq!(history[1].worker, env.app.inner.worker_id);
    stop(tx, handle).await;
    let live = env.job(&live.job_id).await;
    assert_eq!(live.state, pb::JobState::Running as i32);
    assert_eq!(live.attempts, 1);
}

#[tokio::test]
async fn a_job_whose_workers_died_on_every_attempt_fails_with_its_history() {
    let env = Env::new(|_| {}).await;
    let job = env.submit(env.arx()).await.unwrap();
    orphan(&env, &job.job_id, 3).await;
    let (tx, handle) = start(&env.app, env.options());
    let failed = env.wait_for(&job.job_id, pb::JobState::Failed).await;
    assert_eq!(failed.attempts, 3);
    assert!(failed.error.contains("3 attempts"), "{}", failed.error);
    let history = env.history(&job.job_id).await;
    assert_eq!(history.len(), 3);
    assert_eq!(history[2].outcome, "lease expired");
    stop(tx, handle).await;
    assert_eq!(env.count("SELECT COUNT(*) FROM models").await, 0);
}

#[tokio::test]
async fn transient_errors_are_retried_until_the_attempts_run_out_and_data_errors_fail_at_once() {
    let env = Env::new(|c| c.max_attempts = 2).await;
    let (tx, handle) = start(
        &env.app,
        WorkerOptions {
            fit: fit_internal_error,
            ..env.options()
        },
    );
    let job = env.submit(env.arx()).await.unwrap();
    let failed = env.wait_for(&job.job_id, pb::JobState::Failed).await;
    assert_eq!(failed.attempts, 2);
    assert!(
        failed.error.contains("disk on fire") && failed.error.contains("attempt 2 of 2"),
        "{}",
        failed.error
    );
    let outcomes: Vec<String> = env
        .history(&job.job_id)
        .await
        .into_iter()
        .map(|a| a.outcome)
        .collect();
    assert_eq!(outcomes, ["retry", "failed"]);
    stop(tx, handle).await;

    let (tx, handle) = start(
        &env.app,
        WorkerOptions {
            fit: fit_data_error,
            ..env.options()
        },
    );
    let job = env.submit(env.arx()).await.unwrap();
    let failed = env.wait_for(&job.job_id, pb::JobState::Failed).await;
    assert_eq!(failed.attempts, 1);
    assert!(failed.error.contains("constant"), "{}", failed.error);
    stop(tx, handle).await;
}

#[tokio::test]
async fn shutdown_releases_a_fit_that_outlasts_the_grace_period_without_counting_it() {
    let env = Env::new(|_| {}).await;
    let options = WorkerOptions {
        fit: fit_until_cancelled,
        grace: Duration::from_millis(100),
        ..env.options()
    };
    let (tx, handle) = start(&env.app, options);
    let job = env.submit(env.arx()).await.unwrap();
    env.wait_for(&job.job_id, pb::JobState::Running).await;
    stop(tx, handle).await;
    let released = env.job(&job.job_id).await;
    assert_eq!(released.state, pb::JobState::Queued as i32);
    assert_eq!(released.attempts, 0);
    let (owner, expires): (Option<String>, Option<i64>) =
        sqlx::query_as("SELECT lease_owner, lease_expires_ms FROM jobs WHERE id = ?")
            .bind(&job.job_id)
            .fetch_one(env.app.db())
            .await
            .unwrap();
    assert_eq!((owner, expires), (None, None));
    assert_eq!(env.history(&job.job_id).await[0].outcome, "released");
    // The next start runs it to the end.
    let (tx, handle) = start(&env.app, env.options());
    let done = env.wait_for(&job.job_id, pb::JobState::Succeeded).await;
    assert_eq!(done.attempts, 1);
    stop(tx, handle).await;
}

#[tokio::test]
async fn shutdown_lets_a_fit_finish_within_the_grace_period() {
    let env = Env::new(|_| {}).await;
    let options = WorkerOptions {
        fit: fit_slowly,
        grace: Duration::from_secs(3),
        ..env.options()
    };
    let (tx, handle) = start(&env.app, options);
    let job = env.submit(env.arx()).await.unwrap();
    env.wait_for(&job.job_id, pb::JobState::Running).await;
    stop(tx, handle).await;
    assert_eq!(
        env.job(&job.job_id).await.state,
        pb::JobState::Succeeded as i32
    );
}

#[tokio::test]
async fn heartbeats_renew_the_lease_while_a_fit_runs() {
    let env = Env::new(|c| {
        c.lease_secs = 2;
        c.heartbeat_secs = 1;
    })
    .await;
    let options = WorkerOptions {
        fit: fit_until_cancelled,
        ..env.options()
    };
    let (tx, handle) = start(&env.app, options);
    let job = env.submit(env.arx()).await.unwrap();
    env.wait_for(&job.job_id, pb::JobState::Running).await;
    let lease = || async {
        let v: i64 = sqlx::query_scalar("SELECT lease_expires_ms FROM jobs WHERE id = ?")
            .bind(&job.job_id)
            .fetch_one(env.app.db())
            .await
            .unwrap();
        v
    };
    let first = lease().await;
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let renewed = lease().await;
    assert!(renewed >= first + 900, "{first} -> {renewed}");
    env.app
        .cancel_job(
            &env.p,
            pb::CancelJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap();
    env.wait_for(&job.job_id, pb::JobState::Cancelled).await;
    stop(tx, handle).await;
}

#[tokio::test]
async fn two_processes_on_one_data_directory_write_exactly_one_model_per_job() {
    let env = Env::new(|_| {}).await;
    let twin = env.twin().await;
    let (tx_a, handle_a) = start(&env.app, env.options());
    let (tx_b, handle_b) = start(&twin, env.options());
    let mut ids = Vec::new();
    for k in 0..12 {
        let mut req = env.arx();
        if k % 2 == 1 {
            req.vehicle = "drone-2".into();
        }
        ids.push(env.submit(req).await.unwrap().job_id);
    }
    for id in &ids {
        env.wait_for(id, pb::JobState::Succeeded).await;
    }
    stop(tx_a, handle_a).await;
    stop(tx_b, handle_b).await;
    assert_eq!(env.count("SELECT COUNT(*) FROM models").await, 12);
    assert_eq!(
        env.count("SELECT COUNT(DISTINCT job_id) FROM models").await,
        12
    );
    assert_eq!(
        env.count(
            "SELECT COUNT(*) FROM jobs j JOIN models m ON m.id = j.model_id AND m.job_id = j.id"
        )
        .await,
        12
    );
    for vehicle in [
        env.vehicle_id("drone-1").await,
        env.vehicle_id("drone-2").await,
    ] {
        let versions: Vec<i64> =
            sqlx::query_scalar("SELECT version FROM models WHERE vehicle_id = ? ORDER BY version")
                .bind(vehicle)
                .fetch_all(env.app.db())
                .await
                .unwrap();
        assert_eq!(versions, [1, 2, 3, 4, 5, 6]);
    }
    assert_eq!(
        env.count(
            "SELECT COUNT(*) FROM models m WHERE NOT EXISTS \
                   (SELECT 1 FROM model_metrics x WHERE x.model_id = m.id)"
        )
        .await,
        0
    );
    let workers: i64 = env
        .count("SELECT COUNT(DISTINCT json_extract(history_json, '$[0].worker')) FROM jobs")
        .await;
    assert!((1..=2).contains(&workers));
}

#[tokio::test]
async fn a_commit_under_a_lost_lease_writes_nothing() {
    let env = Env::new(|_| {}).await;
    let job = env.submit(env.arx()).await.unwrap();
    orphan(&env, &job.job_id, 1).await;
    let row = jobrow::fetch(env.app.db(), &job.job_id)
        .await
        .unwrap()
        .unwrap();
    let req = row.request().unwrap();
    let log = env.app.load_log(env.p.fleet_id, &env.log_id).await.unwrap();
    let report = sysid_plugins::fit(&log, &req.fit_request(), &FitContext::default()).unwrap();
    let committed = super::commit_report(&env.app, &row, "someone-else/2", &req, &report)
        .await
        .unwrap();
    assert_eq!(committed, super::Committed::LeaseLost);
    let committed = super::commit_report(&env.app, &row, "dead-worker/1", &req, &report)
        .await
        .unwrap();
    assert!(matches!(committed, super::Committed::Model { .. }));
    // The same attempt committing again (a duplicate delivery) finds the job no longer running.
    let committed = super::commit_report(&env.app, &row, "dead-worker/1", &req, &report)
        .await
        .unwrap();
    assert_eq!(committed, super::Committed::LeaseLost);
    assert_eq!(env.count("SELECT COUNT(*) FROM models").await, 1);
}

#[tokio::test]
async fn watching_a_finished_job_returns_its_state_and_ends() {
    let env = Env::new(|_| {}).await;
    let (tx, handle) = start(&env.app, env.options());
    let job = env.submit(env.arx()).await.unwrap();
    env.wait_for(&job.job_id, pb::JobState::Succeeded).await;
    stop(tx, handle).await;
    let watch = env
        .app
        .watch_job(
            &env.p,
            pb::WatchJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap();
    let all: Vec<pb::Job> = tokio::time::timeout(Duration::from_secs(2), watch.collect::<Vec<_>>())
        .await
        .unwrap()
        .into_iter()
        .map(|j| j.unwrap())
        .collect();
    assert_eq!(all.len(), 1);
    assert_eq!(all[0].state, pb::JobState::Succeeded as i32);
    let e = env
        .app
        .watch_job(
            &env.p,
            pb::WatchJobRequest {
                job_id: "nope".into(),
            },
        )
        .await
        .err()
        .unwrap();
    assert_eq!(
        (e.code, e.field.as_deref()),
        (Code::NotFound, Some("job_id"))
    );
}

#[tokio::test]
async fn a_watch_follows_a_job_run_by_another_process() {
    let env = Env::new(|_| {}).await;
    let twin = env.twin().await;
    let job = env.submit(env.arx()).await.unwrap();
    let watch = env
        .app
        .watch_job(
            &env.p,
            pb::WatchJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap();
    let (tx, handle) = start(&twin, env.options());
    let all: Vec<pb::Job> = tokio::time::timeout(Duration::from_secs(4), watch.collect::<Vec<_>>())
        .await
        .unwrap()
        .into_iter()
        .map(|j| j.unwrap())
        .collect();
    assert_eq!(all.last().unwrap().state, pb::JobState::Succeeded as i32);
    stop(tx, handle).await;
}

#[tokio::test]
async fn jobs_list_newest_first_in_pages_filtered_by_state_and_vehicle() {
    let env = Env::new(|_| {}).await;
    let mut ids = Vec::new();
    for k in 0..5 {
        let mut req = env.arx();
        if k >= 3 {
            req.vehicle = "drone-2".into();
        }
        ids.push(env.submit(req).await.unwrap().job_id);
    }
    env.app
        .cancel_job(
            &env.p,
            pb::CancelJobRequest {
                job_id: ids[0].clone(),
            },
        )
        .await
        .unwrap();
    let list = |state: pb::JobState, vehicle: &str, limit: u32, cursor: String| {
        env.app.list_jobs(
            &env.p,
            pb::ListJobsRequest {
                state: state as i32,
                vehicle: vehicle.into(),
                page: Some(pb::Page { limit, cursor }),
            },
        )
    };
    let page1 = list(pb::JobState::Unspecified, "", 2, String::new())
        .await
        .unwrap();
    let got: Vec<&str> = page1.jobs.iter().map(|j| j.job_id.as_str()).collect();
    assert_eq!(got, [ids[4].as_str(), ids[3].as_str()]);
    let page2 = list(pb::JobState::Unspecified, "", 2, page1.next_cursor.clone())
        .await
        .unwrap();
    let page3 = list(pb::JobState::Unspecified, "", 2, page2.next_cursor.clone())
        .await
        .unwrap();
    assert_eq!(page3.jobs.len(), 1);
    assert_eq!(page3.jobs[0].job_id, ids[0]);
    assert!(page3.next_cursor.is_empty());
    let queued = list(pb::JobState::Queued, "", 0, String::new())
        .await
        .unwrap();
    assert_eq!(queued.jobs.len(), 4);
    let drone2 = list(pb::JobState::Unspecified, "drone-2", 0, String::new())
        .await
        .unwrap();
    assert_eq!(drone2.jobs.len(), 2);
    let e = list(pb::JobState::Unspecified, "", 2, "garbage".into())
        .await
        .unwrap_err();
    assert_eq!(e.field.as_deref(), Some("page.cursor"));
    let other = env.other.clone();
    let none = env
        .app
        .list_jobs(&other, pb::ListJobsRequest::default())
        .await
        .unwrap();
    assert!(none.jobs.is_empty());
    let counts = env.app.job_counts().await.unwrap();
    assert_eq!(
        counts,
        [
            ("queued".to_string(), 4),
            ("running".to_string(), 0),
            ("succeeded".to_string(), 0),
            ("failed".to_string(), 0),
            ("cancelled".to_string(), 1),
        ]
    );
}

#[tokio::test]
async fn another_fleet_can_neither_see_nor_cancel_a_job() {
    let env = Env::new(|_| {}).await;
    let job = env.submit(env.arx()).await.unwrap();
    let other = env.other.clone();
    let e = env
        .app
        .get_job(
            &other,
            pb::GetJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap_err();
    assert_eq!(e.code, Code::NotFound);
    let e = env
        .app
        .cancel_job(
            &other,
            pb::CancelJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap_err();
    assert_eq!(e.code, Code::NotFound);
    let reader = Principal {
        role: Role::Read,
        ..env.p.clone()
    };
    let e = env
        .app
        .cancel_job(
            &reader,
            pb::CancelJobRequest {
                job_id: job.job_id.clone(),
            },
        )
        .await
        .unwrap_err();
    assert_eq!(e.code, Code::PermissionDenied);
    assert_eq!(
        env.job(&job.job_id).await.state,
        pb::JobState::Queued as i32
    );
}
