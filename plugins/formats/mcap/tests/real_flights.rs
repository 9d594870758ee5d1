//! A real PX4 ULog and a real ArduPilot DataFlash flight converted to MCAP (what
//! `sysid convert IN OUT.mcap` does) and decoded again: the same channels, values and
//! metadata.
#![allow(clippy::unwrap_used)]

mod common;
#[path = "../../../../tests/support/strictly_increasing.rs"]
mod times;

use std::io::Cursor;

use common::decode;
use sysid_core::{DecodeOptions, FlightLog};
use sysid_format_mcap::{Encoding, write_mcap};
use times::strictly_increasing;

fn real_log(path: &str, decoder: Box<dyn sysid_core::Decoder>) -> FlightLog {
    let p = format!(
        "{}/../../../tests/fixtures/logs/{path}",
        env!("CARGO_MANIFEST_DIR")
    );
    let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{p}: {e}"));
    decoder
        .decode(&mut bytes.as_slice(), &DecodeOptions::default())
        .unwrap()
}

fn same(a: f64, b: f64, bits: bool) -> bool {
    if a.is_nan() {
        b.is_nan()
    } else if bits {
        a.to_bits() == b.to_bits()
    } else {
        a == b
    }
}

/// Converts and decodes; returns the number of samples the decoder dropped for repeating a
/// time stamp (only where the source log already had repeated time stamps).
fn assert_converts(original: &FlightLog, encoding: Encoding) -> usize {
    let mut out = Cursor::new(Vec::new());
    write_mcap(original, &mut out, encoding).unwrap();
    let bytes = out.into_inner();
    let back = decode(&bytes).unwrap();
    assert_eq!(back.channels.len(), original.channels.len());
    let bits = encoding == Encoding::Protobuf;
    let mut dropped = 0;
    for (a, b) in original.channels.iter().zip(&back.channels) {
        let a = &strictly_increasing(a);
        dropped += original.channel(&a.name).unwrap().len() - a.len();
        assert_eq!(a.name, b.name);
        assert_eq!(a.unit, b.unit, "{}", a.name);
        assert_eq!(a.len(), b.len(), "{}", a.name);
        assert!(
            a.values
                .iter()
                .zip(&b.values)
                .all(|(x, y)| same(*x, *y, bits)),
            "{}",
            a.name
        );
        assert!(
            a.time
                .iter()
                .zip(&b.time)
                .all(|(x, y)| (x - y).abs() <= 1e-9),
            "{}",
            a.name
        );
    }
    let (m, n) = (&original.metadata, &back.metadata);
    assert_eq!(n.vehicle, m.vehicle);
    assert_eq!(n.start_time, m.start_time);
    assert_eq!(n.info, m.info);
    assert_eq!(n.modes, m.modes);
    assert_eq!(n.messages, m.messages);
    assert_eq!(n.parameters.len(), m.parameters.len());
    assert!(
        m.parameters
            .iter()
            .all(|(k, v)| same(*v, n.parameters[k], true)),
        "parameters"
    );
    if dropped == 0 {
        assert!(back.warnings.is_empty(), "{:?}", back.warnings);
    } else {
        assert_eq!(
            back.warnings,
            [format!(
                "{dropped} samples repeated the time stamp of the sample before them in their \
                 channel and were dropped (the first was kept)"
            )]
        );
    }
    dropped
}

#[test]
fn a_real_px4_ulog_flight_converts_to_mcap_and_back_unchanged() {
    let log = real_log("px4/sample_log_small.ulg", sysid_format_ulog::decoder());
    assert!(log.channels.len() > 100, "{}", log.channels.len());
    for enc in [Encoding::Protobuf, Encoding::Json] {
        assert_eq!(assert_converts(&log, enc), 0);
    }
}

#[test]
fn a_real_ardupilot_dataflash_flight_converts_to_mcap_and_back_unchanged() {
    let log = real_log("ardupilot/log171.bin", sysid_format_dataflash::decoder());
    assert!(log.channel("IMU/GyrX").is_some());
    // The DataFlash decoder warns that UBX3[0]/hAcc, vAcc and sAcc repeat two time stamps
    // each (records at 74.637 s and 74.657 s); the MCAP decoder keeps the first of each pair.
    assert_eq!(assert_converts(&log, Encoding::Protobuf), 6);
}
