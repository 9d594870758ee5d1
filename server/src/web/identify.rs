//! The identify form for writers: a job on a stored log (`sysid identify` on the page).
//! It submits through [`App::submit_job`] like gRPC and `/api/v1/jobs`, so every check and
//! message is theirs; a refused form comes back with its values and the reason.

use axum::Form;
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::Response;
use serde::Deserialize;

use super::html::{document, error_html, esc, redirect, respond, status_of};
use super::session::Session;
use crate::app::{App, pb};
use crate::auth::Role;

/// The form's fields (all text, as a browser sends them).
#[derive(Debug, Default, Deserialize)]
pub(crate) struct IdentifyForm {
    #[serde(default)]
    log: String,
    #[serde(default)]
    name: String,
    #[serde(default)]
    estimator: String,
    /// Input expressions, one per line.
    #[serde(default)]
    inputs: String,
    #[serde(default)]
    output: String,
    #[serde(default)]
    start: String,
    #[serde(default)]
    end: String,
    #[serde(default)]
    validate_start: String,
    #[serde(default)]
    validate_end: String,
    #[serde(default)]
    reference: String,
    /// `key=value` per line.
    #[serde(default)]
    params: String,
    #[serde(default)]
    trim_unsafe: Option<String>,
}

/// `?log=ID` of `GET /identify`.
#[derive(Debug, Deserialize)]
pub(crate) struct IdentifyQuery {
    #[serde(default)]
    log: String,
}

fn text(label: &str, id: &str, value: &str, hint: &str) -> String {
    format!(
        "<label for=\"{id}\">{label}</label><input type=\"text\" id=\"{id}\" name=\"{id}\" \
         value=\"{}\"><span class=\"muted\">{hint}</span>",
        esc(value)
    )
}

fn form_page(s: &Session, status: StatusCode, f: &IdentifyForm, message: Option<&str>) -> Response {
    let mut body = String::from("<h1>Identify a model</h1>");
    if let Some(m) = message {
        body.push_str(m);
    }
    let mut estimators = String::new();
    for e in sysid_plugins::estimators() {
        let info = e.info();
        let selected = if info.id == f.estimator {
            " selected"
        } else {
            ""
        };
        estimators.push_str(&format!(
            "<option value=\"{0}\"{selected}>{0} — {1}</option>",
            esc(&info.id),
            esc(&info.summary)
        ));
    }
    body.push_str("<form class=\"box\" method=\"post\" action=\"/identify\">");
    body.push_str(&text("Log id", "log", &f.log, "as the log page shows it"));
    body.push_str(&text(
        "Model name",
        "name",
        &f.name,
        "e.g. <code>roll</code>",
    ));
    body.push_str(&format!(
        "<label for=\"estimator\">Estimator</label><select id=\"estimator\" \
         name=\"estimator\">{estimators}</select>"
    ));
    body.push_str(&format!(
        "<label for=\"inputs\">Inputs</label><textarea id=\"inputs\" name=\"inputs\" rows=\"2\">\
         {}</textarea><span class=\"muted\">one channel expression per line, e.g. \
         <code>0.25*RCOU/Ch2 - 0.25*RCOU/Ch1</code></span>",
        esc(&f.inputs)
    ));
    body.push_str(&text(
        "Output",
        "output",
        &f.output,
        "e.g. <code>IMU/GyrX</code>",
    ));
    body.push_str(&text(
        "Start (s)",
        "start",
        &f.start,
        "empty: the data's start",
    ));
    body.push_str(&text("End (s)", "end", &f.end, "empty: the data's end"));
    body.push_str(&text(
        "Validation start (s)",
        "validate_start",
        &f.validate_start,
        "optional: a separate window the fit never sees",
    ));
    body.push_str(&text(
        "Validation end (s)",
        "validate_end",
        &f.validate_end,
        "",
    ));
    body.push_str(&text(
        "Reference",
        "reference",
        &f.reference,
        "optional: the closed loop's target (e.g. <code>RATE/RDes</code>) for arx, oe, freq",
    ));
    body.push_str(&format!(
        "<label for=\"params\">Parameters</label><textarea id=\"params\" name=\"params\" \
         rows=\"3\">{}</textarea><span class=\"muted\">one <code>key=value</code> per line, as \
         <code>sysid fit --param</code></span>",
        esc(&f.params)
    ));
    body.push_str(&format!(
        "<label><input type=\"checkbox\" name=\"trim_unsafe\" value=\"1\"{}> fit only the \
         longest clean stretch (no ground time, flips, impacts, saturation)</label>",
        if f.trim_unsafe.is_some() {
            " checked"
        } else {
            ""
        }
    ));
    body.push_str("<button type=\"submit\" id=\"identify\">Submit the job</button></form>");
    respond(status, document("Identify a model", s.fleet(), &body))
}

/// `GET /identify[?log=ID]`: the form (write tokens only).
pub(crate) async fn identify_form(s: Session, Query(q): Query<IdentifyQuery>) -> Response {
    if let Err(e) = s.p.require(Role::Write) {
        return s.error(&e);
    }
    let f = IdentifyForm {
        log: q.log,
        estimator: "arx".into(),
        ..IdentifyForm::default()
    };
    form_page(&s, StatusCode::OK, &f, None)
}

fn seconds(field: &str, v: &str) -> Result<Option<f64>, crate::error::ApiError> {
    let v = v.trim();
    if v.is_empty() {
        return Ok(None);
    }
    v.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .map(Some)
        .ok_or_else(|| {
            crate::error::ApiError::invalid(
                field,
                format!("`{v}` is not a number of seconds; write e.g. 217.5 or leave it empty"),
            )
        })
}

fn request(f: &IdentifyForm) -> Result<pb::SubmitJobRequest, crate::error::ApiError> {
    let mut params = std::collections::HashMap::new();
    for line in f.params.lines().map(str::trim).filter(|l| !l.is_empty()) {
        let Some((k, v)) = line.split_once('=') else {
            return Err(crate::error::ApiError::invalid(
                "params",
                format!("`{line}` is not `key=value`; write one parameter per line"),
            ));
        };
        params.insert(k.trim().to_string(), v.trim().to_string());
    }
    let window = |a: Option<f64>, b: Option<f64>| {
        (a.is_some() || b.is_some()).then_some(pb::Window { start: a, end: b })
    };
    let reference = Some(f.reference.trim().to_string()).filter(|r| !r.is_empty());
    Ok(pb::SubmitJobRequest {
        log_id: f.log.trim().to_string(),
        estimator: f.estimator.trim().to_string(),
        params,
        inputs: f
            .inputs
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .map(str::to_string)
            .collect(),
        output: f.output.trim().to_string(),
        window: window(seconds("start", &f.start)?, seconds("end", &f.end)?),
        validation: window(
            seconds("validate_start", &f.validate_start)?,
            seconds("validate_end", &f.validate_end)?,
        ),
        name: f.name.trim().to_string(),
        reference,
        trim_unsafe: f.trim_unsafe.is_some(),
        ..Default::default()
    })
}

/// `POST /identify`: submits the job and shows the jobs page; a refused form comes back
/// with the reason and its values.
pub(crate) async fn identify(
    s: Session,
    State(app): State<App>,
    Form(f): Form<IdentifyForm>,
) -> Response {
    if let Err(e) = s.p.require(Role::Write) {
        return s.error(&e);
    }
    let refused = |e: &crate::error::ApiError| {
        form_page(
            &s,
            status_of(e.code),
            &f,
            Some(&format!(
                "<p class=\"error\" id=\"error\">The job was not submitted: {}</p>",
                error_html(e)
            )),
        )
    };
    let req = match request(&f) {
        Ok(r) => r,
        Err(e) => return refused(&e),
    };
    match app.submit_job(&s.p, req).await {
        Ok(_) => redirect("/jobs", None),
        Err(e) => refused(&e),
    }
}
