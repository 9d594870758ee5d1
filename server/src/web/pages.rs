//! The pages: the fleet view (`/`) and a vehicle (`/vehicles/{name}`), and the helpers the
//! other pages share (links, verdict badges); the model page is [`super::model_page`].
//!
//! Every page reads through the [`App`] calls with the session's principal, so it sees exactly
//! what the token may see through the API; another fleet's ids are "not found" here too.

use std::fmt::Write as _;

use axum::extract::{Path, State};
use axum::response::Response;

use super::html::{esc, num, ok, pm, seg, size, when};
use super::session::Session;
use crate::app::{App, pb};
use crate::error::ApiResult;

/// Most vehicles, logs or models one page lists (one API page of the largest size).
pub(super) const MAX_ROWS: u32 = 1000;
/// Most model names the fleet view summarises.
pub(super) const MAX_NAMES: i64 = 200;
/// Most parameters shown per model name in the fleet view.
pub(super) const KEY_PARAMETERS: usize = 6;
/// Most drift flags the fleet view lists.
pub(super) const MAX_DRIFTS: usize = 50;
/// Most parameters whose history the model view plots.
pub(super) const MAX_HISTORIES: usize = 12;
/// The export formats offered for download.
pub(super) const EXPORT_FORMATS: [(&str, &str); 4] = [
    ("json", "JSON fit report"),
    ("matlab", "MATLAB script"),
    ("python", "python-control script"),
    ("csv", "CSV frequency response"),
];

/// A page request.
pub(super) fn page(limit: u32) -> Option<pb::Page> {
    Some(pb::Page {
        limit,
        cursor: String::new(),
    })
}

/// A link to a model page.
pub(super) fn model_link(model_id: &str, text: &str) -> String {
    format!(
        "<a href=\"/models/{}\">{}</a>",
        esc(&seg(model_id)),
        esc(text)
    )
}

/// A link to a vehicle page.
pub(super) fn vehicle_link(name: &str) -> String {
    format!(
        "<a href=\"/vehicles/{}\">{}</a>",
        esc(&seg(name)),
        esc(name)
    )
}

/// A vehicle's configuration in one line.
pub(super) fn config_text(c: Option<&pb::VehicleConfig>) -> String {
    let Some(c) = c else {
        return String::new();
    };
    let mut parts: Vec<String> = Vec::new();
    if let Some(m) = c.mass_kg {
        parts.push(format!("{} kg", num(m)));
    }
    for t in [&c.battery, &c.propellers, &c.frame] {
        if !t.is_empty() {
            parts.push(t.clone());
        }
    }
    let mut extra: Vec<_> = c.extra.iter().collect();
    extra.sort();
    for (k, v) in extra {
        parts.push(format!("{k}: {v}"));
    }
    parts.join(" · ")
}

/// The simulation fit percents (estimation, validation) and the quality verdict of a stored
/// report, read without decoding the whole report.
pub(super) fn fit_percents(report_json: &str) -> (Option<f64>, Option<f64>, Option<String>) {
    let v: serde_json::Value = serde_json::from_str(report_json).unwrap_or_default();
    let fit = |w: &str| v["metrics"][w]["fit_percent_sim"].as_f64();
    (
        fit("estimation"),
        fit("validation"),
        v["quality"]["verdict"].as_str().map(str::to_string),
    )
}

/// A verdict as a badge (`class="verdict good"` ...), or a dash for reports without one.
pub(super) fn verdict_badge(verdict: Option<&str>) -> String {
    match verdict {
        Some(v) => format!("<span class=\"verdict {0}\">{0}</span>", esc(v)),
        None => "–".into(),
    }
}

/// The model names of the caller's fleet (one indexed query, filtered by the fleet).
async fn model_names(app: &App, fleet_id: i64) -> ApiResult<Vec<String>> {
    Ok(sqlx::query_scalar(
        "SELECT DISTINCT name FROM models WHERE fleet_id = ? ORDER BY name LIMIT ?",
    )
    .bind(fleet_id)
    .bind(MAX_NAMES + 1)
    .fetch_all(app.db())
    .await?)
}

/// `GET /`: vehicles, then per model name each vehicle's latest version with its key
/// parameters and drift flag, then the latest drift flags.
pub(crate) async fn fleet(s: Session, State(app): State<App>) -> Response {
    match fleet_body(&s, &app).await {
        Ok(body) => ok(&format!("Fleet {}", s.p.fleet), s.fleet(), &body),
        Err(e) => s.error(&e),
    }
}

async fn fleet_body(s: &Session, app: &App) -> ApiResult<String> {
    let p = &s.p;
    let vehicles = app
        .list_vehicles(
            p,
            pb::ListVehiclesRequest {
                page: page(MAX_ROWS),
            },
        )
        .await?;
    let mut b = String::new();
    let _ = write!(
        b,
        "<h1>Fleet <span id=\"fleet\">{}</span></h1>",
        esc(&p.fleet)
    );
    b.push_str("<h2>Vehicles</h2>");
    if vehicles.vehicles.is_empty() {
        b.push_str(
            "<p class=\"notice\">No vehicles yet. <a href=\"/upload\">Upload a log</a> to \
             register its vehicle, or run <code>sysid upload FILE --vehicle NAME</code>.</p>",
        );
    } else {
        b.push_str(
            "<table id=\"vehicles\"><tr><th>Vehicle</th><th>Configuration</th><th>Logs</th>\
             <th>Models</th><th>Registered</th></tr>",
        );
        for v in &vehicles.vehicles {
            let _ = write!(
                b,
                "<tr><td>{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
                 <td>{}</td></tr>",
                vehicle_link(&v.name),
                esc(&config_text(v.config.as_ref())),
                v.log_count,
                v.model_count,
                esc(&when(&v.created_at))
            );
        }
        b.push_str("</table>");
        if !vehicles.next_cursor.is_empty() {
            let _ = write!(
                b,
                "<p class=\"muted\">The first {MAX_ROWS} vehicles are shown; \
                 <code>sysid vehicles list</code> lists all.</p>"
            );
        }
    }

    let names = model_names(app, p.fleet_id).await?;
    b.push_str("<h2>Models</h2>");
    if names.is_empty() {
        b.push_str(
            "<p class=\"notice\">No models yet: identify one with <code>sysid identify LOG \
             --method arx --input … --output … --name roll</code>.</p>",
        );
    }
    for name in names.iter().take(MAX_NAMES as usize) {
        let summary = app
            .fleet_summary(p, pb::FleetSummaryRequest { name: name.clone() })
            .await?;
        fleet_model_section(&mut b, &summary);
    }
    if names.len() > MAX_NAMES as usize {
        let _ = write!(
            b,
            "<p class=\"muted\">The first {MAX_NAMES} model names are shown.</p>"
        );
    }

    let drift = app.list_drift(p, pb::ListDriftRequest::default()).await?;
    b.push_str("<h2>Drift</h2>");
    if drift.drifts.is_empty() {
        b.push_str("<p class=\"ok\">No version moved a parameter beyond its uncertainty band.</p>");
    } else {
        b.push_str(
            "<p>Versions that moved a parameter more than 3 combined standard errors from the \
             previous version, newest first:</p><table id=\"drift\"><tr><th>Vehicle</th>\
             <th>Model</th><th>Parameter</th><th>Previous</th><th>Current</th>\
             <th>Sigmas</th></tr>",
        );
        for d in drift.drifts.iter().take(MAX_DRIFTS) {
            let _ = write!(
                b,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"n\">{}</td>\
                 <td class=\"n\">{}</td><td class=\"n\">{}</td></tr>",
                vehicle_link(&d.vehicle),
                model_link(&d.model_id, &format!("{} v{}", d.name, d.version)),
                esc(&d.parameter),
                num(d.previous),
                num(d.current),
                num(d.sigmas)
            );
        }
        b.push_str("</table>");
        if drift.drifts.len() > MAX_DRIFTS {
            let _ = write!(
                b,
                "<p class=\"muted\">{} more: <code>sysid fleet drift</code> lists them all.</p>",
                drift.drifts.len() - MAX_DRIFTS
            );
        }
    }
    Ok(b)
}

/// One model name of the fleet view: a row per vehicle, a column per key parameter, the
/// fleet statistics beneath.
fn fleet_model_section(b: &mut String, s: &pb::FleetSummaryResponse) {
    let params: Vec<&pb::ParameterStats> = s.parameters.iter().take(KEY_PARAMETERS).collect();
    let _ = write!(
        b,
        "<h3 class=\"model-name\">{}</h3><table class=\"summary\"><tr><th>Vehicle</th>\
         <th>Latest</th>",
        esc(&s.name)
    );
    for prm in &params {
        let _ = write!(b, "<th>{}</th>", esc(&prm.name));
    }
    b.push_str("<th>Sim. fit %</th><th>Verdict</th>");
    b.push_str("<th>Drift</th></tr>");
    for v in &s.vehicles {
        let _ = write!(
            b,
            "<tr><td>{}</td><td>{}</td>",
            vehicle_link(&v.vehicle),
            model_link(&v.model_id, &format!("{} v{}", s.name, v.version))
        );
        let verdict = Some(v.verdict.as_str()).filter(|x| !x.is_empty());
        let extra_cells = format!(
            "<td class=\"n\">{}</td><td>{}</td>",
            v.fit_percent_sim.map_or_else(String::new, num),
            verdict_badge(verdict)
        );
        for prm in &params {
            let cell = v
                .parameters
                .iter()
                .find(|x| x.name == prm.name)
                .map_or_else(String::new, |x| pm(x.value, x.std));
            let outlier = prm.outliers.iter().any(|o| o == &v.vehicle);
            if outlier {
                let _ = write!(
                    b,
                    "<td class=\"n\">{} <span class=\"flag\" title=\"more than 3 robust \
                     spreads from the fleet median\">outlier</span></td>",
                    esc(&cell)
                );
            } else {
                let _ = write!(b, "<td class=\"n\">{}</td>", esc(&cell));
            }
        }
        b.push_str(&extra_cells);
        if v.drift {
            b.push_str("<td><span class=\"flag\">drift</span></td></tr>");
        } else {
            b.push_str("<td class=\"muted\">–</td></tr>");
        }
    }
    if s.vehicles.len() > 1 && !params.is_empty() {
        b.push_str("<tr><th colspan=\"2\">fleet mean ± std (n)</th>");
        for prm in &params {
            let _ = write!(
                b,
                "<td class=\"n\">{} ({})</td>",
                esc(&pm(prm.mean, Some(prm.std))),
                prm.count
            );
        }
        b.push_str("<td></td><td></td><td></td></tr>");
    }
    b.push_str("</table>");
}

/// `GET /vehicles/{name}`: the vehicle's configuration, logs and models.
pub(crate) async fn vehicle(
    s: Session,
    State(app): State<App>,
    Path(name): Path<String>,
) -> Response {
    match vehicle_body(&s, &app, name).await {
        Ok((title, body)) => ok(&title, s.fleet(), &body),
        Err(e) => s.error(&e),
    }
}

async fn vehicle_body(s: &Session, app: &App, name: String) -> ApiResult<(String, String)> {
    let p = &s.p;
    let v = app
        .get_vehicle(p, pb::GetVehicleRequest { name: name.clone() })
        .await?;
    let logs = app
        .list_logs(
            p,
            pb::ListLogsRequest {
                vehicle: name.clone(),
                page: page(MAX_ROWS),
                ..Default::default()
            },
        )
        .await?;
    let models = app
        .list_models(
            p,
            pb::ListModelsRequest {
                vehicle: name.clone(),
                name: String::new(),
                page: page(MAX_ROWS),
                include_series: false,
            },
        )
        .await?;
    let mut b = String::new();
    let _ = write!(
        b,
        "<h1>Vehicle <span id=\"vehicle\">{}</span></h1><p>{}</p>\
         <p class=\"muted\">Registered {}.</p>",
        esc(&v.name),
        esc(&config_text(v.config.as_ref())),
        esc(&when(&v.created_at))
    );
    let _ = write!(b, "<h2>Logs ({})</h2>", v.log_count);
    if logs.logs.is_empty() {
        b.push_str("<p class=\"notice\">No logs. <a href=\"/upload\">Upload one</a>.</p>");
    } else {
        b.push_str(
            "<table id=\"logs\"><tr><th>File</th><th>Format</th><th>Size</th><th>Uploaded</th>\
             <th>Span (s)</th><th>Channels</th><th>Log id</th></tr>",
        );
        for l in &logs.logs {
            let warn = if l.warnings.is_empty() {
                String::new()
            } else {
                format!(
                    " <span class=\"flag\" title=\"{}\">{} warning{}</span>",
                    esc(&l.warnings.join("\n")),
                    l.warnings.len(),
                    if l.warnings.len() == 1 { "" } else { "s" }
                )
            };
            let _ = write!(
                b,
                "<tr><td class=\"file\">{}{warn}</td><td>{}</td><td class=\"n\">{}</td>\
                 <td>{}</td><td class=\"n\">{} – {}</td><td class=\"n\">{}</td>\
                 <td><a href=\"/logs/{}\"><code>{}</code></a></td></tr>",
                esc(&l.file_name),
                esc(&l.format),
                esc(&size(l.bytes)),
                esc(&when(&l.uploaded_at)),
                num(l.start),
                num(l.end),
                l.channel_count,
                esc(&seg(&l.log_id)),
                esc(&l.log_id)
            );
        }
        b.push_str("</table>");
    }
    let _ = write!(b, "<h2>Models ({})</h2>", v.model_count);
    if models.models.is_empty() {
        b.push_str("<p class=\"notice\">No models identified from this vehicle's logs yet.</p>");
    } else {
        b.push_str(
            "<table id=\"models\"><tr><th>Name</th><th>Version</th><th>Estimator</th>\
             <th>Sim. fit % (validation)</th><th>Verdict</th><th>Sim. fit % (estimation)</th>\
             <th>Created</th></tr>",
        );
        for m in &models.models {
            let (fit, val, verdict) = fit_percents(&m.report_json);
            let _ = write!(
                b,
                "<tr><td>{}</td><td class=\"n\">{}</td><td>{} v{}</td><td class=\"n\">{}</td>\
                 <td>{}</td><td class=\"n\">{}</td><td>{}</td></tr>",
                model_link(&m.model_id, &m.name),
                m.version,
                esc(&m.estimator),
                m.estimator_version,
                val.map_or_else(String::new, num),
                verdict_badge(verdict.as_deref()),
                fit.map_or_else(String::new, num),
                esc(&when(&m.created_at))
            );
        }
        b.push_str("</table>");
    }
    Ok((format!("Vehicle {}", v.name), b))
}
