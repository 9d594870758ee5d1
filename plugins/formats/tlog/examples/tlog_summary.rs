//! Decodes a tlog and prints what the decoder saw: message counts, sources, channels, metadata
//! and warnings, with the decode time.
//!
//! `cargo run --release -p sysid-format-tlog --example tlog_summary -- FILE.tlog`

use std::time::Instant;

use sysid_format_tlog::TlogDecoder;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let Some(path) = std::env::args().nth(1) else {
        return Err("usage: tlog_summary FILE.tlog".into());
    };
    let bytes = std::fs::read(&path)?;
    let start = Instant::now();
    let d = TlogDecoder.decode_log(&mut bytes.as_slice())?;
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{path}: {} bytes in {secs:.3} s ({:.1} MB/s)",
        bytes.len(),
        bytes.len() as f64 / secs / 1e6
    );
    for (name, n) in &d.message_counts {
        println!("  {name:<32} {n}");
    }
    println!("sources: {:?}, vehicle {:?}", d.sources, d.vehicle);
    println!("{} channels", d.log.channels.len());
    println!("metadata: {:?}", d.log.metadata.info);
    for w in &d.log.warnings {
        println!("warning: {w}");
    }
    Ok(())
}
