//! tlog decoder on arbitrary bytes: it must return (a log or an error), never panic, never
//! allocate far beyond the input size (run with `-malloc_limit_mb`), and every channel it
//! returns must have as many times as values. `sniff` must not panic either.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sysid_core::{DecodeOptions, Decoder, FlightLog};
use sysid_format_tlog::{TlogDecoder, sniff};

/// The first record of `plugins/formats/tlog/tests/fixtures/reference.tlog` (a ground-station
/// HEARTBEAT, MAVLink 1, good CRC), so half the runs start past the first-record check.
const FIRST_RECORD: [u8; 25] = [
    0x00, 0x06, 0x17, 0x63, 0x39, 0xd9, 0x30, 0x05, 0xfe, 0x09, 0x00, 0xff, 0xbe, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x06, 0x08, 0x00, 0x00, 0x03, 0x28, 0x42,
];

fn check(log: &FlightLog, input_len: usize) {
    for c in &log.channels {
        assert_eq!(c.time.len(), c.values.len(), "{}", c.name);
    }
    // A record takes at least 16 bytes and gives at most a few hundred values (a cut MAVLink 2
    // payload reads as zeros): the bound is loose. Warnings are one per kind of damage.
    let samples: usize = log.channels.iter().map(|c| c.len()).sum();
    assert!(
        samples <= 32 * input_len,
        "{samples} samples from {input_len} bytes"
    );
    assert!(log.warnings.len() < 16, "{} warnings", log.warnings.len());
}

fuzz_target!(|data: &[u8]| {
    let options = DecodeOptions::default();
    let _ = sniff(&data[..data.len().min(4096)]);
    if let Ok(log) = TlogDecoder.decode(&mut &data[..], &options) {
        check(&log, data.len());
    }
    let with_first = [&FIRST_RECORD[..], data].concat();
    if let Ok(log) = TlogDecoder.decode(&mut with_first.as_slice(), &options) {
        check(&log, with_first.len());
    }
});
