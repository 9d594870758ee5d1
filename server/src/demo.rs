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
    /// Validation window (s), never overlapping the estimation window.
    validation: Option<(f64, f64)>,
    /// The closed loop's reference, for estimators that identify in closed loop.
    reference: Option<&'static str>,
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

// What the logs support (tests/fixtures/README.md and the quality checks): log171 is airborne
// from about 84 s, LOITER (closed-loop position and altitude hold, little roll excitation)
// until 217.2 s, then ACRO with pilot stick inputs at 1-4 Hz, the only stretch that excites
// the roll plant, until the flip at 238.4 s; it crashes and lies inverted after 241 s. The
// roll jobs therefore fit the ACRO stretch (estimation 217-233 s, validation 233-238.3 s):
// the plant from the motor mix in the frequency domain over the coherent band, the same with
// the rate target as the loop's reference, and the closed loop from the rate target. The
// altitude jobs fit airborne flight only. The PX4 sample never takes off: its verdict says so.
const ACRO: (f64, Option<f64>) = (217.0, Some(233.0));
const ACRO_VALIDATION: Option<(f64, f64)> = Some((233.0, 238.3));
const AIRBORNE: (f64, Option<f64>) = (90.0, Some(200.0));
const AIRBORNE_VALIDATION: Option<(f64, f64)> = Some((200.0, 238.3));

const LOGS: &[DemoLog] = &[
    DemoLog {
        file: "ardupilot/log171.bin",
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
                estimator: "freq",
                inputs: &[ROLL_MIX],
                output: "IMU/GyrX",
                window: ACRO,
                validation: ACRO_VALIDATION,
                reference: None,
                params: &[("num", "0"), ("den", "1")],
            },
            DemoJob {
                name: "roll_ref",
                estimator: "freq",
                inputs: &[ROLL_MIX],
                output: "IMU/GyrX",
                window: ACRO,
                validation: ACRO_VALIDATION,
                reference: Some("RATE/RDes"),
                params: &[("num", "0"), ("den", "1")],
            },
            DemoJob {
                name: "roll_rate_lse",
                estimator: "lse",
                inputs: &[ROLL_MIX],
                output: "IMU/GyrX",
                window: ACRO,
                validation: ACRO_VALIDATION,
                reference: Some("RATE/RDes"),
                params: &[("model", "rate")],
            },
            DemoJob {
                name: "roll_oe",
                estimator: "oe",
                inputs: &[ROLL_MIX],
                output: "IMU/GyrX",
                window: ACRO,
                validation: ACRO_VALIDATION,
                reference: Some("RATE/RDes"),
                params: &[("nb", "2"), ("nf", "1"), ("nk", "2")],
            },
            DemoJob {
                name: "roll_loop",
                estimator: "arx",
                inputs: &["RATE/RDes"],
                output: "IMU/GyrX",
                window: (217.0, Some(231.5)),
                validation: Some((231.5, 238.3)),
                reference: None,
                params: &[("orders", "auto")],
            },
            DemoJob {
                name: "roll_loop_armax",
                estimator: "armax",
                inputs: &["RATE/RDes"],
                output: "IMU/GyrX",
                window: (217.0, Some(231.5)),
                validation: Some((231.5, 238.3)),
                reference: None,
                params: &[("na", "2"), ("nb", "2"), ("nc", "1"), ("nk", "1")],
            },
            DemoJob {
                name: "altitude",
                estimator: "lse",
                inputs: &[THRUST_SUM],
                output: "BARO/Alt",
                window: AIRBORNE,
                validation: AIRBORNE_VALIDATION,
                reference: None,
                params: &[],
            },
            DemoJob {
                name: "altitude_cia",
                estimator: "cia",
                inputs: &[THRUST_SUM],
                output: "BARO/Alt",
                window: AIRBORNE,
                validation: AIRBORNE_VALIDATION,
                reference: None,
                params: &[],
            },
        ],
    },
    DemoLog {
        file: "px4/sample_log_small.ulg",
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
            window: (20.6, Some(24.6)),
            validation: Some((24.6, 26.8)),
            reference: None,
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
    /// Estimation fit percent of the pure simulation (where the report has it).
    pub fit_percent_sim: Option<f64>,
    /// Validation fit percent of the pure simulation (where the report has it).
    pub validation_fit_percent_sim: Option<f64>,
    /// The quality verdict (`good`, `usable`, `poor`, `useless`).
    pub verdict: Option<String>,
    /// The codes of the reasons behind the verdict.
    pub reasons: Vec<String>,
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
                validation: job.validation.map(|(start, end)| pb::Window {
                    start: Some(start),
                    end: Some(end),
                }),
                reference: job.reference.map(str::to_string),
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
            fit_percent_sim: None,
            validation_fit_percent_sim: None,
            verdict: None,
            reasons: Vec::new(),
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
            judge(&mut row, &model.report_json);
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
                "cannot read the bundled log `{}`: {e}; run the demo from the repository, or set SYSID_DEMO_LOGS to the folder holding ardupilot/log171.bin and px4/sample_log_small.ulg",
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

/// The simulation fits of both windows and the quality verdict of a report.
fn judge(row: &mut DemoRow, report_json: &str) {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(report_json) else {
        return;
    };
    row.fit_percent_sim = v["metrics"]["estimation"]["fit_percent_sim"].as_f64();
    row.validation_fit_percent_sim = v["metrics"]["validation"]["fit_percent_sim"].as_f64();
    row.verdict = v["quality"]["verdict"].as_str().map(str::to_string);
    row.reasons = v["quality"]["reasons"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|r| r["code"].as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
}

/// The summary table the demo prints: the validation simulation fit first, the verdict and
/// its reasons beside it.
pub fn table(rows: &[DemoRow]) -> String {
    let mut out = format!(
        "{:<12} {:<14} {:<10} {:<10} {:>7} {:>13} {:>13} {:<8}\n",
        "vehicle",
        "model",
        "estimator",
        "state",
        "version",
        "val fit % sim",
        "est fit % sim",
        "verdict"
    );
    for r in rows {
        let version = r.version.map_or("-".to_string(), |v| v.to_string());
        let pct = |f: Option<f64>| f.map_or("-".to_string(), |f| format!("{f:.1}"));
        out.push_str(&format!(
            "{:<12} {:<14} {:<10} {:<10} {:>7} {:>13} {:>13} {:<8}\n",
            r.vehicle,
            r.name,
            r.estimator,
            r.state,
            version,
            pct(r.validation_fit_percent_sim),
            pct(r.fit_percent_sim),
            r.verdict.as_deref().unwrap_or("-")
        ));
        if !r.reasons.is_empty() {
            out.push_str(&format!("    why: {}\n", r.reasons.join(", ")));
        }
        if !r.error.is_empty() {
            out.push_str(&format!("    error: {}\n", r.error));
        }
    }
    out
}
