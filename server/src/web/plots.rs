//! The plot routes: `GET /api/v1/models/{model_id}/plots/{kind}.svg` with a bearer token (JSON
//! errors, as the rest of `/api/v1`) and `GET /models/{model_id}/plots/{kind}.svg` with the
//! page's cookie (plain-text errors). Both draw with `sysid-plot` from the model's stored report.
//!
//! Query parameters: `parameter` (for `history`: the parameter to follow across versions,
//! default the model's first), `width` and `height` in pixels (default 800x600, clamped by the
//! plot crate to 200..8000).

use axum::extract::{Path, Query, State};
use axum::http::header::{AUTHORIZATION, CACHE_CONTROL, CONTENT_TYPE};
use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use sysid_core::FitReport;
use sysid_plot::{HistoryPoint, PlotError, PlotKind, PlotOptions};

use super::session::Session;
use crate::app::{App, pb};
use crate::auth::Principal;
use crate::error::{ApiError, ApiResult, Code};
use crate::http::{HttpError, bearer_token};

/// Query of the plot routes.
#[derive(Debug, Default, Deserialize)]
pub(crate) struct PlotQuery {
    parameter: Option<String>,
    width: Option<u32>,
    height: Option<u32>,
}

/// The model's stored report.
pub(crate) fn report_of(m: &pb::Model) -> ApiResult<FitReport> {
    serde_json::from_str(&m.report_json).map_err(|e| {
        ApiError::internal(format!(
            "the stored report of model `{}` does not read as a fit report: {e}",
            m.model_id
        ))
    })
}

/// A plot error as an API error: an unknown kind is the caller's mistake (400), a series the
/// model does not have is `NotFound` (404) with the plot crate's reason.
pub(crate) fn plot_error(e: PlotError) -> ApiError {
    match e {
        PlotError::UnknownKind(_) => ApiError::invalid("kind", e.to_string()),
        PlotError::NoSeries { .. } => ApiError::new(Code::NotFound, e.to_string()),
        PlotError::BadSeries { .. } => ApiError::new(Code::FailedPrecondition, e.to_string()),
        PlotError::Draw(_) => ApiError::internal(e.to_string()),
    }
}

/// Draws on the blocking pool: plotting a few thousand points is quick, but not async work.
pub(crate) async fn off_runtime<T, F>(f: F) -> ApiResult<T>
where
    F: FnOnce() -> Result<T, PlotError> + Send + 'static,
    T: Send + 'static,
{
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::internal(format!("drawing a plot stopped: {e}")))?
        .map_err(plot_error)
}

/// One parameter of the model's (vehicle, name) across its versions, oldest first.
pub(crate) async fn history(
    app: &App,
    p: &Principal,
    m: &pb::Model,
    parameter: &str,
) -> ApiResult<Vec<pb::HistoryPoint>> {
    Ok(app
        .model_history(
            p,
            pb::ModelHistoryRequest {
                vehicle: m.vehicle.clone(),
                name: m.name.clone(),
                parameter: parameter.to_string(),
            },
        )
        .await?
        .points)
}

/// History points as the plot crate wants them.
pub(crate) fn plot_points(points: &[pb::HistoryPoint]) -> Vec<HistoryPoint> {
    points
        .iter()
        .map(|pt| HistoryPoint {
            version: pt.version,
            value: pt.value,
            std: pt.std,
        })
        .collect()
}

/// The SVG of plot `file` (`bode`, `bode.svg`, ...) of model `model_id`.
async fn plot_svg(
    app: &App,
    p: &Principal,
    model_id: &str,
    file: &str,
    q: PlotQuery,
) -> ApiResult<String> {
    let kind = PlotKind::parse(file).map_err(plot_error)?;
    let m = app
        .get_model(
            p,
            pb::GetModelRequest {
                model_id: model_id.to_string(),
            },
        )
        .await?;
    let options = PlotOptions {
        width: q.width.unwrap_or(800),
        height: q.height.unwrap_or(600),
        output_unit: None,
    };
    if kind == PlotKind::History {
        let parameter = match q.parameter.filter(|s| !s.trim().is_empty()) {
            Some(s) => s,
            None => m
                .parameters
                .first()
                .map(|x| x.name.clone())
                .ok_or_else(|| {
                    ApiError::invalid(
                        "parameter",
                        "this model has no parameters, so it has no parameter history",
                    )
                })?,
        };
        let points = plot_points(&history(app, p, &m, &parameter).await?);
        return off_runtime(move || {
            sysid_plot::history_plot_with(&points, &parameter, "", &options)
        })
        .await;
    }
    let report = report_of(&m)?;
    off_runtime(move || sysid_plot::plot_with(&report, kind, &options)).await
}

/// An SVG response.
fn svg_response(svg: String) -> Response {
    (
        StatusCode::OK,
        [
            (
                CONTENT_TYPE,
                HeaderValue::from_static("image/svg+xml; charset=utf-8"),
            ),
            (CACHE_CONTROL, HeaderValue::from_static("private, no-cache")),
            (
                HeaderName::from_static("content-security-policy"),
                HeaderValue::from_static("default-src 'none'; style-src 'unsafe-inline'"),
            ),
            (
                HeaderName::from_static("x-content-type-options"),
                HeaderValue::from_static("nosniff"),
            ),
        ],
        svg,
    )
        .into_response()
}

/// `GET /api/v1/models/{model_id}/plots/{kind}.svg` (bearer token).
pub(crate) async fn api_plot(
    State(app): State<App>,
    Path((model_id, file)): Path<(String, String)>,
    Query(q): Query<PlotQuery>,
    headers: HeaderMap,
) -> Response {
    let result = async {
        let token = bearer_token(headers.get(AUTHORIZATION).map(|v| v.as_bytes()))?;
        let p = app.authenticate(token).await?;
        plot_svg(&app, &p, &model_id, &file, q).await
    }
    .await;
    match result {
        Ok(svg) => svg_response(svg),
        Err(e) => HttpError(e).into_response(),
    }
}

/// `GET /models/{model_id}/plots/{kind}.svg` (session cookie).
pub(crate) async fn page_plot(
    s: Session,
    State(app): State<App>,
    Path((model_id, file)): Path<(String, String)>,
    Query(q): Query<PlotQuery>,
) -> Response {
    match plot_svg(&app, &s.p, &model_id, &file, q).await {
        Ok(svg) => svg_response(svg),
        Err(e) => (
            super::html::status_of(e.code),
            [(CONTENT_TYPE, "text/plain; charset=utf-8")],
            format!("{e}\n"),
        )
            .into_response(),
    }
}
