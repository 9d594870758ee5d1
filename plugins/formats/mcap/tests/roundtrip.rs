//! `write_mcap` then decoding gives the same log back, in both encodings.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::io::Cursor;

use common::{decode, without_summary};
use sysid_core::log::{LogMessage, ModeSegment};
use sysid_core::{Channel, FlightLog, Metadata};
use sysid_format_mcap::{Encoding, write_mcap};

fn channel(name: &str, unit: Option<&str>, time: Vec<f64>, values: Vec<f64>) -> Channel {
    Channel {
        name: name.into(),
        unit: unit.map(String::from),
        time: time.into(),
        values,
    }
}

/// A log exercising every mapping rule: shared and separate time vectors in one topic, names
/// with dots and brackets, a name without `/`, interleaved topics, awkward values, an empty
/// channel, negative times and every metadata field.
fn synthetic() -> FlightLog {
    let imu_t: Vec<f64> = (0..500)
        .map(|k| 12.345_678_901 + k as f64 * 0.004)
        .collect();
    let slow_t: Vec<f64> = (0..20).map(|k| 12.4 + k as f64 * 0.1).collect();
    let gyr_x: Vec<f64> = imu_t.iter().map(|t| (7.0 * t).sin() * 0.3).collect();
    let gyr_y: Vec<f64> = imu_t.iter().map(|t| (3.0 * t).cos() / 7.0).collect();
    let odd = vec![
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -0.0,
        1e300,
        5e-324,
        9_007_199_254_740_993.0,
        -1.0 / 3.0,
    ];
    let odd_t: Vec<f64> = (0..odd.len()).map(|k| 1.0 + k as f64 * 1e-3).collect();
    let neg_t = vec![-1.5, -0.25, 0.0, 0.123_456_789];
    FlightLog {
        format: "ulog".into(),
        metadata: Metadata {
            vehicle: Some("uuid-42".into()),
            start_time: Some("1700000000000000".into()),
            origin_ns: Some(0),
            origin: None,
            info: BTreeMap::from([
                ("sys_name".to_string(), "PX4".to_string()),
                ("ver_hw".to_string(), "CUBEORANGE".to_string()),
            ]),
            parameters: BTreeMap::from([
                ("MC_ROLLRATE_P".to_string(), 0.15),
                ("THR_MID".to_string(), 400.0),
                ("TINY".to_string(), 1.0e-310),
            ]),
            modes: vec![
                ModeSegment {
                    mode: "Manual".into(),
                    start: 0.0,
                    end: 12.5,
                },
                ModeSegment {
                    mode: "Position".into(),
                    start: 12.5,
                    end: 14.3,
                },
            ],
            messages: vec![LogMessage {
                time: 12.7,
                level: Some("WARNING".into()),
                text: "low battery \"now\"".into(),
            }],
        },
        channels: vec![
            channel("IMU[0]/GyrX", Some("rad/s"), imu_t.clone(), gyr_x),
            channel("RCOU/C1", None, odd_t, odd),
            channel("IMU[0]/Temp", Some("degC"), slow_t.clone(), vec![25.5; 20]),
            channel("IMU[0]/GyrY", Some("rad/s"), imu_t.clone(), gyr_y),
            channel(
                "vehicle_angular_velocity[0]/xyz[0]",
                None,
                slow_t.clone(),
                slow_t.iter().map(|t| t * 2.0).collect(),
            ),
            channel(
                "vehicle_angular_velocity[0]/a.b",
                None,
                slow_t.clone(),
                slow_t.iter().map(|t| -t).collect(),
            ),
            channel("u1", None, slow_t.clone(), vec![1.0; 20]),
            channel("/x", None, slow_t.clone(), vec![2.0; 20]),
            channel("odd/", None, slow_t.clone(), vec![3.0; 20]),
            channel("EMPTY/x", None, vec![], vec![]),
            channel("neg/t", Some("s"), neg_t.clone(), neg_t.clone()),
            channel("a/b/c", None, vec![0.5, 1.5], vec![1.0, 2.0]),
        ],
        warnings: vec!["not stored".into()],
    }
}

fn write(log: &FlightLog, encoding: Encoding) -> (Vec<u8>, sysid_format_mcap::WriteSummary) {
    let mut cur = Cursor::new(Vec::new());
    let s = write_mcap(log, &mut cur, encoding).unwrap();
    (cur.into_inner(), s)
}

fn same_value(a: f64, b: f64, exact_bits: bool) -> bool {
    if a.is_nan() {
        return b.is_nan();
    }
    if exact_bits {
        a.to_bits() == b.to_bits()
    } else {
        a == b && a.is_sign_negative() == b.is_sign_negative()
    }
}

fn assert_round_trip(original: &FlightLog, decoded: &FlightLog, exact_bits: bool) {
    let names: Vec<&str> = original.channels.iter().map(|c| c.name.as_str()).collect();
    let got: Vec<&str> = decoded.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(got, names);
    for (a, b) in original.channels.iter().zip(&decoded.channels) {
        assert_eq!(a.unit, b.unit, "{}", a.name);
        assert_eq!(a.len(), b.len(), "{}", a.name);
        for (x, y) in a.values.iter().zip(&b.values) {
            assert!(same_value(*x, *y, exact_bits), "{}: {x:?} -> {y:?}", a.name);
        }
        for (x, y) in a.time.iter().zip(&b.time) {
            assert!((x - y).abs() <= 1e-9, "{}: t {x} -> {y}", a.name);
        }
    }
    assert_eq!(decoded.metadata, original.metadata);
    assert_eq!(decoded.format, "mcap");
}

#[test]
fn protobuf_round_trip_gives_back_names_bits_and_times_within_a_nanosecond() {
    let log = synthetic();
    let (bytes, summary) = write(&log, Encoding::Protobuf);
    let decoded = decode(&bytes).unwrap();
    assert!(decoded.warnings.is_empty(), "{:?}", decoded.warnings);
    assert_round_trip(&log, &decoded, true);
    // Topics: IMU[0] (GyrX, GyrY), RCOU, IMU[0]#2 (Temp), vehicle_angular_velocity[0], /
    // (u1), /#2 (/x), odd, EMPTY, neg, a/b.
    assert_eq!(summary.topics, 10);
    assert_eq!(summary.messages, 500 + 8 + 20 + 20 + 20 + 20 + 20 + 4 + 2);
    assert_eq!(summary.warnings.len(), 2, "{:?}", summary.warnings);
    assert!(summary.warnings[0].contains("shifted by 1500000000 ns"));
}

#[test]
fn json_round_trip_gives_back_names_values_and_times_within_a_nanosecond() {
    let log = synthetic();
    let (bytes, _) = write(&log, Encoding::Json);
    let decoded = decode(&bytes).unwrap();
    assert!(decoded.warnings.is_empty(), "{:?}", decoded.warnings);
    assert_round_trip(&log, &decoded, false);
}

#[test]
fn a_written_file_reads_the_same_without_its_summary() {
    let log = synthetic();
    for enc in [Encoding::Protobuf, Encoding::Json] {
        let (bytes, _) = write(&log, enc);
        let linear = decode(&without_summary(&bytes)).unwrap();
        assert_round_trip(&log, &linear, enc == Encoding::Protobuf);
    }
}

#[test]
fn topics_with_two_time_vectors_are_split_and_named_with_a_suffix() {
    let log = synthetic();
    let (bytes, _) = write(&log, Encoding::Json);
    // Read the channel list with the mcap crate itself.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut topics: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            "/",
            "/#2",
            "EMPTY",
            "IMU[0]",
            "IMU[0]#2",
            "RCOU",
            "a/b",
            "neg",
            "odd",
            "vehicle_angular_velocity[0]"
        ]
    );
    let imu2 = summary
        .channels
        .values()
        .find(|c| c.topic == "IMU[0]#2")
        .unwrap();
    assert_eq!(imu2.metadata["sysid.prefix"], "IMU[0]/");
    assert_eq!(imu2.metadata["sysid.fields"], r#"["Temp"]"#);
    assert_eq!(imu2.metadata["sysid.units"], r#"{"Temp":"degC"}"#);
    assert_eq!(imu2.message_encoding, "json");
    assert_eq!(imu2.schema.as_ref().unwrap().encoding, "jsonschema");
    // log_time is round(t * 1e9) plus the 1.5 s shift for the negative times.
    let first = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .find(|m| m.channel.topic == "IMU[0]")
        .unwrap();
    assert_eq!(first.log_time, 12_345_678_901 + 1_500_000_000);
    let text = std::str::from_utf8(&first.data).unwrap();
    assert!(text.starts_with(r#"{"GyrX":"#), "{text}");
}

#[test]
fn protobuf_schemas_are_valid_descriptor_sets_with_the_original_names_in_json_name() {
    let log = synthetic();
    let (bytes, _) = write(&log, Encoding::Protobuf);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let ch = summary
        .channels
        .values()
        .find(|c| c.topic == "vehicle_angular_velocity[0]")
        .unwrap();
    let schema = ch.schema.as_ref().unwrap();
    assert_eq!(schema.encoding, "protobuf");
    let pool = prost_reflect::DescriptorPool::decode(schema.data.as_ref()).unwrap();
    let msg = pool.get_message_by_name(&schema.name).unwrap();
    let fields: Vec<(String, String, u32)> = msg
        .fields()
        .map(|f| (f.name().to_string(), f.json_name().to_string(), f.number()))
        .collect();
    assert_eq!(
        fields,
        [
            ("xyz_0_".to_string(), "xyz[0]".to_string(), 1),
            ("a_b".to_string(), "a.b".to_string(), 2)
        ]
    );
}

#[test]
fn bad_logs_are_refused_naming_the_channel() {
    let mut log = synthetic();
    log.channels[1].values.pop();
    let err = write_mcap(&log, Cursor::new(Vec::new()), Encoding::Json).unwrap_err();
    assert!(
        err.to_string()
            .contains("`RCOU/C1` has 8 times but 7 values"),
        "{err}"
    );
    let mut log = synthetic();
    let mut t = log.channels[0].time.to_vec();
    t[3] = f64::NAN;
    log.channels[0].time = t.into();
    let err = write_mcap(&log, Cursor::new(Vec::new()), Encoding::Json).unwrap_err();
    assert!(
        err.to_string().contains("`IMU[0]/GyrX` has time NaN"),
        "{err}"
    );
}
