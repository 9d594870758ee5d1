//! ULog decoder on arbitrary bytes: it must return (a log or an error), never panic, and
//! never allocate far beyond the input size (run with `-malloc_limit_mb`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use sysid_core::{DecodeOptions, Decoder};
use sysid_format_ulog::UlogDecoder;

/// A valid ULog header, so half the runs start past the magic check.
const HEADER: [u8; 16] = [
    0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35, 0x01, 0, 0, 0, 0, 0, 0, 0, 0,
];

fuzz_target!(|data: &[u8]| {
    let options = DecodeOptions::default();
    let mut raw = data;
    let _ = UlogDecoder.decode(&mut raw, &options);
    let with_header = [&HEADER[..], data].concat();
    let _ = UlogDecoder.decode(&mut with_header.as_slice(), &options);
});
