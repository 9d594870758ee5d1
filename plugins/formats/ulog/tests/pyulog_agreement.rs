//! The decoder agrees with pyulog 1.3.0 on the five PX4 logs bundled in `tests/fixtures/logs/px4`.
//!
//! The expected numbers are in `pyulog_reference.tsv`, written once by
//! `/root/.cache/sysid-oracles/bin/python tests/gen_pyulog_reference.py > tests/pyulog_reference.tsv`
//! (run in `plugins/formats/ulog`; the script says what each row holds). Values are compared
//! exactly through a CRC-32 of their f64 bytes; sums are there for a readable difference.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;

use common::{LOGS, crc_f64, read_log};
use sysid_core::FlightLog;

const REFERENCE: &str = include_str!("pyulog_reference.tsv");

#[derive(Debug, PartialEq)]
struct Topic {
    n: usize,
    time_crc: u32,
}

#[derive(Debug)]
struct Field {
    crc: u32,
    nan: usize,
    sum: f64,
}

struct Reference {
    topics: BTreeMap<String, Topic>,
    fields: BTreeMap<String, Field>,
    meta: BTreeMap<String, String>,
}

fn reference(log: &str) -> Reference {
    let mut r = Reference {
        topics: BTreeMap::new(),
        fields: BTreeMap::new(),
        meta: BTreeMap::new(),
    };
    for line in REFERENCE.lines().filter(|l| !l.starts_with('#')) {
        let c: Vec<&str> = line.split('\t').collect();
        if c[1] != log {
            continue;
        }
        match c[0] {
            "T" => {
                let topic = Topic {
                    n: c[4].parse().unwrap(),
                    time_crc: c[5].parse().unwrap(),
                };
                r.topics.insert(format!("{}[{}]", c[2], c[3]), topic);
            }
            "C" => {
                let field = Field {
                    crc: c[5].parse().unwrap(),
                    nan: c[6].parse().unwrap(),
                    sum: c[7].parse().unwrap(),
                };
                r.fields
                    .insert(format!("{}[{}]/{}", c[2], c[3], c[4]), field);
            }
            "M" => {
                r.meta.insert(c[2].to_string(), c[3..].join("\t"));
            }
            other => panic!("unknown row kind {other}"),
        }
    }
    assert!(!r.topics.is_empty(), "no reference rows for {log}");
    r
}

fn decode(log: &str) -> FlightLog {
    sysid_format_ulog::decode_bytes(&read_log(log)).unwrap()
}

fn check_channels(log: &str) {
    let r = reference(log);
    let decoded = decode(log);
    let mut topics: BTreeMap<String, Topic> = BTreeMap::new();
    for c in &decoded.channels {
        let (topic, _) = c.name.split_once('/').unwrap();
        let t = Topic {
            n: c.len(),
            time_crc: crc_f64(&c.time),
        };
        match topics.get(topic) {
            Some(seen) => assert_eq!(seen, &t, "{log}: {} has another time axis", c.name),
            None => {
                topics.insert(topic.to_string(), t);
            }
        }
    }
    assert_eq!(
        topics.keys().collect::<Vec<_>>(),
        r.topics.keys().collect::<Vec<_>>(),
        "{log}: topic instances differ from pyulog's"
    );
    for (name, want) in &r.topics {
        assert_eq!(&topics[name], want, "{log}: {name} samples or times differ");
    }
    let ours: Vec<&String> = decoded.channels.iter().map(|c| &c.name).collect();
    let mut ours_sorted = ours.clone();
    ours_sorted.sort();
    assert_eq!(
        ours_sorted,
        r.fields.keys().collect::<Vec<_>>(),
        "{log}: channel names differ from pyulog's field names"
    );
    for c in &decoded.channels {
        let want = &r.fields[&c.name];
        let nan = c.values.iter().filter(|v| v.is_nan()).count();
        let finite: Vec<f64> = c.values.iter().copied().filter(|v| !v.is_nan()).collect();
        let sum: f64 = finite.iter().sum();
        let scale: f64 = finite.iter().map(|v| v.abs()).sum::<f64>().max(1e-300);
        assert_eq!(nan, want.nan, "{log}: {} NaN count", c.name);
        assert!(
            sum == want.sum || (sum - want.sum).abs() <= 1e-9 * scale,
            "{log}: {} sums to {sum}, pyulog {}",
            c.name,
            want.sum
        );
        assert_eq!(
            crc_f64(&c.values),
            want.crc,
            "{log}: {} values differ",
            c.name
        );
    }
}

fn check_metadata(log: &str) {
    let r = reference(log);
    let m = |k: &str| r.meta[k].clone();
    let count = |k: &str| m(k).parse::<usize>().unwrap();
    let decoded = decode(log);
    let md = &decoded.metadata;

    let tagged = md
        .messages
        .iter()
        .filter(|x| x.text.starts_with("[tag "))
        .count();
    assert_eq!(tagged, count("tagged_messages"), "{log}: tagged messages");
    assert_eq!(
        md.messages.len() - tagged,
        count("logged_messages"),
        "{log}: logged messages"
    );

    let dropouts = count("dropouts");
    let dropout_warning = decoded
        .warnings
        .iter()
        .find(|w| w.contains("logging dropout"));
    match dropout_warning {
        Some(w) => assert!(
            w.starts_with(&format!(
                "{dropouts} logging dropout(s) totalling {} ms",
                m("dropout_ms")
            )),
            "{log}: {w}"
        ),
        None => assert_eq!(dropouts, 0, "{log}: dropouts not reported"),
    }

    assert!(
        md.parameters.len() >= count("initial_parameters"),
        "{log}: parameters"
    );
    let psum: f64 = md.parameters.values().sum();
    let want: f64 = m("parameter_sum").parse().unwrap();
    assert!(
        (psum - want).abs() <= 1e-9 * want.abs(),
        "{log}: parameter sum {psum} vs {want}"
    );
    let changes = count("changed_parameters");
    let ours = md
        .info
        .get("param_changes")
        .map_or(0, |v| v.parse().unwrap());
    assert_eq!(ours, changes, "{log}: parameter changes");
    for (which, key) in [
        ("system", "default_parameters_system"),
        ("current_setup", "default_parameters_current_setup"),
    ] {
        let prefix = format!("param_default.{which}.");
        let n = md.info.keys().filter(|k| k.starts_with(&prefix)).count();
        assert_eq!(n, count(key), "{log}: {key}");
    }
    for k in ["sys_name", "ver_hw", "ver_sw", "sys_uuid"] {
        let want = r.meta.get(&format!("info.{k}"));
        assert_eq!(md.info.get(k), want, "{log}: info {k}");
    }
    assert_eq!(
        md.vehicle.as_ref(),
        r.meta.get("info.sys_uuid"),
        "{log}: vehicle"
    );

    let changes: Vec<(String, f64)> = m("nav_state_changes")
        .split(' ')
        .map(|x| {
            let (v, t) = x.split_once('@').unwrap();
            let v: u8 = v.parse().unwrap();
            (v.to_string(), t.parse::<f64>().unwrap() / 1e6)
        })
        .collect();
    assert_eq!(
        md.modes.len(),
        changes.len(),
        "{log}: mode segments {:?}",
        md.modes
    );
    let last: f64 = m("last_timestamp").parse::<f64>().unwrap() / 1e6;
    for (i, (seg, (v, t))) in md.modes.iter().zip(&changes).enumerate() {
        assert_eq!(seg.start, *t, "{log}: mode {i} start");
        let name_matches = seg.mode == *v || !seg.mode.chars().all(|c| c.is_ascii_digit());
        assert!(
            name_matches,
            "{log}: mode {i} is {} for nav_state {v}",
            seg.mode
        );
        let end = changes.get(i + 1).map_or(last, |(_, t)| *t);
        assert_eq!(seg.end, end.max(seg.start), "{log}: mode {i} end");
    }
}

#[test]
fn sample_matches_pyulog_topics_counts_and_values() {
    check_channels("sample.ulg");
}

#[test]
fn appended_multiple_matches_pyulog_topics_counts_and_values() {
    check_channels("sample_appended_multiple.ulg");
}

#[test]
fn log_small_matches_pyulog_topics_counts_and_values() {
    check_channels("sample_log_small.ulg");
}

#[test]
fn tagged_and_default_params_matches_pyulog_topics_counts_and_values() {
    check_channels("sample_logging_tagged_and_default_params.ulg");
}

#[test]
fn px4_events_matches_pyulog_topics_counts_and_values() {
    check_channels("sample_px4_events.ulg");
}

#[test]
fn metadata_matches_pyulog_on_all_five_logs() {
    for log in LOGS {
        check_metadata(log);
    }
}

#[test]
fn px4_events_log_names_its_flight_modes() {
    let modes: Vec<String> = decode("sample_px4_events.ulg")
        .metadata
        .modes
        .iter()
        .map(|s| s.mode.clone())
        .collect();
    assert_eq!(
        modes,
        [
            "AUTO_LOITER",
            "AUTO_TAKEOFF",
            "AUTO_LOITER",
            "AUTO_RTL",
            "AUTO_LOITER"
        ]
    );
}

#[test]
fn appended_sections_contribute_their_crash_dump_info() {
    let log = decode("sample_appended_multiple.ulg");
    for i in 0..3 {
        let key = format!("hardfault_plain[{i}]");
        let v = log
            .metadata
            .info
            .get(&key)
            .unwrap_or_else(|| panic!("{key} missing"));
        assert!(v.len() > 1000, "{key} has {} bytes", v.len());
    }
}
