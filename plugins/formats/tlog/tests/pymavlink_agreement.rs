//! The decoder agrees with pymavlink on the reference tlog: message counts per type and
//! source, the sum of every numeric field and of the time stamps, parameters, texts and modes.
//!
//! The tlog is our own synthetic file, framed by pymavlink (`tests/fixtures/README.md`); the
//! reference numbers are `tests/fixtures/reference.ref.tsv`, produced by
//! `/root/.cache/sysid-oracles/bin/python tests/fixtures/pymavlink_reference.py
//! tests/fixtures/reference.tlog` (pymavlink 2.4.50, `mavutil.mavlink_connection`).

#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};

use sysid_format_tlog::{DecodedTlog, TlogDecoder};

const TLOG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/reference.tlog");
const REF: &str = include_str!("fixtures/reference.ref.tsv");
/// Message types that are metadata, not channels: only their counts are compared as fields.
const NOT_CHANNELS: &[&str] = &["STATUSTEXT", "PARAM_VALUE"];

#[derive(Default)]
struct Reference {
    /// (type, "sysid:compid") -> count
    counts: BTreeMap<(String, String), u64>,
    times: BTreeMap<(String, String), f64>,
    /// (type, source, field) -> (n, sum, sum |x|)
    fields: BTreeMap<(String, String, String), (usize, f64, f64)>,
    params: BTreeMap<String, f64>,
    texts: Vec<(f64, String, String)>,
    modes: Vec<(f64, String)>,
    bad: u64,
}

fn reference() -> Reference {
    let mut r = Reference::default();
    for line in REF.lines().filter(|l| !l.starts_with('#')) {
        let p: Vec<&str> = line.split('\t').collect();
        let key = || (p[1].to_string(), p[2].to_string());
        match p[0] {
            "count" => {
                r.counts.insert(key(), p[3].parse().unwrap());
            }
            "time" => {
                r.times.insert(key(), p[3].parse().unwrap());
            }
            "field" => {
                r.fields.insert(
                    (p[1].into(), p[2].into(), p[3].into()),
                    (
                        p[4].parse().unwrap(),
                        p[5].parse().unwrap(),
                        p[6].parse().unwrap(),
                    ),
                );
            }
            "param" => {
                r.params.insert(p[1].into(), p[2].parse().unwrap());
            }
            "text" => r
                .texts
                .push((p[1].parse().unwrap(), p[2].into(), p[3].into())),
            "mode" => r.modes.push((p[1].parse().unwrap(), p[2].into())),
            "bad" => r.bad = p[1].parse().unwrap(),
            other => panic!("unknown fixture line kind {other}"),
        }
    }
    r
}

fn decode() -> DecodedTlog {
    let file = std::fs::File::open(TLOG).unwrap();
    let mut reader = std::io::BufReader::new(file);
    TlogDecoder.decode_log(&mut reader).unwrap()
}

/// The channel head pymavlink's (type, source) has here: the vehicle's plain, others tagged.
fn head(d: &DecodedTlog, ty: &str, src: &str) -> String {
    let vehicle = d.vehicle.map(|(s, c)| format!("{s}:{c}"));
    if vehicle.as_deref() == Some(src) {
        ty.to_string()
    } else {
        format!("{ty}[{src}]")
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn the_reference_log_decodes_without_warnings_and_finds_the_vehicle() {
    let d = decode();
    assert!(d.log.warnings.is_empty(), "{:?}", d.log.warnings);
    assert_eq!(d.vehicle, Some((1, 1)));
    assert_eq!(reference().bad, 0);
    let sources: Vec<(u8, u8)> = d.sources.iter().map(|s| (s.sysid, s.compid)).collect();
    assert_eq!(sources, [(255, 190), (1, 1), (1, 154)]);
    assert_eq!(d.log.metadata.info["mavlink"], "1 and 2");
}

#[test]
fn message_counts_per_type_agree_with_pymavlink() {
    let r = reference();
    let d = decode();
    let mut by_type: BTreeMap<String, u64> = BTreeMap::new();
    for ((ty, _), n) in &r.counts {
        *by_type.entry(ty.clone()).or_insert(0) += n;
    }
    assert_eq!(d.message_counts, by_type);
    assert_eq!(by_type.values().sum::<u64>(), 615);
    // Per source: the length of each message's first channel.
    for ((ty, src), n) in &r.counts {
        if NOT_CHANNELS.contains(&ty.as_str()) {
            continue;
        }
        let h = head(&d, ty, src);
        let c = d
            .log
            .channels
            .iter()
            .find(|c| c.name.starts_with(&format!("{h}/")))
            .unwrap_or_else(|| panic!("no channel of {h}"));
        assert_eq!(c.len() as u64, *n, "{h}");
    }
}

#[test]
fn every_field_sum_and_time_sum_agrees_with_pymavlink() {
    let r = reference();
    let d = decode();
    let mut compared = 0;
    let mut expected_names = BTreeSet::new();
    for ((ty, src, field), (n, sum, abs)) in &r.fields {
        if NOT_CHANNELS.contains(&ty.as_str()) {
            continue;
        }
        let name = format!("{}/{field}", head(&d, ty, src));
        let c = d
            .log
            .channel(&name)
            .unwrap_or_else(|| panic!("no channel {name}"));
        assert_eq!(c.len(), *n, "{name}");
        let s: f64 = c.values.iter().sum();
        let a: f64 = c.values.iter().map(|v| v.abs()).sum();
        assert!(close(s, *sum, 1e-12), "{name}: sum {s} vs pymavlink {sum}");
        assert!(
            close(a, *abs, 1e-12),
            "{name}: sum |x| {a} vs pymavlink {abs}"
        );
        let t: f64 = c.time.iter().sum();
        let want = r.times[&(ty.clone(), src.clone())];
        // pymavlink subtracts float seconds since the epoch (1.7e9 s): 1e-6 s per stamp at most.
        assert!(
            (t - want).abs() <= 1e-6 * c.len() as f64,
            "{name}: time sum {t} vs pymavlink {want}"
        );
        expected_names.insert(name);
        compared += 1;
    }
    // Every channel is one pymavlink has.
    let ours: BTreeSet<String> = d.log.channels.iter().map(|c| c.name.clone()).collect();
    assert_eq!(ours, expected_names);
    // 171 fields in the reference less the 7 of STATUSTEXT and PARAM_VALUE.
    assert_eq!(compared, 164);
}

#[test]
fn parameters_texts_and_modes_agree_with_pymavlink() {
    let r = reference();
    let d = decode();
    let m = &d.log.metadata;
    assert_eq!(m.parameters, r.params);
    assert_eq!(
        m.parameters["ATC_RAT_RLL_P"],
        f64::from(0.145f32),
        "last value wins"
    );
    assert!(
        m.parameters.contains_key("BATT_ARM_VOLTAGE"),
        "16 characters, no NUL"
    );
    let texts: Vec<(String, String)> = m
        .messages
        .iter()
        .map(|t| (t.level.clone().unwrap(), t.text.clone()))
        .collect();
    let want: Vec<(String, String)> = r.texts.iter().map(|t| (t.1.clone(), t.2.clone())).collect();
    assert_eq!(texts, want);
    for (got, want) in m.messages.iter().zip(&r.texts) {
        assert!(
            (got.time - want.0).abs() < 2e-6,
            "{} vs {}",
            got.time,
            want.0
        );
    }
    let modes: Vec<&str> = m.modes.iter().map(|s| s.mode.as_str()).collect();
    let want: Vec<&str> = r.modes.iter().map(|s| s.1.as_str()).collect();
    assert_eq!(modes, want);
    for (got, want) in m.modes.iter().zip(&r.modes) {
        assert!(
            (got.start - want.0).abs() < 2e-6,
            "{} vs {}",
            got.start,
            want.0
        );
    }
}

#[test]
fn vehicle_identity_and_start_time_come_from_the_log() {
    let d = decode();
    let m = &d.log.metadata;
    // make_reference_tlog.py: the first record is stamped T0 + 5 µs.
    assert_eq!(m.start_time.as_deref(), Some("2024-05-01T12:00:00.000005Z"));
    assert_eq!(m.vehicle.as_deref(), Some("0047002B3438510536363539"));
    assert_eq!(m.info["uid"], "3436353133385105");
    assert_eq!(m.info["uid2"], "0047002B3438510536363539");
    assert_eq!(m.info["sysid"], "1");
    assert_eq!(m.info["mav_type"], "MAV_TYPE_QUADROTOR");
    assert_eq!(m.info["autopilot"], "MAV_AUTOPILOT_ARDUPILOTMEGA");
    assert_eq!(m.info["flight_sw_version"], "4.6.2 (official)");
    assert_eq!(m.info["flight_custom_version"], "1ebd4d99");
    assert_eq!(m.info["vendor_id"], "4617");
}
