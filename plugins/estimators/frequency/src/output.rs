//! The `freq` fit as core's `FittedModel`: the model, the NAVFIT and band metrics in
//! `diagnostics.extra["metrics"]` (moved to `metrics.estimation` by `sysid_core::FitReport`),
//! the findings, and the plot-ready responses.

use std::collections::BTreeMap;

use serde_json::json;
use sysid_core::{Diagnostics, FittedModel, Model};

use crate::estimator::{FittedFreq, ID, ResponseSeries, VERSION, input_tag};
use crate::measure::Measured;
use crate::navfit::Problem;

fn finite(v: &[f64]) -> Vec<f64> {
    v.iter()
        .map(|x| if x.is_finite() { *x } else { 0.0 })
        .collect()
}

impl FittedFreq {
    /// The core representation: a `transfer_function` model; in `metrics.estimation` the
    /// NAVFIT `cost`, `cost_verdict`, `coherence_mean`, the band (`fit_band_min`,
    /// `fit_band_max` in rad/s, `band_source`: `coherence`, `given` or `mixed`, and
    /// `coherent_band_min`/`coherent_band_max` when the low end was raised past the feedback
    /// signature) and `response_method` (`input_output` or `reference_ratio`, with
    /// `reference`); the findings in `diagnostics.findings`; `series.frequency_response`
    /// (first input; further inputs as `frequency_response_u2`, ...).
    pub fn into_fitted_model(self) -> FittedModel {
        let unstable = self.poles.iter().any(|p| p.re > 0.0);
        let mut extra = BTreeMap::new();
        let mut metrics = json!({
            "cost": self.cost,
            "cost_verdict": self.verdict.as_str(),
            "coherence_mean": self.coherence_mean,
            "fit_band_min": self.band.lo,
            "fit_band_max": self.band.hi,
            "band_source": self.band.source.as_str(),
            "response_method": self.method.as_str(),
        });
        if let Some((lo, hi)) = self.band.coherent {
            metrics["coherent_band_min"] = json!(lo);
            metrics["coherent_band_max"] = json!(hi);
        }
        if let Some(r) = &self.reference {
            metrics["reference"] = json!(r);
        }
        extra.insert("metrics".into(), metrics);
        extra.insert(
            "navfit".into(),
            json!({
                "cost_per_input": self.costs,
                "fit_range": [self.band.lo, self.band.hi],
                "fit_points_used": self.fit_w.iter().map(Vec::len).collect::<Vec<_>>(),
                "starts": self.starts,
            }),
        );
        extra.insert(
            "windows".into(),
            serde_json::Value::Array(
                self.windows
                    .iter()
                    .map(|(t, s)| json!({"length_s": t, "segments": s}))
                    .collect(),
            ),
        );
        let mut series = BTreeMap::new();
        for (r, s) in self.responses.iter().enumerate() {
            let key = if r == 0 {
                "frequency_response".to_string()
            } else {
                format!("frequency_response_{}", input_tag(r))
            };
            let mut v = json!({
                "w": finite(&s.w),
                "mag_db": finite(&s.mag_db),
                "phase_deg": finite(&s.phase_deg),
                "coherence": finite(&s.coherence),
                "ordinary_coherence": finite(&s.ordinary_coherence),
                "multiple_coherence": finite(&s.multiple_coherence),
                "input_coherence": finite(&s.input_coherence),
                "fit_mag_db": finite(&s.fit_mag_db),
                "fit_phase_deg": finite(&s.fit_phase_deg),
                "fit_w": finite(&self.fit_w[r]),
                "fit_band": [self.band.lo, self.band.hi],
                "coherence_threshold": self.coherence_min,
            });
            if !s.coherence_ru.is_empty() {
                v["coherence_ru"] = json!(finite(&s.coherence_ru));
                v["coherence_ry"] = json!(finite(&s.coherence_ry));
            }
            series.insert(key, v);
        }
        FittedModel {
            estimator: ID.into(),
            estimator_version: VERSION,
            model: Model::TransferFunction(self.tf),
            parameters: self.parameters,
            diagnostics: Diagnostics {
                converged: Some(self.converged),
                iterations: Some(self.iterations),
                condition_number: None,
                poles: self.poles,
                unstable,
                warnings: self.warnings,
                findings: self.findings,
                extra,
            },
            series,
        }
    }
}

/// The measured and fitted response of input `r` on the reporting grid.
pub(crate) fn series(
    problem: &Problem,
    x: &[f64],
    r: usize,
    grid: &[f64],
    m: &[Measured],
) -> ResponseSeries {
    let mut s = ResponseSeries::default();
    let mut fit_ph = Vec::new();
    let mut meas_ph = Vec::new();
    for (w, c) in grid.iter().zip(m) {
        let h = c.h[r];
        let t = problem.response(x, r, *w);
        let ok = c.valid && h.norm() > 0.0 && h.norm().is_finite();
        let fit_ok = t.norm() > 0.0 && t.norm().is_finite();
        if !(ok && (fit_ok || !problem.active[r])) {
            continue;
        }
        s.w.push(*w);
        s.mag_db.push(20.0 * h.norm().log10());
        meas_ph.push(h.arg().to_degrees());
        s.coherence.push(c.select[r]);
        s.ordinary_coherence.push(c.ordinary[r]);
        s.multiple_coherence.push(c.multiple);
        s.input_coherence.push(c.input_coherence[r]);
        if let Some((ru, ry)) = c.reference {
            s.coherence_ru.push(ru);
            s.coherence_ry.push(ry);
        }
        if fit_ok {
            s.fit_mag_db.push(20.0 * t.norm().log10());
            fit_ph.push(t.arg().to_degrees());
        }
    }
    s.phase_deg = unwrap_deg(&meas_ph);
    let mut f = unwrap_deg(&fit_ph);
    if let (Some(m0), Some(f0)) = (s.phase_deg.first(), f.first()) {
        let shift = 360.0 * ((m0 - f0) / 360.0).round();
        f.iter_mut().for_each(|v| *v += shift);
    }
    s.fit_phase_deg = f;
    s
}

fn unwrap_deg(p: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(p.len());
    let mut offset = 0.0;
    for (i, v) in p.iter().enumerate() {
        if i > 0 {
            let prev = p[i - 1];
            let d = v - prev;
            offset -= 360.0 * (d / 360.0).round();
        }
        out.push(v + offset);
    }
    out
}
