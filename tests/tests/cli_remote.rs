//! The `sysid` binary's remote commands against a real server: login and its config file,
//! uploads (twice, and a directory with a file that is not a log), `identify --wait --json`
//! on the log171 roll axis with the DESIGN.md shapes of `jobs list`, `models list` and the
//! fit, exports, and the bad cases (wrong token, server down, unknown ids).
//!
//! The binary is not a dependency of this crate, so it is looked for next to the test
//! executable (`target/<profile>/sysid`) and built with cargo when it is missing or older
//! than the client's sources. Every child process gets a fresh `HOME` and `XDG_CONFIG_HOME`
//! and no `SYSID_*` variables, so nothing of the machine's own configuration leaks in.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::SystemTime;

use serde_json::Value;
use sysid_server::auth::Role;
use sysid_tests::{ROLL_MIX, TestServer, fixture};

/// Newest modification time of the client's sources (the binary is stale when older).
fn newest_source() -> SystemTime {
    let client = Path::new(env!("CARGO_MANIFEST_DIR")).join("../client");
    let mut newest = SystemTime::UNIX_EPOCH;
    let mut stack = vec![client.join("src"), client.join("Cargo.toml")];
    while let Some(p) = stack.pop() {
        let Ok(meta) = std::fs::metadata(&p) else {
            continue;
        };
        if meta.is_dir() {
            if let Ok(entries) = std::fs::read_dir(&p) {
                stack.extend(entries.filter_map(|e| e.ok()).map(|e| e.path()));
            }
        } else if let Ok(m) = meta.modified() {
            newest = newest.max(m);
        }
    }
    newest
}

/// The `sysid` binary of this test's profile, built if needed (once per test process).
fn sysid_bin() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        if let Some(p) = std::env::var_os("SYSID_BIN") {
            return PathBuf::from(p);
        }
        // target/<profile>/deps/cli_remote-<hash>
        let exe = std::env::current_exe().unwrap();
        let profile_dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
        let bin = profile_dir.join(format!("sysid{}", std::env::consts::EXE_SUFFIX));
        let fresh = std::fs::metadata(&bin)
            .and_then(|m| m.modified())
            .is_ok_and(|built| built >= newest_source());
        if !fresh {
            let target_dir = profile_dir.parent().unwrap();
            let profile = profile_dir.file_name().unwrap().to_str().unwrap();
            let mut cmd = Command::new(env!("CARGO"));
            cmd.args([
                "build",
                "-p",
                "sysid-client",
                "--bin",
                "sysid",
                "--target-dir",
            ])
            .arg(target_dir);
            match profile {
                "debug" => {}
                "release" => {
                    cmd.arg("--release");
                }
                other => {
                    cmd.args(["--profile", other]);
                }
            }
            let status = cmd.status().expect("cargo runs");
            assert!(status.success(), "building the sysid binary failed");
        }
        assert!(bin.exists(), "no sysid binary at {}", bin.display());
        bin
    })
}

/// A sandboxed home for the child processes.
struct Cli {
    home: tempfile::TempDir,
}

impl Cli {
    fn new() -> Cli {
        Cli {
            home: tempfile::tempdir().unwrap(),
        }
    }

    fn xdg(&self) -> PathBuf {
        self.home.path().join("xdg")
    }

    /// Runs `sysid args...` off the async runtime (the server runs on it in this process).
    async fn run(&self, args: &[&str]) -> Output {
        let bin = sysid_bin().to_path_buf();
        let home = self.home.path().to_path_buf();
        let xdg = self.xdg();
        let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        tokio::task::spawn_blocking(move || {
            Command::new(bin)
                .args(&args)
                .env("HOME", &home)
                .env("XDG_CONFIG_HOME", &xdg)
                .env_remove("SYSID_SERVER")
                .env_remove("SYSID_TOKEN")
                .output()
                .expect("the sysid binary runs")
        })
        .await
        .unwrap()
    }

    /// Runs a command that must succeed; returns its stdout.
    async fn ok(&self, args: &[&str]) -> String {
        let out = self.run(args).await;
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.success(),
            "sysid {args:?} failed ({:?}): {stderr}",
            out.status.code()
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        String::from_utf8(out.stdout).unwrap()
    }

    /// Runs a command that must succeed and print one JSON value.
    async fn json(&self, args: &[&str]) -> Value {
        let text = self.ok(args).await;
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
    }

    /// Runs a command that must fail without a panic; returns its stderr.
    async fn fails(&self, args: &[&str]) -> String {
        let out = self.run(args).await;
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(
            !out.status.success(),
            "sysid {args:?} succeeded: {}",
            String::from_utf8_lossy(&out.stdout)
        );
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(!stderr.contains("panicked"), "panic: {stderr}");
        assert!(stderr.contains("error: "), "{stderr}");
        stderr
    }
}

/// `[--server URL --token T]` followed by `rest`.
fn with<'a>(server: &'a str, token: &'a str, rest: &[&'a str]) -> Vec<&'a str> {
    let mut v = rest.to_vec();
    v.extend(["--server", server, "--token", token]);
    v
}

fn keys(v: &Value) -> Vec<String> {
    let mut k: Vec<String> = v
        .as_object()
        .unwrap_or_else(|| panic!("not an object: {v}"))
        .keys()
        .cloned()
        .collect();
    k.sort();
    k
}

fn sorted(k: &[&str]) -> Vec<String> {
    let mut k: Vec<String> = k.iter().map(|s| s.to_string()).collect();
    k.sort();
    k
}

fn log171() -> String {
    fixture("logs/ardupilot/log171.bin").display().to_string()
}

/// `sysid identify LOG --wait --json` for the ARX(2,3,1) roll model of log171 on 177..254 s.
fn roll_identify<'a>(log_id: &'a str, name: &'a str) -> Vec<&'a str> {
    vec![
        "identify", log_id, "--method", "arx", "--input", ROLL_MIX, "--output", "IMU/GyrX",
        "--start", "177", "--end", "254", "--param", "na=2", "--param", "nb=3", "--param", "nk=1",
        "--name", name,
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn login_writes_a_private_config_that_later_commands_use() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let cli = Cli::new();
    let said = cli
        .ok(&["login", "--server", &server.url, "--token", &token])
        .await;
    let path = cli.xdg().join("sysid").join("config.toml");
    assert!(said.contains(&path.display().to_string()), "{said}");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(&server.url), "{text}");
    assert!(text.contains(&token), "{text}");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600, "config mode {mode:o}");
    }

    // No flags, no environment: the config file is the connection.
    cli.ok(&["vehicles", "create", "copter-9", "--mass-kg", "1.5"])
        .await;
    let list = cli.json(&["vehicles", "list", "--json"]).await;
    let names: Vec<&str> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["copter-9"]);
    let shown = cli.json(&["vehicles", "show", "copter-9", "--json"]).await;
    assert_eq!(shown["config"]["mass_kg"], 1.5);

    // A token refused at login is not saved.
    let err = cli
        .fails(&["login", "--server", &server.url, "--token", "wrong"])
        .await;
    assert!(err.contains("token"), "{err}");
    assert!(std::fs::read_to_string(&path).unwrap().contains(&token));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uploading_the_same_log_twice_says_it_is_already_stored() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let cli = Cli::new();
    let file = log171();
    let bytes = std::fs::read(&file).unwrap();

    let first = cli
        .json(&with(
            &server.url,
            &token,
            &["upload", &file, "--vehicle", "copter-1", "--json"],
        ))
        .await;
    assert_eq!(
        keys(&first),
        sorted(&["log_id", "sha256", "bytes", "already_stored"])
    );
    assert_eq!(first["already_stored"], false);
    assert_eq!(first["bytes"], bytes.len() as u64);
    assert_eq!(
        first["sha256"].as_str().unwrap(),
        sysid_tests::sha256_hex(&bytes)
    );

    let second = cli
        .json(&with(
            &server.url,
            &token,
            &["upload", &file, "--vehicle", "copter-1", "--json"],
        ))
        .await;
    assert_eq!(second["already_stored"], true);
    assert_eq!(second["log_id"], first["log_id"]);

    let human = cli
        .ok(&with(
            &server.url,
            &token,
            &["upload", &file, "--vehicle", "copter-typo"],
        ))
        .await;
    assert!(human.contains("already stored"), "{human}");
    assert!(human.contains(first["log_id"].as_str().unwrap()), "{human}");
    // Named under another vehicle, the message says whose log it is.
    assert!(human.contains("of vehicle copter-1"), "{human}");
    assert!(!human.contains("copter-typo"), "{human}");
    assert_eq!(server.count("logs").await, 1);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_directory_upload_stores_the_log_and_lists_the_file_that_is_not_one() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let cli = Cli::new();
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(log171(), dir.path().join("log171.bin")).unwrap();
    std::fs::write(dir.path().join("notes.txt"), "flown on a windy day\n").unwrap();

    let dir_arg = dir.path().display().to_string();
    let out = cli
        .run(&with(
            &server.url,
            &token,
            &["upload", &dir_arg, "--vehicle", "copter-1", "--json"],
        ))
        .await;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains("notes.txt"), "{stderr}");
    assert!(stderr.contains("skipped"), "{stderr}");
    assert!(!stderr.contains("log171.bin"), "{stderr}");
    // stdout: one JSON line, for the log.
    let stdout = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 1, "{stdout}");
    assert_eq!(lines[0]["already_stored"], false);
    assert_eq!(server.count("logs").await, 1);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identify_wait_prints_the_fit_shape_and_lists_and_exports_follow_design() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let cli = Cli::new();
    let up = cli
        .json(&with(
            &server.url,
            &token,
            &["upload", &log171(), "--vehicle", "copter-1", "--json"],
        ))
        .await;
    let log_id = up["log_id"].as_str().unwrap().to_string();

    let mut args = roll_identify(&log_id, "roll");
    args.extend(["--wait", "--json"]);
    let fit = cli.json(&with(&server.url, &token, &args)).await;
    for k in [
        "estimator",
        "estimator_version",
        "data",
        "model",
        "parameters",
        "metrics",
        "residuals",
        "diagnostics",
        "job_id",
        "model_id",
        "vehicle",
        "name",
        "version",
    ] {
        assert!(fit.get(k).is_some(), "no `{k}` in {}", keys(&fit).join(","));
    }
    assert_eq!(fit["estimator"], "arx");
    assert_eq!(fit["vehicle"], "copter-1");
    assert_eq!(fit["name"], "roll");
    assert_eq!(fit["version"], 1);
    assert_eq!(fit["data"]["output"], "IMU/GyrX");
    assert_eq!(fit["data"]["inputs"][0], ROLL_MIX);
    assert_eq!(fit["model"]["kind"], "polynomial");
    assert_eq!(fit["model"]["a"].as_array().unwrap().len(), 3);
    assert_eq!(fit["model"]["nk"], serde_json::json!([1]));
    // a1, a2, b1..b3.
    assert_eq!(fit["parameters"].as_array().unwrap().len(), 5);
    assert!(
        fit["metrics"]["estimation"]["fit_percent"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert!(fit["data"]["start"].as_f64().unwrap() >= 177.0);
    assert!(
        fit["data"]["end"].as_f64().unwrap() <= 254.0 + 1e-6,
        "{}",
        fit["data"]
    );
    let model_id = fit["model_id"].as_str().unwrap().to_string();
    let job_id = fit["job_id"].as_str().unwrap().to_string();

    // jobs list: exactly the DESIGN keys, state lowercase.
    let jobs = cli
        .json(&with(&server.url, &token, &["jobs", "list", "--json"]))
        .await;
    let jobs = jobs.as_array().unwrap();
    assert_eq!(jobs.len(), 1);
    assert_eq!(
        keys(&jobs[0]),
        sorted(&[
            "job_id",
            "state",
            "estimator",
            "log_id",
            "model_id",
            "attempts",
            "error"
        ])
    );
    assert_eq!(jobs[0]["job_id"], job_id.as_str());
    assert_eq!(jobs[0]["state"], "succeeded");
    assert_eq!(jobs[0]["estimator"], "arx");
    assert_eq!(jobs[0]["log_id"], log_id.as_str());
    assert_eq!(jobs[0]["model_id"], model_id.as_str());
    assert_eq!(jobs[0]["attempts"], 1);
    let failed = cli
        .json(&with(
            &server.url,
            &token,
            &["jobs", "list", "--state", "failed", "--json"],
        ))
        .await;
    assert_eq!(failed, serde_json::json!([]));
    let table = cli
        .ok(&with(&server.url, &token, &["jobs", "show", &job_id]))
        .await;
    assert!(table.contains("succeeded"), "{table}");

    // models list: exactly the DESIGN keys.
    let models = cli
        .json(&with(&server.url, &token, &["models", "list", "--json"]))
        .await;
    let models = models.as_array().unwrap();
    assert_eq!(models.len(), 1);
    assert_eq!(
        keys(&models[0]),
        sorted(&[
            "model_id",
            "vehicle",
            "name",
            "version",
            "estimator",
            "created_at"
        ])
    );
    assert_eq!(models[0]["model_id"], model_id.as_str());
    assert_eq!(models[0]["version"], 1);

    // models show: the same fit, as JSON and as a table, with a plot.
    let shown = cli
        .json(&with(
            &server.url,
            &token,
            &["models", "show", &model_id, "--json"],
        ))
        .await;
    assert_eq!(shown["parameters"], fit["parameters"]);
    assert_eq!(shown["version"], 1);
    let svg = cli.home.path().join("fit.svg");
    let svg_arg = svg.display().to_string();
    let table = cli
        .ok(&with(
            &server.url,
            &token,
            &["models", "show", &model_id, "--plot", &svg_arg],
        ))
        .await;
    assert!(table.contains("copter-1/roll version 1"), "{table}");
    assert!(table.contains("a1"), "{table}");
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));

    // A second version without --wait, followed with `jobs watch`; then history and compare.
    let submitted = cli
        .json(&with(
            &server.url,
            &token,
            &[
                roll_identify(&log_id, "roll"),
                vec!["--seed", "2", "--json"],
            ]
            .concat(),
        ))
        .await;
    assert_eq!(submitted["job_id"].as_str().unwrap().len(), job_id.len());
    let second_job = submitted["job_id"].as_str().unwrap().to_string();
    let watched = cli
        .json(&with(
            &server.url,
            &token,
            &["jobs", "watch", &second_job, "--json"],
        ))
        .await;
    assert_eq!(watched["state"], "succeeded");
    let second_model = watched["model_id"].as_str().unwrap().to_string();
    let history = cli
        .json(&with(
            &server.url,
            &token,
            &[
                "models",
                "history",
                "--vehicle",
                "copter-1",
                "--name",
                "roll",
                "--parameter",
                "a1",
                "--json",
            ],
        ))
        .await;
    let versions: Vec<u64> = history
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["version"].as_u64().unwrap())
        .collect();
    assert_eq!(versions, [1, 2]);
    let compared = cli
        .json(&with(
            &server.url,
            &token,
            &["models", "compare", &model_id, &second_model, "--json"],
        ))
        .await;
    // The same data and orders: the same ARX estimate, to rounding.
    for p in compared["parameters"].as_array().unwrap() {
        assert!(p["delta"].as_f64().unwrap().abs() < 1e-9, "{p}");
    }
    let summary = cli
        .json(&with(
            &server.url,
            &token,
            &["fleet", "summary", "roll", "--json"],
        ))
        .await;
    assert_eq!(summary["vehicles"][0]["vehicle"], "copter-1");
    assert_eq!(summary["vehicles"][0]["version"], 2);
    let drift = cli
        .json(&with(&server.url, &token, &["fleet", "drift", "--json"]))
        .await;
    assert!(drift.is_array(), "{drift}");

    // Export: MATLAB to stdout and to a file.
    let matlab = cli
        .ok(&with(
            &server.url,
            &token,
            &["models", "export", &model_id, "--format", "matlab"],
        ))
        .await;
    assert!(matlab.contains("idpoly"), "{matlab}");
    let py = cli.home.path().join("roll.py");
    let py_arg = py.display().to_string();
    cli.ok(&with(
        &server.url,
        &token,
        &[
            "models", "export", &model_id, "--format", "python", "-o", &py_arg,
        ],
    ))
    .await;
    assert!(std::fs::read_to_string(&py).unwrap().contains("control"));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_job_names_the_flag_and_queues_nothing() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let cli = Cli::new();
    let up = cli
        .json(&with(
            &server.url,
            &token,
            &["upload", &log171(), "--vehicle", "copter-1", "--json"],
        ))
        .await;
    let log_id = up["log_id"].as_str().unwrap().to_string();
    let mut args = roll_identify(&log_id, "roll");
    args.extend(["--param", "bogus=1", "--wait"]);
    let err = cli.fails(&with(&server.url, &token, &args)).await;
    assert!(err.contains("bogus"), "{err}");
    assert!(err.contains("--param"), "{err}");

    let mut args = roll_identify(&log_id, "roll");
    args[7] = "IMU/NoSuchChannel";
    let err = cli.fails(&with(&server.url, &token, &args)).await;
    assert!(err.contains("NoSuchChannel"), "{err}");
    assert!(err.contains("--output"), "{err}");
    assert_eq!(server.count("jobs").await, 0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_token_is_refused_and_the_error_says_it_is_the_token() {
    let server = TestServer::start().await;
    let cli = Cli::new();
    let err = cli
        .fails(&with(
            &server.url,
            "sysid_not_a_real_token",
            &["models", "list"],
        ))
        .await;
    assert!(err.contains("token was refused"), "{err}");
    assert!(err.contains("--token"), "{err}");

    // No token at all: the error says where one comes from.
    let err = cli
        .fails(&["models", "list", "--server", &server.url])
        .await;
    assert!(err.contains("token"), "{err}");
    assert!(err.contains("sysid login"), "{err}");
    // One hint, not three overlapping ones.
    assert_eq!(err.matches("SYSID_TOKEN").count(), 1, "{err}");
    assert!(!err.contains("authorization"), "{err}");
    assert!(!err.contains("was refused"), "{err}");

    // A read token cannot upload: the refusal says so and nothing is stored.
    let read = server.token("alpha", Role::Read).await;
    let err = cli
        .fails(&with(
            &server.url,
            &read,
            &["upload", &log171(), "--vehicle", "copter-1"],
        ))
        .await;
    assert!(err.to_lowercase().contains("write"), "{err}");
    assert_eq!(server.count("logs").await, 0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_that_is_down_is_named_in_the_error() {
    // A port that was just free: bind, note it, close it.
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let url = format!("http://127.0.0.1:{port}");
    let cli = Cli::new();
    for args in [
        vec!["models", "list"],
        vec!["upload", "x.bin", "--vehicle", "v"],
        vec!["jobs", "show", "j"],
    ] {
        let err = cli.fails(&with(&url, "t", &args)).await;
        assert!(err.contains(&url), "{err}");
        assert!(err.contains("cannot reach"), "{err}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_ids_say_what_was_not_found() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let cli = Cli::new();
    let err = cli
        .fails(&with(
            &server.url,
            &token,
            &["models", "show", "no-such-model"],
        ))
        .await;
    assert!(err.contains("no model `no-such-model`"), "{err}");
    let err = cli
        .fails(&with(
            &server.url,
            &token,
            &["models", "export", "no-such-model", "--format", "matlab"],
        ))
        .await;
    assert!(err.contains("no model `no-such-model`"), "{err}");
    let err = cli
        .fails(&with(&server.url, &token, &["jobs", "show", "nope"]))
        .await;
    assert!(err.contains("no job `nope`"), "{err}");
    let err = cli
        .fails(&with(&server.url, &token, &["vehicles", "show", "ghost"]))
        .await;
    assert!(err.contains("no vehicle `ghost`"), "{err}");
    let err = cli
        .fails(&with(
            &server.url,
            &token,
            &[
                "identify",
                "no-such-log",
                "--method",
                "arx",
                "--input",
                "u",
                "--output",
                "y",
                "--name",
                "roll",
            ],
        ))
        .await;
    assert!(err.contains("no log `no-such-log`"), "{err}");
    server.stop().await;
}

#[tokio::test]
async fn completions_are_printed_for_bash_zsh_and_fish() {
    let cli = Cli::new();
    for shell in ["bash", "zsh", "fish"] {
        let script = cli.ok(&["completions", shell]).await;
        assert!(script.contains("identify"), "{shell}: {script}");
        assert!(script.contains("upload"), "{shell}");
    }
    // An unknown shell is a usage error (clap's exit code 2) naming the value.
    let out = cli.run(&["completions", "tcsh"]).await;
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("tcsh"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn logs_list_show_and_channels_show_what_was_uploaded() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let cli = Cli::new();
    let file = log171();
    let up = cli
        .json(&with(
            &server.url,
            &token,
            &["upload", &file, "--vehicle", "copter-1", "--json"],
        ))
        .await;
    let id = up["log_id"].as_str().unwrap().to_string();

    let list = cli
        .json(&with(&server.url, &token, &["logs", "list", "--json"]))
        .await;
    assert_eq!(list.as_array().unwrap().len(), 1, "{list}");
    assert_eq!(list[0]["log_id"], id.as_str());
    assert_eq!(list[0]["vehicle"], "copter-1");
    assert_eq!(list[0]["format"], "dataflash");
    let other = cli
        .json(&with(
            &server.url,
            &token,
            &["logs", "list", "--vehicle", "copter-2", "--json"],
        ))
        .await;
    assert_eq!(other, serde_json::json!([]));
    let table = cli.ok(&with(&server.url, &token, &["logs", "list"])).await;
    assert!(
        table.contains(&id) && table.contains("log171.bin"),
        "{table}"
    );

    let show = cli
        .ok(&with(&server.url, &token, &["logs", "show", &id]))
        .await;
    assert!(show.contains("format: dataflash"), "{show}");
    assert!(show.contains("vehicle: copter-1"), "{show}");
    // The flight-mode segments are listed, not hidden.
    assert!(show.contains("mode ACRO"), "{show}");

    let channels = cli
        .json(&with(
            &server.url,
            &token,
            &["logs", "channels", &id, "--json"],
        ))
        .await;
    let gyr = channels
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "IMU/GyrX")
        .unwrap();
    assert!(gyr["samples"].as_u64().unwrap() > 1000, "{gyr}");

    // An unknown id names the command that lists the ids.
    let err = cli
        .fails(&with(&server.url, &token, &["logs", "show", "nope"]))
        .await;
    assert!(err.contains("sysid logs list"), "{err}");
    server.stop().await;
}
