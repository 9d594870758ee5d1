//! Load generator of issue 5's speed goals, using the typed client library:
//!
//! 1. `GetLatestModel` from 64 concurrent clients for 30 s: requests/s and latency percentiles
//!    (goal >= 5,000 requests/s with p99 < 10 ms on the 2-core machine, server and load sharing
//!    it);
//! 2. upload throughput over loopback (goal >= 200 MB/s): one 64 MiB log, streamed;
//! 3. 1,000 small ARX jobs through the queue (goal < 60 s from the first submit to the last
//!    model).
//!
//! Run: `cargo bench -p sysid-tests --bench load` (release). Options after `--`:
//! `--seconds N` (default 30), `--clients N` (default 64), `--jobs N` (default 1000),
//! `--upload-mib N` (default 64), `--upload-file PATH` (also upload this file, e.g. a real
//! ULog or DataFlash log, and report its figure next to the CSV one), `--only upload` (run only
//! the upload section), `--server URL --token T` to load an already running server
//! instead of the in-process one (which runs on its own runtime, on its own threads, as a
//! separate server process would).

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use sysid_client::remote::{Client, pb};
use sysid_server::auth::Role;
use sysid_server::{App, Config};

struct Options {
    seconds: u64,
    clients: usize,
    jobs: usize,
    upload_mib: usize,
    upload_file: Option<std::path::PathBuf>,
    only_upload: bool,
    server: Option<(String, String)>,
}

fn options() -> Options {
    let mut o = Options {
        seconds: 30,
        clients: 64,
        jobs: 1000,
        upload_mib: 64,
        upload_file: None,
        only_upload: false,
        server: None,
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut url = None;
    let mut token = None;
    let mut i = 0;
    while i < args.len() {
        let value = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--seconds" => o.seconds = value.parse().expect("--seconds N"),
            "--clients" => o.clients = value.parse().expect("--clients N"),
            "--jobs" => o.jobs = value.parse().expect("--jobs N"),
            "--upload-mib" => o.upload_mib = value.parse().expect("--upload-mib N"),
            "--upload-file" => o.upload_file = Some(value.into()),
            "--only" => {
                assert_eq!(value, "upload", "--only takes `upload`");
                o.only_upload = true;
            }
            "--server" => url = Some(value),
            "--token" => token = Some(value),
            // cargo bench passes --bench; ignore anything else.
            _ => {
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    if let (Some(u), Some(t)) = (url, token) {
        o.server = Some((u, t));
    }
    o
}

/// Starts the server on its own runtime and threads; returns its URL and an admin token.
fn start_server() -> (String, String, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let config = Config {
                data_dir: data,
                listen: "127.0.0.1:0".parse().unwrap(),
                max_upload_bytes: 4 << 30,
                ..Config::default()
            };
            let listener = tokio::net::TcpListener::bind(config.listen).await.unwrap();
            let addr = listener.local_addr().unwrap();
            let app = App::open(config).await.unwrap();
            let token = app
                .bootstrap_token("load", Role::Admin, "load")
                .await
                .unwrap()
                .token;
            tx.send((format!("http://{addr}"), token)).unwrap();
            sysid_server::serve::serve(app, listener, std::future::pending())
                .await
                .unwrap();
        });
    });
    let (url, token) = rx.recv().unwrap();
    (url, token, dir)
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// A CSV log of a known ARX system, `rows` long.
fn csv_bytes(rows: usize, seed: u64) -> Vec<u8> {
    let mut state = seed ^ 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut text = String::with_capacity(rows * 32 + 16);
    text.push_str("time,u,y\n");
    let (mut y1, mut y2, mut u1) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..rows {
        let u = if next() > 0.0 { 1.0 } else { -1.0 };
        let y = 1.5 * y1 - 0.7 * y2 + u1 + 0.02 * next();
        text.push_str(&format!("{:.2},{u},{y:.6}\n", k as f64 * 0.01));
        (y2, y1, u1) = (y1, y, u);
    }
    text.into_bytes()
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(bytes))
}

async fn upload_bytes(client: &Client, bytes: Vec<u8>, name: &str) -> pb::UploadLogResponse {
    let meta = pb::UploadMetadata {
        vehicle: "load-1".into(),
        file_name: name.into(),
        size: bytes.len() as u64,
        sha256: sha256_hex(&bytes),
        format: String::new(),
    };
    client
        .upload_reader(meta, std::io::Cursor::new(bytes), |_| {})
        .await
        .unwrap()
}

fn arx_job(log_id: &str, name: &str) -> pb::SubmitJobRequest {
    pb::SubmitJobRequest {
        log_id: log_id.into(),
        estimator: "arx".into(),
        params: [("na", "2"), ("nb", "1"), ("nk", "1")]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
        inputs: vec!["u".into()],
        output: "y".into(),
        vehicle: "load-1".into(),
        name: name.into(),
        seed: 1,
        ..Default::default()
    }
}

fn main() {
    let o = options();
    let (url, token, _dir) = match o.server.clone() {
        Some((u, t)) => (u, t, tempfile::tempdir().unwrap()),
        None => start_server(),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async move {
        let client = Client::connect(&url, &token).await.unwrap();
        println!("server {url}; load average at start: {}", loadavg());
        if o.only_upload {
            upload_section(&client, &o).await;
            println!("load average at end: {}", loadavg());
            return;
        }

        // A model to read.
        let small = upload_bytes(&client, csv_bytes(2000, 1), "small.csv").await;
        let job = client.submit_job(arx_job(&small.log_id, "roll")).await.unwrap();
        wait(&client, &job.job_id).await;

        // 1. GetLatestModel at N concurrent clients; one connection per client.
        let stop = Arc::new(AtomicBool::new(false));
        let mut tasks = Vec::new();
        for _ in 0..o.clients {
            let c = Client::connect(&url, &token).await.unwrap();
            let stop = stop.clone();
            tasks.push(tokio::spawn(async move {
                let mut lat = Vec::with_capacity(1 << 16);
                let mut errors = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    let t = Instant::now();
                    let r = c
                        .get_latest_model(pb::GetLatestModelRequest {
                            vehicle: "load-1".into(),
                            name: "roll".into(),
                            include_series: false,
                        })
                        .await;
                    lat.push(t.elapsed());
                    if r.is_err() {
                        errors += 1;
                    }
                }
                (lat, errors)
            }));
        }
        let t0 = Instant::now();
        tokio::time::sleep(Duration::from_secs(o.seconds)).await;
        stop.store(true, Ordering::Relaxed);
        let mut all = Vec::new();
        let mut errors = 0;
        for t in tasks {
            let (lat, e) = t.await.unwrap();
            all.extend(lat);
            errors += e;
        }
        let elapsed = t0.elapsed().as_secs_f64();
        all.sort_unstable();
        println!(
            "GetLatestModel: {} clients, {:.1} s: {} requests, {:.0} requests/s, errors {}, \
             p50 {:.2} ms, p90 {:.2} ms, p99 {:.2} ms, max {:.2} ms (goal >= 5000/s, p99 < 10 ms)",
            o.clients,
            elapsed,
            all.len(),
            all.len() as f64 / elapsed,
            errors,
            ms(percentile(&all, 0.50)),
            ms(percentile(&all, 0.90)),
            ms(percentile(&all, 0.99)),
            ms(all.last().copied().unwrap_or_default()),
        );

        // 2. Upload throughput.
        upload_section(&client, &o).await;

        // 3. N small ARX jobs through the queue.
        let t = Instant::now();
        let mut ids = Vec::with_capacity(o.jobs);
        for i in 0..o.jobs {
            let j = client
                .submit_job(arx_job(&small.log_id, &format!("m{}", i % 10)))
                .await
                .unwrap();
            ids.push(j.job_id);
        }
        let submitted = t.elapsed().as_secs_f64();
        for id in &ids {
            wait(&client, id).await;
        }
        let secs = t.elapsed().as_secs_f64();
        println!(
            "jobs: {} ARX(2,1,1) jobs on 2000 samples: submitted in {:.2} s, all models written in {:.2} s = {:.0} jobs/s (goal < 60 s)",
            o.jobs,
            submitted,
            secs,
            o.jobs as f64 / secs
        );
        println!("load average at end: {}", loadavg());
    });
}

/// Uploads one CSV log of `--upload-mib` MiB (then the `--upload-file`, if any) and prints
/// the throughput of each, end to end: the call answers once the bytes are stored, verified
/// and decoded.
async fn upload_section(client: &Client, o: &Options) {
    let big = csv_of_size(o.upload_mib << 20, 2);
    let size = big.len();
    let t = Instant::now();
    let up = upload_bytes(client, big, "big.csv").await;
    let secs = t.elapsed().as_secs_f64();
    assert!(!up.already_stored);
    let rows = client
        .list_channels(pb::ListChannelsRequest {
            log_id: up.log_id.clone(),
        })
        .await
        .unwrap()
        .channels
        .first()
        .map_or(0, |c| c.samples);
    println!(
        "upload: {:.1} MB CSV in {:.3} s = {:.0} MB/s end to end (hash check, store, decode of {rows} rows included; goal >= 200 MB/s)",
        size as f64 / 1e6,
        secs,
        size as f64 / 1e6 / secs,
    );
    if let Some(path) = &o.upload_file {
        let bytes = std::fs::read(path).unwrap();
        let size = bytes.len();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let t = Instant::now();
        let up = upload_bytes(client, bytes, &name).await;
        let secs = t.elapsed().as_secs_f64();
        let log = client
            .get_log(pb::GetLogRequest {
                log_id: up.log_id.clone(),
            })
            .await
            .unwrap();
        println!(
            "upload: {:.1} MB {} ({name}) in {:.3} s = {:.0} MB/s end to end{}",
            size as f64 / 1e6,
            log.format,
            secs,
            size as f64 / 1e6 / secs,
            if up.already_stored {
                " (already stored: not written again)"
            } else {
                ""
            },
        );
    }
}

/// A CSV log of about `bytes` bytes (whole rows).
fn csv_of_size(bytes: usize, seed: u64) -> Vec<u8> {
    // Rows average about 20.6 bytes; aim a little high, then cut at a row boundary.
    let mut text = csv_bytes(bytes / 20 + 16, seed);
    if text.len() > bytes
        && let Some(end) = text[..bytes].iter().rposition(|&b| b == b'\n')
    {
        text.truncate(end + 1);
    }
    text
}

async fn wait(client: &Client, job_id: &str) {
    loop {
        let j = client
            .get_job(pb::GetJobRequest {
                job_id: job_id.into(),
            })
            .await
            .unwrap();
        if j.state == pb::JobState::Succeeded as i32 {
            return;
        }
        assert!(
            j.state < pb::JobState::Succeeded as i32,
            "job {job_id} ended {:?}: {}",
            j.state,
            j.error
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}
