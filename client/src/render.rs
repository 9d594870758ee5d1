//! Human-readable tables of fit reports and channel listings.

use std::fmt::Write;

use serde_json::json;
use sysid_core::{FitReport, FlightLog, Model};

/// The `channels --json` shape of DESIGN.md.
pub fn channels_json(log: &FlightLog) -> serde_json::Value {
    let channels: Vec<serde_json::Value> = log
        .channels
        .iter()
        .map(|c| {
            json!({
                "name": c.name,
                "samples": c.len(),
                "rate_hz": c.rate_hz(),
                "unit": c.unit,
                "start": c.time.first(),
                "end": c.time.last(),
            })
        })
        .collect();
    json!({
        "format": log.format,
        "metadata": log.metadata,
        "warnings": log.warnings,
        "channels": channels,
    })
}

fn num(v: f64) -> String {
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

fn vec_str(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| num(*x)).collect();
    format!("[{}]", items.join(", "))
}

/// A table of a log's channels and metadata.
pub fn channels_table(log: &FlightLog) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "format: {}", log.format);
    let md = &log.metadata;
    if let Some(v) = &md.vehicle {
        let _ = writeln!(s, "vehicle: {v}");
    }
    if let Some(t) = &md.start_time {
        let _ = writeln!(s, "start time: {t}");
    }
    for (k, v) in &md.info {
        let _ = writeln!(s, "{k}: {v}");
    }
    if !md.parameters.is_empty() {
        let _ = writeln!(s, "parameters: {}", md.parameters.len());
    }
    for m in &md.modes {
        let _ = writeln!(s, "mode {} {:.3}..{:.3} s", m.mode, m.start, m.end);
    }
    for w in &log.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    let width = log
        .channels
        .iter()
        .map(|c| c.name.len())
        .max()
        .unwrap_or(4)
        .max(7);
    let _ = writeln!(
        s,
        "{:<width$}  {:>9}  {:>10}  {:>10}  {:>12}  {:>12}",
        "channel", "samples", "rate (Hz)", "unit", "start (s)", "end (s)"
    );
    for c in &log.channels {
        let _ = writeln!(
            s,
            "{:<width$}  {:>9}  {:>10}  {:>10}  {:>12}  {:>12}",
            c.name,
            c.len(),
            c.rate_hz().map(|r| format!("{r:.2}")).unwrap_or("-".into()),
            c.unit.as_deref().unwrap_or("-"),
            c.time
                .first()
                .map(|t| format!("{t:.3}"))
                .unwrap_or("-".into()),
            c.time
                .last()
                .map(|t| format!("{t:.3}"))
                .unwrap_or("-".into()),
        );
    }
    s
}

/// A readable summary of a fit: model, parameters with standard errors, metrics, poles and
/// residual-test verdicts.
pub fn fit_table(r: &FitReport) -> String {
    let mut s = String::new();
    let d = &r.data;
    let _ = writeln!(
        s,
        "{} v{}: {} <- {} | {} samples, Ts = {} s, {:.3}..{:.3} s",
        r.estimator,
        r.estimator_version,
        d.output,
        d.inputs.join(", "),
        d.samples,
        num(d.sample_time),
        d.start,
        d.end
    );
    if let Some(v) = &d.validation {
        let _ = writeln!(
            s,
            "validation: {} samples, {:.3}..{:.3} s",
            v.samples, v.start, v.end
        );
    }
    if let Some(reference) = &d.reference {
        let _ = writeln!(s, "reference (closed loop): {reference}");
    }
    if let Some(q) = &r.quality {
        let judged = if r.metrics.validation.is_some() {
            "validation"
        } else {
            "estimation"
        };
        let fit = r
            .metrics
            .validation
            .as_ref()
            .unwrap_or(&r.metrics.estimation)
            .fit_percent_sim;
        let _ = writeln!(
            s,
            "verdict: {} ({judged} simulation fit {})",
            q.verdict.as_str().to_uppercase(),
            fit.map(|f| format!("{f:.1} %"))
                .unwrap_or_else(|| "-".into())
        );
        for reason in &q.reasons {
            let _ = writeln!(s, "  {}: {}", reason.code, reason.message);
        }
    }
    match &r.model {
        Model::Polynomial(p) if p.a.len() > 1 && p.a == p.c => {
            // Output error, stored as A = C = F.
            let _ = writeln!(
                s,
                "model: output error y = B(q)/F(q) u + e, nk = {:?}",
                p.nk
            );
            let _ = writeln!(s, "  F = {}", vec_str(&p.a));
            for (i, b) in p.b.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "  B[{}] = {}",
                    d.inputs.get(i).map(String::as_str).unwrap_or("?"),
                    vec_str(b)
                );
            }
        }
        Model::Polynomial(p) => {
            let _ = writeln!(
                s,
                "model: polynomial A(q) y = B(q) u + C(q) e, nk = {:?}",
                p.nk
            );
            let _ = writeln!(s, "  A = {}", vec_str(&p.a));
            for (i, b) in p.b.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "  B[{}] = {}",
                    d.inputs.get(i).map(String::as_str).unwrap_or("?"),
                    vec_str(b)
                );
            }
            if p.c.len() > 1 {
                let _ = writeln!(s, "  C = {}", vec_str(&p.c));
            }
        }
        Model::TransferFunction(tf) => {
            let _ = writeln!(s, "model: transfer function, delay {} s", num(tf.delay));
            for n in &tf.num {
                let _ = writeln!(s, "  num = {}", vec_str(n));
            }
            let _ = writeln!(s, "  den = {}", vec_str(&tf.den));
        }
        Model::Physical(p) => {
            let _ = writeln!(s, "model: {} template, {}", p.template, p.equation);
        }
        Model::FrequencyResponse(f) => {
            let _ = writeln!(s, "model: frequency response at {} frequencies", f.w.len());
        }
    }
    let _ = writeln!(s, "\n{:<16} {:>14} {:>14}", "parameter", "value", "std");
    for p in &r.parameters {
        let _ = writeln!(
            s,
            "{:<16} {:>14} {:>14}",
            p.name,
            num(p.value),
            p.std.map(num).unwrap_or("-".into())
        );
    }
    let _ = writeln!(
        s,
        "\n{:<16} {:>14} {:>14}",
        "metric", "estimation", "validation"
    );
    let est = &r.metrics.estimation;
    let val = r.metrics.validation.as_ref();
    let row = |s: &mut String, name: &str, e: Option<f64>, v: Option<f64>| {
        let _ = writeln!(
            s,
            "{:<16} {:>14} {:>14}",
            name,
            e.filter(|x| x.is_finite()).map(num).unwrap_or("-".into()),
            v.filter(|x| x.is_finite()).map(num).unwrap_or("-".into())
        );
    };
    row(
        &mut s,
        "fit % (pred)",
        Some(est.fit_percent),
        val.map(|v| v.fit_percent),
    );
    row(
        &mut s,
        "fit % (sim)",
        est.fit_percent_sim,
        val.and_then(|v| v.fit_percent_sim),
    );
    row(
        &mut s,
        "baseline (pred)",
        est.baseline_fit_percent,
        val.and_then(|v| v.baseline_fit_percent),
    );
    row(
        &mut s,
        "baseline (sim)",
        est.baseline_fit_percent_sim,
        val.and_then(|v| v.baseline_fit_percent_sim),
    );
    row(&mut s, "skill (pred)", est.skill, val.and_then(|v| v.skill));
    row(
        &mut s,
        "skill (sim)",
        est.skill_sim,
        val.and_then(|v| v.skill_sim),
    );
    row(&mut s, "r2 (J_MCC)", Some(est.r2), val.map(|v| v.r2));
    row(&mut s, "sse", Some(est.sse), val.map(|v| v.sse));
    row(&mut s, "mse", Some(est.mse), val.map(|v| v.mse));
    row(&mut s, "aic", Some(est.aic), val.map(|v| v.aic));
    row(&mut s, "fpe", Some(est.fpe), val.map(|v| v.fpe));
    row(&mut s, "bic", Some(est.bic), val.map(|v| v.bic));
    row(&mut s, "j_rms", est.j_rms, val.and_then(|v| v.j_rms));
    row(&mut s, "tic", est.tic, val.and_then(|v| v.tic));
    for (k, v) in &est.extra {
        let _ = writeln!(s, "{k:<16} {:>14}", v.to_string().trim_matches('"'));
    }
    for (name, m) in [("estimation", Some(est)), ("validation", val)] {
        if let Some(note) = m.and_then(|m| m.simulation.as_ref()) {
            let _ = writeln!(s, "simulation ({name}): {note}");
        }
    }
    let diag = &r.diagnostics;
    if !diag.poles.is_empty() {
        let _ = writeln!(
            s,
            "\n{:<28} {:>10} {:>12} {:>10}",
            "pole", "|p|", "wn (rad/s)", "zeta"
        );
        for p in &diag.poles {
            let _ = writeln!(
                s,
                "{:<28} {:>10} {:>12} {:>10}",
                format!(
                    "{} {} {}j",
                    num(p.re),
                    if p.im < 0.0 { "-" } else { "+" },
                    num(p.im.abs())
                ),
                num(p.abs()),
                p.wn.map(num).unwrap_or("-".into()),
                p.zeta.map(num).unwrap_or("-".into())
            );
        }
        if diag.unstable {
            let _ = writeln!(
                s,
                "the model is UNSTABLE (a pole outside the stability region)"
            );
        }
    }
    if let Some(res) = &r.residuals {
        let _ = writeln!(
            s,
            "\nresidual whiteness: {} (Ljung-Box Q = {:.1}, 95 % limit {:.1}; {} of {} lags outside +-{:.4})",
            if res.autocorr_ok { "pass" } else { "FAIL" },
            res.ljung_box_q,
            res.ljung_box_limit,
            res.autocorr_exceed,
            res.max_lag,
            res.bound_95
        );
        let _ = writeln!(
            s,
            "residual/input independence: {} (statistic {} vs 95 % limit {:.1})",
            if res.crosscorr_ok { "pass" } else { "FAIL" },
            res.crosscorr_stat
                .iter()
                .map(|v| format!("{v:.1}"))
                .collect::<Vec<_>>()
                .join(", "),
            res.crosscorr_limit
        );
    }
    if let (Some(c), Some(i)) = (diag.converged, diag.iterations) {
        let _ = writeln!(s, "converged: {c} after {i} iterations");
    }
    if let Some(c) = diag.condition_number {
        let _ = writeln!(s, "condition number: {}", num(c));
    }
    for w in &diag.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}
