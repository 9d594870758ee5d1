//! The remote commands of `sysid`: `login`, `upload`, `identify`, `jobs`, `models`,
//! `vehicles` and `fleet`, talking to a sysid server through [`crate::remote::Client`].
//!
//! Every command takes `--server URL` (or `SYSID_SERVER`) and `--token` (or `SYSID_TOKEN`);
//! either falls back to the file `sysid login` writes ([`crate::config_file`]), and the server
//! to `http://127.0.0.1:7070` (the server's default address). Output is a readable table, or
//! with `--json` the shapes of DESIGN.md ([`crate::tables`]). Every failure is an error whose
//! text says what was wrong and what to do; [`run`] returns it for `main` to print, and the
//! process exits non-zero.
//!
//! What it is not: the local commands (`fit`, `channels`, `convert`) and the clap `Cli` itself,
//! which live in `main.rs`.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand, ValueEnum};
use futures::StreamExt;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;

use crate::config_file::{self, ConfigFile};
use crate::remote::{Client, ClientError, pb};
use crate::tables;

/// The server address used when neither a flag, the environment nor the config file gives
/// one (`sysid-server`'s default listen address).
pub const DEFAULT_SERVER: &str = "http://127.0.0.1:7070";

/// Items asked per page when listing.
const PAGE: u32 = 200;

/// Connection and output flags shared by every remote command.
#[derive(Args, Clone, Debug)]
pub struct Conn {
    /// Server address [default: from `sysid login`, else http://127.0.0.1:7070].
    #[arg(long, env = "SYSID_SERVER", global = true, value_name = "URL")]
    server: Option<String>,
    /// API token [default: from `sysid login`].
    #[arg(
        long,
        env = "SYSID_TOKEN",
        global = true,
        hide_env_values = true,
        value_name = "TOKEN"
    )]
    token: Option<String>,
    /// Print JSON for scripts instead of tables.
    #[arg(long, global = true)]
    json: bool,
}

/// The remote subcommands (flattened into the `sysid` command line).
#[derive(Subcommand, Debug)]
pub enum RemoteCommand {
    /// Save a server address and token for the other remote commands (checked first).
    Login(LoginArgs),
    /// Upload flight logs (a directory uploads every file in it).
    Upload(UploadArgs),
    /// List stored logs, show one (metadata, warnings, mode segments) or its channels.
    Logs(crate::cmd_logs::LogsArgs),
    /// Submit an identification job on a stored log; with --wait, wait and print the model.
    Identify(Box<IdentifyArgs>),
    /// List, show, watch or cancel jobs.
    Jobs(JobsArgs),
    /// List, show, compare and export models, and a parameter's history.
    Models(crate::cmd_models::ModelsArgs),
    /// Create, list and show vehicles.
    Vehicles(crate::cmd_fleet::VehiclesArgs),
    /// Fleet-wide statistics and drift flags.
    Fleet(crate::cmd_fleet::FleetArgs),
}

/// `sysid login`.
#[derive(Args, Debug)]
pub struct LoginArgs {
    #[command(flatten)]
    conn: Conn,
    /// Save without asking the server whether it accepts the token.
    #[arg(long)]
    no_verify: bool,
}

/// `sysid upload`.
#[derive(Args, Debug)]
pub struct UploadArgs {
    #[command(flatten)]
    conn: Conn,
    /// Log files, or directories whose regular files are all uploaded.
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
    /// The vehicle that flew them (created on first upload).
    #[arg(long)]
    vehicle: String,
}

/// `sysid identify`.
#[derive(Args, Debug)]
pub struct IdentifyArgs {
    #[command(flatten)]
    conn: Conn,
    /// The stored log's id (as `sysid upload` printed it).
    log_id: String,
    #[command(flatten)]
    spec: crate::dataset_args::FitSpecArgs,
    /// Model name, e.g. roll (each new model of a vehicle and name gets the next version).
    #[arg(long)]
    name: String,
    /// Vehicle the model belongs to [default: the log's vehicle].
    #[arg(long)]
    vehicle: Option<String>,
    /// Wait for the job, showing its progress, and print the model.
    #[arg(long)]
    wait: bool,
    #[command(flatten)]
    plot: PlotArgs,
}

/// A `--plot` file name: plots are SVG, so any other extension is refused before any work
/// (a `.png` would hold SVG text no viewer opens as PNG).
pub fn svg_path(s: &str) -> std::result::Result<PathBuf, String> {
    let p = PathBuf::from(s);
    match p.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("svg") => Ok(p),
        Some(e) => Err(format!(
            "plots are written as SVG, not .{e}; name the file with .svg (e.g. {}), and \
             convert it if you need another format",
            p.with_extension("svg").display()
        )),
        None => Err(format!(
            "plots are written as SVG; name the file with .svg (e.g. {s}.svg)"
        )),
    }
}

/// `--plot FILE.svg [--plot-kind KIND]` of `fit`, `identify --wait` and `models show`.
#[derive(Args, Debug, Clone)]
pub struct PlotArgs {
    /// Also write an SVG plot of the model to this file.
    #[arg(long, value_name = "FILE.svg", value_parser = svg_path)]
    plot: Option<PathBuf>,
    /// Which plot --plot writes.
    #[arg(
        long,
        requires = "plot",
        default_value = "fit",
        value_parser = ["fit", "bode", "residuals", "trajectories"]
    )]
    plot_kind: String,
}

/// `sysid jobs`.
#[derive(Args, Debug)]
pub struct JobsArgs {
    #[command(flatten)]
    conn: Conn,
    #[command(subcommand)]
    cmd: JobsCmd,
}

/// Job states for `jobs list --state`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum StateArg {
    /// Waiting for a worker.
    Queued,
    /// Being fitted.
    Running,
    /// Done, with a model.
    Succeeded,
    /// Ended with an error.
    Failed,
    /// Cancelled before it ended.
    Cancelled,
}

impl From<StateArg> for pb::JobState {
    fn from(s: StateArg) -> Self {
        match s {
            StateArg::Queued => pb::JobState::Queued,
            StateArg::Running => pb::JobState::Running,
            StateArg::Succeeded => pb::JobState::Succeeded,
            StateArg::Failed => pb::JobState::Failed,
            StateArg::Cancelled => pb::JobState::Cancelled,
        }
    }
}

/// `sysid jobs ...`.
#[derive(Subcommand, Debug)]
pub enum JobsCmd {
    /// List jobs, newest first.
    List {
        /// Only jobs in this state.
        #[arg(long, value_enum)]
        state: Option<StateArg>,
        /// Only jobs of this vehicle.
        #[arg(long)]
        vehicle: Option<String>,
        /// At most this many jobs.
        #[arg(long)]
        limit: Option<usize>,
    },
    /// Show one job.
    Show {
        /// The job's id.
        id: String,
    },
    /// Follow a job's progress until it ends (exit code 0 only if it succeeded).
    Watch {
        /// The job's id.
        id: String,
    },
    /// Cancel a queued or running job.
    Cancel {
        /// The job's id.
        id: String,
    },
}

/// Runs one remote command to completion.
pub fn run(cmd: RemoteCommand) -> Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    rt.block_on(dispatch(cmd))
}

async fn dispatch(cmd: RemoteCommand) -> Result<()> {
    match cmd {
        RemoteCommand::Login(a) => login(a).await,
        RemoteCommand::Upload(a) => upload(a).await,
        RemoteCommand::Identify(a) => identify(*a).await,
        RemoteCommand::Jobs(a) => jobs(a).await,
        RemoteCommand::Models(a) => crate::cmd_models::models(a).await,
        RemoteCommand::Vehicles(a) => crate::cmd_fleet::vehicles(a).await,
        RemoteCommand::Logs(a) => crate::cmd_logs::logs(a).await,
        RemoteCommand::Fleet(a) => crate::cmd_fleet::fleet(a).await,
    }
}

// ---------------------------------------------------------------------------------------------
// Connecting and printing

/// The server address and token to use: flags and environment first, then the config file.
fn resolve(conn: &Conn) -> Result<(String, String)> {
    let mut server = conn.server.clone().filter(|s| !s.trim().is_empty());
    let mut token = conn.token.clone().filter(|t| !t.trim().is_empty());
    if server.is_none() || token.is_none() {
        // Without a home directory there is no config file; the flags decide alone.
        if let Ok(path) = config_file::default_path() {
            let file = ConfigFile::load(&path)?;
            server = server.or(file.server);
            token = token.or(file.token);
        }
    }
    Ok((
        server.unwrap_or_else(|| DEFAULT_SERVER.to_string()),
        token.map(|t| t.trim().to_string()).unwrap_or_default(),
    ))
}

/// Explains a refused empty token: where a token comes from.
fn no_token_hint(e: ClientError, token: &str) -> anyhow::Error {
    if token.is_empty() && matches!(e, ClientError::Unauthenticated { .. }) {
        // One hint: the server's and the refused-token wording would only repeat it.
        anyhow!(
            "no token was given: pass --token, set SYSID_TOKEN or run `sysid login --server URL \
             --token TOKEN` (an admin makes tokens with `sysid-server token create`)"
        )
    } else {
        anyhow::Error::new(e)
    }
}

/// A connected client and the token it sends (for error hints).
pub(crate) struct Session {
    pub(crate) client: Client,
    token: String,
    pub(crate) json: bool,
}

impl Session {
    pub(crate) async fn open(conn: &Conn) -> Result<Session> {
        let (server, token) = resolve(conn)?;
        let client = Client::connect(&server, &token).await?;
        Ok(Session {
            client,
            token,
            json: conn.json,
        })
    }

    /// Turns a failed call into the error to print.
    pub(crate) fn fail(&self, e: ClientError) -> anyhow::Error {
        no_token_hint(e, &self.token)
    }
}

/// Writes to stdout; a closed pipe (`sysid ... | head`) ends the output quietly.
pub(crate) fn out(text: &str) -> Result<()> {
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(anyhow!("cannot write to stdout: {e}"))
        }
        _ => Ok(()),
    }
}

pub(crate) fn out_json(v: &Value) -> Result<()> {
    let mut text = serde_json::to_string_pretty(v).context("serialising output")?;
    text.push('\n');
    out(&text)
}

fn show_progress(json: bool) -> bool {
    !json && std::io::stdout().is_terminal() && std::io::stderr().is_terminal()
}

fn bar(len: u64, template: &str, prefix: String, visible: bool) -> ProgressBar {
    if !visible {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len).with_prefix(prefix);
    if let Ok(style) = ProgressStyle::with_template(template) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.enable_steady_tick(Duration::from_millis(200));
    pb
}

pub(crate) fn page(cursor: &str) -> Option<pb::Page> {
    Some(pb::Page {
        limit: PAGE,
        cursor: cursor.to_string(),
    })
}

/// Pages through a list call until its cursor runs out or `limit` items are collected.
pub(crate) async fn paged<T, F, Fut>(
    limit: Option<usize>,
    mut call: F,
) -> Result<Vec<T>, ClientError>
where
    F: FnMut(String) -> Fut,
    Fut: std::future::Future<Output = Result<(Vec<T>, String), ClientError>>,
{
    let mut items = Vec::new();
    let mut cursor = String::new();
    loop {
        let (mut batch, next) = call(cursor.clone()).await?;
        let empty = batch.is_empty();
        items.append(&mut batch);
        if let Some(limit) = limit
            && items.len() >= limit
        {
            items.truncate(limit);
            break;
        }
        // A server that repeats its cursor would page forever.
        if next.is_empty() || next == cursor || empty {
            break;
        }
        cursor = next;
    }
    Ok(items)
}

/// Writes the `--plot-kind` plot of `report` to the `--plot` file, if one was asked for. A
/// report without the series the kind needs is an error naming what is missing.
pub fn write_plot(report: &sysid_core::FitReport, args: &PlotArgs) -> Result<()> {
    let Some(path) = &args.plot else {
        return Ok(());
    };
    let kind = sysid_plot::PlotKind::parse(&args.plot_kind)?;
    let svg = sysid_plot::plot(report, kind)?;
    std::fs::write(path, svg).with_context(|| format!("cannot write `{}`", path.display()))?;
    eprintln!("wrote the {kind} plot to {}", path.display());
    Ok(())
}

/// Prints a model (fit table, or the fit shape with its identity) and writes its plot.
pub(crate) fn print_model(m: &pb::Model, json: bool, plot: &PlotArgs) -> Result<()> {
    let report = tables::model_report(m);
    if json {
        out_json(&tables::model_fit_json(m)?)?;
    } else {
        let report = report.as_ref().map_err(|e| anyhow!("{e}"))?;
        out(&format!(
            "{}{}",
            tables::model_header(m),
            crate::render::fit_table(report)
        ))?;
    }
    if plot.plot.is_some() {
        write_plot(&report?, plot)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// login

async fn login(a: LoginArgs) -> Result<()> {
    let Some(server) = a.conn.server.clone().filter(|s| !s.trim().is_empty()) else {
        bail!("login needs --server URL (or SYSID_SERVER), e.g. --server http://127.0.0.1:7070");
    };
    let Some(token) = a.conn.token.clone().filter(|t| !t.trim().is_empty()) else {
        bail!(
            "login needs --token TOKEN (or SYSID_TOKEN); an admin makes one with `sysid-server \
             token create`"
        );
    };
    let token = token.trim().to_string();
    if !a.no_verify {
        let client = Client::connect(&server, &token).await?;
        client
            .list_vehicles(pb::ListVehiclesRequest { page: page("") })
            .await?;
    }
    let path = config_file::default_path()?;
    ConfigFile {
        server: Some(server.clone()),
        token: Some(token),
    }
    .save(&path)?;
    if a.conn.json {
        out_json(&serde_json::json!({
            "server": server,
            "config": path.display().to_string(),
            "verified": !a.no_verify,
        }))
    } else {
        out(&format!(
            "{} {server}; saved the server and token to {} (readable only by you)\n",
            if a.no_verify {
                "not checked with"
            } else {
                "the token works with"
            },
            path.display()
        ))
    }
}

// ---------------------------------------------------------------------------------------------
// upload

/// The files an upload names: files as given, directories as their regular files (sorted).
fn expand(paths: &[PathBuf]) -> (Vec<PathBuf>, Vec<(PathBuf, String)>) {
    let mut files = Vec::new();
    let mut bad = Vec::new();
    for p in paths {
        match std::fs::metadata(p) {
            Ok(m) if m.is_dir() => match std::fs::read_dir(p) {
                Ok(entries) => {
                    let mut inside: Vec<PathBuf> = entries
                        .filter_map(|e| e.ok())
                        .map(|e| e.path())
                        .filter(|e| e.is_file())
                        .collect();
                    inside.sort();
                    if inside.is_empty() {
                        bad.push((p.clone(), "the directory has no files".into()));
                    }
                    files.extend(inside);
                }
                Err(e) => bad.push((p.clone(), format!("cannot list the directory: {e}"))),
            },
            Ok(m) if m.is_file() => files.push(p.clone()),
            Ok(_) => bad.push((p.clone(), "not a regular file or directory".into())),
            Err(e) => bad.push((p.clone(), format!("cannot read it: {e}"))),
        }
    }
    (files, bad)
}

/// Whether an upload error stops the whole upload (every further file would fail the same way).
fn fatal(e: &ClientError) -> bool {
    match e {
        ClientError::Unreachable { .. }
        | ClientError::Unauthenticated { .. }
        | ClientError::InvalidAddress { .. }
        | ClientError::InvalidToken => true,
        ClientError::Status { code, .. } => matches!(
            code,
            tonic::Code::PermissionDenied | tonic::Code::Unavailable
        ),
        ClientError::Io { .. } => false,
    }
}

async fn upload(a: UploadArgs) -> Result<()> {
    let s = Session::open(&a.conn).await?;
    let (files, mut failed) = expand(&a.files);
    let total = files.len() + failed.len();
    let mut skipped: Vec<(PathBuf, String)> = Vec::new();
    let visible = show_progress(s.json);
    let mut stored = 0usize;
    for path in &files {
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        let pb = bar(
            size,
            "{prefix:.bold} [{bar:30}] {bytes}/{total_bytes} {binary_bytes_per_sec} {msg}",
            display_name(path),
            visible,
        );
        pb.set_message("hashing");
        let progress = pb.clone();
        let result = s
            .client
            .upload_file(path, &a.vehicle, move |n| {
                progress.set_position(n);
                // After the last byte the server decodes the log before it answers.
                progress.set_message(if n >= size { "checking" } else { "" });
            })
            .await;
        pb.finish_and_clear();
        match result {
            Ok(up) => {
                stored += 1;
                if s.json {
                    let mut line = serde_json::to_string(&tables::upload_json(&up))
                        .context("serialising output")?;
                    line.push('\n');
                    out(&line)?;
                } else if up.already_stored {
                    // The vehicle of the first upload of these bytes, whatever --vehicle says.
                    let owner = s
                        .client
                        .get_log(pb::GetLogRequest {
                            log_id: up.log_id.clone(),
                        })
                        .await
                        .map(|l| format!(" of vehicle {}", l.vehicle))
                        .unwrap_or_default();
                    out(&format!(
                        "{}: already stored as log {}{owner} ({} bytes, sha256 {})\n",
                        path.display(),
                        up.log_id,
                        up.bytes,
                        short(&up.sha256)
                    ))?;
                } else {
                    out(&format!(
                        "{}: uploaded as log {} ({} bytes, sha256 {})\n",
                        path.display(),
                        up.log_id,
                        up.bytes,
                        short(&up.sha256)
                    ))?;
                }
            }
            Err(e) if fatal(&e) => {
                return Err(s.fail(e)).with_context(|| {
                    format!(
                        "uploading `{}` ({stored} of {} files stored before it)",
                        path.display(),
                        files.len()
                    )
                });
            }
            Err(e @ ClientError::Status { .. })
                if e.code() == Some(tonic::Code::InvalidArgument)
                    && e.field().is_some_and(|f| f == "chunk") =>
            {
                skipped.push((path.clone(), e.to_string()));
            }
            Err(e) => failed.push((path.clone(), e.to_string())),
        }
    }
    if !skipped.is_empty() {
        eprintln!(
            "skipped {} file{} that no decoder reads:",
            skipped.len(),
            plural(skipped.len())
        );
        for (p, why) in &skipped {
            eprintln!("  {}: {why}", p.display());
        }
    }
    if !failed.is_empty() {
        eprintln!(
            "failed to upload {} file{}:",
            failed.len(),
            plural(failed.len())
        );
        for (p, why) in &failed {
            eprintln!("  {}: {why}", p.display());
        }
    }
    let missed = skipped.len() + failed.len();
    if missed > 0 {
        bail!(
            "{missed} of {} file{} not uploaded ({} skipped as not logs, {} failed); see the list \
             above",
            total,
            plural(total),
            skipped.len(),
            failed.len()
        );
    }
    Ok(())
}

fn display_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

fn short(sha: &str) -> &str {
    sha.get(..12).unwrap_or(sha)
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

// ---------------------------------------------------------------------------------------------
// identify and jobs

fn submit_request(a: &IdentifyArgs) -> Result<pb::SubmitJobRequest> {
    Ok(pb::SubmitJobRequest {
        log_id: a.log_id.clone(),
        vehicle: a.vehicle.clone().unwrap_or_default(),
        name: a.name.clone(),
        ..a.spec.job_request()?
    })
}

/// A job submission refused for a field: names the flag that sets it.
fn flag_of(field: &str) -> Option<&'static str> {
    let head = field.split(['.', '[']).next().unwrap_or(field);
    Some(match head {
        "log_id" => "LOG_ID",
        "estimator" => "--method",
        "params" => "--param",
        "inputs" => "--input",
        "output" => "--output",
        "window" => "--start/--end",
        "validation" => "--validate-start/--validate-end",
        "sample_time" => "--ts",
        "vehicle" => "--vehicle",
        "name" => "--name",
        "mode" => "--mode",
        "input_interp" => "--input-interp",
        "output_interp" => "--output-interp",
        "detrend" => "--detrend",
        _ => return None,
    })
}

async fn identify(a: IdentifyArgs) -> Result<()> {
    let req = submit_request(&a)?;
    let s = Session::open(&a.conn).await?;
    let job = match s.client.submit_job(req).await {
        Ok(job) => job,
        Err(e) => {
            let flag = e.field().and_then(flag_of);
            let err = s.fail(e);
            return Err(match flag {
                Some(flag) => err.context(format!("the job was refused ({flag})")),
                None => err.context("the job was refused"),
            });
        }
    };
    if !a.wait {
        return if s.json {
            out_json(&tables::job_detail_json(&job))
        } else {
            out(&format!(
                "submitted job {} ({}); follow it with `sysid jobs watch {}`\n",
                job.job_id,
                tables::job_state_name(job.state),
                job.job_id
            ))
        };
    }
    let done = wait_job(&s, &job.job_id).await?;
    let done = ended_ok(done)?;
    let model = s
        .client
        .get_model(pb::GetModelRequest {
            model_id: done.model_id.clone(),
        })
        .await
        .map_err(|e| s.fail(e))
        .with_context(|| {
            format!(
                "job {} succeeded but its model cannot be fetched",
                done.job_id
            )
        })?;
    print_model(&model, s.json, &a.plot)
}

/// The job if it succeeded, else its error.
fn ended_ok(job: pb::Job) -> Result<pb::Job> {
    match pb::JobState::try_from(job.state) {
        Ok(pb::JobState::Succeeded) => Ok(job),
        Ok(pb::JobState::Failed) => bail!(
            "job {} failed after {} attempt{}: {}",
            job.job_id,
            job.attempts,
            plural(job.attempts as usize),
            if job.error.is_empty() {
                "(the server gave no reason)"
            } else {
                &job.error
            }
        ),
        Ok(pb::JobState::Cancelled) => bail!("job {} was cancelled", job.job_id),
        _ => bail!(
            "job {} has not ended (state {})",
            job.job_id,
            tables::job_state_name(job.state)
        ),
    }
}

/// Follows a job until it ends, with a progress bar; falls back to polling when the watch
/// stream breaks.
async fn wait_job(s: &Session, job_id: &str) -> Result<pb::Job> {
    let pb = bar(
        100,
        "{spinner} job {prefix} [{bar:30}] {pos:>3} % {msg} ({elapsed})",
        job_id.to_string(),
        show_progress(s.json),
    );
    let update = |job: &pb::Job| {
        pb.set_position((job.progress.clamp(0.0, 1.0) * 100.0).round() as u64);
        let stage = if job.stage.is_empty() {
            tables::job_state_name(job.state).to_string()
        } else {
            job.stage.clone()
        };
        pb.set_message(stage);
    };
    let mut last: Option<pb::Job> = None;
    match s.client.watch_job(job_id).await {
        Ok(mut stream) => {
            while let Some(item) = stream.next().await {
                match item {
                    Ok(job) => {
                        update(&job);
                        let ended = tables::job_ended(job.state);
                        last = Some(job);
                        if ended {
                            break;
                        }
                    }
                    // Unreachable mid-watch: polling below retries and reports it.
                    Err(ClientError::Unreachable { .. }) => break,
                    Err(e) => {
                        pb.finish_and_clear();
                        return Err(s.fail(e));
                    }
                }
            }
        }
        Err(ClientError::Status {
            code: tonic::Code::Unimplemented,
            ..
        }) => {}
        Err(e) => {
            pb.finish_and_clear();
            return Err(s.fail(e));
        }
    }
    loop {
        if let Some(job) = &last
            && tables::job_ended(job.state)
        {
            pb.finish_and_clear();
            return Ok(job.clone());
        }
        if last.is_some() {
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
        let job = s
            .client
            .get_job(pb::GetJobRequest {
                job_id: job_id.to_string(),
            })
            .await
            .map_err(|e| {
                pb.finish_and_clear();
                s.fail(e)
            })?;
        update(&job);
        last = Some(job);
    }
}

async fn jobs(a: JobsArgs) -> Result<()> {
    let s = Session::open(&a.conn).await?;
    match a.cmd {
        JobsCmd::List {
            state,
            vehicle,
            limit,
        } => {
            let state = state.map_or(0, |st| pb::JobState::from(st) as i32);
            let vehicle = vehicle.unwrap_or_default();
            let jobs = paged(limit, |cursor| {
                let req = pb::ListJobsRequest {
                    state,
                    vehicle: vehicle.clone(),
                    page: page(&cursor),
                };
                let client = s.client.clone();
                async move {
                    let r = client.list_jobs(req).await?;
                    Ok((r.jobs, r.next_cursor))
                }
            })
            .await
            .map_err(|e| s.fail(e))?;
            if s.json {
                out_json(&Value::Array(jobs.iter().map(tables::job_json).collect()))
            } else {
                out(&tables::jobs_table(&jobs))
            }
        }
        JobsCmd::Show { id } => {
            let job = s
                .client
                .get_job(pb::GetJobRequest { job_id: id })
                .await
                .map_err(|e| s.fail(e))?;
            print_job(&s, &job)
        }
        JobsCmd::Watch { id } => {
            let job = wait_job(&s, &id).await?;
            print_job(&s, &job)?;
            ended_ok(job).map(|_| ())
        }
        JobsCmd::Cancel { id } => {
            let job = s
                .client
                .cancel_job(pb::CancelJobRequest { job_id: id })
                .await
                .map_err(|e| s.fail(e))?;
            print_job(&s, &job)
        }
    }
}

fn print_job(s: &Session, job: &pb::Job) -> Result<()> {
    if s.json {
        out_json(&tables::job_detail_json(job))
    } else {
        out(&tables::job_table(job))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn refused_fields_name_the_flag_that_sets_them() {
        assert_eq!(flag_of("params.na"), Some("--param"));
        assert_eq!(flag_of("inputs[1]"), Some("--input"));
        assert_eq!(
            flag_of("validation"),
            Some("--validate-start/--validate-end")
        );
        assert_eq!(flag_of("something_else"), None);
    }

    #[test]
    fn a_directory_expands_to_its_files_and_missing_paths_are_listed() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("b.bin"), b"x").unwrap();
        std::fs::write(dir.path().join("a.ulg"), b"x").unwrap();
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let missing = dir.path().join("nope.bin");
        let (files, bad) = expand(&[dir.path().to_path_buf(), missing.clone()]);
        assert_eq!(
            files,
            vec![dir.path().join("a.ulg"), dir.path().join("b.bin")]
        );
        assert_eq!(bad.len(), 1);
        assert_eq!(bad[0].0, missing);
    }

    #[test]
    fn an_identify_request_carries_every_flag() {
        use clap::Parser;
        #[derive(Parser)]
        struct T {
            #[command(flatten)]
            a: IdentifyArgs,
        }
        let t = T::try_parse_from([
            "t",
            "LOG",
            "--method",
            "arx",
            "--input",
            "RCOU/Ch1",
            "--output",
            "IMU/GyrX",
            "--param",
            "na=2",
            "--param",
            "nb=3",
            "--start",
            "177",
            "--end",
            "254",
            "--validate-start",
            "254",
            "--name",
            "roll",
            "--split-gaps",
            "--detrend",
            "linear",
            "--seed",
            "7",
        ])
        .unwrap();
        let r = submit_request(&t.a).unwrap();
        assert_eq!(r.log_id, "LOG");
        assert_eq!(r.estimator, "arx");
        assert_eq!(r.params.get("na").map(String::as_str), Some("2"));
        assert_eq!(r.params.get("nb").map(String::as_str), Some("3"));
        assert_eq!(
            r.window,
            Some(pb::Window {
                start: Some(177.0),
                end: Some(254.0)
            })
        );
        assert_eq!(
            r.validation,
            Some(pb::Window {
                start: Some(254.0),
                end: None
            })
        );
        assert!(r.split_gaps);
        assert_eq!(r.detrend.as_deref(), Some("linear"));
        assert_eq!(r.input_interp, None);
        assert_eq!(r.seed, 7);
        assert_eq!(r.vehicle, "");
        assert_eq!(r.name, "roll");
        let bad = T::try_parse_from([
            "t", "LOG", "--method", "arx", "--input", "u", "--output", "y", "--param", "na",
            "--name", "roll",
        ])
        .unwrap();
        let e = submit_request(&bad.a).unwrap_err().to_string();
        assert!(e.contains("KEY=VALUE"), "{e}");
    }
}
