//! Exports a report written by `sysid fit --json`:
//! `cargo run -p sysid-export --example export_report -- REPORT.json FORMAT [continuous|discrete [TS]]`
//! prints the file to stdout.

use std::process::ExitCode;

use sysid_export::{Domain, Format, export};

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(path), Some(format)) = (args.first(), args.get(1)) else {
        return Err("usage: export_report REPORT.json FORMAT [continuous|discrete [TS]]".into());
    };
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    let report = serde_json::from_str(&text).map_err(|e| format!("{path} is not a report: {e}"))?;
    let format = Format::parse(format).map_err(|e| e.to_string())?;
    let to = match args.get(2) {
        None => None,
        Some(d) => {
            let d = Domain::parse(d).map_err(|e| e.to_string())?;
            let ts = match args.get(3) {
                Some(t) => Some(t.parse::<f64>().map_err(|e| format!("TS {t}: {e}"))?),
                None => None,
            };
            Some((d, ts))
        }
    };
    let e = export(&report, format, to).map_err(|e| e.to_string())?;
    print!("{}", String::from_utf8_lossy(&e.content));
    eprintln!("{} ({})", e.file_name, e.content_type);
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
