//! Flight logs as decoders deliver them: metadata plus named channels, each a time vector in
//! seconds and a value vector with a unit.
//!
//! The channels of one message stream (a ULog topic instance, a DataFlash message type and
//! instance, an MCAP channel, a tlog message) are sampled at the same instants, so their time
//! vector is shared: [`Times`] is a reference-counted vector, cloned in O(1). Without sharing a
//! decoder writes one f64 of time per f64 of value, doubling its output and, for logs of
//! hundreds of MB, spending as long in page faults as in decoding. Channels that happen to
//! share a [`Times`] can be recognised with [`Times::ptr_eq`] (one topic per group on export).

use std::collections::BTreeMap;
use std::io::Read;
use std::ops::Deref;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Sample times in seconds, immutable and shared by every channel of one message stream.
///
/// Derefs to `[f64]`; build it from a `Vec<f64>` (`.into()`, which keeps the vector's buffer:
/// no copy, as a decoder's time column is often the largest vector it has) or an iterator
/// (`collect()`), clone it to give another channel the same instants without copying them.
/// Equality compares the values, serde reads and writes a plain sequence of numbers.
#[derive(Clone, Default, PartialEq)]
pub struct Times(Arc<Vec<f64>>);

impl Times {
    /// True when `a` and `b` are the same shared vector (not merely equal values).
    pub fn ptr_eq(a: &Times, b: &Times) -> bool {
        Arc::ptr_eq(&a.0, &b.0)
    }

    /// The times as a slice.
    pub fn as_slice(&self) -> &[f64] {
        &self.0
    }
}

impl Deref for Times {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.0
    }
}

impl AsRef<[f64]> for Times {
    fn as_ref(&self) -> &[f64] {
        &self.0
    }
}

impl From<Vec<f64>> for Times {
    fn from(v: Vec<f64>) -> Self {
        Times(Arc::new(v))
    }
}

impl From<&[f64]> for Times {
    fn from(v: &[f64]) -> Self {
        Times(Arc::new(v.to_vec()))
    }
}

impl<const N: usize> From<[f64; N]> for Times {
    fn from(v: [f64; N]) -> Self {
        Times(Arc::new(v.to_vec()))
    }
}

impl FromIterator<f64> for Times {
    fn from_iter<I: IntoIterator<Item = f64>>(iter: I) -> Self {
        Times(Arc::new(iter.into_iter().collect()))
    }
}

impl<'a> IntoIterator for &'a Times {
    type Item = &'a f64;
    type IntoIter = std::slice::Iter<'a, f64>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl PartialEq<[f64]> for Times {
    fn eq(&self, other: &[f64]) -> bool {
        *self.0 == *other
    }
}

impl PartialEq<Vec<f64>> for Times {
    fn eq(&self, other: &Vec<f64>) -> bool {
        *self.0 == **other
    }
}

impl<const N: usize> PartialEq<[f64; N]> for Times {
    fn eq(&self, other: &[f64; N]) -> bool {
        *self.0 == *other
    }
}

impl std::fmt::Debug for Times {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.0.iter()).finish()
    }
}

impl Serialize for Times {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.as_ref().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Times {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        Vec::<f64>::deserialize(d).map(Times::from)
    }
}

/// One named signal: strictly increasing times (s) and values of the same length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Channel {
    /// Canonical name, e.g. `IMU[0]/GyrX` or `vehicle_angular_velocity[0]/xyz[0]`.
    pub name: String,
    /// Unit where the log says, e.g. `rad/s`.
    pub unit: Option<String>,
    /// Sample times in seconds from the log's origin, shared with the other channels of the
    /// same message stream (see [`Times`]).
    pub time: Times,
    /// Sample values.
    pub values: Vec<f64>,
}

impl Channel {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// True when the channel has no samples.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// Median sample period (s), `None` with fewer than two samples.
    pub fn median_period(&self) -> Option<f64> {
        median_period(&self.time)
    }

    /// Mean rate in Hz over the channel's span, `None` with fewer than two samples.
    pub fn rate_hz(&self) -> Option<f64> {
        let n = self.time.len();
        if n < 2 {
            return None;
        }
        let span = self.time[n - 1] - self.time[0];
        (span > 0.0).then(|| (n - 1) as f64 / span)
    }
}

/// Median of successive differences of `t`, as its [`nominal_period`].
pub fn median_period(t: &[f64]) -> Option<f64> {
    if t.len() < 2 {
        return None;
    }
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(nominal_period(*m))
}

/// The nominal value of a measured period: `ts` rounded to 9 significant digits when that
/// moves it by at most 1e-9 of itself, which is the rounding noise of differencing times
/// (`0.020000000000003126` -> `0.02`); any other value is kept as measured.
pub fn nominal_period(ts: f64) -> f64 {
    if !(ts.is_finite() && ts > 0.0) {
        return ts;
    }
    let digits = 8 - ts.log10().floor() as i32;
    let p = 10f64.powi(digits);
    let r = if digits >= 0 {
        (ts * p).round() / p
    } else {
        (ts / 10f64.powi(-digits)).round() * 10f64.powi(-digits)
    };
    if (r - ts).abs() <= 1e-9 * ts { r } else { ts }
}

/// A stretch of the log spent in one flight mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeSegment {
    /// Mode name (or number as text when the log gives only a number).
    pub mode: String,
    /// Start (s).
    pub start: f64,
    /// End (s); the log's end for the last segment.
    pub end: f64,
}

/// A text message logged during flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogMessage {
    /// Time (s).
    pub time: f64,
    /// Severity or level as the log states it, where it does.
    pub level: Option<String>,
    /// The text.
    pub text: String,
}

/// What a log says about itself.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    /// Vehicle identity where the log has one (PX4 `sys_uuid`, ArduPilot board id, ...).
    pub vehicle: Option<String>,
    /// Wall-clock start as the log records it (ISO 8601 or microseconds since the epoch).
    pub start_time: Option<String>,
    /// The time origin: the raw time stamp, in integer nanoseconds of the log's own clock,
    /// that channel time 0 stands for. Decoders whose clock is the Unix epoch (MCAP, tlog,
    /// CSV epoch columns) take the log's first time stamp, so channel times stay small and
    /// exact in f64; boot clocks (ULog, DataFlash) keep boot as 0. `None` when unknown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin_ns: Option<i64>,
    /// [`Metadata::origin_ns`] as RFC 3339 UTC (nanoseconds), when the clock is the Unix epoch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<String>,
    /// Free-form key/value information (system name, hardware, software version, ...).
    pub info: BTreeMap<String, String>,
    /// Vehicle parameters (PX4 params, ArduPilot PARM).
    pub parameters: BTreeMap<String, f64>,
    /// Flight-mode segments in time order.
    pub modes: Vec<ModeSegment>,
    /// Logged text messages.
    pub messages: Vec<LogMessage>,
}

/// A decoded log: metadata, channels and the warnings the decoder raised.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FlightLog {
    /// Decoder id that produced it (`csv`, `ulog`, ...).
    pub format: String,
    /// What the log says about itself.
    pub metadata: Metadata,
    /// The channels, in the order the decoder met them.
    pub channels: Vec<Channel>,
    /// Problems that did not stop decoding (truncated tail, dropouts, skipped messages).
    pub warnings: Vec<String>,
}

impl FlightLog {
    /// Looks a channel up by canonical name; `topic/field` also finds instance 0
    /// (`topic[0]/field`), as DESIGN.md promises.
    pub fn channel(&self, name: &str) -> Option<&Channel> {
        if let Some(c) = self.channels.iter().find(|c| c.name == name) {
            return Some(c);
        }
        let (head, tail) = name.split_once('/')?;
        if head.ends_with(']') {
            return None;
        }
        let with_instance = format!("{head}[0]/{tail}");
        self.channels.iter().find(|c| c.name == with_instance)
    }

    /// Like [`FlightLog::channel`] but an error with a close-name hint when absent.
    pub fn require(&self, name: &str) -> Result<&Channel> {
        self.channel(name).ok_or_else(|| Error::UnknownChannel {
            name: name.to_string(),
            hint: self.hint_for(name),
        })
    }

    fn hint_for(&self, name: &str) -> String {
        let lower = name.to_ascii_lowercase();
        let best = self
            .channels
            .iter()
            .map(|c| {
                let full = c.name.to_ascii_lowercase();
                let short = full.replacen("[0]/", "/", 1);
                let d = edit_distance(&lower, &full).min(edit_distance(&lower, &short));
                (d, &c.name)
            })
            .min_by_key(|(d, _)| *d);
        match best {
            Some((d, n)) if d <= (name.len() / 3).max(2) => format!("; did you mean `{n}`?"),
            _ if self.channels.is_empty() => "; the log has no channels".to_string(),
            _ => {
                let list: Vec<&str> = self
                    .channels
                    .iter()
                    .take(8)
                    .map(|c| c.name.as_str())
                    .collect();
                let more = if self.channels.len() > 8 { ", ..." } else { "" };
                format!(
                    "; the log has {}{more} (`sysid channels FILE` lists them all)",
                    list.join(", ")
                )
            }
        }
    }

    /// Time span (first, last) over all channels, `None` for a log without samples.
    pub fn span(&self) -> Option<(f64, f64)> {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for c in &self.channels {
            if let (Some(a), Some(b)) = (c.time.first(), c.time.last()) {
                lo = lo.min(*a);
                hi = hi.max(*b);
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// Options a decoder may use; each decoder ignores what does not apply to its format.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DecodeOptions {
    /// Column to use as time (CSV); default `t`, `time` or `timestamp`.
    pub time_column: Option<String>,
    /// Column names for a headerless file (CSV, DaISy `.dat`).
    pub columns: Option<Vec<String>>,
    /// Sample time (s) for a file without a time column.
    pub sample_time: Option<f64>,
    /// Time messages by their own `header.stamp` instead of the log's record time, where the
    /// format has both (MCAP with ROS 2 messages).
    pub header_stamp: bool,
}

/// A decoder plugin: turns the bytes of one log format into a [`FlightLog`].
pub trait Decoder: Send + Sync {
    /// Stable id, e.g. `csv`, `ulog`.
    fn id(&self) -> &'static str;
    /// One line for listings.
    fn summary(&self) -> &'static str;
    /// True when the first bytes of a file (up to 4 KiB) look like this format.
    fn sniff(&self, head: &[u8]) -> bool;
    /// Decodes a whole log. Must never panic and never allocate from an unchecked length.
    fn decode(&self, reader: &mut dyn Read, options: &DecodeOptions) -> Result<FlightLog>;
    /// Decodes a whole log already in memory: the same log as [`Decoder::decode`] on a reader
    /// of these bytes. The default does exactly that; a decoder overrides it when it can read
    /// the bytes in place (no copy into a read window or into buffers of its own).
    fn decode_bytes(&self, bytes: &[u8], options: &DecodeOptions) -> Result<FlightLog> {
        self.decode(&mut &bytes[..], options)
    }
}

/// Picks the decoder whose `sniff` accepts `head`, first match in registry order.
pub fn detect<'a>(decoders: &'a [Box<dyn Decoder>], head: &[u8]) -> Option<&'a dyn Decoder> {
    decoders.iter().find(|d| d.sniff(head)).map(|d| d.as_ref())
}

#[cfg(test)]
mod nominal_tests {
    use super::*;

    #[test]
    fn measured_periods_snap_to_their_nominal_value_only_within_rounding_noise() {
        assert_eq!(nominal_period(0.020000000000003126), 0.02);
        assert_eq!(nominal_period(0.0035800000000000003), 0.00358);
        assert_eq!(nominal_period(0.065), 0.065);
        assert_eq!(nominal_period(1e-5 + 1e-20), 1e-5);
        // A real jitter is kept.
        assert_eq!(nominal_period(0.0200001), 0.0200001);
        let third = 1.0 / 3.0;
        assert!((nominal_period(third) - third).abs() <= 1e-9 * third);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log() -> FlightLog {
        FlightLog {
            channels: vec![Channel {
                name: "IMU[0]/GyrX".into(),
                unit: None,
                time: vec![0.0, 1.0].into(),
                values: vec![0.0, 1.0],
            }],
            ..FlightLog::default()
        }
    }

    #[test]
    fn topic_without_instance_finds_instance_zero() {
        assert!(log().channel("IMU/GyrX").is_some());
        assert!(log().channel("IMU[1]/GyrX").is_none());
    }

    #[test]
    fn cloned_times_share_one_vector_and_serialize_as_plain_numbers() {
        let t = Times::from(vec![0.0, 0.5, 1.0]);
        let shared = t.clone();
        assert!(Times::ptr_eq(&t, &shared));
        assert!(!Times::ptr_eq(&t, &Times::from(vec![0.0, 0.5, 1.0])));
        assert_eq!(t, Times::from(vec![0.0, 0.5, 1.0]));
        let json = serde_json::to_string(&t).unwrap();
        assert_eq!(json, "[0.0,0.5,1.0]");
        let back: Times = serde_json::from_str(&json).unwrap();
        assert_eq!(back, t);
        assert_eq!(log().channels[0].rate_hz(), Some(1.0));
    }

    #[test]
    fn unknown_channel_suggests_the_closest_name() {
        let err = log().require("IMU/GyrY").unwrap_err().to_string();
        assert!(err.contains("did you mean `IMU[0]/GyrX`"), "{err}");
    }
}
