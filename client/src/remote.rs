//! The typed client of a sysid server's gRPC API (package `sysid.v1`).
//!
//! [`Client::connect`] opens one HTTP/2 channel (TLS for `https://` addresses) and sends the
//! token as `authorization: Bearer <token>` on every call. There is one method per RPC; each
//! takes the request message and returns the response message of [`pb`], or a [`ClientError`]
//! that says whether the server was unreachable, the token refused, or the call refused (with
//! the gRPC code, the message and the request field at fault). [`Client::upload_file`] hashes a
//! file and streams it in 1 MiB chunks; [`Client::watch_job`] and [`Client::watch_models`]
//! return streams.
//!
//! This module is not the server's types: it speaks only the wire messages of `sysid-proto`.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::stream::BoxStream;
use futures::{Stream, StreamExt};
use sha2::{Digest, Sha256};
use tokio::io::{AsyncRead, AsyncReadExt};
use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};

pub use sysid_proto::v1 as pb;

use pb::estimator_service_client::EstimatorServiceClient;
use pb::fleet_service_client::FleetServiceClient;
use pb::job_service_client::JobServiceClient;
use pb::log_service_client::LogServiceClient;
use pb::model_service_client::ModelServiceClient;
use pb::token_service_client::TokenServiceClient;

/// Size of the chunks [`Client::upload_file`] sends.
pub const UPLOAD_CHUNK_BYTES: usize = 1 << 20;

/// Largest response message accepted (channel data of a long log, exports).
const MAX_RESPONSE_BYTES: usize = 256 << 20;

/// Why a call failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No connection to the server.
    #[error(
        "cannot reach the sysid server at {addr}: {message}; check the address (--server or \
         SYSID_SERVER) and that the server is running"
    )]
    Unreachable {
        /// The address tried.
        addr: String,
        /// The transport's reason.
        message: String,
    },
    /// The server refused the token (missing, unknown or revoked).
    #[error(
        "the token was refused: {message}; check --token or SYSID_TOKEN (an admin makes tokens \
         with `sysid-server token create`)"
    )]
    Unauthenticated {
        /// The server's reason.
        message: String,
    },
    /// The server refused or failed the call.
    #[error("{message}")]
    Status {
        /// The gRPC code (the server's error table).
        code: tonic::Code,
        /// What is wrong and what to do, naming the field when there is one.
        message: String,
        /// The request field at fault (`params.na`, `window`), from the `sysid-field` metadata.
        field: Option<String>,
    },
    /// The server address cannot be used.
    #[error("invalid server address `{addr}`: {message}; use e.g. http://127.0.0.1:7070")]
    InvalidAddress {
        /// The address given.
        addr: String,
        /// What is wrong.
        message: String,
    },
    /// The token cannot be sent in a header.
    #[error("the token has characters that cannot be sent in a header; copy it again")]
    InvalidToken,
    /// A local file could not be read.
    #[error("cannot read `{path}`: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

impl ClientError {
    /// The gRPC code of a refused call (`Unauthenticated` for a refused token).
    pub fn code(&self) -> Option<tonic::Code> {
        match self {
            ClientError::Status { code, .. } => Some(*code),
            ClientError::Unauthenticated { .. } => Some(tonic::Code::Unauthenticated),
            ClientError::Unreachable { .. } => Some(tonic::Code::Unavailable),
            _ => None,
        }
    }

    /// The request field a refused call named.
    pub fn field(&self) -> Option<&str> {
        match self {
            ClientError::Status { field, .. } => field.as_deref(),
            _ => None,
        }
    }
}

/// Connection settings beyond the address and token.
#[derive(Debug, Clone)]
pub struct ClientOptions {
    /// PEM CA certificate to trust for `https://` (besides the system's roots), e.g. for a
    /// self-signed server certificate.
    pub ca_certificate_pem: Option<Vec<u8>>,
    /// How long connecting may take.
    pub connect_timeout: Duration,
}

impl Default for ClientOptions {
    fn default() -> Self {
        ClientOptions {
            ca_certificate_pem: None,
            connect_timeout: Duration::from_secs(5),
        }
    }
}

/// Adds the bearer token to every call.
#[derive(Clone)]
struct Bearer(Option<MetadataValue<Ascii>>);

impl Interceptor for Bearer {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(value) = &self.0 {
            req.metadata_mut().insert("authorization", value.clone());
        }
        Ok(req)
    }
}

type Svc = InterceptedService<Channel, Bearer>;

/// A connection to one sysid server with one token. Cheap to clone; clones share the
/// connection.
#[derive(Clone)]
pub struct Client {
    addr: String,
    logs: LogServiceClient<Svc>,
    jobs: JobServiceClient<Svc>,
    models: ModelServiceClient<Svc>,
    fleet: FleetServiceClient<Svc>,
    estimators: EstimatorServiceClient<Svc>,
    tokens: TokenServiceClient<Svc>,
}

/// Generates one unary method per RPC: `$client.$rpc(request)`.
macro_rules! unary {
    ($(#[$doc:meta] $rpc:ident: $client:ident, $req:ty => $resp:ty;)*) => {
        $(
            #[$doc]
            pub async fn $rpc(&self, req: $req) -> Result<$resp, ClientError> {
                self.$client
                    .clone()
                    .$rpc(req)
                    .await
                    .map(tonic::Response::into_inner)
                    .map_err(|s| self.error(s))
            }
        )*
    };
}

impl Client {
    /// Connects to the server at `addr` (`http://host:port`, `https://host:port`, or
    /// `host:port` meaning `http://`) with `token` (empty: no token).
    pub async fn connect(addr: &str, token: &str) -> Result<Client, ClientError> {
        Client::connect_with(addr, token, &ClientOptions::default()).await
    }

    /// [`Client::connect`] with settings.
    pub async fn connect_with(
        addr: &str,
        token: &str,
        options: &ClientOptions,
    ) -> Result<Client, ClientError> {
        let url = if addr.contains("://") {
            addr.to_string()
        } else {
            format!("http://{addr}")
        };
        let invalid = |message: String| ClientError::InvalidAddress {
            addr: addr.to_string(),
            message,
        };
        let mut endpoint = Endpoint::from_shared(url.clone())
            .map_err(|e| invalid(e.to_string()))?
            .connect_timeout(options.connect_timeout)
            .tcp_nodelay(true)
            .http2_keep_alive_interval(Duration::from_secs(30))
            .keep_alive_while_idle(true)
            // Large windows so one upload stream can fill a fast link.
            .initial_stream_window_size(4 << 20)
            .initial_connection_window_size(8 << 20);
        if url.starts_with("https://") {
            let mut tls = ClientTlsConfig::new().with_native_roots();
            if let Some(pem) = &options.ca_certificate_pem {
                tls = tls.ca_certificate(Certificate::from_pem(pem));
            }
            endpoint = endpoint
                .tls_config(tls)
                .map_err(|e| invalid(format!("TLS: {e}")))?;
        } else if !url.starts_with("http://") {
            return Err(invalid("the scheme must be http or https".into()));
        }
        let channel = endpoint
            .connect()
            .await
            .map_err(|e| ClientError::Unreachable {
                addr: url.clone(),
                message: error_chain(&e),
            })?;
        let bearer = if token.is_empty() {
            Bearer(None)
        } else {
            let value = format!("Bearer {token}")
                .parse::<MetadataValue<Ascii>>()
                .map_err(|_| ClientError::InvalidToken)?;
            Bearer(Some(value))
        };
        let svc = InterceptedService::new(channel, bearer);
        Ok(Client {
            addr: url,
            logs: LogServiceClient::new(svc.clone()).max_decoding_message_size(MAX_RESPONSE_BYTES),
            jobs: JobServiceClient::new(svc.clone()).max_decoding_message_size(MAX_RESPONSE_BYTES),
            models: ModelServiceClient::new(svc.clone())
                .max_decoding_message_size(MAX_RESPONSE_BYTES),
            fleet: FleetServiceClient::new(svc.clone())
                .max_decoding_message_size(MAX_RESPONSE_BYTES),
            estimators: EstimatorServiceClient::new(svc.clone())
                .max_decoding_message_size(MAX_RESPONSE_BYTES),
            tokens: TokenServiceClient::new(svc).max_decoding_message_size(MAX_RESPONSE_BYTES),
        })
    }

    /// The server address, as a URL.
    pub fn addr(&self) -> &str {
        &self.addr
    }

    fn error(&self, status: tonic::Status) -> ClientError {
        status_error(&self.addr, status)
    }

    unary! {
        /// LogService.GetLog.
        get_log: logs, pb::GetLogRequest => pb::Log;
        /// LogService.ListLogs.
        list_logs: logs, pb::ListLogsRequest => pb::ListLogsResponse;
        /// LogService.ListChannels.
        list_channels: logs, pb::ListChannelsRequest => pb::ListChannelsResponse;
        /// LogService.GetChannelData.
        get_channel_data: logs, pb::GetChannelDataRequest => pb::ChannelData;
        /// LogService.DeleteLog.
        delete_log: logs, pb::DeleteLogRequest => pb::DeleteLogResponse;
        /// JobService.SubmitJob.
        submit_job: jobs, pb::SubmitJobRequest => pb::Job;
        /// JobService.GetJob.
        get_job: jobs, pb::GetJobRequest => pb::Job;
        /// JobService.ListJobs.
        list_jobs: jobs, pb::ListJobsRequest => pb::ListJobsResponse;
        /// JobService.CancelJob.
        cancel_job: jobs, pb::CancelJobRequest => pb::Job;
        /// ModelService.GetModel.
        get_model: models, pb::GetModelRequest => pb::Model;
        /// ModelService.GetLatestModel.
        get_latest_model: models, pb::GetLatestModelRequest => pb::Model;
        /// ModelService.ListModels.
        list_models: models, pb::ListModelsRequest => pb::ListModelsResponse;
        /// ModelService.ModelHistory.
        model_history: models, pb::ModelHistoryRequest => pb::ModelHistoryResponse;
        /// ModelService.CompareModels.
        compare_models: models, pb::CompareModelsRequest => pb::CompareModelsResponse;
        /// ModelService.ExportModel.
        export_model: models, pb::ExportModelRequest => pb::ExportModelResponse;
        /// FleetService.CreateVehicle.
        create_vehicle: fleet, pb::CreateVehicleRequest => pb::Vehicle;
        /// FleetService.ListVehicles.
        list_vehicles: fleet, pb::ListVehiclesRequest => pb::ListVehiclesResponse;
        /// FleetService.GetVehicle.
        get_vehicle: fleet, pb::GetVehicleRequest => pb::Vehicle;
        /// FleetService.FleetSummary.
        fleet_summary: fleet, pb::FleetSummaryRequest => pb::FleetSummaryResponse;
        /// FleetService.ListDrift.
        list_drift: fleet, pb::ListDriftRequest => pb::ListDriftResponse;
        /// EstimatorService.ListEstimators.
        list_estimators: estimators, pb::ListEstimatorsRequest => pb::ListEstimatorsResponse;
        /// TokenService.CreateToken.
        create_token: tokens, pb::CreateTokenRequest => pb::CreateTokenResponse;
        /// TokenService.ListTokens.
        list_tokens: tokens, pb::ListTokensRequest => pb::ListTokensResponse;
        /// TokenService.RevokeToken.
        revoke_token: tokens, pb::RevokeTokenRequest => pb::TokenInfo;
    }

    /// JobService.WatchJob: the job's state now and at every change until it ends.
    pub async fn watch_job(
        &self,
        job_id: &str,
    ) -> Result<BoxStream<'static, Result<pb::Job, ClientError>>, ClientError> {
        let stream = self
            .jobs
            .clone()
            .watch_job(pb::WatchJobRequest {
                job_id: job_id.to_string(),
            })
            .await
            .map_err(|s| self.error(s))?
            .into_inner();
        let addr = self.addr.clone();
        Ok(stream
            .filter_map(move |item| {
                let item = match item {
                    Ok(pb::JobEvent { job: Some(job) }) => Some(Ok(job)),
                    Ok(pb::JobEvent { job: None }) => None,
                    Err(s) => Some(Err(status_error(&addr, s))),
                };
                futures::future::ready(item)
            })
            .boxed())
    }

    /// ModelService.WatchModels: every new model version of the fleet (or one vehicle or name).
    pub async fn watch_models(
        &self,
        req: pb::WatchModelsRequest,
    ) -> Result<BoxStream<'static, Result<pb::Model, ClientError>>, ClientError> {
        let stream = self
            .models
            .clone()
            .watch_models(req)
            .await
            .map_err(|s| self.error(s))?
            .into_inner();
        let addr = self.addr.clone();
        Ok(stream
            .map(move |item| item.map_err(|s| status_error(&addr, s)))
            .boxed())
    }

    /// Uploads the file at `path` for `vehicle`: hashes it first (SHA-256 and size, which the
    /// server checks), then streams it in [`UPLOAD_CHUNK_BYTES`] chunks, calling `progress`
    /// with the bytes sent so far.
    pub async fn upload_file(
        &self,
        path: &Path,
        vehicle: &str,
        progress: impl FnMut(u64),
    ) -> Result<pb::UploadLogResponse, ClientError> {
        let io_error = |source| ClientError::Io {
            path: path.to_path_buf(),
            source,
        };
        let owned = path.to_path_buf();
        let (sha256, size) = tokio::task::spawn_blocking(move || hash_file(&owned))
            .await
            .map_err(|e| io_error(std::io::Error::other(e)))?
            .map_err(io_error)?;
        let file = tokio::fs::File::open(path).await.map_err(io_error)?;
        let meta = pb::UploadMetadata {
            vehicle: vehicle.to_string(),
            file_name: path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            size,
            sha256,
            format: String::new(),
        };
        self.upload_reader(meta, file, progress)
            .await
            .map_err(|e| match e {
                ClientError::Io { source, .. } => io_error(source),
                other => other,
            })
    }

    /// Uploads `meta` then the bytes of `reader` in [`UPLOAD_CHUNK_BYTES`] chunks, calling
    /// `progress` with the bytes sent so far. `meta.size` and `meta.sha256` must describe the
    /// bytes (the server refuses the upload otherwise and stores nothing).
    pub async fn upload_reader<R>(
        &self,
        meta: pb::UploadMetadata,
        reader: R,
        mut progress: impl FnMut(u64),
    ) -> Result<pb::UploadLogResponse, ClientError>
    where
        R: AsyncRead + Unpin + Send + 'static,
    {
        use pb::upload_log_request::Part;

        let (sent_tx, mut sent_rx) = tokio::sync::watch::channel(0u64);
        let read_error: Arc<Mutex<Option<std::io::Error>>> = Arc::default();
        let first = pb::UploadLogRequest {
            part: Some(Part::Metadata(meta)),
        };
        let slot = read_error.clone();
        let chunks = futures::stream::unfold(Some((reader, 0u64)), move |state| {
            let sent_tx = sent_tx.clone();
            let slot = slot.clone();
            async move {
                let (mut reader, sent) = state?;
                match read_chunk(&mut reader).await {
                    Ok(chunk) if chunk.is_empty() => None,
                    Ok(chunk) => {
                        let sent = sent + chunk.len() as u64;
                        let _ = sent_tx.send(sent);
                        let msg = pb::UploadLogRequest {
                            part: Some(Part::Chunk(chunk)),
                        };
                        Some((msg, Some((reader, sent))))
                    }
                    Err(e) => {
                        // Ending the stream early makes the server refuse the short upload.
                        if let Ok(mut slot) = slot.lock() {
                            *slot = Some(e);
                        }
                        None
                    }
                }
            }
        });
        let requests = futures::stream::iter([first]).chain(chunks);
        let mut logs = self.logs.clone();
        let call = logs.upload_log(requests);
        tokio::pin!(call);
        let mut watching = true;
        let result = loop {
            tokio::select! {
                result = &mut call => break result,
                changed = sent_rx.changed(), if watching => match changed {
                    Ok(()) => progress(*sent_rx.borrow_and_update()),
                    Err(_) => watching = false,
                },
            }
        };
        if let Some(e) = read_error.lock().ok().and_then(|mut slot| slot.take()) {
            return Err(ClientError::Io {
                path: PathBuf::from("<upload>"),
                source: e,
            });
        }
        progress(*sent_rx.borrow());
        result
            .map(tonic::Response::into_inner)
            .map_err(|s| self.error(s))
    }
}

/// Reads up to one full chunk (short only at the end of the input).
async fn read_chunk<R: AsyncRead + Unpin>(reader: &mut R) -> std::io::Result<Vec<u8>> {
    let mut buf = vec![0u8; UPLOAD_CHUNK_BYTES];
    let mut filled = 0;
    while filled < buf.len() {
        let n = reader.read(&mut buf[filled..]).await?;
        if n == 0 {
            break;
        }
        filled += n;
    }
    buf.truncate(filled);
    Ok(buf)
}

/// SHA-256 (lowercase hex) and size of a file.
pub fn hash_file(path: &Path) -> std::io::Result<(String, u64)> {
    use std::io::Read;
    let mut file = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; UPLOAD_CHUNK_BYTES];
    let mut size = 0u64;
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
        size += n as u64;
    }
    Ok((hex::encode(hasher.finalize()), size))
}

/// The error of a failed call: transport failures (a status with a source, made by the client)
/// are `Unreachable`; the server's statuses keep their code, message and field.
fn status_error(addr: &str, status: tonic::Status) -> ClientError {
    let field = status
        .metadata()
        .get("sysid-field")
        .and_then(|v| v.to_str().ok())
        .map(str::to_owned);
    match status.code() {
        tonic::Code::Unauthenticated => ClientError::Unauthenticated {
            message: status.message().to_string(),
        },
        tonic::Code::Unavailable if std::error::Error::source(&status).is_some() => {
            ClientError::Unreachable {
                addr: addr.to_string(),
                message: error_chain(&status),
            }
        }
        code => ClientError::Status {
            code,
            message: status.message().to_string(),
            field,
        },
    }
}

/// An error and its sources, joined (transport errors hide the useful part in a source).
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let s_text = s.to_string();
        if !text.contains(&s_text) {
            text.push_str(": ");
            text.push_str(&s_text);
        }
        source = s.source();
    }
    text
}

/// Collects a stream of results into a vector, stopping at the first error.
pub async fn collect<T>(
    stream: impl Stream<Item = Result<T, ClientError>>,
) -> Result<Vec<T>, ClientError> {
    futures::pin_mut!(stream);
    let mut out = Vec::new();
    while let Some(item) = stream.next().await {
        out.push(item?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[tokio::test]
    async fn a_server_that_is_not_there_is_reported_unreachable_with_its_address() {
        // Port 9 (discard) on loopback: nothing listens there in a test environment.
        let err = match Client::connect("127.0.0.1:9", "t").await {
            Err(e) => e,
            Ok(_) => panic!("connected to nothing"),
        };
        assert!(matches!(err, ClientError::Unreachable { .. }), "{err:?}");
        assert!(err.to_string().contains("http://127.0.0.1:9"), "{err}");
    }

    #[tokio::test]
    async fn bad_addresses_and_tokens_are_refused_before_connecting() {
        let err = Client::connect("ftp://x", "t").await.err().unwrap();
        assert!(matches!(err, ClientError::InvalidAddress { .. }), "{err}");
        let err = Client::connect("http://exa mple", "t").await.err().unwrap();
        assert!(matches!(err, ClientError::InvalidAddress { .. }), "{err}");
    }

    #[test]
    fn server_statuses_keep_code_message_and_field() {
        let mut status = tonic::Status::invalid_argument("params.na: must be at least 1");
        status
            .metadata_mut()
            .insert("sysid-field", "params.na".parse().unwrap());
        let e = status_error("http://a", status);
        assert_eq!(e.code(), Some(tonic::Code::InvalidArgument));
        assert_eq!(e.field(), Some("params.na"));
        assert_eq!(e.to_string(), "params.na: must be at least 1");
        let e = status_error("http://a", tonic::Status::unauthenticated("unknown token"));
        assert!(
            e.to_string()
                .starts_with("the token was refused: unknown token"),
            "{e}"
        );
        // A server's own Unavailable (no transport source) is a refused call, not unreachable.
        let e = status_error("http://a", tonic::Status::unavailable("shutting down"));
        assert!(matches!(e, ClientError::Status { .. }), "{e:?}");
    }

    #[test]
    fn files_hash_to_their_sha256_and_size() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.bin");
        std::fs::write(&path, b"abc").unwrap();
        let (sha, size) = hash_file(&path).unwrap();
        // printf abc | sha256sum
        assert_eq!(
            sha,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(size, 3);
    }
}
