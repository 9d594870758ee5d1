//! The model page: the verdict, the model itself, parameters, metrics and diagnostics, every
//! plot the report has and each parameter's history, the job and log it came from, downloads.

use std::fmt::Write as _;

use axum::extract::{Path, State};
use axum::http::header::{CACHE_CONTROL, CONTENT_DISPOSITION, CONTENT_TYPE};
use axum::http::{HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use sysid_core::FitReport;
use sysid_core::metrics::Metrics;
use sysid_plot::{PlotKind, PlotOptions};

use super::html::{esc, num, ok, seg, size, when};
use super::pages::{EXPORT_FORMATS, MAX_HISTORIES, model_link, vehicle_link, verdict_badge};
use super::plots::{history, off_runtime, plot_points, report_of};
use super::session::Session;
use crate::app::{App, pb};
use crate::error::{ApiError, ApiResult};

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
    // The first parameter's history decides, and is drawn below without a second query.
    let mut first_history = match m.parameters.first() {
        Some(first) => Some(history(app, p, &m, &first.name).await),
        None => None,
    };
    let single = match &first_history {
        Some(h) => h.as_ref().is_ok_and(|h| h.len() <= 1),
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
    for (i, prm) in m.parameters.iter().take(shown).enumerate() {
        let fetched = match first_history.take().filter(|_| i == 0) {
            Some(h) => h,
            None => history(app, p, &m, &prm.name).await,
        };
        let drawn = match fetched {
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
