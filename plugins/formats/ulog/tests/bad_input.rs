//! Damaged and hostile input: a clear error naming the format and the byte offset, or a
//! warning with the data before the damage intact; never a panic, never an allocation sized by
//! an unchecked length.
#![allow(clippy::unwrap_used)]

mod common;

use common::{Writer, XorShift, damaged, message_starts, read_log};
use sysid_core::{Error, FlightLog};
use sysid_format_ulog::decode_bytes;

fn decode_error(bytes: &[u8]) -> (Option<u64>, String) {
    match decode_bytes(bytes) {
        Err(e @ Error::Decode { .. }) => {
            let text = e.to_string();
            let Error::Decode { format, offset, .. } = e else {
                unreachable!()
            };
            assert_eq!(format, "ulog");
            (offset, text)
        }
        other => panic!("expected a decode error, got {other:?}"),
    }
}

/// A small valid log: two instances of a topic with a nested type and an array.
fn small_log() -> Writer {
    let mut w = Writer::new(1_000);
    w.flags(0, [0; 3])
        .format("vec3:float x;float y;float z;")
        .format("imu:uint64_t timestamp;vec3 gyro;int16_t[2] raw;uint8_t[2] _padding0;")
        .info("char[3] sys_name", b"PX4")
        .param_i32("SYS_AUTOSTART", 4001)
        .subscribe(0, 1, "imu")
        .subscribe(1, 2, "imu");
    for k in 0..20u64 {
        for id in [1u16, 2] {
            let mut r = (10_000 + k * 1_000).to_le_bytes().to_vec();
            for v in [k as f32, -(k as f32), 0.5] {
                r.extend_from_slice(&v.to_le_bytes());
            }
            r.extend_from_slice(&(k as i16).to_le_bytes());
            r.extend_from_slice(&(-(k as i16)).to_le_bytes());
            w.data(id, &r);
        }
    }
    w
}

fn channel<'a>(log: &'a FlightLog, name: &str) -> &'a sysid_core::Channel {
    log.channel(name)
        .unwrap_or_else(|| panic!("no {name} in {:?}", names(log)))
}

fn names(log: &FlightLog) -> Vec<&str> {
    log.channels.iter().map(|c| c.name.as_str()).collect()
}

#[test]
fn empty_input_is_an_error_at_byte_zero() {
    let (offset, text) = decode_error(&[]);
    assert_eq!(offset, Some(0));
    assert!(text.starts_with("ulog: empty input"), "{text}");
}

#[test]
fn wrong_magic_is_an_error_that_shows_the_bytes() {
    let (offset, text) = decode_error(b"QFIELD\x01\x02 not a log at all");
    assert_eq!(offset, Some(0));
    assert!(
        text.contains("not a ULog file") && text.contains("51 46 49"),
        "{text}"
    );
}

#[test]
fn a_header_cut_short_is_an_error_saying_so() {
    let bytes = small_log().bytes;
    let (offset, text) = decode_error(&bytes[..11]);
    assert_eq!(offset, Some(11));
    assert!(
        text.contains("shorter than the 16-byte ULog header"),
        "{text}"
    );
}

#[test]
fn the_small_synthetic_log_decodes_with_nested_fields_and_instances() {
    let log = decode_bytes(&small_log().bytes).unwrap();
    assert_eq!(
        names(&log),
        [
            "imu[0]/gyro.x",
            "imu[0]/gyro.y",
            "imu[0]/gyro.z",
            "imu[0]/raw[0]",
            "imu[0]/raw[1]",
            "imu[1]/gyro.x",
            "imu[1]/gyro.y",
            "imu[1]/gyro.z",
            "imu[1]/raw[0]",
            "imu[1]/raw[1]",
        ]
    );
    let c = channel(&log, "imu/gyro.y");
    assert_eq!(c.len(), 20);
    assert_eq!(c.time[3], 0.013);
    assert_eq!(c.values[3], -3.0);
    assert_eq!(channel(&log, "imu[1]/raw[1]").values[19], -19.0);
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
}

/// Every channel of `part` is a prefix of the same channel of `full`.
fn assert_prefix_of(part: &FlightLog, full: &FlightLog, cut: usize) {
    for c in &part.channels {
        let f = full
            .channels
            .iter()
            .find(|x| x.name == c.name)
            .unwrap_or_else(|| panic!("cut at {cut}: {} is not in the full log", c.name));
        assert!(c.len() <= f.len(), "cut at {cut}: {} grew", c.name);
        assert_eq!(
            c.time[..],
            f.time[..c.len()],
            "cut at {cut}: {} time",
            c.name
        );
        let same = c
            .values
            .iter()
            .zip(&f.values)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "cut at {cut}: {} values differ", c.name);
    }
}

#[test]
fn a_real_log_cut_at_any_offset_keeps_everything_before_the_cut() {
    // The smallest real log (487 kB): every byte through the header, the flag bits and the
    // first format definitions, then a prime stride through definitions, data and the
    // appended sections.
    let bytes = read_log("sample_appended_multiple.ulg");
    let full = decode_bytes(&bytes).unwrap();
    let starts = message_starts(&bytes);
    let mut cuts: Vec<usize> = (0..4096).collect();
    cuts.extend((4096..bytes.len()).step_by(1997));
    let (mut errors, mut partial) = (0, 0);
    for cut in cuts {
        match decode_bytes(&bytes[..cut]) {
            Ok(log) => {
                partial += 1;
                assert_prefix_of(&log, &full, cut);
                let on_boundary = cut == 16 || starts.binary_search(&cut).is_ok();
                if !on_boundary {
                    assert!(
                        log.warnings.iter().any(|w| w.contains("truncated")),
                        "cut at {cut}: no truncation warning in {:?}",
                        log.warnings
                    );
                }
            }
            Err(Error::Decode { format, offset, .. }) => {
                errors += 1;
                assert_eq!(format, "ulog");
                let offset = offset.unwrap_or_else(|| panic!("cut at {cut}: no offset"));
                assert!(offset <= cut as u64, "cut at {cut}: offset {offset}");
            }
            Err(e) => panic!("cut at {cut}: unexpected error {e}"),
        }
    }
    // Before the first data message nothing can be decoded; after it, something always is.
    assert!(errors > 4000, "{errors} errors");
    assert!(partial > 150, "{partial} partial logs");
}

#[test]
fn a_length_field_pointing_past_the_end_is_a_truncation_warning() {
    let mut w = small_log();
    let good = decode_bytes(&w.bytes).unwrap();
    w.bytes
        .extend_from_slice(&[0xff, 0xff, b'D', 1, 0, 9, 9, 9]);
    let log = decode_bytes(&w.bytes).unwrap();
    assert_eq!(log.channels, good.channels);
    let warning = log
        .warnings
        .iter()
        .find(|w| w.contains("truncated"))
        .unwrap();
    assert!(
        warning.contains("65538-byte `D` message") && warning.contains("8 of its bytes"),
        "{warning}"
    );
}

#[test]
fn a_huge_declared_array_is_refused_without_allocating_it() {
    let mut w = Writer::new(0);
    w.format("big:uint64_t timestamp;double[65535] x;")
        .format("bomb:uint64_t timestamp;big[65535] y;")
        .format("small:uint64_t timestamp;float v;")
        .format("broken:uint64_t timestamp;float[99999999999999999999999] x;")
        .subscribe(0, 1, "big")
        .subscribe(0, 2, "bomb")
        .subscribe(0, 3, "small")
        .subscribe(0, 4, "broken")
        .data(3, &[7, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x80, 0x3f]);
    let log = decode_bytes(&w.bytes).unwrap();
    assert_eq!(names(&log), ["small[0]/v"]);
    assert_eq!(channel(&log, "small/v").values, [1.0]);
    let text = log.warnings.join("\n");
    assert!(
        text.contains("larger than the largest data message"),
        "{text}"
    );
    assert!(text.contains("array size"), "{text}");
}

#[test]
fn unknown_message_types_are_skipped_with_a_warning() {
    let mut w = small_log();
    let good = decode_bytes(&w.bytes).unwrap();
    w.msg(b'X', &[1, 2, 3, 4]).msg(b'x', &[0; 40]);
    w.data(1, &[0; 24]);
    let log = decode_bytes(&w.bytes).unwrap();
    assert_eq!(channel(&log, "imu/gyro.x").len(), 21);
    assert_eq!(
        channel(&log, "imu[1]/gyro.x").values,
        channel(&good, "imu[1]/gyro.x").values
    );
    let warning = log
        .warnings
        .iter()
        .find(|w| w.contains("unknown type"))
        .unwrap();
    assert!(warning.contains("(2x, first at byte"), "{warning}");
}

#[test]
fn corrupt_headers_resynchronise_at_the_next_sync_marker() {
    let mut w = small_log();
    let damage = w.bytes.len();
    w.bytes
        .extend_from_slice(&[0, 0, 0, 0xde, 0xad, 0xbe, 0xef]);
    w.sync();
    w.data(2, &[0; 24]);
    let log = decode_bytes(&w.bytes).unwrap();
    assert_eq!(channel(&log, "imu[1]/gyro.x").len(), 21);
    let warning = log
        .warnings
        .iter()
        .find(|w| w.contains("sync marker"))
        .unwrap();
    assert!(
        warning.contains(&format!("first at byte {damage}")),
        "{warning}"
    );

    // Without a sync marker after the damage the rest is dropped, the start kept.
    let mut w = small_log();
    w.bytes.extend_from_slice(&[0, 0, 0, 1, 2, 3]);
    w.data(2, &[0; 24]);
    let log = decode_bytes(&w.bytes).unwrap();
    assert_eq!(channel(&log, "imu[1]/gyro.x").len(), 20);
    assert!(
        log.warnings.iter().any(|w| w.contains("no sync marker")),
        "{:?}",
        log.warnings
    );
}

#[test]
fn data_of_the_wrong_size_or_an_unknown_id_is_skipped_and_counted() {
    let mut w = small_log();
    w.data(1, &[0; 23]).data(1, &[0; 25]).data(77, &[0; 24]);
    let log = decode_bytes(&w.bytes).unwrap();
    assert_eq!(channel(&log, "imu/gyro.x").len(), 20);
    let text = log.warnings.join("\n");
    assert!(
        text.contains("size does not match their format (2x"),
        "{text}"
    );
    assert!(
        text.contains("unsubscribed message id (1x") && text.contains("message id 77"),
        "{text}"
    );
}

#[test]
fn unknown_incompatible_flags_are_an_error_at_the_flag_message() {
    let mut w = Writer::new(0);
    w.flags(0b10, [0; 3]);
    let (offset, text) = decode_error(&w.bytes);
    assert_eq!(offset, Some(16));
    assert!(text.contains("incompatible flag bits"), "{text}");
}

#[test]
fn appended_sections_drop_the_message_running_over_their_offset() {
    // Layout: definitions, two data messages, then a third one cut by the appended section,
    // which holds one more data message.
    let mut w = Writer::new(0);
    w.flags(1, [0; 3])
        .format("t:uint64_t timestamp;float v;")
        .subscribe(0, 1, "t");
    let rec = |ts: u64, v: f32| {
        let mut r = ts.to_le_bytes().to_vec();
        r.extend_from_slice(&v.to_le_bytes());
        r
    };
    w.data(1, &rec(1, 1.0)).data(1, &rec(2, 2.0));
    let cut_message = w.bytes.len();
    w.data(1, &rec(3, 3.0));
    let appended = cut_message + 7; // inside the third message
    w.bytes.truncate(appended);
    w.data(1, &rec(4, 4.0));
    // Patch the appended offset into the flag bits (at 16 + 3 + 16).
    w.bytes[35..43].copy_from_slice(&(appended as u64).to_le_bytes());
    let log = decode_bytes(&w.bytes).unwrap();
    assert_eq!(channel(&log, "t/v").values, [1.0, 2.0, 4.0]);
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
}

#[test]
fn random_damage_never_panics() {
    // A deterministic mutation loop over the head of a real log.
    let bytes = read_log("sample_logging_tagged_and_default_params.ulg");
    let head = &bytes[..120_000]; // data starts at byte 68164
    let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
    let mut decoded = 0;
    for _ in 0..300 {
        let m = damaged(head, &mut rng);
        match decode_bytes(&m) {
            Ok(_) => decoded += 1,
            Err(Error::Decode { format, offset, .. }) => {
                assert_eq!(format, "ulog");
                assert!(
                    offset.is_some_and(|o| o <= m.len() as u64),
                    "offset {offset:?}"
                );
            }
            Err(e) => panic!("unexpected error {e}"),
        }
    }
    // Most damage lands before the first data message (byte 68164), which leaves nothing.
    assert!(decoded > 50, "only {decoded} of 300 damaged heads decoded");
}

#[test]
fn a_reader_that_fails_midway_gives_an_io_error() {
    struct Failing(Vec<u8>, usize);
    impl std::io::Read for Failing {
        fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
            if self.1 >= self.0.len() {
                return Err(std::io::Error::other("disk gone"));
            }
            let n = out.len().min(5).min(self.0.len() - self.1);
            out[..n].copy_from_slice(&self.0[self.1..self.1 + n]);
            self.1 += n;
            Ok(n)
        }
    }
    use sysid_core::Decoder;
    let mut r = Failing(small_log().bytes, 0);
    let err = sysid_format_ulog::UlogDecoder
        .decode(&mut r, &Default::default())
        .unwrap_err();
    assert!(matches!(err, Error::Io(_)), "{err}");
}

#[test]
fn many_subscriptions_and_keys_cost_linear_time() {
    // Each of these would be quadratic with a linear search or an uncached layout; 30 000 of
    // each take milliseconds when the costs are linear.
    let mut fields = String::from("wide:");
    for i in 0..3_000 {
        fields.push_str(&format!("uint8_t f{i};"));
    }
    let mut w = Writer::new(0);
    w.format(&fields);
    for i in 0..30_000u32 {
        w.multi_info(false, &format!("char[1] key{i}"), b"x");
    }
    for i in 0..30_000u32 {
        w.subscribe((i % 256) as u8, (i % 60_000) as u16, "wide");
    }
    let started = std::time::Instant::now();
    let log = decode_bytes(&w.bytes).unwrap();
    assert!(
        started.elapsed().as_secs_f64() < 20.0,
        "{:?}",
        started.elapsed()
    );
    assert_eq!(log.metadata.info.len(), 30_000);
    let warning = log
        .warnings
        .iter()
        .find(|w| w.contains("timestamp"))
        .unwrap();
    assert!(warning.contains("(30000x"), "{warning}");
}
