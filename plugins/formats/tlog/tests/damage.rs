//! Bad input: empty, wrong magic, truncation at every offset of the reference file, a length
//! past the end, garbage between frames, bad CRCs, unknown message ids. Each gives an error
//! naming the format and byte offset, or warnings with the data before the damage intact; never
//! a panic.

#![allow(clippy::unwrap_used)]

mod common;

use std::collections::{BTreeSet, HashMap};

use common::{T0, attitude, copter_heartbeat, record, record_ends, recrc, small_log};
use sysid_core::{Channel, Error, FlightLog};
use sysid_format_tlog::{DecodedTlog, TlogDecoder};

const TLOG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/reference.tlog");

fn run(bytes: &[u8]) -> sysid_core::Result<DecodedTlog> {
    TlogDecoder.decode_log(&mut &bytes[..])
}

fn ok(bytes: &[u8]) -> DecodedTlog {
    run(bytes).unwrap()
}

/// The error's offset and text, asserting it is a tlog decode error.
fn err(bytes: &[u8]) -> (u64, String) {
    match run(bytes) {
        Err(e @ Error::Decode { .. }) => {
            let text = e.to_string();
            let Error::Decode { format, offset, .. } = e else {
                unreachable!()
            };
            assert_eq!(format, "tlog");
            assert!(text.starts_with("tlog: "), "{text}");
            (offset.unwrap(), text)
        }
        Err(e) => panic!("expected a decode error, got {e}"),
        Ok(_) => panic!("expected a decode error, got a log"),
    }
}

fn total(d: &DecodedTlog) -> u64 {
    d.message_counts.values().sum()
}

/// Every channel of `part` that `full` also has holds a prefix of `full`'s samples.
fn is_prefix(part: &FlightLog, full: &HashMap<&str, &Channel>) {
    for c in &part.channels {
        let f = full
            .get(c.name.as_str())
            .unwrap_or_else(|| panic!("{} not in the full log", c.name));
        assert!(c.len() <= f.len(), "{}", c.name);
        assert_eq!(c.time, f.time[..c.len()], "{} times", c.name);
        assert_eq!(c.values, f.values[..c.len()], "{} values", c.name);
    }
}

/// ATTITUDE records at 10 Hz from `T0`, MAVLink 2, after one vehicle heartbeat.
fn attitudes(n: u64) -> Vec<Vec<u8>> {
    let mut v = vec![record(T0, true, 1, 1, 0, &copter_heartbeat(0))];
    for k in 0..n {
        v.push(record(
            T0 + (k + 1) * 100_000,
            true,
            1,
            1,
            k as u8,
            &attitude(k as u32 * 100, 0.1 * k as f32, 0.0, 0.0),
        ));
    }
    v
}

fn roll(d: &DecodedTlog) -> Vec<f64> {
    d.log.channel("ATTITUDE/roll").unwrap().values.clone()
}

#[test]
fn empty_input_is_an_error_at_byte_zero() {
    let (offset, text) = err(b"");
    assert_eq!(offset, 0);
    assert!(text.contains("empty input"), "{text}");
}

#[test]
fn wrong_magic_is_an_error_naming_the_bytes_found() {
    let (offset, text) = err(b"ULog\x01\x12\x35\x01\x00\x00\x00\x00 not a tlog");
    assert_eq!(offset, 0);
    assert!(
        text.contains("not a tlog") && text.contains("55 4C 6F 67") && text.contains("2100"),
        "{text}"
    );
    // A plausible timestamp followed by a byte that starts no MAVLink frame.
    let mut bytes = T0.to_be_bytes().to_vec();
    bytes.extend([0xA3, 0x95, 0x80, 0, 0, 0, 0, 0, 0, 0]);
    let (offset, text) = err(&bytes);
    assert_eq!(offset, 0);
    assert!(text.contains("A3, not a MAVLink start byte"), "{text}");
}

#[test]
fn every_truncation_of_the_reference_log_keeps_every_complete_record() {
    let data = std::fs::read(TLOG).unwrap();
    let full = ok(&data);
    let by_name: HashMap<&str, &Channel> = full
        .log
        .channels
        .iter()
        .map(|c| (c.name.as_str(), c))
        .collect();
    let ends = record_ends(&data);
    assert_eq!(ends.len(), 615);
    let end_set: BTreeSet<usize> = ends.iter().copied().collect();
    // Every offset of the first 8 KiB (three sources, parameters, the first texts), then
    // every 97th offset of the rest of the 30 kB file, so the test stays quick in debug builds.
    let cuts = (0..8 * 1024).chain((8 * 1024..data.len()).step_by(97));
    let mut checked = 0;
    for k in cuts {
        let part = &data[..k];
        let complete = ends.iter().take_while(|&&e| e <= k).count() as u64;
        if complete == 0 {
            let (offset, _) = err(part);
            assert_eq!(offset, 0, "cut at {k}");
            continue;
        }
        let d = run(part).unwrap_or_else(|e| panic!("cut at {k}: {e}"));
        assert_eq!(
            total(&d),
            complete,
            "records decoded from the first {k} bytes"
        );
        let (truncated, other): (Vec<&String>, Vec<&String>) = d
            .log
            .warnings
            .iter()
            .partition(|w| w.contains("truncated record"));
        // Before the vehicle's first HEARTBEAT it is picked by message count, with a warning;
        // before its first message there is none (the ground station is never the vehicle).
        assert!(
            other
                .iter()
                .all(|w| w.starts_with("no HEARTBEAT from an autopilot")
                    || w.starts_with("no vehicle:")),
            "cut at {k}: {other:?}"
        );
        if end_set.contains(&k) {
            assert!(
                truncated.is_empty(),
                "cut at a record end {k}: {truncated:?}"
            );
        } else {
            let at = ends.iter().rev().find(|&&e| e < k).unwrap();
            assert_eq!(truncated.len(), 1, "cut at {k}: {:?}", d.log.warnings);
            assert!(
                truncated[0].contains(&format!("truncated record at the end (at byte {at})")),
                "{}",
                truncated[0]
            );
            assert!(d.damage.truncated_tail);
        }
        if d.vehicle.is_some() {
            assert_eq!(d.vehicle, full.vehicle, "cut at {k}");
        }
        is_prefix(&d.log, &by_name);
        checked += 1;
    }
    assert_eq!(
        checked,
        8 * 1024 - ends[0] + (data.len() - 8 * 1024).div_ceil(97)
    );
}

#[test]
fn a_length_field_pointing_past_the_end_is_a_truncation_warning() {
    let recs = attitudes(3);
    let mut log: Vec<u8> = recs.concat();
    let cut_at = log.len();
    // A last frame claiming a 255-byte payload that the file does not hold.
    let mut last = recs[1].clone();
    last[9] = 255;
    log.extend(&last);
    let d = ok(&log);
    assert_eq!(roll(&d), [0.0, f64::from(0.1f32), f64::from(0.2f32)]);
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    let w = &d.log.warnings[0];
    assert!(
        w.contains(&format!("(at byte {cut_at})")) && w.contains("needs 275 bytes"),
        "{w}"
    );
}

#[test]
fn a_length_field_too_long_inside_the_file_fails_the_crc_and_decoding_resumes() {
    let recs = attitudes(12);
    let bad_at: usize = recs[..3].iter().map(Vec::len).sum();
    let mut damaged = recs.clone();
    damaged[3][9] = 200; // the length byte is covered by the CRC
    let d = ok(&damaged.concat());
    assert_eq!(d.damage.bad_crc, 1);
    let mut want: Vec<f64> = (0..12).map(|k| f64::from(0.1 * k as f32)).collect();
    want.remove(2);
    assert_eq!(roll(&d), want);
    let w = d.log.warnings.join("\n");
    assert!(
        w.contains(&format!(
            "skipped 1 frame(s) whose CRC does not match (first at byte {bad_at})"
        )),
        "{w}"
    );
    assert!(
        w.contains(&format!(
            "skipped {} byte(s) in 1 damaged stretch(es)",
            recs[3].len()
        )),
        "{w}"
    );
    // Near the end the claimed frame runs past the input: the records after it still count.
    let mut damaged = attitudes(5);
    damaged[3][9] = 200;
    let d = ok(&damaged.concat());
    assert_eq!(roll(&d).len(), 4);
    assert!(!d.damage.truncated_tail);
    assert_eq!(d.damage.skipped_bytes, recs[3].len() as u64);
}

#[test]
fn garbage_between_frames_is_skipped_with_its_offset_and_size() {
    let recs = attitudes(4);
    let mut log: Vec<u8> = recs[..3].concat();
    let at = log.len();
    log.extend(b"\xFE\xFD line noise from a radio \xFD\xFE\x00");
    let garbage = log.len() - at;
    log.extend(recs[3..].concat());
    let d = ok(&log);
    assert_eq!(roll(&d).len(), 4);
    assert_eq!(d.damage.skipped_bytes, garbage as u64);
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    assert!(
        d.log.warnings[0].contains(&format!(
            "skipped {garbage} byte(s) in 1 damaged stretch(es) that are not valid records (first at byte {at})"
        )),
        "{}",
        d.log.warnings[0]
    );
}

#[test]
fn a_frame_with_a_bad_crc_is_skipped_and_counted() {
    let mut recs = attitudes(4);
    let n = recs[2].len();
    recs[2][n - 1] ^= 0xFF; // the CRC's high byte
    let bad_at: usize = recs[..2].iter().map(Vec::len).sum();
    let d = ok(&recs.concat());
    assert_eq!(d.damage.bad_crc, 1);
    assert_eq!(
        roll(&d),
        [0.0, f64::from(0.2f32), f64::from(0.3f32)],
        "the frame with roll 0.1 is gone"
    );
    assert!(
        d.log.warnings[0].contains(&format!("first at byte {bad_at}")),
        "{:?}",
        d.log.warnings
    );
    // Several bad frames: one warning with the count and the first offset.
    let mut recs = attitudes(6);
    for r in [2, 4] {
        let n = recs[r].len();
        recs[r][n - 2] ^= 0x01;
    }
    let d = ok(&recs.concat());
    assert_eq!(d.damage.bad_crc, 2);
    assert!(
        d.log.warnings[0].starts_with("skipped 2 frame(s) whose CRC does not match"),
        "{:?}",
        d.log.warnings
    );
}

#[test]
fn an_unknown_message_id_is_stepped_over_and_reported() {
    let mut recs = attitudes(3);
    // Message id 60 000 (not in the dialect) with a 5-byte payload; its CRC cannot be checked.
    let mut unknown = (T0 + 150_000).to_be_bytes().to_vec();
    unknown.extend([
        0xFD, 5, 0, 0, 9, 1, 1, 0x60, 0xEA, 0x00, 1, 2, 3, 4, 5, 0xAB, 0xCD,
    ]);
    let at: usize = recs[..2].iter().map(Vec::len).sum();
    recs.insert(2, unknown.clone());
    recs.insert(3, unknown);
    let d = ok(&recs.concat());
    assert_eq!(roll(&d).len(), 3);
    assert_eq!(d.damage.unknown_id, 2);
    assert_eq!(d.damage.skipped_bytes, 0);
    assert_eq!(d.message_counts["UNKNOWN_60000"], 2);
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    assert!(
        d.log.warnings[0].contains("2 frame(s) of 1 message id(s)")
            && d.log.warnings[0].contains(&format!("(60000; first at byte {at})")),
        "{}",
        d.log.warnings[0]
    );
}

#[test]
fn a_file_of_only_damaged_frames_is_an_error() {
    let mut recs = attitudes(2);
    for r in &mut recs {
        let n = r.len();
        r[n - 1] ^= 0x55;
    }
    let (offset, text) = err(&recs.concat());
    assert_eq!(offset, 0);
    assert!(
        text.contains("no record could be decoded") && text.contains("3 frame(s) with a bad CRC"),
        "{text}"
    );
}

#[test]
fn a_corrupted_byte_anywhere_in_a_small_log_never_panics_and_keeps_most_records() {
    let data = small_log(true);
    let full = ok(&data);
    let n = total(&full);
    for (k, flip) in (0..data.len())
        .step_by(7)
        .zip([0x01u8, 0x80, 0xFF].iter().cycle())
    {
        let mut bad = data.clone();
        bad[k] ^= flip;
        match run(&bad) {
            Ok(d) => {
                // One damaged record, and at most the one after it when the damage hid its start.
                assert!(total(&d) + 2 >= n, "flip at {k}: {} of {n}", total(&d));
            }
            Err(e) => assert!(k < 30, "flip at {k}: {e}"),
        }
    }
}

#[test]
fn the_recrc_helper_makes_an_edited_frame_valid_again() {
    // Guards the helper the synthetic tests rely on.
    let mut r = record(T0, true, 1, 1, 0, &attitude(1, 0.5, 0.0, 0.0));
    r[8 + 10] ^= 0x01;
    let d = ok(&recrc(r, 39));
    assert_eq!(d.damage.bad_crc, 0);
    assert_eq!(total(&d), 1);
}
