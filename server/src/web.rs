//! The fleet web page: server-rendered HTML with the SVG plots inline, for people who look at
//! a fleet rather than script it. No build step, no JavaScript, and nothing fetched from
//! another origin (no CDN, fonts or scripts; the style sheet is inline and a content security
//! policy forbids the rest). It is not a second API: every page reads through the same [`App`]
//! calls as gRPC and `/api/v1`, with the principal of the token the browser logged in with.
//!
//! | Method | Path | What |
//! |---|---|---|
//! | GET, POST | `/login` | the token form; a good token sets the session cookie (`HttpOnly`, `SameSite=Strict`), a bad one shows the form again with the reason (401) |
//! | GET, POST | `/logout` | forgets the cookie |
//! | GET | `/` | the fleet: vehicles, per model name each vehicle's latest version with its key parameters and drift flag, the latest drift flags |
//! | GET | `/vehicles/{name}` | a vehicle's configuration, logs and models |
//! | GET, POST | `/identify` | the identify form (write tokens): a job on a stored log, as `sysid identify`; a refused form returns with the reason; `?log=ID` fills the log |
//! | GET | `/jobs` | the fleet's jobs, newest first: state, progress, attempts, the error of a failed one |
//! | GET | `/logs/{log_id}` | a log's file, span, warnings and flight-mode segments, its channels; `?channel=NAME` plots one over time |
//! | GET | `/models/{model_id}` | parameters with standard errors, metrics, diagnostics, every plot the model has and each parameter's history, the job and log it came from, downloads |
//! | GET | `/models/{model_id}/export/{format}` | `json`, `matlab`, `python` or `csv` export as a download (ExportModel) |
//! | GET | `/models/{model_id}/plots/{kind}.svg` | one plot (`fit`, `bode`, `trajectories`, `residuals`, `history?parameter=..`) with the session cookie |
//! | GET | `/api/v1/models/{model_id}/plots/{kind}.svg` | the same for API clients, with `Authorization: Bearer <token>` and JSON errors |
//! | GET, POST | `/upload` | the upload form; the multipart `vehicle`, `format` and `file` fields |
//!
//! The API plot route lives here rather than in [`crate::http`] because it draws with the same
//! code as the page. Plot errors: an unknown kind is 400 naming it; a kind the model has no
//! series for is 404 with the reason (e.g. only `cia` models have trajectories).
//!
//! Pages other than `/login` redirect to `/login` (303) without a valid session cookie, and come
//! back to the page asked for after logging in. Failed calls render an error page with the
//! error table's status and the message, which says what to do; another fleet's ids are 404s.
//! Every user-controlled string (vehicle, file, channel and parameter names, error text) is
//! HTML-escaped.

mod html;
mod identify;
mod lists;
mod model_page;
mod model_text;
mod pages;
mod plots;
mod session;
mod upload;

#[cfg(test)]
mod tests;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::routing::get;

use crate::app::App;

/// The web page's routes (see the module docs), with `app` as their state. Merge it with the
/// API router; it has no fallback of its own.
pub fn router(app: App) -> Router {
    // The body limit is the upload limit plus room for the form's framing; the file part itself
    // is also counted while it is spooled, with a message naming the limit.
    let upload_limit = app
        .config()
        .max_upload_bytes
        .saturating_add(upload::FORM_OVERHEAD);
    let upload_limit = usize::try_from(upload_limit).unwrap_or(usize::MAX);
    Router::new()
        .route("/", get(pages::fleet))
        .route("/login", get(session::login_form).post(session::login))
        .route("/logout", get(session::logout).post(session::logout))
        .route("/vehicles/{name}", get(pages::vehicle))
        .route("/jobs", get(lists::jobs))
        .route(
            "/identify",
            get(identify::identify_form).post(identify::identify),
        )
        .route("/logs/{log_id}", get(lists::log))
        .route("/models/{model_id}", get(model_page::model))
        .route(
            "/models/{model_id}/export/{format}",
            get(model_page::export),
        )
        .route("/models/{model_id}/plots/{kind}", get(plots::page_plot))
        .route(
            "/api/v1/models/{model_id}/plots/{kind}",
            get(plots::api_plot),
        )
        .route(
            "/upload",
            get(upload::upload_form)
                .post(upload::upload)
                .layer(DefaultBodyLimit::max(upload_limit)),
        )
        .with_state(app)
}
