//! DataFlash decoder on arbitrary bytes: it must return (a log or an error), never panic, never
//! allocate far beyond the input size (run with `-malloc_limit_mb`), and every channel it returns
//! must have as many times as values.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sysid_core::{DecodeOptions, Decoder, FlightLog};
use sysid_format_dataflash::DataflashDecoder;

/// The FMT record of FMT itself, as every ArduPilot log starts, so most runs get past the
/// magic check and the fuzzer spends its time on the records.
fn fmt_of_fmt() -> Vec<u8> {
    let mut r = vec![0xA3, 0x95, 0x80, 0x80, 89];
    r.extend(*b"FMT\0");
    let mut f = b"BBnNZ".to_vec();
    f.resize(16, 0);
    r.extend(f);
    let mut c = b"Type,Length,Name,Format,Columns".to_vec();
    c.resize(64, 0);
    r.extend(c);
    r
}

fn check(log: &FlightLog, input_len: usize) {
    for c in &log.channels {
        assert_eq!(c.time.len(), c.values.len(), "{}", c.name);
    }
    // A sample takes at least one input byte (the bound is loose); warnings are capped.
    let samples: usize = log.channels.iter().map(|c| c.len()).sum();
    assert!(
        samples <= 32 * input_len,
        "{samples} samples from {input_len} bytes"
    );
    assert!(
        log.warnings.len() < 2_000,
        "{} warnings",
        log.warnings.len()
    );
}

fuzz_target!(|data: &[u8]| {
    let decoder = DataflashDecoder::new();
    let options = DecodeOptions::default();
    if let Ok(log) = decoder.decode(&mut &data[..], &options) {
        check(&log, data.len());
    }
    let with_header = [fmt_of_fmt().as_slice(), data].concat();
    if let Ok(log) = decoder.decode(&mut with_header.as_slice(), &options) {
        check(&log, with_header.len());
    }
});
