//! Bad input: empty, wrong magic, truncation at every offset of a real file, lengths past the
//! end, unknown types, garbage in the middle. Each gives an error naming the format and byte
//! offset, or warnings with the data before the damage intact; never a panic.

#![allow(clippy::unwrap_used)]

mod common;

use std::collections::{BTreeSet, HashMap};

use common::{fmt, fmt_of_fmt, fmt_with_len, padded, rec};
use sysid_core::{Channel, Error, FlightLog};
use sysid_format_dataflash::{DataflashDecoder, DecodedLog, decoder, sniff};

const LOG171: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../tests/fixtures/logs/ardupilot/log171.bin"
);
/// The GPL-3.0 ArduCopter 4.6.2 fragment: not redistributable, so read from the shared data
/// beside the repository; the tests that need it skip (one line) where it is missing.
const COPTER462: &str = "logs/ardupilot/copter462_fragment_80k.bin";

fn run(bytes: &[u8]) -> sysid_core::Result<DecodedLog> {
    DataflashDecoder::new().decode_log(&mut &bytes[..])
}

fn ok(bytes: &[u8]) -> DecodedLog {
    run(bytes).unwrap()
}

/// The error's offset and text, asserting it is a DataFlash decode error.
fn err(bytes: &[u8]) -> (u64, String) {
    match run(bytes) {
        Err(e @ Error::Decode { .. }) => {
            let text = e.to_string();
            let Error::Decode { format, offset, .. } = e else {
                unreachable!()
            };
            assert_eq!(format, "dataflash");
            assert!(text.starts_with("dataflash: "), "{text}");
            (offset.unwrap(), text)
        }
        Err(e) => panic!("expected a decode error, got {e}"),
        Ok(_) => panic!("expected a decode error, got a log"),
    }
}

fn total(d: &DecodedLog) -> u64 {
    d.message_types.values().map(|m| m.count).sum()
}

/// Ends of the records of a well-formed log, walked with the FMT lengths.
fn record_ends(data: &[u8]) -> Vec<usize> {
    let mut lens = HashMap::from([(0x80u8, 89usize)]);
    let mut ends = Vec::new();
    let mut pos = 0;
    while pos + 3 <= data.len() {
        assert_eq!(&data[pos..pos + 2], &[0xA3, 0x95], "well-formed at {pos}");
        let len = lens[&data[pos + 2]];
        if pos + len > data.len() {
            break;
        }
        if data[pos + 2] == 0x80 {
            lens.insert(data[pos + 3], usize::from(data[pos + 4]));
        }
        pos += len;
        ends.push(pos);
    }
    ends
}

/// Every channel of `part` that `full` also has holds a prefix of `full`'s samples.
fn is_prefix(part: &FlightLog, full: &HashMap<&str, &Channel>) {
    for c in &part.channels {
        if let Some(f) = full.get(c.name.as_str()) {
            assert!(c.len() <= f.len(), "{}", c.name);
            assert_eq!(c.time, f.time[..c.len()], "{} times", c.name);
            let same = c
                .values
                .iter()
                .zip(&f.values)
                .all(|(a, b)| a == b || (a.is_nan() && b.is_nan()));
            assert!(same, "{} values", c.name);
        }
    }
}

#[test]
fn empty_input_is_an_error_at_byte_zero() {
    let (offset, text) = err(b"");
    assert_eq!(offset, 0);
    assert!(text.contains("empty"), "{text}");
}

#[test]
fn input_shorter_than_a_header_is_an_error() {
    for bytes in [&[0xA3][..], &[0xA3, 0x95]] {
        let (offset, text) = err(bytes);
        assert_eq!(offset, 0);
        assert!(text.contains("byte(s)"), "{text}");
    }
}

#[test]
fn wrong_magic_is_an_error_naming_the_bytes_found() {
    let (offset, text) = err(b"ULog\x01\x12\x35\x00 not dataflash");
    assert_eq!(offset, 0);
    assert!(text.contains("A3 95") && text.contains("55 4C"), "{text}");
}

#[test]
fn a_header_that_never_leads_to_a_record_is_an_error() {
    let mut bytes = vec![0xA3, 0x95, 0x42];
    bytes.extend([0u8; 300]);
    let (offset, text) = err(&bytes);
    assert_eq!(offset, 0);
    assert!(text.contains("no record could be decoded"), "{text}");
}

#[test]
fn every_truncation_of_a_real_log_head_keeps_every_complete_record() {
    let Some(path) = sysid_test_kit::shared_only(COPTER462) else {
        return;
    };
    let data = std::fs::read(path).unwrap();
    let full = ok(&data);
    let by_name: HashMap<&str, &Channel> = full
        .log
        .channels
        .iter()
        .map(|c| (c.name.as_str(), c))
        .collect();
    let ends = record_ends(&data);
    let end_set: BTreeSet<usize> = ends.iter().copied().collect();
    // Every offset of the first 6 KiB (FMT, FMTU, UNIT, MULT and the first data records), then
    // every 97th offset of the rest of the 80 kB file.
    let cuts = (0..6 * 1024).chain((6 * 1024..data.len()).step_by(97));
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
        let truncated: Vec<&String> = d
            .log
            .warnings
            .iter()
            .filter(|w| w.contains("truncated record"))
            .collect();
        if end_set.contains(&k) {
            assert!(
                truncated.is_empty(),
                "cut at a record end {k}: {truncated:?}"
            );
        } else {
            let at = ends.iter().rev().find(|&&e| e < k).unwrap();
            assert_eq!(truncated.len(), 1, "cut at {k}: {:?}", d.log.warnings);
            assert!(
                truncated[0].contains(&format!("at byte {at})")),
                "{}",
                truncated[0]
            );
        }
        is_prefix(&d.log, &by_name);
        checked += 1;
    }
    assert!(checked > 6500, "{checked}");
}

#[test]
fn a_record_cut_by_the_end_of_the_file_is_a_warning_with_its_offset() {
    let mut log = fmt_of_fmt();
    log.extend(fmt(0x81, "TST", "Qh", "TimeUS,V"));
    for i in 0..3u64 {
        let mut body = (1_000_000 * (i + 1)).to_le_bytes().to_vec();
        body.extend(7i16.to_le_bytes());
        log.extend(rec(0x81, &body));
    }
    let cut_at = log.len();
    log.extend(rec(0x81, &[1, 2, 3, 4, 5]));
    let d = ok(&log);
    let v = d.log.channel("TST/V").unwrap();
    assert_eq!(v.time, [1.0, 2.0, 3.0]);
    assert_eq!(v.values, [7.0, 7.0, 7.0]);
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    let w = &d.log.warnings[0];
    assert!(
        w.contains("`TST` needs 13 bytes, only 8 remain") && w.contains(&format!("byte {cut_at}")),
        "{w}"
    );
}

#[test]
fn an_fmt_length_that_disagrees_with_its_format_is_refused_and_its_records_skipped() {
    let mut log = fmt_of_fmt();
    // "Qh" needs 13 bytes; the FMT claims 200, past the end of the file.
    log.extend(fmt_with_len(0x81, 200, "BAD", "Qh", "TimeUS,V"));
    log.extend(fmt(0x82, "OK", "QB", "TimeUS,V"));
    let bad_at = log.len();
    log.extend(rec(0x81, &padded(&[9; 10], 10)));
    let mut ok_rec = 5_000_000u64.to_le_bytes().to_vec();
    ok_rec.push(42);
    log.extend(rec(0x82, &ok_rec));
    let d = ok(&log);
    assert_eq!(d.log.channel("OK/V").unwrap().values, [42.0]);
    assert!(d.log.channel("BAD/V").is_none());
    let w = d.log.warnings.join("\n");
    assert!(
        w.contains("`BAD`") && w.contains("declares length 200"),
        "{w}"
    );
    assert!(
        w.contains(&format!("skipped 13 byte(s) at byte {bad_at}")),
        "{w}"
    );
}

#[test]
fn an_unknown_message_type_in_the_middle_is_skipped_with_offset_and_count() {
    let mut log = fmt_of_fmt();
    log.extend(fmt(0x81, "TST", "QB", "TimeUS,V"));
    let r = |t: u64, v: u8| {
        let mut b = (t * 1000).to_le_bytes().to_vec();
        b.push(v);
        rec(0x81, &b)
    };
    log.extend(r(1, 1));
    let at = log.len();
    log.extend([0xA3, 0x95, 0xEE]);
    log.extend([0x11; 20]);
    log.extend(r(2, 2));
    let d = ok(&log);
    assert_eq!(d.log.channel("TST/V").unwrap().values, [1.0, 2.0]);
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    let w = &d.log.warnings[0];
    assert!(
        w.contains(&format!("skipped 23 byte(s) at byte {at}")),
        "{w}"
    );
    assert!(w.contains("unknown message type 238"), "{w}");
}

#[test]
fn garbage_in_the_middle_of_a_real_log_is_skipped_and_the_rest_decoded() {
    let clean = std::fs::read(LOG171).unwrap();
    let full = ok(&clean);
    let mut data = clean.clone();
    let (from, n) = (1_500_000usize, 1000usize);
    data[from..from + n].fill(0x55);
    let d = ok(&data);
    let skip: Vec<&String> = d
        .log
        .warnings
        .iter()
        .filter(|w| w.starts_with("skipped"))
        .collect();
    assert_eq!(skip.len(), 1, "{:?}", d.log.warnings);
    // The record the damage starts in still frames (its header is intact), so the skipped region
    // starts within a record length after `from` and ends at the first header after the damage.
    let nums: Vec<usize> = skip[0]
        .split(' ')
        .filter_map(|w| w.trim_end_matches(':').parse().ok())
        .collect();
    let (skipped, at) = (nums[0], nums[1]);
    assert!(at >= from && at < from + 256, "{}", skip[0]);
    let resumed = at + skipped;
    assert!(
        resumed >= from + n && resumed < from + n + 256,
        "{}",
        skip[0]
    );
    assert_eq!(&clean[resumed..resumed + 2], &[0xA3, 0x95]);
    // About 1000 bytes of 3 MB lost: a few dozen records, and nothing after the damage.
    let lost = total(&full) - total(&d);
    assert!(lost > 0 && lost < 80, "{lost} records lost");
    let imu = d.log.channel("IMU/GyrX").unwrap().len();
    assert!((11916 - 10..11916).contains(&imu), "{imu}");
    assert_eq!(
        d.log.channel("IMU/GyrX").unwrap().time.last(),
        full.log.channel("IMU/GyrX").unwrap().time.last()
    );
}

#[test]
fn many_damaged_regions_are_summed_up_in_one_warning() {
    let mut log = fmt_of_fmt();
    log.extend(fmt(0x81, "TST", "QB", "TimeUS,V"));
    for i in 0..100u64 {
        let mut b = (i * 1000).to_le_bytes().to_vec();
        b.push(1);
        log.extend(rec(0x81, &b));
        log.extend([0x00, 0x01, 0x02]);
    }
    let d = ok(&log);
    assert_eq!(d.log.channel("TST/V").unwrap().len(), 100);
    assert_eq!(d.log.warnings.len(), 17, "{:?}", d.log.warnings);
    assert!(
        d.log.warnings[16].contains("84 more damaged region(s)")
            && d.log.warnings[16].contains("300 byte(s) skipped in all"),
        "{}",
        d.log.warnings[16]
    );
}

#[test]
fn a_megabyte_of_headers_with_unknown_types_costs_no_memory_and_few_warnings() {
    let mut log = fmt_of_fmt();
    for _ in 0..350_000 {
        log.extend([0xA3, 0x95, 0xEE]);
    }
    let d = ok(&log);
    assert!(d.log.channels.is_empty());
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    assert!(d.log.warnings[0].contains("skipped 1050000 byte(s) at byte 89"));
}

#[test]
fn the_decoder_plugin_sniffs_dataflash_and_nothing_else() {
    let d = decoder();
    assert_eq!(d.id(), "dataflash");
    let head = std::fs::read(LOG171).unwrap();
    assert!(d.sniff(&head[..4096]));
    assert!(sniff(&[0xA3, 0x95, 0x80]));
    assert!(!sniff(b"ULog\x01\x12\x35"));
    assert!(!sniff(&[0xA3, 0x95]));
    assert!(!sniff(b""));
    let log = d
        .decode(&mut &head[..], &sysid_core::DecodeOptions::default())
        .unwrap();
    assert_eq!(log.format, "dataflash");
    assert!(log.channel("IMU/GyrX").is_some());
}
