//! Bad requests: unknown log, unknown estimator, bad parameters, channel not in the log,
//! window outside the log, oversize upload, hash mismatch, interrupted upload stream. Each is
//! refused with a clear error naming the field, and nothing is stored.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use sysid_client::remote::{ClientError, pb};
use sysid_server::auth::Role;
use sysid_tests::{TestServer, fixture, roll_job, sha256_hex};
use tonic::Code;

fn refused(e: ClientError, code: Code, field: &str) -> String {
    assert_eq!(e.code(), Some(code), "{e}");
    assert_eq!(e.field(), Some(field), "{e}");
    let text = e.to_string();
    assert!(text.len() > 20, "too terse: {text}");
    text
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_job_submissions_name_the_field_and_queue_nothing() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let c = server.client(&token).await;
    let up = c
        .upload_file(&fixture("logs/ardupilot/log171.bin"), "copter-1", |_| {})
        .await
        .unwrap();
    let good = roll_job(&up.log_id, "copter-1", 177.0, 254.0);

    let mut req = good.clone();
    req.log_id = "no-such-log".into();
    refused(
        c.submit_job(req).await.unwrap_err(),
        Code::NotFound,
        "log_id",
    );

    let mut req = good.clone();
    req.estimator = "neural".into();
    let text = refused(
        c.submit_job(req).await.unwrap_err(),
        Code::InvalidArgument,
        "estimator",
    );
    assert!(text.contains("arx"), "lists the known estimators: {text}");

    let mut req = good.clone();
    req.params.insert("na".into(), "-3".into());
    refused(
        c.submit_job(req).await.unwrap_err(),
        Code::InvalidArgument,
        "params.na",
    );

    let mut req = good.clone();
    req.params.insert("nx".into(), "2".into());
    refused(
        c.submit_job(req).await.unwrap_err(),
        Code::InvalidArgument,
        "params.nx",
    );

    let mut req = good.clone();
    req.output = "IMU/GyrQ".into();
    refused(
        c.submit_job(req).await.unwrap_err(),
        Code::InvalidArgument,
        "output",
    );

    let mut req = good.clone();
    req.inputs = vec!["RCOU/Ch1".into(), "RCOU/Ch9".into()];
    req.params.insert("nb".into(), "2,2".into());
    req.params.insert("nk".into(), "1,1".into());
    refused(
        c.submit_job(req).await.unwrap_err(),
        Code::InvalidArgument,
        "inputs[1]",
    );

    let mut req = good.clone();
    req.window = Some(pb::Window {
        start: Some(1000.0),
        end: Some(1100.0),
    });
    refused(
        c.submit_job(req).await.unwrap_err(),
        Code::InvalidArgument,
        "window",
    );

    assert_eq!(server.count("jobs").await, 0);
    // The good request is accepted: the refusals above were about the fields named.
    c.submit_job(good).await.unwrap();
    assert_eq!(server.count("jobs").await, 1);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_uploads_are_refused_and_leave_nothing_behind() {
    let server = TestServer::start_with(|c| c.max_upload_bytes = 1 << 20).await;
    let token = server.token("alpha", Role::Write).await;
    let c = server.client(&token).await;
    let small = std::fs::read(fixture("logs/px4/sample_log_small.ulg")).unwrap();
    let meta = |bytes: &[u8]| pb::UploadMetadata {
        vehicle: "copter-1".into(),
        file_name: "f.ulg".into(),
        size: bytes.len() as u64,
        sha256: sha256_hex(bytes),
        format: String::new(),
    };

    // Oversize: log171 is 2.9 MB against a 1 MiB limit.
    let e = c
        .upload_file(&fixture("logs/ardupilot/log171.bin"), "copter-1", |_| {})
        .await
        .unwrap_err();
    refused(e, Code::ResourceExhausted, "metadata.size");

    // Hash mismatch.
    let mut m = meta(&small);
    m.sha256 = sha256_hex(b"something else");
    let e = c
        .upload_reader(m, std::io::Cursor::new(small.clone()), |_| {})
        .await
        .unwrap_err();
    refused(e, Code::InvalidArgument, "metadata.sha256");

    // Interrupted: the stream ends before the declared size.
    let m = meta(&small);
    let half = small[..small.len() / 2].to_vec();
    let e = c
        .upload_reader(m, std::io::Cursor::new(half), |_| {})
        .await
        .unwrap_err();
    assert!(
        matches!(e.code(), Some(Code::InvalidArgument | Code::Cancelled)),
        "{e}"
    );

    // Not a log at all.
    let junk = b"this is not a flight log, just some text\n".repeat(10);
    let e = c
        .upload_reader(meta(&junk), std::io::Cursor::new(junk.clone()), |_| {})
        .await
        .unwrap_err();
    assert_eq!(e.code(), Some(Code::InvalidArgument), "{e}");

    for table in ["logs", "blobs"] {
        assert_eq!(server.count(table).await, 0, "{table}");
    }
    let blobs = server.app.config().blob_dir();
    let leftovers: Vec<_> = walk(&blobs);
    assert!(leftovers.is_empty(), "files left behind: {leftovers:?}");

    // And a good upload still works afterwards.
    let ok = c
        .upload_reader(meta(&small), std::io::Cursor::new(small.clone()), |_| {})
        .await
        .unwrap();
    assert!(!ok.already_stored);
    server.stop().await;
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}
