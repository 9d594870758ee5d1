//! The typed estimator [`Cia`] and its result [`FittedCia`]: the whole record through the
//! [`Recursion`], the decimated parameter trajectories, convergence verdicts, and the
//! conversion to core's [`FittedModel`].

use std::collections::BTreeMap;

use nalgebra::SymmetricEigen;
use serde::{Deserialize, Serialize};
use sysid_core::{
    Dataset, Diagnostics, Error, FitContext, FittedModel, Model, Parameter, Physical, Result,
    TransferFunction, poles::continuous_poles,
};

use crate::filter::{fastest_rate, slowest_rate};
use crate::params::{CheckedCiaParams, ID, Template};
use crate::recursion::{Recursion, overflow};

/// Estimator version: bumped whenever the same input can give a different model.
pub const VERSION: u32 = 1;

/// At most this many points per parameter trajectory.
pub const MAX_TRAJECTORY_POINTS: usize = 2000;

/// At least this many samples per estimated parameter.
pub const MIN_SAMPLES_PER_PARAMETER: usize = 10;

/// Condition number of the column-scaled regressor above which the data are said not to
/// determine the parameters (double precision has no significant digits left beyond it).
pub const MAX_CONDITION: f64 = 1e12;

/// Minimum block length of the batch-means standard errors, in slowest filter time constants.
pub const BLOCK_TIME_CONSTANTS: f64 = 5.0;
/// At most this many blocks.
pub const MAX_BLOCKS: usize = 100;
/// Fewer blocks than this give no standard errors.
pub const MIN_BLOCKS: usize = 10;

/// Relative pull of `Gamma(0)^-1` on an estimate above which a warning is given.
pub const PRIOR_SHIFT_WARNING: f64 = 0.01;

/// How often (in samples) the fit checks for cancellation and reports progress.
const CHECK_EVERY: usize = 4096;

/// The convergence verdict of one parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Convergence {
    /// Parameter name.
    pub parameter: String,
    /// True when the trajectory stayed within `tolerance` of `final` over the whole window.
    pub settled: bool,
    /// Relative band (fraction of `|final|`).
    pub band: f64,
    /// Absolute tolerance `band * |final|`.
    pub tolerance: f64,
    /// Start of the window the band must hold over (s, dataset time).
    pub window_start: f64,
    /// Final estimate.
    #[serde(rename = "final")]
    pub final_value: f64,
    /// Largest `|theta(t) - final|` over the window.
    pub max_deviation: f64,
    /// Earliest recorded time from which the trajectory stays within the tolerance to the end.
    pub settling_time: f64,
}

/// The CIA estimator with checked parameters.
#[derive(Debug, Clone)]
pub struct Cia {
    params: CheckedCiaParams,
}

/// The result of a CIA fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedCia {
    /// Template.
    pub template: Template,
    /// Parameter names (`K`, `Ku`, `g` or `a1..an`, `b0..bm`, `forcing`).
    pub names: Vec<String>,
    /// Final estimates, in the order of `names`.
    pub values: Vec<f64>,
    /// Standard errors (batch-means sandwich, see the crate docs); `None` when the record
    /// holds fewer than 10 blocks of 5 filter time constants.
    pub std: Vec<Option<f64>>,
    /// Final `Omega` (the paper's sign convention: `zeta~ = rho~^T Omega`).
    pub omega: Vec<f64>,
    /// Final `Gamma`, row-major, `dim x dim`.
    pub gamma: Vec<f64>,
    /// Times of the trajectory points (s, dataset time).
    pub trajectory_t: Vec<f64>,
    /// Per parameter, the estimate at each trajectory time (reported sign convention).
    pub trajectories: Vec<Vec<f64>>,
    /// Per parameter convergence verdicts.
    pub convergence: Vec<Convergence>,
    /// 2-norm condition number of the column-scaled (continuous) regressor.
    pub condition_number: f64,
    /// RMS of the filtered-equation error `zeta~ - rho~^T Omega` over the record.
    pub residual_rms: f64,
    /// `[d1, .., dn]` of the filter.
    pub filter: Vec<f64>,
    /// Per parameter, `|Omega - Omega_without_prior| / |Omega_without_prior|`: how much
    /// `Gamma(0)^-1` still pulls the final estimate toward 0 (`None` when the data alone do
    /// not determine the parameters).
    pub prior_shift: Vec<Option<f64>>,
    /// Things the user should know.
    pub warnings: Vec<String>,
    n: usize,
    m: usize,
}

impl Cia {
    /// An estimator from checked parameters.
    pub fn new(params: CheckedCiaParams) -> Self {
        Cia { params }
    }

    /// The parameters.
    pub fn params(&self) -> &CheckedCiaParams {
        &self.params
    }

    /// Runs the recursion over `data` (one input, one output).
    pub fn fit(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedCia> {
        let p = self.params.params();
        let names = self.params.parameter_names();
        let dim = names.len();
        let ts = data.sample_time;
        let n_samples = data.len();
        self.check_data(data, dim)?;
        let u = &data.inputs[0];
        // The altitude model has no z term (a2 = 0): z - z(0) obeys the same equation, and
        // starting the output filter from rest then adds no initial-condition transient
        // (z(0) of each segment: every segment starts its filters from rest).
        let offset_at = |k: usize| match p.template {
            Template::Altitude => data.output[k],
            Template::Ct => 0.0,
        };
        let y = &data.output;
        let signs: Vec<f64> = match p.template {
            Template::Altitude => vec![-1.0, 1.0, -1.0],
            Template::Ct => names
                .iter()
                .map(|s| if s.starts_with('a') { -1.0 } else { 1.0 })
                .collect(),
        };

        let warmup_samples = warmup_samples(self.params.warmup(), ts);
        let mut rec = Recursion::new(&self.params, ts)?;
        let points = n_samples.min(MAX_TRAJECTORY_POINTS);
        let target = |i: usize| i * (n_samples - 1) / (points - 1);
        let mut next_point = 0usize;
        // Block boundaries for the standard errors (batch means over the estimation part).
        let estimated: usize = data
            .segments()
            .iter()
            .map(|s| s.len.saturating_sub(1 + warmup_samples))
            .sum();
        let blocks = n_blocks(
            ts * estimated as f64,
            slowest_rate(self.params.filter_coefficients()),
            dim,
        );
        let boundary =
            |b: usize| warmup_samples + b * (n_samples - 1 - warmup_samples) / blocks.max(1);
        let mut next_block = 0usize;
        let mut snapshots = Vec::with_capacity(blocks + 1);
        let mut trajectory_t = Vec::with_capacity(points);
        let mut trajectories = vec![Vec::with_capacity(points); dim];
        ctx.progress(0.0, "cia: integrating filters and estimator");
        // Segments (a record split at gaps) run one after the other through the same
        // estimator; the filters restart at rest and warm up again in each.
        let mut seg_start = 0usize;
        let mut seg_end = data.segments().first().map_or(n_samples, |s| s.end());
        let mut next_seg = 1usize;
        let mut offset = offset_at(0);
        for k in 0..n_samples {
            if k == seg_end {
                if let Some(seg) = data.segments().get(next_seg) {
                    (seg_start, seg_end) = (seg.start, seg.end());
                    next_seg += 1;
                } else {
                    seg_end = n_samples;
                }
                rec.restart_filters();
                offset = offset_at(k);
            }
            let j = k - seg_start;
            if j > warmup_samples {
                rec.step(y[k - 1] - offset, y[k] - offset, u[k - 1]);
            } else if j > 0 && seg_start == 0 {
                rec.step_filters(y[k - 1] - offset, y[k] - offset, u[k - 1]);
            } else if j > 0 {
                rec.warm_filters(y[k - 1] - offset, y[k] - offset, u[k - 1]);
            }
            if k % CHECK_EVERY == 0 && k > 0 {
                ctx.check()?;
                ctx.progress(
                    k as f64 / n_samples as f64,
                    "cia: integrating filters and estimator",
                );
                if !rec.is_finite() {
                    return Err(overflow(data.time(k)));
                }
            }
            if blocks > 0 && next_block <= blocks && k == boundary(next_block) {
                snapshots.push(rec.snapshot());
                next_block += 1;
            }
            if next_point < points && k == target(next_point) {
                let omega = rec.omega()?;
                trajectory_t.push(data.time(k));
                for (tr, (o, s)) in trajectories.iter_mut().zip(omega.iter().zip(&signs)) {
                    tr.push(o * s);
                }
                next_point += 1;
            }
        }
        ctx.check()?;
        if !rec.is_finite() {
            return Err(overflow(data.end()));
        }
        let omega = rec.omega()?;
        let values: Vec<f64> = omega.iter().zip(&signs).map(|(o, s)| o * s).collect();
        let gamma = rec.gamma()?;
        let condition_number = scaled_condition(&rec)?;
        if condition_number.is_nan() || condition_number > MAX_CONDITION {
            let how = if condition_number.is_finite() {
                format!("condition number of the scaled regressor {condition_number:.3e}")
            } else {
                "the scaled regressor is numerically singular".to_string()
            };
            return Err(Error::data(format!(
                "the data do not determine the {dim} parameters of this model ({how}): lower n \
                 or m, drop `constant`, or choose a window where the input moves more"
            )));
        }
        let (j, w) = rec.residual_integral(&omega);
        let residual_rms = if w > 0.0 { (j / w).sqrt() } else { 0.0 };
        let std = batch_means_std(&snapshots, &omega, &gamma, rec.alpha(), rec.time());
        if values.iter().any(|v| !v.is_finite()) || !residual_rms.is_finite() {
            return Err(overflow(data.end()));
        }

        let mut warnings = Vec::new();
        // How far Gamma(0)^-1 still pulls each estimate toward Omega(0) = 0.
        let free = rec.omega_without_prior();
        let prior_shift: Vec<Option<f64>> = match &free {
            Some(free) => omega
                .iter()
                .zip(free)
                .map(|(o, f)| {
                    let shift = (o - f).abs() / f.abs().max(f64::MIN_POSITIVE);
                    shift.is_finite().then_some(shift)
                })
                .collect(),
            None => vec![None; dim],
        };
        if let Some(free) = &free {
            for i in 0..dim {
                if let Some(shift) = prior_shift[i]
                    && shift > PRIOR_SHIFT_WARNING
                {
                    warnings.push(format!(
                        "the initial gain still pulls `{}` toward 0 by {:.1} % (without the \
                         Gamma(0)^-1 term it would be {:.6}): the data carry little \
                         information at this filter scale; raise `gamma0`, lower `lambda`, or \
                         use a longer record",
                        names[i],
                        100.0 * shift,
                        free[i] * signs[i]
                    ));
                }
            }
        }
        let convergence: Vec<Convergence> = names
            .iter()
            .zip(&trajectories)
            .zip(&values)
            .map(|((name, tr), v)| {
                verdict(name, &trajectory_t, tr, *v, p.settle_band, p.settle_window)
            })
            .collect();
        for c in &convergence {
            if !c.settled {
                let rel = c.max_deviation / c.final_value.abs().max(f64::MIN_POSITIVE);
                let mut msg = format!(
                    "parameter `{}` did not settle: over the last {:.0} % of the record \
                     (t >= {:.3} s) it moved by up to {:.4e} ({:.1} % of its final value {:.6}), \
                     outside the {:.1} % band; use a longer record, more excitation, or treat \
                     the value with care",
                    c.parameter,
                    100.0 * p.settle_window,
                    c.window_start,
                    c.max_deviation,
                    100.0 * rel,
                    c.final_value,
                    100.0 * c.band
                );
                if p.template == Template::Altitude && c.parameter == "K" {
                    msg.push_str(
                        " (paper 000 reports the same: K converges poorly on noisy flight data \
                         while g and Ku converge)",
                    );
                }
                warnings.push(msg);
            }
        }
        let idle = data
            .segments()
            .iter()
            .filter(|s| s.len <= warmup_samples + 1)
            .count();
        if data.segments().len() > 1 && idle > 0 {
            warnings.push(format!(
                "{idle} of the {} segments are no longer than the warm-up ({warmup_samples} \
                 samples) and add nothing to the estimate; lower `warmup` to use them",
                data.segments().len()
            ));
        }
        let settle = 5.0 / slowest_rate(self.params.filter_coefficients());
        if self.params.warmup() < settle {
            warnings.push(format!(
                "the warm-up ({:.3} s) is shorter than the filter's settling time ({settle:.3} s \
                 = 5 / slowest root of D(s)): initial-condition transients enter the early \
                 estimates and, with slow forgetting, the final ones",
                self.params.warmup()
            ));
        }
        ctx.progress(1.0, "cia: done");
        let g: Vec<f64> = gamma.transpose().iter().copied().collect();
        Ok(FittedCia {
            template: p.template,
            names,
            values,
            std,
            omega,
            gamma: g,
            trajectory_t,
            trajectories,
            convergence,
            condition_number,
            residual_rms,
            filter: self.params.filter_coefficients().to_vec(),
            prior_shift,
            warnings,
            n: p.n,
            m: p.m,
        })
    }

    fn check_data(&self, data: &Dataset, dim: usize) -> Result<()> {
        let p = self.params.params();
        if data.n_inputs() != 1 {
            return Err(Error::arg(
                "--input",
                format!(
                    "cia identifies a single-input model; {} inputs were given: give exactly one \
                     --input (a channel expression can combine motor channels)",
                    data.n_inputs()
                ),
            ));
        }
        let ts = data.sample_time;
        if !(ts.is_finite() && ts > 0.0) {
            return Err(Error::arg(
                "--ts",
                format!("sample time must be a positive number of seconds, got {ts}"),
            ));
        }
        if data.inputs[0].len() != data.len() {
            return Err(Error::Internal(format!(
                "input has {} samples, output {}",
                data.inputs[0].len(),
                data.len()
            )));
        }
        let need = MIN_SAMPLES_PER_PARAMETER * dim;
        if data.len() < need {
            return Err(Error::data(format!(
                "{} samples cannot support {dim} parameters (cia needs at least \
                 {MIN_SAMPLES_PER_PARAMETER} samples per parameter, {need} here): widen the \
                 window or lower n or m",
                data.len()
            )));
        }
        let skip = warmup_samples(self.params.warmup(), ts);
        let left: usize = data
            .segments()
            .iter()
            .map(|s| s.len.saturating_sub(skip))
            .sum();
        if left < need {
            let each = if data.segments().len() > 1 {
                format!(" in each of the {} segments", data.segments().len())
            } else {
                String::new()
            };
            return Err(Error::param(
                "warmup",
                format!(
                    "the warm-up of {:.3} s ({skip} samples{each}) leaves {left} of the {} \
                     samples for {dim} parameters (at least {need} needed): lower `warmup`, use \
                     a faster filter (larger lambda), or widen the window",
                    self.params.warmup(),
                    data.len()
                ),
            ));
        }
        for (name, v) in [
            (&data.output_name, &data.output),
            (&data.input_names[0], &data.inputs[0]),
        ] {
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::data(format!(
                    "channel `{name}` has a non-finite value at t = {:.6} s; choose a window \
                     without it or clean the data",
                    data.time(k)
                )));
            }
        }
        data.require_excited_inputs()?;
        let fastest = fastest_rate(self.params.filter_coefficients());
        if fastest * ts > 1.0 {
            let key = match p.filter {
                crate::params::FilterSpec::Bandwidth(_) => "lambda",
                crate::params::FilterSpec::Coefficients(_) => "d",
            };
            return Err(Error::param(
                key,
                format!(
                    "the filter's fastest rate {fastest:.4} rad/s is too fast for the sample \
                     time {ts} s (rate * Ts must not exceed 1, i.e. at most {:.4} rad/s): \
                     choose a slower filter",
                    1.0 / ts
                ),
            ));
        }
        if p.alpha * ts > 1.0 {
            return Err(Error::param(
                "alpha",
                format!(
                    "alpha = {} 1/s forgets faster than the sampling (alpha * Ts = {:.3} > 1): \
                     choose alpha below {:.4}",
                    p.alpha,
                    p.alpha * ts,
                    1.0 / ts
                ),
            ));
        }
        Ok(())
    }
}

/// Blocks of the batch-means standard errors: each at least [`BLOCK_TIME_CONSTANTS`] slowest
/// filter time constants long, at most [`MAX_BLOCKS`]; 0 (no standard errors) when fewer than
/// [`MIN_BLOCKS`] (or fewer than `2 dim`) fit.
fn n_blocks(duration: f64, slowest: f64, dim: usize) -> usize {
    let fit = (duration * slowest / BLOCK_TIME_CONSTANTS + 1e-9).floor();
    if !(fit.is_finite() && fit >= 1.0) {
        return 0;
    }
    let b = (fit as usize).min(MAX_BLOCKS);
    if b < MIN_BLOCKS.max(2 * dim) { 0 } else { b }
}

/// Standard errors from the sandwich `Gamma S Gamma`, `S = B/(B - dim) sum_b G_b G_b^T`,
/// `G_b = int_b rho~ (zeta~ - rho~^T Omega)` the score of block b (weighted as in the final
/// estimate). Unlike `s^2 Gamma` this holds for a coloured equation error, which the filtered
/// equation error always is.
fn batch_means_std(
    snaps: &[crate::recursion::Snapshot],
    omega: &[f64],
    gamma: &nalgebra::DMatrix<f64>,
    alpha: f64,
    end: f64,
) -> Vec<Option<f64>> {
    let dim = omega.len();
    let b = snaps.len().saturating_sub(1);
    if b < MIN_BLOCKS.max(2 * dim) {
        return vec![None; dim];
    }
    let mut s = nalgebra::DMatrix::<f64>::zeros(dim, dim);
    for w in snaps.windows(2) {
        let (a, z) = (&w[0], &w[1]);
        let carry = (-alpha * (z.time - a.time)).exp();
        let weight = (-alpha * (end - z.time)).exp();
        let g = nalgebra::DVector::from_fn(dim, |i, _| {
            let mut v = z.q[i] - carry * a.q[i];
            for (j, o) in omega.iter().enumerate() {
                let (r, c) = if i <= j { (i, j) } else { (j, i) };
                v -= (z.info[r * dim + c] - carry * a.info[r * dim + c]) * o;
            }
            weight * v
        });
        s += &g * g.transpose();
    }
    s *= b as f64 / (b - dim) as f64;
    let v = gamma * s * gamma;
    (0..dim)
        .map(|i| {
            let x = v[(i, i)];
            (x.is_finite() && x >= 0.0).then(|| x.sqrt())
        })
        .collect()
}

/// Sample intervals covered by the warm-up.
fn warmup_samples(warmup: f64, ts: f64) -> usize {
    let k = (warmup / ts - 1e-9).ceil();
    if k.is_finite() && k > 0.0 {
        k.min(usize::MAX as f64) as usize
    } else {
        0
    }
}

/// 2-norm condition number of the column-scaled regressor: the square root of that of the
/// scaled data information matrix.
fn scaled_condition(rec: &Recursion) -> Result<f64> {
    let p = rec.data_information();
    let dim = p.nrows();
    let mut s = Vec::with_capacity(dim);
    for i in 0..dim {
        let v = p[(i, i)];
        if !(v > 0.0 && v.is_finite()) {
            return Ok(f64::INFINITY);
        }
        s.push(1.0 / v.sqrt());
    }
    let scaled = nalgebra::DMatrix::from_fn(dim, dim, |i, j| p[(i, j)] * s[i] * s[j]);
    let eig = SymmetricEigen::new(scaled).eigenvalues;
    let max = eig.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(if min > 0.0 {
        (max / min).sqrt()
    } else {
        f64::INFINITY
    })
}

fn verdict(name: &str, t: &[f64], tr: &[f64], fin: f64, band: f64, window: f64) -> Convergence {
    let (t0, t1) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(0.0),
    );
    let window_start = t1 - window * (t1 - t0);
    let tolerance = band * fin.abs();
    let max_deviation = t
        .iter()
        .zip(tr)
        .filter(|(ti, _)| **ti >= window_start)
        .map(|(_, v)| (v - fin).abs())
        .fold(0.0, f64::max);
    let last_out = tr.iter().rposition(|v| (v - fin).abs() > tolerance);
    let settling_time = match last_out {
        Some(i) => t.get(i + 1).copied().unwrap_or(t1),
        None => t0,
    };
    Convergence {
        parameter: name.to_string(),
        settled: max_deviation <= tolerance,
        band,
        tolerance,
        window_start,
        final_value: fin,
        max_deviation,
        settling_time,
    }
}

impl FittedCia {
    /// A final estimate by name.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.values[i])
    }

    /// A parameter's trajectory by name.
    pub fn trajectory(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.trajectories[i].as_slice())
    }

    /// A parameter's convergence verdict by name.
    pub fn verdict(&self, name: &str) -> Option<&Convergence> {
        self.convergence.iter().find(|c| c.parameter == name)
    }

    /// The linear dynamics and constant forcing the estimates imply:
    /// `(num, den, forcing)` in descending powers of s.
    pub fn dynamics(&self) -> (Vec<f64>, Vec<f64>, f64) {
        match self.template {
            Template::Altitude => {
                let v = |n: &str| self.value(n).unwrap_or(f64::NAN);
                (vec![v("Ku")], vec![1.0, v("K"), 0.0], -v("g"))
            }
            Template::Ct => {
                let n = self.n;
                let mut den = vec![1.0];
                den.extend_from_slice(&self.values[..n]);
                let num = self.values[n..n + self.m + 1].to_vec();
                let forcing = self.values.get(n + self.m + 1).copied().unwrap_or(0.0);
                (num, den, forcing)
            }
        }
    }

    /// The core model representation: `Physical` for the altitude template and for ct with a
    /// constant input, `TransferFunction` otherwise.
    pub fn model(&self) -> Model {
        let (num, den, forcing) = self.dynamics();
        let tf = TransferFunction {
            num: vec![num],
            den,
            delay: 0.0,
        };
        let values: BTreeMap<String, f64> = self
            .names
            .iter()
            .cloned()
            .zip(self.values.iter().copied())
            .collect();
        match self.template {
            Template::Altitude => Model::Physical(Physical {
                template: "altitude".into(),
                equation: "z'' + K z' = Ku Uz - g".into(),
                values,
                dynamics: tf,
                forcing,
            }),
            Template::Ct if self.names.iter().any(|n| n == "forcing") => {
                Model::Physical(Physical {
                    template: "ct".into(),
                    equation: ct_equation(self.n, self.m, true),
                    values,
                    dynamics: tf,
                    forcing,
                })
            }
            Template::Ct => Model::TransferFunction(tf),
        }
    }

    /// The object every estimator returns (DESIGN.md `model` JSON).
    pub fn to_fitted_model(&self) -> FittedModel {
        let (_, den, _) = self.dynamics();
        let poles = continuous_poles(&den);
        let unstable = poles.iter().any(|p| p.re > 0.0);
        let mut warnings = self.warnings.clone();
        if unstable {
            warnings.push(
                "the identified model has a pole in the right half plane (unstable)".to_string(),
            );
        }
        let mut extra = BTreeMap::new();
        extra.insert(
            "convergence".to_string(),
            serde_json::to_value(&self.convergence).unwrap_or(serde_json::Value::Null),
        );
        extra.insert(
            "filter".to_string(),
            serde_json::json!({ "d": self.filter }),
        );
        let dim = self.names.len();
        let gamma_rows: Vec<Vec<f64>> =
            self.gamma.chunks(dim.max(1)).map(<[f64]>::to_vec).collect();
        extra.insert("gamma_final".to_string(), serde_json::json!(gamma_rows));
        let prior: serde_json::Map<String, serde_json::Value> = self
            .names
            .iter()
            .zip(&self.prior_shift)
            .map(|(n, s)| (n.clone(), serde_json::json!(s)))
            .collect();
        extra.insert("prior_shift".to_string(), serde_json::Value::Object(prior));
        extra.insert(
            "residual_rms".to_string(),
            serde_json::json!(self.residual_rms),
        );
        let mut traj = serde_json::Map::new();
        traj.insert("t".into(), serde_json::json!(self.trajectory_t));
        for (name, tr) in self.names.iter().zip(&self.trajectories) {
            traj.insert(name.clone(), serde_json::json!(tr));
        }
        let mut series = BTreeMap::new();
        series.insert("trajectories".to_string(), serde_json::Value::Object(traj));
        FittedModel {
            estimator: ID.to_string(),
            estimator_version: VERSION,
            model: self.model(),
            parameters: self
                .names
                .iter()
                .zip(&self.values)
                .zip(&self.std)
                .map(|((name, v), s)| Parameter {
                    name: name.clone(),
                    value: *v,
                    std: *s,
                })
                .collect(),
            diagnostics: Diagnostics {
                converged: Some(self.convergence.iter().all(|c| c.settled)),
                iterations: None,
                condition_number: Some(self.condition_number),
                poles,
                unstable,
                warnings,
                extra,
                findings: Vec::new(),
            },
            series,
        }
    }
}

fn ct_equation(n: usize, m: usize, constant: bool) -> String {
    let d = |k: usize, v: &str| match k {
        0 => v.to_string(),
        1 => format!("{v}'"),
        2 => format!("{v}''"),
        _ => format!("{v}^({k})"),
    };
    let mut s = d(n, "y");
    for i in 1..=n {
        s.push_str(&format!(" + a{i} {}", d(n - i, "y")));
    }
    s.push_str(" =");
    for j in 0..=m {
        s.push_str(&format!(
            "{} b{j} {}",
            if j == 0 { "" } else { " +" },
            d(m - j, "u")
        ));
    }
    if constant {
        s.push_str(" + forcing");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ct_equation_reads_like_methods_section_0() {
        assert_eq!(
            ct_equation(2, 1, true),
            "y'' + a1 y' + a2 y = b0 u' + b1 u + forcing"
        );
        assert_eq!(
            ct_equation(3, 0, false),
            "y^(3) + a1 y'' + a2 y' + a3 y = b0 u"
        );
    }

    #[test]
    fn verdict_reports_settling_time_and_deviation() {
        let t: Vec<f64> = (0..11).map(f64::from).collect();
        let tr = vec![0.0, 5.0, 8.0, 9.5, 9.9, 10.2, 10.0, 10.1, 9.95, 10.0, 10.0];
        let c = verdict("K", &t, &tr, 10.0, 0.02, 0.5);
        assert!(c.settled);
        assert_eq!(c.window_start, 5.0);
        assert!((c.max_deviation - 0.2).abs() < 1e-12);
        assert_eq!(c.settling_time, 4.0);
        let c = verdict("K", &t, &tr, 10.0, 0.01, 0.5);
        assert!(!c.settled);
        assert_eq!(c.settling_time, 6.0);
    }
}
