//! End to end through the typed client (gRPC) and over HTTP: upload, list, submit, watch,
//! fetch the model, history, fleet summary, export.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use sysid_client::remote::pb;
use sysid_server::auth::Role;
use sysid_tests::{TestServer, fixture, roll_job, sha256_hex, wait_job};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_real_flight_goes_from_upload_to_versioned_models_over_grpc() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let client = server.client(&token).await;
    let path = fixture("logs/ardupilot/log171.bin");
    let bytes = std::fs::read(&path).unwrap();

    let mut seen = Vec::new();
    let up = client
        .upload_file(&path, "copter-1", |n| seen.push(n))
        .await
        .unwrap();
    assert_eq!(up.sha256, sha256_hex(&bytes));
    assert_eq!(up.bytes, bytes.len() as u64);
    assert!(!up.already_stored);
    assert_eq!(seen.last().copied(), Some(bytes.len() as u64));
    let again = client.upload_file(&path, "copter-1", |_| {}).await.unwrap();
    assert!(again.already_stored);
    assert_eq!(again.log_id, up.log_id);
    assert_eq!(server.count("blobs").await, 1);

    let logs = client
        .list_logs(pb::ListLogsRequest {
            vehicle: "copter-1".into(),
            ..Default::default()
        })
        .await
        .unwrap();
    assert_eq!(logs.logs.len(), 1);
    assert_eq!(logs.logs[0].format, "dataflash");
    let channels = client
        .list_channels(pb::ListChannelsRequest {
            log_id: up.log_id.clone(),
        })
        .await
        .unwrap();
    assert!(channels.channels.iter().any(|c| c.name == "IMU/GyrX"));

    // Two windows of the same flight: versions 1 and 2 of copter-1/roll.
    let mut versions = Vec::new();
    for (start, end) in [(177.0, 215.0), (215.0, 254.0)] {
        let job = client
            .submit_job(roll_job(&up.log_id, "copter-1", start, end))
            .await
            .unwrap();
        let done = wait_job(&client, &job.job_id).await;
        assert_eq!(done.state, pb::JobState::Succeeded as i32, "{done:?}");
        let model = client
            .get_model(pb::GetModelRequest {
                model_id: done.model_id.clone(),
            })
            .await
            .unwrap();
        assert_eq!(model.job_id, job.job_id);
        assert_eq!(model.log_id, up.log_id);
        assert_eq!(model.estimator, "arx");
        let report: serde_json::Value = serde_json::from_str(&model.report_json).unwrap();
        assert_eq!(report["model"]["kind"], "polynomial");
        assert!(
            report["metrics"]["estimation"]["fit_percent"]
                .as_f64()
                .unwrap()
                > 0.0
        );
        assert_eq!(report["data"]["output"], "IMU/GyrX");
        versions.push(model.version);
    }
    assert_eq!(versions, vec![1, 2]);

    let latest = client
        .get_latest_model(pb::GetLatestModelRequest {
            vehicle: "copter-1".into(),
            name: "roll".into(),
            include_series: false,
        })
        .await
        .unwrap();
    assert_eq!(latest.version, 2);
    // By default the latest model's report leaves out the plot series, nothing else.
    let summary: serde_json::Value = serde_json::from_str(&latest.report_json).unwrap();
    assert!(summary.get("series").is_none());
    assert!(summary["metrics"]["estimation"]["fit_percent"].is_number());
    assert!(summary["model"].is_object());
    let whole = client
        .get_latest_model(pb::GetLatestModelRequest {
            vehicle: "copter-1".into(),
            name: "roll".into(),
            include_series: true,
        })
        .await
        .unwrap();
    let whole: serde_json::Value = serde_json::from_str(&whole.report_json).unwrap();
    assert!(
        whole["series"].is_object(),
        "include_series keeps the series"
    );
    let mut stripped = whole.clone();
    stripped.as_object_mut().unwrap().remove("series");
    assert_eq!(stripped, summary);
    let history = client
        .model_history(pb::ModelHistoryRequest {
            vehicle: "copter-1".into(),
            name: "roll".into(),
            parameter: "a1".into(),
        })
        .await
        .unwrap();
    assert_eq!(history.points.len(), 2);
    assert!(
        history
            .points
            .iter()
            .all(|p| p.std.is_some_and(|s| s > 0.0))
    );
    let summary = client
        .fleet_summary(pb::FleetSummaryRequest {
            name: "roll".into(),
        })
        .await
        .unwrap();
    assert_eq!(summary.vehicles.len(), 1);
    assert_eq!(summary.vehicles[0].version, 2);
    let export = client
        .export_model(pb::ExportModelRequest {
            model_id: latest.model_id.clone(),
            format: "json".into(),
            ..Default::default()
        })
        .await
        .unwrap();
    let exported: serde_json::Value = serde_json::from_slice(&export.content).unwrap();
    assert_eq!(exported["model"]["kind"], "polynomial");
    assert_eq!(server.count("models").await, 2);
    assert_eq!(server.count("jobs").await, 2);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_flight_goes_from_upload_to_a_model_over_http() {
    let server = TestServer::start().await;
    let token = server.token("alpha", Role::Write).await;
    let http = server.http();
    let bytes = std::fs::read(fixture("logs/ardupilot/log171.bin")).unwrap();
    let sha = sha256_hex(&bytes);
    let (status, up) = http
        .upload(&token, "copter-1", "log171.bin", bytes.clone(), &sha)
        .await;
    assert_eq!(status, 201, "{up}");
    let log_id = up["log_id"].as_str().unwrap().to_string();
    let (status, again) = http
        .upload(&token, "copter-1", "log171.bin", bytes, &sha)
        .await;
    assert_eq!(status, 200, "{again}");
    assert_eq!(again["already_stored"], true);

    let (status, list) = http.get("/logs?vehicle=copter-1", &token).await;
    assert_eq!(status, 200, "{list}");
    assert_eq!(list["logs"].as_array().unwrap().len(), 1);

    let body = serde_json::json!({
        "log_id": log_id,
        "estimator": "arx",
        "params": {"na": "2", "nb": "3", "nk": "1"},
        "inputs": [sysid_tests::ROLL_MIX],
        "output": "IMU/GyrX",
        "window": {"start": 177.0, "end": 254.0},
        "vehicle": "copter-1",
        "name": "roll",
    });
    let (status, job) = http.post("/jobs", &token, &body).await;
    assert!(status == 200 || status == 201, "{status} {job}");
    assert_eq!(job["state"], "queued");
    let job_id = job["job_id"].as_str().unwrap().to_string();
    // The gRPC watch stream is the event source; HTTP reads the outcome.
    let client = server.client(&token).await;
    let done = wait_job(&client, &job_id).await;
    assert_eq!(done.state, pb::JobState::Succeeded as i32, "{done:?}");
    let (status, job) = http.get(&format!("/jobs/{job_id}"), &token).await;
    assert_eq!(status, 200);
    assert_eq!(job["state"], "succeeded");
    let model_id = job["model_id"].as_str().unwrap().to_string();
    let (status, model) = http.get(&format!("/models/{model_id}"), &token).await;
    assert_eq!(status, 200, "{model}");
    assert_eq!(model["version"], 1);
    let (status, latest) = http
        .get("/models/latest?vehicle=copter-1&name=roll", &token)
        .await;
    assert_eq!(status, 200, "{latest}");
    assert_eq!(latest["model_id"], model_id);
    let (status, history) = http
        .get(
            "/models/history?vehicle=copter-1&name=roll&parameter=a1",
            &token,
        )
        .await;
    assert_eq!(status, 200, "{history}");
    assert_eq!(history["points"].as_array().unwrap().len(), 1);
    let (status, summary) = http.get("/fleet/summary?name=roll", &token).await;
    assert_eq!(status, 200, "{summary}");
    assert_eq!(summary["vehicles"].as_array().unwrap().len(), 1);
    let (status, exported) = http
        .get(&format!("/models/{model_id}/export?format=json"), &token)
        .await;
    assert_eq!(status, 200, "{exported}");
    assert_eq!(exported["model"]["kind"], "polynomial");
    let (status, doc) = http.get("/openapi.json", "").await;
    assert_eq!(status, 200);
    assert!(doc["paths"]["/api/v1/jobs"].is_object());
    server.stop().await;
}
