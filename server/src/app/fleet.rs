//! Vehicle and fleet-statistics calls: create, list and get vehicles (with their configuration
//! such as mass, battery and propellers), the fleet summary of one model name (each vehicle's
//! latest parameters, fleet mean and spread, robust outliers) and drift flags.
//!
//! Drift rows are written by the jobs worker with each new model version (a parameter that
//! moved more than 3 combined standard errors from the previous version); this module only
//! reads them.

mod stats;

use std::collections::{BTreeMap, HashMap};

use sqlx::{QueryBuilder, Sqlite};

use super::models::{check_key, page, parameters_of, to_u32, vehicle_id};
use super::{App, now_rfc3339, pb};
use crate::auth::{Principal, Role};
use crate::error::{ApiError, ApiResult, Code};

/// Longest text of a vehicle configuration field (battery, propellers, frame, extra keys and
/// values).
const MAX_TEXT: usize = 256;
/// Most entries of a vehicle configuration's `extra` map.
const MAX_EXTRA: usize = 64;
/// Most drift flags one ListDrift returns (newest first).
const MAX_DRIFTS: i64 = 10_000;
/// At most this many model names are listed in an error message.
const MAX_LISTED: i64 = 40;

/// A vehicle's configuration as stored in `vehicles.config_json`. Every field is optional in
/// the JSON, so a vehicle registered by an upload (`{}`) reads as an empty configuration.
#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
struct StoredConfig {
    #[serde(skip_serializing_if = "Option::is_none")]
    mass_kg: Option<f64>,
    battery: String,
    propellers: String,
    frame: String,
    extra: BTreeMap<String, String>,
}

impl StoredConfig {
    /// Checks a requested configuration; errors name the field (`config.mass_kg`, ...).
    fn from_request(c: pb::VehicleConfig) -> ApiResult<StoredConfig> {
        if let Some(m) = c.mass_kg
            && !(m.is_finite() && m > 0.0)
        {
            return Err(ApiError::invalid(
                "config.mass_kg",
                format!("mass {m} kg must be a positive number of kilograms, or left out"),
            ));
        }
        for (field, text) in [
            ("config.battery", &c.battery),
            ("config.propellers", &c.propellers),
            ("config.frame", &c.frame),
        ] {
            check_text(field, "text", text)?;
        }
        if c.extra.len() > MAX_EXTRA {
            return Err(ApiError::invalid(
                "config.extra",
                format!(
                    "{} extra entries are more than the {MAX_EXTRA} allowed; keep the ones that \
                     matter for comparing vehicles",
                    c.extra.len()
                ),
            ));
        }
        for (k, v) in &c.extra {
            if k.is_empty() {
                return Err(ApiError::invalid(
                    "config.extra",
                    "an extra entry has an empty key; give every entry a name",
                ));
            }
            check_text("config.extra", "key", k)?;
            check_text("config.extra", "value", v)?;
        }
        Ok(StoredConfig {
            mass_kg: c.mass_kg,
            battery: c.battery,
            propellers: c.propellers,
            frame: c.frame,
            extra: c.extra.into_iter().collect(),
        })
    }

    fn parse(vehicle: &str, json: &str) -> ApiResult<StoredConfig> {
        serde_json::from_str(json).map_err(|e| {
            ApiError::internal(format!(
                "the stored configuration of vehicle `{vehicle}` is not valid: {e}"
            ))
        })
    }

    fn into_message(self) -> pb::VehicleConfig {
        pb::VehicleConfig {
            mass_kg: self.mass_kg,
            battery: self.battery,
            propellers: self.propellers,
            frame: self.frame,
            extra: self.extra.into_iter().collect::<HashMap<_, _>>(),
        }
    }
}

/// Refuses configuration text longer than [`MAX_TEXT`] characters.
fn check_text(field: &str, what: &str, text: &str) -> ApiResult<()> {
    let n = text.chars().count();
    if n > MAX_TEXT {
        return Err(ApiError::invalid(
            field,
            format!("a {what} of {n} characters is longer than the {MAX_TEXT} allowed; shorten it"),
        ));
    }
    Ok(())
}

/// A `vehicles` row with its counts.
#[derive(sqlx::FromRow)]
struct VehicleRow {
    name: String,
    config_json: String,
    created_at: String,
    log_count: i64,
    model_count: i64,
}

impl VehicleRow {
    fn into_message(self) -> ApiResult<pb::Vehicle> {
        let config = StoredConfig::parse(&self.name, &self.config_json)?.into_message();
        Ok(pb::Vehicle {
            name: self.name,
            config: Some(config),
            created_at: self.created_at,
            log_count: to_u32(self.log_count),
            model_count: to_u32(self.model_count),
        })
    }
}

/// The columns of [`VehicleRow`] for queries on `vehicles v`.
macro_rules! select_vehicles {
    ($($tail:literal),*) => {
        concat!(
            "SELECT v.name, v.config_json, v.created_at, \
             (SELECT COUNT(*) FROM logs l WHERE l.fleet_id = v.fleet_id AND l.vehicle_id = v.id) \
             AS log_count, \
             (SELECT COUNT(*) FROM models m WHERE m.vehicle_id = v.id) AS model_count \
             FROM vehicles v ",
            $($tail),*
        )
    };
}

/// The latest version of one model name on one vehicle.
#[derive(sqlx::FromRow)]
struct LatestRow {
    id: String,
    vehicle: String,
    version: i64,
    drift: bool,
    report_json: String,
}

/// The verdict and the simulation fit of the window it was judged on (validation when the
/// fit had one), read from a stored report: `("", None)` for reports before verdicts.
fn judged(report_json: &str) -> (String, Option<f64>) {
    let v: serde_json::Value = serde_json::from_str(report_json).unwrap_or_default();
    let verdict = v["quality"]["verdict"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    let m = &v["metrics"];
    let window = if m["validation"].is_object() {
        &m["validation"]
    } else {
        &m["estimation"]
    };
    (verdict, window["fit_percent_sim"].as_f64())
}

/// A `drift` row with its model's vehicle, name and version.
#[derive(sqlx::FromRow)]
struct DriftRow {
    vehicle: String,
    name: String,
    parameter: String,
    model_id: String,
    version: i64,
    previous: f64,
    current: f64,
    sigmas: f64,
}

impl App {
    /// Creates a vehicle of the caller's fleet with its configuration (Write). The mass must
    /// be positive, texts at most 256 characters, `extra` at most 64 entries; a vehicle of the
    /// same name (also one registered by an upload) is `AlreadyExists`.
    pub async fn create_vehicle(
        &self,
        p: &Principal,
        req: pb::CreateVehicleRequest,
    ) -> ApiResult<pb::Vehicle> {
        p.require(Role::Write)?;
        check_vehicle_name(&req.name).map_err(|e| e.with_field("name"))?;
        let config = StoredConfig::from_request(req.config.unwrap_or_default())?;
        let config_json = serde_json::to_string(&config)
            .map_err(|e| ApiError::internal(format!("cannot store a configuration: {e}")))?;
        let created_at = now_rfc3339();
        let done = sqlx::query(
            "INSERT INTO vehicles (fleet_id, name, config_json, created_at) VALUES (?, ?, ?, ?) \
             ON CONFLICT (fleet_id, name) DO NOTHING",
        )
        .bind(p.fleet_id)
        .bind(&req.name)
        .bind(&config_json)
        .bind(&created_at)
        .execute(&self.inner.db)
        .await?;
        if done.rows_affected() == 0 {
            return Err(ApiError {
                code: Code::AlreadyExists,
                message: format!(
                    "vehicle `{}` already exists in fleet `{}` (uploading a log registers its \
                     vehicle); GetVehicle shows it, or choose another name",
                    req.name, p.fleet
                ),
                field: Some("name".into()),
            });
        }
        Ok(pb::Vehicle {
            name: req.name,
            config: Some(config.into_message()),
            created_at,
            log_count: 0,
            model_count: 0,
        })
    }

    /// Vehicles of the caller's fleet by name, with their log and model counts. Pages of
    /// `page.limit` (default 50, at most 1000); pass `next_cursor` as `page.cursor` for the
    /// next page (empty on the last page).
    pub async fn list_vehicles(
        &self,
        p: &Principal,
        req: pb::ListVehiclesRequest,
    ) -> ApiResult<pb::ListVehiclesResponse> {
        p.require(Role::Read)?;
        let limit = page::limit(req.page.as_ref());
        let after = page::decode(req.page.as_ref(), "vehicles", 1)?
            .and_then(|mut parts| parts.pop())
            .unwrap_or_default();
        let mut rows: Vec<VehicleRow> = sqlx::query_as(select_vehicles!(
            "WHERE v.fleet_id = ? AND v.name > ? ORDER BY v.name LIMIT ?"
        ))
        .bind(p.fleet_id)
        .bind(&after)
        .bind(i64::from(limit) + 1)
        .fetch_all(&self.inner.db)
        .await?;
        let more = rows.len() > limit as usize;
        rows.truncate(limit as usize);
        let next_cursor = match (more, rows.last()) {
            (true, Some(last)) => page::encode("vehicles", &[&last.name]),
            _ => String::new(),
        };
        Ok(pb::ListVehiclesResponse {
            vehicles: rows
                .into_iter()
                .map(VehicleRow::into_message)
                .collect::<ApiResult<_>>()?,
            next_cursor,
        })
    }

    /// One vehicle by name; `NotFound` naming `name`.
    pub async fn get_vehicle(
        &self,
        p: &Principal,
        req: pb::GetVehicleRequest,
    ) -> ApiResult<pb::Vehicle> {
        p.require(Role::Read)?;
        check_vehicle_name(&req.name).map_err(|e| e.with_field("name"))?;
        sqlx::query_as::<_, VehicleRow>(select_vehicles!("WHERE v.fleet_id = ? AND v.name = ?"))
            .bind(p.fleet_id)
            .bind(&req.name)
            .fetch_optional(&self.inner.db)
            .await?
            .ok_or_else(|| ApiError::not_found("name", "vehicle", &req.name))?
            .into_message()
    }

    /// Model name `name` across the fleet: each vehicle's latest version with its parameters
    /// and whether that version drifted; per parameter the fleet mean, sample standard
    /// deviation, count and outliers (vehicles more than 3 robust spreads, `MAD * 1.4826` or
    /// the standard deviation when the MAD is 0, from the median; none with fewer than 3
    /// vehicles). Non-finite values are left out of the statistics. `NotFound` naming `name`
    /// when no vehicle has such a model.
    pub async fn fleet_summary(
        &self,
        p: &Principal,
        req: pb::FleetSummaryRequest,
    ) -> ApiResult<pb::FleetSummaryResponse> {
        p.require(Role::Read)?;
        check_key("name", "model name (such as `roll`)", &req.name)?;
        let db = &self.inner.db;
        let latest: Vec<LatestRow> = sqlx::query_as(
            "SELECT m.id, v.name AS vehicle, m.version, m.report_json, \
             EXISTS (SELECT 1 FROM drift d WHERE d.model_id = m.id) AS drift \
             FROM models m JOIN vehicles v ON v.id = m.vehicle_id \
             WHERE m.fleet_id = ? AND m.name = ? AND m.version = \
             (SELECT MAX(m2.version) FROM models m2 \
              WHERE m2.vehicle_id = m.vehicle_id AND m2.name = m.name) \
             ORDER BY v.name",
        )
        .bind(p.fleet_id)
        .bind(&req.name)
        .fetch_all(db)
        .await?;
        if latest.is_empty() {
            let names: Vec<String> = sqlx::query_scalar(
                "SELECT DISTINCT name FROM models WHERE fleet_id = ? ORDER BY name LIMIT ?",
            )
            .bind(p.fleet_id)
            .bind(MAX_LISTED + 1)
            .fetch_all(db)
            .await?;
            let mut listed = names
                .iter()
                .take(MAX_LISTED as usize)
                .map(|n| format!("`{n}`"))
                .collect::<Vec<_>>()
                .join(", ");
            if names.len() > MAX_LISTED as usize {
                listed.push_str(", ...");
            }
            if listed.is_empty() {
                listed = "none yet".into();
            }
            return Err(ApiError {
                code: Code::NotFound,
                message: format!(
                    "no vehicle of fleet `{}` has a model named `{}`; the model names are: \
                     {listed}",
                    p.fleet, req.name
                ),
                field: Some("name".into()),
            });
        }
        let ids: Vec<&str> = latest.iter().map(|r| r.id.as_str()).collect();
        let mut params = parameters_of(db, &ids).await?;
        let vehicles: Vec<pb::VehicleLatest> = latest
            .into_iter()
            .map(|r| {
                let (verdict, fit_percent_sim) = judged(&r.report_json);
                pb::VehicleLatest {
                    parameters: params.remove(&r.id).unwrap_or_default(),
                    vehicle: r.vehicle,
                    model_id: r.id,
                    version: to_u32(r.version),
                    drift: r.drift,
                    verdict,
                    fit_percent_sim,
                }
            })
            .collect();
        // Parameters in the order they first appear, vehicles by name.
        let mut order: Vec<&str> = Vec::new();
        let mut values: HashMap<&str, (Vec<f64>, Vec<&str>)> = HashMap::new();
        for v in &vehicles {
            for prm in v.parameters.iter().filter(|prm| prm.value.is_finite()) {
                let entry = values.entry(prm.name.as_str()).or_insert_with(|| {
                    order.push(prm.name.as_str());
                    (Vec::new(), Vec::new())
                });
                entry.0.push(prm.value);
                entry.1.push(v.vehicle.as_str());
            }
        }
        let mut parameters = Vec::with_capacity(order.len());
        for name in order {
            let Some((xs, who)) = values.get(name) else {
                continue;
            };
            let Some(s) = stats::summarize(xs) else {
                continue;
            };
            parameters.push(pb::ParameterStats {
                name: name.to_string(),
                mean: s.mean,
                std: s.std,
                count: u32::try_from(s.count).unwrap_or(u32::MAX),
                outliers: s.outliers.iter().map(|&i| who[i].to_string()).collect(),
            });
        }
        Ok(pb::FleetSummaryResponse {
            name: req.name,
            vehicles,
            parameters,
        })
    }

    /// Drift flags of the caller's fleet, newest version first (at most 10,000), optionally
    /// only one vehicle's and/or one model name's: each a parameter of a version that moved
    /// more than 3 combined standard errors from the previous version.
    pub async fn list_drift(
        &self,
        p: &Principal,
        req: pb::ListDriftRequest,
    ) -> ApiResult<pb::ListDriftResponse> {
        p.require(Role::Read)?;
        let db = &self.inner.db;
        let vid = if req.vehicle.is_empty() {
            None
        } else {
            Some(vehicle_id(db, p.fleet_id, "vehicle", &req.vehicle).await?)
        };
        if !req.name.is_empty() {
            check_key("name", "model name (such as `roll`)", &req.name)?;
        }
        let mut q: QueryBuilder<Sqlite> = QueryBuilder::new(
            "SELECT v.name AS vehicle, m.name, d.parameter, m.id AS model_id, m.version, \
             d.previous, d.current, d.sigmas \
             FROM drift d JOIN models m ON m.id = d.model_id \
             JOIN vehicles v ON v.id = m.vehicle_id WHERE m.fleet_id = ",
        );
        q.push_bind(p.fleet_id);
        if let Some(vid) = vid {
            q.push(" AND m.vehicle_id = ").push_bind(vid);
        }
        if !req.name.is_empty() {
            q.push(" AND m.name = ").push_bind(req.name.clone());
        }
        q.push(" ORDER BY m.created_at DESC, m.id DESC, d.parameter LIMIT ")
            .push_bind(MAX_DRIFTS);
        let rows: Vec<DriftRow> = q.build_query_as().fetch_all(db).await?;
        Ok(pb::ListDriftResponse {
            drifts: rows
                .into_iter()
                .map(|r| pb::Drift {
                    vehicle: r.vehicle,
                    name: r.name,
                    parameter: r.parameter,
                    model_id: r.model_id,
                    version: to_u32(r.version),
                    previous: r.previous,
                    current: r.current,
                    sigmas: r.sigmas,
                })
                .collect(),
        })
    }

    /// The id of vehicle `name` of fleet `fleet_id`, created (with an empty configuration) if
    /// it does not exist yet: uploading a log for a new vehicle registers it.
    pub async fn ensure_vehicle(&self, fleet_id: i64, name: &str) -> ApiResult<i64> {
        check_vehicle_name(name)?;
        sqlx::query(
            "INSERT INTO vehicles (fleet_id, name, config_json, created_at) VALUES (?, ?, '{}', ?) \
             ON CONFLICT (fleet_id, name) DO NOTHING",
        )
        .bind(fleet_id)
        .bind(name)
        .bind(now_rfc3339())
        .execute(&self.inner.db)
        .await?;
        let id: i64 = sqlx::query_scalar("SELECT id FROM vehicles WHERE fleet_id = ? AND name = ?")
            .bind(fleet_id)
            .bind(name)
            .fetch_one(&self.inner.db)
            .await?;
        Ok(id)
    }
}

/// Vehicle names are 1 to 64 characters of letters, digits, `-`, `_` and `.`: they appear in
/// URLs and file names.
pub fn check_vehicle_name(name: &str) -> ApiResult<()> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(ApiError::invalid(
            "vehicle",
            format!(
                "vehicle name `{}` must be 1 to 64 letters, digits, `-`, `_` or `.`",
                name.chars().take(80).collect::<String>()
            ),
        ))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::app::models::tests::{app, fleet, insert_model};

    fn field(e: &ApiError) -> &str {
        e.field.as_deref().unwrap_or("")
    }

    fn config(mass_kg: Option<f64>) -> pb::VehicleConfig {
        pb::VehicleConfig {
            mass_kg,
            battery: "4S 5000 mAh".into(),
            propellers: "5x4.3x3".into(),
            frame: "X 220".into(),
            extra: HashMap::from([("motor".to_string(), "2306 2450KV".to_string())]),
        }
    }

    async fn create(
        app: &App,
        p: &Principal,
        name: &str,
        c: pb::VehicleConfig,
    ) -> ApiResult<pb::Vehicle> {
        app.create_vehicle(
            p,
            pb::CreateVehicleRequest {
                name: name.into(),
                config: Some(c),
            },
        )
        .await
    }

    async fn drift(
        app: &App,
        model_id: &str,
        previous_model_id: &str,
        parameter: &str,
        sigmas: f64,
    ) {
        sqlx::query(
            "INSERT INTO drift (model_id, parameter, previous_model_id, previous, current, sigmas) \
             VALUES (?, ?, ?, 1.0, 2.0, ?)",
        )
        .bind(model_id)
        .bind(parameter)
        .bind(previous_model_id)
        .bind(sigmas)
        .execute(app.db())
        .await
        .unwrap();
    }

    #[tokio::test]
    async fn a_created_vehicle_keeps_its_configuration_and_its_name_is_taken() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Write).await;
        let made = create(&app, &p, "q1", config(Some(1.25))).await.unwrap();
        let got = app
            .get_vehicle(&p, pb::GetVehicleRequest { name: "q1".into() })
            .await
            .unwrap();
        assert_eq!(got.config, Some(config(Some(1.25))));
        assert_eq!(got, made);
        let e = create(&app, &p, "q1", config(None)).await.unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::AlreadyExists, "name"));
        // A vehicle registered by an upload reads as an empty configuration.
        app.ensure_vehicle(p.fleet_id, "q2").await.unwrap();
        let q2 = app
            .get_vehicle(&p, pb::GetVehicleRequest { name: "q2".into() })
            .await
            .unwrap();
        assert_eq!(q2.config, Some(pb::VehicleConfig::default()));
        let e = create(&app, &p, "q2", config(None)).await.unwrap_err();
        assert_eq!(e.code, Code::AlreadyExists);
        let e = app
            .get_vehicle(&p, pb::GetVehicleRequest { name: "q3".into() })
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "name"));
    }

    #[tokio::test]
    async fn bad_vehicle_fields_are_refused_by_name_and_nothing_is_stored() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Write).await;
        let long = "x".repeat(257);
        let many: HashMap<String, String> =
            (0..65).map(|i| (format!("k{i}"), "v".into())).collect();
        let cases = [
            ("q 1", config(None), "name"),
            ("", config(None), "name"),
            ("q1", config(Some(0.0)), "config.mass_kg"),
            ("q1", config(Some(-2.0)), "config.mass_kg"),
            ("q1", config(Some(f64::NAN)), "config.mass_kg"),
            ("q1", config(Some(f64::INFINITY)), "config.mass_kg"),
            (
                "q1",
                pb::VehicleConfig {
                    battery: long.clone(),
                    ..config(None)
                },
                "config.battery",
            ),
            (
                "q1",
                pb::VehicleConfig {
                    propellers: long.clone(),
                    ..config(None)
                },
                "config.propellers",
            ),
            (
                "q1",
                pb::VehicleConfig {
                    frame: long.clone(),
                    ..config(None)
                },
                "config.frame",
            ),
            (
                "q1",
                pb::VehicleConfig {
                    extra: many,
                    ..config(None)
                },
                "config.extra",
            ),
            (
                "q1",
                pb::VehicleConfig {
                    extra: HashMap::from([("k".into(), long.clone())]),
                    ..config(None)
                },
                "config.extra",
            ),
            (
                "q1",
                pb::VehicleConfig {
                    extra: HashMap::from([(String::new(), "v".into())]),
                    ..config(None)
                },
                "config.extra",
            ),
        ];
        for (name, c, want) in cases {
            let e = create(&app, &p, name, c).await.unwrap_err();
            assert_eq!((e.code, field(&e)), (Code::InvalidArgument, want), "{e}");
        }
        // 256 characters and 64 entries are still fine.
        let ok = pb::VehicleConfig {
            battery: "y".repeat(256),
            extra: (0..64).map(|i| (format!("k{i}"), "v".into())).collect(),
            ..config(Some(0.3))
        };
        create(&app, &p, "q9", ok).await.unwrap();
        let all = app
            .list_vehicles(&p, pb::ListVehiclesRequest::default())
            .await
            .unwrap();
        assert_eq!(all.vehicles.len(), 1);
        let read = Principal {
            role: Role::Read,
            ..p
        };
        let e = create(&app, &read, "q2", config(None)).await.unwrap_err();
        assert_eq!(e.code, Code::PermissionDenied);
    }

    #[tokio::test]
    async fn vehicles_are_listed_by_name_in_pages_with_their_log_and_model_counts() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Write).await;
        for name in ["q3", "q1", "q5", "q2", "q4"] {
            create(&app, &p, name, config(None)).await.unwrap();
        }
        insert_model(&app, &p, "q2", "roll", 1, &[("a1", 1.0, None)], &[]).await;
        insert_model(&app, &p, "q2", "roll", 2, &[("a1", 1.0, None)], &[]).await;
        insert_model(&app, &p, "q2", "pitch", 1, &[("a1", 1.0, None)], &[]).await;
        let vid = app.ensure_vehicle(p.fleet_id, "q2").await.unwrap();
        sqlx::query("INSERT INTO blobs (sha256, bytes, created_at) VALUES ('ab', 3, 'now')")
            .execute(app.db())
            .await
            .unwrap();
        sqlx::query(
            "INSERT INTO logs (id, fleet_id, vehicle_id, sha256, file_name, format, bytes, \
             uploaded_at, start_s, end_s, channel_count) \
             VALUES ('log-a', ?, ?, 'ab', 'f.ulg', 'ulog', 3, 'now', 0, 1, 1)",
        )
        .bind(p.fleet_id)
        .bind(vid)
        .execute(app.db())
        .await
        .unwrap();

        let mut names = Vec::new();
        let mut cursor = String::new();
        let mut pages = 0;
        loop {
            let r = app
                .list_vehicles(
                    &p,
                    pb::ListVehiclesRequest {
                        page: Some(pb::Page { limit: 2, cursor }),
                    },
                )
                .await
                .unwrap();
            pages += 1;
            for v in &r.vehicles {
                names.push(v.name.clone());
                let counts = if v.name == "q2" { (1, 3) } else { (0, 0) };
                assert_eq!((v.log_count, v.model_count), counts, "{}", v.name);
            }
            if r.next_cursor.is_empty() {
                break;
            }
            cursor = r.next_cursor;
        }
        assert_eq!(pages, 3);
        assert_eq!(names, ["q1", "q2", "q3", "q4", "q5"]);
        let e = app
            .list_vehicles(
                &p,
                pb::ListVehiclesRequest {
                    page: Some(pb::Page {
                        limit: 2,
                        cursor: "00".into(),
                    }),
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::InvalidArgument, "page.cursor"));
        // A models cursor is not a vehicles cursor.
        let models_cursor = page::encode("models", &["t", "id"]);
        let e = app
            .list_vehicles(
                &p,
                pb::ListVehiclesRequest {
                    page: Some(pb::Page {
                        limit: 2,
                        cursor: models_cursor,
                    }),
                },
            )
            .await
            .unwrap_err();
        assert_eq!(field(&e), "page.cursor");
    }

    #[tokio::test]
    async fn fleet_summary_of_five_vehicles_gives_mean_spread_and_the_one_outlier() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Read).await;
        // An old version of q1 with a wild a1: only latest versions count.
        let q1_v1 = insert_model(
            &app,
            &p,
            "q1",
            "roll",
            1,
            &[("a1", 50.0, Some(0.1)), ("b1", 10.0, None)],
            &[],
        )
        .await;
        // a1 = 1.0 1.1 0.9 1.05 2.0: mean 6.05 / 5 = 1.21, sample std sqrt(0.802 / 4) =
        // 0.447772263544762; median 1.05, MAD 0.05, spread 1.4826 * 0.05 = 0.07413, band
        // 3 * 0.07413 = 0.2224: only q5 (0.95 from the median) is an outlier.
        // b1 = 10 12 11 13 9: mean 11, std sqrt(10 / 4) = 1.58113883008419; median 11, MAD 1,
        // band 4.4478 > the largest distance 2: no outliers.
        // c1 only on q1 and q2: count 2, mean 3.5, std sqrt(0.5) = 0.707106781186548, and no
        // outliers with fewer than 3 vehicles (sqrt(0.5) is FRAC_1_SQRT_2).
        let rows: [(&str, f64, f64, Option<f64>); 5] = [
            ("q1", 1.0, 10.0, Some(3.0)),
            ("q2", 1.1, 12.0, Some(4.0)),
            ("q3", 0.9, 11.0, None),
            ("q4", 1.05, 13.0, None),
            ("q5", 2.0, 9.0, None),
        ];
        let mut latest = HashMap::new();
        for (vehicle, a1, b1, c1) in rows {
            let mut params = vec![("a1", a1, Some(0.01)), ("b1", b1, None)];
            if let Some(c1) = c1 {
                params.push(("c1", c1, None));
            }
            let version = if vehicle == "q1" { 2 } else { 1 };
            let id = insert_model(&app, &p, vehicle, "roll", version, &params, &[]).await;
            latest.insert(vehicle, id);
        }
        insert_model(&app, &p, "q1", "pitch", 1, &[("a1", 7.0, None)], &[]).await;
        drift(&app, &latest["q1"], &q1_v1, "a1", 4900.0).await;

        let s = app
            .fleet_summary(
                &p,
                pb::FleetSummaryRequest {
                    name: "roll".into(),
                },
            )
            .await
            .unwrap();
        assert_eq!(s.name, "roll");
        let vehicles: Vec<(&str, u32, bool)> = s
            .vehicles
            .iter()
            .map(|v| (v.vehicle.as_str(), v.version, v.drift))
            .collect();
        assert_eq!(
            vehicles,
            [
                ("q1", 2, true),
                ("q2", 1, false),
                ("q3", 1, false),
                ("q4", 1, false),
                ("q5", 1, false)
            ]
        );
        assert_eq!(s.vehicles[0].model_id, latest["q1"]);
        assert_eq!(s.vehicles[0].parameters[0].value, 1.0);
        let names: Vec<&str> = s.parameters.iter().map(|x| x.name.as_str()).collect();
        assert_eq!(names, ["a1", "b1", "c1"]);
        let (a1, b1, c1) = (&s.parameters[0], &s.parameters[1], &s.parameters[2]);
        assert_eq!(a1.count, 5);
        assert!((a1.mean - 1.21).abs() < 1e-12, "{}", a1.mean);
        assert!((a1.std - 0.447_772_263_544_762).abs() < 1e-12, "{}", a1.std);
        assert_eq!(a1.outliers, ["q5"]);
        assert!((b1.mean - 11.0).abs() < 1e-12 && (b1.std - 1.581_138_830_084_19).abs() < 1e-12);
        assert!(b1.outliers.is_empty());
        assert_eq!(c1.count, 2);
        assert!(
            (c1.mean - 3.5).abs() < 1e-12
                && (c1.std - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12
        );
        assert!(c1.outliers.is_empty());

        let e = app
            .fleet_summary(&p, pb::FleetSummaryRequest { name: "yaw".into() })
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "name"));
        assert!(e.message.contains("`pitch`, `roll`"), "{e}");
        let e = app
            .fleet_summary(
                &p,
                pb::FleetSummaryRequest {
                    name: String::new(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::InvalidArgument, "name"));
    }

    #[tokio::test]
    async fn drift_flags_are_listed_newest_first_and_filtered_by_vehicle_and_name() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Read).await;
        let q1_1 = insert_model(&app, &p, "q1", "roll", 1, &[("a1", 1.0, Some(0.1))], &[]).await;
        let q1_2 = insert_model(&app, &p, "q1", "roll", 2, &[("a1", 2.0, Some(0.1))], &[]).await;
        let q2_1 = insert_model(&app, &p, "q2", "pitch", 1, &[("a1", 1.0, Some(0.1))], &[]).await;
        let q2_2 = insert_model(&app, &p, "q2", "pitch", 2, &[("a1", 2.0, Some(0.1))], &[]).await;
        drift(&app, &q1_2, &q1_1, "a1", 7.07).await;
        drift(&app, &q2_2, &q2_1, "a1", 5.0).await;
        drift(&app, &q2_2, &q2_1, "b1", 4.0).await;
        let all = app
            .list_drift(&p, pb::ListDriftRequest::default())
            .await
            .unwrap();
        let got: Vec<(&str, &str, &str, u32)> = all
            .drifts
            .iter()
            .map(|d| {
                (
                    d.vehicle.as_str(),
                    d.name.as_str(),
                    d.parameter.as_str(),
                    d.version,
                )
            })
            .collect();
        assert_eq!(
            got,
            [
                ("q2", "pitch", "a1", 2),
                ("q2", "pitch", "b1", 2),
                ("q1", "roll", "a1", 2)
            ]
        );
        assert_eq!(
            (
                all.drifts[2].previous,
                all.drifts[2].current,
                all.drifts[2].sigmas
            ),
            (1.0, 2.0, 7.07)
        );
        assert_eq!(all.drifts[2].model_id, q1_2);
        let q1 = app
            .list_drift(
                &p,
                pb::ListDriftRequest {
                    vehicle: "q1".into(),
                    ..Default::default()
                },
            )
            .await
            .unwrap();
        assert_eq!(q1.drifts.len(), 1);
        let pitch = app
            .list_drift(
                &p,
                pb::ListDriftRequest {
                    name: "pitch".into(),
                    ..Default::default()
                },
            )
            .await
            .unwrap();
        assert_eq!(pitch.drifts.len(), 2);
        let e = app
            .list_drift(
                &p,
                pb::ListDriftRequest {
                    vehicle: "q7".into(),
                    ..Default::default()
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "vehicle"));
    }

    #[tokio::test]
    async fn another_fleet_sees_none_of_the_vehicles_statistics_or_drift() {
        let (app, _dir) = app().await;
        let a = fleet(&app, "a", Role::Write).await;
        let b = fleet(&app, "b", Role::Write).await;
        create(&app, &a, "q1", config(Some(1.0))).await.unwrap();
        let m1 = insert_model(&app, &a, "q1", "roll", 1, &[("a1", 1.0, Some(0.1))], &[]).await;
        let m2 = insert_model(&app, &a, "q1", "roll", 2, &[("a1", 2.0, Some(0.1))], &[]).await;
        drift(&app, &m2, &m1, "a1", 7.0).await;

        let e = app
            .get_vehicle(&b, pb::GetVehicleRequest { name: "q1".into() })
            .await
            .unwrap_err();
        assert_eq!(e.code, Code::NotFound);
        assert!(
            app.list_vehicles(&b, pb::ListVehiclesRequest::default())
                .await
                .unwrap()
                .vehicles
                .is_empty()
        );
        let e = app
            .fleet_summary(
                &b,
                pb::FleetSummaryRequest {
                    name: "roll".into(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!(e.code, Code::NotFound);
        assert!(!e.message.contains("roll`,"), "{e}");
        assert!(
            app.list_drift(&b, pb::ListDriftRequest::default())
                .await
                .unwrap()
                .drifts
                .is_empty()
        );
        // Names are per fleet: b may have its own q1.
        let own = create(&app, &b, "q1", config(None)).await.unwrap();
        assert_eq!(own.config, Some(config(None)));
        let a_q1 = app
            .get_vehicle(&a, pb::GetVehicleRequest { name: "q1".into() })
            .await
            .unwrap();
        assert_eq!(
            (a_q1.config.unwrap().mass_kg, a_q1.model_count),
            (Some(1.0), 2)
        );
    }
}
