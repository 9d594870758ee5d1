//! Isolation: every read and write call tried with another fleet's token, a read-only token, a
//! revoked token and no token is refused with the right code, and nothing changes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use futures::future::BoxFuture;
use sysid_client::remote::{Client, ClientError, pb};
use sysid_server::auth::Role;
use sysid_tests::{TestServer, fixture, roll_job, wait_job};
use tonic::Code;

/// Fleet A's objects the calls aim at.
#[derive(Clone)]
struct Ids {
    log: String,
    job: String,
    model: String,
    token: String,
    /// The caller is another fleet: lists must come back empty.
    foreign: bool,
}

type Call = fn(Client, Ids) -> BoxFuture<'static, Result<(), ClientError>>;

/// Whether the call writes (needs write or admin) or only reads, and whether it lists (another
/// fleet sees an empty list rather than NotFound).
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Read,
    List,
    Write,
    Admin,
}

fn calls() -> Vec<(&'static str, Kind, Call)> {
    vec![
        ("GetLog", Kind::Read, |c, ids| {
            Box::pin(async move {
                c.get_log(pb::GetLogRequest { log_id: ids.log })
                    .await
                    .map(drop)
            })
        }),
        ("ListChannels", Kind::Read, |c, ids| {
            Box::pin(async move {
                c.list_channels(pb::ListChannelsRequest { log_id: ids.log })
                    .await
                    .map(drop)
            })
        }),
        ("GetChannelData", Kind::Read, |c, ids| {
            Box::pin(async move {
                c.get_channel_data(pb::GetChannelDataRequest {
                    log_id: ids.log,
                    channel: "IMU/GyrX".into(),
                    window: None,
                    max_points: 100,
                })
                .await
                .map(drop)
            })
        }),
        ("GetJob", Kind::Read, |c, ids| {
            Box::pin(async move {
                c.get_job(pb::GetJobRequest { job_id: ids.job })
                    .await
                    .map(drop)
            })
        }),
        ("GetModel", Kind::Read, |c, ids| {
            Box::pin(async move {
                c.get_model(pb::GetModelRequest {
                    model_id: ids.model,
                })
                .await
                .map(drop)
            })
        }),
        ("GetLatestModel", Kind::Read, |c, _| {
            Box::pin(async move {
                c.get_latest_model(pb::GetLatestModelRequest {
                    vehicle: "copter-1".into(),
                    name: "roll".into(),
                    include_series: false,
                })
                .await
                .map(drop)
            })
        }),
        ("ExportModel", Kind::Read, |c, ids| {
            Box::pin(async move {
                c.export_model(pb::ExportModelRequest {
                    model_id: ids.model,
                    format: "json".into(),
                    ..Default::default()
                })
                .await
                .map(drop)
            })
        }),
        ("GetVehicle", Kind::Read, |c, _| {
            Box::pin(async move {
                c.get_vehicle(pb::GetVehicleRequest {
                    name: "copter-1".into(),
                })
                .await
                .map(drop)
            })
        }),
        ("ListLogs", Kind::List, |c, ids| {
            Box::pin(async move {
                let r = c.list_logs(pb::ListLogsRequest::default()).await?;
                assert!(
                    !ids.foreign || r.logs.is_empty(),
                    "another fleet sees logs: {:?}",
                    r.logs
                );
                Ok(())
            })
        }),
        ("ListJobs", Kind::List, |c, ids| {
            Box::pin(async move {
                let r = c.list_jobs(pb::ListJobsRequest::default()).await?;
                assert!(!ids.foreign || r.jobs.is_empty(), "another fleet sees jobs");
                Ok(())
            })
        }),
        ("ListModels", Kind::List, |c, ids| {
            Box::pin(async move {
                let r = c.list_models(pb::ListModelsRequest::default()).await?;
                assert!(
                    !ids.foreign || r.models.is_empty(),
                    "another fleet sees models"
                );
                Ok(())
            })
        }),
        ("ListVehicles", Kind::List, |c, ids| {
            Box::pin(async move {
                let r = c.list_vehicles(pb::ListVehiclesRequest::default()).await?;
                assert!(
                    !ids.foreign || r.vehicles.is_empty(),
                    "another fleet sees vehicles"
                );
                Ok(())
            })
        }),
        ("FleetSummary", Kind::List, |c, ids| {
            Box::pin(async move {
                match c
                    .fleet_summary(pb::FleetSummaryRequest {
                        name: "roll".into(),
                    })
                    .await
                {
                    Ok(r) => {
                        assert!(
                            !ids.foreign || r.vehicles.is_empty(),
                            "another fleet sees the summary"
                        );
                        Ok(())
                    }
                    // An empty fleet may also answer NotFound for a name it has no model of.
                    Err(e) if e.code() == Some(Code::NotFound) => Ok(()),
                    Err(e) => Err(e),
                }
            })
        }),
        ("ModelHistory", Kind::Read, |c, _| {
            Box::pin(async move {
                c.model_history(pb::ModelHistoryRequest {
                    vehicle: "copter-1".into(),
                    name: "roll".into(),
                    parameter: "a1".into(),
                })
                .await
                .map(drop)
            })
        }),
        ("CompareModels", Kind::Read, |c, ids| {
            Box::pin(async move {
                c.compare_models(pb::CompareModelsRequest {
                    model_a: ids.model.clone(),
                    model_b: ids.model,
                })
                .await
                .map(drop)
            })
        }),
        ("SubmitJob", Kind::Write, |c, ids| {
            Box::pin(async move {
                c.submit_job(roll_job(&ids.log, "copter-1", 177.0, 254.0))
                    .await
                    .map(drop)
            })
        }),
        ("CancelJob", Kind::Write, |c, ids| {
            Box::pin(async move {
                c.cancel_job(pb::CancelJobRequest { job_id: ids.job })
                    .await
                    .map(drop)
            })
        }),
        ("DeleteLog", Kind::Write, |c, ids| {
            Box::pin(async move {
                c.delete_log(pb::DeleteLogRequest { log_id: ids.log })
                    .await
                    .map(drop)
            })
        }),
        ("CreateVehicle", Kind::Write, |c, _| {
            Box::pin(async move {
                c.create_vehicle(pb::CreateVehicleRequest {
                    name: "intruder".into(),
                    config: None,
                })
                .await
                .map(drop)
            })
        }),
        ("UploadLog", Kind::Write, |c, _| {
            Box::pin(async move {
                c.upload_file(
                    &fixture("logs/px4/sample_log_small.ulg"),
                    "copter-1",
                    |_| {},
                )
                .await
                .map(drop)
            })
        }),
        ("CreateToken", Kind::Admin, |c, _| {
            Box::pin(async move {
                c.create_token(pb::CreateTokenRequest {
                    role: "admin".into(),
                    label: "x".into(),
                })
                .await
                .map(drop)
            })
        }),
        ("RevokeToken", Kind::Admin, |c, ids| {
            Box::pin(async move {
                c.revoke_token(pb::RevokeTokenRequest {
                    token_id: ids.token,
                })
                .await
                .map(drop)
            })
        }),
    ]
}

async fn counts(server: &TestServer) -> Vec<i64> {
    let mut out = Vec::new();
    for t in sysid_server::store::TABLES {
        out.push(server.count(t).await);
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_call_with_a_foreign_read_only_revoked_or_missing_token_is_refused_and_changes_nothing()
 {
    let server = TestServer::start().await;
    let admin = server.token("alpha", Role::Admin).await;
    let a = server.client(&admin).await;
    let up = a
        .upload_file(&fixture("logs/ardupilot/log171.bin"), "copter-1", |_| {})
        .await
        .unwrap();
    let job = a
        .submit_job(roll_job(&up.log_id, "copter-1", 177.0, 254.0))
        .await
        .unwrap();
    let done = wait_job(&a, &job.job_id).await;
    assert_eq!(done.state, pb::JobState::Succeeded as i32, "{done:?}");
    let read = a
        .create_token(pb::CreateTokenRequest {
            role: "read".into(),
            label: "viewer".into(),
        })
        .await
        .unwrap();
    let doomed = a
        .create_token(pb::CreateTokenRequest {
            role: "admin".into(),
            label: "leaked".into(),
        })
        .await
        .unwrap();
    a.revoke_token(pb::RevokeTokenRequest {
        token_id: doomed.info.as_ref().unwrap().token_id.clone(),
    })
    .await
    .unwrap();
    let ids = Ids {
        log: up.log_id.clone(),
        job: job.job_id.clone(),
        model: done.model_id.clone(),
        token: read.info.as_ref().unwrap().token_id.clone(),
        foreign: false,
    };
    let other = server.token("bravo", Role::Admin).await;

    let before = counts(&server).await;
    let tokens = [
        ("another fleet's admin token", other.as_str()),
        ("a read-only token", read.token.as_str()),
        ("a revoked token", doomed.token.as_str()),
        ("no token", ""),
    ];
    let mut failures = Vec::new();
    for (who, token) in tokens {
        let client = server.client(token).await;
        for (name, kind, call) in calls() {
            let ids = Ids {
                foreign: who == "another fleet's admin token",
                ..ids.clone()
            };
            let outcome = call(client.clone(), ids).await;
            let expected: Option<Code> = match (who, kind) {
                ("no token", _) | ("a revoked token", _) => Some(Code::Unauthenticated),
                ("a read-only token", Kind::Read | Kind::List) => None,
                ("a read-only token", Kind::Write | Kind::Admin) => Some(Code::PermissionDenied),
                // Another fleet: ids of fleet A do not exist for it; lists are empty; its own
                // writes aimed at A's ids find nothing.
                (_, Kind::List) => None,
                (_, Kind::Read) => Some(Code::NotFound),
                (_, Kind::Write | Kind::Admin) => match name {
                    // Creating things in its own fleet is allowed: checked separately below.
                    "CreateVehicle" | "UploadLog" | "CreateToken" => None,
                    _ => Some(Code::NotFound),
                },
            };
            let got = outcome.as_ref().err().and_then(|e| e.code());
            if got != expected {
                failures.push(format!(
                    "{name} with {who}: expected {expected:?}, got {:?}",
                    outcome.err().map(|e| e.to_string())
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));

    // Fleet B's own writes landed in fleet B only: fleet A's view is unchanged.
    let a_vehicles = a
        .list_vehicles(pb::ListVehiclesRequest::default())
        .await
        .unwrap();
    assert_eq!(a_vehicles.vehicles.len(), 1, "{:?}", a_vehicles.vehicles);
    let a_logs = a.list_logs(pb::ListLogsRequest::default()).await.unwrap();
    assert_eq!(a_logs.logs.len(), 1);
    let a_model = a
        .get_model(pb::GetModelRequest {
            model_id: done.model_id.clone(),
        })
        .await
        .unwrap();
    assert_eq!(a_model.version, 1);
    // Nothing of fleet A changed: only fleet B's own vehicle, log (+ blob) and token are new.
    let after = counts(&server).await;
    let table = |name: &str| {
        sysid_server::store::TABLES
            .iter()
            .position(|t| *t == name)
            .unwrap()
    };
    for (i, t) in sysid_server::store::TABLES.iter().enumerate() {
        let grew = after[i] - before[i];
        let allowed = match *t {
            "vehicles" => 2, // B's `intruder` and B's upload vehicle `copter-1`
            "logs" | "blobs" | "tokens" => 1,
            _ => 0,
        };
        assert!(
            grew <= allowed,
            "table {t} grew by {grew} (allowed {allowed}); before {} after {}",
            before[table(t)],
            after[table(t)]
        );
    }
    let jobs_of_a = a.list_jobs(pb::ListJobsRequest::default()).await.unwrap();
    assert_eq!(jobs_of_a.jobs.len(), 1);
    assert_eq!(
        jobs_of_a.jobs[0].state,
        pb::JobState::Succeeded as i32,
        "a foreign cancel must not touch fleet A's job"
    );
    server.stop().await;
}
