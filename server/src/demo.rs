//! `sysid-server demo`: a demo fleet loaded with the bundled real logs and their models.
//!
//! It uploads the logs in `tests/fixtures/logs/` (real flights copied into the repo with their
//! licence notes) through the same application calls the APIs use, submits one job per
//! estimator that applies, waits for them and prints a summary. Re-running it on the same data
//! directory reuses the stored logs (content addressing) and adds new model versions.

use std::path::{Path, PathBuf};

use futures::StreamExt;

use crate::app::{App, pb};
use crate::auth::{Principal, Role};
use crate::error::{ApiError, ApiResult};

/// One identification the demo runs.
struct DemoJob {
    name: &'static str,
    estimator: &'static str,
    inputs: &'static [&'static str],
    output: &'static str,
    /// Start and end (s); `None` end = the log's end.
    window: (f64, Option<f64>),
    params: &'static [(&'static str, &'static str)],
}

/// One bundled log and what the demo identifies on it.
struct DemoLog {
    file: &'static str,
    vehicle: &'static str,
    config: fn() -> pb::VehicleConfig,
    jobs: &'static [DemoJob],
}

const ROLL_MIX: &str = "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4";
const THRUST_SUM: &str = "RCOU/Ch1 + RCOU/Ch2 + RCOU/Ch3 + RCOU/Ch4";

const LOGS: &[DemoLog] = &[
    DemoLog {
        file: "log171.bin",
        vehicle: "copter-171",
        config: || pb::VehicleConfig {
            mass_kg: Some(1.5),
            battery: "3S 5000 mAh".into(),
            propellers: "10x4.5".into(),
            frame: "quad-X (ArduCopter 3.3)".into(),
            extra: Default::default(),
        },
        jobs: &[
            DemoJob {
                name: "roll",
                estimator: "arx",
                inputs: &[ROLL_MIX],
                output: "IMU/GyrX",
                window: (177.0, Some(254.0)),
                params: &[("na", "2"), ("nb", "3"), ("nk", "1")],
            },
            DemoJob {
                name: "roll_armax",
                estimator: "armax",
                inputs: &[ROLL_MIX],
                output: "IMU/GyrX",
                window: (177.0, Some(254.0)),
                params: &[("na", "2"), ("nb", "3"), ("nc", "1"), ("nk", "1")],
            },
            DemoJob {
                name: "roll_freq",
                estimator: "freq",
                inputs: &[ROLL_MIX],
                output: "IMU/GyrX",
                window: (177.0, Some(254.0)),
                params: &[],
            },
            DemoJob {
                name: "altitude",
                estimator: "lse",
                inputs: &[THRUST_SUM],
                output: "BARO/Alt",
                window: (80.0, Some(215.0)),
                params: &[],
            },
            DemoJob {
                name: "altitude_cia",
                estimator: "cia",
                inputs: &[THRUST_SUM],
                output: "BARO/Alt",
                window: (80.0, Some(215.0)),
                params: &[],
            },
        ],
    },
    DemoLog {
        file: "sample_log_small.ulg",
        vehicle: "vtol-px4",
        config: || pb::VehicleConfig {
            mass_kg: None,
            battery: String::new(),
            propellers: String::new(),
            frame: "VTOL, multicopter mode (CubeOrange)".into(),
            extra: Default::default(),
        },
        jobs: &[DemoJob {
            name: "roll",
            estimator: "arx",
            inputs: &["actuator_controls_0/control[0]"],
            output: "vehicle_angular_velocity/xyz[0]",
            window: (20.6, None),
            params: &[("na", "2"), ("nb", "3"), ("nk", "1")],
        }],
    },
];

/// Where the bundled logs are: `SYSID_DEMO_LOGS`, else `tests/fixtures/logs` of the source tree
/// this binary was built from, else the same path under the working directory.
pub fn logs_dir() -> PathBuf {
    if let Ok(dir) = std::env::var("SYSID_DEMO_LOGS") {
        return PathBuf::from(dir);
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/logs");
    if built.is_dir() {
        return built;
    }
    PathBuf::from("tests/fixtures/logs")
}

/// One row of the summary table.
#[derive(Debug, Clone)]
pub struct DemoRow {
    /// Vehicle name.
    pub vehicle: String,
    /// Model name.
    pub name: String,
    /// Estimator id.
    pub estimator: String,
    /// Final job state.
    pub state: String,
    /// Model version when the job succeeded.
    pub version: Option<u32>,
    /// Estimation fit percent of the one-step prediction.
    pub fit_percent: Option<f64>,
    /// Estimation fit percent of the pure simulation (where the report has it).
    pub fit_percent_sim: Option<f64>,
    /// The job's error, if it failed.
    pub error: String,
}

/// Creates the demo fleet and an admin token, uploads the bundled logs and identifies them.
/// Returns the token and one row per job. The server (workers) must be running.
pub async fn load(app: &App) -> ApiResult<(String, Vec<DemoRow>)> {
    let created = app.bootstrap_token("demo", Role::Admin, "demo").await?;
    let token = created.token.clone();
    let p = app.authenticate(Some(&token)).await?;
    let dir = logs_dir();
    let mut jobs = Vec::new();
    for log in LOGS {
        let path = dir.join(log.file);
        ensure_vehicle(app, &p, log.vehicle, (log.config)()).await?;
        let uploaded = upload(app, &p, &path, log.vehicle).await?;
        for job in log.jobs {
            let req = pb::SubmitJobRequest {
                log_id: uploaded.log_id.clone(),
                estimator: job.estimator.into(),
                params: job
                    .params
                    .iter()
                    .map(|(k, v)| (k.to_string(), v.to_string()))
                    .collect(),
                inputs: job.inputs.iter().map(|s| s.to_string()).collect(),
                output: job.output.into(),
                window: Some(pb::Window {
                    start: Some(job.window.0),
                    end: job.window.1,
                }),
                vehicle: log.vehicle.into(),
                name: job.name.into(),
                seed: 1,
                ..Default::default()
            };
            let submitted = app.submit_job(&p, req).await?;
            jobs.push((log.vehicle, job, submitted.job_id));
        }
    }
    let mut rows = Vec::new();
    for (vehicle, job, job_id) in jobs {
        let done = wait(app, &p, &job_id).await?;
        let mut row = DemoRow {
            vehicle: vehicle.into(),
            name: job.name.into(),
            estimator: job.estimator.into(),
            state: state_name(done.state).into(),
            version: None,
            fit_percent: None,
            fit_percent_sim: None,
            error: done.error.clone(),
        };
        if !done.model_id.is_empty() {
            let model = app
                .get_model(
                    &p,
                    pb::GetModelRequest {
                        model_id: done.model_id.clone(),
                    },
                )
                .await?;
            row.version = Some(model.version);
            (row.fit_percent, row.fit_percent_sim) = fit_percent(&model.report_json);
        }
        rows.push(row);
    }
    Ok((token, rows))
}

async fn ensure_vehicle(
    app: &App,
    p: &Principal,
    name: &str,
    config: pb::VehicleConfig,
) -> ApiResult<()> {
    let req = pb::CreateVehicleRequest {
        name: name.into(),
        config: Some(config),
    };
    match app.create_vehicle(p, req).await {
        Ok(_) => Ok(()),
        Err(e) if e.code == crate::Code::AlreadyExists => Ok(()),
        Err(e) => Err(e),
    }
}

async fn upload(
    app: &App,
    p: &Principal,
    path: &Path,
    vehicle: &str,
) -> ApiResult<pb::UploadLogResponse> {
    let bytes = tokio::fs::read(path).await.map_err(|e| {
        ApiError::new(
            crate::Code::Unavailable,
            format!(
                "cannot read the bundled log `{}`: {e}; run the demo from the repository, or set SYSID_DEMO_LOGS to the folder holding log171.bin and sample_log_small.ulg",
                path.display()
            ),
        )
    })?;
    use sha2::Digest;
    let meta = pb::UploadMetadata {
        vehicle: vehicle.into(),
        file_name: path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        size: bytes.len() as u64,
        sha256: hex::encode(sha2::Sha256::digest(&bytes)),
        format: String::new(),
    };
    let chunks: Vec<ApiResult<bytes::Bytes>> = bytes
        .chunks(1 << 20)
        .map(|c| Ok(bytes::Bytes::copy_from_slice(c)))
        .collect();
    app.upload_log(p, meta, futures::stream::iter(chunks)).await
}

async fn wait(app: &App, p: &Principal, job_id: &str) -> ApiResult<pb::Job> {
    let mut stream = app
        .watch_job(
            p,
            pb::WatchJobRequest {
                job_id: job_id.into(),
            },
        )
        .await?;
    let mut last = None;
    while let Some(job) = stream.next().await {
        last = Some(job?);
    }
    match last {
        Some(job) => Ok(job),
        None => {
            app.get_job(
                p,
                pb::GetJobRequest {
                    job_id: job_id.into(),
                },
            )
            .await
        }
    }
}

fn state_name(state: i32) -> &'static str {
    match pb::JobState::try_from(state) {
        Ok(pb::JobState::Queued) => "queued",
        Ok(pb::JobState::Running) => "running",
        Ok(pb::JobState::Succeeded) => "succeeded",
        Ok(pb::JobState::Failed) => "failed",
        Ok(pb::JobState::Cancelled) => "cancelled",
        _ => "unknown",
    }
}

/// Prediction and simulation fit percent of the estimation window.
fn fit_percent(report_json: &str) -> (Option<f64>, Option<f64>) {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(report_json) else {
        return (None, None);
    };
    let est = &v["metrics"]["estimation"];
    (est["fit_percent"].as_f64(), est["fit_percent_sim"].as_f64())
}

/// The summary table the demo prints.
pub fn table(rows: &[DemoRow]) -> String {
    let mut out = format!(
        "{:<12} {:<14} {:<10} {:<10} {:>7} {:>11} {:>10}\n",
        "vehicle", "model", "estimator", "state", "version", "fit % pred", "fit % sim"
    );
    for r in rows {
        let version = r.version.map_or("-".to_string(), |v| v.to_string());
        let pct = |f: Option<f64>| f.map_or("-".to_string(), |f| format!("{f:.1}"));
        out.push_str(&format!(
            "{:<12} {:<14} {:<10} {:<10} {:>7} {:>11} {:>10}\n",
            r.vehicle,
            r.name,
            r.estimator,
            r.state,
            version,
            pct(r.fit_percent),
            pct(r.fit_percent_sim)
        ));
        if !r.error.is_empty() {
            out.push_str(&format!("    error: {}\n", r.error));
        }
    }
    out
}
