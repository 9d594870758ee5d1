//! The jobs page (queued, running, failed with their errors) and the log page (channels with a
//! quick plot of one over time, warnings and flight-mode segments in plain view).

use std::fmt::Write as _;

use axum::extract::{Path, Query, State};
use axum::response::Response;
use serde::Deserialize;
use sysid_plot::PlotOptions;

use super::html::{error_html, esc, num, ok, seg, size, when};
use super::plots::off_runtime;
use super::session::Session;
use crate::app::{App, pb};
use crate::error::ApiResult;

/// Rows a list shows.
const MAX_ROWS: u32 = 200;

fn page() -> Option<pb::Page> {
    Some(pb::Page {
        limit: MAX_ROWS,
        cursor: String::new(),
    })
}

/// A job state's lowercase name (`queued`, `running`, `failed`, ...).
fn state_name(state: i32) -> String {
    pb::JobState::try_from(state)
        .map(|st| {
            st.as_str_name()
                .trim_start_matches("JOB_STATE_")
                .to_ascii_lowercase()
        })
        .unwrap_or_else(|_| state.to_string())
}

/// `GET /jobs`: the fleet's jobs, newest first, failed ones with their errors.
pub(crate) async fn jobs(s: Session, State(app): State<App>) -> Response {
    match jobs_body(&s, &app).await {
        Ok(body) => ok("Jobs", s.fleet(), &body),
        Err(e) => s.error(&e),
    }
}

async fn jobs_body(s: &Session, app: &App) -> ApiResult<String> {
    let list = app
        .list_jobs(
            &s.p,
            pb::ListJobsRequest {
                state: 0,
                vehicle: String::new(),
                page: page(),
            },
        )
        .await?;
    let mut b = String::from("<h1>Jobs</h1>");
    if list.jobs.is_empty() {
        b.push_str("<p class=\"notice\" id=\"no-jobs\">No jobs yet.</p>");
        return Ok(b);
    }
    let count = |name: &str| {
        list.jobs
            .iter()
            .filter(|j| state_name(j.state) == name)
            .count()
    };
    let _ = write!(
        b,
        "<p id=\"job-counts\">{} queued, {} running, {} failed, {} succeeded, {} cancelled.</p>",
        count("queued"),
        count("running"),
        count("failed"),
        count("succeeded"),
        count("cancelled")
    );
    b.push_str(
        "<table id=\"jobs\"><tr><th>Job</th><th>State</th><th>Estimator</th><th>Model</th>\
         <th>Log</th><th>Attempts</th><th>Progress</th><th>Updated</th><th>Error</th></tr>",
    );
    for j in &list.jobs {
        let state = state_name(j.state);
        let model = if j.model_id.is_empty() {
            format!("{}/{}", esc(&j.vehicle), esc(&j.name))
        } else {
            format!(
                "<a href=\"/models/{}\">{}/{}</a>",
                esc(&seg(&j.model_id)),
                esc(&j.vehicle),
                esc(&j.name)
            )
        };
        let progress = if state == "running" {
            format!("{:.0} % {}", 100.0 * j.progress, esc(&j.stage))
        } else {
            String::new()
        };
        let _ = write!(
            b,
            "<tr class=\"job {state}\"><td><code>{}</code></td><td>{state}</td><td>{}</td>\
             <td>{model}</td><td><a href=\"/logs/{}\">{}</a></td><td class=\"n\">{}</td>\
             <td>{progress}</td><td>{}</td><td class=\"job-error\">{}</td></tr>",
            esc(&j.job_id),
            esc(&j.estimator),
            esc(&seg(&j.log_id)),
            esc(&j.log_id),
            j.attempts,
            esc(&when(&j.updated_at)),
            super::html::message(&j.error)
        );
    }
    b.push_str("</table>");
    Ok(b)
}

/// `?channel=NAME` of the log page.
#[derive(Debug, Deserialize)]
pub(crate) struct LogQuery {
    channel: Option<String>,
}

/// `GET /logs/{log_id}[?channel=NAME]`: the log's file, span, warnings, mode segments and
/// channels; with `channel`, that channel plotted over time.
pub(crate) async fn log(
    s: Session,
    State(app): State<App>,
    Path(log_id): Path<String>,
    Query(q): Query<LogQuery>,
) -> Response {
    match log_body(&s, &app, log_id, q.channel).await {
        Ok((title, body)) => ok(&title, s.fleet(), &body),
        Err(e) => s.error(&e),
    }
}

async fn log_body(
    s: &Session,
    app: &App,
    log_id: String,
    channel: Option<String>,
) -> ApiResult<(String, String)> {
    let l = app
        .get_log(
            &s.p,
            pb::GetLogRequest {
                log_id: log_id.clone(),
            },
        )
        .await?;
    let channels = app
        .list_channels(
            &s.p,
            pb::ListChannelsRequest {
                log_id: log_id.clone(),
            },
        )
        .await?;
    let mut b = String::new();
    let _ = write!(
        b,
        "<h1>Log <span id=\"log-file\">{}</span></h1><table id=\"log\">\
         <tr><th>Vehicle</th><td><a href=\"/vehicles/{}\">{}</a></td></tr>\
         <tr><th>Format</th><td>{}</td></tr><tr><th>Size</th><td>{}</td></tr>\
         <tr><th>Span</th><td>{} – {} s</td></tr><tr><th>Uploaded</th><td>{}</td></tr>\
         <tr><th>Log id</th><td><code>{}</code></td></tr>\
         <tr><th>SHA-256</th><td><code>{}</code></td></tr></table>",
        esc(&l.file_name),
        esc(&seg(&l.vehicle)),
        esc(&l.vehicle),
        esc(&l.format),
        esc(&size(l.bytes)),
        num(l.start),
        num(l.end),
        esc(&when(&l.uploaded_at)),
        esc(&l.log_id),
        esc(&l.sha256)
    );
    if s.p.require(crate::auth::Role::Write).is_ok() {
        let _ = write!(
            b,
            "<p><a id=\"identify-link\" href=\"/identify?log={}\">Identify a model from this \
             log</a></p>",
            esc(&seg(&l.log_id))
        );
    }
    let _ = write!(b, "<h2>Warnings ({})</h2>", l.warnings.len());
    if l.warnings.is_empty() {
        b.push_str("<p class=\"muted\">The decoder raised none.</p>");
    } else {
        b.push_str("<ul id=\"warnings\">");
        for w in &l.warnings {
            let _ = write!(b, "<li>{}</li>", super::html::message(w));
        }
        b.push_str("</ul>");
    }
    let md: serde_json::Value = serde_json::from_str(&l.metadata_json).unwrap_or_default();
    let modes = md["modes"].as_array().cloned().unwrap_or_default();
    let _ = write!(b, "<h2>Flight modes ({})</h2>", modes.len());
    if modes.is_empty() {
        b.push_str("<p class=\"muted\">The log records no flight modes.</p>");
    } else {
        b.push_str("<table id=\"modes\"><tr><th>Mode</th><th>From (s)</th><th>To (s)</th></tr>");
        for m in &modes {
            let _ = write!(
                b,
                "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td></tr>",
                esc(m["mode"].as_str().unwrap_or("?")),
                num(m["start"].as_f64().unwrap_or(f64::NAN)),
                num(m["end"].as_f64().unwrap_or(f64::NAN))
            );
        }
        b.push_str("</table>");
    }
    if let Some(name) = channel.filter(|c| !c.is_empty()) {
        let data = app
            .get_channel_data(
                &s.p,
                pb::GetChannelDataRequest {
                    log_id: log_id.clone(),
                    channel: name.clone(),
                    window: None,
                    max_points: 2000,
                },
            )
            .await;
        let _ = write!(b, "<h2>Channel {}</h2>", esc(&name));
        match data {
            Ok(d) => {
                let decimated = d.decimated;
                let drawn = off_runtime(move || {
                    let opts = PlotOptions {
                        width: 900,
                        height: 420,
                        output_unit: None,
                    };
                    sysid_plot::channel_plot(&d.time, &d.values, &d.channel, &d.unit, &opts)
                })
                .await;
                match drawn {
                    Ok(svg) => {
                        let _ = write!(b, "<figure id=\"plot-channel\">{svg}");
                        if decimated {
                            b.push_str(
                                "<figcaption>Decimated to 2000 points for display.</figcaption>",
                            );
                        }
                        b.push_str("</figure>");
                    }
                    Err(e) => {
                        let _ = write!(b, "<p class=\"error\">{}</p>", error_html(&e));
                    }
                }
            }
            Err(e) => {
                let _ = write!(b, "<p class=\"error\" id=\"error\">{}</p>", error_html(&e));
            }
        }
    }
    let _ = write!(b, "<h2>Channels ({})</h2>", channels.channels.len());
    b.push_str(
        "<table id=\"channels\"><tr><th>Channel</th><th>Samples</th><th>Rate (Hz)</th>\
         <th>Unit</th><th>Span (s)</th></tr>",
    );
    for c in &channels.channels {
        let _ = write!(
            b,
            "<tr><td><a href=\"/logs/{}?channel={}\">{}</a></td><td class=\"n\">{}</td>\
             <td class=\"n\">{}</td><td>{}</td><td class=\"n\">{} – {}</td></tr>",
            esc(&seg(&l.log_id)),
            esc(&seg(&c.name)),
            esc(&c.name),
            c.samples,
            c.rate_hz.map_or_else(|| "–".into(), num),
            esc(&c.unit),
            num(c.start),
            num(c.end)
        );
    }
    b.push_str("</table>");
    Ok((format!("Log {}", l.file_name), b))
}
