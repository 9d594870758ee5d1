//! Flight-segment checks: is the stretch of data about to be fitted clean flight?
//!
//! Run before a fit on the window it will use, they return [`Reason`]s with the time ranges
//! they are about; the report's quality judgement counts them ([`crate::quality`]) and
//! `--trim-unsafe` fits the longest stretch between them instead ([`clean_window`]).
//!
//! Generic checks, on any dataset ([`dataset_checks`]):
//!
//! | code | rule |
//! |---|---|
//! | `window_input_saturated` | a continuous-valued input (at least 20 distinct values in the window) holds one value for a stretch of at least 10 % of the window and 20 samples: a saturated actuator or a stuck command |
//! | `window_output_outliers` | output samples farther from the median than 8 times the 90th percentile of the absolute deviations from it (about 13 standard deviations of Gaussian data; a scale that stays put when excitation is intermittent, as in hover with a few manoeuvres, where the MAD would call every manoeuvre an outlier) |
//!
//! Log-aware checks, where the log has the channels ([`log_checks`]; ArduPilot DataFlash,
//! PX4 ULog and MAVLink names, also in MCAP files converted from them):
//!
//! | code | ArduPilot | PX4 | MAVLink |
//! |---|---|---|---|
//! | `window_not_airborne` | `EV/Id` events: landed until NOT_LANDED (28), again after LAND_COMPLETE (18) or DISARMED (11) | `vehicle_land_detected/landed` = 1, `vehicle_status/arming_state` not armed (2) | `EXTENDED_SYS_STATE/landed_state` = 1 (on ground) |
//! | `window_extreme_attitude` | `ATT/Roll`, `ATT/Pitch` beyond +-90 deg; `IMU/AccZ` above +0.5 g for 0.3 s (inverted) or an acceleration beyond 3 g (impact) | `vehicle_attitude/q[0..3]` beyond +-90 deg; `sensor_combined/accelerometer_m_s2[0..2]` the same | `ATTITUDE/roll`, `ATTITUDE/pitch` beyond +-pi/2 |
//! | `window_input_saturated` | a motor output (`RCOU/Ch1..8` or `RCOU/C1..8`) within 1 % of `MOT_PWM_MIN`/`MOT_PWM_MAX` (else `RC3_MIN`/`RC3_MAX`, else 1100/1900) for 0.5 s while airborne | `actuator_outputs/output[0..7]` within 1 % of `PWM_MAIN_MIN`/`PWM_MAIN_MAX` (else `PWM_MIN`/`PWM_MAX`, else 1000/2000) for 0.5 s while airborne | |
//!
//! A log-aware range starts at the last sample before the condition held (the change happened
//! somewhere after it) and lasts until the first sample where it no longer holds. Ranges
//! closer than [`MERGE_GAP`] are merged; every message names its range.

use crate::dataset::Dataset;
use crate::log::{Channel, FlightLog};
use crate::quality::{Reason, code};

/// Ranges of one finding closer than this (s) are reported as one.
pub const MERGE_GAP: f64 = 0.5;
/// Margin (s) kept clear on each side of an unsafe range when trimming: a flip or an impact
/// develops within about half a second before the attitude or the accelerometer shows it.
pub const TRIM_MARGIN: f64 = 0.5;

const G: f64 = 9.80665;

/// Merges sorted-or-not ranges that overlap or lie within `gap` of each other.
fn merge(mut ranges: Vec<(f64, f64)>, gap: f64) -> Vec<(f64, f64)> {
    ranges.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (a, b) in ranges {
        match out.last_mut() {
            Some(last) if a <= last.1 + gap => last.1 = last.1.max(b),
            _ => out.push((a, b)),
        }
    }
    out
}

/// The ranges of `c`'s samples in `[start, end]` where `pred` holds, each from the last sample
/// before it held (the change happened after that sample) to the first sample where it no
/// longer holds (a held value lasts until it changes), kept when at least `min_len` s long.
fn ranges_where(
    c: &Channel,
    start: f64,
    end: f64,
    min_len: f64,
    pred: impl Fn(usize) -> bool,
) -> Vec<(f64, f64)> {
    let t = &c.time;
    let n = t.len();
    let from = t.partition_point(|x| *x < start).saturating_sub(1);
    let mut out = Vec::new();
    let mut open: Option<f64> = None;
    for i in from..n {
        if t[i] > end {
            break;
        }
        let on = pred(i);
        let ti = t[i].max(start);
        match (on, open) {
            (true, None) => open = Some(if i > 0 { t[i - 1].max(start) } else { ti }),
            (false, Some(a)) => {
                if ti - a >= min_len {
                    out.push((a, ti));
                }
                open = None;
            }
            _ => {}
        }
    }
    // A value holds until the next sample: an open range lasts to the window's end.
    if let Some(a) = open
        && end - a >= min_len
    {
        out.push((a, end));
    }
    out
}

fn describe(ranges: &[(f64, f64)]) -> String {
    const SHOWN: usize = 4;
    let mut parts: Vec<String> = ranges
        .iter()
        .take(SHOWN)
        .map(|(a, b)| format!("{a:.2}..{b:.2} s"))
        .collect();
    if ranges.len() > SHOWN {
        parts.push(format!("and {} more", ranges.len() - SHOWN));
    }
    parts.join(", ")
}

/// One finding of a check: its code, what was found, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// A code of [`crate::quality::code`].
    pub code: &'static str,
    /// What was found, for people.
    pub what: String,
    /// Where (s), merged, in time order; never empty.
    pub ranges: Vec<(f64, f64)>,
}

impl Finding {
    fn new(code: &'static str, what: impl Into<String>, ranges: Vec<(f64, f64)>) -> Option<Self> {
        (!ranges.is_empty()).then(|| Finding {
            code,
            what: what.into(),
            ranges,
        })
    }

    /// As a quality reason covering the first to the last range.
    pub fn reason(&self) -> Reason {
        let first = self.ranges[0].0;
        let last = self.ranges[self.ranges.len() - 1].1;
        Reason::in_range(
            self.code,
            format!(
                "{} at {}; fit a window without it (--start/--end) or pass --trim-unsafe to \
                 fit the longest clean stretch",
                self.what,
                describe(&self.ranges)
            ),
            first,
            last,
        )
    }
}

/// The generic checks on the dataset about to be fitted (module docs).
pub fn dataset_checks(ds: &Dataset) -> Vec<Finding> {
    let mut out = Vec::new();
    let n = ds.len();
    if n < 20 {
        return out;
    }
    let ts = ds.sample_time;
    for (name, u) in ds.input_names.iter().zip(&ds.inputs) {
        let mut distinct: Vec<f64> = u.clone();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        if distinct.len() < 20 {
            continue;
        }
        let (lo, hi) = (distinct[0], distinct[distinct.len() - 1]);
        let scale = lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
        let min_run = (n / 10).max(20);
        let mut ranges = Vec::new();
        let mut values = Vec::new();
        let mut i = 0;
        while i < n {
            let mut j = i + 1;
            while j < n && (u[j] - u[i]).abs() <= 1e-12 * scale {
                j += 1;
            }
            if j - i >= min_run {
                ranges.push((ds.time(i), ds.time(j - 1)));
                values.push(u[i]);
            }
            i = j;
        }
        if !ranges.is_empty() {
            let at = |v: f64| {
                if v == hi {
                    " (its maximum in the window)"
                } else if v == lo {
                    " (its minimum in the window)"
                } else {
                    ""
                }
            };
            let held: f64 = ranges.iter().map(|(a, b)| b - a + ts).sum();
            if let Some(r) = Finding::new(
                code::WINDOW_INPUT_SATURATED,
                format!(
                    "input `{name}` is held at {}{} for {:.0} % of the window, a saturated \
                     actuator or a stuck command that carries no information,",
                    values[0],
                    at(values[0]),
                    100.0 * held / (n as f64 * ts)
                ),
                merge(ranges, MERGE_GAP),
            ) {
                out.push(r);
            }
        }
    }
    // Output outliers beyond a robust bound.
    let y = &ds.output;
    let mut sorted = y.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[n / 2];
    let mut dev: Vec<f64> = y.iter().map(|v| (v - median).abs()).collect();
    dev.sort_by(f64::total_cmp);
    let p90 = dev[(9 * n) / 10];
    if p90 > 0.0 && p90.is_finite() {
        let bound = 8.0 * p90;
        let mut ranges = Vec::new();
        let mut worst: f64 = 0.0;
        for (k, v) in y.iter().enumerate() {
            if (v - median).abs() > bound {
                let t = ds.time(k);
                ranges.push((t, t));
                if (v - median).abs() > (worst - median).abs() {
                    worst = *v;
                }
            }
        }
        if let Some(r) = Finding::new(
            code::WINDOW_OUTPUT_OUTLIERS,
            format!(
                "output `{}` lies farther than {bound:.4} from its median {median:.4} (8 times \
                 the 90th percentile of its deviations; worst {worst:.4})",
                ds.output_name
            ),
            merge(ranges, MERGE_GAP),
        ) {
            out.push(r);
        }
    }
    out
}

/// Time ranges within `[start, end]` where the log says the vehicle is on the ground; `None`
/// when the log has no such channel.
pub fn ground_ranges(log: &FlightLog, start: f64, end: f64) -> Option<Vec<(f64, f64)>> {
    // PX4: the land detector, and the arming state.
    let mut found = false;
    let mut ranges = Vec::new();
    if let Some(c) = log.channel("vehicle_land_detected/landed") {
        found = true;
        ranges.extend(ranges_where(c, start, end, 0.0, |i| c.values[i] >= 0.5));
    }
    if let Some(c) = log.channel("vehicle_status/arming_state") {
        found = true;
        ranges.extend(ranges_where(c, start, end, 0.0, |i| c.values[i] != 2.0));
    }
    // MAVLink: the landed state.
    if let Some(c) = log.channel("EXTENDED_SYS_STATE/landed_state") {
        found = true;
        ranges.extend(ranges_where(c, start, end, 0.0, |i| c.values[i] == 1.0));
    }
    // ArduPilot: arming and land-detector events.
    if let Some(c) = log.channel("EV/Id") {
        found = true;
        let mut landed = true;
        let mut state = Vec::with_capacity(c.len());
        for v in &c.values {
            match *v as i64 {
                28 => landed = false,
                11 | 18 => landed = true,
                _ => {}
            }
            state.push(landed);
        }
        // Before the first event the vehicle is on the ground (not yet armed).
        if let Some(t0) = c.time.first()
            && *t0 > start
        {
            ranges.push((start, t0.min(end)));
        }
        ranges.extend(ranges_where(c, start, end, 0.0, |i| state[i]));
    }
    found.then(|| {
        merge(ranges, 0.0)
            .into_iter()
            .filter(|(a, b)| b > a)
            .collect()
    })
}

/// Roll and pitch (rad) of a unit quaternion `w, x, y, z`.
fn roll_pitch(q: [f64; 4]) -> (f64, f64) {
    let [w, x, y, z] = q;
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    (roll, pitch)
}

/// Ranges where attitude, inversion or impact say this is no longer normal flight.
fn attitude_ranges(log: &FlightLog, start: f64, end: f64) -> Vec<(f64, f64)> {
    use std::f64::consts::FRAC_PI_2;
    let mut ranges = Vec::new();
    for (name, limit) in [
        ("ATT/Roll", 90.0),
        ("ATT/Pitch", 90.0),
        ("ATTITUDE/roll", FRAC_PI_2),
        ("ATTITUDE/pitch", FRAC_PI_2),
    ] {
        if let Some(c) = log.channel(name) {
            ranges.extend(ranges_where(c, start, end, 0.0, |i| {
                c.values[i].abs() > limit
            }));
        }
    }
    let q: Vec<&Channel> = (0..4)
        .filter_map(|i| log.channel(&format!("vehicle_attitude/q[{i}]")))
        .collect();
    if q.len() == 4 && q.iter().all(|c| c.len() == q[0].len()) {
        let c = q[0];
        ranges.extend(ranges_where(c, start, end, 0.0, |i| {
            let (r, p) = roll_pitch([
                q[0].values[i],
                q[1].values[i],
                q[2].values[i],
                q[3].values[i],
            ]);
            r.abs() > FRAC_PI_2 || p.abs() > FRAC_PI_2
        }));
    }
    // Accelerometers (body frame, z down: about -g when upright).
    for names in [
        ["IMU/AccX", "IMU/AccY", "IMU/AccZ"],
        [
            "sensor_combined/accelerometer_m_s2[0]",
            "sensor_combined/accelerometer_m_s2[1]",
            "sensor_combined/accelerometer_m_s2[2]",
        ],
    ] {
        let a: Vec<&Channel> = names.iter().filter_map(|n| log.channel(n)).collect();
        if a.len() != 3 || a.iter().any(|c| c.len() != a[2].len()) {
            continue;
        }
        let z = a[2];
        ranges.extend(ranges_where(z, start, end, 0.3, |i| z.values[i] > 0.5 * G));
        ranges.extend(ranges_where(z, start, end, 0.0, |i| {
            let m = (a[0].values[i].powi(2) + a[1].values[i].powi(2) + z.values[i].powi(2)).sqrt();
            m > 3.0 * G
        }));
    }
    merge(ranges, MERGE_GAP)
}

/// Ranges while airborne where a motor output sits at its limit.
fn motor_limit_ranges(
    log: &FlightLog,
    start: f64,
    end: f64,
    ground: &[(f64, f64)],
) -> Vec<(f64, f64)> {
    let p = &log.metadata.parameters;
    let param = |names: &[&str]| names.iter().find_map(|n| p.get(*n).copied());
    let mut ranges = Vec::new();
    let ardupilot: Vec<&Channel> = (1..=8)
        .filter_map(|i| {
            log.channel(&format!("RCOU/Ch{i}"))
                .or_else(|| log.channel(&format!("RCOU/C{i}")))
        })
        .collect();
    let px4: Vec<&Channel> = (0..8)
        .filter_map(|i| log.channel(&format!("actuator_outputs/output[{i}]")))
        .collect();
    let sets = [
        (
            ardupilot,
            param(&["MOT_PWM_MIN", "RC3_MIN"])
                .filter(|v| *v > 0.0)
                .unwrap_or(1100.0),
            param(&["MOT_PWM_MAX", "RC3_MAX"])
                .filter(|v| *v > 0.0)
                .unwrap_or(1900.0),
        ),
        (
            px4,
            param(&["PWM_MAIN_MIN", "PWM_MIN"])
                .filter(|v| *v > 0.0)
                .unwrap_or(1000.0),
            param(&["PWM_MAIN_MAX", "PWM_MAX"])
                .filter(|v| *v > 0.0)
                .unwrap_or(2000.0),
        ),
    ];
    let on_ground = |t: f64| ground.iter().any(|(a, b)| t >= *a && t <= *b);
    for (channels, lo, hi) in sets {
        if hi <= lo {
            continue;
        }
        let tol = 0.01 * (hi - lo);
        for c in channels {
            // An output that never moves is not a motor in use.
            let moving = c.values.iter().any(|v| (v - c.values[0]).abs() > tol);
            if !moving {
                continue;
            }
            ranges.extend(ranges_where(c, start, end, 0.5, |i| {
                !on_ground(c.time[i]) && (c.values[i] >= hi - tol || c.values[i] <= lo + tol)
            }));
        }
    }
    merge(ranges, MERGE_GAP)
}

/// The log-aware checks of `[start, end]` (module docs).
pub fn log_checks(log: &FlightLog, start: f64, end: f64) -> Vec<Finding> {
    let ground = ground_ranges(log, start, end).unwrap_or_default();
    let motors = motor_limit_ranges(log, start, end, &ground);
    [
        Finding::new(
            code::WINDOW_NOT_AIRBORNE,
            "the log says the vehicle is on the ground (landed or disarmed)",
            ground,
        ),
        Finding::new(
            code::WINDOW_EXTREME_ATTITUDE,
            "attitude beyond +-90 degrees, the vehicle inverted or an impact (accelerometer)",
            attitude_ranges(log, start, end),
        ),
        Finding::new(
            code::WINDOW_INPUT_SATURATED,
            "a motor output sits at its limit in flight",
            motors,
        ),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// Every check of the window `ds` covers in `log`, generic and log-aware.
pub fn findings(log: &FlightLog, ds: &Dataset) -> Vec<Finding> {
    let mut out = log_checks(log, ds.start, ds.end());
    out.extend(dataset_checks(ds));
    out
}

/// The findings as quality reasons, each code once (messages of one code joined).
pub fn reasons(findings: &[Finding]) -> Vec<Reason> {
    let mut out: Vec<Reason> = Vec::new();
    for f in findings {
        let r = f.reason();
        match out.iter_mut().find(|x| x.code == r.code) {
            Some(x) => {
                x.message = format!("{}; {}", x.message, r.message);
                x.start = x.start.zip(r.start).map(|(a, b)| a.min(b));
                x.end = x.end.zip(r.end).map(|(a, b)| a.max(b));
            }
            None => out.push(r),
        }
    }
    out
}

/// Every range of `findings`, each widened by [`TRIM_MARGIN`], merged: what [`clean_window`]
/// keeps clear of.
pub fn unsafe_ranges(findings: &[Finding]) -> Vec<(f64, f64)> {
    merge(
        findings
            .iter()
            .flat_map(|f| f.ranges.iter())
            .map(|(a, b)| (a - TRIM_MARGIN, b + TRIM_MARGIN))
            .collect(),
        0.0,
    )
}

/// The longest stretch of `[start, end]` that avoids every range in `unsafe_`; `None` when
/// nothing is left.
pub fn clean_window(start: f64, end: f64, unsafe_: &[(f64, f64)]) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    let mut cur = start;
    let consider = |a: f64, b: f64, best: &mut Option<(f64, f64)>| {
        if b > a && best.is_none_or(|(x, y)| b - a > y - x) {
            *best = Some((a, b));
        }
    };
    for (a, b) in merge(unsafe_.to_vec(), 0.0) {
        if b <= cur {
            continue;
        }
        if a > end {
            break;
        }
        consider(cur, a.min(end), &mut best);
        cur = cur.max(b);
    }
    consider(cur, end, &mut best);
    best
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::log::Metadata;

    fn ch(name: &str, t: &[f64], v: Vec<f64>) -> Channel {
        Channel {
            name: name.into(),
            unit: None,
            time: t.to_vec().into(),
            values: v,
        }
    }

    #[test]
    fn ranges_closer_than_the_gap_merge() {
        let m = merge(vec![(5.0, 6.0), (0.0, 1.0), (1.2, 2.0)], 0.5);
        assert_eq!(m, vec![(0.0, 2.0), (5.0, 6.0)]);
    }

    #[test]
    fn the_longest_clean_stretch_avoids_every_unsafe_range() {
        let w = clean_window(0.0, 100.0, &[(10.0, 20.0), (70.0, 120.0)]).unwrap();
        assert_eq!(w, (20.0, 70.0));
        assert_eq!(clean_window(0.0, 10.0, &[(-1.0, 11.0)]), None);
        assert_eq!(clean_window(0.0, 10.0, &[]), Some((0.0, 10.0)));
    }

    #[test]
    fn a_flip_and_an_inverted_vehicle_are_found_with_their_times() {
        // 50 Hz, 20 s: level until 12 s, a flip to 170 deg at 12-13 s, inverted on the ground
        // after 13 s (accelerometer z = +g).
        let t: Vec<f64> = (0..1000).map(|k| k as f64 * 0.02).collect();
        let roll: Vec<f64> = t
            .iter()
            .map(|t| if *t < 12.0 { 2.0 } else { 170.0 })
            .collect();
        let accz: Vec<f64> = t.iter().map(|t| if *t < 12.5 { -G } else { G }).collect();
        let zero = vec![0.0; 1000];
        let log = FlightLog {
            format: "test".into(),
            metadata: Metadata::default(),
            channels: vec![
                ch("ATT/Roll", &t, roll),
                ch("ATT/Pitch", &t, zero.clone()),
                ch("IMU/AccX", &t, zero.clone()),
                ch("IMU/AccY", &t, zero),
                ch("IMU/AccZ", &t, accz),
            ],
            warnings: Vec::new(),
        };
        let f = log_checks(&log, 0.0, 19.98);
        assert_eq!(f.len(), 1, "{f:?}");
        let r = f[0].reason();
        assert_eq!(r.code, code::WINDOW_EXTREME_ATTITUDE);
        assert!((r.start.unwrap() - 12.0).abs() < 0.03, "{r:?}");
        assert!(r.message.contains("11.98.."), "{}", r.message);
        assert!(log_checks(&log, 0.0, 11.9).is_empty());
    }
}
