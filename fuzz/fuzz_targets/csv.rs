//! CSV / DaISy decoder on arbitrary bytes: it must return (a log or an error), never panic,
//! never allocate far beyond the input size (run with `-malloc_limit_mb`), and a log it returns
//! must keep the promises of the crate documentation (checked in `check`).
//!
//! The first byte chooses the options and is not part of the text; seeds start with an ASCII
//! digit `0`..`3` so they stay readable (`'0' % 4 == 0`):
//!
//! | byte % 4 | options |
//! |---|---|
//! | 0 | default |
//! | 1 | `columns = [u, y]`, `sample_time = 0.1` |
//! | 2 | `time_column = x` |
//! | 3 | `columns = [x, y]`, `time_column = x` (a headerless file with a time column) |
#![no_main]

use std::collections::BTreeSet;

use libfuzzer_sys::fuzz_target;
use sysid_core::{DecodeOptions, FlightLog};

fn options(selector: u8) -> DecodeOptions {
    let names = |a: &str, b: &str| Some(vec![a.to_string(), b.to_string()]);
    match selector % 4 {
        0 => DecodeOptions::default(),
        1 => DecodeOptions {
            columns: names("u", "y"),
            sample_time: Some(0.1),
            ..DecodeOptions::default()
        },
        2 => DecodeOptions {
            time_column: Some("x".to_string()),
            ..DecodeOptions::default()
        },
        _ => DecodeOptions {
            columns: names("x", "y"),
            time_column: Some("x".to_string()),
            ..DecodeOptions::default()
        },
    }
}

/// What the crate documentation promises about a decoded log.
fn check(log: &FlightLog, options: &DecodeOptions, text_len: usize) {
    assert_eq!(log.format, "csv");
    let Some(first) = log.channels.first() else {
        panic!("a decoded CSV log has no channel (a table needs a signal column)");
    };
    let time = &first.time;
    // A data row takes at least two bytes (a digit and a line end, the last line excepted).
    assert!(!time.is_empty(), "a decoded CSV log has no rows");
    assert!(
        time.len() <= text_len / 2 + 1,
        "{} rows from {text_len} bytes",
        time.len()
    );
    let mut names = BTreeSet::new();
    for c in &log.channels {
        assert_eq!(c.time.len(), c.values.len(), "channel `{}`", c.name);
        // "one Channel per column, all sharing the time vector"
        assert!(
            c.time.len() == time.len()
                && c.time
                    .iter()
                    .zip(time)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
            "channel `{}` has another time vector than `{}`",
            c.name,
            first.name
        );
        assert!(
            names.insert(c.name.as_str()),
            "duplicate channel `{}`",
            c.name
        );
        assert!(!c.name.is_empty(), "a channel without a name");
    }
    // "Times must be finite and strictly increase"; without a time column they are k * Ts.
    for (k, w) in time.windows(2).enumerate() {
        assert!(
            w[0].is_finite() && w[1].is_finite() && w[0] < w[1],
            "times {} and {} at rows {k} and {}",
            w[0],
            w[1],
            k + 1
        );
    }
    if let Some(wanted) = &options.time_column {
        // The chosen time column is time, not a signal (an exact match wins, duplicates are
        // refused, so no channel keeps the exact name).
        assert!(
            !log.channels.iter().any(|c| c.name == *wanted),
            "the time column `{wanted}` is also a channel"
        );
    }
    let from_rows = log
        .metadata
        .info
        .get("time")
        .is_some_and(|t| t.starts_with("row index"));
    if from_rows {
        let ts = options.sample_time.unwrap_or(1.0);
        for (k, &t) in time.iter().enumerate() {
            assert_eq!(t.to_bits(), (k as f64 * ts).to_bits(), "time of row {k}");
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&selector, text)) = data.split_first() else {
        return;
    };
    let options = options(selector);
    let decoder = sysid_format_csv::decoder();
    if let Ok(log) = decoder.decode(&mut &text[..], &options) {
        check(&log, &options, text.len());
    }
});
