//! The gRPC API (`sysid.v1`): thin adapters from the generated tonic services to the [`App`]
//! calls.
//!
//! Each call reads the bearer token from the `authorization: Bearer <token>` metadata,
//! authenticates it, runs the application call and maps an [`ApiError`] with
//! [`ApiError::to_status`] (the table's code, the message, and the field as `sysid-field`
//! metadata). Nothing here decides anything the HTTP API could decide differently.
//!
//! Message limits: `UploadLog` accepts chunks of up to [`MAX_CHUNK_BYTES`]; other requests up
//! to tonic's default of 4 MiB; responses are not limited here (channel data and exports are
//! bounded by the application calls).

use std::convert::Infallible;

use axum::response::IntoResponse;
use bytes::Bytes;
use futures::StreamExt;
use futures::stream::BoxStream;
use tonic::server::NamedService;
use tonic::{Request, Response, Status, Streaming};

use crate::app::{App, pb};
use crate::auth::Principal;
use crate::error::{ApiError, ApiResult, Code};
use crate::serve::Stopping;

use pb::estimator_service_server::{EstimatorService, EstimatorServiceServer};
use pb::fleet_service_server::{FleetService, FleetServiceServer};
use pb::job_service_server::{JobService, JobServiceServer};
use pb::log_service_server::{LogService, LogServiceServer};
use pb::model_service_server::{ModelService, ModelServiceServer};
use pb::token_service_server::{TokenService, TokenServiceServer};

/// Largest `chunk` of an `UploadLog` message (the client library sends 1 MiB).
pub const MAX_CHUNK_BYTES: usize = 4 << 20;

/// Largest encoded `UploadLog` message: a full chunk plus room for the framing.
const MAX_UPLOAD_MESSAGE_BYTES: usize = MAX_CHUNK_BYTES + (64 << 10);

/// The fully qualified names of the sysid services, as health checks and reflection know them.
pub const SERVICE_NAMES: [&str; 6] = [
    <LogServiceServer<GrpcApi> as NamedService>::NAME,
    <JobServiceServer<GrpcApi> as NamedService>::NAME,
    <ModelServiceServer<GrpcApi> as NamedService>::NAME,
    <FleetServiceServer<GrpcApi> as NamedService>::NAME,
    <EstimatorServiceServer<GrpcApi> as NamedService>::NAME,
    <TokenServiceServer<GrpcApi> as NamedService>::NAME,
];

/// Implements every `sysid.v1` service over one [`App`].
#[derive(Clone)]
pub struct GrpcApi {
    app: App,
    stopping: Stopping,
}

impl GrpcApi {
    /// Adapters over `app`; server streams end when `stopping` fires.
    pub fn new(app: App, stopping: Stopping) -> Self {
        GrpcApi { app, stopping }
    }

    async fn principal<T>(&self, req: &Request<T>) -> Result<Principal, Status> {
        let header = req.metadata().get("authorization").map(|v| v.as_bytes());
        let token = crate::http::bearer_token(header).map_err(|e| e.to_status())?;
        self.app
            .authenticate(token)
            .await
            .map_err(|e| e.to_status())
    }

    /// An application stream as a gRPC server stream that ends at shutdown.
    fn stream<T, U>(
        &self,
        s: crate::app::ApiStream<T>,
        f: fn(T) -> U,
    ) -> BoxStream<'static, Result<U, Status>>
    where
        T: Send + 'static,
        U: Send + 'static,
    {
        self.stopping
            .until(s.map(move |item| item.map(f).map_err(|e| e.to_status())))
            .boxed()
    }
}

/// Adds a tonic service under its `/package.Service/` prefix (as tonic's own `Routes` does,
/// but without its catch-all fallback, which would swallow the HTTP API's 404s).
pub fn add_service<S>(router: axum::Router, svc: S) -> axum::Router
where
    S: tower::Service<
            axum::http::Request<axum::body::Body>,
            Error = Infallible,
            Response = axum::http::Response<tonic::body::Body>,
        > + NamedService
        + Clone
        + Send
        + Sync
        + 'static,
    S::Future: Send + 'static,
{
    router.route_service(&format!("/{}/{{*rest}}", S::NAME), svc)
}

/// The six sysid services (not health or reflection) as routes.
pub fn router(app: App, stopping: Stopping) -> axum::Router {
    let api = GrpcApi::new(app, stopping);
    let mut router = axum::Router::new();
    router = add_service(
        router,
        LogServiceServer::new(api.clone()).max_decoding_message_size(MAX_UPLOAD_MESSAGE_BYTES),
    );
    router = add_service(router, JobServiceServer::new(api.clone()));
    router = add_service(router, ModelServiceServer::new(api.clone()));
    router = add_service(router, FleetServiceServer::new(api.clone()));
    router = add_service(router, EstimatorServiceServer::new(api.clone()));
    add_service(router, TokenServiceServer::new(api))
}

/// The gRPC answer to a path no service serves: status UNIMPLEMENTED.
pub fn unimplemented_response(path: &str) -> axum::response::Response {
    let status = Status::unimplemented(format!(
        "no gRPC method `{}` here; `grpcurl ADDR list` shows the services",
        path.trim_start_matches('/')
    ));
    status.into_http::<axum::body::Body>().into_response()
}

fn reply<T>(result: ApiResult<T>) -> Result<Response<T>, Status> {
    result.map(Response::new).map_err(|e| e.to_status())
}

/// Authenticates, then calls `App::$call(&principal, request)`.
macro_rules! unary {
    ($self:ident, $req:ident, $call:ident) => {{
        let p = $self.principal(&$req).await?;
        reply($self.app.$call(&p, $req.into_inner()).await)
    }};
}

/// Maps one message after the first of an upload stream to its bytes.
fn upload_chunk(item: Result<pb::UploadLogRequest, Status>) -> ApiResult<Bytes> {
    use pb::upload_log_request::Part;
    match item {
        Ok(pb::UploadLogRequest {
            part: Some(Part::Chunk(bytes)),
        }) => Ok(Bytes::from(bytes)),
        Ok(pb::UploadLogRequest { part: None }) => Ok(Bytes::new()),
        Ok(pb::UploadLogRequest {
            part: Some(Part::Metadata(_)),
        }) => Err(ApiError::invalid(
            "metadata",
            "metadata came again after the first message; send it once, first, then only chunks",
        )),
        Err(status) => Err(stream_error(&status)),
    }
}

/// The error of an upload stream that broke: a message over the size limit, or a client that
/// went away (the application then stores nothing).
fn stream_error(status: &Status) -> ApiError {
    match status.code() {
        tonic::Code::OutOfRange | tonic::Code::ResourceExhausted => ApiError {
            code: Code::ResourceExhausted,
            message: format!(
                "{}; send chunks of at most {} MiB",
                status.message(),
                MAX_CHUNK_BYTES >> 20
            ),
            field: Some("chunk".into()),
        },
        _ => ApiError {
            code: Code::Cancelled,
            message: format!(
                "the upload stream was interrupted ({}); nothing was stored: upload the file again",
                status.message()
            ),
            field: Some("chunk".into()),
        },
    }
}

#[tonic::async_trait]
impl LogService for GrpcApi {
    async fn upload_log(
        &self,
        req: Request<Streaming<pb::UploadLogRequest>>,
    ) -> Result<Response<pb::UploadLogResponse>, Status> {
        let p = self.principal(&req).await?;
        let mut stream = req.into_inner();
        let first = stream
            .message()
            .await
            .map_err(|e| stream_error(&e).to_status())?;
        let meta = match first.and_then(|m| m.part) {
            Some(pb::upload_log_request::Part::Metadata(meta)) => meta,
            _ => {
                return Err(ApiError::invalid(
                    "metadata",
                    "the first UploadLog message must carry `metadata` (vehicle, file_name, size, \
                     sha256); send the chunks after it",
                )
                .to_status());
            }
        };
        let chunks = stream.map(upload_chunk).boxed();
        reply(self.app.upload_log(&p, meta, chunks).await)
    }

    async fn get_log(&self, req: Request<pb::GetLogRequest>) -> Result<Response<pb::Log>, Status> {
        unary!(self, req, get_log)
    }

    async fn list_logs(
        &self,
        req: Request<pb::ListLogsRequest>,
    ) -> Result<Response<pb::ListLogsResponse>, Status> {
        unary!(self, req, list_logs)
    }

    async fn list_channels(
        &self,
        req: Request<pb::ListChannelsRequest>,
    ) -> Result<Response<pb::ListChannelsResponse>, Status> {
        unary!(self, req, list_channels)
    }

    async fn get_channel_data(
        &self,
        req: Request<pb::GetChannelDataRequest>,
    ) -> Result<Response<pb::ChannelData>, Status> {
        unary!(self, req, get_channel_data)
    }

    async fn delete_log(
        &self,
        req: Request<pb::DeleteLogRequest>,
    ) -> Result<Response<pb::DeleteLogResponse>, Status> {
        unary!(self, req, delete_log)
    }
}

#[tonic::async_trait]
impl JobService for GrpcApi {
    async fn submit_job(
        &self,
        req: Request<pb::SubmitJobRequest>,
    ) -> Result<Response<pb::Job>, Status> {
        unary!(self, req, submit_job)
    }

    async fn get_job(&self, req: Request<pb::GetJobRequest>) -> Result<Response<pb::Job>, Status> {
        unary!(self, req, get_job)
    }

    async fn list_jobs(
        &self,
        req: Request<pb::ListJobsRequest>,
    ) -> Result<Response<pb::ListJobsResponse>, Status> {
        unary!(self, req, list_jobs)
    }

    async fn cancel_job(
        &self,
        req: Request<pb::CancelJobRequest>,
    ) -> Result<Response<pb::Job>, Status> {
        unary!(self, req, cancel_job)
    }

    type WatchJobStream = BoxStream<'static, Result<pb::JobEvent, Status>>;

    async fn watch_job(
        &self,
        req: Request<pb::WatchJobRequest>,
    ) -> Result<Response<Self::WatchJobStream>, Status> {
        let p = self.principal(&req).await?;
        let jobs = self
            .app
            .watch_job(&p, req.into_inner())
            .await
            .map_err(|e| e.to_status())?;
        Ok(Response::new(
            self.stream(jobs, |job| pb::JobEvent { job: Some(job) }),
        ))
    }
}

#[tonic::async_trait]
impl ModelService for GrpcApi {
    async fn get_model(
        &self,
        req: Request<pb::GetModelRequest>,
    ) -> Result<Response<pb::Model>, Status> {
        unary!(self, req, get_model)
    }

    async fn get_latest_model(
        &self,
        req: Request<pb::GetLatestModelRequest>,
    ) -> Result<Response<pb::Model>, Status> {
        unary!(self, req, get_latest_model)
    }

    async fn list_models(
        &self,
        req: Request<pb::ListModelsRequest>,
    ) -> Result<Response<pb::ListModelsResponse>, Status> {
        unary!(self, req, list_models)
    }

    async fn model_history(
        &self,
        req: Request<pb::ModelHistoryRequest>,
    ) -> Result<Response<pb::ModelHistoryResponse>, Status> {
        unary!(self, req, model_history)
    }

    async fn compare_models(
        &self,
        req: Request<pb::CompareModelsRequest>,
    ) -> Result<Response<pb::CompareModelsResponse>, Status> {
        unary!(self, req, compare_models)
    }

    type WatchModelsStream = BoxStream<'static, Result<pb::Model, Status>>;

    async fn watch_models(
        &self,
        req: Request<pb::WatchModelsRequest>,
    ) -> Result<Response<Self::WatchModelsStream>, Status> {
        let p = self.principal(&req).await?;
        let models = self
            .app
            .watch_models(&p, req.into_inner())
            .await
            .map_err(|e| e.to_status())?;
        Ok(Response::new(self.stream(models, |m| m)))
    }

    async fn export_model(
        &self,
        req: Request<pb::ExportModelRequest>,
    ) -> Result<Response<pb::ExportModelResponse>, Status> {
        unary!(self, req, export_model)
    }
}

#[tonic::async_trait]
impl FleetService for GrpcApi {
    async fn create_vehicle(
        &self,
        req: Request<pb::CreateVehicleRequest>,
    ) -> Result<Response<pb::Vehicle>, Status> {
        unary!(self, req, create_vehicle)
    }

    async fn list_vehicles(
        &self,
        req: Request<pb::ListVehiclesRequest>,
    ) -> Result<Response<pb::ListVehiclesResponse>, Status> {
        unary!(self, req, list_vehicles)
    }

    async fn get_vehicle(
        &self,
        req: Request<pb::GetVehicleRequest>,
    ) -> Result<Response<pb::Vehicle>, Status> {
        unary!(self, req, get_vehicle)
    }

    async fn fleet_summary(
        &self,
        req: Request<pb::FleetSummaryRequest>,
    ) -> Result<Response<pb::FleetSummaryResponse>, Status> {
        unary!(self, req, fleet_summary)
    }

    async fn list_drift(
        &self,
        req: Request<pb::ListDriftRequest>,
    ) -> Result<Response<pb::ListDriftResponse>, Status> {
        unary!(self, req, list_drift)
    }
}

#[tonic::async_trait]
impl EstimatorService for GrpcApi {
    async fn list_estimators(
        &self,
        req: Request<pb::ListEstimatorsRequest>,
    ) -> Result<Response<pb::ListEstimatorsResponse>, Status> {
        unary!(self, req, list_estimators)
    }
}

#[tonic::async_trait]
impl TokenService for GrpcApi {
    async fn create_token(
        &self,
        req: Request<pb::CreateTokenRequest>,
    ) -> Result<Response<pb::CreateTokenResponse>, Status> {
        unary!(self, req, create_token)
    }

    async fn list_tokens(
        &self,
        req: Request<pb::ListTokensRequest>,
    ) -> Result<Response<pb::ListTokensResponse>, Status> {
        unary!(self, req, list_tokens)
    }

    async fn revoke_token(
        &self,
        req: Request<pb::RevokeTokenRequest>,
    ) -> Result<Response<pb::TokenInfo>, Status> {
        unary!(self, req, revoke_token)
    }
}
