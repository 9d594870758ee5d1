//! Decodes DataFlash logs and prints a summary: channels, warnings, metadata, time and peak memory.
//!
//! `cargo run --release -p sysid-format-dataflash --example df_summary -- FILE [REPEAT]`
//! With REPEAT > 1 the file is concatenated REPEAT times in memory and decoded as one stream.
//! With LOOPS (third argument) the decode is repeated LOOPS times and the mean time reported.

use std::time::Instant;

use sysid_format_dataflash::DataflashDecoder;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).ok_or("usage: df_summary FILE [REPEAT]")?;
    let repeat: usize = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let one = std::fs::read(path)?;
    let data = one.repeat(repeat);
    let loops: usize = args.get(3).map_or(Ok(1), |s| s.parse())?;
    let t0 = Instant::now();
    let mut decoded = DataflashDecoder::new().decode_log(&mut data.as_slice())?;
    for _ in 1..loops {
        decoded = DataflashDecoder::new().decode_log(&mut data.as_slice())?;
    }
    let dt = t0.elapsed().as_secs_f64() / loops.max(1) as f64;
    let log = &decoded.log;
    let samples: usize = log.channels.iter().map(|c| c.len()).sum();
    println!(
        "{} bytes in {:.4} s = {:.1} MB/s; {} channels, {} samples; span {:?}",
        data.len(),
        dt,
        data.len() as f64 / dt / 1e6,
        log.channels.len(),
        samples,
        log.span()
    );
    if repeat == 1 && loops == 1 {
        for c in log.channels.iter().take(400) {
            println!(
                "  {} [{}] n={}",
                c.name,
                c.unit.as_deref().unwrap_or(""),
                c.len()
            );
        }
        println!("vehicle: {:?}", log.metadata.vehicle);
        println!("start_time: {:?}", log.metadata.start_time);
        println!("info: {:?}", log.metadata.info);
        println!("modes: {:?}", log.metadata.modes);
        println!("params: {}", log.metadata.parameters.len());
    }
    for w in &log.warnings {
        println!("warning: {w}");
    }
    if let Ok(status) = std::fs::read_to_string("/proc/self/status") {
        for line in status.lines().filter(|l| l.starts_with("VmHWM")) {
            println!("peak memory {line}");
        }
    }
    Ok(())
}
