//! Decodes one ULog file streamed from disk and prints what came out: the tiny binary behind
//! the peak-memory figures in `bench/ulog_vs_pyulog.sh` (`/usr/bin/time -v` reads its max RSS).
//!
//! `cargo run --release -p sysid-format-ulog --example ulog_decode -- FILE [REPEAT] [mem]`;
//! with `REPEAT` > 1 the file is decoded that many times (for profilers), each log dropped
//! before the next; with `mem` the file is read into memory once and decoded from there.

use std::process::ExitCode;

use sysid_core::{DecodeOptions, Decoder};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: ulog_decode FILE [REPEAT]");
        return ExitCode::from(2);
    };
    let repeat: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let in_memory = args.get(3).is_some_and(|a| a == "mem");
    let bytes = if in_memory {
        match std::fs::read(path) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("cannot read {path}: {e}");
                return ExitCode::from(1);
            }
        }
    } else {
        Vec::new()
    };
    for i in 0..repeat {
        if in_memory {
            match sysid_format_ulog::decode_bytes(&bytes) {
                Ok(log) => std::hint::black_box(log),
                Err(e) => {
                    eprintln!("{e}");
                    return ExitCode::from(1);
                }
            };
            continue;
        }
        let file = match std::fs::File::open(path) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("cannot open {path}: {e}");
                return ExitCode::from(1);
            }
        };
        let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
        let log =
            match sysid_format_ulog::UlogDecoder.decode(&mut reader, &DecodeOptions::default()) {
                Ok(log) => log,
                Err(e) => {
                    eprintln!("{e}");
                    return ExitCode::from(1);
                }
            };
        if i + 1 == repeat {
            let samples: usize = log.channels.iter().map(|c| c.len()).sum();
            println!(
                "channels={} samples={} output_bytes={} warnings={} digest={:016x}",
                log.channels.len(),
                samples,
                samples * 16,
                log.warnings.len(),
                digest(&log)
            );
        }
    }
    ExitCode::SUCCESS
}

/// FNV-1a over everything decoded (names, time and value bits, metadata, warnings), so two
/// builds can be checked for identical output.
fn digest(log: &sysid_core::FlightLog) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |b: &[u8]| {
        for x in b {
            h = (h ^ u64::from(*x)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for c in &log.channels {
        eat(c.name.as_bytes());
        for v in c.time.iter().chain(&c.values) {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    eat(format!("{:?}", log.metadata).as_bytes());
    for w in &log.warnings {
        eat(w.as_bytes());
    }
    h
}
