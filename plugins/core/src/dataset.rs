//! `Dataset`: the uniformly sampled input/output record an estimator sees, built from a
//! [`FlightLog`] by channel selection (expressions), resampling onto one grid, a time window and
//! optional detrending.
//!
//! Gaps longer than a few sample periods are never bridged silently: building fails and the
//! error names the channel, the gap's start and its length, unless the spec asks to split at
//! gaps ([`DatasetSpec::split_gaps`], `--split-gaps`). Then every gap-free piece gets its own
//! grid and becomes a [`Segment`] of the one dataset: no sample is ever interpolated across a
//! gap, pieces shorter than [`MIN_SEGMENT_SAMPLES`] are dropped with a warning
//! ([`Dataset::warnings`]), and estimators treat the segments as separate experiments of the
//! same system (no regressor, filter or recursion reaches across a boundary). Detrending is
//! then per segment: separate experiments have separate operating points.

use std::ops::Range;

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
    /// A gap longer than this many sample periods stops the build (default 5), or, with
    /// `split_gaps`, ends a segment.
    pub max_gap_periods: f64,
    /// Split at gaps into separate segments instead of refusing them (default false).
    #[serde(default)]
    pub split_gaps: bool,
    /// The closed loop's external input (a rate or attitude target, a pilot stick), carried
    /// onto the grid like the inputs; estimators that identify in closed loop use it
    /// ([`Dataset::reference`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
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
            split_gaps: false,
            reference: None,
        }
    }

    /// The same spec over another window (validation segments).
    pub fn with_window(&self, start: Option<f64>, end: Option<f64>) -> Self {
        let mut s = self.clone();
        s.window = Window { start, end };
        s
    }
}

/// One contiguous, uniformly sampled piece of a [`Dataset`]: rows `start..start + len` of every
/// signal. A dataset built without gaps has exactly one segment covering all rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// First row.
    pub start: usize,
    /// Number of rows.
    pub len: usize,
    /// Time of the first row (s from the log's origin).
    pub t0: f64,
}

impl Segment {
    /// One past the last row.
    pub fn end(&self) -> usize {
        self.start + self.len
    }

    /// The rows `start..end`.
    pub fn rows(&self) -> Range<usize> {
        self.start..self.end()
    }
}

/// Shortest segment kept when splitting at gaps: shorter pieces are dropped with a warning.
pub const MIN_SEGMENT_SAMPLES: usize = 10;

/// A uniformly sampled multi-input single-output record, in one or more segments
/// ([`Dataset::segments`]) that share the grid period and the channels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "DatasetRepr")]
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
    /// The closed loop's external input on the same grid (as long as `output`), when the
    /// spec named one: a rate or attitude target or a pilot stick that drives the loop
    /// independently of the noise. Estimators that identify in closed loop use it as an
    /// instrument or a first-stage input; the others ignore it.
    pub reference: Option<Vec<f64>>,
    /// Name of the reference (the expression as given, canonicalised).
    pub reference_name: Option<String>,
    /// Contiguous pieces, in row order, tiling `0..len` (one without gaps).
    segments: Vec<Segment>,
    /// What the user should know about how the dataset was built (dropped pieces).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    warnings: Vec<String>,
}

/// The serialised form: `segments` may be missing (records written before segments existed).
#[derive(Deserialize)]
struct DatasetRepr {
    sample_time: f64,
    start: f64,
    input_names: Vec<String>,
    output_name: String,
    inputs: Vec<Vec<f64>>,
    output: Vec<f64>,
    detrend: Detrend,
    #[serde(default)]
    reference: Option<Vec<f64>>,
    #[serde(default)]
    reference_name: Option<String>,
    #[serde(default)]
    segments: Vec<Segment>,
    #[serde(default)]
    warnings: Vec<String>,
}

impl From<DatasetRepr> for Dataset {
    fn from(r: DatasetRepr) -> Self {
        let n = r.output.len();
        let tiles = !r.segments.is_empty()
            && r.segments[0].start == 0
            && r.segments.windows(2).all(|w| w[0].end() == w[1].start)
            && r.segments.last().is_some_and(|s| s.end() == n);
        let segments = if tiles {
            r.segments
        } else {
            vec![Segment {
                start: 0,
                len: n,
                t0: r.start,
            }]
        };
        Dataset {
            sample_time: r.sample_time,
            start: r.start,
            input_names: r.input_names,
            output_name: r.output_name,
            inputs: r.inputs,
            output: r.output,
            detrend: r.detrend,
            reference: r.reference,
            reference_name: r.reference_name,
            segments,
            warnings: r.warnings,
        }
    }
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
        let len = output.len();
        Ok(Dataset {
            sample_time,
            start: 0.0,
            input_names,
            output_name,
            inputs,
            output,
            detrend: Detrend::None,
            reference: None,
            reference_name: None,
            segments: vec![Segment {
                start: 0,
                len,
                t0: 0.0,
            }],
            warnings: Vec::new(),
        })
    }

    /// The same dataset with `values` as the closed loop's reference (see
    /// [`Dataset::reference`]), checked: as long as the output, finite.
    pub fn with_reference(mut self, name: impl Into<String>, values: Vec<f64>) -> Result<Self> {
        let name = name.into();
        if values.len() != self.output.len() {
            return Err(Error::arg(
                "--reference",
                format!(
                    "reference `{name}` has {} samples, the output {}",
                    values.len(),
                    self.output.len()
                ),
            ));
        }
        check_finite(&name, &values, self.start, self.sample_time)?;
        self.reference = Some(values);
        self.reference_name = Some(name);
        Ok(self)
    }

    /// Joins datasets recorded separately (separate experiments of one system) into one
    /// dataset whose segments are theirs, in the order given. Every part must have the same
    /// sample time, input names and output name; times keep each part's own (`start`).
    ///
    /// Errors ([`Error::InvalidArgument`]): no parts, or parts that differ in sample time or
    /// channels.
    pub fn concat(parts: &[Dataset]) -> Result<Self> {
        let Some(first) = parts.first() else {
            return Err(Error::arg("datasets", "give at least one dataset to join"));
        };
        let mut out = first.clone();
        for p in &parts[1..] {
            let same_ts = (p.sample_time - first.sample_time).abs()
                <= 1e-9 * first.sample_time.abs().max(p.sample_time.abs());
            if !same_ts {
                return Err(Error::arg(
                    "datasets",
                    format!(
                        "the datasets have different sample times ({} s and {} s); resample \
                         them onto one grid first",
                        first.sample_time, p.sample_time
                    ),
                ));
            }
            if p.input_names != first.input_names
                || p.output_name != first.output_name
                || p.reference_name != first.reference_name
            {
                return Err(Error::arg(
                    "datasets",
                    format!(
                        "the datasets have different channels ({} -> {} and {} -> {}); join \
                         records of the same inputs and output",
                        first.input_names.join(", "),
                        first.output_name,
                        p.input_names.join(", "),
                        p.output_name
                    ),
                ));
            }
            let offset = out.len();
            for seg in p.segments() {
                out.segments.push(Segment {
                    start: offset + seg.start,
                    len: seg.len,
                    t0: p.time(seg.start),
                });
            }
            for (acc, u) in out.inputs.iter_mut().zip(&p.inputs) {
                acc.extend_from_slice(u);
            }
            out.output.extend_from_slice(&p.output);
            if let (Some(acc), Some(r)) = (out.reference.as_mut(), p.reference.as_ref()) {
                acc.extend_from_slice(r);
            }
            out.warnings.extend(p.warnings.iter().cloned());
        }
        out.segments.retain(|s| s.len > 0);
        if out.segments.is_empty() {
            out.segments.push(Segment {
                start: 0,
                len: 0,
                t0: out.start,
            });
        }
        out.segments[0].t0 = out.start;
        if parts.iter().any(|p| p.detrend != first.detrend) {
            out.detrend = Detrend::None;
        }
        Ok(out)
    }

    /// The contiguous pieces of the record, in row order, tiling `0..len`: one segment unless
    /// the dataset was split at gaps or joined from separate records. No regressor, filter or
    /// recursion may reach from one segment into another.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Rows `segment.start + history .. segment.end` of every segment longer than `history`:
    /// the rows on which a model needing `history` past samples can be evaluated without
    /// reaching across a segment boundary. With one segment this is `history..len`.
    pub fn rows_with_history(&self, history: usize) -> Vec<Range<usize>> {
        self.segments
            .iter()
            .filter(|s| s.len > history)
            .map(|s| s.start + history..s.end())
            .collect()
    }

    /// Warnings about how the dataset was built (pieces between gaps that were too short and
    /// were dropped); empty for most datasets.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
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
        self.time(self.len().saturating_sub(1))
    }

    /// Time of sample `k`: `start + k Ts` in the first segment, `t0 + (k - start) Ts` of its
    /// segment after a gap.
    pub fn time(&self, k: usize) -> f64 {
        let i = self.segments.partition_point(|s| s.start <= k);
        match i {
            0 | 1 => self.start + self.sample_time * k as f64,
            _ => {
                let s = &self.segments[i - 1];
                s.t0 + self.sample_time * (k - s.start) as f64
            }
        }
    }

    /// Samples `[from, to)` as a new dataset (for estimation/validation splits in code); the
    /// segments are cut to the range.
    pub fn slice(&self, from: usize, to: usize) -> Result<Self> {
        if from >= to || to > self.len() {
            return Err(Error::arg(
                "window",
                format!("samples {from}..{to} are outside 0..{}", self.len()),
            ));
        }
        let start = self.time(from);
        let mut segments: Vec<Segment> = self
            .segments
            .iter()
            .filter_map(|s| {
                let a = s.start.max(from);
                let b = s.end().min(to);
                (a < b).then(|| Segment {
                    start: a - from,
                    len: b - a,
                    t0: self.time(a),
                })
            })
            .collect();
        if segments.is_empty() {
            segments.push(Segment {
                start: 0,
                len: to - from,
                t0: start,
            });
        }
        segments[0].t0 = start;
        Ok(Dataset {
            sample_time: self.sample_time,
            start,
            input_names: self.input_names.clone(),
            output_name: self.output_name.clone(),
            inputs: self.inputs.iter().map(|u| u[from..to].to_vec()).collect(),
            output: self.output[from..to].to_vec(),
            detrend: self.detrend,
            reference: self.reference.as_ref().map(|r| r[from..to].to_vec()),
            reference_name: self.reference_name.clone(),
            segments,
            warnings: self.warnings.clone(),
        })
    }

    /// Applies `detrend` to every signal in place, segment by segment: separate experiments
    /// have separate operating points, so each segment loses its own mean or line.
    pub fn apply_detrend(&mut self, detrend: Detrend) {
        let remove: fn(&mut [f64]) = match detrend {
            Detrend::None => {
                self.detrend = detrend;
                return;
            }
            Detrend::Mean => remove_mean,
            Detrend::Linear => remove_line,
        };
        // Clamped: the signals are public fields and a caller may have shortened one.
        let clamp = |x: &mut Vec<f64>, seg: &Segment| {
            let n = x.len();
            let (a, b) = (seg.start.min(n), seg.end().min(n));
            remove(&mut x[a..b]);
        };
        for seg in &self.segments {
            for u in &mut self.inputs {
                clamp(u, seg);
            }
            if let Some(r) = &mut self.reference {
                clamp(r, seg);
            }
            clamp(&mut self.output, seg);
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
        let ref_expr = match &spec.reference {
            Some(r) => Some(ChannelExpr::parse(r, log).map_err(|e| match e {
                Error::InvalidArgument { reason, .. } => Error::arg("--reference", reason),
                other => other,
            })?),
            None => None,
        };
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
        for e in in_exprs
            .iter()
            .chain(std::iter::once(&out_expr))
            .chain(ref_expr.as_ref())
        {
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
        let tol = GRID_TOLERANCE * ts;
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
        let mut warnings = Vec::new();
        let segments = if spec.split_gaps {
            let mut gaps = Vec::new();
            for c in &used {
                gaps.extend(find_gaps(c, start, end, ts, spec.max_gap_periods, false)?);
            }
            split_at_gaps(gaps, start, end, ts, &mut warnings)?
        } else {
            for c in &used {
                find_gaps(c, start, end, ts, spec.max_gap_periods, true)?;
            }
            vec![Segment {
                start: 0,
                len: n,
                t0: start,
            }]
        };
        let n = segments.last().map_or(0, Segment::end);
        let grid_val = |c: &Channel, mode: Interp| -> Result<Vec<f64>> {
            let mut v = Vec::with_capacity(n);
            for seg in &segments {
                let from = v.len();
                resample_into(c, seg.t0, ts, seg.len, mode, &mut v);
                check_finite(&c.name, &v[from..], seg.t0, ts)?;
            }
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
        let reference = ref_expr
            .as_ref()
            .map(|e| combine(e, spec.input_interp))
            .transpose()?;
        let mut ds = Dataset {
            sample_time: ts,
            start: segments[0].t0,
            input_names: in_exprs.iter().map(ToString::to_string).collect(),
            output_name: out_expr.to_string(),
            inputs,
            output,
            detrend: Detrend::None,
            reference,
            reference_name: ref_expr.as_ref().map(ToString::to_string),
            segments,
            warnings,
        };
        ds.apply_detrend(spec.detrend);
        Ok(ds)
    }
}

/// The gap-free pieces of `[start, end]` once the (open) `gaps` are cut out, as segments on
/// their own grids starting at each piece's first time. Pieces shorter than
/// [`MIN_SEGMENT_SAMPLES`] are dropped with one warning; none left is an error.
fn split_at_gaps(
    mut gaps: Vec<(f64, f64)>,
    start: f64,
    end: f64,
    ts: f64,
    warnings: &mut Vec<String>,
) -> Result<Vec<Segment>> {
    gaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    let count = |a: f64, b: f64| ((b - a) / ts + 1e-6).floor() as usize + 1;
    let mut pieces: Vec<(f64, f64)> = Vec::new();
    let mut cur = start;
    for (a, b) in gaps {
        if cur > end {
            break;
        }
        if a >= cur {
            pieces.push((cur, a.min(end)));
        }
        cur = cur.max(b);
    }
    if cur <= end {
        pieces.push((cur, end));
    }
    let mut segments = Vec::new();
    let mut dropped: Vec<(f64, f64, usize)> = Vec::new();
    for (a, b) in pieces {
        let len = count(a, b);
        if len < MIN_SEGMENT_SAMPLES {
            dropped.push((a, b, len));
            continue;
        }
        let from = segments.last().map_or(0, Segment::end);
        segments.push(Segment {
            start: from,
            len,
            t0: a,
        });
    }
    if segments.is_empty() {
        let longest = dropped.iter().map(|d| d.2).max().unwrap_or(0);
        return Err(Error::data(format!(
            "every piece between the gaps in {start}..{end} s is shorter than \
             {MIN_SEGMENT_SAMPLES} samples at Ts = {ts} s ({} pieces, the longest {longest} \
             samples); choose a window with longer stretches without gaps or a smaller --ts",
            dropped.len()
        )));
    }
    if !dropped.is_empty() {
        const SHOWN: usize = 5;
        let list: Vec<String> = dropped
            .iter()
            .take(SHOWN)
            .map(|(a, b, len)| format!("{a:.4}..{b:.4} s ({len} samples)"))
            .collect();
        let more = if dropped.len() > SHOWN {
            format!(" and {} more", dropped.len() - SHOWN)
        } else {
            String::new()
        };
        warnings.push(format!(
            "dropped {} piece(s) between gaps shorter than {MIN_SEGMENT_SAMPLES} samples: \
             {}{more}; the fit uses the {} remaining segment(s)",
            dropped.len(),
            list.join(", "),
            segments.len()
        ));
    }
    Ok(segments)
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

/// The gaps `(last time before, first time after)` of `c` longer than `max_periods` of its
/// period that touch `[start, end]`; with `refuse`, the first one is an error instead. Time
/// stamps that do not increase are always an error.
fn find_gaps(
    c: &Channel,
    start: f64,
    end: f64,
    ts: f64,
    max_periods: f64,
    refuse: bool,
) -> Result<Vec<(f64, f64)>> {
    let period = c.median_period().unwrap_or(ts).max(ts);
    let limit = max_periods * period;
    let first = c.time.partition_point(|t| *t < start).saturating_sub(1);
    let mut gaps = Vec::new();
    for w in c.time[first..].windows(2) {
        if w[0] > end {
            break;
        }
        let gap = w[1] - w[0];
        if gap > limit && w[1] > start {
            if refuse {
                return Err(Error::data(format!(
                    "channel `{}` has a gap of {gap:.4} s starting at t = {:.4} s (more than \
                     {max_periods} sample periods); choose a window that avoids it with \
                     --start/--end, or pass --split-gaps to fit the pieces as separate segments",
                    c.name, w[0]
                )));
            }
            gaps.push((w[0], w[1]));
        }
        if gap.is_nan() || gap <= 0.0 {
            return Err(Error::data(format!(
                "channel `{}` has time stamps that do not increase at t = {:.6} s",
                c.name, w[0]
            )));
        }
    }
    Ok(gaps)
}

/// How close (as a fraction of the grid period) a sample must lie to a grid point to count as
/// at it: resampling is exact for samples on the grid up to this rounding, so a channel logged
/// on the grid is copied, never held or interpolated.
pub const GRID_TOLERANCE: f64 = 1e-6;

/// Appends the values of `c` at `start + k ts`, k < n, by a single forward scan from the last
/// sample at or before `start`.
fn resample_into(c: &Channel, start: f64, ts: f64, n: usize, mode: Interp, out: &mut Vec<f64>) {
    let t = &c.time;
    let v = &c.values;
    let tol = GRID_TOLERANCE * ts;
    // Where the scan from 0 would stand at k = 0 (the times increase).
    let mut j = t.partition_point(|x| *x <= start + tol).saturating_sub(1);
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
            time: t.into(),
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

    /// Two runs: 0..10 s and 20..30 s at 10 Hz (output) and 5 Hz (input), offsets 5 and -3.
    fn two_runs() -> FlightLog {
        let t: Vec<f64> = (0..=100)
            .map(|k| k as f64 * 0.1)
            .chain((0..=100).map(|k| 20.0 + k as f64 * 0.1))
            .collect();
        let y: Vec<f64> = t
            .iter()
            .map(|t| if *t < 15.0 { 5.0 + t } else { -3.0 + 0.5 * t })
            .collect();
        let tu: Vec<f64> = (0..=50)
            .map(|k| k as f64 * 0.2)
            .chain((0..=50).map(|k| 20.0 + k as f64 * 0.2))
            .collect();
        let u: Vec<f64> = tu.iter().map(|t| (t * 1.3).sin()).collect();
        FlightLog {
            channels: vec![ch("y", t, y), ch("u", tu, u)],
            ..FlightLog::default()
        }
    }

    #[test]
    fn two_runs_ten_seconds_apart_are_refused_naming_the_gap_and_the_way_out() {
        let spec = DatasetSpec::new(vec!["u".into()], "y".into());
        let err = Dataset::from_log(&two_runs(), &spec)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("gap of 10.0000 s starting at t = 10.0000 s"),
            "{err}"
        );
        assert!(err.contains("--split-gaps"), "{err}");
    }

    #[test]
    fn split_gaps_gives_two_segments_without_samples_inside_the_gap() {
        let mut spec = DatasetSpec::new(vec!["u".into()], "y".into());
        spec.split_gaps = true;
        let ds = Dataset::from_log(&two_runs(), &spec).unwrap();
        let segs = ds.segments();
        assert_eq!(segs.len(), 2, "{segs:?}");
        assert_eq!((segs[0].start, segs[0].len), (0, 101));
        assert_eq!((segs[1].start, segs[1].len), (101, 101));
        assert!((segs[0].t0 - 0.0).abs() < 1e-12 && (segs[1].t0 - 20.0).abs() < 1e-12);
        assert_eq!(ds.len(), 202);
        assert!(ds.warnings().is_empty());
        for k in 0..ds.len() {
            let t = ds.time(k);
            assert!(
                !(t > 10.0 + 1e-9 && t < 20.0 - 1e-9),
                "sample {k} at t = {t}"
            );
            // The output is the recorded one, never a line drawn across the gap.
            let want = if t < 15.0 { 5.0 + t } else { -3.0 + 0.5 * t };
            assert!((ds.output[k] - want).abs() < 1e-9, "k={k} t={t}");
        }
        assert!((ds.time(100) - 10.0).abs() < 1e-9 && (ds.time(101) - 20.0).abs() < 1e-12);
        assert!((ds.end() - 30.0).abs() < 1e-9);
        // The input is held within its own run: at t = 20.1 s it is u(20.0), not u(10.0).
        assert!((ds.inputs[0][102] - (20.0f64 * 1.3).sin()).abs() < 1e-12);
    }

    #[test]
    fn detrending_after_a_split_removes_each_segments_own_mean_and_line() {
        let mut spec = DatasetSpec::new(vec!["u".into()], "y".into());
        spec.split_gaps = true;
        spec.detrend = Detrend::Mean;
        let ds = Dataset::from_log(&two_runs(), &spec).unwrap();
        for seg in ds.segments() {
            let y = &ds.output[seg.rows()];
            let mean = y.iter().sum::<f64>() / y.len() as f64;
            assert!(mean.abs() < 1e-9, "{seg:?}: mean {mean}");
        }
        // One mean over both runs would leave the first run at +5.75 on average.
        assert!((ds.output[0] - (-5.0)).abs() < 1e-9, "{}", ds.output[0]);
        spec.detrend = Detrend::Linear;
        let ds = Dataset::from_log(&two_runs(), &spec).unwrap();
        // Both runs are straight lines: nothing is left of either.
        assert!(ds.output.iter().all(|v| v.abs() < 1e-9));
    }

    #[test]
    fn pieces_too_short_between_gaps_are_dropped_with_a_warning() {
        let mut l = two_runs();
        // A third run of 5 samples at 40.0..40.4 s (output and input).
        let y = &mut l.channels[0];
        let mut t = y.time.to_vec();
        for k in 0..5 {
            t.push(40.0 + k as f64 * 0.1);
            y.values.push(1.0);
        }
        y.time = t.into();
        let u = &mut l.channels[1];
        let mut t = u.time.to_vec();
        for k in 0..3 {
            t.push(40.0 + k as f64 * 0.2);
            u.values.push(0.0);
        }
        u.time = t.into();
        let mut spec = DatasetSpec::new(vec!["u".into()], "y".into());
        spec.split_gaps = true;
        let ds = Dataset::from_log(&l, &spec).unwrap();
        assert_eq!(ds.segments().len(), 2);
        assert_eq!(ds.warnings().len(), 1);
        assert!(
            ds.warnings()[0].contains("40.0000..40.4000 s (5 samples)"),
            "{:?}",
            ds.warnings()
        );
        let only = spec.with_window(Some(39.95), Some(40.4));
        let err = Dataset::from_log(&l, &only).unwrap_err().to_string();
        assert!(err.contains("shorter than 10 samples"), "{err}");
    }

    #[test]
    fn slicing_and_joining_keep_each_segments_times() {
        let mut spec = DatasetSpec::new(vec!["u".into()], "y".into());
        spec.split_gaps = true;
        let ds = Dataset::from_log(&two_runs(), &spec).unwrap();
        let part = ds.slice(90, 120).unwrap();
        assert_eq!(part.segments().len(), 2);
        assert_eq!((part.segments()[1].start, part.segments()[1].len), (11, 19));
        assert!((part.time(0) - 9.0).abs() < 1e-9 && (part.time(11) - 20.0).abs() < 1e-12);
        let a = ds.slice(0, 101).unwrap();
        let b = ds.slice(101, 202).unwrap();
        assert_eq!(a.segments().len(), 1);
        let joined = Dataset::concat(&[a, b]).unwrap();
        assert_eq!(joined.segments(), ds.segments());
        assert_eq!(joined.output, ds.output);
        assert_eq!(ds.rows_with_history(3), vec![3..101, 104..202]);
        let other = Dataset::new(
            0.2,
            vec![vec![0.0; 5]],
            vec![0.0; 5],
            vec!["u".into()],
            "y".into(),
        )
        .unwrap();
        let err = Dataset::concat(&[ds.clone(), other])
            .unwrap_err()
            .to_string();
        assert!(err.contains("different sample times"), "{err}");
    }

    #[test]
    fn segments_survive_json_and_old_records_read_as_one_segment() {
        let mut spec = DatasetSpec::new(vec!["u".into()], "y".into());
        spec.split_gaps = true;
        let ds = Dataset::from_log(&two_runs(), &spec).unwrap();
        let back: Dataset = serde_json::from_str(&serde_json::to_string(&ds).unwrap()).unwrap();
        // serde_json's default float parsing may differ in the last bit: compare the layout.
        assert_eq!(back.segments(), ds.segments());
        assert_eq!(back.len(), ds.len());
        let old = r#"{"sample_time": 0.5, "start": 2.0, "input_names": ["u"], "output_name": "y",
                      "inputs": [[1.0, 2.0, 3.0]], "output": [0.0, 1.0, 0.0], "detrend": "none"}"#;
        let back: Dataset = serde_json::from_str(old).unwrap();
        assert_eq!(
            back.segments(),
            &[Segment {
                start: 0,
                len: 3,
                t0: 2.0
            }]
        );
        assert!((back.end() - 3.0).abs() < 1e-12);
        let spec: DatasetSpec = serde_json::from_value(serde_json::json!({
            "inputs": ["u"], "output": "y", "window": {"start": null, "end": null},
            "sample_time": null, "detrend": "none", "input_interp": "zoh",
            "output_interp": "linear", "max_gap_periods": 5.0
        }))
        .unwrap();
        assert!(!spec.split_gaps);
    }

    #[test]
    fn constant_input_is_reported_as_not_exciting() {
        let ds =
            Dataset::from_log(&log(), &DatasetSpec::new(vec!["b".into()], "y".into())).unwrap();
        let err = ds.require_excited_inputs().unwrap_err().to_string();
        assert!(err.contains("does not excite"), "{err}");
    }
}
