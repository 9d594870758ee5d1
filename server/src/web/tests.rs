//! The pages through the router in process (no listener): sessions, escaping, fleet scoping,
//! the plot routes and the upload form. The browser test is `tests/web_browser.rs`.

#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use bytes::Bytes;
use sha2::{Digest, Sha256};
use tokio::sync::watch;
use tower::ServiceExt;

use crate::app::{App, pb};
use crate::auth::{Principal, Role};
use crate::config::Config;

const ROLL_MIX: &str = "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4";
const HOSTILE: &str = "<script>alert(1)</script>";

fn fixture(name: &str) -> Vec<u8> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/logs")
        .join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

struct Env {
    app: App,
    _stop: watch::Sender<bool>,
    _dir: tempfile::TempDir,
}

impl Env {
    async fn new(max_upload_bytes: u64) -> Env {
        let dir = tempfile::tempdir().unwrap();
        let app = App::open(Config {
            data_dir: dir.path().into(),
            workers: 1,
            max_upload_bytes,
            ..Config::default()
        })
        .await
        .unwrap();
        let (stop, rx) = watch::channel(false);
        app.start_workers(rx);
        Env {
            app,
            _stop: stop,
            _dir: dir,
        }
    }

    /// A token of `fleet` with `role` and its principal.
    async fn token(&self, fleet: &str, role: Role) -> (String, Principal) {
        let t = self
            .app
            .bootstrap_token(fleet, role, "web test")
            .await
            .unwrap()
            .token;
        let p = self.app.authenticate(Some(&t)).await.unwrap();
        (t, p)
    }

    async fn upload(
        &self,
        p: &Principal,
        vehicle: &str,
        file_name: &str,
        bytes: Vec<u8>,
    ) -> String {
        let meta = pb::UploadMetadata {
            vehicle: vehicle.into(),
            file_name: file_name.into(),
            size: bytes.len() as u64,
            sha256: hex::encode(Sha256::digest(&bytes)),
            format: String::new(),
        };
        let chunks = futures::stream::iter(vec![Ok(Bytes::from(bytes))]);
        self.app.upload_log(p, meta, chunks).await.unwrap().log_id
    }

    /// Fits an ARX(2,3,1) roll model on log171 and returns its model id.
    async fn fit_arx(&self, p: &Principal, log_id: &str, name: &str) -> String {
        let job = self
            .app
            .submit_job(
                p,
                pb::SubmitJobRequest {
                    log_id: log_id.into(),
                    estimator: "arx".into(),
                    params: [("na", "2"), ("nb", "3"), ("nk", "1")]
                        .into_iter()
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
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let j = self
                .app
                .get_job(
                    p,
                    pb::GetJobRequest {
                        job_id: job.job_id.clone(),
                    },
                )
                .await
                .unwrap();
            match pb::JobState::try_from(j.state).unwrap() {
                pb::JobState::Succeeded => return j.model_id,
                pb::JobState::Failed | pb::JobState::Cancelled => panic!("job ended: {j:?}"),
                _ => {}
            }
            assert!(Instant::now() < deadline, "the job did not finish in 120 s");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    async fn send(&self, req: Request<Body>) -> Resp {
        let resp = super::router(self.app.clone()).oneshot(req).await.unwrap();
        let status = resp.status();
        let headers = resp.headers().clone();
        let body = axum::body::to_bytes(resp.into_body(), usize::MAX)
            .await
            .unwrap();
        Resp {
            status,
            headers,
            body: String::from_utf8_lossy(&body).into_owned(),
        }
    }

    async fn get(&self, path: &str, token: Option<&str>) -> Resp {
        let mut req = Request::get(path);
        if let Some(t) = token {
            req = req.header("cookie", format!("sysid_token={t}"));
        }
        self.send(req.body(Body::empty()).unwrap()).await
    }

    async fn get_bearer(&self, path: &str, token: Option<&str>) -> Resp {
        let mut req = Request::get(path);
        if let Some(t) = token {
            req = req.header("authorization", format!("Bearer {t}"));
        }
        self.send(req.body(Body::empty()).unwrap()).await
    }

    async fn post_form(&self, path: &str, body: &str) -> Resp {
        self.send(
            Request::post(path)
                .header("content-type", "application/x-www-form-urlencoded")
                .body(Body::from(body.to_string()))
                .unwrap(),
        )
        .await
    }

    /// Posts the upload form: `vehicle` and a file part.
    async fn post_upload(&self, token: &str, vehicle: &str, file_name: &str, data: &[u8]) -> Resp {
        let boundary = "sysid-test-boundary-7f3a";
        let mut body = Vec::new();
        body.extend_from_slice(
            format!(
                "--{boundary}\r\nContent-Disposition: form-data; name=\"vehicle\"\r\n\r\n\
                 {vehicle}\r\n--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; \
                 filename=\"{file_name}\"\r\nContent-Type: application/octet-stream\r\n\r\n"
            )
            .as_bytes(),
        );
        body.extend_from_slice(data);
        body.extend_from_slice(format!("\r\n--{boundary}--\r\n").as_bytes());
        self.send(
            Request::post("/upload")
                .header(
                    "content-type",
                    format!("multipart/form-data; boundary={boundary}"),
                )
                .header("cookie", format!("sysid_token={token}"))
                .body(Body::from(body))
                .unwrap(),
        )
        .await
    }
}

impl Env {
    /// Posts an urlencoded form with the session cookie.
    async fn post_fields(&self, path: &str, token: &str, fields: &[(&str, &str)]) -> Resp {
        let body: Vec<String> = fields
            .iter()
            .map(|(k, v)| format!("{}={}", super::html::seg(k), super::html::seg(v)))
            .collect();
        self.send(
            Request::post(path)
                .header("content-type", "application/x-www-form-urlencoded")
                .header("cookie", format!("sysid_token={token}"))
                .body(Body::from(body.join("&")))
                .unwrap(),
        )
        .await
    }
}

struct Resp {
    status: StatusCode,
    headers: axum::http::HeaderMap,
    body: String,
}

impl Resp {
    fn header(&self, name: &str) -> &str {
        self.headers
            .get(name)
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default()
    }
}

#[tokio::test]
async fn pages_without_a_session_redirect_to_the_login_form() {
    let env = Env::new(1 << 30).await;
    let r = env.get("/", None).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    assert_eq!(r.header("location"), "/login");
    let r = env.get("/models/abc?x=1", None).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    assert_eq!(r.header("location"), "/login?next=%2Fmodels%2Fabc%3Fx%3D1");
    for path in ["/vehicles/v1", "/upload", "/models/abc/plots/bode.svg"] {
        let r = env.get(path, None).await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{path}");
    }
    // A cookie with a token the server does not know is forgotten.
    let r = env.get("/", Some("sysid_00")).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    assert!(
        r.header("set-cookie").contains("Max-Age=0"),
        "{:?}",
        r.headers
    );

    let r = env.get("/login?next=%2Fmodels%2Fabc", None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.body.contains("name=\"token\""), "{}", r.body);
    assert!(r.body.contains("value=\"/models/abc\""), "{}", r.body);
    assert!(
        r.header("content-security-policy")
            .contains("default-src 'none'"),
        "{:?}",
        r.headers
    );
}

#[tokio::test]
async fn a_wrong_token_shows_the_form_again_with_401_and_a_good_one_sets_a_strict_cookie() {
    let env = Env::new(1 << 30).await;
    let r = env
        .post_form("/login", "token=sysid_0123abcd&next=%2F")
        .await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED);
    assert!(r.body.contains("That token was not accepted"), "{}", r.body);
    assert!(r.body.contains("not known to this server"), "{}", r.body);
    assert!(r.body.contains("name=\"token\""), "the form is shown again");
    assert!(r.header("set-cookie").is_empty());

    let r = env.post_form("/login", "token=&next=%2F").await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED);
    assert!(r.body.contains("empty"), "{}", r.body);
    let r = env.post_form("/login", "token=%3Cb%3Ex&next=%2F").await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED);
    assert!(!r.body.contains("<b>x"), "{}", r.body);

    let (token, _) = env.token("alpha", Role::Read).await;
    let r = env
        .post_form(
            "/login",
            &format!("token={token}&next=%2F%2Fevil.example%2F"),
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    assert_eq!(r.header("location"), "/", "only local paths are followed");
    let cookie = r.header("set-cookie");
    assert!(
        cookie.starts_with(&format!("sysid_token={token};")),
        "{cookie}"
    );
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );

    let r = env.get("/", Some(&token)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(
        r.body.contains("<span id=\"fleet\">alpha</span>"),
        "{}",
        r.body
    );
    assert!(r.body.contains("No vehicles yet"), "{}", r.body);

    let r = env.get("/logout", Some(&token)).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    assert!(r.header("set-cookie").contains("Max-Age=0"));
}

#[tokio::test]
async fn hostile_file_names_and_vehicle_names_are_escaped_on_every_page() {
    let env = Env::new(1 << 30).await;
    let (token, p) = env.token("alpha", Role::Write).await;
    let hostile_file = format!("{HOSTILE}\"onmouseover=\"alert(2).ulg");
    env.upload(
        &p,
        "quad-1",
        &hostile_file,
        fixture("px4/sample_log_small.ulg"),
    )
    .await;
    let r = env.get("/vehicles/quad-1", Some(&token)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(
        r.body
            .contains("&lt;script&gt;alert(1)&lt;/script&gt;&quot;onmouseover=&quot;alert(2).ulg"),
        "{}",
        r.body
    );
    assert!(!r.body.contains("<script"), "{}", r.body);
    assert!(!r.body.contains("\"onmouseover"), "{}", r.body);

    // A hostile vehicle name is refused by the API; the refusal quotes it, escaped.
    let r = env
        .post_upload(
            &token,
            HOSTILE,
            "log.ulg",
            &fixture("px4/sample_log_small.ulg"),
        )
        .await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.body);
    assert!(r.body.contains("The log was not stored"), "{}", r.body);
    assert!(
        r.body.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
        "{}",
        r.body
    );
    assert!(!r.body.contains("<script"), "{}", r.body);

    // An unknown vehicle in the path is a 404 page that names it, escaped.
    let r = env
        .get(
            "/vehicles/%3Cscript%3Ealert(1)%3C%2Fscript%3E",
            Some(&token),
        )
        .await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.body);
    assert!(!r.body.contains("<script"), "{}", r.body);
}

#[tokio::test]
async fn a_fitted_model_is_on_every_page_plotted_and_hidden_from_other_fleets() {
    let env = Env::new(1 << 30).await;
    let (token, p) = env.token("alpha", Role::Write).await;
    let log_id = env
        .upload(
            &p,
            "copter-7",
            "log171.bin",
            fixture("ardupilot/log171.bin"),
        )
        .await;
    let model_id = env.fit_arx(&p, &log_id, "roll").await;

    // Fleet view: the vehicle with its counts, the model name, the latest version's link and
    // its parameters with standard errors.
    let r = env.get("/", Some(&token)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(r.body.contains("href=\"/vehicles/copter-7\""), "{}", r.body);
    assert!(
        r.body.contains("<h3 class=\"model-name\">roll</h3>"),
        "{}",
        r.body
    );
    // Beside each latest version: its simulation fit and its verdict.
    assert!(r.body.contains("<th>Verdict</th>"), "{}", r.body);
    assert!(r.body.contains("<span class=\"verdict "), "{}", r.body);
    assert!(
        r.body
            .contains(&format!("href=\"/models/{model_id}\">roll v1</a>"))
    );
    assert!(r.body.contains("<th>a1</th>"), "{}", r.body);
    assert!(r.body.contains(" ± "), "{}", r.body);

    // Vehicle view: the log and the model with its fit percent.
    let r = env.get("/vehicles/copter-7", Some(&token)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(
        r.body.contains("log171.bin") && r.body.contains("dataflash"),
        "{}",
        r.body
    );
    assert!(
        r.body
            .contains(&format!("href=\"/models/{model_id}\">roll</a>"))
    );

    // Model view: parameters, metrics, the inline plots, provenance and downloads.
    let r = env.get(&format!("/models/{model_id}"), Some(&token)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    for needle in [
        "<table id=\"parameters\">",
        "<td>b1</td>",
        "fit % (one-step prediction)",
        "<figure id=\"plot-fit\"",
        "<figure id=\"plot-bode\"",
        "<figure id=\"plot-residuals\"",
        "magnitude (dB)",
        // One version: no history plots, a sentence instead.
        "id=\"history-none\"",
        "log171.bin",
        "IMU/GyrX",
        &format!("/models/{model_id}/export/matlab"),
        // The model itself, as the CLI prints it, and the verdict.
        "<div id=\"equation\">",
        "A(q) = 1.000 ",
        "id=\"verdict\"",
    ] {
        assert!(r.body.contains(needle), "{needle} missing");
    }
    assert!(
        !r.body.contains("plot-trajectories"),
        "arx has no trajectories"
    );
    assert_eq!(
        r.body.matches("<svg").count(),
        3,
        "3 plots, and no history plots for a single version"
    );

    let r = env
        .get(&format!("/models/{model_id}/export/json"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(
        r.header("content-disposition")
            .contains("copter-7_roll_v1.json")
    );
    assert!(r.body.contains("\"estimator\":\"arx\""), "{}", r.body);

    // The plot routes: cookie and bearer, unknown kinds and missing series.
    let r = env
        .get(&format!("/models/{model_id}/plots/bode.svg"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(r.header("content-type").starts_with("image/svg+xml"));
    assert!(r.body.starts_with("<svg") && r.body.contains("frequency (rad/s)"));
    let api = format!("/api/v1/models/{model_id}/plots");
    let r = env
        .get_bearer(&format!("{api}/bode.svg"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(r.body.starts_with("<svg"));
    let r = env
        .get_bearer(&format!("{api}/history.svg?parameter=b2"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(r.body.contains("History of b2"));
    let r = env
        .get_bearer(&format!("{api}/nyquist.svg"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.body);
    let err: serde_json::Value = serde_json::from_str(&r.body).unwrap();
    assert_eq!(err["error"]["field"], "kind");
    assert!(
        err["error"]["message"]
            .as_str()
            .unwrap()
            .contains("nyquist"),
        "{err}"
    );
    let r = env
        .get_bearer(&format!("{api}/trajectories.svg"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.body);
    assert!(r.body.contains("only the cia estimator"), "{}", r.body);
    let r = env.get_bearer(&format!("{api}/bode.svg"), None).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.body);
    let r = env
        .get(&format!("/models/{model_id}/plots/polar.svg"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.body);
    assert!(r.body.contains("polar"), "{}", r.body);

    // Another fleet sees none of it.
    let (other, _) = env.token("beta", Role::Admin).await;
    let r = env.get(&format!("/models/{model_id}"), Some(&other)).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.body);
    assert!(r.body.contains("no model"), "{}", r.body);
    assert!(
        r.body.contains("<b id=\"fleet-name\">beta</b>"),
        "{}",
        r.body
    );
    let r = env
        .get(&format!("/models/{model_id}/plots/bode.svg"), Some(&other))
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.body);
    let r = env
        .get_bearer(&format!("{api}/bode.svg"), Some(&other))
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.body);
    let r = env
        .get(&format!("/models/{model_id}/export/json"), Some(&other))
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.body);
    let r = env.get("/vehicles/copter-7", Some(&other)).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.body);
    let r = env.get("/", Some(&other)).await;
    assert!(!r.body.contains("copter-7"), "{}", r.body);

    // A second version: the fleet view shows it as the latest, its page links the first.
    let second = env.fit_arx(&p, &log_id, "roll").await;
    let r = env.get("/", Some(&token)).await;
    assert!(
        r.body
            .contains(&format!("href=\"/models/{second}\">roll v2</a>"))
    );
    assert!(
        !r.body
            .contains(&format!("href=\"/models/{model_id}\">roll v1</a>"))
    );
    let r = env.get(&format!("/models/{second}"), Some(&token)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(
        r.body.contains(&format!(
            "Versions: <a href=\"/models/{model_id}\">v1</a> · <b>v2</b>"
        )),
        "{}",
        r.body
    );
    assert!(r.body.contains("latest: version 2, a1 = "), "{}", r.body);
}

#[tokio::test]
async fn the_upload_form_stores_a_log_and_refuses_one_past_the_limit_leaving_no_spool() {
    let data = fixture("px4/sample_log_small.ulg");
    let env = Env::new(data.len() as u64).await;
    let (token, _) = env.token("alpha", Role::Write).await;
    let r = env.post_upload(&token, "px4-1", "flight.ulg", &data).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(
        r.body
            .contains("<b class=\"file\">flight.ulg</b> is stored"),
        "{}",
        r.body
    );
    assert!(
        r.body.contains(&hex::encode(Sha256::digest(&data))),
        "{}",
        r.body
    );
    assert!(r.body.contains("ulog"), "{}", r.body);
    let r = env.post_upload(&token, "px4-1", "flight.ulg", &data).await;
    assert!(r.body.contains("was already stored"), "{}", r.body);
    // The same bytes under another vehicle name: the message names the vehicle the log
    // belongs to, and its link leads to a page that exists.
    let r = env.post_upload(&token, "typo-9", "again.ulg", &data).await;
    assert!(r.body.contains("was already stored"), "{}", r.body);
    assert!(
        r.body
            .contains("of vehicle <a href=\"/vehicles/px4-1\">px4-1</a>"),
        "{}",
        r.body
    );
    assert!(!r.body.contains("/vehicles/typo-9"), "{}", r.body);
    assert_eq!(
        env.get("/vehicles/px4-1", Some(&token)).await.status,
        StatusCode::OK
    );

    // A file in no known format: the page's message quotes names as code, not backticks,
    // and speaks of the form, not of a CLI flag or an internal field.
    let junk: Vec<u8> = (0..4000u32).map(|i| (i * 37 % 251) as u8).collect();
    let r = env.post_upload(&token, "px4-1", "junk.bin", &junk).await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.body);
    let error = r.body.split("id=\"error\"").nth(1).unwrap_or_default();
    let error = error.split("</p>").next().unwrap_or_default();
    assert!(error.contains("no format sysid reads"), "{error}");
    assert!(error.contains("<code>format</code>"), "{error}");
    assert!(!error.contains('`'), "{error}");
    assert!(!error.contains("chunk"), "{error}");

    let mut bigger = data.clone();
    bigger.push(0);
    let r = env.post_upload(&token, "px4-1", "big.ulg", &bigger).await;
    assert_eq!(r.status, StatusCode::PAYLOAD_TOO_LARGE, "{}", r.body);
    assert!(
        r.body.contains("larger than this server&#39;s limit"),
        "{}",
        r.body
    );

    let r = env
        .post_upload(&token, "px4-1", "notes.txt", b"not a log")
        .await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.body);
    assert!(r.body.contains("The log was not stored"), "{}", r.body);

    let spool = env.app.config().data_dir.join("web-uploads");
    let left: Vec<_> = std::fs::read_dir(&spool).unwrap().collect();
    assert!(left.is_empty(), "spool files left: {left:?}");

    // A read token may look but not upload.
    let (reader, _) = env.token("alpha", Role::Read).await;
    let r = env.post_upload(&reader, "px4-1", "flight.ulg", &data).await;
    assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", r.body);
    let r = env.get("/vehicles/px4-1", Some(&reader)).await;
    assert!(r.body.contains("flight.ulg"), "{}", r.body);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_jobs_page_shows_failures_with_their_error_and_the_log_page_plots_a_channel() {
    let env = Env::new(1 << 30).await;
    let (token, p) = env.token("alpha", Role::Write).await;
    let log_id = env
        .upload(
            &p,
            "copter-7",
            "log171.bin",
            fixture("ardupilot/log171.bin"),
        )
        .await;
    let model_id = env.fit_arx(&p, &log_id, "roll").await;
    // A job the worker refuses at run time: 100 output lags on a 1 s window.
    let failing = env
        .app
        .submit_job(
            &p,
            pb::SubmitJobRequest {
                log_id: log_id.clone(),
                estimator: "arx".into(),
                params: [("na".to_string(), "100".to_string())]
                    .into_iter()
                    .collect(),
                inputs: vec![ROLL_MIX.into()],
                output: "IMU/GyrX".into(),
                window: Some(pb::Window {
                    start: Some(200.0),
                    end: Some(201.0),
                }),
                name: "too_short".into(),
                ..Default::default()
            },
        )
        .await
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let j = env
            .app
            .get_job(
                &p,
                pb::GetJobRequest {
                    job_id: failing.job_id.clone(),
                },
            )
            .await
            .unwrap();
        if j.state == pb::JobState::Failed as i32 {
            break;
        }
        assert!(Instant::now() < deadline, "the job did not fail: {j:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    let r = env.get("/jobs", Some(&token)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(r.body.contains("<table id=\"jobs\">"), "{}", r.body);
    assert!(r.body.contains("1 failed, 1 succeeded"), "{}", r.body);
    assert!(
        r.body.contains(&format!("href=\"/models/{model_id}\"")),
        "{}",
        r.body
    );
    let failed_row = r
        .body
        .split("<tr class=\"job failed\">")
        .nth(1)
        .unwrap_or_default();
    assert!(failed_row.contains("too few"), "{failed_row}");
    // Every page links to it.
    assert!(r.body.contains("<a href=\"/jobs\">Jobs</a>"));

    let r = env.get(&format!("/logs/{log_id}"), Some(&token)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    for needle in [
        "<table id=\"modes\">",
        "<td>ACRO</td>",
        "<table id=\"channels\">",
        "?channel=IMU%2FGyrX",
        "<h2>Warnings",
    ] {
        assert!(r.body.contains(needle), "{needle} missing");
    }
    let r = env
        .get(&format!("/logs/{log_id}?channel=IMU%2FGyrX"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(
        r.body.contains("<figure id=\"plot-channel\"><svg"),
        "{}",
        r.body
    );
    assert!(r.body.contains("IMU/GyrX over time"), "{}", r.body);
    let r = env
        .get(&format!("/logs/{log_id}?channel=NOPE"), Some(&token))
        .await;
    assert!(r.body.contains("NOPE"), "{}", r.body);
    // Another fleet sees neither.
    let (other, _) = env.token("beta", Role::Read).await;
    let r = env.get(&format!("/logs/{log_id}"), Some(&other)).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    // The vehicle page links its logs here.
    let r = env.get("/vehicles/copter-7", Some(&token)).await;
    assert!(
        r.body.contains(&format!("href=\"/logs/{log_id}\"")),
        "{}",
        r.body
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn writers_identify_from_the_page_and_a_refused_form_keeps_its_values() {
    let env = Env::new(1 << 30).await;
    let (token, p) = env.token("alpha", Role::Write).await;
    let log_id = env
        .upload(
            &p,
            "copter-7",
            "log171.bin",
            fixture("ardupilot/log171.bin"),
        )
        .await;
    // The log page links the form, which knows the log.
    let r = env.get(&format!("/logs/{log_id}"), Some(&token)).await;
    assert!(r.body.contains("id=\"identify-link\""), "{}", r.body);
    let r = env
        .get(&format!("/identify?log={log_id}"), Some(&token))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(
        r.body.contains(&format!("value=\"{log_id}\"")),
        "{}",
        r.body
    );
    assert!(r.body.contains("<option value=\"oe\""), "{}", r.body);

    let fields = |output: &'static str| {
        vec![
            ("log", log_id.clone()),
            ("name", "roll_page".to_string()),
            ("estimator", "arx".to_string()),
            ("inputs", ROLL_MIX.to_string()),
            ("output", output.to_string()),
            ("start", "217".to_string()),
            ("end", "233".to_string()),
            ("params", "na=2\nnb=2\nnk=1".to_string()),
        ]
    };
    let bad = fields("IMU/NoSuchChannel");
    let bad: Vec<(&str, &str)> = bad.iter().map(|(k, v)| (*k, v.as_str())).collect();
    let r = env.post_fields("/identify", &token, &bad).await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.body);
    assert!(r.body.contains("The job was not submitted"), "{}", r.body);
    assert!(r.body.contains("NoSuchChannel"), "{}", r.body);
    // The values typed are still there.
    assert!(r.body.contains("value=\"roll_page\""), "{}", r.body);

    let good = fields("IMU/GyrX");
    let good: Vec<(&str, &str)> = good.iter().map(|(k, v)| (*k, v.as_str())).collect();
    let r = env.post_fields("/identify", &token, &good).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.body);
    assert_eq!(r.header("location"), "/jobs");
    let r = env.get("/jobs", Some(&token)).await;
    assert!(r.body.contains("copter-7/roll_page"), "{}", r.body);

    // A read token gets no form.
    let (read, _) = env.token("alpha", Role::Read).await;
    let r = env.get("/identify", Some(&read)).await;
    assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", r.body);
    let r = env.post_fields("/identify", &read, &good).await;
    assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", r.body);
}
