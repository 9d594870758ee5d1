//! JSON and protobuf MCAP files as other tools write them, built here with the `mcap` crate:
//! nested messages, repeated fields, header stamps, several chunk layouts and compressions,
//! and encodings the decoder does not read.
#![allow(clippy::unwrap_used)]

mod common;

use common::{Topic, decode, decode_with, samples, write};
use mcap::{Compression, WriteOptions};
use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};
use sysid_format_mcap::{McapOptions, TimeSource};

fn field(
    name: &str,
    number: i32,
    ty: Type,
    label: Label,
    type_name: Option<&str>,
) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        label: Some(label as i32),
        r#type: Some(ty as i32),
        type_name: type_name.map(String::from),
        ..Default::default()
    }
}

fn message(name: &str, field: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.into()),
        field,
        ..Default::default()
    }
}

/// `demo.Imu { Header header = 1; Vector3 angular_velocity = 2; repeated float cov = 3;
/// bool ok = 4; sint32 temp = 5; string frame = 6; }` with `demo.Header { Time stamp = 1; }`
/// and `demo.Time { int32 sec = 1; uint32 nanosec = 2; }`, as two files (one importing the
/// other), proto3.
fn imu_descriptor() -> Vec<u8> {
    let common = FileDescriptorProto {
        name: Some("demo/common.proto".into()),
        package: Some("demo".into()),
        syntax: Some("proto3".into()),
        message_type: vec![
            message(
                "Time",
                vec![
                    field("sec", 1, Type::Int32, Label::Optional, None),
                    field("nanosec", 2, Type::Uint32, Label::Optional, None),
                ],
            ),
            message(
                "Header",
                vec![field(
                    "stamp",
                    1,
                    Type::Message,
                    Label::Optional,
                    Some(".demo.Time"),
                )],
            ),
            message(
                "Vector3",
                vec![
                    field("x", 1, Type::Double, Label::Optional, None),
                    field("y", 2, Type::Double, Label::Optional, None),
                    field("z", 3, Type::Double, Label::Optional, None),
                ],
            ),
        ],
        ..Default::default()
    };
    let imu = FileDescriptorProto {
        name: Some("demo/imu.proto".into()),
        package: Some("demo".into()),
        syntax: Some("proto3".into()),
        dependency: vec!["demo/common.proto".into()],
        message_type: vec![message(
            "Imu",
            vec![
                field(
                    "header",
                    1,
                    Type::Message,
                    Label::Optional,
                    Some(".demo.Header"),
                ),
                field(
                    "angular_velocity",
                    2,
                    Type::Message,
                    Label::Optional,
                    Some(".demo.Vector3"),
                ),
                field("cov", 3, Type::Float, Label::Repeated, None),
                field("ok", 4, Type::Bool, Label::Optional, None),
                field("temp", 5, Type::Sint32, Label::Optional, None),
                field("frame", 6, Type::String, Label::Optional, None),
            ],
        )],
        ..Default::default()
    };
    FileDescriptorSet {
        file: vec![common, imu],
    }
    .encode_to_vec()
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn len_field(number: u32, body: &[u8], out: &mut Vec<u8>) {
    varint(u64::from(number << 3 | 2), out);
    varint(body.len() as u64, out);
    out.extend_from_slice(body);
}

/// Message k: stamp = (100 + k s, 250 ms), w = (k, -k, 0 omitted), cov = [k, k/2] packed,
/// ok = k odd, temp = -k (zigzag), frame "imu".
fn imu_payload(k: u32) -> Vec<u8> {
    let mut time = Vec::new();
    varint(8, &mut time);
    varint(u64::from(100 + k), &mut time);
    varint(16, &mut time);
    varint(250_000_000, &mut time);
    let mut header = Vec::new();
    len_field(1, &time, &mut header);
    let mut w = Vec::new();
    w.push(1 << 3 | 1);
    w.extend_from_slice(&f64::from(k).to_le_bytes());
    w.push(2 << 3 | 1);
    w.extend_from_slice(&(-f64::from(k)).to_le_bytes());
    let mut cov = Vec::new();
    cov.extend_from_slice(&(k as f32).to_le_bytes());
    cov.extend_from_slice(&(k as f32 / 2.0).to_le_bytes());
    let mut p = Vec::new();
    len_field(1, &header, &mut p);
    len_field(2, &w, &mut p);
    len_field(3, &cov, &mut p);
    if k % 2 == 1 {
        p.push(4 << 3);
        p.push(1);
    }
    p.push(5 << 3);
    varint(u64::from(2 * k - 1), &mut p); // zigzag(-k) = 2k - 1 for k >= 1
    len_field(6, b"imu", &mut p);
    p
}

fn imu_topic(n: u32) -> Topic<'static> {
    Topic {
        topic: "/imu",
        encoding: "protobuf",
        schema: Some(("demo.Imu", "protobuf", imu_descriptor())),
        messages: (1..=n)
            .map(|k| (u64::from(k) * 10_000_000, imu_payload(k)))
            .collect(),
    }
}

#[test]
fn protobuf_messages_decode_from_the_descriptor_set_at_run_time() {
    let bytes = write(WriteOptions::new(), &[imu_topic(50)]);
    let log = decode(&bytes).unwrap();
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    let names: Vec<&str> = log.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "/imu/header.stamp.sec",
            "/imu/header.stamp.nanosec",
            "/imu/angular_velocity.x",
            "/imu/angular_velocity.y",
            "/imu/angular_velocity.z",
            "/imu/cov[0]",
            "/imu/cov[1]",
            "/imu/ok",
            "/imu/temp",
        ]
    );
    let c = |n: &str| log.channel(n).unwrap();
    assert!(log.channels.iter().all(|ch| ch.len() == 50));
    assert_eq!(c("/imu/angular_velocity.y").values[6], -7.0);
    // z is never on the wire: proto3 scalars without presence are 0.
    assert!(
        c("/imu/angular_velocity.z")
            .values
            .iter()
            .all(|v| *v == 0.0)
    );
    assert_eq!(c("/imu/cov[1]").values[2], 1.5);
    assert_eq!(c("/imu/temp").values[4], -5.0);
    assert_eq!(&c("/imu/ok").values[..3], &[1.0, 0.0, 1.0]);
    assert_eq!(c("/imu/temp").time[0], 0.0);
}

#[test]
fn header_stamp_times_come_from_sec_and_nanosec() {
    let bytes = write(WriteOptions::new(), &[imu_topic(5)]);
    let log = decode_with(
        &bytes,
        McapOptions {
            time_source: TimeSource::HeaderStamp,
            ..McapOptions::default()
        },
    )
    .unwrap();
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    // Times count from the first header stamp (101.25 s), kept as the origin.
    assert_eq!(
        log.channel("/imu/temp").unwrap().time,
        [0.0, 1.0, 2.0, 3.0, 4.0]
    );
    assert_eq!(log.metadata.origin_ns, Some(101_250_000_000));
}

fn json_topic(topic: &'static str, n: u64, schema: bool) -> Topic<'static> {
    Topic {
        topic,
        encoding: "json",
        schema: schema.then(|| {
            (
                "Pose",
                "jsonschema",
                br#"{"type":"object","properties":{"pos":{"type":"object"}}}"#.to_vec(),
            )
        }),
        messages: (0..n)
            .map(|k| {
                let text = format!(
                    r#"{{"header":{{"stamp":{{"sec":{},"nanosec":500000000}}}},"pos":{{"x":{},"y":{}}},"q":[1,0,0,{}],"name":"p","armed":{}}}"#,
                    k,
                    k as f64 * 0.5,
                    -(k as f64),
                    k,
                    k % 2 == 0
                );
                (1_000_000_000 + k * 20_000_000, text.into_bytes())
            })
            .collect(),
    }
}

#[test]
fn json_messages_flatten_nested_objects_and_arrays_across_many_lz4_chunks() {
    let opts = WriteOptions::new()
        .compression(Some(Compression::Lz4))
        .chunk_size(Some(512));
    let bytes = write(
        opts,
        &[
            json_topic("/pose", 200, true),
            json_topic("/raw", 30, false),
        ],
    );
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(
        summary.chunk_indexes.len() > 10,
        "{}",
        summary.chunk_indexes.len()
    );
    let log = decode(&bytes).unwrap();
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    let c = |n: &str| log.channel(n).unwrap();
    assert_eq!(c("/pose/pos.x").len(), 200);
    assert_eq!(c("/pose/pos.x").values[199], 99.5);
    assert_eq!(c("/pose/q[3]").values[10], 10.0);
    assert_eq!(c("/pose/armed").values[..2], [1.0, 0.0]);
    assert_eq!(c("/raw/pos.y").values[29], -29.0);
    assert!(log.channel("/pose/name").is_none());
    assert_eq!(c("/pose/pos.x").time[1], 0.02);
    assert_eq!(samples(&log), 200 * 9 + 30 * 9);
}

#[test]
fn files_without_chunks_or_summary_read_the_same() {
    let topics = [imu_topic(20), json_topic("/pose", 20, true)];
    let reference = decode(&write(WriteOptions::new(), &topics)).unwrap();
    let unchunked = WriteOptions::new().use_chunks(false);
    let no_summary = WriteOptions::new()
        .emit_summary_records(false)
        .emit_chunk_indexes(false)
        .emit_statistics(false);
    let uncompressed = WriteOptions::new().compression(None);
    for opts in [unchunked, no_summary, uncompressed] {
        let log = decode(&write(opts.clone(), &topics)).unwrap();
        assert!(log.warnings.is_empty(), "{opts:?}: {:?}", log.warnings);
        assert_eq!(log.channels, reference.channels, "{opts:?}");
    }
}

#[test]
fn unsupported_encodings_are_skipped_with_a_warning_and_the_rest_decodes() {
    let topics = [
        json_topic("/pose", 5, true),
        Topic {
            topic: "/ros1",
            encoding: "ros1",
            schema: Some(("std_msgs/Float64", "ros1msg", b"float64 data".to_vec())),
            messages: vec![(1, vec![0; 8])],
        },
        Topic {
            topic: "/idl",
            encoding: "cdr",
            schema: Some(("pkg/msg/T", "ros2idl", b"module pkg {};".to_vec())),
            messages: vec![(2, vec![0, 1, 0, 0])],
        },
        Topic {
            topic: "/pb",
            encoding: "protobuf",
            schema: Some(("demo.Nope", "protobuf", imu_descriptor())),
            messages: vec![(3, vec![])],
        },
        Topic {
            topic: "/bad_json",
            encoding: "json",
            schema: None,
            messages: vec![(4, b"{\"x\": 1}".to_vec()), (5, b"{\"x\": ".to_vec())],
        },
    ];
    let log = decode(&write(WriteOptions::new(), &topics)).unwrap();
    assert_eq!(log.channel("/pose/pos.x").unwrap().len(), 5);
    assert_eq!(log.channel("/bad_json/x").unwrap().values, [1.0]);
    let w = log.warnings.join("\n");
    assert!(
        w.contains("topic `/ros1`: message encoding `ros1` is not supported"),
        "{w}"
    );
    assert!(
        w.contains("topic `/idl`: cdr messages with a `ros2idl` schema are not supported"),
        "{w}"
    );
    assert!(w.contains("topic `/pb`: its protobuf schema `demo.Nope`: the FileDescriptorSet has no message `demo.Nope`"), "{w}");
    assert!(
        w.contains("topic `/bad_json`: 1 of 2 messages could not be decoded"),
        "{w}"
    );
    assert!(w.contains("invalid JSON"), "{w}");
}

#[test]
fn out_of_order_and_repeated_times_are_sorted_and_dropped_with_warnings() {
    let mut t = json_topic("/pose", 4, false);
    t.messages.swap(0, 2);
    let repeated = t.messages[1].clone();
    t.messages
        .push((repeated.0, br#"{"pos":{"x":1000}}"#.to_vec()));
    let log = decode(&write(WriteOptions::new().use_chunks(false), &[t])).unwrap();
    let x = log.channel("/pose/pos.x").unwrap();
    assert_eq!(x.time, [0.0, 0.02, 0.04, 0.06]);
    assert_eq!(x.values, [0.0, 0.5, 1.0, 1.5]);
    let w = log.warnings.join("\n");
    assert!(w.contains("out of time order"), "{w}");
    assert!(w.contains("1 samples repeated the time stamp"), "{w}");
}

#[test]
fn long_arrays_keep_the_first_64_elements_and_warn() {
    let t = Topic {
        topic: "/scan",
        encoding: "json",
        schema: None,
        messages: vec![(
            0,
            format!(
                "{{\"ranges\": [{}]}}",
                (0..100)
                    .map(|i| i.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            )
            .into_bytes(),
        )],
    };
    let log = decode(&write(WriteOptions::new(), &[t])).unwrap();
    assert_eq!(log.channels.len(), 64);
    assert_eq!(log.channel("/scan/ranges[63]").unwrap().values, [63.0]);
    assert!(
        log.warnings
            .iter()
            .any(|w| w.contains("array `ranges` has up to 100 elements; only the first 64")),
        "{:?}",
        log.warnings
    );
}
