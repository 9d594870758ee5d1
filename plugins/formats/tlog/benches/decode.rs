//! tlog decoding throughput on a generated ~100 MB log, from memory.
//!
//! `cargo bench -p sysid-format-tlog --bench decode`
//!
//! The log is 4 hours of an ArduCopter stream as a ground station records it (MAVLink 2):
//! ATTITUDE, RAW_IMU and SERVO_OUTPUT_RAW at 50 Hz, VFR_HUD and GLOBAL_POSITION_INT at 10 Hz,
//! GPS_RAW_INT at 5 Hz, SYS_STATUS at 2 Hz, vehicle and ground-station HEARTBEAT at 1 Hz, built
//! with the `mavlink` crate's serializer. Criterion reports MB/s from the byte throughput.
//!
//! For the pymavlink ratio, write the same file with `TLOG_BENCH_FILE=/tmp/bench.tlog` and time
//! `/root/.cache/sysid-oracles/bin/python -c "import time; from pymavlink import mavutil; \
//!  t=time.time(); m=mavutil.mavlink_connection('/tmp/bench.tlog'); n=0
//!  while m.recv_msg() is not None: n+=1
//!  print(n, time.time()-t)"` (with `MAVLINK20=1` in the environment).
//!
//! Measured 2026-12-13 on the shared 2-core machine: 119.5 MB in 626 ms (182 MiB/s, all 96
//! channels built); pymavlink 2.4.50 reads the same 2 577 600 messages in 69.1 s (1.7 MB/s),
//! about 110 times slower and without building channels.

#![allow(clippy::unwrap_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use mavlink::dialects::ardupilotmega::{
    GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, GpsFixType, MavMessage, MavSysStatusSensor,
    MavSysStatusSensorExtended, SYS_STATUS_DATA, VFR_HUD_DATA,
};
use sysid_format_tlog::TlogDecoder;

/// Records of `seconds` of flight; ~25 kB per second.
fn generate(seconds: u64) -> Vec<u8> {
    let mut out = Vec::with_capacity(seconds as usize * 26_000);
    let mut seq = 0u8;
    let mut rng = sysid_core::signal::Rng::new(7);
    let mut push = |out: &mut Vec<u8>, ts: u64, sysid: u8, compid: u8, m: &MavMessage| {
        out.extend(common::record(ts, true, sysid, compid, seq, m));
        seq = seq.wrapping_add(1);
    };
    for tick in 0..seconds * 50 {
        let ts = common::T0 + tick * 20_000 + (tick * 7919 % 300);
        let boot_ms = (tick * 20) as u32;
        let u = rng.uniform() as f32;
        push(
            &mut out,
            ts,
            1,
            1,
            &common::attitude(boot_ms, u - 0.5, 0.1 * u, 3.0 * u),
        );
        push(
            &mut out,
            ts + 150,
            1,
            1,
            &common::raw_imu(tick * 20_000, (u * 1000.0) as i16),
        );
        push(
            &mut out,
            ts + 300,
            1,
            1,
            &common::servo_output(boot_ms.wrapping_mul(1000), 1100 + (u * 800.0) as u16),
        );
        if tick % 5 == 0 {
            push(
                &mut out,
                ts + 450,
                1,
                1,
                &MavMessage::VFR_HUD(VFR_HUD_DATA {
                    airspeed: 3.0 * u,
                    groundspeed: 2.9 * u,
                    alt: 50.0 + u,
                    climb: u - 0.5,
                    heading: (u * 360.0) as i16,
                    throttle: 45,
                }),
            );
            push(
                &mut out,
                ts + 600,
                1,
                1,
                &MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: boot_ms,
                    lat: -353_632_621 + (u * 100.0) as i32,
                    lon: 1_491_652_374,
                    alt: 584_000,
                    relative_alt: 50_000,
                    vx: 10,
                    vy: -10,
                    vz: 0,
                    hdg: 9000,
                }),
            );
        }
        if tick % 10 == 0 {
            let gps = GPS_RAW_INT_DATA {
                time_usec: tick * 20_000,
                fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                lat: -353_632_621,
                lon: 1_491_652_374,
                satellites_visible: 14,
                ..GPS_RAW_INT_DATA::default()
            };
            push(&mut out, ts + 750, 1, 1, &MavMessage::GPS_RAW_INT(gps));
        }
        if tick % 25 == 0 {
            let s = SYS_STATUS_DATA {
                onboard_control_sensors_present: MavSysStatusSensor::all(),
                onboard_control_sensors_present_extended: MavSysStatusSensorExtended::all(),
                voltage_battery: 16_000,
                load: 300,
                ..SYS_STATUS_DATA::default()
            };
            push(&mut out, ts + 900, 1, 1, &MavMessage::SYS_STATUS(s));
        }
        if tick % 50 == 0 {
            let mode = if (tick / 50) % 120 < 60 { 0 } else { 5 };
            push(&mut out, ts + 1000, 1, 1, &common::copter_heartbeat(mode));
            push(&mut out, ts + 1100, 255, 190, &common::gcs_heartbeat());
        }
    }
    out
}

fn decode(c: &mut Criterion) {
    let log = generate(4 * 3600);
    if let Ok(path) = std::env::var("TLOG_BENCH_FILE") {
        std::fs::write(&path, &log).unwrap();
        eprintln!("wrote {} bytes to {path}", log.len());
    }
    let decoder = TlogDecoder;
    let mut g = c.benchmark_group("tlog_decode");
    g.throughput(Throughput::Bytes(log.len() as u64));
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    g.bench_function("generated_4h", |b| {
        b.iter(|| {
            let d = decoder.decode_log(&mut black_box(log.as_slice()));
            black_box(d.map(|d| d.log.channels.len()).unwrap_or(0))
        })
    });
    g.finish();
}

criterion_group!(benches, decode);
criterion_main!(benches);
