//! Crash safety: the server binary runs as a child process and is killed with SIGKILL while
//! uploads stream and jobs run, then restarted on the same data directory. Afterwards: no
//! partial log is visible, every upload the server accepted is present with its exact bytes,
//! every submitted job finished exactly once (as many models as jobs, versions 1..n without
//! duplicates or holes), and every model has its metrics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sha2::Digest;
use sysid_client::remote::{Client, pb};

fn server_bin() -> &'static str {
    env!("CARGO_BIN_EXE_sysid-server")
}

fn free_port() -> u16 {
    // The port is free when we ask; the server binds it a moment later. Another process
    // grabbing it in between would only make the start fail loudly, never pass wrongly.
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

struct Server {
    child: Child,
    url: String,
}

fn start(data: &Path, port: u16) -> Server {
    let child = Command::new(server_bin())
        .arg("--data-dir")
        .arg(data)
        .arg("--listen")
        .arg(format!("127.0.0.1:{port}"))
        .arg("--workers")
        .arg("2")
        // Short leases so the jobs a killed server held are claimed again quickly.
        .env("SYSID_LEASE_SECS", "2")
        .env("SYSID_HEARTBEAT_SECS", "1")
        .env("SYSID_MAX_ATTEMPTS", "10")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    Server {
        child,
        url: format!("http://127.0.0.1:{port}"),
    }
}

async fn connect(server: &mut Server, token: &str) -> Client {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(c) = Client::connect(&server.url, token).await
            && c.list_estimators(pb::ListEstimatorsRequest {})
                .await
                .is_ok()
        {
            return c;
        }
        if let Ok(Some(status)) = server.child.try_wait() {
            panic!("the server exited with {status} before it answered");
        }
        assert!(Instant::now() < deadline, "server never answered");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A CSV flight of a known ARX system (different `seed`, different bytes), `rows` long.
fn csv_log(dir: &Path, seed: u64, rows: usize) -> PathBuf {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let mut text = String::with_capacity(rows * 40);
    text.push_str("time,u,y\n");
    let (mut y1, mut y2, mut u1, mut u2) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..rows {
        let u = if next() > 0.0 { 1.0 } else { -1.0 };
        let y = 1.5 * y1 - 0.7 * y2 + u1 + 0.5 * u2 + 0.05 * next();
        text.push_str(&format!("{:.3},{u},{y:.9}\n", k as f64 * 0.01));
        (y2, y1, u2, u1) = (y1, y, u1, u);
    }
    let path = dir.join(format!("flight-{seed}.csv"));
    std::fs::write(&path, text).unwrap();
    path
}

fn job(log_id: &str, name: &str) -> pb::SubmitJobRequest {
    pb::SubmitJobRequest {
        log_id: log_id.into(),
        estimator: "armax".into(),
        params: [("na", "2"), ("nb", "2"), ("nc", "1"), ("nk", "1")]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
        inputs: vec!["u".into()],
        output: "y".into(),
        vehicle: "crash-1".into(),
        name: name.into(),
        seed: 7,
        ..Default::default()
    }
}

fn sha256_file(path: &Path) -> String {
    hex::encode(sha2::Sha256::digest(std::fs::read(path).unwrap()))
}

fn all_pages() -> Option<pb::Page> {
    Some(pb::Page {
        limit: 1000,
        cursor: String::new(),
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killing_the_server_during_uploads_and_jobs_loses_and_duplicates_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let out = Command::new(server_bin())
        .args(["token", "create", "--fleet", "crash", "--role", "admin"])
        .arg("--data-dir")
        .arg(&data)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let token = String::from_utf8(out.stdout).unwrap().trim().to_string();
    assert!(
        token.starts_with("sysid_") && !token.contains('\n'),
        "stdout is only the token: {token:?}"
    );

    let logs: Vec<PathBuf> = (0..6).map(|s| csv_log(tmp.path(), s, 60_000)).collect();
    let port = free_port();
    let mut accepted: BTreeMap<String, String> = BTreeMap::new(); // log_id -> sha256
    let mut submitted: BTreeSet<String> = BTreeSet::new();
    let mut base_log = None;

    for round in 0..3usize {
        let mut server = start(&data, port);
        let client = connect(&mut server, &token).await;
        if base_log.is_none() {
            let up = client
                .upload_file(&logs[0], "crash-1", |_| {})
                .await
                .unwrap();
            accepted.insert(up.log_id.clone(), up.sha256.clone());
            base_log = Some(up.log_id);
        }
        let base = base_log.clone().unwrap();
        // Queue jobs, then kill while they run and while new uploads stream.
        for i in 0..4 {
            let j = client
                .submit_job(job(&base, &format!("axis{}", (round * 4 + i) % 3)))
                .await
                .unwrap();
            submitted.insert(j.job_id);
        }
        let (mid_tx, mut mid_rx) = tokio::sync::mpsc::unbounded_channel::<()>();
        let uploads: Vec<_> = logs[1 + round..3 + round]
            .iter()
            .map(|p| {
                let c = client.clone();
                let p = p.clone();
                let total = std::fs::metadata(&p).unwrap().len();
                let mid_tx = mid_tx.clone();
                tokio::spawn(async move {
                    c.upload_file(&p, "crash-1", move |sent| {
                        if sent > 0 && sent < total {
                            let _ = mid_tx.send(());
                        }
                    })
                    .await
                })
            })
            .collect();
        drop(mid_tx);
        if round < 2 {
            // Kill in the middle of an upload stream (some bytes sent, not all).
            let _ = tokio::time::timeout(Duration::from_secs(10), mid_rx.recv()).await;
        } else {
            // Kill while a fit runs.
            let deadline = Instant::now() + Duration::from_secs(20);
            while Instant::now() < deadline {
                let jobs = client
                    .list_jobs(pb::ListJobsRequest {
                        page: all_pages(),
                        ..Default::default()
                    })
                    .await
                    .unwrap()
                    .jobs;
                if jobs.iter().any(|j| j.state == pb::JobState::Running as i32) {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
        server.child.kill().unwrap();
        server.child.wait().unwrap();
        for u in uploads {
            if let Ok(Ok(up)) = u.await {
                accepted.insert(up.log_id.clone(), up.sha256.clone());
            }
        }
    }

    // Restart and let every job finish.
    let mut server = start(&data, port);
    let client = connect(&mut server, &token).await;
    let deadline = Instant::now() + Duration::from_secs(240);
    let jobs = loop {
        let jobs = client
            .list_jobs(pb::ListJobsRequest {
                page: all_pages(),
                ..Default::default()
            })
            .await
            .unwrap()
            .jobs;
        if jobs
            .iter()
            .all(|j| j.state >= pb::JobState::Succeeded as i32)
        {
            break jobs;
        }
        assert!(Instant::now() < deadline, "jobs never finished: {jobs:?}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };

    // Every submitted job is there, finished exactly once, with one model each.
    let ids: BTreeSet<String> = jobs.iter().map(|j| j.job_id.clone()).collect();
    assert_eq!(ids, submitted);
    for j in &jobs {
        assert_eq!(j.state, pb::JobState::Succeeded as i32, "{j:?}");
        assert!(!j.model_id.is_empty(), "{j:?}");
    }
    let models = client
        .list_models(pb::ListModelsRequest {
            page: all_pages(),
            ..Default::default()
        })
        .await
        .unwrap()
        .models;
    assert_eq!(models.len(), jobs.len(), "model count equals job count");
    let mut by_name: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    for m in &models {
        by_name.entry(m.name.clone()).or_default().push(m.version);
        let full = client
            .get_model(pb::GetModelRequest {
                model_id: m.model_id.clone(),
            })
            .await
            .unwrap();
        let report: serde_json::Value = serde_json::from_str(&full.report_json).unwrap();
        assert!(
            report["metrics"]["estimation"]["fit_percent"].is_number(),
            "model {} has its metrics",
            m.model_id
        );
    }
    for (name, mut versions) in by_name {
        versions.sort_unstable();
        let expected: Vec<u32> = (1..=versions.len() as u32).collect();
        assert_eq!(
            versions, expected,
            "versions of {name}: no duplicates, no holes"
        );
    }

    // Every accepted upload is present and intact; no log is partial.
    let listed = client
        .list_logs(pb::ListLogsRequest {
            page: all_pages(),
            ..Default::default()
        })
        .await
        .unwrap()
        .logs;
    for (log_id, sha) in &accepted {
        let log = listed
            .iter()
            .find(|l| &l.log_id == log_id)
            .unwrap_or_else(|| panic!("accepted upload {log_id} is missing"));
        assert_eq!(&log.sha256, sha);
    }
    let originals: BTreeSet<String> = logs.iter().map(|p| sha256_file(p)).collect();
    for log in &listed {
        assert!(
            originals.contains(&log.sha256),
            "log {} has bytes no client sent",
            log.log_id
        );
        let blob = find_blob(&data, &log.sha256)
            .unwrap_or_else(|| panic!("blob of log {} is missing", log.log_id));
        assert_eq!(sha256_file(&blob), log.sha256, "blob intact");
    }
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

/// The stored object for `sha256`, wherever under the data directory the store keeps it.
fn find_blob(dir: &Path, sha256: &str) -> Option<PathBuf> {
    for entry in std::fs::read_dir(dir).ok()?.flatten() {
        let p = entry.path();
        if p.is_dir() {
            if let Some(found) = find_blob(&p, sha256) {
                return Some(found);
            }
        } else if p.file_name().is_some_and(|n| n.to_string_lossy() == sha256) {
            return Some(p);
        }
    }
    None
}
