//! One listener for everything: gRPC (h2c, or HTTP/2 over TLS), the HTTP/JSON API, `/healthz`
//! and `/metrics`, with request tracing and metrics, optional TLS and graceful shutdown.
//!
//! HTTP/1.1 and HTTP/2 are told apart per connection (the HTTP/2 preface), and gRPC from
//! HTTP by path: gRPC paths are `/sysid.v1.Service/Method`, HTTP paths `/api/v1/...`, so both
//! live in one axum router.
//!
//! Shutdown, once the `shutdown` future completes: stop accepting connections; end the watch
//! streams, answer 503 on `/healthz` and tell the workers to stop claiming jobs (they finish or
//! release what they hold); report NOT_SERVING on the gRPC health service (health watches get
//! that status, then end); let requests in flight finish (at most [`SHUTDOWN_GRACE`]); wait
//! for the workers; return.

use std::future::Future;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::extract::{ConnectInfo, MatchedPath, Request, State};
use axum::http::HeaderMap;
use axum::http::header::CONTENT_TYPE;
use axum::middleware::Next;
use axum::response::Response;
use bytes::Bytes;
use futures::{Stream, StreamExt};
use hyper::body::{Body as HttpBody, Frame, SizeHint};
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use hyper_util::server::graceful::{GracefulShutdown, Watcher};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::net::TcpListener;
use tokio::sync::watch;
use tonic_health::ServingStatus;
use tonic_health::pb::health_server::{Health, HealthServer};
use tonic_health::pb::{HealthCheckRequest, HealthCheckResponse};
use tonic_health::server::{HealthReporter, HealthService};
use tracing::Instrument;

use crate::app::App;
use crate::grpc;

/// How long shutdown waits for requests in flight before closing their connections.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(30);

/// How long a TLS handshake may take.
const TLS_HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Errors starting the server.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The TLS certificate or key could not be read or used.
    #[error("TLS: `{path}`: {message}")]
    Tls {
        /// The file at fault.
        path: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// The reflection service could not load the descriptors (a build problem).
    #[error("gRPC reflection: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
    /// The listener has no local address.
    #[error("listener: {0}")]
    Listener(#[from] std::io::Error),
}

/// A shutdown signal that streams and handlers can watch: fires once, never un-fires.
#[derive(Clone, Debug)]
pub struct Stopping(watch::Receiver<bool>);

impl Stopping {
    /// A signal that never fires.
    pub fn never() -> Self {
        let (_tx, rx) = watch::channel(false);
        Stopping(rx)
    }

    /// The signal of `rx` (fires when it turns true).
    pub fn from_receiver(rx: watch::Receiver<bool>) -> Self {
        Stopping(rx)
    }

    /// Whether the signal has fired.
    pub fn is_stopping(&self) -> bool {
        *self.0.borrow()
    }

    /// Completes when the signal fires (never, if its sender is gone without firing).
    pub async fn wait(&self) {
        let mut rx = self.0.clone();
        if rx.wait_for(|stop| *stop).await.is_err() {
            std::future::pending::<()>().await;
        }
    }

    /// `stream` until the signal fires.
    pub fn until<S>(&self, stream: S) -> impl Stream<Item = S::Item> + Send + 'static
    where
        S: Stream + Send + 'static,
    {
        let me = self.clone();
        stream.take_until(Box::pin(async move { me.wait().await }))
    }
}

/// Reads the PEM certificate chain and private key into a rustls server configuration
/// offering HTTP/2 (gRPC) and HTTP/1.1.
pub fn load_tls(cert: &Path, key: &Path) -> Result<tokio_rustls::rustls::ServerConfig, ServeError> {
    use rustls_pemfile::Item;
    use tokio_rustls::rustls;

    let read = |path: &Path| {
        std::fs::read(path).map_err(|e| ServeError::Tls {
            path: path.into(),
            message: format!("cannot read: {e}"),
        })
    };
    let cert_pem = read(cert)?;
    let certs = rustls_pemfile::certs(&mut cert_pem.as_slice())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| ServeError::Tls {
            path: cert.into(),
            message: format!("not a PEM certificate chain: {e}"),
        })?;
    if certs.is_empty() {
        return Err(ServeError::Tls {
            path: cert.into(),
            message: "no CERTIFICATE block; give the PEM certificate chain as tls_cert".into(),
        });
    }
    let key_pem = read(key)?;
    let key_der = rustls_pemfile::read_all(&mut key_pem.as_slice())
        .find_map(|item| match item {
            Ok(Item::Pkcs8Key(k)) => Some(Ok(k.into())),
            Ok(Item::Pkcs1Key(k)) => Some(Ok(k.into())),
            Ok(Item::Sec1Key(k)) => Some(Ok(k.into())),
            Ok(_) => None,
            Err(e) => Some(Err(e)),
        })
        .transpose()
        .map_err(|e| ServeError::Tls {
            path: key.into(),
            message: format!("not a PEM private key: {e}"),
        })?
        .ok_or_else(|| ServeError::Tls {
            path: key.into(),
            message: "no PRIVATE KEY block; give the PEM private key as tls_key".into(),
        })?;
    // ring rather than aws-lc-rs: no C toolchain needed. rustls deprecates ring's provider only
    // because it lacks post-quantum key exchange; the classical suites it offers are sound.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| ServeError::Tls {
            path: cert.into(),
            message: e.to_string(),
        })?
        .with_no_client_auth()
        .with_single_cert(certs, key_der)
        .map_err(|e| ServeError::Tls {
            path: key.into(),
            message: format!("the key does not fit the certificate: {e}"),
        })?;
    config.alpn_protocols = vec![b"h2".to_vec(), b"http/1.1".to_vec()];
    Ok(config)
}

/// Whether a request is gRPC (by its content type).
fn is_grpc(headers: &HeaderMap) -> bool {
    headers
        .get(CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/grpc"))
}

/// The answer to a path no route serves: gRPC UNIMPLEMENTED or the JSON 404.
async fn fallback(req: Request) -> Response {
    if is_grpc(req.headers()) {
        grpc::unimplemented_response(req.uri().path())
    } else {
        crate::http::not_found(req.uri().path())
    }
}

/// The whole service: the sysid gRPC services, gRPC health (`health`) and reflection, the
/// HTTP API, `/healthz` and `/metrics`, traced and counted.
pub fn router(
    app: App,
    stopping: Stopping,
    health: HealthServer<impl Health>,
) -> Result<axum::Router, ServeError> {
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(sysid_proto::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let mut grpc_routes = grpc::router(app.clone(), stopping.clone());
    grpc_routes = grpc::add_service(grpc_routes, health);
    grpc_routes = grpc::add_service(grpc_routes, reflection().build_v1()?);
    grpc_routes = grpc::add_service(grpc_routes, reflection().build_v1alpha()?);
    Ok(grpc_routes
        .merge(crate::http::router_with(app.clone(), stopping))
        .merge(crate::web::router(app.clone()))
        .fallback(fallback)
        .layer(axum::middleware::from_fn_with_state(app, observe)))
}

/// Tracing span and metrics of one request. The metrics are recorded when the response body
/// ends (gRPC statuses arrive in the trailers) or is dropped.
async fn observe(State(app): State<App>, req: Request, next: Next) -> Response {
    let start = Instant::now();
    let grpc = is_grpc(req.headers());
    let method = req.method().clone();
    let path = req.uri().path().to_owned();
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|m| format!("{method} {}", m.as_str()));
    let peer = req
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map(|c| c.0.to_string())
        .unwrap_or_default();
    let span = tracing::info_span!(
        "request",
        api = if grpc { "grpc" } else { "http" },
        %method,
        %path,
        %peer
    );
    let (api, label) = if grpc {
        ("grpc", path.trim_start_matches('/').to_owned())
    } else {
        ("http", route.unwrap_or_else(|| "unknown".into()))
    };
    // Records the request even if the client goes away before the response (the future is
    // then dropped here, and the guard with it).
    let mut guard = Observed {
        inner: axum::body::Body::empty(),
        done: Some(Done {
            app,
            api,
            label,
            status: None,
            start,
            span: span.clone(),
        }),
    };
    let response = next.run(req).instrument(span).await;
    let mut done = guard.done.take();
    if let Some(done) = done.as_mut() {
        done.status = if grpc {
            response
                .headers()
                .get("grpc-status")
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.parse::<i32>().ok())
                .map(grpc_code_name)
        } else {
            Some(response.status().as_u16().to_string())
        };
    }
    response.map(|body| axum::body::Body::new(Observed { inner: body, done }))
}

fn grpc_code_name(code: i32) -> String {
    format!("{:?}", tonic::Code::from_i32(code))
}

/// What to record when a response ends.
struct Done {
    app: App,
    api: &'static str,
    label: String,
    /// The status; for gRPC `None` until the trailers arrive.
    status: Option<String>,
    start: Instant,
    span: tracing::Span,
}

impl Done {
    fn finish(self) {
        // A response without a status is one whose client went away (499 as nginx logs it).
        let status = self.status.unwrap_or_else(|| {
            if self.api == "grpc" {
                "Cancelled".into()
            } else {
                "499".into()
            }
        });
        // Unknown methods must not grow the label set.
        let label = if self.api == "grpc" && status == "Unimplemented" {
            "unknown"
        } else {
            &self.label
        };
        let seconds = self.start.elapsed().as_secs_f64();
        self.app
            .metrics()
            .request_finished(self.api, label, &status, seconds);
        let server_fault = matches!(status.as_str(), "Internal" | "Unknown" | "DataLoss")
            || status.starts_with('5');
        self.span.in_scope(|| {
            if server_fault {
                tracing::warn!(%status, ms = seconds * 1e3, "request failed");
            } else {
                tracing::debug!(%status, ms = seconds * 1e3, "request finished");
            }
        });
    }
}

/// A response body that records its request when it ends.
struct Observed {
    inner: axum::body::Body,
    done: Option<Done>,
}

impl HttpBody for Observed {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        let this = self.get_mut();
        let polled = Pin::new(&mut this.inner).poll_frame(cx);
        match &polled {
            Poll::Ready(Some(Ok(frame))) => {
                if let (Some(trailers), Some(done)) = (frame.trailers_ref(), this.done.as_mut())
                    && let Some(code) = trailers
                        .get("grpc-status")
                        .and_then(|v| v.to_str().ok())
                        .and_then(|v| v.parse::<i32>().ok())
                {
                    done.status = Some(grpc_code_name(code));
                }
            }
            Poll::Ready(None) => {
                if let Some(done) = this.done.take() {
                    done.finish();
                }
            }
            Poll::Ready(Some(Err(_))) => {
                if let Some(mut done) = this.done.take() {
                    done.status.get_or_insert_with(|| "error".into());
                    done.finish();
                }
            }
            Poll::Pending => {}
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

impl Drop for Observed {
    fn drop(&mut self) {
        if let Some(done) = self.done.take() {
            done.finish();
        }
    }
}

/// Serves `app` on `listener` (TLS when the configuration names a certificate and key) until
/// `shutdown` completes, then shuts down gracefully (see the module docs). Starts the job
/// workers and waits for them before returning.
pub async fn serve(
    app: App,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let tls = match (&app.config().tls_cert, &app.config().tls_key) {
        (Some(cert), Some(key)) => Some(tokio_rustls::TlsAcceptor::from(Arc::new(load_tls(
            cert, key,
        )?))),
        _ => None,
    };
    let addr = listener.local_addr()?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let stopping = Stopping::from_receiver(stop_rx.clone());

    let health = HealthReporter::new();
    set_health(&health, ServingStatus::Serving).await;
    let health_service = HealthServer::new(HealthUntilStop {
        inner: HealthService::from_health_reporter(health.clone()),
        stopping: stopping.clone(),
    });
    let router = router(app.clone(), stopping, health_service)?;
    let workers = app.start_workers(stop_rx);

    let mut builder = auto::Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(Duration::from_secs(30));
    builder
        .http2()
        .timer(TokioTimer::new())
        // Large windows so one upload stream can fill a fast link (the 64 KiB default caps
        // a single stream at a few hundred MB/s even on loopback).
        .initial_stream_window_size(4 << 20)
        .initial_connection_window_size(8 << 20)
        .keep_alive_interval(Duration::from_secs(20))
        .keep_alive_timeout(Duration::from_secs(20));
    let builder = Arc::new(builder);
    let graceful = GracefulShutdown::new();

    tracing::info!(%addr, tls = tls.is_some(), "serving gRPC and HTTP");
    let shutdown = shutdown;
    tokio::pin!(shutdown);
    loop {
        let (tcp, peer) = tokio::select! {
            () = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok(conn) => conn,
                Err(e) => {
                    // Out of file descriptors and the like: back off instead of spinning.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!(error = %e, %peer, "cannot set TCP_NODELAY");
        }
        let router = router.clone();
        let builder = builder.clone();
        let watcher = graceful.watcher();
        let tls = tls.clone();
        tokio::spawn(async move {
            match tls {
                None => serve_connection(&builder, watcher, tcp, router, peer).await,
                Some(acceptor) => {
                    match tokio::time::timeout(TLS_HANDSHAKE_TIMEOUT, acceptor.accept(tcp)).await {
                        Ok(Ok(stream)) => {
                            serve_connection(&builder, watcher, stream, router, peer).await
                        }
                        Ok(Err(e)) => tracing::debug!(error = %e, %peer, "TLS handshake failed"),
                        Err(_) => tracing::debug!(%peer, "TLS handshake timed out"),
                    }
                }
            }
        });
    }

    tracing::info!("shutting down: no new connections; finishing the requests in flight");
    drop(listener);
    // Ends the watch streams and tells the workers to stop claiming jobs. Before NOT_SERVING,
    // so a health watch that sees NOT_SERVING knows it is the last status.
    let _ = stop_tx.send(true);
    set_health(&health, ServingStatus::NotServing).await;
    if tokio::time::timeout(SHUTDOWN_GRACE, graceful.shutdown())
        .await
        .is_err()
    {
        tracing::warn!(
            grace_secs = SHUTDOWN_GRACE.as_secs(),
            "requests still running after the grace period; closing their connections"
        );
    }
    if let Err(e) = workers.await {
        tracing::error!(error = %e, "the job workers ended abnormally");
    }
    tracing::info!("shut down");
    Ok(())
}

/// The gRPC health service, whose `Watch` streams end at shutdown (after delivering
/// NOT_SERVING) instead of holding the connection open through the grace period.
struct HealthUntilStop {
    inner: HealthService,
    stopping: Stopping,
}

#[tonic::async_trait]
impl Health for HealthUntilStop {
    async fn check(
        &self,
        req: tonic::Request<HealthCheckRequest>,
    ) -> Result<tonic::Response<HealthCheckResponse>, tonic::Status> {
        self.inner.check(req).await
    }

    type WatchStream =
        futures::stream::BoxStream<'static, Result<HealthCheckResponse, tonic::Status>>;

    async fn watch(
        &self,
        req: tonic::Request<HealthCheckRequest>,
    ) -> Result<tonic::Response<Self::WatchStream>, tonic::Status> {
        let statuses = self.inner.watch(req).await?.into_inner();
        let stopping = self.stopping.clone();
        let last_is_sent = statuses.scan(false, move |ended, item| {
            if *ended {
                return futures::future::ready(None);
            }
            let not_serving =
                matches!(&item, Ok(r) if r.status == ServingStatus::NotServing as i32);
            *ended = not_serving && stopping.is_stopping();
            futures::future::ready(Some(item))
        });
        // Backstop for watches of names that never turn NOT_SERVING (unknown services).
        let backstop = self.stopping.clone();
        let stream = last_is_sent.take_until(Box::pin(async move {
            backstop.wait().await;
            tokio::time::sleep(Duration::from_secs(1)).await;
        }));
        Ok(tonic::Response::new(stream.boxed()))
    }
}

async fn set_health(health: &HealthReporter, status: ServingStatus) {
    health.set_service_status("", status).await;
    for name in grpc::SERVICE_NAMES {
        health.set_service_status(name, status).await;
    }
}

async fn serve_connection<I>(
    builder: &auto::Builder<TokioExecutor>,
    watcher: Watcher,
    io: I,
    router: axum::Router,
    peer: SocketAddr,
) where
    I: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let service =
        hyper::service::service_fn(move |mut req: hyper::Request<hyper::body::Incoming>| {
            req.extensions_mut().insert(ConnectInfo(peer));
            tower::ServiceExt::oneshot(router.clone(), req)
        });
    let conn = builder
        .serve_connection(TokioIo::new(io), service)
        .into_owned();
    if let Err(e) = watcher.watch(conn).await {
        tracing::debug!(error = %e, %peer, "connection ended with an error");
    }
}
