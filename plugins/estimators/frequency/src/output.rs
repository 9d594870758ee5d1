//! The `freq` fit as core's `FittedModel`: the model, the NAVFIT and band metrics in
//! `diagnostics.extra["metrics"]` (moved to `metrics.estimation` by `sysid_core::FitReport`),
//! the findings, and the plot-ready responses.

use std::collections::BTreeMap;

use serde_json::json;
use sysid_core::{Diagnostics, FittedModel, Model};

use crate::estimator::{FittedFreq, ID, VERSION, input_tag};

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
