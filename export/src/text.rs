//! The text generators: one function per format over one context.
//!
//! Every name that reaches the output (channel expressions, parameter names, template names)
//! came from a user: in comments control characters become spaces so a name cannot end a
//! comment line and start code; in string literals quotes are escaped; identifiers are
//! rebuilt from `[A-Za-z0-9_]`.

use std::fmt::Write as _;

use sysid_core::{FitReport, Model};

use crate::response::{self, C64};
use crate::{Domain, ExportError};

/// Points of the CSV frequency grid.
pub(crate) const CSV_POINTS: usize = 200;

pub(crate) struct Ctx<'a> {
    pub report: &'a FitReport,
    /// The model to write (converted when asked).
    pub model: &'a Model,
    pub notes: &'a [String],
    /// Set when the model was converted into another domain or sample time.
    pub converted_to: Option<Domain>,
}

/// Shortest round-trip form of a finite number (`0.1`, `1.0`, `1e-7`).
pub(crate) fn num(v: f64) -> String {
    format!("{v:?}")
}

fn no_control(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_control() || c == '\u{2028}' || c == '\u{2029}' {
                ' '
            } else {
                c
            }
        })
        .collect()
}

/// A valid MATLAB/Python identifier built from `s`: other characters become `_`, a leading
/// digit or underscore gets an `x` in front, at most 60 characters.
pub(crate) fn identifier(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c);
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    let trimmed = out.trim_end_matches('_');
    let mut out = if trimmed.is_empty() {
        "model".to_string()
    } else {
        trimmed.to_string()
    };
    if !out.starts_with(|c: char| c.is_ascii_alphabetic()) {
        out.insert(0, 'x');
    }
    out.truncate(60);
    out
}

fn matlab_str(s: &str) -> String {
    format!("'{}'", no_control(s).replace('\'', "''"))
}

fn python_str(s: &str) -> String {
    // A JSON string is a valid Python string literal (same escapes); serialising a str cannot
    // fail.
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into())
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn check_finite(what: &str, v: &[f64]) -> Result<(), ExportError> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(ExportError::BadModel(format!(
            "the model's {what} has a non-finite coefficient ({x}): nothing sensible can be \
             exported; refit the model"
        ))),
        None => Ok(()),
    }
}

fn check_model(model: &Model) -> Result<(), ExportError> {
    match model {
        Model::Polynomial(p) => {
            check_finite("A", &p.a)?;
            check_finite("C", &p.c)?;
            for b in &p.b {
                check_finite("B", b)?;
            }
            check_finite("sample time", &[p.sample_time])
        }
        Model::TransferFunction(tf) => {
            check_finite("denominator", &tf.den)?;
            check_finite("delay", &[tf.delay])?;
            tf.num.iter().try_for_each(|n| check_finite("numerator", n))
        }
        Model::Physical(ph) => {
            let v: Vec<f64> = ph.values.values().copied().collect();
            check_finite("parameters", &v)?;
            check_finite("denominator", &ph.dynamics.den)?;
            ph.dynamics
                .num
                .iter()
                .try_for_each(|n| check_finite("numerator", n))
        }
        Model::FrequencyResponse(fr) => {
            check_finite("frequencies", &fr.w)?;
            check_finite("magnitude", &fr.mag_db)?;
            check_finite("phase", &fr.phase_deg)
        }
    }
}

/// Header lines (without comment markers).
fn header(ctx: &Ctx<'_>) -> Vec<String> {
    let r = ctx.report;
    let mut h = vec![
        "sysid model export".to_string(),
        format!(
            "estimator {} v{}; output {}; inputs {}",
            r.estimator,
            r.estimator_version,
            r.data.output,
            r.data.inputs.join(", ")
        ),
        format!(
            "data: {} samples at {} s, {} s to {} s",
            r.data.samples,
            num(r.data.sample_time),
            num(r.data.start),
            num(r.data.end)
        ),
    ];
    let m = &r.metrics.estimation;
    if m.fit_percent.is_finite() && m.samples > 0 {
        let mut line = format!("estimation fit: {:.1} % one-step", m.fit_percent);
        if let Some(s) = m.fit_percent_sim.filter(|s| s.is_finite()) {
            let _ = write!(line, ", {s:.1} % simulated");
        }
        h.push(line);
    }
    if let Some(d) = ctx.converted_to {
        h.push(format!(
            "converted to {} time from the fitted {} model:",
            d.name(),
            kind_name(&r.model)
        ));
        for n in ctx.notes {
            h.push(format!("  {n}"));
        }
    }
    h.into_iter().map(|l| no_control(&l)).collect()
}

fn kind_name(m: &Model) -> &'static str {
    match m {
        Model::Polynomial(_) => "polynomial",
        Model::TransferFunction(_) => "transfer_function",
        Model::Physical(_) => "physical",
        Model::FrequencyResponse(_) => "frequency_response",
    }
}

/// Parameter lines `name = value (std s)`, labelled as the original model's when converted.
fn parameter_lines(ctx: &Ctx<'_>) -> Vec<String> {
    let mut out = Vec::new();
    if ctx.report.parameters.is_empty() {
        return out;
    }
    out.push(if ctx.converted_to.is_some() {
        "parameters of the fitted (unconverted) model:".to_string()
    } else {
        "parameters (value, standard error):".to_string()
    });
    for p in &ctx.report.parameters {
        let std = p.std.map(num).unwrap_or_else(|| "-".into());
        out.push(no_control(&format!(
            "  {} = {} (std {std})",
            p.name,
            num(p.value)
        )));
    }
    out
}

fn std_of(ctx: &Ctx<'_>, name: &str) -> Option<f64> {
    ctx.report
        .parameters
        .iter()
        .find(|p| p.name == name)
        .and_then(|p| p.std)
}

/// `B(q^-1)` and `A(q^-1)` as descending powers of z: both padded with trailing zeros to one
/// length (multiplying by `z^(L-1)`).
fn z_descending(b: &[f64], a: &[f64], len: usize) -> (Vec<f64>, Vec<f64>) {
    let pad = |v: &[f64]| {
        let mut v = v.to_vec();
        v.resize(len, 0.0);
        v
    };
    (pad(b), pad(a))
}

// ---------------------------------------------------------------- JSON

pub(crate) fn json(ctx: &Ctx<'_>) -> Result<String, ExportError> {
    let r = ctx.report;
    let conversion = ctx.converted_to.map(|d| {
        serde_json::json!({
            "to": d.name(),
            "method": "zoh",
            "sample_time": match ctx.model { Model::Polynomial(p) => Some(p.sample_time), _ => None },
            "notes": ctx.notes,
        })
    });
    let mut v = serde_json::json!({
        "format": "sysid-model",
        "estimator": r.estimator,
        "estimator_version": r.estimator_version,
        "inputs": r.data.inputs,
        "output": r.data.output,
        "sample_time": r.data.sample_time,
        "model": ctx.model,
        "parameters": r.parameters,
        "conversion": conversion,
    });
    if ctx.converted_to.is_some()
        && let serde_json::Value::Object(o) = &mut v
    {
        o.insert(
            "fitted_model".into(),
            serde_json::to_value(&r.model).map_err(|e| ExportError::Numerical(e.to_string()))?,
        );
    }
    let mut s =
        serde_json::to_string_pretty(&v).map_err(|e| ExportError::Numerical(e.to_string()))?;
    s.push('\n');
    Ok(s)
}

// ---------------------------------------------------------------- MATLAB

fn m_vec(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| num(*x)).collect();
    format!("[{}]", parts.join(" "))
}

fn m_cell_or_vec(vs: &[Vec<f64>]) -> String {
    if vs.len() == 1 {
        m_vec(&vs[0])
    } else {
        let parts: Vec<String> = vs.iter().map(|v| m_vec(v)).collect();
        format!("{{{}}}", parts.join(", "))
    }
}

fn m_names(ctx: &Ctx<'_>) -> (String, String) {
    let inputs: Vec<String> = ctx
        .report
        .data
        .inputs
        .iter()
        .map(|s| matlab_str(s))
        .collect();
    (
        format!("{{{}}}", inputs.join(", ")),
        matlab_str(&ctx.report.data.output),
    )
}

pub(crate) fn matlab(ctx: &Ctx<'_>) -> Result<String, ExportError> {
    check_model(ctx.model)?;
    let mut s = String::new();
    for l in header(ctx) {
        let _ = writeln!(s, "% {l}");
    }
    for l in parameter_lines(ctx) {
        let _ = writeln!(s, "% {l}");
    }
    s.push('\n');
    let (inames, oname) = m_names(ctx);
    let nu = response::n_inputs(ctx.model);
    match ctx.model {
        Model::Polynomial(p) => {
            let nk: Vec<String> = p.nk.iter().map(|k| k.to_string()).collect();
            let _ = writeln!(
                s,
                "% Discrete polynomial model, MATLAB's idpoly convention:\n\
                 %   A(q) y(t) = B(q) u(t) + C(q) e(t), B padded with nk = [{}] leading zeros\n\
                 %   (the delay is in B: no InputDelay).",
                nk.join(" ")
            );
            let _ = writeln!(s, "Ts = {};", num(p.sample_time));
            let _ = writeln!(s, "A = {};", m_vec(&p.a));
            let _ = writeln!(s, "B = {};", m_cell_or_vec(&p.b));
            let _ = writeln!(s, "C = {};", m_vec(&p.c));
            let mse = ctx.report.metrics.estimation.mse;
            if ctx.converted_to.is_none() && mse.is_finite() && mse > 0.0 {
                let _ = writeln!(
                    s,
                    "NoiseVariance = {}; % one-step prediction error variance on the estimation window",
                    num(mse)
                );
            } else {
                let _ = writeln!(s, "NoiseVariance = 1; % unknown (converted model)");
            }
            let _ = writeln!(s, "% System Identification Toolbox:");
            let _ = writeln!(
                s,
                "sys = idpoly(A, B, C, 1, 1, NoiseVariance, Ts, 'InputName', {inames}, 'OutputName', {oname});"
            );
            let _ = writeln!(
                s,
                "% Control System Toolbox only (the input-output part B/A, in powers of z^-1):"
            );
            if nu == 1 {
                let _ = writeln!(s, "G = filt(B, A, Ts);");
            } else {
                let _ = writeln!(s, "G = filt(B, repmat({{A}}, 1, {nu}), Ts);");
            }
            let _ = writeln!(s, "G.InputName = {inames};\nG.OutputName = {oname};");
        }
        Model::TransferFunction(tf) => {
            let _ = writeln!(
                s,
                "% Continuous transfer function, descending powers of s, with an input delay (s)."
            );
            write_m_tf(&mut s, &tf.num, &tf.den, tf.delay, &inames, &oname);
        }
        Model::Physical(ph) => {
            let _ = writeln!(
                s,
                "% Physical model {}: {}",
                no_control(&ph.template),
                no_control(&ph.equation)
            );
            let _ = writeln!(
                s,
                "params = struct();\nparams_std = struct(); % NaN: no standard error"
            );
            for (name, v) in &ph.values {
                let id = identifier(name);
                let note = if &id == name {
                    String::new()
                } else {
                    format!(" % {}", no_control(name))
                };
                let std = std_of(ctx, name).map(num).unwrap_or_else(|| "NaN".into());
                let _ = writeln!(s, "params.{id} = {};{note}", num(*v));
                let _ = writeln!(s, "params_std.{id} = {std};{note}");
            }
            let _ = writeln!(
                s,
                "% Its linear dynamics; the constant forcing term enters the differential \
                 equation as a constant input."
            );
            let _ = writeln!(s, "forcing = {};", num(ph.forcing));
            write_m_tf(
                &mut s,
                &ph.dynamics.num,
                &ph.dynamics.den,
                ph.dynamics.delay,
                &inames,
                &oname,
            );
        }
        Model::FrequencyResponse(fr) => {
            let _ = writeln!(s, "% Measured frequency response.");
            let _ = writeln!(s, "w = {}; % rad/s", m_vec(&fr.w));
            let _ = writeln!(s, "mag_db = {};", m_vec(&fr.mag_db));
            let _ = writeln!(s, "phase_deg = {};", m_vec(&fr.phase_deg));
            let _ = writeln!(s, "coherence = {};", m_vec(&fr.coherence));
            let _ = writeln!(
                s,
                "G = frd(10.^(mag_db/20) .* exp(1i*phase_deg*pi/180), w, 'FrequencyUnit', 'rad/s');"
            );
            let _ = writeln!(s, "G.InputName = {inames};\nG.OutputName = {oname};");
        }
    }
    Ok(s)
}

fn write_m_tf(
    s: &mut String,
    num_: &[Vec<f64>],
    den: &[f64],
    delay: f64,
    inames: &str,
    oname: &str,
) {
    let nu = num_.len();
    let _ = writeln!(s, "num = {};", m_cell_or_vec(num_));
    let _ = writeln!(s, "den = {};", m_vec(den));
    let _ = writeln!(s, "InputDelay = {}; % s", num(delay));
    if nu == 1 {
        let _ = writeln!(
            s,
            "G = tf(num, den, 'InputDelay', InputDelay, 'InputName', {inames}, 'OutputName', {oname});"
        );
    } else {
        let _ = writeln!(
            s,
            "G = tf(num, repmat({{den}}, 1, {nu}), 'InputDelay', repmat(InputDelay, {nu}, 1), \
             'InputName', {inames}, 'OutputName', {oname});"
        );
    }
}

// ---------------------------------------------------------------- Python

fn py_vec(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| num(*x)).collect();
    format!("[{}]", parts.join(", "))
}

fn py_names(ctx: &Ctx<'_>) -> (String, String) {
    let inputs: Vec<String> = ctx
        .report
        .data
        .inputs
        .iter()
        .map(|s| python_str(s))
        .collect();
    (
        format!("[{}]", inputs.join(", ")),
        python_str(&ctx.report.data.output),
    )
}

fn py_tf_call(nu: usize, dt: Option<f64>) -> String {
    let dt = dt.map(|t| format!(", {}", num(t))).unwrap_or_default();
    if nu == 1 {
        format!("control.tf(num, den{dt}, inputs=inputs, outputs=[output])")
    } else {
        // MISO: one output row of per-input numerators and denominators.
        format!("control.tf([num], [den]{dt}, inputs=inputs, outputs=[output])")
    }
}

pub(crate) fn python(ctx: &Ctx<'_>) -> Result<String, ExportError> {
    check_model(ctx.model)?;
    let mut s = String::new();
    let _ = writeln!(s, "\"\"\"sysid model export for python-control.\n");
    for l in header(ctx) {
        let _ = writeln!(s, "{}", l.replace('\\', "/").replace("\"\"\"", "'''"));
    }
    for l in parameter_lines(ctx) {
        let _ = writeln!(s, "{}", l.replace('\\', "/").replace("\"\"\"", "'''"));
    }
    let _ = writeln!(s, "\"\"\"\n");
    let (inames, oname) = py_names(ctx);
    let nu = response::n_inputs(ctx.model);
    if let Model::FrequencyResponse(_) = ctx.model {
        let _ = writeln!(s, "import numpy as np");
    }
    let _ = writeln!(s, "import control\n");
    let _ = writeln!(s, "inputs = {inames}\noutput = {oname}");
    match ctx.model {
        Model::Polynomial(p) => {
            let _ = writeln!(
                s,
                "# Discrete polynomial model, MATLAB's idpoly convention:\n\
                 #   A(q) y(t) = B(q) u(t) + C(q) e(t), B padded with the delay's leading zeros."
            );
            let _ = writeln!(s, "Ts = {}", num(p.sample_time));
            let _ = writeln!(s, "A = {}", py_vec(&p.a));
            if nu == 1 {
                let _ = writeln!(s, "B = {}", py_vec(&p.b[0]));
            } else {
                let bs: Vec<String> = p.b.iter().map(|b| py_vec(b)).collect();
                let _ = writeln!(s, "B = [{}]  # one per input", bs.join(", "));
            }
            let _ = writeln!(s, "C = {}  # noise model, not part of G", py_vec(&p.c));
            let len =
                p.b.iter()
                    .map(Vec::len)
                    .chain(std::iter::once(p.a.len()))
                    .max()
                    .unwrap_or(1);
            let _ = writeln!(
                s,
                "# B/A in descending powers of z: both padded with trailing zeros to one length."
            );
            let pairs: Vec<(Vec<f64>, Vec<f64>)> =
                p.b.iter().map(|b| z_descending(b, &p.a, len)).collect();
            if nu == 1 {
                let _ = writeln!(s, "num = {}", py_vec(&pairs[0].0));
                let _ = writeln!(s, "den = {}", py_vec(&pairs[0].1));
            } else {
                let ns: Vec<String> = pairs.iter().map(|(n, _)| py_vec(n)).collect();
                let ds: Vec<String> = pairs.iter().map(|(_, d)| py_vec(d)).collect();
                let _ = writeln!(s, "num = [{}]", ns.join(", "));
                let _ = writeln!(s, "den = [{}]", ds.join(", "));
            }
            let _ = writeln!(s, "G = {}", py_tf_call(nu, Some(p.sample_time)));
            if nu == 1 {
                let _ = writeln!(s, "G_ss = control.tf2ss(G)");
            }
        }
        Model::TransferFunction(tf) => {
            let _ = writeln!(
                s,
                "# Continuous transfer function, descending powers of s, with an input delay."
            );
            write_py_tf(&mut s, &tf.num, &tf.den, tf.delay);
        }
        Model::Physical(ph) => {
            let _ = writeln!(
                s,
                "# Physical model {}: {}",
                no_control(&ph.template),
                no_control(&ph.equation)
            );
            let vals: Vec<String> = ph
                .values
                .iter()
                .map(|(k, v)| format!("{}: {}", python_str(k), num(*v)))
                .collect();
            let stds: Vec<String> = ph
                .values
                .keys()
                .map(|k| {
                    format!(
                        "{}: {}",
                        python_str(k),
                        std_of(ctx, k).map(num).unwrap_or_else(|| "None".into())
                    )
                })
                .collect();
            let _ = writeln!(s, "params = {{{}}}", vals.join(", "));
            let _ = writeln!(
                s,
                "params_std = {{{}}}  # None: no standard error",
                stds.join(", ")
            );
            let _ = writeln!(
                s,
                "# Its linear dynamics; the constant forcing term enters the differential equation\n\
                 # as a constant input."
            );
            let _ = writeln!(s, "forcing = {}", num(ph.forcing));
            write_py_tf(
                &mut s,
                &ph.dynamics.num,
                &ph.dynamics.den,
                ph.dynamics.delay,
            );
        }
        Model::FrequencyResponse(fr) => {
            let _ = writeln!(s, "# Measured frequency response.");
            let _ = writeln!(s, "w = np.array({})  # rad/s", py_vec(&fr.w));
            let _ = writeln!(s, "mag_db = np.array({})", py_vec(&fr.mag_db));
            let _ = writeln!(s, "phase_deg = np.array({})", py_vec(&fr.phase_deg));
            let _ = writeln!(s, "coherence = np.array({})", py_vec(&fr.coherence));
            let _ = writeln!(
                s,
                "G = control.frd(10 ** (mag_db / 20) * np.exp(1j * np.deg2rad(phase_deg)), w)"
            );
        }
    }
    Ok(s)
}

fn write_py_tf(s: &mut String, nums: &[Vec<f64>], den: &[f64], delay: f64) {
    if nums.len() == 1 {
        let _ = writeln!(s, "num = {}", py_vec(&nums[0]));
        let _ = writeln!(s, "den = {}", py_vec(den));
    } else {
        let ns: Vec<String> = nums.iter().map(|n| py_vec(n)).collect();
        let ds: Vec<String> = nums.iter().map(|_| py_vec(den)).collect();
        let _ = writeln!(s, "num = [{}]  # one per input", ns.join(", "));
        let _ = writeln!(s, "den = [{}]", ds.join(", "));
    }
    let _ = writeln!(s, "delay = {}  # s, input delay", num(delay));
    let _ = writeln!(s, "G = {}", py_tf_call(nums.len(), None));
    let _ = writeln!(
        s,
        "# python-control has no pure delay; with a Pade approximant of it:\n\
         # G = G * control.tf(*control.pade(delay, 5))"
    );
    if nums.len() == 1 {
        let _ = writeln!(s, "G_ss = control.tf2ss(G)");
    }
}

// ---------------------------------------------------------------- CSV

pub(crate) fn csv(ctx: &Ctx<'_>) -> Result<String, ExportError> {
    check_model(ctx.model)?;
    let mut s = String::new();
    match ctx.model {
        Model::Physical(ph) => {
            s.push_str("name,value,std\n");
            for (name, v) in &ph.values {
                let std = std_of(ctx, name).map(num).unwrap_or_default();
                let _ = writeln!(s, "{},{},{std}", csv_field(name), num(*v));
            }
        }
        Model::FrequencyResponse(fr) => {
            s.push_str("input,w_rad_s,magnitude,mag_db,phase_deg,coherence\n");
            let input = csv_field(ctx.report.data.inputs.first().map_or("u1", String::as_str));
            for (k, w) in fr.w.iter().enumerate() {
                let db = fr.mag_db.get(k).copied().unwrap_or(f64::NAN);
                let _ = writeln!(
                    s,
                    "{input},{},{},{},{},{}",
                    num(*w),
                    num(10f64.powf(db / 20.0)),
                    num(db),
                    num(fr.phase_deg.get(k).copied().unwrap_or(f64::NAN)),
                    num(fr.coherence.get(k).copied().unwrap_or(f64::NAN)),
                );
            }
        }
        model => {
            s.push_str("input,w_rad_s,magnitude,mag_db,phase_deg\n");
            let w = response::log_grid(model, CSV_POINTS);
            let hs: Vec<Vec<C64>> = response::responses(model, &w)?;
            for (i, h) in hs.iter().enumerate() {
                let name = ctx
                    .report
                    .data
                    .inputs
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("u{}", i + 1));
                let name = csv_field(&name);
                let (db, ph) = response::bode(h);
                for k in 0..w.len() {
                    let _ = writeln!(
                        s,
                        "{name},{},{},{},{}",
                        num(w[k]),
                        num(h[k].norm()),
                        num(db[k]),
                        num(ph[k])
                    );
                }
            }
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifiers_are_valid_for_matlab_and_python() {
        assert_eq!(identifier("sysid_arx_IMU/GyrX"), "sysid_arx_IMU_GyrX");
        assert_eq!(identifier("3x"), "x3x");
        assert_eq!(identifier("__"), "model");
        assert_eq!(identifier("b3[u2]"), "b3_u2");
    }

    #[test]
    fn names_cannot_break_out_of_comments_or_strings() {
        assert_eq!(matlab_str("a'b\nc"), "'a''b c'");
        assert_eq!(python_str("a\"b\nc"), "\"a\\\"b\\nc\"");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
    }

    #[test]
    fn numbers_round_trip_exactly() {
        for v in [0.1, 1.0, 1e-7, -1.6889547224140742, 1e300, 5e-324] {
            assert_eq!(num(v).parse::<f64>().unwrap_or(f64::NAN), v);
        }
        assert_eq!(num(1.0), "1.0");
    }
}
