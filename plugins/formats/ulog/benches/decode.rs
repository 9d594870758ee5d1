//! Decoding throughput on the real PX4 logs, from memory, and the cost of the output alone.
//!
//! `cargo bench -p sysid-format-ulog --bench decode` (or `bench/ulog_vs_pyulog.sh`, which runs
//! it next to pyulog). Each measured iteration decodes one file as many times as it takes to
//! reach 100 MB (sample.ulg: 25 x 4.05 MB = 101 MB), dropping each log before the next, as a
//! service decoding upload after upload would; criterion reports bytes of input per second.
//! Concatenating ULog files does not make a valid log, so the bytes are decoded N times; the
//! script also decodes one real 100 MB log built from sample.ulg.
//!
//! `ulog_output_floor` times only what every decoder returning [`sysid_core::Channel`]s must
//! do: allocate and write the same f64 vectors (one time vector per topic instance, shared by
//! its channels, and the values of each channel) as the decoded log has, nothing decoded. It
//! bounds the decode throughput from above on this machine.
//!
//! The bench runs with mimalloc (`no_thp`), the global allocator of the `sysid` and
//! `sysid-server` binaries. With glibc's default malloc most of both was the kernel handing
//! out fresh pages, freed logs going back to the kernel between iterations (7.1 MB of output
//! per sample.ulg); mimalloc reuses them.
#![allow(clippy::unwrap_used, missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use sysid_core::Times;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Bytes decoded per measured iteration.
const TARGET: usize = 100_000_000;

const LOGS: [&str; 5] = [
    "sample.ulg",
    "sample_appended_multiple.ulg",
    "sample_log_small.ulg",
    "sample_logging_tagged_and_default_params.ulg",
    "sample_px4_events.ulg",
];

fn read(name: &str) -> Vec<u8> {
    let path = format!(
        "{}/../../../tests/fixtures/logs/px4/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(path).unwrap()
}

fn decode(c: &mut Criterion) {
    let mut group = c.benchmark_group("ulog_decode");
    group.sample_size(10);
    for name in LOGS {
        let bytes = read(name);
        let repeat = TARGET.div_ceil(bytes.len());
        group.throughput(Throughput::Bytes((bytes.len() * repeat) as u64));
        group.bench_function(format!("{name} x{repeat}"), |b| {
            b.iter(|| {
                for _ in 0..repeat {
                    let log = sysid_format_ulog::decode_bytes(black_box(&bytes)).unwrap();
                    black_box(log.channels.len());
                }
            })
        });
    }
    group.finish();
}

fn output_floor(c: &mut Criterion) {
    let mut group = c.benchmark_group("ulog_output_floor");
    group.sample_size(10);
    let name = "sample.ulg";
    let bytes = read(name);
    let repeat = TARGET.div_ceil(bytes.len());
    // (samples, fields) of each topic instance: its channels share one time vector.
    let log = sysid_format_ulog::decode_bytes(&bytes).unwrap();
    let mut topics: Vec<(usize, usize)> = Vec::new();
    for (i, c) in log.channels.iter().enumerate() {
        match topics.last_mut() {
            Some((_, fields)) if i > 0 && Times::ptr_eq(&log.channels[i - 1].time, &c.time) => {
                *fields += 1
            }
            _ => topics.push((c.len(), 1)),
        }
    }
    group.throughput(Throughput::Bytes((bytes.len() * repeat) as u64));
    group.bench_function(format!("{name} x{repeat}"), |b| {
        b.iter(|| {
            for _ in 0..repeat {
                let out: Vec<(Vec<f64>, Vec<Vec<f64>>)> = topics
                    .iter()
                    .map(|&(n, fields)| (vec![0.5; n], vec![vec![1.5; n]; fields]))
                    .collect();
                black_box(&out);
            }
        })
    });
    group.finish();
}

criterion_group!(benches, decode, output_floor);
criterion_main!(benches);
