//! Decoding speed: a ~100 MB protobuf MCAP (zstd chunks) generated in memory with
//! `write_mcap`, decoded from memory.

use std::io::Cursor;
use std::time::Instant;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sysid_core::signal::Rng;
use sysid_core::{Channel, FlightLog};
use sysid_format_mcap::{Encoding, McapDecoder, write_mcap};

/// 6 topics of 8 channels at 250 Hz: sine plus white noise, so mantissas are full and zstd
/// cannot shrink the file much, as with real sensor data.
fn flight(samples_per_topic: usize) -> FlightLog {
    let mut rng = Rng::new(7);
    let mut channels = Vec::new();
    for topic in 0..6 {
        let time: sysid_core::Times = (0..samples_per_topic)
            .map(|k| 1.0 + k as f64 * 0.004 + topic as f64 * 1e-4)
            .collect();
        for field in 0..8 {
            let noise = rng.white(samples_per_topic, 0.05);
            let values = time
                .iter()
                .zip(noise)
                .map(|(t, n)| (t * (field + 1) as f64).sin() + n)
                .collect();
            channels.push(Channel {
                name: format!("topic{topic}[0]/field{field}"),
                unit: None,
                time: time.clone(),
                values,
            });
        }
    }
    FlightLog {
        format: "synthetic".into(),
        channels,
        ..FlightLog::default()
    }
}

fn bench(c: &mut Criterion) {
    let log = flight(180_000);
    let start = Instant::now();
    let mut cur = Cursor::new(Vec::new());
    write_mcap(&log, &mut cur, Encoding::Protobuf).expect("the synthetic log writes");
    let bytes = cur.into_inner();
    let write_s = start.elapsed().as_secs_f64();
    eprintln!(
        "generated {:.1} MB protobuf MCAP ({} messages) in {write_s:.2} s ({:.0} MB/s written)",
        bytes.len() as f64 / 1e6,
        6 * 180_000,
        bytes.len() as f64 / 1e6 / write_s
    );
    drop(log);
    let decoder = McapDecoder::default();
    let mut group = c.benchmark_group("mcap");
    group.sample_size(10);
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.bench_function("decode_protobuf_zstd_from_memory", |b| {
        b.iter(|| {
            let log = decoder
                .decode_bytes(&bytes)
                .expect("the generated file decodes");
            assert_eq!(log.channels.len(), 48);
            log
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
