//! Validation metrics and residual tests (METHODS.md 5), computed the same way for every
//! estimator.
//!
//! With `y` measured, `yp` predicted one step ahead and `ys` simulated free-run over the
//! samples `k >= k0`, N of them, and d parameters:
//!
//! | metric | formula |
//! |---|---|
//! | `sse` | `sum (y - yp)^2` (J_SEQ) |
//! | `mse` | `V = sse / N` |
//! | `r2` | `1 - sse / sum (y - ybar)^2` (J_MCC) |
//! | `fit_percent` | `100 (1 - |y - yp| / |y - ybar|)` |
//! | `fit_percent_sim` | the same with `ys` |
//! | `aic` | `N ln V + 2 d` |
//! | `fpe` | `V (1 + d/N) / (1 - d/N)` |
//! | `bic` | `N ln V + d ln N` |
//! | `j_rms` | `sqrt(mean((y - ys)^2))` (CIFER's J_rms with unit scale) |
//! | `tic` | `rms(y - ys) / (rms(y) + rms(ys))` (Theil inequality coefficient) |
//! | `baseline_fit_percent` | one-step fit of the input-free AR model (see below) |
//! | `baseline_fit_percent_sim` | the better of the output's mean (0 %) and the model's own response with every input held at its mean |
//! | `skill`, `skill_sim` | `fit_percent - baseline_fit_percent`, `fit_percent_sim - baseline_fit_percent_sim` (percentage points) |
//!
//! The simulation metrics (`fit_percent_sim`, `j_rms`, `tic`) are computed over the samples
//! after the initial-state prefix of [`crate::sim`] (`initial_state_samples` of them in each
//! segment), the prediction metrics over `k >= k0`. A model must beat the baselines to carry
//! information about its input: the input-free AR model has the model's output order (a
//! polynomial model's `na`, a continuous model's denominator order, at least 1) and an
//! intercept, is fitted by least squares on the estimation window and applied unchanged to
//! the validation window. `skill` is `None` for models whose one-step prediction is their
//! simulation (continuous models): their information shows in `skill_sim`.
//!
//! Residual tests use the one-step prediction errors `e`. Whiteness: the normalised
//! autocorrelation `r_e(k)`, k = 1..max_lag, with the 95 % band `1.96/sqrt(N)`; the verdict is the
//! Ljung-Box portmanteau `Q = N (N+2) sum r_e(k)^2 / (N-k)` against the 95 % chi-square quantile
//! with max_lag degrees of freedom, because with 25 lags a per-lag band is crossed by chance in
//! most white records. Independence from each input: `r_eu(k) = E[e(t) u(t-k)]` for
//! k = -max_lag..max_lag; the verdict uses the causal lags 0..max_lag with Bartlett's variance
//! `sum_m r_e(m) r_u(m) / N` (the band MATLAB's `resid` draws for a coloured input), as
//! `S = sum r_eu(k)^2 / var` against chi-square with max_lag+1 degrees of freedom.

use serde::{Deserialize, Serialize};

/// `null` reads as NaN: non-finite metrics are written as `null` (JSON has no NaN).
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Fit metrics on one segment. Fields that do not apply are `None` and omitted from JSON;
/// non-finite values are written as `null`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Samples the metrics are computed over.
    pub samples: usize,
    /// Sum of squared one-step prediction errors (J_SEQ).
    #[serde(deserialize_with = "nan_if_null")]
    pub sse: f64,
    /// Coefficient of determination of the one-step prediction (J_MCC).
    #[serde(deserialize_with = "nan_if_null")]
    pub r2: f64,
    /// MATLAB `compare` fit of the one-step prediction, percent.
    #[serde(deserialize_with = "nan_if_null")]
    pub fit_percent: f64,
    /// MATLAB `compare` fit of the free-run simulation, percent.
    pub fit_percent_sim: Option<f64>,
    /// Mean squared prediction error V.
    #[serde(deserialize_with = "nan_if_null")]
    pub mse: f64,
    /// Akaike information criterion.
    #[serde(deserialize_with = "nan_if_null")]
    pub aic: f64,
    /// Akaike final prediction error.
    #[serde(deserialize_with = "nan_if_null")]
    pub fpe: f64,
    /// Bayesian information criterion.
    #[serde(deserialize_with = "nan_if_null")]
    pub bic: f64,
    /// RMS of the simulation error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub j_rms: Option<f64>,
    /// Theil inequality coefficient of the simulation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tic: Option<f64>,
    /// One-step fit of the input-free AR model of the same output order, percent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline_fit_percent: Option<f64>,
    /// Simulation baseline, percent: the better of the output's mean (0 %) and the model's
    /// response with every input held at its mean from the same initial state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline_fit_percent_sim: Option<f64>,
    /// `fit_percent - baseline_fit_percent` (percentage points).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skill: Option<f64>,
    /// `fit_percent_sim - baseline_fit_percent_sim` (percentage points).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skill_sim: Option<f64>,
    /// Samples at the start of each segment that fixed the simulation's initial state (not
    /// counted in the simulation metrics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_state_samples: Option<usize>,
    /// Why there is no simulation (a diverging model, a poor frequency-domain fit, a
    /// failure), when there is none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simulation: Option<String>,
    /// Estimator-specific metrics (e.g. NAVFIT `cost`, `cost_verdict`, `coherence_mean`).
    #[serde(flatten)]
    pub extra: std::collections::BTreeMap<String, serde_json::Value>,
}

fn nonfinite_to_nan(v: f64) -> f64 {
    if v.is_finite() { v } else { f64::NAN }
}

/// Metrics of `yp` (prediction) and `ys` (simulation) against `y`, over `k >= k0`.
pub fn compute(y: &[f64], yp: &[f64], ys: Option<&[f64]>, k0: usize, d: usize) -> Metrics {
    let y = &y[k0.min(y.len())..];
    let yp = &yp[k0.min(yp.len())..];
    let ys = ys.map(|s| &s[k0.min(s.len())..]);
    let n = y.len();
    let nf = n as f64;
    let ybar = if n > 0 {
        y.iter().sum::<f64>() / nf
    } else {
        0.0
    };
    let sst: f64 = y.iter().map(|v| (v - ybar).powi(2)).sum();
    let sse: f64 = y.iter().zip(yp).map(|(a, b)| (a - b).powi(2)).sum();
    let fit = |e2: f64| 100.0 * (1.0 - (e2 / sst).sqrt());
    let v = sse / nf;
    let df = d as f64;
    let mut m = Metrics {
        samples: n,
        sse,
        r2: 1.0 - sse / sst,
        fit_percent: fit(sse),
        fit_percent_sim: None,
        mse: v,
        aic: nf * v.ln() + 2.0 * df,
        fpe: v * (1.0 + df / nf) / (1.0 - df / nf),
        bic: nf * v.ln() + df * nf.ln(),
        ..Metrics::default()
    };
    if let Some(ys) = ys {
        let sse_s: f64 = y.iter().zip(ys).map(|(a, b)| (a - b).powi(2)).sum();
        m.fit_percent_sim = Some(nonfinite_to_nan(fit(sse_s)));
        let rms = |x: &mut dyn Iterator<Item = f64>| (x.map(|v| v * v).sum::<f64>() / nf).sqrt();
        let e_rms = (sse_s / nf).sqrt();
        m.j_rms = Some(nonfinite_to_nan(e_rms));
        let denom = rms(&mut y.iter().copied()) + rms(&mut ys.iter().copied());
        m.tic = Some(nonfinite_to_nan(if denom > 0.0 {
            e_rms / denom
        } else {
            0.0
        }));
    }
    m.r2 = nonfinite_to_nan(m.r2);
    m.fit_percent = nonfinite_to_nan(m.fit_percent);
    m.aic = nonfinite_to_nan(m.aic);
    m.bic = nonfinite_to_nan(m.bic);
    m.fpe = nonfinite_to_nan(m.fpe);
    m
}

/// The simulation metrics of `ys` against `y` over `rows`: fit percent, J_rms and TIC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimFit {
    /// MATLAB `compare` fit, percent.
    pub fit_percent: f64,
    /// RMS of the simulation error.
    pub j_rms: f64,
    /// Theil inequality coefficient.
    pub tic: f64,
}

/// MATLAB `compare` fit percent of `yhat` against `y`: `100 (1 - |y - yhat| / |y - ybar|)`
/// (NaN for a constant `y`).
pub fn fit_percent(y: &[f64], yhat: &[f64]) -> f64 {
    let n = y.len().min(yhat.len());
    if n == 0 {
        return f64::NAN;
    }
    let ybar = y[..n].iter().sum::<f64>() / n as f64;
    let sst: f64 = y[..n].iter().map(|v| (v - ybar).powi(2)).sum();
    let sse: f64 = y[..n].iter().zip(yhat).map(|(a, b)| (a - b).powi(2)).sum();
    nonfinite_to_nan(100.0 * (1.0 - (sse / sst).sqrt()))
}

/// [`SimFit`] of `ys` against `y` (equal lengths; the caller chooses the rows).
pub fn sim_fit(y: &[f64], ys: &[f64]) -> SimFit {
    let n = y.len().min(ys.len());
    let nf = n.max(1) as f64;
    let sse: f64 = y.iter().zip(ys).map(|(a, b)| (a - b).powi(2)).sum();
    let e_rms = (sse / nf).sqrt();
    let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / nf).sqrt();
    let denom = rms(&y[..n]) + rms(&ys[..n]);
    SimFit {
        fit_percent: fit_percent(y, ys),
        j_rms: nonfinite_to_nan(e_rms),
        tic: nonfinite_to_nan(if denom > 0.0 { e_rms / denom } else { 0.0 }),
    }
}

/// Residual whiteness and independence tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualTests {
    /// Largest lag tested.
    pub max_lag: usize,
    /// Per-lag 95 % band of the normalised autocorrelation, `1.96/sqrt(N)`.
    pub bound_95: f64,
    /// Whiteness verdict (Ljung-Box at 95 %).
    pub autocorr_ok: bool,
    /// Independence-from-inputs verdict (all inputs, 95 %).
    pub crosscorr_ok: bool,
    /// `r_e(k)`, k = 1..=max_lag.
    pub autocorr: Vec<f64>,
    /// How many autocorrelation lags lie outside the band.
    pub autocorr_exceed: usize,
    /// Ljung-Box statistic.
    pub ljung_box_q: f64,
    /// Its 95 % critical value.
    pub ljung_box_limit: f64,
    /// Per input: `r_eu(k)` for k = -max_lag..=max_lag.
    pub crosscorr: Vec<Vec<f64>>,
    /// Per input: Bartlett 95 % band of `r_eu(k)`.
    pub crosscorr_bound_95: Vec<f64>,
    /// Per input: the causal-lag statistic S.
    pub crosscorr_stat: Vec<f64>,
    /// 95 % critical value of S.
    pub crosscorr_limit: f64,
}

/// Upper 95 % quantile of chi-square with `k` degrees of freedom (Wilson-Hilferty).
pub fn chi2_95(k: usize) -> f64 {
    let k = k.max(1) as f64;
    let z = 1.644_853_626_951_472_2;
    let h = 2.0 / (9.0 * k);
    k * (1.0 - h + z * h.sqrt()).powi(3)
}

fn centered(x: &[f64]) -> Vec<f64> {
    let m = x.iter().sum::<f64>() / x.len().max(1) as f64;
    x.iter().map(|v| v - m).collect()
}

/// `sum_t a(t) b(t - k) / N` for k >= 0.
fn xcov(a: &[f64], b: &[f64], k: usize) -> f64 {
    let n = a.len();
    if k >= n {
        return 0.0;
    }
    let s: f64 = a[k..].iter().zip(&b[..n - k]).map(|(x, y)| x * y).sum();
    s / n as f64
}

/// Residual tests of `e` against `inputs`, both over `k >= k0`.
pub fn residual_tests(e: &[f64], inputs: &[Vec<f64>], k0: usize, max_lag: usize) -> ResidualTests {
    let e = centered(&e[k0.min(e.len())..]);
    let n = e.len();
    let nf = n as f64;
    let lag = max_lag.min(n.saturating_sub(2));
    let r0 = xcov(&e, &e, 0);
    let norm = |v: f64| if r0 > 0.0 { v / r0 } else { 0.0 };
    let autocorr: Vec<f64> = (1..=lag).map(|k| norm(xcov(&e, &e, k))).collect();
    let bound = 1.96 / nf.sqrt();
    let q: f64 = autocorr
        .iter()
        .enumerate()
        .map(|(i, r)| r * r / (nf - (i + 1) as f64))
        .sum::<f64>()
        * nf
        * (nf + 2.0);
    let q_lim = chi2_95(lag);
    let mut cross = Vec::new();
    let mut bounds = Vec::new();
    let mut stats = Vec::new();
    for u in inputs {
        let u = centered(&u[k0.min(u.len())..]);
        let ru0 = xcov(&u, &u, 0);
        let scale = (r0 * ru0).sqrt();
        let nrm = |v: f64| if scale > 0.0 { v / scale } else { 0.0 };
        let mut r = Vec::with_capacity(2 * lag + 1);
        for k in (1..=lag).rev() {
            r.push(nrm(xcov(&u, &e, k))); // e(t) u(t+k): negative lag
        }
        for k in 0..=lag {
            r.push(nrm(xcov(&e, &u, k)));
        }
        // Bartlett: var r_eu(k) ~ (1/N) sum_m rho_e(m) rho_u(m).
        let mut p = 1.0;
        for m in 1..=lag {
            let re = norm(xcov(&e, &e, m));
            let ru = if ru0 > 0.0 {
                xcov(&u, &u, m) / ru0
            } else {
                0.0
            };
            p += 2.0 * re * ru;
        }
        let var = p.max(1e-3) / nf;
        let s: f64 = r[lag..].iter().map(|v| v * v).sum::<f64>() / var;
        bounds.push(1.96 * var.sqrt());
        stats.push(s);
        cross.push(r);
    }
    let c_lim = chi2_95(lag + 1);
    ResidualTests {
        max_lag: lag,
        bound_95: bound,
        autocorr_ok: q <= q_lim,
        crosscorr_ok: stats.iter().all(|s| *s <= c_lim),
        autocorr_exceed: autocorr.iter().filter(|r| r.abs() > bound).count(),
        autocorr,
        ljung_box_q: q,
        ljung_box_limit: q_lim,
        crosscorr: cross,
        crosscorr_bound_95: bounds,
        crosscorr_stat: stats,
        crosscorr_limit: c_lim,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::Rng;

    #[test]
    fn perfect_prediction_gives_full_fit() {
        let y: Vec<f64> = (0..100).map(|k| (k as f64 * 0.1).sin()).collect();
        let m = compute(&y, &y, Some(&y), 0, 2);
        assert_eq!(m.sse, 0.0);
        assert!((m.fit_percent - 100.0).abs() < 1e-12 && (m.r2 - 1.0).abs() < 1e-12);
        assert_eq!(m.tic, Some(0.0));
    }

    #[test]
    fn information_criteria_follow_methods_section_five() {
        let y = vec![1.0, 2.0, 3.0, 4.0, 5.0];
        let yp = vec![1.5, 2.0, 2.5, 4.0, 5.0];
        let m = compute(&y, &yp, None, 0, 2);
        let v: f64 = 0.5 / 5.0;
        assert!((m.aic - (5.0 * v.ln() + 4.0)).abs() < 1e-12);
        assert!((m.fpe - v * (1.0 + 0.4) / (1.0 - 0.4)).abs() < 1e-12);
        assert!((m.bic - (5.0 * v.ln() + 2.0 * 5f64.ln())).abs() < 1e-12);
    }

    #[test]
    fn chi_square_quantile_matches_tables() {
        // Tables: chi2_0.95(10) = 18.307, (25) = 37.652, (26) = 38.885.
        assert!((chi2_95(10) - 18.307).abs() < 0.05);
        assert!((chi2_95(25) - 37.652).abs() < 0.05);
        assert!((chi2_95(26) - 38.885).abs() < 0.05);
    }

    #[test]
    fn white_noise_passes_and_moving_average_fails_whiteness() {
        let mut rng = Rng::new(11);
        let e = rng.white(2000, 1.0);
        let u = rng.white(2000, 1.0);
        let t = residual_tests(&e, std::slice::from_ref(&u), 0, 25);
        assert!(t.autocorr_ok && t.crosscorr_ok, "{t:?}");
        let ma: Vec<f64> = (0..2000)
            .map(|k| e[k] + if k > 0 { 0.3 * e[k - 1] } else { 0.0 })
            .collect();
        let t = residual_tests(&ma, std::slice::from_ref(&u), 0, 25);
        assert!(!t.autocorr_ok);
        let leaky: Vec<f64> = (0..2000)
            .map(|k| e[k] + if k > 2 { 0.2 * u[k - 2] } else { 0.0 })
            .collect();
        let t = residual_tests(&leaky, &[u], 0, 25);
        assert!(!t.crosscorr_ok);
    }
}
