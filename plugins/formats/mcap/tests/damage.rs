//! Bad input: empty, wrong magic, truncated at every offset, bytes flipped at every offset,
//! lengths past the end, huge declared arrays and chunks, damaged summaries and chunks.
//! The decoder must answer each with a clear error or a warning, and never panic.
#![allow(clippy::unwrap_used)]

mod common;

use common::{Topic, decode, decode_with, real, samples, write};
use mcap::WriteOptions;
use sysid_core::Error;
use sysid_format_mcap::McapOptions;

fn decode_error(bytes: &[u8]) -> (Option<u64>, String) {
    match decode(bytes) {
        Err(Error::Decode {
            format,
            offset,
            reason,
        }) => {
            assert_eq!(format, "mcap");
            (offset, reason)
        }
        other => panic!("expected a decode error, got {other:?}"),
    }
}

#[test]
fn an_empty_file_is_an_error_at_byte_zero() {
    let (offset, reason) = decode_error(&[]);
    assert_eq!(offset, Some(0));
    assert!(reason.contains("empty"), "{reason}");
}

#[test]
fn a_file_with_the_wrong_magic_says_what_it_starts_with() {
    let (offset, reason) = decode_error(b"PK\x03\x04 this is a zip");
    assert_eq!(offset, Some(0));
    assert!(
        reason.contains("not an MCAP file: it starts with 50 4B 03 04"),
        "{reason}"
    );
    let e = decode(b"\x89MCA").unwrap_err().to_string();
    assert!(
        e.contains("mcap: the file is truncated: it ends after 4 of the 8 magic bytes"),
        "{e}"
    );
    assert!(e.contains("(at byte 4)"), "{e}");
}

/// Truncation at every offset: an error naming a byte within the file, or a warning naming
/// the damage; never fewer samples than a shorter prefix gave.
fn truncate_everywhere(bytes: &[u8]) {
    let full = decode(bytes).unwrap();
    let mut last = 0;
    let mut errors = 0;
    let mut warned = 0;
    for n in 0..bytes.len() {
        match decode(&bytes[..n]) {
            Ok(log) => {
                warned += 1;
                assert!(
                    log.warnings.iter().any(|w| w.contains("byte")),
                    "prefix {n}: no warning: {:?}",
                    log.warnings
                );
                let s = samples(&log) + log.metadata.messages.len();
                assert!(s >= last, "prefix {n}: {s} samples after {last}");
                last = s;
            }
            Err(Error::Decode { offset, .. }) => {
                errors += 1;
                assert!(offset.unwrap() <= n as u64, "prefix {n}: offset {offset:?}");
                assert_eq!(last, 0, "prefix {n}: an error after data was decodable");
            }
            Err(e) => panic!("prefix {n}: unexpected error kind {e}"),
        }
    }
    assert!(
        errors > 0 && warned > 0,
        "{errors} errors, {warned} warnings"
    );
    assert!(last <= samples(&full) + full.metadata.messages.len());
}

#[test]
fn truncating_the_uncompressed_cdr_bag_at_every_offset_never_panics() {
    // One uncompressed chunk holds all 7 messages: a cut inside it keeps the messages before.
    truncate_everywhere(&real("rosbag2_cdr_test_0.mcap"));
    let bytes = real("rosbag2_cdr_test_0.mcap");
    let half = decode(&bytes[..6000]).unwrap();
    assert!(samples(&half) > 0);
    assert!(samples(&half) < 3 * 13 + 4 * 157);
    let w = half.warnings.join("\n");
    assert!(w.contains("chunk at byte"), "{w}");
}

#[test]
fn truncating_the_zstd_talker_bag_at_every_offset_never_panics() {
    truncate_everywhere(&real("rosbag2_talker.mcap"));
}

#[test]
fn flipping_any_byte_of_a_real_bag_never_panics() {
    // The uncompressed bag: flips land in record framing, schemas and CDR payloads alike.
    {
        let name = "rosbag2_cdr_test_0.mcap";
        let bytes = real(name);
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0xff;
            // Any outcome but a panic is acceptable; errors must name the format.
            if let Err(e) = decode(&b) {
                assert!(e.to_string().starts_with("mcap: "), "{name} byte {i}: {e}");
            }
        }
    }
}

#[test]
fn flipping_any_byte_of_a_small_chunked_json_file_never_panics() {
    let t = Topic {
        topic: "/x",
        encoding: "json",
        schema: None,
        messages: (0..20)
            .map(|k| (k, format!("{{\"v\":[{k},2]}}").into_bytes()))
            .collect(),
    };
    let bytes = write(WriteOptions::new().chunk_size(Some(200)), &[t]);
    for i in 0..bytes.len() {
        for x in [0xff, 0x80, 0x01] {
            let mut b = bytes.clone();
            b[i] ^= x;
            let _ = decode(&b);
        }
    }
}

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn header_record() -> Vec<u8> {
    let mut body = Vec::new();
    for s in ["", "hand-made"] {
        body.extend_from_slice(&(s.len() as u32).to_le_bytes());
        body.extend_from_slice(s.as_bytes());
    }
    record(0x01, &body)
}

#[test]
fn a_length_pointing_past_the_end_names_the_record_and_offset() {
    let mut f = mcap::MAGIC.to_vec();
    f.extend(header_record());
    let at = f.len();
    f.push(0x05);
    f.extend_from_slice(&u64::MAX.to_le_bytes());
    f.extend_from_slice(&[0; 30]);
    let (offset, reason) = decode_error(&f);
    assert_eq!(offset, Some(at as u64));
    assert!(
        reason.contains(&format!(
            "message record at byte {at} declares 18446744073709551615 bytes but only 30 are left"
        )),
        "{reason}"
    );
}

#[test]
fn a_string_length_past_its_record_is_skipped_not_allocated() {
    // A channel record whose topic claims 4 GiB: refused before the parser reserves it.
    let mut f = mcap::MAGIC.to_vec();
    f.extend(header_record());
    let mut body = vec![1, 0, 0, 0];
    body.extend_from_slice(&u32::MAX.to_le_bytes());
    body.extend_from_slice(b"/t");
    f.extend(record(0x04, &body));
    f.extend(record(0x0f, &[0; 4]));
    let log = decode(&f).unwrap();
    let w = log.warnings.join("\n");
    assert!(
        w.contains("channel record is too short: its 4294967295-byte string"),
        "{w}"
    );
}

fn float_seq_bag(count: u32) -> Vec<u8> {
    let mut bad = vec![0, 1, 0, 0];
    bad.extend_from_slice(&count.to_le_bytes());
    let mut good = vec![0, 1, 0, 0];
    good.extend_from_slice(&2u32.to_le_bytes());
    good.extend_from_slice(&[0; 4]); // align to 8
    good.extend_from_slice(&1.5f64.to_le_bytes());
    good.extend_from_slice(&2.5f64.to_le_bytes());
    let t = Topic {
        topic: "/seq",
        encoding: "cdr",
        schema: Some(("pkg/msg/Seq", "ros2msg", b"float64[] v\n".to_vec())),
        messages: vec![(1, good.clone()), (2, bad), (3, good)],
    };
    write(WriteOptions::new(), &[t])
}

#[test]
fn a_huge_declared_array_skips_that_message_with_a_warning() {
    let log = decode(&float_seq_bag(u32::MAX)).unwrap();
    assert_eq!(log.channel("/seq/v[1]").unwrap().values, [2.5, 2.5]);
    let w = log.warnings.join("\n");
    assert!(
        w.contains("topic `/seq`: 1 of 3 messages could not be decoded"),
        "{w}"
    );
    assert!(w.contains("declares 4294967295 elements"), "{w}");
}

#[test]
fn a_huge_declared_chunk_is_refused_and_the_other_chunks_still_decode() {
    let t = Topic {
        topic: "/x",
        encoding: "json",
        schema: None,
        messages: (0..40)
            .map(|k| (k, format!("{{\"v\":{k}}}").into_bytes()))
            .collect(),
    };
    let mut bytes = write(
        WriteOptions::new().chunk_size(Some(100)).compression(None),
        &[t],
    );
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let n_chunks = summary.chunk_indexes.len();
    assert!(n_chunks > 3);
    // First chunk: uncompressed_size (body bytes 16..24) set to 2^62.
    let first = summary.chunk_indexes[0].chunk_start_offset as usize + 9;
    bytes[first + 16..first + 24].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let log = decode(&bytes).unwrap();
    let v = &log.channel("/x/v").unwrap().values;
    assert!(!v.is_empty() && v.len() < 40, "{}", v.len());
    assert_eq!(*v.last().unwrap(), 39.0);
    let w = log.warnings.join("\n");
    assert!(
        w.contains("declares 4611686018427387904 uncompressed bytes, more than the"),
        "{w}"
    );
}

#[test]
fn the_summary_index_reaches_chunks_after_damage_the_linear_reader_cannot_pass() {
    let t = Topic {
        topic: "/x",
        encoding: "json",
        schema: None,
        messages: (0..40)
            .map(|k| (k, format!("{{\"v\":{k}}}").into_bytes()))
            .collect(),
    };
    let mut bytes = write(WriteOptions::new().chunk_size(Some(100)), &[t]);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    // Break the length of the record right after the first chunk (its message index).
    let c = &summary.chunk_indexes[0];
    let after = (c.chunk_start_offset + c.chunk_length) as usize;
    bytes[after + 1..after + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    let indexed = decode(&bytes).unwrap();
    assert_eq!(indexed.channel("/x/v").unwrap().len(), 40);
    let linear = decode(&common::without_summary(&bytes)).unwrap();
    let n = linear.channel("/x/v").unwrap().len();
    assert!(n < 40, "{n}");
    assert!(
        linear
            .warnings
            .iter()
            .any(|w| w.contains(&format!("at byte {after} declares"))),
        "{:?}",
        linear.warnings
    );
}

#[test]
fn a_damaged_summary_falls_back_to_the_data_section_with_a_warning() {
    let t = Topic {
        topic: "/x",
        encoding: "json",
        schema: None,
        messages: (0..10)
            .map(|k| (k, format!("{{\"v\":{k}}}").into_bytes()))
            .collect(),
    };
    let mut bytes = write(WriteOptions::new(), &[t]);
    let len = bytes.len();
    // summary_start pointing past the footer.
    let footer_body = len - 8 - 20;
    bytes[footer_body..footer_body + 8].copy_from_slice(&((len as u64) * 2).to_le_bytes());
    let log = decode(&bytes).unwrap();
    assert_eq!(log.channel("/x/v").unwrap().len(), 10);
    assert!(
        log.warnings
            .iter()
            .any(|w| w.contains("the summary section is damaged")),
        "{:?}",
        log.warnings
    );
}

#[test]
fn messages_of_an_undefined_channel_are_counted_in_a_warning() {
    let mut f = mcap::MAGIC.to_vec();
    f.extend(header_record());
    let mut body = vec![9, 0];
    body.extend_from_slice(&[0; 20]);
    body.extend_from_slice(b"{}");
    let at = f.len();
    f.extend(record(0x05, &body));
    f.extend(record(0x0f, &[0; 4]));
    let log = decode(&f).unwrap();
    let w = log.warnings.join("\n");
    assert!(
        w.contains(&format!(
            "1 messages (the first at byte {at}) name a channel id the file never defines"
        )),
        "{w}"
    );
}

#[test]
fn memory_stays_bounded_when_empty_messages_expand_to_many_implicit_zeros() {
    use prost::Message;
    use prost_types::field_descriptor_proto::{Label, Type};
    // A proto3 message with 4000 double fields; every payload is empty, so each message
    // stands for 4000 zeros.
    let fields = (1..=4000)
        .map(|i| prost_types::FieldDescriptorProto {
            name: Some(format!("f{i}")),
            number: Some(i),
            label: Some(Label::Optional as i32),
            r#type: Some(Type::Double as i32),
            ..Default::default()
        })
        .collect();
    let fds = prost_types::FileDescriptorSet {
        file: vec![prost_types::FileDescriptorProto {
            name: Some("wide.proto".into()),
            package: Some("w".into()),
            syntax: Some("proto3".into()),
            message_type: vec![prost_types::DescriptorProto {
                name: Some("Wide".into()),
                field: fields,
                ..Default::default()
            }],
            ..Default::default()
        }],
    }
    .encode_to_vec();
    let t = Topic {
        topic: "/wide",
        encoding: "protobuf",
        schema: Some(("w.Wide", "protobuf", fds)),
        messages: (0..300).map(|k| (k, Vec::new())).collect(),
    };
    let bytes = write(WriteOptions::new(), &[t]);
    // The default cap (16 samples per byte plus 4 Mi) is the same code with a bigger number;
    // a small cap keeps the test fast.
    let cap = 100_000;
    let log = decode_with(
        &bytes,
        McapOptions {
            max_samples: Some(cap),
            ..McapOptions::default()
        },
    )
    .unwrap();
    assert_eq!(samples(&log), 25 * 4000, "whole messages up to the cap");
    assert!(
        log.warnings
            .iter()
            .any(|w| w.contains("decoding stopped") && w.contains("more than 100000 samples")),
        "{:?}",
        log.warnings
    );
    let all = decode(&bytes).unwrap();
    assert_eq!(samples(&all), 300 * 4000);
}

#[test]
fn unknown_and_private_records_are_read_past() {
    let mut f = mcap::MAGIC.to_vec();
    f.extend(header_record());
    f.extend(record(0x80, b"private extension"));
    f.extend(record(0x42, b"a future record type"));
    // Channel 1: no schema, topic /j, json.
    let mut ch = vec![1, 0, 0, 0];
    for s in ["/j", "json"] {
        ch.extend_from_slice(&(s.len() as u32).to_le_bytes());
        ch.extend_from_slice(s.as_bytes());
    }
    ch.extend_from_slice(&0u32.to_le_bytes());
    f.extend(record(0x04, &ch));
    for k in 0..3u64 {
        let mut m = vec![1, 0, 0, 0, 0, 0];
        m.extend_from_slice(&(k * 1_000_000).to_le_bytes());
        m.extend_from_slice(&(k * 1_000_000).to_le_bytes());
        m.extend_from_slice(format!("{{\"v\": {k}}}").as_bytes());
        f.extend(record(0x05, &m));
        f.extend(record(0x99, &[]));
    }
    f.extend(record(0x0f, &[0; 4]));
    let log = decode(&f).unwrap();
    assert_eq!(log.channel("/j/v").unwrap().values, [0.0, 1.0, 2.0]);
    assert_eq!(log.channel("/j/v").unwrap().time, [0.0, 0.001, 0.002]);
    // No footer after the data end: every message was read, and the warning says so.
    assert_eq!(log.warnings.len(), 1, "{:?}", log.warnings);
    assert!(
        log.warnings[0].contains("ends without its footer"),
        "{:?}",
        log.warnings
    );
}

#[test]
fn a_chunk_index_repeating_a_chunk_is_skipped_so_no_chunk_is_read_twice() {
    let t = Topic {
        topic: "/x",
        encoding: "json",
        schema: None,
        messages: (0..40)
            .map(|k| (k, format!("{{\"v\":{k}}}").into_bytes()))
            .collect(),
    };
    let mut bytes = write(WriteOptions::new().chunk_size(Some(100)), &[t]);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let first = summary.chunk_indexes[0].chunk_start_offset;
    // Walk the summary section to the second chunk index record and point it at the first.
    let len = bytes.len();
    let start = u64::from_le_bytes(bytes[len - 28..len - 20].try_into().unwrap()) as usize;
    let mut pos = start;
    let mut seen = 0;
    loop {
        let opcode = bytes[pos];
        let n = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if opcode == 0x08 {
            seen += 1;
            if seen == 2 {
                // chunk_start_offset follows message_start_time and message_end_time.
                bytes[pos + 9 + 16..pos + 9 + 24].copy_from_slice(&first.to_le_bytes());
                // Clear the summary CRC (0 means none), or the summary is refused as damaged.
                bytes[len - 12..len - 8].fill(0);
                break;
            }
        }
        pos += 9 + n;
    }
    let log = decode(&bytes).unwrap();
    let v = &log.channel("/x/v").unwrap().values;
    assert!(v.len() < 40, "{}", v.len());
    assert!(
        log.warnings
            .iter()
            .any(|w| w.contains("overlaps the chunk before it")),
        "{:?}",
        log.warnings
    );
    assert!(
        !log.warnings
            .iter()
            .any(|w| w.contains("repeated the time stamp"))
    );
}

#[test]
fn a_summary_failing_its_crc_is_not_trusted() {
    let t = Topic {
        topic: "/x",
        encoding: "json",
        schema: None,
        messages: (0..10)
            .map(|k| (k, format!("{{\"v\":{k}}}").into_bytes()))
            .collect(),
    };
    let mut bytes = write(WriteOptions::new(), &[t]);
    let len = bytes.len();
    let start = u64::from_le_bytes(bytes[len - 28..len - 20].try_into().unwrap()) as usize;
    bytes[start + 20] ^= 0x55;
    let log = decode(&bytes).unwrap();
    assert_eq!(log.channel("/x/v").unwrap().len(), 10);
    assert!(
        log.warnings
            .iter()
            .any(|w| w.contains("the summary section is damaged (its CRC does not match")),
        "{:?}",
        log.warnings
    );
}

#[test]
fn flipping_any_byte_of_a_sysid_written_file_never_panics() {
    use sysid_core::{Channel, FlightLog};
    let t: Vec<f64> = (0..10).map(|k| -0.5 + k as f64 * 0.1).collect();
    let log = FlightLog {
        format: "test".into(),
        channels: vec![
            Channel {
                name: "A/x".into(),
                unit: Some("m".into()),
                time: t.clone().into(),
                values: t.clone(),
            },
            Channel {
                name: "B/y[0]".into(),
                unit: None,
                time: t[..5].into(),
                values: vec![1.0; 5],
            },
        ],
        ..FlightLog::default()
    };
    for enc in [
        sysid_format_mcap::Encoding::Protobuf,
        sysid_format_mcap::Encoding::Json,
    ] {
        let mut out = std::io::Cursor::new(Vec::new());
        sysid_format_mcap::write_mcap(&log, &mut out, enc).unwrap();
        let bytes = out.into_inner();
        let back = decode(&bytes).unwrap();
        assert_eq!(back.channels.len(), 2);
        assert_eq!(back.channels[1].values, log.channels[1].values);
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0xff;
            let _ = decode(&b);
        }
    }
}

#[test]
fn a_protobuf_schema_with_an_unknown_syntax_skips_its_topic_instead_of_panicking() {
    use prost::Message;
    // prost-reflect 0.16.5 panicked on these (error.rs:782, index out of bounds) while
    // labelling its UnknownSyntax error; `editions` is what protoc writes for edition files.
    // Found by `cargo fuzz run mcap`.
    for syntax in ["x", "editions", ""] {
        let fds = prost_types::FileDescriptorSet {
            file: vec![prost_types::FileDescriptorProto {
                name: Some("a.proto".into()),
                syntax: Some(syntax.into()),
                message_type: vec![prost_types::DescriptorProto {
                    name: Some("M".into()),
                    ..Default::default()
                }],
                ..Default::default()
            }],
        }
        .encode_to_vec();
        let t = Topic {
            topic: "/t",
            encoding: "protobuf",
            schema: Some(("M", "protobuf", fds)),
            messages: vec![(1, Vec::new())],
        };
        let log = decode(&write(WriteOptions::new(), &[t])).unwrap();
        assert!(
            log.channels.is_empty(),
            "syntax {syntax:?}: {:?}",
            log.channels
        );
        assert!(
            log.warnings
                .iter()
                .any(|w| w.contains("/t") && w.contains(&format!("syntax `{syntax}`"))),
            "syntax {syntax:?}: {:?}",
            log.warnings
        );
    }
}

#[test]
fn nanosecond_stamps_one_apart_at_epoch_times_stay_distinct_samples() {
    // At epoch times an f64 second holds about 240 ns; channel times count from the first
    // stamp in integer nanoseconds, so stamps 1 ns apart stay two samples. Found by
    // `cargo fuzz run mcap` (it used to drop the second).
    let t0 = 1_586_406_456_863_382_600u64;
    let t = Topic {
        topic: "/x",
        encoding: "json",
        schema: None,
        messages: vec![
            (t0, b"{\"v\":1}".to_vec()),
            (t0 + 1, b"{\"v\":2}".to_vec()),
            (t0 + 1_000_000, b"{\"v\":3}".to_vec()),
        ],
    };
    let log = decode(&write(WriteOptions::new(), &[t])).unwrap();
    let c = &log.channels[0];
    assert_eq!(c.values, vec![1.0, 2.0, 3.0]);
    assert_eq!(*c.time, [0.0, 1e-9, 1e-3]);
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    assert_eq!(log.metadata.origin_ns, Some(t0 as i64));
    assert_eq!(
        log.metadata.origin.as_deref(),
        Some("2020-04-09T04:27:36.863382600Z")
    );
}
