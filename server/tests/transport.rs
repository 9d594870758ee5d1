//! The transport on a real listener (port 0): gRPC with health and reflection, the HTTP/JSON
//! API with its OpenAPI document, `/healthz`, `/metrics`, authentication on both APIs and
//! graceful shutdown, driven through the typed client library.

#![allow(clippy::unwrap_used)]

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use futures::StreamExt;
use sysid_client::remote::{Client, ClientError, pb};
use sysid_server::auth::Role;
use sysid_server::{App, Config, ServeError};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

struct Server {
    addr: SocketAddr,
    app: App,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<Result<(), ServeError>>,
    _dir: tempfile::TempDir,
}

impl Server {
    async fn start() -> Server {
        let dir = tempfile::tempdir().unwrap();
        let app = App::open(Config {
            data_dir: dir.path().into(),
            workers: 1,
            ..Config::default()
        })
        .await
        .unwrap();
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(sysid_server::serve(app.clone(), listener, async move {
            let _ = stopped.await;
        }));
        let server = Server {
            addr,
            app,
            stop: Some(stop),
            task,
            _dir: dir,
        };
        server.wait_healthy().await;
        server
    }

    /// Polls `/healthz` every 20 ms for at most 10 s.
    async fn wait_healthy(&self) {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Ok(r) = http(self.addr, "GET", "/healthz", None, b"").await
                && r.status == 200
            {
                assert_eq!(r.text(), "ok\n");
                return;
            }
            assert!(Instant::now() < deadline, "the server never became healthy");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    async fn admin_token(&self) -> String {
        self.app
            .bootstrap_token("transport", Role::Admin, "test")
            .await
            .unwrap()
            .token
    }

    /// Signals shutdown and waits (at most 20 s) for `serve` to return.
    async fn shutdown(mut self) {
        let _ = self.stop.take().unwrap().send(());
        tokio::time::timeout(Duration::from_secs(20), self.task)
            .await
            .expect("serve did not return within 20 s of the shutdown signal")
            .unwrap()
            .unwrap();
    }
}

struct HttpResponse {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl HttpResponse {
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.text()))
    }

    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// One HTTP/1.0 request (the server closes the connection after the response, so the body
/// needs no chunked decoding).
async fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    auth: Option<&str>,
    body: &[u8],
) -> std::io::Result<HttpResponse> {
    let mut stream = TcpStream::connect(addr).await?;
    let mut head = format!(
        "{method} {path} HTTP/1.0\r\nHost: {addr}\r\nContent-Length: {}\r\n",
        body.len()
    );
    if let Some(auth) = auth {
        head.push_str(&format!("Authorization: {auth}\r\n"));
    }
    if !body.is_empty() {
        head.push_str("Content-Type: application/json\r\n");
    }
    head.push_str("\r\n");
    stream.write_all(head.as_bytes()).await?;
    stream.write_all(body).await?;
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw).await?;
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| std::io::Error::other("no end of headers"))?;
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut lines = head.split("\r\n");
    let status = lines
        .next()
        .and_then(|l| l.split(' ').nth(1))
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| std::io::Error::other(format!("bad status line in {head}")))?;
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    Ok(HttpResponse {
        status,
        headers,
        body: raw[split + 4..].to_vec(),
    })
}

#[tokio::test]
async fn grpc_health_reports_every_sysid_service_serving_and_reflection_lists_them() {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;

    let server = Server::start().await;
    let channel = tonic::transport::Endpoint::from_shared(server.url())
        .unwrap()
        .connect()
        .await
        .unwrap();

    let mut health = HealthClient::new(channel.clone());
    for service in [
        "",
        "sysid.v1.LogService",
        "sysid.v1.JobService",
        "sysid.v1.TokenService",
    ] {
        let status = health
            .check(HealthCheckRequest {
                service: service.into(),
            })
            .await
            .unwrap()
            .into_inner()
            .status;
        assert_eq!(status, ServingStatus::Serving as i32, "service `{service}`");
    }

    let mut reflection = ServerReflectionClient::new(channel);
    let request = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut responses = reflection
        .server_reflection_info(futures::stream::iter([request]))
        .await
        .unwrap()
        .into_inner();
    let response = responses.next().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = response.message_response else {
        panic!("not a service list: {response:?}");
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    for expected in [
        "sysid.v1.LogService",
        "sysid.v1.JobService",
        "sysid.v1.ModelService",
        "sysid.v1.FleetService",
        "sysid.v1.EstimatorService",
        "sysid.v1.TokenService",
        "grpc.health.v1.Health",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "{expected} not in {names:?}"
        );
    }
    server.shutdown().await;
}

#[tokio::test]
async fn list_estimators_answers_over_grpc_and_http_with_a_token() {
    let server = Server::start().await;
    let token = server.admin_token().await;

    let client = Client::connect(&server.url(), &token).await.unwrap();
    let grpc = client
        .list_estimators(pb::ListEstimatorsRequest {})
        .await
        .unwrap();
    let mut grpc_ids: Vec<&str> = grpc.estimators.iter().map(|e| e.id.as_str()).collect();
    grpc_ids.sort_unstable();
    assert_eq!(grpc_ids, ["armax", "arx", "cia", "freq", "lse", "oe"]);

    let r = http(
        server.addr,
        "GET",
        "/api/v1/estimators",
        Some(&format!("Bearer {token}")),
        b"",
    )
    .await
    .unwrap();
    assert_eq!(r.status, 200, "{}", r.text());
    assert!(
        r.header("content-type")
            .unwrap()
            .starts_with("application/json")
    );
    let body: pb::ListEstimatorsResponse = serde_json::from_slice(&r.body).unwrap();
    assert_eq!(body, grpc, "HTTP and gRPC disagree");
    let json = r.json();
    assert!(json["estimators"][0]["params"].is_array(), "{json}");
    server.shutdown().await;
}

#[tokio::test]
async fn calls_without_a_valid_token_are_refused_on_both_apis_with_the_error_shape() {
    let server = Server::start().await;

    let anonymous = Client::connect(&server.url(), "").await.unwrap();
    let err = anonymous
        .list_estimators(pb::ListEstimatorsRequest {})
        .await
        .unwrap_err();
    assert!(
        matches!(err, ClientError::Unauthenticated { .. }),
        "{err:?}"
    );
    assert!(
        err.to_string().starts_with("the token was refused: "),
        "{err}"
    );

    let wrong = Client::connect(&server.url(), "sysid_not_a_token")
        .await
        .unwrap();
    let err = wrong
        .list_logs(pb::ListLogsRequest::default())
        .await
        .unwrap_err();
    assert_eq!(err.code(), Some(tonic::Code::Unauthenticated), "{err}");

    for auth in [
        None,
        Some("Bearer sysid_not_a_token"),
        Some("Basic dXNlcjpwdw=="),
    ] {
        let r = http(server.addr, "GET", "/api/v1/logs", auth, b"")
            .await
            .unwrap();
        assert_eq!(r.status, 401, "{auth:?}: {}", r.text());
        let json = r.json();
        assert_eq!(json["error"]["code"], "unauthenticated", "{json}");
        assert!(
            json["error"]["message"].as_str().unwrap().len() > 20,
            "{json}"
        );
        assert!(json["error"].get("field").is_some(), "{json}");
    }

    // POST routes refuse before reading the body.
    let r = http(server.addr, "POST", "/api/v1/jobs", None, b"{}")
        .await
        .unwrap();
    assert_eq!(r.status, 401, "{}", r.text());
    server.shutdown().await;
}

#[tokio::test]
async fn bad_requests_get_the_json_error_naming_the_field_and_unknown_paths_404() {
    let server = Server::start().await;
    let token = format!("Bearer {}", server.admin_token().await);

    let r = http(
        server.addr,
        "POST",
        "/api/v1/jobs",
        Some(&token),
        b"{not json",
    )
    .await
    .unwrap();
    assert_eq!(r.status, 400, "{}", r.text());
    assert_eq!(r.json()["error"]["field"], "body");

    let r = http(
        server.addr,
        "GET",
        "/api/v1/jobs?state=done",
        Some(&token),
        b"",
    )
    .await
    .unwrap();
    assert_eq!(r.status, 400, "{}", r.text());
    assert_eq!(r.json()["error"]["field"], "state");

    let r = http(server.addr, "GET", "/api/v1/nothing", Some(&token), b"")
        .await
        .unwrap();
    assert_eq!(r.status, 404, "{}", r.text());
    assert_eq!(r.json()["error"]["code"], "not_found");

    // An upload whose first message is not metadata is refused naming `metadata`.
    let channel = tonic::transport::Endpoint::from_shared(server.url())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut logs = pb::log_service_client::LogServiceClient::new(channel);
    let mut request = tonic::Request::new(futures::stream::iter([pb::UploadLogRequest {
        part: Some(pb::upload_log_request::Part::Chunk(vec![1, 2, 3])),
    }]));
    request
        .metadata_mut()
        .insert("authorization", token.parse().unwrap());
    let status = logs.upload_log(request).await.unwrap_err();
    assert_eq!(status.code(), tonic::Code::InvalidArgument, "{status:?}");
    assert_eq!(
        status
            .metadata()
            .get("sysid-field")
            .unwrap()
            .to_str()
            .unwrap(),
        "metadata"
    );
    server.shutdown().await;
}

#[tokio::test]
async fn the_openapi_document_parses_and_lists_the_routes_without_a_token() {
    let server = Server::start().await;
    let r = http(server.addr, "GET", "/api/v1/openapi.json", None, b"")
        .await
        .unwrap();
    assert_eq!(r.status, 200, "{}", r.text());
    let doc = r.json();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."), "{doc}");
    let paths = doc["paths"].as_object().unwrap();
    for path in [
        "/api/v1/logs",
        "/api/v1/jobs",
        "/api/v1/jobs/{job_id}/watch",
        "/api/v1/models/{model_id}/export",
        "/api/v1/fleet/summary",
        "/api/v1/estimators",
    ] {
        assert!(paths.contains_key(path), "{path} missing");
    }
    assert!(paths["/api/v1/logs"]["post"].is_object());
    assert!(doc["components"]["schemas"]["SubmitJobRequest"].is_object());
    assert_eq!(
        doc["components"]["securitySchemes"]["bearer"]["scheme"],
        "bearer"
    );
    server.shutdown().await;
}

#[tokio::test]
async fn metrics_count_requests_by_api_method_and_status_and_list_every_family() {
    let server = Server::start().await;
    let token = server.admin_token().await;
    let client = Client::connect(&server.url(), &token).await.unwrap();
    client
        .list_estimators(pb::ListEstimatorsRequest {})
        .await
        .unwrap();
    let anonymous = Client::connect(&server.url(), "").await.unwrap();
    let _ = anonymous
        .list_estimators(pb::ListEstimatorsRequest {})
        .await;
    let r = http(
        server.addr,
        "GET",
        "/api/v1/estimators",
        Some(&format!("Bearer {token}")),
        b"",
    )
    .await
    .unwrap();
    assert_eq!(r.status, 200);

    let r = http(server.addr, "GET", "/metrics", None, b"")
        .await
        .unwrap();
    assert_eq!(r.status, 200);
    assert!(
        r.header("content-type")
            .unwrap()
            .starts_with("application/openmetrics-text")
    );
    let text = r.text();
    // Labelled families appear once they have a sample (no fit has run here, so
    // `sysid_fit_duration_seconds` is absent); the job gauge always lists every state.
    for family in [
        "# TYPE sysid_requests counter",
        "# TYPE sysid_request_duration_seconds histogram",
        "# TYPE sysid_jobs gauge",
        "sysid_jobs{state=\"queued\"} 0",
        "sysid_requests_total{api=\"grpc\",method=\"sysid.v1.EstimatorService/ListEstimators\",status=\"Ok\"} 1",
        "sysid_requests_total{api=\"grpc\",method=\"sysid.v1.EstimatorService/ListEstimators\",status=\"Unauthenticated\"} 1",
        "sysid_requests_total{api=\"http\",method=\"GET /api/v1/estimators\",status=\"200\"} 1",
        "sysid_requests_total{api=\"http\",method=\"GET /healthz\",status=\"200\"}",
    ] {
        assert!(text.contains(family), "`{family}` missing from\n{text}");
    }
    server.shutdown().await;
}

#[tokio::test]
async fn shutdown_reports_not_serving_ends_watch_streams_and_returns() {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};

    let server = Server::start().await;
    let token = server.admin_token().await;
    let client = Client::connect(&server.url(), &token).await.unwrap();
    let channel = tonic::transport::Endpoint::from_shared(server.url())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = HealthClient::new(channel);
    let mut watch = health
        .watch(HealthCheckRequest {
            service: "sysid.v1.LogService".into(),
        })
        .await
        .unwrap()
        .into_inner();
    let first = watch.next().await.unwrap().unwrap();
    assert_eq!(first.status, ServingStatus::Serving as i32);

    // A model watch open across the shutdown must end, not hold the server up.
    let models = client.watch_models(pb::WatchModelsRequest::default()).await;

    let addr = server.addr;
    let started = Instant::now();
    server.shutdown().await;
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "shutdown took {:?}",
        started.elapsed()
    );
    let next = watch.next().await.unwrap().unwrap();
    assert_eq!(next.status, ServingStatus::NotServing as i32);
    if let Ok(mut models) = models {
        assert!(
            tokio::time::timeout(Duration::from_secs(5), models.next())
                .await
                .is_ok(),
            "the model watch did not end at shutdown"
        );
    }
    assert!(TcpStream::connect(addr).await.is_err(), "still accepting");
}

#[tokio::test]
async fn uploads_over_grpc_and_http_store_bytes_once_and_an_interrupted_stream_stores_nothing() {
    let server = Server::start().await;
    let token = server.admin_token().await;
    let client = Client::connect(&server.url(), &token).await.unwrap();
    let dir = tempfile::tempdir().unwrap();

    // ~1.4 MB: two chunks of the client's 1 MiB.
    let mut csv = String::from("time,u,y\n");
    for k in 0..45_000 {
        let t = k as f64 * 0.01;
        csv.push_str(&format!(
            "{t:.2},{:.6},{:.6}\n",
            (t * 3.0).sin(),
            (t * 2.0).cos()
        ));
    }
    let path = dir.path().join("sweep.csv");
    std::fs::write(&path, &csv).unwrap();
    let size = csv.len() as u64;

    let mut progress = Vec::new();
    let first = client
        .upload_file(&path, "quad1", |n| progress.push(n))
        .await
        .unwrap();
    assert!(!first.already_stored);
    assert_eq!(first.bytes, size);
    assert_eq!(progress.last(), Some(&size), "{progress:?}");
    assert!(progress.windows(2).all(|w| w[0] <= w[1]), "{progress:?}");

    // The same bytes over HTTP: already stored, same log, 200 instead of 201.
    let (sha256, _) = sysid_client::remote::hash_file(&path).unwrap();
    let query =
        format!("/api/v1/logs?vehicle=quad1&file_name=sweep.csv&sha256={sha256}&size={size}");
    let auth = format!("Bearer {token}");
    let r = http(server.addr, "POST", &query, Some(&auth), csv.as_bytes())
        .await
        .unwrap();
    assert_eq!(r.status, 200, "{}", r.text());
    let again: pb::UploadLogResponse = serde_json::from_slice(&r.body).unwrap();
    assert!(again.already_stored);
    assert_eq!(again.log_id, first.log_id);

    // New bytes over HTTP, metadata in headers: 201.
    let small = "time,u,y\n0,0,0\n0.01,1,0.5\n0.02,0,0.25\n";
    let small_path = dir.path().join("small.csv");
    std::fs::write(&small_path, small).unwrap();
    let (small_sha, _) = sysid_client::remote::hash_file(&small_path).unwrap();
    let mut stream = TcpStream::connect(server.addr).await.unwrap();
    let head = format!(
        "POST /api/v1/logs HTTP/1.0\r\nAuthorization: {auth}\r\nx-sysid-vehicle: quad2\r\n\
         x-sysid-file-name: small.csv\r\nx-sysid-sha256: {small_sha}\r\nContent-Length: {}\r\n\r\n{small}",
        small.len()
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    let mut raw = String::new();
    stream.read_to_string(&mut raw).await.unwrap();
    assert!(raw.starts_with("HTTP/1.0 201"), "{raw}");

    // An upload whose client dies mid-stream stores nothing. The client talks through a
    // proxy that forwards up to the chunk's bytes, then ends the connection to the server
    // as a killed client process would.
    const MARKER: &[u8] = b"time,u,y\n0,0,0\n# interrupted-upload-marker\n";
    let proxy = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let proxy_addr = proxy.local_addr().unwrap();
    let upstream = server.addr;
    let proxy_task = tokio::spawn(async move {
        let (inbound, _) = proxy.accept().await.unwrap();
        let outbound = TcpStream::connect(upstream).await.unwrap();
        let (mut in_r, mut in_w) = inbound.into_split();
        let (mut out_r, mut out_w) = outbound.into_split();
        let back = tokio::spawn(async move {
            let _ = tokio::io::copy(&mut out_r, &mut in_w).await;
        });
        let mut seen = Vec::new();
        let mut buf = [0u8; 16 << 10];
        while !seen.windows(MARKER.len()).any(|w| w == MARKER) {
            let n = in_r.read(&mut buf).await.unwrap();
            assert!(n > 0, "the client closed before sending the chunk");
            out_w.write_all(&buf[..n]).await.unwrap();
            seen.extend_from_slice(&buf[..n]);
        }
        out_w.shutdown().await.unwrap();
        back.abort();
    });
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{proxy_addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut logs = pb::log_service_client::LogServiceClient::new(channel);
    let meta = pb::UploadLogRequest {
        part: Some(pb::upload_log_request::Part::Metadata(pb::UploadMetadata {
            vehicle: "quad3".into(),
            file_name: "cut.csv".into(),
            size: 1000,
            sha256: "0".repeat(64),
            format: String::new(),
        })),
    };
    let chunk = pb::UploadLogRequest {
        part: Some(pb::upload_log_request::Part::Chunk(MARKER.to_vec())),
    };
    let parts = futures::stream::iter([meta, chunk]).chain(futures::stream::pending());
    let mut request = tonic::Request::new(parts);
    request
        .metadata_mut()
        .insert("authorization", auth.parse().unwrap());
    let call = tokio::spawn(async move { logs.upload_log(request).await });
    proxy_task.await.unwrap();
    let _ = call.await;

    // The application saw the broken stream as an error (Cancelled), not as a short upload
    // (InvalidArgument): wait for the request to be counted.
    let deadline = Instant::now() + Duration::from_secs(10);
    let cancelled = "method=\"sysid.v1.LogService/UploadLog\",status=\"Cancelled\"} 1";
    loop {
        let metrics = http(server.addr, "GET", "/metrics", None, b"")
            .await
            .unwrap()
            .text();
        if metrics.contains(cancelled) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "`{cancelled}` never counted:\n{metrics}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }

    let listed = client
        .list_logs(pb::ListLogsRequest::default())
        .await
        .unwrap();
    let mut vehicles: Vec<&str> = listed.logs.iter().map(|l| l.vehicle.as_str()).collect();
    vehicles.sort_unstable();
    assert_eq!(vehicles, ["quad1", "quad2"], "{listed:?}");
    server.shutdown().await;
}

/// A self-signed P-256 certificate for 127.0.0.1 and localhost, valid until 2126. Made with
/// `openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 36500
/// -subj "/CN=sysid test" -addext "subjectAltName=IP:127.0.0.1,DNS:localhost"
/// -addext "basicConstraints=critical,CA:FALSE"`. Test use only.
const TEST_CERT: &str = "\
-----BEGIN CERTIFICATE-----
MIIBmTCCAUCgAwIBAgIUclrJ7PU0fXgGkryE5EVuXWPUI8kwCgYIKoZIzj0EAwIw
FTETMBEGA1UEAwwKc3lzaWQgdGVzdDAgFw0yNjEyMTMwOTUzMzdaGA8yMTI2MTEx
OTA5NTMzN1owFTETMBEGA1UEAwwKc3lzaWQgdGVzdDBZMBMGByqGSM49AgEGCCqG
SM49AwEHA0IABGRqB67w7vmf/pDqFvaM+omGfiqdWKmvolD6don7ZqhisRdPchGi
Tt1iIPecWwvu/BD87+yESok+srTURCZrcd2jbDBqMB0GA1UdDgQWBBQi8C2D+Q72
Fdb4eLs0u23bUuwedTAfBgNVHSMEGDAWgBQi8C2D+Q72Fdb4eLs0u23bUuwedTAa
BgNVHREEEzARhwR/AAABgglsb2NhbGhvc3QwDAYDVR0TAQH/BAIwADAKBggqhkjO
PQQDAgNHADBEAiA0Fmnb+rTeRtAiPIya7H30W8CrKlj1F0TLYjGDAYwDtgIgDHVz
4cTaeK7eN8hCv/ikpKZYV9lrx62HYkeLokxKH0Y=
-----END CERTIFICATE-----
";

/// The private key of [`TEST_CERT`].
const TEST_KEY: &str = "\
-----BEGIN PRIVATE KEY-----
MIGHAgEAMBMGByqGSM49AgEGCCqGSM49AwEHBG0wawIBAQQgjW7EXhonKKzemxnZ
q5JqaQhWKddmeSLcixHp0zgVqoChRANCAARkageu8O75n/6Q6hb2jPqJhn4qnVip
r6JQ+naJ+2aoYrEXT3IRok7dYiD3nFsL7vwQ/O/shEqJPrK01EQma3Hd
-----END PRIVATE KEY-----
";

#[tokio::test]
async fn with_a_certificate_configured_the_server_speaks_tls_to_the_client_library() {
    let dir = tempfile::tempdir().unwrap();
    let cert = dir.path().join("cert.pem");
    let key = dir.path().join("key.pem");
    std::fs::write(&cert, TEST_CERT).unwrap();
    std::fs::write(&key, TEST_KEY).unwrap();
    let app = App::open(Config {
        data_dir: dir.path().join("data"),
        workers: 1,
        tls_cert: Some(cert),
        tls_key: Some(key),
        ..Config::default()
    })
    .await
    .unwrap();
    let token = app
        .bootstrap_token("tls", Role::Read, "test")
        .await
        .unwrap()
        .token;
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(sysid_server::serve(app, listener, async move {
        let _ = stopped.await;
    }));

    let options = sysid_client::remote::ClientOptions {
        ca_certificate_pem: Some(TEST_CERT.as_bytes().to_vec()),
        ..Default::default()
    };
    let client = sysid_client::remote::Client::connect_with(
        &format!("https://127.0.0.1:{}", addr.port()),
        &token,
        &options,
    )
    .await
    .unwrap();
    let estimators = client
        .list_estimators(pb::ListEstimatorsRequest {})
        .await
        .unwrap();
    assert_eq!(estimators.estimators.len(), 6);

    // Plain text on the TLS port gets no HTTP answer.
    let r = http(addr, "GET", "/healthz", None, b"").await;
    assert!(r.map(|r| r.status != 200).unwrap_or(true));

    // A client that does not trust the certificate is refused before any call.
    let untrusted = Client::connect(&format!("https://127.0.0.1:{}", addr.port()), &token).await;
    assert!(
        matches!(untrusted, Err(ClientError::Unreachable { .. })),
        "an untrusted certificate was accepted"
    );

    let _ = stop.send(());
    tokio::time::timeout(Duration::from_secs(20), task)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
}

#[tokio::test]
async fn a_missing_certificate_file_is_a_startup_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(Config {
        data_dir: dir.path().into(),
        tls_cert: Some(dir.path().join("nope.pem")),
        tls_key: Some(dir.path().join("nope.key")),
        ..Config::default()
    })
    .await
    .unwrap();
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let err = sysid_server::serve(app, listener, async {})
        .await
        .unwrap_err();
    assert!(matches!(err, ServeError::Tls { .. }), "{err:?}");
    assert!(err.to_string().contains("nope.pem"), "{err}");
}
