//! The decoder agrees with pymavlink's DFReader on the two reference logs: message counts, the
//! sum of every numeric field, parameters, flight modes and text messages.
//!
//! Reference numbers: `tests/fixtures/*.ref.tsv`, produced by
//! `/root/.cache/sysid-oracles/bin/python tests/fixtures/pymavlink_reference.py LOG.bin`
//! (pymavlink 2.4.50; the command is also the first line of each fixture).
//! log171 is bundled in `tests/fixtures`; the GPL fragment is not, and is read from the shared
//! data beside the repository (`sysid-test-kit`), its tests skipping where it is missing.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;

use sysid_core::Channel;
use sysid_format_dataflash::{DataflashDecoder, DecodedLog};

const LOG171: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../tests/fixtures/logs/ardupilot/log171.bin"
);
/// The GPL-3.0 ArduCopter 4.6.2 fragment: not redistributable, so read from the shared data
/// beside the repository; the tests that need it skip (one line) where it is missing.
const COPTER462: &str = "logs/ardupilot/copter462_fragment_80k.bin";

/// Types whose records are metadata, not channels: only their counts are compared here.
const NOT_CHANNELS: &[&str] = &["FMT", "FMTU", "UNIT", "MULT", "PARM", "MSG"];

#[derive(Default)]
struct Reference {
    counts: BTreeMap<String, u64>,
    /// (type, field) -> (finite count, sum, sum of |x|, non-finite count)
    fields: BTreeMap<(String, String), (usize, f64, f64, usize)>,
    params: BTreeMap<String, f64>,
    modes: Vec<i64>,
    texts: Vec<String>,
}

fn reference(tsv: &str) -> Reference {
    let mut r = Reference::default();
    for line in tsv.lines().filter(|l| !l.starts_with('#')) {
        let p: Vec<&str> = line.split('\t').collect();
        match p[0] {
            "count" => {
                r.counts.insert(p[1].into(), p[2].parse().unwrap());
            }
            "field" => {
                r.fields.insert(
                    (p[1].into(), p[2].into()),
                    (
                        p[3].parse().unwrap(),
                        p[4].parse().unwrap(),
                        p[5].parse().unwrap(),
                        p[6].parse().unwrap(),
                    ),
                );
            }
            "param" => {
                r.params.insert(p[1].into(), p[2].parse().unwrap());
            }
            "mode" => r.modes.push(p[2].parse().unwrap()),
            "msg" => r.texts.push(p[1].into()),
            other => panic!("unknown fixture line kind {other}"),
        }
    }
    r
}

fn decode(path: &str) -> DecodedLog {
    let file = std::fs::File::open(path).unwrap();
    let mut reader = std::io::BufReader::new(file);
    DataflashDecoder::new().decode_log(&mut reader).unwrap()
}

/// `IMU/GyrX` and `IMU[1]/GyrX` both belong to (IMU, GyrX); `ISBD/x[3]` to (ISBD, x).
fn owner(c: &Channel) -> (String, String, Option<i64>) {
    let (head, field) = c.name.split_once('/').unwrap();
    let (msg, inst) = match head.split_once('[') {
        Some((m, i)) => (m, i.trim_end_matches(']').parse().ok()),
        None => (head, None),
    };
    let field = field.split('[').next().unwrap();
    (msg.to_string(), field.to_string(), inst)
}

fn assert_close(what: &str, got: f64, want: f64, scale: f64) {
    let tol = 1e-9 * scale.max(want.abs()) + 1e-300;
    assert!(
        (got - want).abs() <= tol,
        "{what}: decoder {got:e}, pymavlink {want:e} (tolerance {tol:e})"
    );
}

/// Checks every fixture line against the decoded log; returns the number of field sums compared.
fn agree(decoded: &DecodedLog, r: &Reference) -> usize {
    let log = &decoded.log;
    // Counts of every message type.
    let counts: BTreeMap<String, u64> = decoded
        .message_types
        .values()
        .map(|m| (m.name.clone(), m.count))
        .collect();
    assert_eq!(counts, r.counts, "message counts per type");

    // Per type: the channels, and one channel per instance (its times are the record times).
    let mut by_field: BTreeMap<(String, String), Vec<&Channel>> = BTreeMap::new();
    let mut per_instance: BTreeMap<String, BTreeMap<Option<i64>, &Channel>> = BTreeMap::new();
    for c in &log.channels {
        let (msg, field, inst) = owner(c);
        by_field.entry((msg.clone(), field)).or_default().push(c);
        per_instance
            .entry(msg)
            .or_default()
            .entry(inst)
            .or_insert(c);
    }

    let mut compared = 0;
    for ((msg, field), &(n, sum, abs, bad)) in &r.fields {
        if NOT_CHANNELS.contains(&msg.as_str()) {
            continue;
        }
        let info = &decoded.message_types[msg];
        let what = format!("{msg}.{field}");
        let (got_n, got_sum, got_bad) = if info.time_field.as_deref() == Some(field.as_str()) {
            let scale = if field == "TimeUS" { 1e6 } else { 1e3 };
            let groups = &per_instance[msg];
            let n: usize = groups.values().map(|c| c.len()).sum();
            let s: f64 = groups
                .values()
                .flat_map(|c| &c.time)
                .map(|t| t * scale)
                .sum();
            (n, s, 0)
        } else if info.instance_field.as_deref() == Some(field.as_str()) {
            let groups = &per_instance[msg];
            let n: usize = groups.values().map(|c| c.len()).sum();
            let s: f64 = groups
                .iter()
                .map(|(i, c)| i.unwrap() as f64 * c.len() as f64)
                .sum();
            (n, s, 0)
        } else {
            let chans = by_field
                .get(&(msg.clone(), field.clone()))
                .unwrap_or_else(|| panic!("no channel for {what}"));
            let vals = chans.iter().flat_map(|c| &c.values);
            let n = vals.clone().filter(|v| v.is_finite()).count();
            let s: f64 = vals.clone().filter(|v| v.is_finite()).sum();
            let bad = vals.filter(|v| !v.is_finite()).count();
            (n, s, bad)
        };
        assert_eq!(got_n, n, "{what}: finite values");
        assert_eq!(got_bad, bad, "{what}: non-finite values");
        assert_close(&what, got_sum, sum, abs);
        compared += 1;
    }
    // Every channel is one pymavlink knows.
    for (msg, field) in by_field.keys() {
        assert!(
            r.fields.contains_key(&(msg.clone(), field.clone())),
            "channel {msg}/{field} has no pymavlink counterpart"
        );
    }

    assert_eq!(log.metadata.parameters, r.params, "parameters");
    let texts: Vec<&str> = log
        .metadata
        .messages
        .iter()
        .map(|m| m.text.as_str())
        .collect();
    assert_eq!(texts, r.texts, "MSG texts");
    compared
}

#[test]
fn log171_agrees_with_pymavlink_on_counts_sums_parameters_and_texts() {
    let decoded = decode(LOG171);
    let r = reference(include_str!("fixtures/log171.ref.tsv"));
    let compared = agree(&decoded, &r);
    // 36 data types with channels; every numeric field of each is compared.
    assert_eq!(compared, 269, "field sums compared");

    let log = &decoded.log;
    // Old format: IMU, IMU2, IMU3 are separate messages with TimeMS and no instance column.
    let gyr = log.channel("IMU/GyrX").unwrap();
    assert_eq!(gyr.len(), 11916);
    assert!(log.channel("IMU2/GyrX").is_some());
    assert_eq!(
        decoded.message_types["IMU"].time_field.as_deref(),
        Some("TimeMS")
    );
    // Old GPS: time from T (ms since boot), TimeMS (GPS time of week) kept as a channel.
    assert_eq!(
        decoded.message_types["GPS"].time_field.as_deref(),
        Some("T")
    );
    assert!(log.channel("GPS/TimeMS").is_some());
    // Old-log instance column by name.
    assert_eq!(
        decoded.message_types["UBX1"].instance_field.as_deref(),
        Some("Instance")
    );
    assert_eq!(log.channel("UBX1[0]/jamInd").unwrap().len(), 121);
    // RCOU for the roll input of PROVENANCE.md: Ch1..Ch4 PWM at ~49 Hz.
    let ch1 = log.channel("RCOU/Ch1").unwrap();
    let rate = ch1.rate_hz().unwrap();
    assert!((rate - 49.1).abs() < 0.2, "RCOU rate {rate}");
    // 243 s of flight from boot time 11.459 s (first TimeMS / 1e3).
    let (t0, t1) = log.span().unwrap();
    assert_close("start", t0, 11.459, 1.0);
    assert_close("end", t1, 254.071, 1.0);
    // No units in a log without FMTU.
    assert!(log.channels.iter().all(|c| c.unit.is_none()));

    let meta = &log.metadata;
    assert_eq!(meta.info["firmware"], "APM:Copter V3.3-dev (ae3192b8)");
    assert_eq!(meta.info["vehicle_type"], "copter");
    assert_eq!(meta.info["frame"], "QUAD");
    assert_eq!(
        meta.vehicle.as_deref(),
        Some("PX4v2 004A002F 33345119 32383433")
    );
    assert_eq!(meta.parameters["THR_MID"], 400.0);
    // pymavlink's MODE records: 5, 5, 1 -> LOITER (repeat merged), then ACRO to the end.
    assert_eq!(r.modes, [5, 5, 1]);
    let modes: Vec<(&str, f64, f64)> = meta
        .modes
        .iter()
        .map(|m| (m.mode.as_str(), m.start, m.end))
        .collect();
    assert_eq!(modes.len(), 2);
    assert_eq!(modes[0].0, "LOITER");
    assert_eq!(modes[1].0, "ACRO");
    assert_close("ACRO start", modes[1].1, 217.209, 1.0);
    assert_close("ACRO end", modes[1].2, 254.071, 1.0);
    // GPS week/time of week of the first 3D fix, minus its boot time: 2015-11-21.
    assert!(
        meta.start_time
            .as_deref()
            .unwrap()
            .starts_with("2015-11-21T"),
        "{:?}",
        meta.start_time
    );
    // UBX3 repeats time stamps in this log; that is reported, nothing else is.
    assert_eq!(log.warnings.len(), 1, "{:?}", log.warnings);
    assert!(
        log.warnings[0].contains("UBX3[0]/hAcc"),
        "{:?}",
        log.warnings
    );
}

#[test]
fn copter462_fragment_agrees_with_pymavlink_and_warns_about_its_truncated_tail() {
    let Some(path) = sysid_test_kit::shared_only(COPTER462) else {
        return;
    };
    let decoded = decode(&path.to_string_lossy());
    let r = reference(include_str!("fixtures/copter462_fragment_80k.ref.tsv"));
    let compared = agree(&decoded, &r);
    assert_eq!(compared, 531, "field sums compared");

    let log = &decoded.log;
    // The file ends with the two header bytes of a record that was cut off at byte 81918.
    assert_eq!(log.warnings.len(), 1, "{:?}", log.warnings);
    let w = &log.warnings[0];
    assert!(w.contains("truncated record") && w.contains("81918"), "{w}");

    // Modern format: instance from FMTU `#`, units from FMTU/UNIT/MULT.
    assert_eq!(
        decoded.message_types["IMU"].instance_field.as_deref(),
        Some("I")
    );
    assert_eq!(
        decoded.message_types["XKF1"].instance_field.as_deref(),
        Some("C")
    );
    let g0 = log.channel("IMU[0]/GyrX").unwrap();
    let g1 = log.channel("IMU[1]/GyrX").unwrap();
    assert_eq!(g0.len() + g1.len(), 20);
    assert_eq!(g0.unit.as_deref(), Some("rad/s"));
    assert_eq!(log.channel("IMU/GyrX").unwrap().name, "IMU[0]/GyrX");
    assert_eq!(
        log.channel("BARO[0]/Press").unwrap().unit.as_deref(),
        Some("Pa")
    );
    // `c` carries its own /100; pymavlink leaves the unit alone for it.
    assert_eq!(
        log.channel("BARO[0]/Temp").unwrap().unit.as_deref(),
        Some("degC")
    );
    assert_eq!(
        log.channel("GPS[0]/Lat").unwrap().unit.as_deref(),
        Some("deglatitude")
    );
    // `a` arrays flatten to 32 channels.
    assert!(log.channel("ISBD/x[31]").is_some());
    assert!(log.channel("ISBD/x[32]").is_none());
    // Times are TimeUS / 1e6.
    assert!(g0.time.windows(2).all(|w| w[1] > w[0]));
    assert!(g0.time[0] > 140.0 && g0.time[0] < 141.0, "{}", g0.time[0]);

    let meta = &log.metadata;
    assert_eq!(meta.info["firmware"], "ArduCopter V4.6.2 (1ebd4d99)");
    assert_eq!(meta.info["board"], "Pixhawk4");
    assert_eq!(meta.info["board_uid"], "0047002B 34385105 36363539");
    assert_eq!(meta.info["sysid_thismav"], "1");
    assert_eq!(
        meta.vehicle.as_deref(),
        Some("Pixhawk4 0047002B 34385105 36363539")
    );
    assert_eq!(r.modes, [0, 0]);
    assert_eq!(meta.modes.len(), 1);
    assert_eq!(meta.modes[0].mode, "STABILIZE");
    assert_eq!(meta.parameters.len(), r.params.len());
}

#[test]
fn fmtu_multipliers_are_applied_only_when_asked() {
    use sysid_format_dataflash::DataflashOptions;
    let Some(path) = sysid_test_kit::shared_only(COPTER462) else {
        return;
    };
    let data = std::fs::read(path).unwrap();
    let plain = DataflashDecoder::new()
        .decode_log(&mut data.as_slice())
        .unwrap();
    let scaled = DataflashDecoder::with_options(DataflashOptions {
        apply_multipliers: true,
    })
    .decode_log(&mut data.as_slice())
    .unwrap();
    // BARO SMS: `I` milliseconds with multiplier C (0.001): "ms" raw, seconds when applied.
    let raw = plain.log.channel("BARO[0]/SMS").unwrap();
    let sec = scaled.log.channel("BARO[0]/SMS").unwrap();
    assert_eq!(raw.unit.as_deref(), Some("ms"));
    assert_eq!(sec.unit.as_deref(), Some("s"));
    for (a, b) in raw.values.iter().zip(&sec.values) {
        assert_close("SMS", *b, a * 0.001, 1.0);
    }
    // Channels whose multiplier is 1 or absent, or whose format scales itself, are unchanged.
    let t_plain = plain.log.channel("BARO[0]/Temp").unwrap();
    let t_scaled = scaled.log.channel("BARO[0]/Temp").unwrap();
    assert_eq!(t_plain.values, t_scaled.values);
}
