//! The fleet web page in a real browser: headless Chromium driven through chromedriver
//! (WebDriver, with `fantoccini`) against a server on port 0. It logs in with a token, opens the
//! fleet view, checks the vehicle and model names are on the screen, opens the frequency-domain
//! model and checks its Bode plot is displayed with its axis labels.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`.ci/run` installs them when missing).
//! Without them the test fails saying so, unless `SYSID_SKIP_BROWSER=1` is set.

#![allow(clippy::unwrap_used)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bytes::Bytes;
use fantoccini::{ClientBuilder, Locator};
use sha2::{Digest, Sha256};
use sysid_server::app::pb;
use sysid_server::auth::{Principal, Role};
use sysid_server::{App, Config};
use tokio::sync::watch;

const ROLL_MIX: &str = "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4";
const VEHICLE: &str = "copter-171";

/// `name` on `PATH`, or `None`.
fn which(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

/// chromedriver, stopped (its sessions and browsers with it) when dropped.
struct Driver {
    child: Child,
    port: u16,
}

impl Driver {
    fn start(exe: &Path, log: &Path) -> Driver {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let log = std::fs::File::create(log).unwrap();
        let child = Command::new(exe)
            .arg(format!("--port={port}"))
            .stdout(Stdio::from(log.try_clone().unwrap()))
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
        let driver = Driver { child, port };
        let deadline = Instant::now() + Duration::from_secs(30);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "chromedriver did not listen on port {port} within 30 s"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        driver
    }

    fn url(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        // chromedriver's own shutdown ends its sessions and their browsers; killing it (by its
        // pid) is the fallback.
        if let Ok(mut s) = TcpStream::connect(("127.0.0.1", self.port)) {
            let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
            let _ = s.write_all(b"GET /shutdown HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n");
            let _ = s.read_to_end(&mut Vec::new());
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn upload(app: &App, p: &Principal, path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let meta = pb::UploadMetadata {
        vehicle: VEHICLE.into(),
        file_name: path.file_name().unwrap().to_string_lossy().into_owned(),
        size: bytes.len() as u64,
        sha256: hex::encode(Sha256::digest(&bytes)),
        format: String::new(),
    };
    let chunks = futures::stream::iter(vec![Ok(Bytes::from(bytes))]);
    app.upload_log(p, meta, chunks).await.unwrap().log_id
}

/// Submits a roll job on window 177..254 s and returns its id.
async fn submit(
    app: &App,
    p: &Principal,
    log_id: &str,
    estimator: &str,
    name: &str,
    params: &[(&str, &str)],
) -> String {
    app.submit_job(
        p,
        pb::SubmitJobRequest {
            log_id: log_id.into(),
            estimator: estimator.into(),
            params: params
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            inputs: vec![ROLL_MIX.into()],
            output: "IMU/GyrX".into(),
            window: Some(pb::Window {
                start: Some(177.0),
                end: Some(254.0),
            }),
            name: name.into(),
            ..Default::default()
        },
    )
    .await
    .unwrap()
    .job_id
}

/// Waits (at most 180 s) for the job to succeed and returns its model id.
async fn model_of(app: &App, p: &Principal, job_id: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        let job = app
            .get_job(
                p,
                pb::GetJobRequest {
                    job_id: job_id.into(),
                },
            )
            .await
            .unwrap();
        match pb::JobState::try_from(job.state).unwrap() {
            pb::JobState::Succeeded => return job.model_id,
            pb::JobState::Failed | pb::JobState::Cancelled => panic!("job ended: {job:?}"),
            _ => {}
        }
        assert!(
            Instant::now() < deadline,
            "job {job_id} did not finish in 180 s"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_browser_logs_in_sees_the_fleet_and_the_bode_plot_of_a_freq_model() {
    if std::env::var("SYSID_SKIP_BROWSER").as_deref() == Ok("1") {
        sysid_test_kit::skip(
            "the browser (SYSID_SKIP_BROWSER=1)",
            "unset SYSID_SKIP_BROWSER to test the web page in headless Chromium",
        );
        return;
    }
    let driver_exe = which("chromedriver");
    let browser_exe = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find_map(which);
    let (Some(driver_exe), Some(browser_exe)) = (driver_exe, browser_exe) else {
        sysid_test_kit::skip(
            "`chromium` or `chromedriver` on PATH (the web page's browser test)",
            "`.ci/run` installs Debian's chromium and chromium-driver, or run \
             `apt-get install chromium chromium-driver`",
        );
        return;
    };

    // A server on port 0 serving the page and the API, with workers for the jobs.
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(Config {
        data_dir: dir.path().join("data"),
        workers: 2,
        ..Config::default()
    })
    .await
    .unwrap();
    let (_stop, stop_rx) = watch::channel(false);
    app.start_workers(stop_rx);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr: SocketAddr = listener.local_addr().unwrap();
    let routes =
        sysid_server::web::router(app.clone()).merge(sysid_server::http::router(app.clone()));
    tokio::spawn(async move { axum::serve(listener, routes).await });
    let base = format!("http://{addr}");

    let token = app
        .bootstrap_token("browser-fleet", Role::Write, "web browser test")
        .await
        .unwrap()
        .token;
    let p = app.authenticate(Some(&token)).await.unwrap();
    let log =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/logs/ardupilot/log171.bin");
    let log_id = upload(&app, &p, &log).await;
    let arx = submit(
        &app,
        &p,
        &log_id,
        "arx",
        "roll",
        &[("na", "2"), ("nb", "3"), ("nk", "1")],
    )
    .await;
    let freq = submit(&app, &p, &log_id, "freq", "roll_freq", &[]).await;
    let arx_model = model_of(&app, &p, &arx).await;
    let freq_model = model_of(&app, &p, &freq).await;

    let driver = Driver::start(&driver_exe, &dir.path().join("chromedriver.log"));
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        serde_json::json!({
            "binary": browser_exe,
            "args": [
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-dev-shm-usage",
                "--window-size=1280,1000",
                format!("--user-data-dir={}", dir.path().join("profile").display()),
            ],
        }),
    );
    let connector = hyper_util::client::legacy::connect::HttpConnector::new();
    let client = ClientBuilder::new(connector)
        .capabilities(caps)
        .connect(&driver.url())
        .await
        .unwrap_or_else(|e| {
            let log =
                std::fs::read_to_string(dir.path().join("chromedriver.log")).unwrap_or_default();
            panic!("no WebDriver session from chromedriver: {e}\nchromedriver log:\n{log}")
        });

    // Not logged in: the fleet view sends the browser to the login form.
    client.goto(&format!("{base}/")).await.unwrap();
    assert_eq!(client.current_url().await.unwrap().path(), "/login");
    client
        .find(Locator::Id("token"))
        .await
        .unwrap()
        .send_keys(&token)
        .await
        .unwrap();
    client
        .find(Locator::Id("login"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();

    // The fleet view, with the vehicle and both model names on the screen.
    let vehicles = client
        .wait()
        .at_most(Duration::from_secs(20))
        .for_element(Locator::Id("vehicles"))
        .await
        .unwrap();
    assert_eq!(client.current_url().await.unwrap().path(), "/");
    assert!(vehicles.text().await.unwrap().contains(VEHICLE));
    let screen = client
        .find(Locator::Css("main"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    for needle in ["browser-fleet", VEHICLE, "roll v1", "roll_freq v1"] {
        assert!(
            screen.contains(needle),
            "`{needle}` is not on the screen:\n{screen}"
        );
    }
    let headings: Vec<String> = {
        let mut out = Vec::new();
        for h in client
            .find_all(Locator::Css("h3.model-name"))
            .await
            .unwrap()
        {
            out.push(h.text().await.unwrap());
        }
        out
    };
    assert_eq!(headings, ["roll", "roll_freq"]);
    assert!(
        client
            .find(Locator::Css(&format!("a[href='/models/{arx_model}']")))
            .await
            .is_ok()
    );

    // The freq model's page, with its Bode plot displayed.
    client
        .find(Locator::Css(&format!("a[href='/models/{freq_model}']")))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let bode = client
        .wait()
        .at_most(Duration::from_secs(20))
        .for_element(Locator::Css("#plot-bode svg"))
        .await
        .unwrap();
    assert_eq!(
        client.current_url().await.unwrap().path(),
        format!("/models/{freq_model}")
    );
    let title = client
        .find(Locator::Id("model-name"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(title, "roll_freq");
    assert!(
        bode.is_displayed().await.unwrap(),
        "the Bode plot is not displayed"
    );
    let (_, _, width, height) = bode.rectangle().await.unwrap();
    assert!(
        width > 200.0 && height > 200.0,
        "the Bode plot is {width}x{height} px on the screen"
    );
    let mut labels = Vec::new();
    for t in bode.find_all(Locator::Css("text")).await.unwrap() {
        labels.push(t.text().await.unwrap());
    }
    for label in ["magnitude (dB)", "phase (deg)", "frequency (rad/s)"] {
        assert!(
            labels.iter().any(|l| l == label),
            "axis label `{label}` is not shown; the plot's texts are {labels:?}"
        );
    }

    // At a phone's width (500 px) no page scrolls sideways: wide tables scroll inside
    // themselves, long names wrap.
    client.set_window_size(500, 900).await.unwrap();
    for path in [
        "/".to_string(),
        format!("/vehicles/{VEHICLE}"),
        format!("/models/{arx_model}"),
        format!("/models/{freq_model}"),
        "/upload".to_string(),
    ] {
        client.goto(&format!("{base}{path}")).await.unwrap();
        client
            .wait()
            .at_most(Duration::from_secs(20))
            .for_element(Locator::Css("main"))
            .await
            .unwrap();
        let widths = client
            .execute(
                "return [document.documentElement.scrollWidth, window.innerWidth];",
                vec![],
            )
            .await
            .unwrap();
        let (scroll, inner) = (
            widths[0].as_f64().unwrap_or(f64::NAN),
            widths[1].as_f64().unwrap_or(f64::NAN),
        );
        eprintln!("{path}: {scroll} px in a {inner} px window");
        assert!(
            inner <= 520.0 && scroll <= inner + 1.0,
            "{path}: a {inner} px wide window scrolls a {scroll} px wide page"
        );
    }

    client.close().await.unwrap();
    drop(driver);
}
