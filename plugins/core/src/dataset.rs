//! `Dataset`: the uniformly sampled input/output record an estimator sees, built from a
//! [`FlightLog`] by channel selection (expressions), resampling onto one grid, a time window and
//! optional detrending.
//!
//! Gaps longer than a few sample periods are never bridged silently: building fails and the
//! error names the channel, the gap's start and its length.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::expr::ChannelExpr;
use crate::log::{Channel, FlightLog};

/// How a channel is carried onto the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Interp {
    /// Linear between samples (default for outputs).
    #[default]
    Linear,
    /// The last sample at or before the grid time (default for inputs: commands are held).
    Zoh,
}

/// Trend removed from every signal before fitting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Detrend {
    /// Keep the signals as they are.
    #[default]
    None,
    /// Subtract each signal's mean.
    Mean,
    /// Subtract each signal's least-squares straight line.
    Linear,
}

/// A time window `[start, end]` in seconds from the log's origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// First time included (s).
    pub start: Option<f64>,
    /// Last time included (s).
    pub end: Option<f64>,
}

/// What to build: channel expressions, grid, window, detrending.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSpec {
    /// Input channel expressions, in order.
    pub inputs: Vec<String>,
    /// Output channel expression.
    pub output: String,
    /// Window; `None` ends mean the data's own ends.
    pub window: Window,
    /// Grid period (s); default the output channel's median period.
    pub sample_time: Option<f64>,
    /// Detrending applied after resampling.
    pub detrend: Detrend,
    /// Interpolation of inputs (default zero-order hold).
    pub input_interp: Interp,
    /// Interpolation of the output (default linear).
    pub output_interp: Interp,
    /// A gap longer than this many sample periods stops the build (default 5).
    pub max_gap_periods: f64,
}

impl DatasetSpec {
    /// A spec with defaults for everything but the channels.
    pub fn new(inputs: Vec<String>, output: String) -> Self {
        DatasetSpec {
            inputs,
            output,
            window: Window {
                start: None,
                end: None,
            },
            sample_time: None,
            detrend: Detrend::None,
            input_interp: Interp::Zoh,
            output_interp: Interp::Linear,
            max_gap_periods: 5.0,
        }
    }

    /// The same spec over another window (validation segments).
    pub fn with_window(&self, start: Option<f64>, end: Option<f64>) -> Self {
        let mut s = self.clone();
        s.window = Window { start, end };
        s
    }
}

/// A uniformly sampled multi-input single-output record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// Grid period (s).
    pub sample_time: f64,
    /// Time of sample 0 (s from the log's origin).
    pub start: f64,
    /// Input names (the expressions as given, canonicalised).
    pub input_names: Vec<String>,
    /// Output name.
    pub output_name: String,
    /// Inputs, one vector per input, all as long as `output`.
    pub inputs: Vec<Vec<f64>>,
    /// Output samples.
    pub output: Vec<f64>,
    /// Detrending that was applied.
    pub detrend: Detrend,
}

/// Smallest record any estimator accepts.
pub const MIN_SAMPLES: usize = 4;
/// Largest grid a dataset may have (guards against `--ts 1e-12` on a long log).
pub const MAX_SAMPLES: usize = 200_000_000;

impl Dataset {
    /// A dataset from ready-made uniform samples, checked: equal lengths, finite values,
    /// a positive finite sample time.
    pub fn new(
        sample_time: f64,
        inputs: Vec<Vec<f64>>,
        output: Vec<f64>,
        input_names: Vec<String>,
        output_name: String,
    ) -> Result<Self> {
        if !(sample_time.is_finite() && sample_time > 0.0) {
            return Err(Error::arg(
                "--ts",
                format!("sample time must be a positive number of seconds, got {sample_time}"),
            ));
        }
        if input_names.len() != inputs.len() {
            return Err(Error::Internal(format!(
                "{} input names for {} inputs",
                input_names.len(),
                inputs.len()
            )));
        }
        for (name, u) in input_names.iter().zip(&inputs) {
            if u.len() != output.len() {
                return Err(Error::Internal(format!(
                    "input `{name}` has {} samples, output {}",
                    u.len(),
                    output.len()
                )));
            }
            check_finite(name, u, 0.0, sample_time)?;
        }
        check_finite(&output_name, &output, 0.0, sample_time)?;
        Ok(Dataset {
            sample_time,
            start: 0.0,
            input_names,
            output_name,
            inputs,
            output,
            detrend: Detrend::None,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.output.len()
    }

    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.output.is_empty()
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.inputs.len()
    }

    /// Time of the last sample.
    pub fn end(&self) -> f64 {
        self.start + self.sample_time * (self.len().saturating_sub(1)) as f64
    }

    /// Time of sample `k`.
    pub fn time(&self, k: usize) -> f64 {
        self.start + self.sample_time * k as f64
    }

    /// Samples `[from, to)` as a new dataset (for estimation/validation splits in code).
    pub fn slice(&self, from: usize, to: usize) -> Result<Self> {
        if from >= to || to > self.len() {
            return Err(Error::arg(
                "window",
                format!("samples {from}..{to} are outside 0..{}", self.len()),
            ));
        }
        Ok(Dataset {
            sample_time: self.sample_time,
            start: self.time(from),
            input_names: self.input_names.clone(),
            output_name: self.output_name.clone(),
            inputs: self.inputs.iter().map(|u| u[from..to].to_vec()).collect(),
            output: self.output[from..to].to_vec(),
            detrend: self.detrend,
        })
    }

    /// Applies `detrend` to every signal in place.
    pub fn apply_detrend(&mut self, detrend: Detrend) {
        match detrend {
            Detrend::None => {}
            Detrend::Mean => {
                for u in &mut self.inputs {
                    remove_mean(u);
                }
                remove_mean(&mut self.output);
            }
            Detrend::Linear => {
                for u in &mut self.inputs {
                    remove_line(u);
                }
                remove_line(&mut self.output);
            }
        }
        self.detrend = detrend;
    }

    /// Refuses a dataset whose input `i` is constant: it cannot excite the system.
    pub fn require_excited_inputs(&self) -> Result<()> {
        for (name, u) in self.input_names.iter().zip(&self.inputs) {
            let (lo, hi) = u
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(*v), hi.max(*v))
                });
            let scale = lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
            if u.is_empty() || (hi - lo) <= 1e-12 * scale {
                return Err(Error::data(format!(
                    "input `{name}` is constant over the window: it does not excite the system; \
                     choose a window where the input moves or another input channel"
                )));
            }
        }
        Ok(())
    }

    /// Builds a dataset from a log according to `spec`.
    pub fn from_log(log: &FlightLog, spec: &DatasetSpec) -> Result<Self> {
        let out_expr = ChannelExpr::parse(&spec.output, log)?;
        let in_exprs = spec
            .inputs
            .iter()
            .map(|s| ChannelExpr::parse(s, log))
            .collect::<Result<Vec<_>>>()?;
        let first_out = log.require(&out_expr.terms[0].1)?;
        let ts = match spec.sample_time {
            Some(ts) => {
                if !(ts.is_finite() && ts > 0.0) {
                    return Err(Error::arg(
                        "--ts",
                        format!("sample time must be a positive number of seconds, got {ts}"),
                    ));
                }
                ts
            }
            None => first_out.median_period().ok_or_else(|| {
                Error::data(format!(
                    "output channel `{}` has {} samples: too few to tell its sample time",
                    first_out.name,
                    first_out.len()
                ))
            })?,
        };
        if ts.is_nan() || ts <= 0.0 {
            return Err(Error::data(format!(
                "output channel `{}` has repeated time stamps; give the sample time with --ts",
                first_out.name
            )));
        }
        let mut used: Vec<&Channel> = Vec::new();
        for e in in_exprs.iter().chain(std::iter::once(&out_expr)) {
            for (_, n) in &e.terms {
                let c = log.require(n)?;
                if !used.iter().any(|u| u.name == c.name) {
                    used.push(c);
                }
            }
        }
        // The default window is where every used channel has data.
        let mut lo = f64::NEG_INFINITY;
        let mut hi = f64::INFINITY;
        for c in &used {
            let (Some(a), Some(b)) = (c.time.first(), c.time.last()) else {
                return Err(Error::data(format!("channel `{}` has no samples", c.name)));
            };
            lo = lo.max(*a);
            hi = hi.min(*b);
        }
        if lo > hi {
            return Err(Error::data(
                "the chosen channels do not overlap in time; choose channels recorded together",
            ));
        }
        let tol = 1e-6 * ts;
        let start = spec.window.start.unwrap_or(lo);
        let end = spec.window.end.unwrap_or(hi);
        check_window(start, end, lo, hi, tol)?;
        let n_f = ((end - start) / ts + 1e-6).floor() + 1.0;
        if n_f > MAX_SAMPLES as f64 {
            return Err(Error::arg(
                "--ts",
                format!(
                    "a {ts} s grid over {:.3} s gives more than {MAX_SAMPLES} samples; choose a larger --ts",
                    end - start
                ),
            ));
        }
        let n = n_f as usize;
        if n < MIN_SAMPLES {
            return Err(Error::data(format!(
                "the window {start}..{end} s holds only {n} samples at Ts = {ts} s; widen it"
            )));
        }
        for c in &used {
            check_gaps(c, start, end, ts, spec.max_gap_periods)?;
        }
        let grid_val = |c: &Channel, mode: Interp| -> Result<Vec<f64>> {
            let v = resample(c, start, ts, n, mode);
            check_finite(&c.name, &v, start, ts)?;
            Ok(v)
        };
        let combine = |e: &ChannelExpr, mode: Interp| -> Result<Vec<f64>> {
            let mut acc = vec![e.constant; n];
            for (coef, name) in &e.terms {
                let c = log.require(name)?;
                let v = grid_val(c, mode)?;
                for (a, x) in acc.iter_mut().zip(&v) {
                    *a += coef * x;
                }
            }
            Ok(acc)
        };
        let output = combine(&out_expr, spec.output_interp)?;
        let inputs = in_exprs
            .iter()
            .map(|e| combine(e, spec.input_interp))
            .collect::<Result<Vec<_>>>()?;
        let mut ds = Dataset {
            sample_time: ts,
            start,
            input_names: in_exprs.iter().map(ToString::to_string).collect(),
            output_name: out_expr.to_string(),
            inputs,
            output,
            detrend: Detrend::None,
        };
        ds.apply_detrend(spec.detrend);
        Ok(ds)
    }
}

fn check_window(start: f64, end: f64, lo: f64, hi: f64, tol: f64) -> Result<()> {
    if !start.is_finite() || !end.is_finite() {
        return Err(Error::arg(
            "--start/--end",
            "window ends must be finite numbers",
        ));
    }
    if start >= end {
        return Err(Error::arg(
            "--start/--end",
            format!("the window start {start} s is not before its end {end} s"),
        ));
    }
    if start < lo - tol || end > hi + tol {
        return Err(Error::arg(
            "--start/--end",
            format!("the window {start}..{end} s is outside the data, which covers {lo}..{hi} s"),
        ));
    }
    Ok(())
}

fn check_finite(name: &str, v: &[f64], start: f64, ts: f64) -> Result<()> {
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(Error::data(format!(
            "channel `{name}` has a non-finite value ({}) at t = {:.6} s; \
             choose a window without it or clean the data",
            v[k],
            start + ts * k as f64
        )));
    }
    Ok(())
}

fn check_gaps(c: &Channel, start: f64, end: f64, ts: f64, max_periods: f64) -> Result<()> {
    let period = c.median_period().unwrap_or(ts).max(ts);
    let limit = max_periods * period;
    let first = c.time.partition_point(|t| *t < start).saturating_sub(1);
    for w in c.time[first..].windows(2) {
        if w[0] > end {
            break;
        }
        let gap = w[1] - w[0];
        if gap > limit && w[1] > start {
            return Err(Error::data(format!(
                "channel `{}` has a gap of {gap:.4} s starting at t = {:.4} s (more than {max_periods} \
                 sample periods); choose a window that avoids it with --start/--end",
                c.name, w[0]
            )));
        }
        if gap.is_nan() || gap <= 0.0 {
            return Err(Error::data(format!(
                "channel `{}` has time stamps that do not increase at t = {:.6} s",
                c.name, w[0]
            )));
        }
    }
    Ok(())
}

/// Values of `c` at `start + k ts`, k < n, by a single forward scan.
fn resample(c: &Channel, start: f64, ts: f64, n: usize, mode: Interp) -> Vec<f64> {
    let t = &c.time;
    let v = &c.values;
    let tol = 1e-6 * ts;
    let mut out = Vec::with_capacity(n);
    let mut j = 0usize;
    for k in 0..n {
        let tk = start + ts * k as f64;
        while j + 1 < t.len() && t[j + 1] <= tk + tol {
            j += 1;
        }
        let exact = (t[j] - tk).abs() <= tol;
        let val = if exact || j + 1 >= t.len() || t[j] > tk {
            v[j]
        } else {
            match mode {
                Interp::Zoh => v[j],
                Interp::Linear => {
                    let f = (tk - t[j]) / (t[j + 1] - t[j]);
                    v[j] + f * (v[j + 1] - v[j])
                }
            }
        };
        out.push(val);
    }
    out
}

fn remove_mean(x: &mut [f64]) {
    if x.is_empty() {
        return;
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    x.iter_mut().for_each(|v| *v -= m);
}

fn remove_line(x: &mut [f64]) {
    let n = x.len();
    if n < 2 {
        remove_mean(x);
        return;
    }
    let nf = n as f64;
    let tm = (nf - 1.0) / 2.0;
    let xm = x.iter().sum::<f64>() / nf;
    let mut sxy = 0.0;
    let mut sxx = 0.0;
    for (i, v) in x.iter().enumerate() {
        let d = i as f64 - tm;
        sxy += d * (v - xm);
        sxx += d * d;
    }
    let slope = sxy / sxx;
    for (i, v) in x.iter_mut().enumerate() {
        *v -= xm + slope * (i as f64 - tm);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ch(name: &str, t: Vec<f64>, v: Vec<f64>) -> Channel {
        Channel {
            name: name.into(),
            unit: None,
            time: t,
            values: v,
        }
    }

    fn log() -> FlightLog {
        let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.1).collect();
        let slow: Vec<f64> = (0..50).map(|k| k as f64 * 0.2).collect();
        FlightLog {
            channels: vec![
                ch("y", t.clone(), t.iter().map(|x| 2.0 * x).collect()),
                ch("a", slow.clone(), slow.iter().map(|x| x + 1.0).collect()),
                ch("b", t.clone(), vec![1.0; 100]),
            ],
            ..FlightLog::default()
        }
    }

    #[test]
    fn uniform_channels_are_copied_without_interpolation() {
        let ds =
            Dataset::from_log(&log(), &DatasetSpec::new(vec!["b".into()], "y".into())).unwrap();
        assert_eq!(ds.len(), 100);
        assert!((ds.sample_time - 0.1).abs() < 1e-12);
        assert!((ds.output[37] - 2.0 * 3.7).abs() < 1e-12);
    }

    #[test]
    fn slower_input_is_held_and_the_combination_is_applied() {
        let spec = DatasetSpec::new(vec!["2*a - b + 0.5".into()], "y".into());
        let ds = Dataset::from_log(&log(), &spec).unwrap();
        // t = 0.3: a held at its t = 0.2 value 1.2; 2*1.2 - 1 + 0.5 = 1.9
        assert!((ds.inputs[0][3] - 1.9).abs() < 1e-12, "{}", ds.inputs[0][3]);
    }

    #[test]
    fn window_outside_the_data_is_refused_with_both_ranges() {
        let spec =
            DatasetSpec::new(vec!["b".into()], "y".into()).with_window(Some(5.0), Some(50.0));
        let err = Dataset::from_log(&log(), &spec).unwrap_err().to_string();
        assert!(err.contains("outside the data"), "{err}");
    }

    #[test]
    fn gap_is_reported_with_its_start_and_length() {
        let mut l = log();
        let t: Vec<f64> = (0..100)
            .map(|k| {
                if k < 50 {
                    k as f64 * 0.1
                } else {
                    3.0 + k as f64 * 0.1
                }
            })
            .collect();
        l.channels[0] = ch("y", t, vec![0.0; 100]);
        let spec = DatasetSpec::new(vec!["b".into()], "y".into()).with_window(Some(0.0), Some(9.0));
        let err = Dataset::from_log(&l, &spec).unwrap_err().to_string();
        assert!(
            err.contains("gap of 3.1000 s starting at t = 4.9000"),
            "{err}"
        );
    }

    #[test]
    fn constant_input_is_reported_as_not_exciting() {
        let ds =
            Dataset::from_log(&log(), &DatasetSpec::new(vec!["b".into()], "y".into())).unwrap();
        let err = ds.require_excited_inputs().unwrap_err().to_string();
        assert!(err.contains("does not excite"), "{err}");
    }
}
