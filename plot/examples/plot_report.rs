//! Draws a plot of a report written by `sysid fit --json`:
//! `cargo run -p sysid-plot --example plot_report -- REPORT.json KIND OUT.svg`
//! (`KIND` one of fit, bode, trajectories, residuals; `all` writes `OUT-<kind>.svg` for each
//! kind the report has).

use std::process::ExitCode;

use sysid_core::FitReport;
use sysid_plot::{PlotKind, plot};

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(path), Some(kind), Some(out)) = (args.first(), args.get(1), args.get(2)) else {
        return Err("usage: plot_report REPORT.json KIND OUT.svg".into());
    };
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    let report: FitReport =
        serde_json::from_str(&text).map_err(|e| format!("{path} is not a report: {e}"))?;
    let jobs: Vec<(PlotKind, String)> = if kind == "all" {
        let stem = out.trim_end_matches(".svg");
        PlotKind::available(&report)
            .into_iter()
            .map(|k| (k, format!("{stem}-{k}.svg")))
            .collect()
    } else {
        vec![(
            PlotKind::parse(kind).map_err(|e| e.to_string())?,
            out.clone(),
        )]
    };
    for (k, file) in jobs {
        let svg = plot(&report, k).map_err(|e| e.to_string())?;
        std::fs::write(&file, svg).map_err(|e| format!("cannot write {file}: {e}"))?;
        eprintln!("wrote {file}");
    }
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
