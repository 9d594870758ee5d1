//! Writes small MCAP seeds for the `mcap` fuzz target with `sysid_format_mcap::write_mcap`: one
//! synthetic log in JSON and in protobuf, whole and cut in half (no summary, a chunk cut
//! short). Run from `fuzz/`: `cargo run --example mcap_seeds -- corpus/mcap`.

use std::io::Cursor;
use std::path::PathBuf;

use sysid_core::{Channel, FlightLog};
use sysid_format_mcap::{Encoding, write_mcap};

fn channel(name: &str, unit: Option<&str>, time: &[f64], f: impl Fn(f64) -> f64) -> Channel {
    Channel {
        name: name.to_string(),
        unit: unit.map(String::from),
        time: time.into(),
        values: time.iter().map(|&t| f(t)).collect(),
    }
}

/// Two topics at different rates, a unit, a name with brackets and dots, a name without `/`,
/// and a non-finite value: small, but every writer rule shows up once.
fn log() -> FlightLog {
    let fast: Vec<f64> = (0..24).map(|k| 1.5 + k as f64 * 0.004).collect();
    let slow: Vec<f64> = (0..6).map(|k| 1.5 + k as f64 * 0.02).collect();
    let mut odd = channel("rc/ch1", None, &slow, |t| t * 100.0);
    odd.values[2] = f64::NAN;
    FlightLog {
        format: "seed".to_string(),
        channels: vec![
            channel("IMU[0]/GyrX", Some("rad/s"), &fast, |t| (7.0 * t).sin()),
            channel("IMU[0]/acc.z", Some("m/s/s"), &fast, |t| -9.81 + 0.1 * t),
            odd,
            channel("throttle", None, &slow, |t| 0.5 + 0.01 * t),
        ],
        ..FlightLog::default()
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or("usage: mcap_seeds OUT_DIR (e.g. corpus/mcap)")?,
    );
    std::fs::create_dir_all(&out)?;
    let log = log();
    for (encoding, name) in [(Encoding::Json, "json"), (Encoding::Protobuf, "protobuf")] {
        let mut file = Cursor::new(Vec::new());
        write_mcap(&log, &mut file, encoding)?;
        let bytes = file.into_inner();
        std::fs::write(out.join(format!("sysid_{name}.mcap")), &bytes)?;
        std::fs::write(
            out.join(format!("sysid_{name}_half.mcap")),
            &bytes[..bytes.len() / 2],
        )?;
        println!("sysid_{name}.mcap: {} bytes", bytes.len());
    }
    Ok(())
}
