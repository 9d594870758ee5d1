//! `sysid`: identify drone dynamics from flight logs.
//!
//! Local commands (`channels`, `fit`, `convert`, `estimators`) need no server. The remote
//! commands (`login`, `upload`, `identify`, `jobs`, `models`, `vehicles`, `fleet`) live in
//! [`sysid_client::cmd_remote`].

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, CommandFactory, Parser, Subcommand, ValueEnum};
use sysid_core::{DecodeOptions, FitContext};

// mimalloc (`no_thp`, see Cargo.toml) instead of glibc's malloc: the PX4 logs decode 1.2-1.5x
// faster (bench/ulog_vs_pyulog.sh), mostly because freed memory is reused, not faulted in anew.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "sysid",
    version,
    about = "System identification for drone fleets: flight logs in, dynamic models out"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List a log's channels with counts, rates, units and the log's metadata.
    Channels(ChannelsArgs),
    /// Fit a model to a log locally (no server).
    Fit(Box<FitArgs>),
    /// Write any supported log as MCAP (one channel per topic, JSON or protobuf with schemas).
    Convert(ConvertArgs),
    /// List the estimators and their parameters.
    Estimators {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    #[command(flatten)]
    Remote(sysid_client::cmd_remote::RemoteCommand),
    /// Print a shell completion script (e.g. `sysid completions bash > /etc/bash_completion.d/sysid`).
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
}

#[derive(Args)]
struct FileArgs {
    /// The log file (format detected from its content).
    file: PathBuf,
    /// Decoder to use instead of detection (csv, ...).
    #[arg(long)]
    format: Option<String>,
    /// CSV: the column holding time in seconds (default t, time or timestamp).
    #[arg(long)]
    time_column: Option<String>,
    /// CSV without a header: column names, comma separated (e.g. u,y).
    #[arg(long, value_delimiter = ',')]
    columns: Option<Vec<String>>,
    /// MCAP: time ROS messages by their `header.stamp` instead of the record's log time.
    #[arg(long)]
    header_stamp: bool,
}

#[derive(Args)]
struct ChannelsArgs {
    #[command(flatten)]
    file: FileArgs,
    /// Sample time (s) of a file without a time column.
    #[arg(long, allow_negative_numbers = true)]
    ts: Option<f64>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum EncodingArg {
    Protobuf,
    Json,
}

#[derive(Args)]
struct ConvertArgs {
    #[command(flatten)]
    file: FileArgs,
    /// The MCAP file to write.
    out: PathBuf,
    /// Message encoding of the MCAP file.
    #[arg(long, value_enum, default_value = "protobuf")]
    encoding: EncodingArg,
    /// Sample time (s) of a file without a time column.
    #[arg(long, allow_negative_numbers = true)]
    ts: Option<f64>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct FitArgs {
    #[command(flatten)]
    file: FileArgs,
    #[command(flatten)]
    spec: sysid_client::dataset_args::FitSpecArgs,
    #[command(flatten)]
    plot: sysid_client::cmd_remote::PlotArgs,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

fn decode_options(f: &FileArgs, ts: Option<f64>) -> DecodeOptions {
    DecodeOptions {
        time_column: f.time_column.clone(),
        columns: f.columns.clone(),
        sample_time: ts,
        header_stamp: f.header_stamp,
    }
}

fn load(f: &FileArgs, ts: Option<f64>) -> Result<sysid_core::FlightLog> {
    if let Some(ts) = ts
        && !(ts.is_finite() && ts > 0.0)
    {
        anyhow::bail!("--ts: sample time must be a positive number of seconds, got {ts}");
    }
    Ok(sysid_plugins::decode_file(
        &f.file,
        f.format.as_deref(),
        &decode_options(f, ts),
    )?)
}

fn print_json(v: &impl serde::Serialize) -> Result<()> {
    println!(
        "{}",
        serde_json::to_string_pretty(v).context("serialising output")?
    );
    Ok(())
}

fn channels(args: &ChannelsArgs) -> Result<()> {
    let log = load(&args.file, args.ts)?;
    if args.json {
        print_json(&sysid_client::render::channels_json(&log))
    } else {
        print!("{}", sysid_client::render::channels_table(&log));
        Ok(())
    }
}

fn fit(args: &FitArgs) -> Result<()> {
    let log = load(&args.file, args.spec.sample_time())?;
    let req = args.spec.fit_request()?;
    let ctx = FitContext::with_seed(args.spec.seed());
    let report = sysid_plugins::fit(&log, &req, &ctx)?;
    // The plot first: a report without the series asked for fails before anything is printed.
    sysid_client::cmd_remote::write_plot(&report, &args.plot)?;
    if args.json {
        print_json(&report)
    } else {
        print!("{}", sysid_client::render::fit_table(&report));
        Ok(())
    }
}

fn convert(args: &ConvertArgs) -> Result<()> {
    let log = load(&args.file, args.ts)?;
    let encoding = match args.encoding {
        EncodingArg::Protobuf => sysid_plugins::McapEncoding::Protobuf,
        EncodingArg::Json => sysid_plugins::McapEncoding::Json,
    };
    let summary = sysid_plugins::convert_to_mcap(&log, &args.out, encoding)?;
    if args.json {
        return print_json(&serde_json::json!({
            "out": args.out.display().to_string(),
            "format": log.format,
            "channels": log.channels.len(),
            "topics": summary.topics,
            "messages": summary.messages,
            "warnings": summary.warnings,
        }));
    }
    println!(
        "wrote {}: {} topics, {} messages from {} channels of a {} log",
        args.out.display(),
        summary.topics,
        summary.messages,
        log.channels.len(),
        log.format
    );
    for w in &summary.warnings {
        println!("warning: {w}");
    }
    Ok(())
}

fn estimators(json: bool) -> Result<()> {
    let infos: Vec<_> = sysid_plugins::estimators()
        .iter()
        .map(|e| e.info())
        .collect();
    if json {
        return print_json(&infos);
    }
    for info in infos {
        println!("{} (version {}): {}", info.id, info.version, info.summary);
        for p in info.params {
            println!(
                "  {:<14} default {:<10} {}",
                p.name,
                p.default.as_deref().unwrap_or("-"),
                p.doc
            );
        }
    }
    Ok(())
}

fn completions(shell: clap_complete::Shell) -> Result<()> {
    let mut out = Vec::new();
    clap_complete::generate(shell, &mut Cli::command(), "sysid", &mut out);
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    match stdout.write_all(&out).and_then(|()| stdout.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(anyhow::anyhow!("cannot write to stdout: {e}"))
        }
        _ => Ok(()),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Channels(a) => channels(&a),
        Command::Fit(a) => fit(&a),
        Command::Convert(a) => convert(&a),
        Command::Estimators { json } => estimators(json),
        Command::Remote(cmd) => sysid_client::cmd_remote::run(cmd),
        Command::Completions { shell } => completions(shell),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
