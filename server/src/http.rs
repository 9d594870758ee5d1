//! The HTTP/JSON API (`/api/v1/...`): REST-style routes over the same [`App`] calls as gRPC,
//! with an OpenAPI 3 document at `GET /api/v1/openapi.json`.
//!
//! Bodies are the `sysid.v1` messages in JSON with their proto field names (`log_id`), absent
//! fields taking their defaults, job states as lowercase strings (`"state": "queued"`); the
//! serde and schema derives come from `sysid-proto`, so the JSON and the gRPC messages cannot
//! drift apart. Query parameters are flat (`?vehicle=x&limit=50&cursor=...`). Every route under
//! `/api/v1` except the OpenAPI document needs `Authorization: Bearer <token>`. Errors are
//! `{"error": {"code", "message", "field"}}` with the status of the error table
//! ([`crate::Code::http`]).
//!
//! | Method | Path | Call |
//! |---|---|---|
//! | GET | `/api/v1/estimators` | ListEstimators |
//! | GET, POST | `/api/v1/logs` | ListLogs, UploadLog (raw body; `vehicle`, `file_name`, `sha256`, `size`, `format` in the query or `x-sysid-*` headers) |
//! | GET, DELETE | `/api/v1/logs/{log_id}` | GetLog, DeleteLog |
//! | GET | `/api/v1/logs/{log_id}/channels` | ListChannels |
//! | GET | `/api/v1/logs/{log_id}/channels/data?channel=..` | GetChannelData |
//! | GET, POST | `/api/v1/jobs` | ListJobs, SubmitJob |
//! | GET | `/api/v1/jobs/{job_id}` | GetJob |
//! | POST | `/api/v1/jobs/{job_id}/cancel` | CancelJob |
//! | GET | `/api/v1/jobs/{job_id}/watch` | WatchJob (server-sent events `job`, `error`) |
//! | GET | `/api/v1/models` | ListModels |
//! | GET | `/api/v1/models/latest?vehicle=..&name=..` | GetLatestModel |
//! | GET | `/api/v1/models/history?vehicle=..&name=..&parameter=..` | ModelHistory |
//! | GET | `/api/v1/models/compare?model_a=..&model_b=..` | CompareModels |
//! | GET | `/api/v1/models/watch` | WatchModels (server-sent events `model`, `error`) |
//! | GET | `/api/v1/models/{model_id}` | GetModel |
//! | GET | `/api/v1/models/{model_id}/export?format=..` | ExportModel (the file itself) |
//! | GET, POST | `/api/v1/vehicles` | ListVehicles, CreateVehicle |
//! | GET | `/api/v1/vehicles/{name}` | GetVehicle |
//! | GET | `/api/v1/fleet/summary?name=..` | FleetSummary |
//! | GET | `/api/v1/fleet/drift` | ListDrift |
//! | GET, POST | `/api/v1/tokens` | ListTokens, CreateToken |
//! | POST | `/api/v1/tokens/{token_id}/revoke` | RevokeToken |
//! | GET | `/api/v1/openapi.json` | this API's OpenAPI document (no token) |
//! | GET | `/healthz` | `ok` once the database answers (no token) |
//! | GET | `/metrics` | Prometheus metrics (no token) |

use std::convert::Infallible;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use axum::Json;
use axum::body::Body;
use axum::extract::{FromRequest, FromRequestParts, Path, Query, Request, State};
use axum::http::header::{AUTHORIZATION, CONTENT_DISPOSITION, CONTENT_LENGTH, CONTENT_TYPE};
use axum::http::request::Parts;
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures::StreamExt;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityRequirement, SecurityScheme};
use utoipa::{IntoParams, Modify, OpenApi, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use crate::app::{ApiStream, App, pb};
use crate::auth::Principal;
use crate::error::{ApiError, ApiResult, Code};
use crate::serve::Stopping;

/// The bearer token of an `authorization` header value: `None` when there is no header;
/// `Unauthenticated` when the header is not `Bearer <token>`.
pub fn bearer_token(header: Option<&[u8]>) -> ApiResult<Option<&str>> {
    let refused = |what: &str| {
        ApiError::new(
            Code::Unauthenticated,
            format!("{what}; send the header `authorization: Bearer <token>`"),
        )
    };
    let Some(raw) = header else {
        return Ok(None);
    };
    let text =
        std::str::from_utf8(raw).map_err(|_| refused("the authorization header is not text"))?;
    let (scheme, token) = text
        .trim()
        .split_once(' ')
        .ok_or_else(|| refused("the authorization header has no scheme"))?;
    if !scheme.eq_ignore_ascii_case("bearer") {
        return Err(refused("the authorization scheme is not Bearer"));
    }
    let token = token.trim();
    if token.is_empty() {
        return Err(refused("the bearer token is empty"));
    }
    Ok(Some(token))
}

/// An [`ApiError`] as an HTTP response: the error table's status and the JSON error body.
#[derive(Debug)]
pub struct HttpError(pub ApiError);

impl From<ApiError> for HttpError {
    fn from(e: ApiError) -> Self {
        HttpError(e)
    }
}

impl IntoResponse for HttpError {
    fn into_response(self) -> Response {
        let status =
            StatusCode::from_u16(self.0.code.http()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        (status, Json(self.0.to_json())).into_response()
    }
}

/// The JSON error body (for the OpenAPI document; the server writes [`ApiError::to_json`]).
#[derive(Serialize, ToSchema)]
struct ErrorBody {
    error: ErrorDetail,
}

/// One error: a row of the error table, what is wrong and what to do, and the field at fault.
#[derive(Serialize, ToSchema)]
struct ErrorDetail {
    /// `invalid_argument`, `failed_precondition`, `not_found`, `already_exists`,
    /// `unauthenticated`, `permission_denied`, `resource_exhausted`, `cancelled`,
    /// `unavailable` or `internal`.
    code: String,
    /// For a person.
    message: String,
    /// The request field at fault (`params.na`, `inputs[1]`, `window`), when there is one.
    field: Option<String>,
}

type HttpResult<T> = Result<T, HttpError>;

/// Router state.
#[derive(Clone)]
struct Ctx {
    app: App,
    stopping: Stopping,
    /// The OpenAPI document as JSON, set once the routes are known.
    openapi: Arc<OnceLock<String>>,
}

/// The caller, authenticated from the `Authorization` header.
struct Auth(Principal);

impl FromRequestParts<Ctx> for Auth {
    type Rejection = HttpError;

    async fn from_request_parts(parts: &mut Parts, ctx: &Ctx) -> HttpResult<Self> {
        let header = parts.headers.get(AUTHORIZATION).map(|v| v.as_bytes());
        let token = bearer_token(header)?;
        Ok(Auth(ctx.app.authenticate(token).await?))
    }
}

/// `Query` whose rejection is the JSON error naming `query`.
struct ApiQuery<T>(T);

impl<T: DeserializeOwned + Send, S: Send + Sync> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = HttpError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> HttpResult<Self> {
        Query::<T>::from_request_parts(parts, state)
            .await
            .map(|Query(v)| ApiQuery(v))
            .map_err(|e| HttpError(ApiError::invalid("query", e.body_text())))
    }
}

/// `Path<String>` whose rejection is the JSON error naming `path`.
struct ApiPath(String);

impl<S: Send + Sync> FromRequestParts<S> for ApiPath {
    type Rejection = HttpError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> HttpResult<Self> {
        Path::<String>::from_request_parts(parts, state)
            .await
            .map(|Path(v)| ApiPath(v))
            .map_err(|e| HttpError(ApiError::invalid("path", e.body_text())))
    }
}

/// `Json` whose rejection is the JSON error naming `body`.
struct ApiJson<T>(T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequest<S> for ApiJson<T> {
    type Rejection = HttpError;

    async fn from_request(req: Request, state: &S) -> HttpResult<Self> {
        Json::<T>::from_request(req, state)
            .await
            .map(|Json(v)| ApiJson(v))
            .map_err(|e| HttpError(ApiError::invalid("body", e.body_text())))
    }
}

fn page(limit: Option<u32>, cursor: Option<String>) -> Option<pb::Page> {
    (limit.is_some() || cursor.is_some()).then(|| pb::Page {
        limit: limit.unwrap_or(0),
        cursor: cursor.unwrap_or_default(),
    })
}

/// A server stream as server-sent events named `name`; an error becomes one `error` event
/// (the JSON error body) and ends the stream; shutdown ends it too.
fn sse<T: Serialize + Send + 'static>(
    stopping: &Stopping,
    stream: ApiStream<T>,
    name: &'static str,
) -> impl IntoResponse + use<T> {
    let events = futures::stream::unfold(Some(stream), move |state| async move {
        let mut stream = state?;
        match stream.next().await? {
            Ok(item) => {
                let event = Event::default()
                    .event(name)
                    .json_data(&item)
                    .unwrap_or_else(|e| {
                        Event::default().event("error").data(
                            ApiError::internal(format!("cannot encode: {e}"))
                                .to_json()
                                .to_string(),
                        )
                    });
                Some((Ok::<_, Infallible>(event), Some(stream)))
            }
            Err(e) => Some((
                Ok(Event::default()
                    .event("error")
                    .data(e.to_json().to_string())),
                None,
            )),
        }
    });
    Sse::new(stopping.until(events).boxed()).keep_alive(KeepAlive::default())
}

// ---------------------------------------------------------------------------------------------
// Estimators

/// Every estimator the server runs, with its parameter specs.
#[utoipa::path(get, path = "/api/v1/estimators", tag = "estimators",
    responses((status = 200, body = pb::ListEstimatorsResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn list_estimators(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
) -> HttpResult<Json<pb::ListEstimatorsResponse>> {
    let r = ctx
        .app
        .list_estimators(&p, pb::ListEstimatorsRequest {})
        .await?;
    Ok(Json(r))
}

// ---------------------------------------------------------------------------------------------
// Logs

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct ListLogsQuery {
    /// Only logs of this vehicle.
    vehicle: Option<String>,
    /// Only logs of this format (decoder id).
    format: Option<String>,
    /// RFC 3339: only logs uploaded after this instant.
    uploaded_after: Option<String>,
    /// RFC 3339: only logs uploaded before this instant.
    uploaded_before: Option<String>,
    /// Page size.
    limit: Option<u32>,
    /// `next_cursor` of the previous page.
    cursor: Option<String>,
}

/// Logs of the caller's fleet, newest first, paged.
#[utoipa::path(get, path = "/api/v1/logs", tag = "logs", params(ListLogsQuery),
    responses((status = 200, body = pb::ListLogsResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn list_logs(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<ListLogsQuery>,
) -> HttpResult<Json<pb::ListLogsResponse>> {
    let req = pb::ListLogsRequest {
        vehicle: q.vehicle.unwrap_or_default(),
        format: q.format.unwrap_or_default(),
        uploaded_after: q.uploaded_after.unwrap_or_default(),
        uploaded_before: q.uploaded_before.unwrap_or_default(),
        page: page(q.limit, q.cursor),
    };
    Ok(Json(ctx.app.list_logs(&p, req).await?))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct UploadQuery {
    /// Vehicle name within the token's fleet (or header `x-sysid-vehicle`).
    vehicle: Option<String>,
    /// The file's name (or header `x-sysid-file-name`).
    file_name: Option<String>,
    /// Declared lowercase hex SHA-256 of the body, checked (or header `x-sysid-sha256`).
    sha256: Option<String>,
    /// Declared size in bytes, checked (or header `x-sysid-size`; default: `Content-Length`).
    size: Option<u64>,
    /// Decoder id instead of detection (or header `x-sysid-format`).
    format: Option<String>,
}

/// The query value, else the `x-sysid-<name>` header, else empty.
fn meta_value(query: Option<String>, headers: &HeaderMap, header: &str) -> String {
    query
        .or_else(|| {
            headers
                .get(header)
                .and_then(|v| v.to_str().ok())
                .map(str::to_owned)
        })
        .unwrap_or_default()
}

/// Uploads a log: the body is the file's bytes, streamed. 201 when stored, 200 when the same
/// bytes were already stored.
#[utoipa::path(post, path = "/api/v1/logs", tag = "logs", params(UploadQuery),
    request_body(content = Vec<u8>, content_type = "application/octet-stream",
                 description = "the log file's bytes"),
    responses((status = 201, description = "stored", body = pb::UploadLogResponse),
              (status = 200, description = "the same bytes were already stored", body = pb::UploadLogResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn upload_log(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<UploadQuery>,
    headers: HeaderMap,
    body: Body,
) -> HttpResult<(StatusCode, Json<pb::UploadLogResponse>)> {
    let header_size = |name| {
        headers
            .get(name)
            .and_then(|v: &HeaderValue| v.to_str().ok())
            .and_then(|v| v.trim().parse::<u64>().ok())
    };
    let size = q
        .size
        .or_else(|| header_size("x-sysid-size"))
        .or_else(|| header_size(CONTENT_LENGTH.as_str()))
        .ok_or_else(|| {
            ApiError::invalid(
                "size",
                "the upload declares no size; give the file's size in bytes as `size` in the query \
                 (or send a Content-Length header)",
            )
        })?;
    let meta = pb::UploadMetadata {
        vehicle: meta_value(q.vehicle, &headers, "x-sysid-vehicle"),
        file_name: meta_value(q.file_name, &headers, "x-sysid-file-name"),
        size,
        sha256: meta_value(q.sha256, &headers, "x-sysid-sha256"),
        format: meta_value(q.format, &headers, "x-sysid-format"),
    };
    let chunks = body
        .into_data_stream()
        .map(|r| {
            r.map_err(|e| ApiError {
                code: Code::Cancelled,
                message: format!(
                    "the upload body was interrupted ({e}); nothing was stored: upload the file again"
                ),
                field: Some("body".into()),
            })
        })
        .boxed();
    let r = ctx.app.upload_log(&p, meta, chunks).await?;
    let status = if r.already_stored {
        StatusCode::OK
    } else {
        StatusCode::CREATED
    };
    Ok((status, Json(r)))
}

/// One log of the caller's fleet.
#[utoipa::path(get, path = "/api/v1/logs/{log_id}", tag = "logs",
    params(("log_id" = String, Path, description = "log id")),
    responses((status = 200, body = pb::Log),
              (status = "default", description = "error", body = ErrorBody)))]
async fn get_log(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(log_id): ApiPath,
) -> HttpResult<Json<pb::Log>> {
    Ok(Json(
        ctx.app.get_log(&p, pb::GetLogRequest { log_id }).await?,
    ))
}

/// Deletes a log.
#[utoipa::path(delete, path = "/api/v1/logs/{log_id}", tag = "logs",
    params(("log_id" = String, Path, description = "log id")),
    responses((status = 200, body = pb::DeleteLogResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn delete_log(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(log_id): ApiPath,
) -> HttpResult<Json<pb::DeleteLogResponse>> {
    Ok(Json(
        ctx.app
            .delete_log(&p, pb::DeleteLogRequest { log_id })
            .await?,
    ))
}

/// The channels of a stored log.
#[utoipa::path(get, path = "/api/v1/logs/{log_id}/channels", tag = "logs",
    params(("log_id" = String, Path, description = "log id")),
    responses((status = 200, body = pb::ListChannelsResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn list_channels(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(log_id): ApiPath,
) -> HttpResult<Json<pb::ListChannelsResponse>> {
    Ok(Json(
        ctx.app
            .list_channels(&p, pb::ListChannelsRequest { log_id })
            .await?,
    ))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct ChannelDataQuery {
    /// Channel name or expression.
    channel: String,
    /// Window start, seconds from the log's origin.
    start: Option<f64>,
    /// Window end, seconds from the log's origin.
    end: Option<f64>,
    /// Decimate to at most this many points.
    max_points: Option<u32>,
}

/// A window of one channel, decimated for plotting.
#[utoipa::path(get, path = "/api/v1/logs/{log_id}/channels/data", tag = "logs",
    params(("log_id" = String, Path, description = "log id"), ChannelDataQuery),
    responses((status = 200, body = pb::ChannelData),
              (status = "default", description = "error", body = ErrorBody)))]
async fn get_channel_data(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(log_id): ApiPath,
    ApiQuery(q): ApiQuery<ChannelDataQuery>,
) -> HttpResult<Json<pb::ChannelData>> {
    let window = (q.start.is_some() || q.end.is_some()).then_some(pb::Window {
        start: q.start,
        end: q.end,
    });
    let req = pb::GetChannelDataRequest {
        log_id,
        channel: q.channel,
        window,
        max_points: q.max_points.unwrap_or(0),
    };
    Ok(Json(ctx.app.get_channel_data(&p, req).await?))
}

// ---------------------------------------------------------------------------------------------
// Jobs

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct ListJobsQuery {
    /// Only jobs in this state: queued, running, succeeded, failed or cancelled.
    state: Option<String>,
    /// Only jobs of this vehicle.
    vehicle: Option<String>,
    /// Page size.
    limit: Option<u32>,
    /// `next_cursor` of the previous page.
    cursor: Option<String>,
}

/// Jobs of the caller's fleet, newest first, paged.
#[utoipa::path(get, path = "/api/v1/jobs", tag = "jobs", params(ListJobsQuery),
    responses((status = 200, body = pb::ListJobsResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn list_jobs(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<ListJobsQuery>,
) -> HttpResult<Json<pb::ListJobsResponse>> {
    let state = match q.state.as_deref() {
        None => pb::JobState::Unspecified,
        Some(name) => sysid_proto::json::job_state::parse(name).ok_or_else(|| {
            ApiError::invalid(
                "state",
                format!(
                    "unknown job state `{}`; use queued, running, succeeded, failed or cancelled",
                    name.chars().take(40).collect::<String>()
                ),
            )
        })?,
    };
    let req = pb::ListJobsRequest {
        state: state as i32,
        vehicle: q.vehicle.unwrap_or_default(),
        page: page(q.limit, q.cursor),
    };
    Ok(Json(ctx.app.list_jobs(&p, req).await?))
}

/// Validates and queues a job.
#[utoipa::path(post, path = "/api/v1/jobs", tag = "jobs", request_body = pb::SubmitJobRequest,
    responses((status = 201, description = "queued", body = pb::Job),
              (status = "default", description = "error", body = ErrorBody)))]
async fn submit_job(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiJson(req): ApiJson<pb::SubmitJobRequest>,
) -> HttpResult<(StatusCode, Json<pb::Job>)> {
    Ok((
        StatusCode::CREATED,
        Json(ctx.app.submit_job(&p, req).await?),
    ))
}

/// One job.
#[utoipa::path(get, path = "/api/v1/jobs/{job_id}", tag = "jobs",
    params(("job_id" = String, Path, description = "job id")),
    responses((status = 200, body = pb::Job),
              (status = "default", description = "error", body = ErrorBody)))]
async fn get_job(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(job_id): ApiPath,
) -> HttpResult<Json<pb::Job>> {
    Ok(Json(
        ctx.app.get_job(&p, pb::GetJobRequest { job_id }).await?,
    ))
}

/// Cancels a queued or running job.
#[utoipa::path(post, path = "/api/v1/jobs/{job_id}/cancel", tag = "jobs",
    params(("job_id" = String, Path, description = "job id")),
    responses((status = 200, body = pb::Job),
              (status = "default", description = "error", body = ErrorBody)))]
async fn cancel_job(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(job_id): ApiPath,
) -> HttpResult<Json<pb::Job>> {
    Ok(Json(
        ctx.app
            .cancel_job(&p, pb::CancelJobRequest { job_id })
            .await?,
    ))
}

/// The job's state now and at every change until it ends, as server-sent events `job` (a Job)
/// and `error` (an error body, last).
#[utoipa::path(get, path = "/api/v1/jobs/{job_id}/watch", tag = "jobs",
    params(("job_id" = String, Path, description = "job id")),
    responses((status = 200, content_type = "text/event-stream", body = pb::Job),
              (status = "default", description = "error", body = ErrorBody)))]
async fn watch_job(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(job_id): ApiPath,
) -> HttpResult<impl IntoResponse> {
    let jobs = ctx
        .app
        .watch_job(&p, pb::WatchJobRequest { job_id })
        .await?;
    Ok(sse(&ctx.stopping, jobs, "job"))
}

// ---------------------------------------------------------------------------------------------
// Models

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct ListModelsQuery {
    /// Only models of this vehicle.
    vehicle: Option<String>,
    /// Only models of this name (e.g. `roll`).
    name: Option<String>,
    /// Page size.
    limit: Option<u32>,
    /// `next_cursor` of the previous page.
    cursor: Option<String>,
    /// Keep each report's plot-ready `series` (left out by default).
    include_series: Option<bool>,
}

/// Models of the caller's fleet, filtered, paged.
#[utoipa::path(get, path = "/api/v1/models", tag = "models", params(ListModelsQuery),
    responses((status = 200, body = pb::ListModelsResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn list_models(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<ListModelsQuery>,
) -> HttpResult<Json<pb::ListModelsResponse>> {
    let req = pb::ListModelsRequest {
        vehicle: q.vehicle.unwrap_or_default(),
        name: q.name.unwrap_or_default(),
        page: page(q.limit, q.cursor),
        include_series: q.include_series.unwrap_or(false),
    };
    Ok(Json(ctx.app.list_models(&p, req).await?))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct VehicleNameQuery {
    /// Vehicle name.
    vehicle: Option<String>,
    /// Model name (e.g. `roll`).
    name: Option<String>,
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct LatestQuery {
    /// Vehicle name.
    vehicle: Option<String>,
    /// Model name (e.g. `roll`).
    name: Option<String>,
    /// Keep the report's plot-ready `series` (left out by default).
    include_series: Option<bool>,
}

/// The highest version of (vehicle, name).
#[utoipa::path(get, path = "/api/v1/models/latest", tag = "models", params(LatestQuery),
    responses((status = 200, body = pb::Model),
              (status = "default", description = "error", body = ErrorBody)))]
async fn get_latest_model(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<LatestQuery>,
) -> HttpResult<Json<pb::Model>> {
    let req = pb::GetLatestModelRequest {
        vehicle: q.vehicle.unwrap_or_default(),
        name: q.name.unwrap_or_default(),
        include_series: q.include_series.unwrap_or(false),
    };
    Ok(Json(ctx.app.get_latest_model(&p, req).await?))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct HistoryQuery {
    /// Vehicle name.
    vehicle: Option<String>,
    /// Model name (e.g. `roll`).
    name: Option<String>,
    /// Parameter name (e.g. `a1`).
    parameter: Option<String>,
}

/// One parameter across the versions of (vehicle, name).
#[utoipa::path(get, path = "/api/v1/models/history", tag = "models", params(HistoryQuery),
    responses((status = 200, body = pb::ModelHistoryResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn model_history(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<HistoryQuery>,
) -> HttpResult<Json<pb::ModelHistoryResponse>> {
    let req = pb::ModelHistoryRequest {
        vehicle: q.vehicle.unwrap_or_default(),
        name: q.name.unwrap_or_default(),
        parameter: q.parameter.unwrap_or_default(),
    };
    Ok(Json(ctx.app.model_history(&p, req).await?))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct CompareQuery {
    /// First model id.
    model_a: Option<String>,
    /// Second model id.
    model_b: Option<String>,
}

/// Parameter deltas of two models in units of their combined uncertainty.
#[utoipa::path(get, path = "/api/v1/models/compare", tag = "models", params(CompareQuery),
    responses((status = 200, body = pb::CompareModelsResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn compare_models(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<CompareQuery>,
) -> HttpResult<Json<pb::CompareModelsResponse>> {
    let req = pb::CompareModelsRequest {
        model_a: q.model_a.unwrap_or_default(),
        model_b: q.model_b.unwrap_or_default(),
    };
    Ok(Json(ctx.app.compare_models(&p, req).await?))
}

/// New model versions of the caller's fleet (optionally one vehicle or name), as server-sent
/// events `model` (a Model) and `error` (an error body, last).
#[utoipa::path(get, path = "/api/v1/models/watch", tag = "models", params(VehicleNameQuery),
    responses((status = 200, content_type = "text/event-stream", body = pb::Model),
              (status = "default", description = "error", body = ErrorBody)))]
async fn watch_models(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<VehicleNameQuery>,
) -> HttpResult<impl IntoResponse> {
    let req = pb::WatchModelsRequest {
        vehicle: q.vehicle.unwrap_or_default(),
        name: q.name.unwrap_or_default(),
    };
    let models = ctx.app.watch_models(&p, req).await?;
    Ok(sse(&ctx.stopping, models, "model"))
}

/// One model.
#[utoipa::path(get, path = "/api/v1/models/{model_id}", tag = "models",
    params(("model_id" = String, Path, description = "model id")),
    responses((status = 200, body = pb::Model),
              (status = "default", description = "error", body = ErrorBody)))]
async fn get_model(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(model_id): ApiPath,
) -> HttpResult<Json<pb::Model>> {
    Ok(Json(
        ctx.app
            .get_model(&p, pb::GetModelRequest { model_id })
            .await?,
    ))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct ExportQuery {
    /// json (default), matlab, python or csv.
    format: Option<String>,
    /// Optional conversion: continuous or discrete.
    to: Option<String>,
    /// Sample time of a conversion to discrete time, seconds.
    sample_time: Option<f64>,
}

/// A model in an exchange format: the file itself, with its content type and a
/// `Content-Disposition` naming it.
#[utoipa::path(get, path = "/api/v1/models/{model_id}/export", tag = "models",
    params(("model_id" = String, Path, description = "model id"), ExportQuery),
    responses((status = 200, description = "the exported file", content_type = "application/octet-stream", body = Vec<u8>),
              (status = "default", description = "error", body = ErrorBody)))]
async fn export_model(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(model_id): ApiPath,
    ApiQuery(q): ApiQuery<ExportQuery>,
) -> HttpResult<Response> {
    let req = pb::ExportModelRequest {
        model_id,
        format: q.format.unwrap_or_default(),
        to: q.to.unwrap_or_default(),
        sample_time: q.sample_time,
    };
    let r = ctx.app.export_model(&p, req).await?;
    let mut headers = HeaderMap::new();
    let content_type = HeaderValue::from_str(&r.content_type)
        .unwrap_or(HeaderValue::from_static("application/octet-stream"));
    headers.insert(CONTENT_TYPE, content_type);
    let file_name: String = r
        .file_name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
        .collect();
    if !file_name.is_empty()
        && let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{file_name}\""))
    {
        headers.insert(CONTENT_DISPOSITION, v);
    }
    Ok((headers, r.content).into_response())
}

// ---------------------------------------------------------------------------------------------
// Fleet

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct PageQuery {
    /// Page size.
    limit: Option<u32>,
    /// `next_cursor` of the previous page.
    cursor: Option<String>,
}

/// Vehicles of the caller's fleet.
#[utoipa::path(get, path = "/api/v1/vehicles", tag = "fleet", params(PageQuery),
    responses((status = 200, body = pb::ListVehiclesResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn list_vehicles(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<PageQuery>,
) -> HttpResult<Json<pb::ListVehiclesResponse>> {
    let req = pb::ListVehiclesRequest {
        page: page(q.limit, q.cursor),
    };
    Ok(Json(ctx.app.list_vehicles(&p, req).await?))
}

/// Creates a vehicle with its configuration.
#[utoipa::path(post, path = "/api/v1/vehicles", tag = "fleet",
    request_body = pb::CreateVehicleRequest,
    responses((status = 201, description = "created", body = pb::Vehicle),
              (status = "default", description = "error", body = ErrorBody)))]
async fn create_vehicle(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiJson(req): ApiJson<pb::CreateVehicleRequest>,
) -> HttpResult<(StatusCode, Json<pb::Vehicle>)> {
    Ok((
        StatusCode::CREATED,
        Json(ctx.app.create_vehicle(&p, req).await?),
    ))
}

/// One vehicle.
#[utoipa::path(get, path = "/api/v1/vehicles/{name}", tag = "fleet",
    params(("name" = String, Path, description = "vehicle name")),
    responses((status = 200, body = pb::Vehicle),
              (status = "default", description = "error", body = ErrorBody)))]
async fn get_vehicle(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(name): ApiPath,
) -> HttpResult<Json<pb::Vehicle>> {
    Ok(Json(
        ctx.app
            .get_vehicle(&p, pb::GetVehicleRequest { name })
            .await?,
    ))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct SummaryQuery {
    /// Model name (e.g. `roll`).
    name: Option<String>,
}

/// Per model name: each vehicle's latest parameters, fleet mean and spread, outliers.
#[utoipa::path(get, path = "/api/v1/fleet/summary", tag = "fleet", params(SummaryQuery),
    responses((status = 200, body = pb::FleetSummaryResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn fleet_summary(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<SummaryQuery>,
) -> HttpResult<Json<pb::FleetSummaryResponse>> {
    let req = pb::FleetSummaryRequest {
        name: q.name.unwrap_or_default(),
    };
    Ok(Json(ctx.app.fleet_summary(&p, req).await?))
}

/// Versions that moved a parameter beyond its uncertainty band.
#[utoipa::path(get, path = "/api/v1/fleet/drift", tag = "fleet", params(VehicleNameQuery),
    responses((status = 200, body = pb::ListDriftResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn list_drift(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiQuery(q): ApiQuery<VehicleNameQuery>,
) -> HttpResult<Json<pb::ListDriftResponse>> {
    let req = pb::ListDriftRequest {
        vehicle: q.vehicle.unwrap_or_default(),
        name: q.name.unwrap_or_default(),
    };
    Ok(Json(ctx.app.list_drift(&p, req).await?))
}

// ---------------------------------------------------------------------------------------------
// Tokens

/// Tokens of the caller's fleet, without secrets (admin).
#[utoipa::path(get, path = "/api/v1/tokens", tag = "tokens",
    responses((status = 200, body = pb::ListTokensResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn list_tokens(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
) -> HttpResult<Json<pb::ListTokensResponse>> {
    Ok(Json(
        ctx.app.list_tokens(&p, pb::ListTokensRequest {}).await?,
    ))
}

/// A new token of the caller's fleet (admin); the secret is in the response, once.
#[utoipa::path(post, path = "/api/v1/tokens", tag = "tokens",
    request_body = pb::CreateTokenRequest,
    responses((status = 201, description = "created", body = pb::CreateTokenResponse),
              (status = "default", description = "error", body = ErrorBody)))]
async fn create_token(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiJson(req): ApiJson<pb::CreateTokenRequest>,
) -> HttpResult<(StatusCode, Json<pb::CreateTokenResponse>)> {
    Ok((
        StatusCode::CREATED,
        Json(ctx.app.create_token(&p, req).await?),
    ))
}

/// Revokes a token of the caller's fleet (admin).
#[utoipa::path(post, path = "/api/v1/tokens/{token_id}/revoke", tag = "tokens",
    params(("token_id" = String, Path, description = "token id")),
    responses((status = 200, body = pb::TokenInfo),
              (status = "default", description = "error", body = ErrorBody)))]
async fn revoke_token(
    State(ctx): State<Ctx>,
    Auth(p): Auth,
    ApiPath(token_id): ApiPath,
) -> HttpResult<Json<pb::TokenInfo>> {
    Ok(Json(
        ctx.app
            .revoke_token(&p, pb::RevokeTokenRequest { token_id })
            .await?,
    ))
}

// ---------------------------------------------------------------------------------------------
// Operations (no token)

/// This API's OpenAPI 3 document.
#[utoipa::path(get, path = "/api/v1/openapi.json", tag = "operations", security(()),
    responses((status = 200, description = "the OpenAPI document", content_type = "application/json", body = Object)))]
async fn openapi_json(State(ctx): State<Ctx>) -> Response {
    let doc = ctx.openapi.get().cloned().unwrap_or_default();
    ([(CONTENT_TYPE, "application/json")], doc).into_response()
}

/// `ok` once the database answers; 503 while it does not or while the server shuts down.
#[utoipa::path(get, path = "/healthz", tag = "operations", security(()),
    responses((status = 200, description = "serving", content_type = "text/plain", body = String),
              (status = 503, description = "not serving", content_type = "text/plain", body = String)))]
async fn healthz(State(ctx): State<Ctx>) -> (StatusCode, String) {
    if ctx.stopping.is_stopping() {
        return (StatusCode::SERVICE_UNAVAILABLE, "shutting down\n".into());
    }
    let ping = sqlx::query_scalar::<_, i64>("SELECT 1").fetch_one(ctx.app.db());
    match tokio::time::timeout(Duration::from_secs(2), ping).await {
        Ok(Ok(_)) => (StatusCode::OK, "ok\n".into()),
        Ok(Err(e)) => (
            StatusCode::SERVICE_UNAVAILABLE,
            format!("database error: {e}\n"),
        ),
        Err(_) => (
            StatusCode::SERVICE_UNAVAILABLE,
            "the database did not answer within 2 s\n".into(),
        ),
    }
}

/// Prometheus metrics (OpenMetrics text).
#[utoipa::path(get, path = "/metrics", tag = "operations", security(()),
    responses((status = 200, description = "metrics", content_type = "application/openmetrics-text", body = String)))]
async fn metrics(State(ctx): State<Ctx>) -> Response {
    match ctx.app.job_counts().await {
        Ok(counts) => ctx.app.metrics().set_job_counts(&counts),
        Err(e) => tracing::warn!(error = %e, "cannot count jobs for /metrics"),
    }
    (
        [(
            CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        ctx.app.metrics().encode(),
    )
        .into_response()
}

// ---------------------------------------------------------------------------------------------
// Router and document

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
        openapi.security = Some(vec![SecurityRequirement::new(
            "bearer",
            Vec::<String>::new(),
        )]);
    }
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "sysid",
        description = "System identification for drone fleets: logs, jobs, versioned models and \
                       fleet statistics. The same calls as the gRPC API (package sysid.v1). Every \
                       route except the operations ones needs `Authorization: Bearer <token>`."
    ),
    modifiers(&BearerAuth),
    tags(
        (name = "logs", description = "Flight logs"),
        (name = "jobs", description = "Identification jobs"),
        (name = "models", description = "Identified models"),
        (name = "fleet", description = "Vehicles and fleet statistics"),
        (name = "estimators", description = "Estimator plugins"),
        (name = "tokens", description = "API tokens (admin)"),
        (name = "operations", description = "Health, metrics and this document (no token)"),
    )
)]
struct ApiDoc;

/// Every route with its documentation. Each `routes!` groups handlers of ONE path (utoipa-axum
/// registers every handler of a group on every path of the group).
fn api_router() -> OpenApiRouter<Ctx> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(list_estimators))
        .routes(routes!(list_logs, upload_log))
        .routes(routes!(get_log, delete_log))
        .routes(routes!(list_channels))
        .routes(routes!(get_channel_data))
        .routes(routes!(list_jobs, submit_job))
        .routes(routes!(get_job))
        .routes(routes!(cancel_job))
        .routes(routes!(watch_job))
        .routes(routes!(list_models))
        .routes(routes!(get_latest_model))
        .routes(routes!(model_history))
        .routes(routes!(compare_models))
        .routes(routes!(watch_models))
        .routes(routes!(get_model))
        .routes(routes!(export_model))
        .routes(routes!(list_vehicles, create_vehicle))
        .routes(routes!(get_vehicle))
        .routes(routes!(fleet_summary))
        .routes(routes!(list_drift))
        .routes(routes!(list_tokens, create_token))
        .routes(routes!(revoke_token))
        .routes(routes!(openapi_json))
        .routes(routes!(healthz))
        .routes(routes!(metrics))
}

/// The OpenAPI document of the HTTP API.
pub fn openapi() -> utoipa::openapi::OpenApi {
    api_router().split_for_parts().1
}

/// The HTTP API, `/healthz` and `/metrics`, with server-sent event streams that never end
/// on their own (see [`router_with`]). Room is left for the web page at `/`.
pub fn router(app: App) -> axum::Router {
    router_with(app, Stopping::never())
}

/// [`router`] whose event streams end and whose `/healthz` answers 503 once `stopping` fires.
pub fn router_with(app: App, stopping: Stopping) -> axum::Router {
    let (router, doc) = api_router().split_for_parts();
    let openapi = Arc::new(OnceLock::new());
    let json = doc.to_json().unwrap_or_else(|e| {
        tracing::error!(error = %e, "cannot encode the OpenAPI document");
        String::new()
    });
    let _ = openapi.set(json);
    router.with_state(Ctx {
        app,
        stopping,
        openapi,
    })
}

/// The answer to a path no route serves: the JSON error body with 404.
pub fn not_found(path: &str) -> Response {
    HttpError(ApiError::new(
        Code::NotFound,
        format!(
            "no route `{}`; GET /api/v1/openapi.json lists the routes",
            path.chars().take(200).collect::<String>()
        ),
    ))
    .into_response()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn bearer_tokens_are_read_and_malformed_headers_refused() {
        assert_eq!(bearer_token(None).unwrap(), None);
        assert_eq!(
            bearer_token(Some(b"Bearer sysid_abc")).unwrap(),
            Some("sysid_abc")
        );
        assert_eq!(
            bearer_token(Some(b"bearer  sysid_abc ")).unwrap(),
            Some("sysid_abc")
        );
        for bad in [
            &b"Basic dXNlcg=="[..],
            b"sysid_abc",
            b"Bearer ",
            b"\xff\xfe",
        ] {
            let e = bearer_token(Some(bad)).unwrap_err();
            assert_eq!(e.code, Code::Unauthenticated, "{bad:?}");
            assert!(e.message.contains("Bearer <token>"), "{e}");
        }
    }

    #[test]
    fn the_document_lists_every_route_and_the_message_schemas() {
        let doc = openapi();
        let paths: Vec<&str> = doc.paths.paths.keys().map(String::as_str).collect();
        for path in [
            "/api/v1/logs",
            "/api/v1/logs/{log_id}",
            "/api/v1/logs/{log_id}/channels/data",
            "/api/v1/jobs/{job_id}/watch",
            "/api/v1/models/latest",
            "/api/v1/models/{model_id}/export",
            "/api/v1/fleet/summary",
            "/api/v1/tokens/{token_id}/revoke",
            "/healthz",
        ] {
            assert!(paths.contains(&path), "{path} missing from {paths:?}");
        }
        assert_eq!(paths.len(), 25, "{paths:?}");
        let schemas = &doc.components.as_ref().unwrap().schemas;
        for name in [
            "Job",
            "JobState",
            "SubmitJobRequest",
            "Window",
            "Model",
            "ErrorBody",
        ] {
            assert!(schemas.contains_key(name), "{name} missing");
        }
        let job = serde_json::to_value(&schemas["Job"]).unwrap();
        let state = &job["properties"]["state"];
        assert_eq!(
            state["oneOf"][0]["$ref"], "#/components/schemas/JobState",
            "{job}"
        );
        assert_eq!(state["default"], "unspecified", "{job}");
        let states = serde_json::to_value(&schemas["JobState"]).unwrap();
        assert_eq!(
            states["enum"],
            serde_json::json!([
                "unspecified",
                "queued",
                "running",
                "succeeded",
                "failed",
                "cancelled"
            ]),
            "{states}"
        );
    }
}
