//! What the remote commands print: the `--json` shapes of DESIGN.md ("The CLI") and readable
//! tables of the same values, built from the API messages of [`crate::remote::pb`].
//!
//! Each `*_json` function is the one place a shape is defined; the tables show the same
//! fields in aligned columns. Empty strings of the wire messages (proto3 has no absent
//! string) are `null` in JSON and `-` in tables.

use std::fmt::Write;

use serde_json::{Value, json};

use crate::remote::pb;

/// A number as tables show it: six decimals in the usual range, scientific outside it, `-`
/// for NaN (the server's "not in this model").
pub fn num(v: f64) -> String {
    if v.is_nan() {
        return "-".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-4..1e6).contains(&a) {
        format!("{v:.4e}")
    } else {
        format!("{v:.6}")
    }
}

fn opt_num(v: Option<f64>) -> String {
    v.map(num).unwrap_or_else(|| "-".into())
}

/// `null` for an empty string.
fn nullable(s: &str) -> Value {
    if s.is_empty() {
        Value::Null
    } else {
        Value::String(s.to_string())
    }
}

fn dash(s: &str) -> String {
    if s.is_empty() {
        "-".into()
    } else {
        s.to_string()
    }
}

/// Left-aligned columns separated by two spaces, a header row first.
pub fn table(headers: &[&str], rows: &[Vec<String>]) -> String {
    let mut widths: Vec<usize> = headers.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (i, cell) in row.iter().enumerate() {
            if let Some(w) = widths.get_mut(i) {
                *w = (*w).max(cell.chars().count());
            }
        }
    }
    let mut s = String::new();
    let mut line = |cells: &mut dyn Iterator<Item = &str>| {
        let mut l = String::new();
        for (i, cell) in cells.enumerate() {
            if i > 0 {
                l.push_str("  ");
            }
            let w = widths.get(i).copied().unwrap_or(0);
            let _ = write!(l, "{cell:<w$}");
        }
        let _ = writeln!(s, "{}", l.trim_end());
    };
    line(&mut headers.iter().copied());
    for row in rows {
        line(&mut row.iter().map(String::as_str));
    }
    s
}

/// `label: value` lines with the labels aligned.
pub fn fields(pairs: &[(&str, String)]) -> String {
    let w = pairs.iter().map(|(k, _)| k.len()).max().unwrap_or(0) + 1;
    let mut s = String::new();
    for (k, v) in pairs {
        let _ = writeln!(s, "{:<w$} {v}", format!("{k}:"));
    }
    s
}

/// A job state as the CLI and its JSON name it: `queued|running|succeeded|failed|cancelled`
/// (`unknown` for a value this client does not know).
pub fn job_state_name(state: i32) -> &'static str {
    match pb::JobState::try_from(state) {
        Ok(pb::JobState::Queued) => "queued",
        Ok(pb::JobState::Running) => "running",
        Ok(pb::JobState::Succeeded) => "succeeded",
        Ok(pb::JobState::Failed) => "failed",
        Ok(pb::JobState::Cancelled) => "cancelled",
        Ok(pb::JobState::Unspecified) | Err(_) => "unknown",
    }
}

/// Whether a job in `state` has ended (succeeded, failed or cancelled).
pub fn job_ended(state: i32) -> bool {
    matches!(
        pb::JobState::try_from(state),
        Ok(pb::JobState::Succeeded | pb::JobState::Failed | pb::JobState::Cancelled)
    )
}

/// `jobs list --json` item: `{"job_id", "state", "estimator", "log_id", "model_id",
/// "attempts", "error"}` (`model_id` and `error` null when empty).
pub fn job_json(j: &pb::Job) -> Value {
    json!({
        "job_id": j.job_id,
        "state": job_state_name(j.state),
        "estimator": j.estimator,
        "log_id": j.log_id,
        "model_id": nullable(&j.model_id),
        "attempts": j.attempts,
        "error": nullable(&j.error),
    })
}

/// `jobs show --json` (and `identify` without `--wait`): the list item plus `vehicle`,
/// `name`, `progress` (0..1), `stage`, `created_at` and `updated_at`.
pub fn job_detail_json(j: &pb::Job) -> Value {
    let mut v = job_json(j);
    if let Value::Object(map) = &mut v {
        map.insert("vehicle".into(), nullable(&j.vehicle));
        map.insert("name".into(), nullable(&j.name));
        map.insert("progress".into(), json!(j.progress));
        map.insert("stage".into(), nullable(&j.stage));
        map.insert("created_at".into(), nullable(&j.created_at));
        map.insert("updated_at".into(), nullable(&j.updated_at));
    }
    v
}

/// Jobs as a table, one per row.
pub fn jobs_table(jobs: &[pb::Job]) -> String {
    if jobs.is_empty() {
        return "no jobs\n".into();
    }
    let rows: Vec<Vec<String>> = jobs
        .iter()
        .map(|j| {
            vec![
                j.job_id.clone(),
                job_state_name(j.state).into(),
                j.estimator.clone(),
                format!("{}/{}", dash(&j.vehicle), dash(&j.name)),
                j.log_id.clone(),
                dash(&j.model_id),
                j.attempts.to_string(),
                dash(&j.created_at),
                dash(&j.error),
            ]
        })
        .collect();
    table(
        &[
            "job", "state", "method", "model", "log", "model id", "tries", "created", "error",
        ],
        &rows,
    )
}

/// One job, field by field.
pub fn job_table(j: &pb::Job) -> String {
    let mut pairs = vec![
        ("job", j.job_id.clone()),
        ("state", job_state_name(j.state).to_string()),
        ("method", j.estimator.clone()),
        ("vehicle", dash(&j.vehicle)),
        ("name", dash(&j.name)),
        ("log", j.log_id.clone()),
        ("model", dash(&j.model_id)),
        ("attempts", j.attempts.to_string()),
        (
            "progress",
            format!("{:.0} % {}", j.progress * 100.0, j.stage)
                .trim_end()
                .to_string(),
        ),
        ("created", dash(&j.created_at)),
        ("updated", dash(&j.updated_at)),
    ];
    if !j.error.is_empty() {
        pairs.push(("error", j.error.clone()));
    }
    fields(&pairs)
}

/// What a listing shows of a model's quality, read from its stored report: the verdict
/// (`-` for reports stored before verdicts existed), the simulation fit of the window it was
/// judged on and that window's name.
pub struct Judged {
    /// `good`, `usable`, `poor`, `useless` or `-`.
    pub verdict: String,
    /// Simulation fit percent of the judged window.
    pub fit_percent_sim: Option<f64>,
    /// `validation` or `estimation`.
    pub window: &'static str,
}

/// [`Judged`] of a model's report JSON.
pub fn judged(report_json: &str) -> Judged {
    let v: Value = serde_json::from_str(report_json).unwrap_or(Value::Null);
    let val = &v["metrics"]["validation"];
    let (window, m) = if val.is_object() {
        ("validation", val)
    } else {
        ("estimation", &v["metrics"]["estimation"])
    };
    Judged {
        verdict: v["quality"]["verdict"].as_str().unwrap_or("-").to_string(),
        fit_percent_sim: m["fit_percent_sim"].as_f64(),
        window,
    }
}

/// A judged simulation fit as a cell: `63.2 (val)` or `40.1 (est)`.
pub fn judged_fit(j: &Judged) -> String {
    match j.fit_percent_sim {
        Some(f) => format!(
            "{f:.1} ({})",
            if j.window == "validation" {
                "val"
            } else {
                "est"
            }
        ),
        None => "-".into(),
    }
}

/// `models list --json` item: exactly the design's keys `{"model_id", "vehicle", "name",
/// "version", "estimator", "created_at"}` (the verdict is in `models show`'s report and in
/// the human table).
pub fn model_json(m: &pb::Model) -> Value {
    json!({
        "model_id": m.model_id,
        "vehicle": m.vehicle,
        "name": m.name,
        "version": m.version,
        "estimator": m.estimator,
        "created_at": m.created_at,
    })
}

/// Models as a table, one per row.
pub fn models_table(models: &[pb::Model]) -> String {
    if models.is_empty() {
        return "no models\n".into();
    }
    let rows: Vec<Vec<String>> = models
        .iter()
        .map(|m| {
            let j = judged(&m.report_json);
            vec![
                m.model_id.clone(),
                m.vehicle.clone(),
                m.name.clone(),
                m.version.to_string(),
                format!("{} v{}", m.estimator, m.estimator_version),
                judged_fit(&j),
                j.verdict,
                m.created_at.clone(),
            ]
        })
        .collect();
    table(
        &[
            "model",
            "vehicle",
            "name",
            "version",
            "method",
            "sim fit %",
            "verdict",
            "created",
        ],
        &rows,
    )
}

/// Why a stored model cannot be shown.
#[derive(Debug, thiserror::Error)]
#[error(
    "the server sent model `{model_id}` with a report that is not a fit report ({message}); \
     the server and this client may be different versions"
)]
pub struct BadReport {
    /// The model.
    pub model_id: String,
    /// The parser's reason.
    pub message: String,
}

/// The stored fit report of `m`, parsed.
pub fn model_report(m: &pb::Model) -> Result<sysid_core::FitReport, BadReport> {
    serde_json::from_str(&m.report_json).map_err(|e| BadReport {
        model_id: m.model_id.clone(),
        message: e.to_string(),
    })
}

/// `identify --wait --json` and `models show --json`: the fit shape (the stored report as
/// the server sent it) plus `"job_id"`, `"model_id"`, `"vehicle"`, `"name"`, `"version"`.
pub fn model_fit_json(m: &pb::Model) -> Result<Value, BadReport> {
    let bad = |message: String| BadReport {
        model_id: m.model_id.clone(),
        message,
    };
    let mut v: Value = serde_json::from_str(&m.report_json).map_err(|e| bad(e.to_string()))?;
    let Value::Object(map) = &mut v else {
        return Err(bad("not a JSON object".into()));
    };
    map.insert("job_id".into(), json!(m.job_id));
    map.insert("model_id".into(), json!(m.model_id));
    map.insert("vehicle".into(), json!(m.vehicle));
    map.insert("name".into(), json!(m.name));
    map.insert("version".into(), json!(m.version));
    Ok(v)
}

/// The line above a model's fit table: which model, version, job and log.
pub fn model_header(m: &pb::Model) -> String {
    format!(
        "model {} = {}/{} version {} (job {}, log {}, {})\n",
        m.model_id, m.vehicle, m.name, m.version, m.job_id, m.log_id, m.created_at
    )
}

/// `upload --json` line: `{"log_id", "sha256", "bytes", "already_stored"}`.
pub fn upload_json(u: &pb::UploadLogResponse) -> Value {
    json!({
        "log_id": u.log_id,
        "sha256": u.sha256,
        "bytes": u.bytes,
        "already_stored": u.already_stored,
    })
}

/// `vehicles list|show|create --json`: `{"name", "config": {"mass_kg", "battery",
/// "propellers", "frame", "extra"}, "created_at", "log_count", "model_count"}`.
pub fn vehicle_json(v: &pb::Vehicle) -> Value {
    let c = v.config.clone().unwrap_or_default();
    json!({
        "name": v.name,
        "config": {
            "mass_kg": c.mass_kg,
            "battery": nullable(&c.battery),
            "propellers": nullable(&c.propellers),
            "frame": nullable(&c.frame),
            "extra": c.extra.iter().collect::<std::collections::BTreeMap<_, _>>(),
        },
        "created_at": v.created_at,
        "log_count": v.log_count,
        "model_count": v.model_count,
    })
}

/// Vehicles as a table, one per row.
pub fn vehicles_table(vehicles: &[pb::Vehicle]) -> String {
    if vehicles.is_empty() {
        return "no vehicles\n".into();
    }
    let rows: Vec<Vec<String>> = vehicles
        .iter()
        .map(|v| {
            let c = v.config.clone().unwrap_or_default();
            vec![
                v.name.clone(),
                opt_num(c.mass_kg),
                dash(&c.battery),
                dash(&c.propellers),
                dash(&c.frame),
                v.log_count.to_string(),
                v.model_count.to_string(),
                v.created_at.clone(),
            ]
        })
        .collect();
    table(
        &[
            "vehicle",
            "mass (kg)",
            "battery",
            "propellers",
            "frame",
            "logs",
            "models",
            "created",
        ],
        &rows,
    )
}

/// One vehicle, field by field.
pub fn vehicle_table(v: &pb::Vehicle) -> String {
    let c = v.config.clone().unwrap_or_default();
    let mut pairs = vec![
        ("vehicle", v.name.clone()),
        ("mass (kg)", opt_num(c.mass_kg)),
        ("battery", dash(&c.battery)),
        ("propellers", dash(&c.propellers)),
        ("frame", dash(&c.frame)),
        ("logs", v.log_count.to_string()),
        ("models", v.model_count.to_string()),
        ("created", v.created_at.clone()),
    ];
    let extra: std::collections::BTreeMap<_, _> = c.extra.iter().collect();
    for (k, val) in extra {
        pairs.push((k.as_str(), val.clone()));
    }
    fields(&pairs)
}

/// `models history --json`: `[{"model_id", "version", "created_at", "value", "std"}]`.
pub fn history_json(points: &[pb::HistoryPoint]) -> Value {
    Value::Array(
        points
            .iter()
            .map(|p| {
                json!({
                    "model_id": p.model_id,
                    "version": p.version,
                    "created_at": p.created_at,
                    "value": p.value,
                    "std": p.std,
                })
            })
            .collect(),
    )
}

/// A parameter's history as a table.
pub fn history_table(parameter: &str, points: &[pb::HistoryPoint]) -> String {
    if points.is_empty() {
        return format!("no versions with parameter {parameter}\n");
    }
    let rows: Vec<Vec<String>> = points
        .iter()
        .map(|p| {
            vec![
                p.version.to_string(),
                num(p.value),
                opt_num(p.std),
                p.model_id.clone(),
                p.created_at.clone(),
            ]
        })
        .collect();
    table(&["version", parameter, "std", "model", "created"], &rows)
}

/// `models compare --json`: `{"parameters": [{"name", "a", "b", "delta", "sigmas"}],
/// "metrics": {...}}` (`metrics` as the server computed it; null when it sent none).
pub fn compare_json(c: &pb::CompareModelsResponse) -> Value {
    let metrics = serde_json::from_str::<Value>(&c.metrics_json).unwrap_or(Value::Null);
    json!({
        "parameters": c.parameters.iter().map(|p| json!({
            "name": p.name,
            "a": p.a,
            "b": p.b,
            "delta": p.delta,
            "sigmas": p.sigmas,
        })).collect::<Vec<_>>(),
        "metrics": metrics,
    })
}

/// Two models' parameters side by side, and their metrics.
pub fn compare_table(a: &str, b: &str, c: &pb::CompareModelsResponse) -> String {
    let rows: Vec<Vec<String>> = c
        .parameters
        .iter()
        .map(|p| {
            vec![
                p.name.clone(),
                opt_num(p.a),
                opt_num(p.b),
                opt_num(p.delta),
                opt_num(p.sigmas),
            ]
        })
        .collect();
    let mut s = format!("A = {a}\nB = {b}\n\n");
    if rows.is_empty() {
        s.push_str("no parameters in common\n");
    } else {
        s.push_str(&table(&["parameter", "A", "B", "B - A", "sigmas"], &rows));
    }
    let metrics = serde_json::from_str::<Value>(&c.metrics_json).unwrap_or(Value::Null);
    let cell = |x: Option<&Value>| match x {
        Some(Value::Number(n)) => n.as_f64().map(num).unwrap_or_else(|| n.to_string()),
        Some(Value::Null) | None => "-".into(),
        Some(other) => other.to_string(),
    };
    // The server's shape: {"a": {"estimation": {key: value}, "validation": ...}, "b": ...}.
    let mut rows: Vec<Vec<String>> = Vec::new();
    for window in ["estimation", "validation"] {
        let side = |m: &str| metrics.get(m).and_then(|v| v.get(window)).cloned();
        let (ma, mb) = (side("a"), side("b"));
        let mut names: Vec<String> = Vec::new();
        for m in [&ma, &mb].into_iter().flatten() {
            if let Value::Object(map) = m {
                for k in map.keys() {
                    if !names.contains(k) {
                        names.push(k.clone());
                    }
                }
            }
        }
        for k in names {
            rows.push(vec![
                format!("{k} ({window})"),
                cell(ma.as_ref().and_then(|m| m.get(&k))),
                cell(mb.as_ref().and_then(|m| m.get(&k))),
            ]);
        }
    }
    if !rows.is_empty() {
        s.push('\n');
        s.push_str(&table(&["metric", "A", "B"], &rows));
    }
    s
}

fn parameter_json(p: &pb::Parameter) -> Value {
    json!({"name": p.name, "value": p.value, "std": p.std})
}

/// `fleet summary --json`: `{"name", "vehicles": [{"vehicle", "model_id", "version",
/// "parameters": [{"name", "value", "std"}], "drift"}], "parameters": [{"name", "mean", "std",
/// "count", "outliers"}]}`.
pub fn summary_json(s: &pb::FleetSummaryResponse) -> Value {
    json!({
        "name": s.name,
        "vehicles": s.vehicles.iter().map(|v| json!({
            "vehicle": v.vehicle,
            "model_id": v.model_id,
            "version": v.version,
            "parameters": v.parameters.iter().map(parameter_json).collect::<Vec<_>>(),
            "drift": v.drift,
        })).collect::<Vec<_>>(),
        "parameters": s.parameters.iter().map(|p| json!({
            "name": p.name,
            "mean": p.mean,
            "std": p.std,
            "count": p.count,
            "outliers": p.outliers,
        })).collect::<Vec<_>>(),
    })
}

/// The fleet's latest models of one name: a row per vehicle, then the statistics.
pub fn summary_table(s: &pb::FleetSummaryResponse) -> String {
    if s.vehicles.is_empty() {
        return format!("no vehicle has a `{}` model yet\n", s.name);
    }
    // Columns: the parameters in the order of the fleet statistics, then any others.
    let mut names: Vec<String> = s.parameters.iter().map(|p| p.name.clone()).collect();
    for v in &s.vehicles {
        for p in &v.parameters {
            if !names.contains(&p.name) {
                names.push(p.name.clone());
            }
        }
    }
    let mut headers = vec!["vehicle", "version"];
    headers.extend(names.iter().map(String::as_str));
    headers.extend(["sim fit %", "verdict", "drift"]);
    let rows: Vec<Vec<String>> = s
        .vehicles
        .iter()
        .map(|v| {
            let mut row = vec![v.vehicle.clone(), v.version.to_string()];
            let judged = (
                v.fit_percent_sim
                    .map_or_else(|| "-".into(), |f| format!("{f:.1}")),
                if v.verdict.is_empty() {
                    "-".to_string()
                } else {
                    v.verdict.clone()
                },
            );
            for n in &names {
                row.push(
                    v.parameters
                        .iter()
                        .find(|p| &p.name == n)
                        .map(|p| num(p.value))
                        .unwrap_or_else(|| "-".into()),
                );
            }
            row.push(judged.0);
            row.push(judged.1);
            row.push(if v.drift { "DRIFT" } else { "" }.into());
            row
        })
        .collect();
    let mut out = format!("model `{}`: latest version per vehicle\n", s.name);
    out.push_str(&table(&headers, &rows));
    if !s.parameters.is_empty() {
        let rows: Vec<Vec<String>> = s
            .parameters
            .iter()
            .map(|p| {
                vec![
                    p.name.clone(),
                    num(p.mean),
                    num(p.std),
                    p.count.to_string(),
                    if p.outliers.is_empty() {
                        "-".into()
                    } else {
                        p.outliers.join(", ")
                    },
                ]
            })
            .collect();
        out.push('\n');
        out.push_str(&table(
            &["parameter", "mean", "spread", "vehicles", "outliers"],
            &rows,
        ));
    }
    out
}

/// `fleet drift --json`: `[{"vehicle", "name", "parameter", "model_id", "version",
/// "previous", "current", "sigmas"}]`.
pub fn drift_json(drifts: &[pb::Drift]) -> Value {
    Value::Array(
        drifts
            .iter()
            .map(|d| {
                json!({
                    "vehicle": d.vehicle,
                    "name": d.name,
                    "parameter": d.parameter,
                    "model_id": d.model_id,
                    "version": d.version,
                    "previous": d.previous,
                    "current": d.current,
                    "sigmas": d.sigmas,
                })
            })
            .collect(),
    )
}

/// Drift flags as a table.
pub fn drift_table(drifts: &[pb::Drift]) -> String {
    if drifts.is_empty() {
        return "no drift: no new version moved a parameter beyond its uncertainty\n".into();
    }
    let rows: Vec<Vec<String>> = drifts
        .iter()
        .map(|d| {
            vec![
                d.vehicle.clone(),
                d.name.clone(),
                d.version.to_string(),
                d.parameter.clone(),
                num(d.previous),
                num(d.current),
                format!("{:.1}", d.sigmas),
                d.model_id.clone(),
            ]
        })
        .collect();
    table(
        &[
            "vehicle",
            "name",
            "version",
            "parameter",
            "previous",
            "current",
            "sigmas",
            "model",
        ],
        &rows,
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn keys(v: &Value) -> Vec<&str> {
        let mut k: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        k.sort_unstable();
        k
    }

    #[test]
    fn a_listed_job_has_exactly_the_design_keys_with_a_lowercase_state() {
        let job = pb::Job {
            job_id: "j1".into(),
            state: pb::JobState::Succeeded as i32,
            estimator: "arx".into(),
            log_id: "l1".into(),
            model_id: "m1".into(),
            attempts: 1,
            ..Default::default()
        };
        let v = job_json(&job);
        assert_eq!(
            keys(&v),
            [
                "attempts",
                "error",
                "estimator",
                "job_id",
                "log_id",
                "model_id",
                "state"
            ]
        );
        assert_eq!(v["state"], "succeeded");
        assert_eq!(v["model_id"], "m1");
        assert_eq!(v["error"], Value::Null);
        for (s, name) in [
            (pb::JobState::Queued, "queued"),
            (pb::JobState::Running, "running"),
            (pb::JobState::Failed, "failed"),
            (pb::JobState::Cancelled, "cancelled"),
        ] {
            assert_eq!(job_state_name(s as i32), name);
        }
        assert!(job_ended(pb::JobState::Cancelled as i32));
        assert!(!job_ended(pb::JobState::Running as i32));
    }

    #[test]
    fn a_listed_model_has_exactly_the_design_keys() {
        let m = pb::Model {
            model_id: "m1".into(),
            vehicle: "copter-1".into(),
            name: "roll".into(),
            version: 3,
            estimator: "arx".into(),
            created_at: "2026-01-01T00:00:00Z".into(),
            ..Default::default()
        };
        let v = model_json(&m);
        assert_eq!(
            keys(&v),
            [
                "created_at",
                "estimator",
                "model_id",
                "name",
                "vehicle",
                "version"
            ]
        );
        assert_eq!(v["version"], 3);
    }

    #[test]
    fn a_model_fit_json_is_the_report_plus_its_identity() {
        let m = pb::Model {
            model_id: "m1".into(),
            vehicle: "v".into(),
            name: "roll".into(),
            version: 1,
            job_id: "j1".into(),
            report_json:
                r#"{"estimator":"arx","estimator_version":1,"model":{"kind":"polynomial"}}"#.into(),
            ..Default::default()
        };
        let v = model_fit_json(&m).unwrap();
        assert_eq!(v["estimator"], "arx");
        assert_eq!(v["model"]["kind"], "polynomial");
        assert_eq!(v["job_id"], "j1");
        assert_eq!(v["model_id"], "m1");
        assert_eq!(v["vehicle"], "v");
        assert_eq!(v["name"], "roll");
        assert_eq!(v["version"], 1);
        let broken = pb::Model {
            report_json: "[1]".into(),
            ..m
        };
        assert!(
            model_fit_json(&broken)
                .unwrap_err()
                .to_string()
                .contains("m1")
        );
    }

    #[test]
    fn an_upload_line_has_exactly_the_design_keys() {
        let v = upload_json(&pb::UploadLogResponse {
            log_id: "l".into(),
            sha256: "ab".into(),
            bytes: 3,
            already_stored: true,
        });
        assert_eq!(keys(&v), ["already_stored", "bytes", "log_id", "sha256"]);
        assert_eq!(v["already_stored"], true);
    }

    #[test]
    fn a_comparison_table_shows_parameters_and_both_windows_metrics() {
        let c = pb::CompareModelsResponse {
            parameters: vec![
                pb::ParameterDelta {
                    name: "a1".into(),
                    a: Some(-1.2),
                    b: Some(-1.0),
                    delta: Some(0.2),
                    sigmas: Some(4.0),
                },
                pb::ParameterDelta {
                    name: "c1".into(),
                    a: Some(0.5),
                    b: None,
                    delta: None,
                    sigmas: None,
                },
            ],
            metrics_json: r#"{"a":{"model_id":"A","estimation":{"fit_percent":74.5},"validation":null},
                              "b":{"model_id":"B","estimation":{"fit_percent":70.25},"validation":{"fit_percent":60.0}}}"#
                .into(),
        };
        let t = compare_table("A", "B", &c);
        assert!(
            t.contains("a1         -1.200000  -1.000000  0.200000  4.000000"),
            "{t}"
        );
        assert!(
            t.contains("c1         0.500000   -          -         -"),
            "{t}"
        );
        assert!(
            t.contains("fit_percent (estimation)  74.500000  70.250000"),
            "{t}"
        );
        assert!(
            t.contains("fit_percent (validation)  -          60.000000"),
            "{t}"
        );
        let v = compare_json(&c);
        assert_eq!(v["parameters"][1]["b"], Value::Null);
        assert_eq!(v["metrics"]["b"]["validation"]["fit_percent"], 60.0);
    }

    #[test]
    fn tables_align_columns_to_the_widest_cell() {
        let t = table(
            &["a", "long header"],
            &[
                vec!["wide cell".into(), "x".into()],
                vec!["y".into(), "z".into()],
            ],
        );
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "a          long header");
        assert_eq!(lines[1], "wide cell  x");
        assert_eq!(lines[2], "y          z");
    }
}
