//! The three real ROS 2 bags in `tests/fixtures/logs/mcap` (rosbag2 test resources, CDR messages
//! with ros2msg schemas).
//!
//! Topics, schema names and message counts below are what the Python `mcap` 1.6.0 reader
//! lists: `/root/.cache/sysid-oracles/bin/python shared/tools/inspect_mcap.py FILE`.
//! Decoded values were computed with an independent throwaway Python CDR decoder (XCDR1 rules
//! from the definitions in each schema, run through `mcap.reader.make_reader(...)
//! .iter_messages()`); it consumed every payload byte exactly (692 of 692 for
//! `test_msgs/msg/Arrays`, 48 of 48 for `BasicTypes`), which checks the alignment rules.
#![allow(clippy::unwrap_used)]

mod common;

use common::{decode, decode_with, real, without_summary};
use sysid_format_mcap::{McapOptions, TimeSource};

/// `1586406456763032325` ns (first `/test_topic` log_time, Python mcap) as seconds.
/// The first log time of `rosbag2_cdr_test_0.mcap` (ns since the epoch): channel time 0.
const CDR_TEST_T0_NS: i64 = 1_586_406_456_763_032_325;

#[test]
// 3.1415 is the value the bag holds, not an approximation of pi.
#[allow(clippy::approx_constant)]
fn cdr_test_bag_has_one_channel_per_numeric_field_with_python_mcap_counts() {
    let log = decode(&real("rosbag2_cdr_test_0.mcap")).unwrap();
    assert_eq!(log.format, "mcap");
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    // test_msgs/msg/BasicTypes: 13 numeric fields (bool, byte and char included), 3 messages.
    let basic: Vec<_> = log
        .channels
        .iter()
        .filter(|c| c.name.starts_with("/test_topic/"))
        .collect();
    assert_eq!(basic.len(), 13);
    assert!(basic.iter().all(|c| c.len() == 3));
    // test_msgs/msg/Arrays, 4 messages: 13 numeric [3] arrays (39), BasicTypes[3] (39),
    // Defaults[3] (39), 13 numeric *_default [3] arrays (39), alignment_check; the string
    // arrays and Constants[3] (a type with no fields) give no channels.
    let arrays: Vec<_> = log
        .channels
        .iter()
        .filter(|c| c.name.starts_with("/array_topic/"))
        .collect();
    assert_eq!(arrays.len(), 157);
    assert!(arrays.iter().all(|c| c.len() == 4));
    assert_eq!(log.channels.len(), 170);
    assert_eq!(
        log.channel("/test_topic/bool_value").unwrap().values,
        [0.0; 3]
    );
    assert_eq!(
        log.channel("/test_topic/int32_value").unwrap().values,
        [123.0; 3]
    );
    assert_eq!(log.channel("/test_topic/int32_value").unwrap().time[0], 0.0);
    assert_eq!(log.metadata.origin_ns, Some(CDR_TEST_T0_NS));
    let first = |name: &str| log.channel(name).unwrap().values[0];
    assert_eq!(first("/array_topic/bool_values[0]"), 1.0);
    assert_eq!(first("/array_topic/bool_values[1]"), 0.0);
    assert_eq!(first("/array_topic/bool_values[2]"), 1.0);
    assert_eq!(first("/array_topic/float64_values_default[0]"), 3.1415);
    assert_eq!(first("/array_topic/float32_values_default[2]"), -1.125);
    assert_eq!(first("/array_topic/int16_values_default[2]"), -32768.0);
    assert_eq!(
        first("/array_topic/uint32_values_default[2]"),
        4_294_967_295.0
    );
    assert_eq!(
        first("/array_topic/int64_values_default[1]"),
        9_223_372_036_854_775_807i64 as f64
    );
    assert_eq!(
        first("/array_topic/uint64_values_default[2]"),
        18_446_744_073_709_551_615u64 as f64
    );
    assert_eq!(first("/array_topic/defaults_values[2].int8_value"), -50.0);
    assert_eq!(
        first("/array_topic/defaults_values[1].uint64_value"),
        50_000_000.0
    );
    assert_eq!(
        first("/array_topic/defaults_values[0].float32_value"),
        1.125
    );
    assert_eq!(first("/array_topic/alignment_check"), 0.0);
    assert_eq!(
        log.metadata.info.get("mcap.profile").map(String::as_str),
        Some("ros2")
    );
    assert_eq!(
        log.metadata.info.get("mcap.library").map(String::as_str),
        Some("libmcap 0.8.0")
    );
    assert_eq!(log.metadata.start_time.as_deref(), Some("1586406456763032"));
}

#[test]
fn talker_bag_puts_rosout_into_messages_and_strings_into_nothing() {
    let log = decode(&real("rosbag2_talker.mcap")).unwrap();
    // /topic is std_msgs/msg/String (no numbers), /rosout is rcl_interfaces/msg/Log (10
    // messages), /parameter_events has none.
    assert!(log.channels.is_empty(), "{:?}", log.channels);
    assert_eq!(log.metadata.messages.len(), 10);
    let m = &log.metadata.messages[0];
    assert_eq!(m.level.as_deref(), Some("INFO"));
    assert_eq!(m.text, "[minimal_publisher] Publishing: 'Hello, world! 0'");
    // log_time 1585866235112411371 ns, counted from the log's origin.
    let origin = log.metadata.origin_ns.unwrap();
    assert!(
        (origin as f64 + m.time * 1e9 - 1_585_866_235_112_411_371.0).abs() < 1e3,
        "{} + {origin} ns",
        m.time
    );
    assert_eq!(
        log.metadata.messages[9].text,
        "[minimal_publisher] Publishing: 'Hello, world! 9'"
    );
}

#[test]
fn header_stamp_option_times_rosout_by_its_stamp() {
    let log = decode_with(
        &real("rosbag2_talker.mcap"),
        McapOptions {
            time_source: TimeSource::HeaderStamp,
            ..McapOptions::default()
        },
    )
    .unwrap();
    // First Log stamp: sec 0x5e8665fb = 1585866235, nanosec 0x06aefa80 = 112130688.
    let t = log.metadata.messages[0].time;
    let origin = log.metadata.origin_ns.unwrap();
    assert_eq!(origin + (t * 1e9).round() as i64, 1_585_866_235_112_130_688);
}

#[test]
fn parameter_events_flatten_sequences_of_nested_types() {
    let log = decode(&real("rosbag2_only_topics.mcap")).unwrap();
    // /parameter_events: 7 messages, each with one new parameter; /rosout and
    // /events/write_split have none.
    assert_eq!(log.channels.len(), 6);
    assert!(log.channels.iter().all(|c| c.len() == 7));
    let v = |n: &str| log.channel(n).unwrap().values.clone();
    assert_eq!(
        v("/parameter_events/new_parameters[0].value.type"),
        [1.0, 1.0, 4.0, 4.0, 2.0, 4.0, 4.0]
    );
    assert_eq!(
        v("/parameter_events/new_parameters[0].value.integer_value"),
        [0.0, 0.0, 0.0, 0.0, 1000.0, 0.0, 0.0]
    );
    assert_eq!(
        v("/parameter_events/new_parameters[0].value.bool_value"),
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    );
    assert_eq!(v("/parameter_events/stamp.nanosec")[6], 37_859_372.0);
    let meta = &log.metadata.info["mcap.metadata.rosbag2.serialized_metadata"];
    assert!(meta.contains("message_count: 7"), "{meta}");
}

#[test]
fn header_stamp_option_warns_and_falls_back_without_a_header() {
    let log = decode_with(
        &real("rosbag2_cdr_test_0.mcap"),
        McapOptions {
            time_source: TimeSource::HeaderStamp,
            ..McapOptions::default()
        },
    )
    .unwrap();
    assert_eq!(log.channel("/test_topic/int32_value").unwrap().time[0], 0.0);
    assert_eq!(log.metadata.origin_ns, Some(CDR_TEST_T0_NS));
    assert!(
        log.warnings
            .iter()
            .any(|w| w.contains("`/test_topic`: 3 messages have no header.stamp")),
        "{:?}",
        log.warnings
    );
}

#[test]
fn reading_through_the_summary_and_reading_linearly_agree() {
    for name in [
        "rosbag2_cdr_test_0.mcap",
        "rosbag2_talker.mcap",
        "rosbag2_only_topics.mcap",
    ] {
        let bytes = real(name);
        let indexed = decode(&bytes).unwrap();
        let linear = decode(&without_summary(&bytes)).unwrap();
        assert_eq!(indexed.channels, linear.channels, "{name}");
        assert_eq!(indexed.metadata, linear.metadata, "{name}");
    }
}

#[test]
fn a_decoded_ros_bag_rewritten_as_protobuf_mcap_decodes_to_the_same_channels() {
    let log = decode(&real("rosbag2_cdr_test_0.mcap")).unwrap();
    for encoding in [
        sysid_format_mcap::Encoding::Protobuf,
        sysid_format_mcap::Encoding::Json,
    ] {
        let mut out = std::io::Cursor::new(Vec::new());
        sysid_format_mcap::write_mcap(&log, &mut out, encoding).unwrap();
        let back = decode(&out.into_inner()).unwrap();
        // Epoch times survive exactly: the writer rounds only the fraction to nanoseconds.
        assert_eq!(back.channels, log.channels);
        assert_eq!(back.metadata, log.metadata);
    }
}
