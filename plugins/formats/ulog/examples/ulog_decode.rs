//! Decodes one ULog file and prints what came out and how long decoding took: the tiny binary
//! behind the peak-memory figures in `bench/ulog_vs_pyulog.sh` (`/usr/bin/time -v` reads its
//! max RSS), also handy for profilers.
//!
//! `cargo run --release -p sysid-format-ulog --example ulog_decode -- FILE [OPTIONS]`
//!
//! | Option | Effect |
//! |---|---|
//! | `--repeat N` | decode N times (each log dropped before the next); the time printed is the median |
//! | `--mem` | read the file into memory once and decode from there (default: stream it from disk through a 64 KiB `BufReader`, as `sysid` does) |
//! | `--digest` | also print an FNV-1a digest of everything decoded, to check that two builds agree bit for bit |
//! | `--floor BYTES [VECTORS]` | read and decode nothing (FILE is ignored): allocate and write BYTES of f64 in VECTORS vectors (default 286, as many as the channels and time vectors of the 100 MB log), and print the time: what returning the channels alone costs in a fresh process |
//!
//! Besides the wall-clock time (median per decode) it prints the CPU time per decode (the
//! mean, from `/proc/self/schedstat` before and after all of them: the kernel updates it
//! every few milliseconds), which stays meaningful on a shared machine where the process
//! waits for a core.

use std::process::ExitCode;
use std::time::Instant;

use sysid_core::{DecodeOptions, Decoder, FlightLog, Result, Times};

// The global allocator of the `sysid` and `sysid-server` binaries (mimalloc, `no_thp`), so the
// figures are what users get.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first().filter(|a| !a.starts_with("--")) else {
        eprintln!(
            "usage: ulog_decode FILE [--repeat N] [--mem] [--digest] [--floor BYTES [VECTORS]]"
        );
        return ExitCode::from(2);
    };
    if let Some(i) = args.iter().position(|a| a == "--floor") {
        return match args.get(i + 1).and_then(|n| n.parse::<usize>().ok()) {
            Some(bytes) => floor(bytes, args.get(i + 2).and_then(|n| n.parse().ok())),
            None => {
                eprintln!("--floor needs a byte count");
                ExitCode::from(2)
            }
        };
    }
    let repeat: usize = args
        .iter()
        .position(|a| a == "--repeat")
        .and_then(|i| args.get(i + 1))
        .and_then(|n| n.parse().ok())
        .unwrap_or(1)
        .max(1);
    let in_memory = args.iter().any(|a| a == "--mem");
    let want_digest = args.iter().any(|a| a == "--digest");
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
    let mut seconds = Vec::with_capacity(repeat);
    let cpu_start = cpu_ns();
    let mut last = None;
    for _ in 0..repeat {
        // Free the previous log first, as a caller that decodes one log after another.
        drop(last.take());
        let start = Instant::now();
        let log = if in_memory {
            sysid_format_ulog::decode_bytes(&bytes)
        } else {
            decode_file(path)
        };
        let log = match log {
            Ok(log) => log,
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::from(1);
            }
        };
        seconds.push(start.elapsed().as_secs_f64());
        last = Some(log);
    }
    let Some(log) = last else {
        return ExitCode::from(1);
    };
    // Taken before the last log is dropped, like the wall-clock times.
    let cpu = cpu_start
        .zip(cpu_ns())
        .map(|(a, b)| b.saturating_sub(a) as f64 / 1e9 / repeat as f64);
    seconds.sort_by(f64::total_cmp);
    let samples: usize = log.channels.iter().map(|c| c.len()).sum();
    print!(
        "channels={} samples={} output_bytes={} warnings={} decode_seconds_median={:.6}",
        log.channels.len(),
        samples,
        output_bytes(&log),
        log.warnings.len(),
        seconds[seconds.len() / 2]
    );
    if let Some(c) = cpu {
        print!(" cpu_seconds_mean={c:.6}");
    }
    if want_digest {
        print!(" digest={:016x}", digest(&log));
    }
    println!();
    ExitCode::SUCCESS
}

/// Bytes of f64 vectors the log holds: every value, and each shared time vector once (the
/// channels of one topic instance share theirs and come one after another).
fn output_bytes(log: &FlightLog) -> usize {
    let values: usize = log.channels.iter().map(|c| c.values.len()).sum();
    let times: usize = log
        .channels
        .iter()
        .enumerate()
        .filter(|(i, c)| *i == 0 || !Times::ptr_eq(&log.channels[i - 1].time, &c.time))
        .map(|(_, c)| c.time.len())
        .sum();
    8 * (values + times)
}

/// Allocates and writes `bytes` of f64 in `vectors` vectors (default 286: the channels and
/// time vectors of `sample.ulg`'s data repeated into 100 MB), each at its final length as the
/// decoder allocates its columns, and prints the time: the cost of the output alone in a
/// process whose memory is fresh from the kernel.
fn floor(bytes: usize, vectors: Option<usize>) -> ExitCode {
    let vectors = vectors.unwrap_or(286).max(1);
    let len = bytes / 8 / vectors;
    let cpu_start = cpu_ns();
    let start = Instant::now();
    let out: Vec<Vec<f64>> = (0..vectors)
        .map(|k| (0..len).map(|i| (i + k) as f64).collect())
        .collect();
    let seconds = start.elapsed().as_secs_f64();
    let cpu = cpu_start
        .zip(cpu_ns())
        .map(|(a, b)| b.saturating_sub(a) as f64 / 1e9);
    let written: usize = out.iter().map(|v| 8 * v.len()).sum();
    print!("floor_bytes={written} vectors={vectors} decode_seconds_median={seconds:.6}");
    if let Some(c) = cpu {
        print!(" cpu_seconds_mean={c:.6}");
    }
    println!();
    std::hint::black_box(&out);
    ExitCode::SUCCESS
}

/// Nanoseconds this thread has run on a CPU, if the kernel reports it.
fn cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

fn decode_file(path: &str) -> Result<FlightLog> {
    let file = std::fs::File::open(path)?;
    let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
    sysid_format_ulog::UlogDecoder.decode(&mut reader, &DecodeOptions::default())
}

/// FNV-1a over everything decoded (names, time and value bits, metadata, warnings).
fn digest(log: &FlightLog) -> u64 {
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
