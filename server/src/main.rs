//! `sysid-server`: the command line of the server. Everything it does is in the library; this
//! file parses flags, sets up logging and wires the shutdown signal.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use sysid_server::auth::Role;
use sysid_server::{App, Config};

// mimalloc (`no_thp`, see Cargo.toml) instead of glibc's malloc: the PX4 logs decode 1.2-1.5x
// faster (bench/ulog_vs_pyulog.sh), mostly because freed memory is reused, not faulted in anew.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// sysid server: flight-log storage, identification jobs and versioned models over gRPC and
/// HTTP on one address.
#[derive(Parser)]
#[command(name = "sysid-server", version)]
struct Cli {
    /// TOML configuration file (keys as in the docs of `sysid_server::config`).
    #[arg(long, global = true, env = "SYSID_CONFIG")]
    config: Option<PathBuf>,
    /// Data directory (SQLite database and blobs); default `./sysid-data`.
    #[arg(long, global = true)]
    data_dir: Option<PathBuf>,
    /// Address for gRPC and HTTP; default 127.0.0.1:7070.
    #[arg(long, global = true)]
    listen: Option<SocketAddr>,
    /// Fits running at once; default the number of cores.
    #[arg(long, global = true)]
    workers: Option<usize>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Serve (the default when no command is given).
    Serve,
    /// Manage API tokens directly in the data directory.
    Token {
        #[command(subcommand)]
        command: TokenCommand,
    },
    /// Serve with a demo fleet: the bundled real logs uploaded and identified.
    Demo,
}

#[derive(Subcommand)]
enum TokenCommand {
    /// Create a token (and its fleet if needed); prints only the token on stdout.
    Create {
        /// Fleet name.
        #[arg(long)]
        fleet: String,
        /// read, write or admin.
        #[arg(long)]
        role: String,
        /// A label to recognise the token by in listings.
        #[arg(long, default_value = "")]
        label: String,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run(cli)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn config(cli: &Cli) -> Result<Config> {
    let mut config = Config::load(cli.config.as_deref())?;
    if let Some(dir) = &cli.data_dir {
        config.data_dir = dir.clone();
    }
    if let Some(listen) = cli.listen {
        config.listen = listen;
    }
    if let Some(workers) = cli.workers {
        config.workers = workers;
    }
    config.validate()?;
    Ok(config)
}

fn init_logging(config: &Config) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    // A second initialisation (never in this binary) would only be refused, not fatal.
    let _ = if config.log_format == "json" {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}

async fn run(cli: Cli) -> Result<()> {
    let config = config(&cli)?;
    match &cli.command {
        Some(Command::Token {
            command: TokenCommand::Create { fleet, role, label },
        }) => {
            let role = Role::parse(role)?;
            let app = App::open(config).await?;
            let created = app.bootstrap_token(fleet, role, label).await?;
            println!("{}", created.token);
            Ok(())
        }
        Some(Command::Demo) => {
            init_logging(&config);
            serve(config, true).await
        }
        Some(Command::Serve) | None => {
            init_logging(&config);
            serve(config, false).await
        }
    }
}

async fn serve(config: Config, demo: bool) -> Result<()> {
    let listen = config.listen;
    let data_dir = config.data_dir.clone();
    let listener = tokio::net::TcpListener::bind(listen)
        .await
        .with_context(|| format!("cannot listen on {listen}; is another server running there? choose another address with --listen"))?;
    let addr = listener.local_addr()?;
    let app = App::open(config).await?;
    let server = tokio::spawn(sysid_server::serve::serve(
        app.clone(),
        listener,
        shutdown_signal(),
    ));
    tracing::info!(%addr, data_dir = %data_dir.display(), "sysid-server listening (gRPC and HTTP)");
    if demo {
        eprintln!("loading the demo fleet (uploading and identifying the bundled logs)...");
        let (token, rows) = sysid_server::demo::load(&app).await?;
        println!("{}", sysid_server::demo::table(&rows));
        println!("server:  http://{addr}  (gRPC and HTTP; web page at http://{addr}/)");
        println!("fleet:   demo");
        println!("token:   {token}");
        println!();
        println!("try:     export SYSID_SERVER=http://{addr} SYSID_TOKEN={token}");
        println!("         cargo run --release -p sysid-client --bin sysid -- models list");
        println!("stop with Ctrl-C");
    }
    server.await.context("the server task failed")??;
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = terminate => {},
    }
    tracing::info!("shutting down: finishing or releasing running jobs");
}
