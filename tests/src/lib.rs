//! `sysid-tests`: end-to-end tests driving a real server through the client library.
//!
//! [`TestServer::start`] runs the real server (the library's `serve`, the same code the binary
//! runs) on `127.0.0.1:0` over a fresh temporary data directory and returns once `/healthz`
//! answers; tests then talk to it over gRPC with [`sysid_client::remote::Client`] and over HTTP
//! with `reqwest`. The crash test, which needs the server *binary*, lives in
//! `server/tests/crash.rs`; the command-line tour test finds the built binaries next to the
//! test executable.
//!
//! This crate is test support only: nothing here is used by the server or the CLI.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use sysid_client::remote::{Client, pb};
use sysid_server::auth::Role;
use sysid_server::{App, Config};

/// A server running in this process on an ephemeral port.
pub struct TestServer {
    /// The bound address.
    pub addr: SocketAddr,
    /// `http://addr`.
    pub url: String,
    /// The application, for direct inspection (database counts) in assertions.
    pub app: App,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<Result<(), sysid_server::serve::ServeError>>>,
    /// Keeps the data directory alive as long as the server.
    pub dir: tempfile::TempDir,
}

impl TestServer {
    /// Starts a server with the default configuration on a new data directory.
    pub async fn start() -> TestServer {
        TestServer::start_with(|_| {}).await
    }

    /// Starts a server after `adjust` has changed the configuration.
    pub async fn start_with(adjust: impl FnOnce(&mut Config)) -> TestServer {
        let dir = tempfile::tempdir().unwrap();
        let mut config = Config {
            data_dir: dir.path().join("data"),
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            workers: 2,
            ..Config::default()
        };
        adjust(&mut config);
        let listener = tokio::net::TcpListener::bind(config.listen).await.unwrap();
        let addr = listener.local_addr().unwrap();
        let app = App::open(config).await.unwrap();
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(sysid_server::serve::serve(app.clone(), listener, async {
            let _ = rx.await;
        }));
        let url = format!("http://{addr}");
        wait_healthy(&url).await;
        TestServer {
            addr,
            url,
            app,
            shutdown: Some(tx),
            task: Some(task),
            dir,
        }
    }

    /// A new token of `role` for `fleet` (the fleet is created if needed).
    pub async fn token(&self, fleet: &str, role: Role) -> String {
        self.app
            .bootstrap_token(fleet, role, "test")
            .await
            .unwrap()
            .token
    }

    /// A gRPC client with `token`.
    pub async fn client(&self, token: &str) -> Client {
        Client::connect(&self.url, token).await.unwrap()
    }

    /// An HTTP client and the API base URL.
    pub fn http(&self) -> Http {
        Http {
            base: format!("{}/api/v1", self.url),
            client: reqwest::Client::new(),
        }
    }

    /// Rows in `table` (for "nothing changed" assertions).
    pub async fn count(&self, table: &str) -> i64 {
        sysid_server::store::count_rows(self.app.db(), table)
            .await
            .unwrap()
    }

    /// Stops the server gracefully and waits for it.
    pub async fn stop(mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(task) = self.task.take() {
            tokio::time::timeout(Duration::from_secs(30), task)
                .await
                .expect("server stops within 30 s")
                .unwrap()
                .unwrap();
        }
    }
}

/// Polls `/healthz` until it answers 200 (deadline 30 s).
pub async fn wait_healthy(url: &str) {
    let client = reqwest::Client::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(r) = client.get(format!("{url}/healthz")).send().await
            && r.status().is_success()
        {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "server at {url} never became healthy"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A small HTTP/JSON client of `/api/v1`.
pub struct Http {
    /// `http://addr/api/v1`.
    pub base: String,
    /// The client.
    pub client: reqwest::Client,
}

impl Http {
    /// `GET base+path` with `token` (empty: none); returns the status and the JSON body.
    pub async fn get(&self, path: &str, token: &str) -> (u16, serde_json::Value) {
        let mut req = self.client.get(format!("{}{path}", self.base));
        if !token.is_empty() {
            req = req.bearer_auth(token);
        }
        json_response(req.send().await.unwrap()).await
    }

    /// `POST base+path` with a JSON body.
    pub async fn post(
        &self,
        path: &str,
        token: &str,
        body: &serde_json::Value,
    ) -> (u16, serde_json::Value) {
        let mut req = self.client.post(format!("{}{path}", self.base)).json(body);
        if !token.is_empty() {
            req = req.bearer_auth(token);
        }
        json_response(req.send().await.unwrap()).await
    }

    /// `DELETE base+path`.
    pub async fn delete(&self, path: &str, token: &str) -> (u16, serde_json::Value) {
        let mut req = self.client.delete(format!("{}{path}", self.base));
        if !token.is_empty() {
            req = req.bearer_auth(token);
        }
        json_response(req.send().await.unwrap()).await
    }

    /// Uploads `bytes` as a log of `vehicle`.
    pub async fn upload(
        &self,
        token: &str,
        vehicle: &str,
        file_name: &str,
        bytes: Vec<u8>,
        sha256: &str,
    ) -> (u16, serde_json::Value) {
        let size = bytes.len();
        let req = self
            .client
            .post(format!(
                "{}/logs?vehicle={vehicle}&file_name={file_name}&sha256={sha256}&size={size}",
                self.base
            ))
            .bearer_auth(token)
            .body(bytes);
        json_response(req.send().await.unwrap()).await
    }
}

async fn json_response(r: reqwest::Response) -> (u16, serde_json::Value) {
    let status = r.status().as_u16();
    let text = r.text().await.unwrap();
    let value = serde_json::from_str(&text).unwrap_or(serde_json::Value::String(text));
    (status, value)
}

/// A bundled fixture file (`tests/fixtures/<name>`).
pub fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// Lowercase hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(bytes))
}

/// The roll mix of the quad-X log171 (PROVENANCE.md): motors 2 and 3 minus 1 and 4.
pub const ROLL_MIX: &str = "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4";

/// An ARX(2,3,1) roll job on log171 over `start..end` s.
pub fn roll_job(log_id: &str, vehicle: &str, start: f64, end: f64) -> pb::SubmitJobRequest {
    pb::SubmitJobRequest {
        log_id: log_id.into(),
        estimator: "arx".into(),
        params: [("na", "2"), ("nb", "3"), ("nk", "1")]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
        inputs: vec![ROLL_MIX.into()],
        output: "IMU/GyrX".into(),
        window: Some(pb::Window {
            start: Some(start),
            end: Some(end),
        }),
        vehicle: vehicle.into(),
        name: "roll".into(),
        seed: 1,
        ..Default::default()
    }
}

/// Waits (watch stream) until `job_id` ends and returns its last state.
pub async fn wait_job(client: &Client, job_id: &str) -> pb::Job {
    use futures::StreamExt;
    let mut stream = client.watch_job(job_id).await.unwrap();
    let mut last = None;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
    loop {
        match tokio::time::timeout_at(deadline, stream.next()).await {
            Ok(Some(item)) => last = Some(item.unwrap()),
            Ok(None) => break,
            Err(_) => panic!("job {job_id} did not finish within 120 s: {last:?}"),
        }
    }
    let job = last.expect("watch gave at least the current state");
    assert!(
        job.state >= pb::JobState::Succeeded as i32,
        "watch ended before the job did: {job:?}"
    );
    job
}
