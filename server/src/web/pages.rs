//! The pages: the fleet view (`/`), a vehicle (`/vehicles/{name}`), a model
//! (`/models/{model_id}`) and a model's export download (`/models/{model_id}/export/{format}`).
//!
//! Every page reads through the [`App`] calls with the session's principal, so it sees exactly
//! what the token may see through the API; another fleet's ids are "not found" here too.

use std::fmt::Write as _;

use axum::extract::{Path, State};
use axum::http::header::{CACHE_CONTROL, CONTENT_DISPOSITION, CONTENT_TYPE};
use axum::http::{HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use sysid_core::FitReport;
use sysid_core::metrics::Metrics;
use sysid_plot::{PlotKind, PlotOptions};

use super::html::{esc, num, ok, pm, seg, size, when};
use super::plots::{history, off_runtime, plot_points, report_of};
use super::session::Session;
use crate::app::{App, pb};
use crate::error::{ApiError, ApiResult};

/// Most vehicles, logs or models one page lists (one API page of the largest size).
const MAX_ROWS: u32 = 1000;
/// Most model names the fleet view summarises.
const MAX_NAMES: i64 = 200;
/// Most parameters shown per model name in the fleet view.
const KEY_PARAMETERS: usize = 6;
/// Most drift flags the fleet view lists.
const MAX_DRIFTS: usize = 50;
/// Most parameters whose history the model view plots.
const MAX_HISTORIES: usize = 12;
/// The export formats offered for download.
const EXPORT_FORMATS: [(&str, &str); 4] = [
    ("json", "JSON fit report"),
    ("matlab", "MATLAB script"),
    ("python", "python-control script"),
    ("csv", "CSV frequency response"),
];

/// A page request.
fn page(limit: u32) -> Option<pb::Page> {
    Some(pb::Page {
        limit,
        cursor: String::new(),
    })
}

/// A link to a model page.
fn model_link(model_id: &str, text: &str) -> String {
    format!(
        "<a href=\"/models/{}\">{}</a>",
        esc(&seg(model_id)),
        esc(text)
    )
}

/// A link to a vehicle page.
fn vehicle_link(name: &str) -> String {
    format!(
        "<a href=\"/vehicles/{}\">{}</a>",
        esc(&seg(name)),
        esc(name)
    )
}

/// A vehicle's configuration in one line.
fn config_text(c: Option<&pb::VehicleConfig>) -> String {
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
fn fit_percents(report_json: &str) -> (Option<f64>, Option<f64>, Option<String>) {
    let v: serde_json::Value = serde_json::from_str(report_json).unwrap_or_default();
    let fit = |w: &str| v["metrics"][w]["fit_percent_sim"].as_f64();
    (
        fit("estimation"),
        fit("validation"),
        v["quality"]["verdict"].as_str().map(str::to_string),
    )
}

/// A verdict as a badge (`class="verdict good"` ...), or a dash for reports without one.
fn verdict_badge(verdict: Option<&str>) -> String {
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

/// `GET /models/{model_id}`: parameters, metrics, plots, provenance and downloads.
pub(crate) async fn model(
    s: Session,
    State(app): State<App>,
    Path(model_id): Path<String>,
) -> Response {
    match model_body(&s, &app, model_id).await {
        Ok((title, body)) => ok(&title, s.fleet(), &body),
        Err(e) => s.error(&e),
    }
}

/// A drawn plot or why there is none.
type Drawn = Result<String, ApiError>;

async fn model_body(s: &Session, app: &App, model_id: String) -> ApiResult<(String, String)> {
    let p = &s.p;
    let m = app
        .get_model(
            p,
            pb::GetModelRequest {
                model_id: model_id.clone(),
            },
        )
        .await?;
    let report = report_of(&m);
    let id = esc(&seg(&m.model_id));
    let mut b = String::new();
    let _ = write!(
        b,
        "<h1>Model <span id=\"model-name\">{}</span> v{} of {}</h1>\
         <p>{} v{} · created {} · id <code>{}</code></p>",
        esc(&m.name),
        m.version,
        vehicle_link(&m.vehicle),
        esc(&m.estimator),
        m.estimator_version,
        esc(&when(&m.created_at)),
        esc(&m.model_id)
    );

    b.push_str(
        "<h2>Parameters</h2><table id=\"parameters\"><tr><th>Name</th><th>Value</th>\
                <th>Std. error</th><th>Relative</th></tr>",
    );
    for prm in &m.parameters {
        let rel = match prm.std {
            Some(sd) if prm.value != 0.0 && prm.value.is_finite() => {
                format!("{} %", num(100.0 * sd / prm.value.abs()))
            }
            _ => String::new(),
        };
        let _ = write!(
            b,
            "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
             <td class=\"n\">{}</td></tr>",
            esc(&prm.name),
            num(prm.value),
            prm.std.map_or_else(|| "–".to_string(), num),
            esc(&rel)
        );
    }
    b.push_str("</table>");

    match &report {
        Ok(r) => report_sections(&mut b, r),
        Err(e) => {
            let _ = write!(b, "<p class=\"error\">{}</p>", super::html::error_html(e));
        }
    }

    // Plots: every kind the report has, then each parameter's history across versions.
    b.push_str("<h2>Plots</h2>");
    if let Ok(r) = &report {
        let kinds = PlotKind::available(r);
        let r = r.clone();
        let drawn: Vec<(PlotKind, Drawn)> = off_runtime(move || {
            Ok(kinds
                .into_iter()
                .map(|k| {
                    let svg = sysid_plot::plot_with(&r, k, &PlotOptions::default())
                        .map_err(super::plots::plot_error);
                    (k, svg)
                })
                .collect())
        })
        .await?;
        b.push_str("<div class=\"plots\">");
        for (kind, svg) in drawn {
            let name = kind.name();
            let _ = write!(b, "<figure id=\"plot-{name}\" class=\"plot\">");
            match svg {
                Ok(svg) => b.push_str(&svg),
                Err(e) => {
                    let _ = write!(b, "<p class=\"error\">{}</p>", super::html::error_html(&e));
                }
            }
            let _ = write!(
                b,
                "<figcaption>{name} · <a href=\"/models/{id}/plots/{name}.svg\" \
                 download>SVG</a></figcaption></figure>"
            );
        }
        b.push_str("</div>");
    }
    let mut versions: Vec<(u32, String)> = Vec::new();
    b.push_str("<h3>Parameter history across versions</h3>");
    // One version has no history to draw: say so instead of a plot per parameter.
    let single = match m.parameters.first() {
        Some(first) => history(app, p, &m, &first.name)
            .await
            .map(|h| h.len() <= 1)
            .unwrap_or(false),
        None => true,
    };
    if single {
        let _ = write!(
            b,
            "<p class=\"muted\" id=\"history-none\">This is the only version of {}: each \
             parameter's history is plotted here from the second version on (the values are in \
             the parameters table).</p>",
            esc(&m.name)
        );
    }
    b.push_str("<div class=\"plots\">");
    let shown = if single { 0 } else { MAX_HISTORIES };
    for prm in m.parameters.iter().take(shown) {
        let drawn = match history(app, p, &m, &prm.name).await {
            Ok(h) => {
                if versions.is_empty() {
                    versions = h
                        .iter()
                        .map(|pt| (pt.version, pt.model_id.clone()))
                        .collect();
                }
                let points = plot_points(&h);
                let name = prm.name.clone();
                off_runtime(move || {
                    let opts = PlotOptions {
                        width: 520,
                        height: 360,
                        output_unit: None,
                    };
                    sysid_plot::history_plot_with(&points, &name, "", &opts)
                })
                .await
            }
            Err(e) => Err(e),
        };
        let _ = write!(b, "<figure class=\"history\">");
        match drawn {
            Ok(svg) => b.push_str(&svg),
            Err(e) => {
                let _ = write!(b, "<p class=\"error\">{}</p>", super::html::error_html(&e));
            }
        }
        let _ = write!(
            b,
            "<figcaption>{} · <a href=\"/models/{id}/plots/history.svg?parameter={}\" \
             download>SVG</a></figcaption></figure>",
            esc(&prm.name),
            esc(&seg(&prm.name))
        );
    }
    b.push_str("</div>");
    if !single && m.parameters.len() > MAX_HISTORIES {
        let _ = write!(
            b,
            "<p class=\"muted\">The first {MAX_HISTORIES} parameters' histories are shown; \
             <code>sysid models history</code> shows any.</p>"
        );
    }
    if versions.len() > 1 {
        b.push_str("<p>Versions: ");
        let links: Vec<String> = versions
            .iter()
            .map(|(v, mid)| {
                if *mid == m.model_id {
                    format!("<b>v{v}</b>")
                } else {
                    model_link(mid, &format!("v{v}"))
                }
            })
            .collect();
        b.push_str(&links.join(" · "));
        b.push_str("</p>");
    }

    provenance(&mut b, app, s, &m).await;

    b.push_str("<h2>Download</h2><ul id=\"downloads\">");
    for (format, what) in EXPORT_FORMATS {
        let _ = write!(
            b,
            "<li><a href=\"/models/{id}/export/{format}\">{what}</a> (<code>{format}</code>)</li>"
        );
    }
    b.push_str("</ul>");
    Ok((format!("{} v{} of {}", m.name, m.version, m.vehicle), b))
}

/// Reads one metric of a window.
type MetricOf = fn(&Metrics) -> Option<f64>;

/// Data, metrics and diagnostics of the report.
fn report_sections(b: &mut String, r: &FitReport) {
    if let Some(q) = &r.quality {
        let judged = if r.metrics.validation.is_some() {
            "validation"
        } else {
            "estimation"
        };
        let _ = write!(
            b,
            "<h2>Quality</h2><p id=\"verdict\">Verdict: {} (judged on the {judged} window)</p>",
            verdict_badge(Some(q.verdict.as_str()))
        );
        if !q.reasons.is_empty() {
            b.push_str("<ul id=\"reasons\">");
            for reason in &q.reasons {
                let _ = write!(
                    b,
                    "<li><code>{}</code> {}</li>",
                    esc(&reason.code),
                    esc(&reason.message)
                );
            }
            b.push_str("</ul>");
        }
    }
    b.push_str("<h2>Model</h2>");
    b.push_str(&super::model_text::equation(r));
    let d = &r.data;
    let _ = write!(
        b,
        "<h2>Data</h2><table id=\"data\"><tr><th>Output</th><td>{}</td></tr>\
         <tr><th>Inputs</th><td>{}</td></tr>\
         <tr><th>Estimation window</th><td>{} – {} s, {} samples, Ts = {} s{}</td></tr>",
        esc(&d.output),
        esc(&d.inputs.join(", ")),
        num(d.start),
        num(d.end),
        d.samples,
        num(d.sample_time),
        d.segments
            .map_or_else(String::new, |n| format!(", {n} segments"))
    );
    if let Some(v) = &d.validation {
        let _ = write!(
            b,
            "<tr><th>Validation window</th><td>{} – {} s, {} samples</td></tr>",
            num(v.start),
            num(v.end),
            v.samples
        );
    }
    b.push_str("</table>");

    let est = &r.metrics.estimation;
    let val = r.metrics.validation.as_ref();
    b.push_str("<h2>Metrics</h2><table id=\"metrics\"><tr><th>Metric</th><th>Estimation</th>");
    if val.is_some() {
        b.push_str("<th>Validation</th>");
    }
    b.push_str("</tr>");
    let rows: [(&str, MetricOf); 15] = [
        ("samples", |m| Some(m.samples as f64)),
        ("fit % (simulation)", |m| m.fit_percent_sim),
        ("baseline fit % (simulation)", |m| {
            m.baseline_fit_percent_sim
        }),
        ("skill (simulation)", |m| m.skill_sim),
        ("fit % (one-step prediction)", |m| Some(m.fit_percent)),
        ("baseline fit % (one step, input-free AR)", |m| {
            m.baseline_fit_percent
        }),
        ("skill (one step)", |m| m.skill),
        ("R²", |m| Some(m.r2)),
        ("SSE", |m| Some(m.sse)),
        ("MSE", |m| Some(m.mse)),
        ("AIC", |m| Some(m.aic)),
        ("FPE", |m| Some(m.fpe)),
        ("BIC", |m| Some(m.bic)),
        ("RMS simulation error", |m| m.j_rms),
        ("Theil inequality (TIC)", |m| m.tic),
    ];
    for (label, get) in rows {
        let cell = |m: &Metrics| {
            get(m)
                .filter(|v| v.is_finite())
                .map_or_else(|| "–".to_string(), num)
        };
        let _ = write!(b, "<tr><th>{label}</th><td class=\"n\">{}</td>", cell(est));
        if let Some(v) = val {
            let _ = write!(b, "<td class=\"n\">{}</td>", cell(v));
        }
        b.push_str("</tr>");
    }
    // Estimator-specific scalars (cost, coherence, ...).
    for (k, v) in &est.extra {
        let shown = match v {
            serde_json::Value::Number(n) => n.as_f64().map(num),
            serde_json::Value::String(s) => Some(s.clone()),
            serde_json::Value::Bool(x) => Some(x.to_string()),
            _ => None,
        };
        let Some(shown) = shown else {
            continue;
        };
        let _ = write!(
            b,
            "<tr><th>{}</th><td class=\"n\">{}</td>",
            esc(&super::model_text::label(k)),
            esc(&shown)
        );
        if val.is_some() {
            b.push_str("<td></td>");
        }
        b.push_str("</tr>");
    }
    b.push_str("</table>");
    if let Some(t) = &r.residuals {
        let verdict = |okay: bool| if okay { "passed" } else { "failed" };
        let _ = write!(
            b,
            "<p>Residual tests (lags 1–{}): whiteness {} ({} of {} lags outside the 95 % band), \
             independence from the inputs {}.</p>",
            t.max_lag,
            verdict(t.autocorr_ok),
            t.autocorr_exceed,
            t.autocorr.len(),
            verdict(t.crosscorr_ok)
        );
    }

    let dg = &r.diagnostics;
    b.push_str("<h2>Diagnostics</h2><table id=\"diagnostics\">");
    if let Some(c) = dg.converged {
        let _ = write!(
            b,
            "<tr><th>Converged</th><td>{}{}</td></tr>",
            if c { "yes" } else { "no" },
            dg.iterations
                .map_or_else(String::new, |n| format!(" after {n} iterations"))
        );
    }
    if let Some(c) = dg.condition_number {
        let _ = write!(b, "<tr><th>Condition number</th><td>{}</td></tr>", num(c));
    }
    let _ = write!(
        b,
        "<tr><th>Stable</th><td>{}</td></tr>",
        if dg.unstable {
            "<span class=\"flag\">unstable</span>"
        } else {
            "yes"
        }
    );
    if !dg.poles.is_empty() {
        let poles: Vec<String> = dg
            .poles
            .iter()
            .take(12)
            .map(|pole| {
                let mut t = if pole.im == 0.0 {
                    num(pole.re)
                } else {
                    format!(
                        "{} {} {}j",
                        num(pole.re),
                        if pole.im < 0.0 { "−" } else { "+" },
                        num(pole.im.abs())
                    )
                };
                if let (Some(wn), Some(z)) = (pole.wn, pole.zeta) {
                    t.push_str(&format!(" (ωn {} rad/s, ζ {})", num(wn), num(z)));
                }
                t
            })
            .collect();
        let _ = write!(
            b,
            "<tr><th>Poles</th><td>{}</td></tr>",
            esc(&poles.join("; "))
        );
    }
    b.push_str("</table>");
    if !dg.warnings.is_empty() {
        b.push_str("<ul class=\"warnings\">");
        for w in &dg.warnings {
            let _ = write!(b, "<li>{}</li>", esc(w));
        }
        b.push_str("</ul>");
    }
}

/// The job and log the model came from (either may be gone: logs can be deleted).
async fn provenance(b: &mut String, app: &App, s: &Session, m: &pb::Model) {
    let p = &s.p;
    b.push_str("<h2>Provenance</h2><table id=\"provenance\">");
    match app
        .get_job(
            p,
            pb::GetJobRequest {
                job_id: m.job_id.clone(),
            },
        )
        .await
    {
        Ok(job) => {
            let state = pb::JobState::try_from(job.state)
                .map(|st| {
                    st.as_str_name()
                        .trim_start_matches("JOB_STATE_")
                        .to_ascii_lowercase()
                })
                .unwrap_or_else(|_| job.state.to_string());
            let _ = write!(
                b,
                "<tr><th>Job</th><td><code>{}</code>: {} {}, {} attempt{}, queued {}, \
                 finished {}</td></tr>",
                esc(&job.job_id),
                esc(&job.estimator),
                esc(&state),
                job.attempts,
                if job.attempts == 1 { "" } else { "s" },
                esc(&when(&job.created_at)),
                esc(&when(&job.updated_at))
            );
        }
        Err(e) => {
            let _ = write!(
                b,
                "<tr><th>Job</th><td><code>{}</code> <span class=\"muted\">({})</span></td></tr>",
                esc(&m.job_id),
                esc(&e.message)
            );
        }
    }
    match app
        .get_log(
            p,
            pb::GetLogRequest {
                log_id: m.log_id.clone(),
            },
        )
        .await
    {
        Ok(l) => {
            let _ = write!(
                b,
                "<tr><th>Log</th><td><span class=\"file\">{}</span> ({}, {}, uploaded {}) of \
                 {} · <code>{}</code></td></tr>",
                esc(&l.file_name),
                esc(&l.format),
                esc(&size(l.bytes)),
                esc(&when(&l.uploaded_at)),
                vehicle_link(&l.vehicle),
                esc(&l.log_id)
            );
        }
        Err(_) => {
            let _ = write!(
                b,
                "<tr><th>Log</th><td><code>{}</code> <span class=\"muted\">(deleted since)\
                 </span></td></tr>",
                esc(&m.log_id)
            );
        }
    }
    b.push_str("</table>");
}

/// `GET /models/{model_id}/export/{format}`: the file from `ExportModel`, as a download.
pub(crate) async fn export(
    s: Session,
    State(app): State<App>,
    Path((model_id, format)): Path<(String, String)>,
) -> Response {
    let out = app
        .export_model(
            &s.p,
            pb::ExportModelRequest {
                model_id,
                format,
                to: String::new(),
                sample_time: None,
            },
        )
        .await;
    match out {
        Ok(out) => {
            // The name is built from validated vehicle and model names; quotes and
            // backslashes are dropped anyway so the header cannot be broken.
            let file: String = out
                .file_name
                .chars()
                .filter(|c| c.is_ascii_graphic() && *c != '"' && *c != '\\')
                .collect();
            let disposition = HeaderValue::from_str(&format!("attachment; filename=\"{file}\""))
                .unwrap_or_else(|_| HeaderValue::from_static("attachment"));
            let content_type = HeaderValue::from_str(&out.content_type)
                .unwrap_or_else(|_| HeaderValue::from_static("application/octet-stream"));
            (
                StatusCode::OK,
                [
                    (CONTENT_TYPE, content_type),
                    (CONTENT_DISPOSITION, disposition),
                    (CACHE_CONTROL, HeaderValue::from_static("no-store")),
                ],
                out.content,
            )
                .into_response()
        }
        Err(e) => s.error(&e),
    }
}
