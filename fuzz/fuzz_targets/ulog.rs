//! ULog decoder on arbitrary bytes: it must return (a log or an error), never panic, and
//! never allocate far beyond the input size (run with `-malloc_limit_mb`). Both inputs of the
//! parser are driven, a reader (`decode`, through the read window) and bytes in memory
//! (`decode_bytes`, read in place), and must give the same log or the same error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sysid_core::{DecodeOptions, Decoder, FlightLog, Result};
use sysid_format_ulog::UlogDecoder;

/// A valid ULog header, so half the runs start past the magic check.
const HEADER: [u8; 16] = [
    0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35, 0x01, 0, 0, 0, 0, 0, 0, 0, 0,
];

/// Everything decoded, values and times as bits (NaN included), metadata as text.
fn fingerprint(r: &Result<FlightLog>) -> String {
    match r {
        Err(e) => format!("error: {e}"),
        Ok(log) => {
            let mut s = format!("{} {:?} {:?}\n", log.format, log.metadata, log.warnings);
            for c in &log.channels {
                s.push_str(&c.name);
                for v in c.time.iter().chain(&c.values) {
                    s.push_str(&format!(" {:x}", v.to_bits()));
                }
                s.push('\n');
            }
            s
        }
    }
}

fn check(bytes: &[u8]) {
    let options = DecodeOptions::default();
    let mut reader = bytes;
    let streamed = UlogDecoder.decode(&mut reader, &options);
    let in_place = UlogDecoder.decode_bytes(bytes, &options);
    assert_eq!(fingerprint(&streamed), fingerprint(&in_place));
}

fuzz_target!(|data: &[u8]| {
    check(data);
    check(&[&HEADER[..], data].concat());
});
