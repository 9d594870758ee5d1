//! MCAP decoder on arbitrary bytes: it must return (a log or an error), never panic, never
//! allocate far beyond the input size (run with `-malloc_limit_mb`), and a log it returns must
//! keep the promises of the crate documentation (checked in `check`).
//!
//! Inputs are decoded as they are (the seeds are whole MCAP files) and behind the magic and an
//! empty header record, so the fuzzer can build records from scratch without finding the
//! magic first. Inputs that start with the magic are also decoded with times from
//! `header.stamp` and a small sample cap, which the real ROS 2 seeds reach.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sysid_core::{DecodeOptions, FlightLog};
use sysid_format_mcap::{McapOptions, TimeSource};

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Header record: opcode 0x01, u64 body length 8, then empty `profile` and `library` strings
/// (u32 length 0 each).
const HEADER: [u8; 17] = [0x01, 8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];

/// The small cap of the second decoder: real seeds hold more samples, so the stop is reached.
const SMALL_CAP: usize = 200;

/// What the crate documentation promises about a decoded log.
fn check(log: &FlightLog, file_len: usize, max_samples: usize) {
    assert_eq!(log.format, "mcap");
    let mut samples = 0usize;
    for c in &log.channels {
        assert_eq!(c.time.len(), c.values.len(), "channel `{}`", c.name);
        samples += c.values.len();
        // "Samples of a channel are sorted by time ... channels have strictly increasing times"
        for (k, w) in c.time.windows(2).enumerate() {
            assert!(
                w[0] < w[1],
                "channel `{}`: time {} at sample {k} then {}",
                c.name,
                w[0],
                w[1]
            );
        }
        assert!(
            c.time.iter().all(|t| t.is_finite()),
            "channel `{}` has a non-finite time",
            c.name
        );
    }
    assert!(
        samples <= max_samples,
        "{samples} samples kept from a {file_len}-byte file, cap {max_samples}"
    );
}

/// The documented default cap: 16 samples per byte of file plus 4 Mi.
fn default_cap(file_len: usize) -> usize {
    file_len.saturating_mul(16).saturating_add(4 << 20)
}

fuzz_target!(|data: &[u8]| {
    let options = DecodeOptions::default();
    let decoder = sysid_format_mcap::decoder();
    if let Ok(log) = decoder.decode(&mut &data[..], &options) {
        check(&log, data.len(), default_cap(data.len()));
    }
    if data.starts_with(MAGIC) {
        let stamped = sysid_format_mcap::decoder_with(McapOptions {
            time_source: TimeSource::HeaderStamp,
            max_samples: Some(SMALL_CAP),
        });
        if let Ok(log) = stamped.decode(&mut &data[..], &options) {
            check(&log, data.len(), SMALL_CAP);
        }
    }
    let framed = [&MAGIC[..], &HEADER[..], data].concat();
    if let Ok(log) = decoder.decode(&mut framed.as_slice(), &options) {
        check(&log, framed.len(), default_cap(framed.len()));
    }
});
