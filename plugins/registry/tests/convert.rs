//! `sysid convert`'s library half: real flight logs written as MCAP decode back to the same
//! channels, values and metadata.
#![allow(clippy::unwrap_used)]

#[path = "../../../tests/support/strictly_increasing.rs"]
mod times;

use std::path::{Path, PathBuf};

use sysid_core::{DecodeOptions, FlightLog};
use sysid_plugins::{McapEncoding, convert_to_mcap, decode_file};
use times::strictly_increasing;

fn shared(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures")
        .join(rel)
}

fn assert_same_channels(a: &FlightLog, b: &FlightLog) {
    assert_eq!(a.channels.len(), b.channels.len());
    for x in &a.channels {
        let y = b.channels.iter().find(|c| c.name == x.name).unwrap();
        // The MCAP decoder keeps channel times strictly increasing: of samples that repeat a
        // time stamp (log171's UBX3 does, and the DataFlash decoder warns about it) only the
        // first comes back. Everything else must survive bit for bit.
        let x = &strictly_increasing(x);
        assert_eq!(x.values.len(), y.values.len(), "{}", x.name);
        for (v, w) in x.values.iter().zip(&y.values) {
            assert!(
                v == w || (v.is_nan() && w.is_nan()),
                "{}: {v} vs {w}",
                x.name
            );
        }
        for (s, t) in x.time.iter().zip(&y.time) {
            assert!((s - t).abs() <= 1e-9, "{}: time {s} vs {t}", x.name);
        }
    }
}

fn round_trip(rel: &str, encoding: McapEncoding) {
    let dir = tempfile::tempdir().unwrap();
    let original = decode_file(&shared(rel), None, &DecodeOptions::default()).unwrap();
    let out = dir.path().join("flight.mcap");
    let summary = convert_to_mcap(&original, &out, encoding).unwrap();
    assert!(summary.topics > 0 && summary.messages > 0);
    assert!(!dir.path().join(".flight.mcap.partial").exists());
    let back = decode_file(&out, None, &DecodeOptions::default()).unwrap();
    assert_eq!(back.format, "mcap");
    assert_same_channels(&original, &back);
    assert_eq!(original.metadata.parameters, back.metadata.parameters);
    assert_eq!(original.metadata.modes, back.metadata.modes);
    assert_eq!(original.metadata.vehicle, back.metadata.vehicle);
}

#[test]
fn a_real_dataflash_flight_converts_to_protobuf_mcap_and_back_unchanged() {
    round_trip("logs/ardupilot/log171.bin", McapEncoding::Protobuf);
}

#[test]
fn a_real_dataflash_flight_converts_to_json_mcap_and_back_unchanged() {
    round_trip("logs/ardupilot/log171.bin", McapEncoding::Json);
}

#[test]
fn a_real_ulog_flight_converts_to_mcap_and_back_unchanged() {
    round_trip("logs/px4/sample_log_small.ulg", McapEncoding::Protobuf);
}

#[test]
fn converting_into_a_directory_is_refused_and_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let log = decode_file(
        &shared("logs/px4/sample_log_small.ulg"),
        None,
        &DecodeOptions::default(),
    )
    .unwrap();
    let err = convert_to_mcap(&log, dir.path(), McapEncoding::Json)
        .unwrap_err()
        .to_string();
    assert!(err.contains("directory"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
