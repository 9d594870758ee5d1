//! The README's first command: `sysid-server demo` loads the bundled real logs and identifies
//! each with the estimators that apply. This runs the same loader on a test server.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use sysid_client::remote::pb;
use sysid_tests::TestServer;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_demo_fleet_identifies_every_bundled_log_with_every_estimator_that_applies() {
    let server = TestServer::start().await;
    let (token, rows) = sysid_server::demo::load(&server.app).await.unwrap();
    let estimators: Vec<&str> = rows.iter().map(|r| r.estimator.as_str()).collect();
    for id in ["arx", "armax", "oe", "freq", "lse", "cia"] {
        assert!(estimators.contains(&id), "{id} missing from {estimators:?}");
    }
    for r in &rows {
        assert_eq!(r.state, "succeeded", "{r:?}");
        assert_eq!(r.version, Some(1), "{r:?}");
    }
    // Every model carries a verdict, and none that simulates worse than the output's mean on
    // its validation window is called good or usable.
    for r in &rows {
        let verdict = r
            .verdict
            .as_deref()
            .unwrap_or_else(|| panic!("no verdict: {r:?}"));
        assert!(
            ["good", "usable", "poor", "useless"].contains(&verdict),
            "{r:?}"
        );
        if r.validation_fit_percent_sim.is_none_or(|f| f < 0.0) {
            assert!(!["good", "usable"].contains(&verdict), "{r:?}");
        }
    }
    // The PX4 sample never takes off, and its verdict says so.
    let px4 = rows.iter().find(|r| r.vehicle == "vtol-px4").unwrap();
    assert_eq!(px4.verdict.as_deref(), Some("useless"), "{px4:?}");
    assert!(
        px4.reasons.iter().any(|c| c == "window_not_airborne"),
        "{px4:?}"
    );
    let table = sysid_server::demo::table(&rows);
    eprintln!("{table}");
    assert!(
        table.contains("copter-171") && table.contains("vtol-px4"),
        "{table}"
    );
    // The printed token works for the API.
    let client = server.client(&token).await;
    let models = client
        .list_models(pb::ListModelsRequest::default())
        .await
        .unwrap();
    assert_eq!(models.models.len(), rows.len());
    // Running it again reuses the stored logs and adds version 2 of every model.
    let (_, again) = sysid_server::demo::load(&server.app).await.unwrap();
    assert!(again.iter().all(|r| r.version == Some(2)), "{again:?}");
    assert_eq!(server.count("blobs").await, 2);
    server.stop().await;
}
