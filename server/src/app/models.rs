//! Model calls: get, latest, list, history, compare, watch, export.
//!
//! Models are written by the jobs worker (one transaction: the `models` row, its
//! `model_parameters`, `model_metrics` and `drift` rows); this module only reads them. Every
//! query is filtered by the caller's fleet, so another fleet's model ids are `NotFound`.

mod cache;
pub(super) mod page;

use std::collections::{BTreeMap, HashMap};

use futures::StreamExt;
use sqlx::{QueryBuilder, Sqlite, SqlitePool};
use tokio_stream::wrappers::BroadcastStream;
use tokio_stream::wrappers::errors::BroadcastStreamRecvError;

use super::fleet::check_vehicle_name;
use super::{ApiStream, App, pb};
use crate::auth::{Principal, Role};
use crate::error::{ApiError, ApiResult, Code};

/// Longest model id or model name accepted in a request (ids are 32 hex digits).
const MAX_KEY_LEN: usize = 256;
/// At most this many parameter names are listed in an error message.
const MAX_LISTED: usize = 40;

/// A `models` row with its vehicle's name.
#[derive(sqlx::FromRow)]
struct ModelRow {
    id: String,
    vehicle: String,
    name: String,
    version: i64,
    estimator: String,
    estimator_version: i64,
    job_id: String,
    log_id: String,
    created_at: String,
    report_json: String,
}

/// A `model_parameters` row.
#[derive(sqlx::FromRow)]
struct ParamRow {
    model_id: String,
    name: String,
    value: f64,
    std: Option<f64>,
}

/// The columns of [`ModelRow`], for queries on `models m JOIN vehicles v`. The `summary` form
/// leaves the report's plot-ready `series` out in SQLite itself (`json_remove` keeps the
/// order and the text of everything else), so those bytes are never read into the process.
macro_rules! select_models {
    (summary, $($tail:literal),*) => {
        select_models!(@ "json_remove(m.report_json, '$.series')", $($tail),*)
    };
    (@ $report:literal, $($tail:literal),*) => {
        concat!(
            "SELECT m.id, v.name AS vehicle, m.name, m.version, m.estimator, \
             m.estimator_version, m.job_id, m.log_id, m.created_at, ",
            $report,
            " AS report_json FROM models m JOIN vehicles v ON v.id = m.vehicle_id ",
            $($tail),*
        )
    };
    ($($tail:literal),*) => {
        select_models!(@ "m.report_json", $($tail),*)
    };
}

/// A database integer as a message's `uint32` (counts and versions are never negative).
pub(super) fn to_u32(v: i64) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}

/// Refuses an empty or absurdly long id or name in `field`.
pub(super) fn check_key(field: &str, what: &str, value: &str) -> ApiResult<()> {
    if value.is_empty() {
        return Err(ApiError::invalid(
            field,
            format!("`{field}` is empty; give the {what}"),
        ));
    }
    if value.chars().count() > MAX_KEY_LEN {
        return Err(ApiError::invalid(
            field,
            format!("`{field}` is longer than {MAX_KEY_LEN} characters; give the {what}"),
        ));
    }
    Ok(())
}

/// The id of vehicle `name` in the fleet, or `NotFound` naming `field`.
pub(super) async fn vehicle_id(
    db: &SqlitePool,
    fleet_id: i64,
    field: &str,
    name: &str,
) -> ApiResult<i64> {
    check_vehicle_name(name).map_err(|e| e.with_field(field))?;
    sqlx::query_scalar("SELECT id FROM vehicles WHERE fleet_id = ? AND name = ?")
        .bind(fleet_id)
        .bind(name)
        .fetch_optional(db)
        .await?
        .ok_or_else(|| ApiError::not_found(field, "vehicle", name))
}

/// The parameters of each of `ids`, in their stored order.
pub(super) async fn parameters_of(
    db: &SqlitePool,
    ids: &[&str],
) -> ApiResult<HashMap<String, Vec<pb::Parameter>>> {
    let mut out: HashMap<String, Vec<pb::Parameter>> = HashMap::new();
    if ids.is_empty() {
        return Ok(out);
    }
    let mut q: QueryBuilder<Sqlite> = QueryBuilder::new(
        "SELECT model_id, name, value, std FROM model_parameters WHERE model_id IN (",
    );
    let mut list = q.separated(", ");
    for id in ids {
        list.push_bind(id.to_string());
    }
    q.push(") ORDER BY model_id, ord");
    let rows: Vec<ParamRow> = q.build_query_as().fetch_all(db).await?;
    for r in rows {
        out.entry(r.model_id).or_default().push(pb::Parameter {
            name: r.name,
            value: r.value,
            std: r.std,
        });
    }
    Ok(out)
}

/// The API messages of `rows`, each with its parameters.
async fn to_models(db: &SqlitePool, rows: Vec<ModelRow>) -> ApiResult<Vec<pb::Model>> {
    let ids: Vec<&str> = rows.iter().map(|r| r.id.as_str()).collect();
    let mut params = parameters_of(db, &ids).await?;
    Ok(rows
        .into_iter()
        .map(|r| {
            let parameters = params.remove(&r.id).unwrap_or_default();
            pb::Model {
                model_id: r.id,
                vehicle: r.vehicle,
                name: r.name,
                version: to_u32(r.version),
                estimator: r.estimator,
                estimator_version: to_u32(r.estimator_version),
                job_id: r.job_id,
                log_id: r.log_id,
                created_at: r.created_at,
                parameters,
                report_json: r.report_json,
            }
        })
        .collect())
}

/// One model's API message.
async fn to_model(db: &SqlitePool, row: ModelRow) -> ApiResult<pb::Model> {
    to_models(db, vec![row])
        .await?
        .pop()
        .ok_or_else(|| ApiError::internal("a model row produced no message"))
}

/// Model `id` of the fleet, or `NotFound` naming `field`.
async fn model_row(db: &SqlitePool, fleet_id: i64, field: &str, id: &str) -> ApiResult<ModelRow> {
    model_row_as(db, fleet_id, field, id, true).await
}

/// [`model_row`], with the report's `series` only when `series` is true.
async fn model_row_as(
    db: &SqlitePool,
    fleet_id: i64,
    field: &str,
    id: &str,
    series: bool,
) -> ApiResult<ModelRow> {
    check_key(field, "model id (see ListModels)", id)?;
    let sql = if series {
        select_models!("WHERE m.fleet_id = ? AND m.id = ?")
    } else {
        select_models!(summary, "WHERE m.fleet_id = ? AND m.id = ?")
    };
    sqlx::query_as::<_, ModelRow>(sql)
        .bind(fleet_id)
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or_else(|| ApiError::not_found(field, "model", id))
}

/// `NotFound` naming `name` when vehicle `vehicle_id` has no model called `name`.
async fn require_model_name(
    db: &SqlitePool,
    vehicle_id: i64,
    vehicle: &str,
    name: &str,
) -> ApiResult<()> {
    let any: Option<i64> =
        sqlx::query_scalar("SELECT 1 FROM models WHERE vehicle_id = ? AND name = ? LIMIT 1")
            .bind(vehicle_id)
            .bind(name)
            .fetch_optional(db)
            .await?;
    match any {
        Some(_) => Ok(()),
        None => Err(ApiError {
            code: Code::NotFound,
            message: format!(
                "vehicle `{vehicle}` has no model named `{name}`; ListModels shows its models"
            ),
            field: Some("name".into()),
        }),
    }
}

/// Both segments' metrics of a model as `{"estimation": {...}, "validation": {...} | null}`.
async fn metrics_of(db: &SqlitePool, model_id: &str) -> ApiResult<serde_json::Value> {
    let rows: Vec<(String, String, f64)> = sqlx::query_as(
        "SELECT segment, key, value FROM model_metrics WHERE model_id = ? ORDER BY segment, key",
    )
    .bind(model_id)
    .fetch_all(db)
    .await?;
    let mut segments: BTreeMap<String, serde_json::Map<String, serde_json::Value>> =
        BTreeMap::new();
    for (segment, key, value) in rows {
        segments
            .entry(segment)
            .or_default()
            .insert(key, serde_json::json!(value));
    }
    let mut take = |s: &str| {
        segments
            .remove(s)
            .map_or(serde_json::Value::Null, serde_json::Value::Object)
    };
    Ok(serde_json::json!({
        "model_id": model_id,
        "estimation": take("estimation"),
        "validation": take("validation"),
    }))
}

/// `|delta| / sqrt(sa^2 + sb^2)` when both uncertainties are known and not both zero.
fn sigmas(delta: f64, sa: Option<f64>, sb: Option<f64>) -> Option<f64> {
    let combined = sa?.hypot(sb?);
    (combined > 0.0 && combined.is_finite()).then(|| delta.abs() / combined)
}

/// The parameter deltas of `b` against `a`: `a`'s parameters in order, then those only `b`
/// has. A parameter one side lacks has NaN as that side's value (JSON `null`), NaN as its
/// delta and no `sigmas`.
fn deltas(a: &[pb::Parameter], b: &[pb::Parameter]) -> Vec<pb::ParameterDelta> {
    let by_name = |ps: &[pb::Parameter]| -> HashMap<String, (f64, Option<f64>)> {
        ps.iter()
            .map(|p| (p.name.clone(), (p.value, p.std)))
            .collect()
    };
    let (in_a, in_b) = (by_name(a), by_name(b));
    let mut out = Vec::with_capacity(a.len() + b.len());
    for p in a {
        out.push(match in_b.get(&p.name) {
            Some(&(vb, sb)) => pb::ParameterDelta {
                name: p.name.clone(),
                a: Some(p.value),
                b: Some(vb),
                delta: Some(vb - p.value),
                sigmas: sigmas(vb - p.value, p.std, sb),
            },
            None => pb::ParameterDelta {
                name: p.name.clone(),
                a: Some(p.value),
                b: None,
                delta: None,
                sigmas: None,
            },
        });
    }
    for p in b.iter().filter(|p| !in_a.contains_key(&p.name)) {
        out.push(pb::ParameterDelta {
            name: p.name.clone(),
            a: None,
            b: Some(p.value),
            delta: None,
            sigmas: None,
        });
    }
    out
}

/// Longest format or domain name echoed back in an error.
const MAX_ECHO: usize = 40;

/// The export format of `ExportModel`: empty means `json`. Errors name `format`.
fn export_format(s: &str) -> ApiResult<sysid_export::Format> {
    if s.is_empty() {
        return Ok(sysid_export::Format::Json);
    }
    sysid_export::Format::parse(s).map_err(|_| {
        ApiError::invalid(
            "format",
            format!(
                "unknown export format `{}`; use json, matlab, python or csv",
                s.chars().take(MAX_ECHO).collect::<String>()
            ),
        )
    })
}

/// The conversion of `ExportModel`: `to` (empty for none) and the target `sample_time`, which
/// only a conversion to discrete time takes. Errors name `to` or `sample_time`.
fn export_conversion(
    to: &str,
    sample_time: Option<f64>,
) -> ApiResult<Option<(sysid_export::Domain, Option<f64>)>> {
    use sysid_export::Domain;
    if let Some(ts) = sample_time
        && !(ts.is_finite() && ts > 0.0)
    {
        return Err(ApiError::invalid(
            "sample_time",
            format!("sample time {ts} must be a positive number of seconds"),
        ));
    }
    let domain = match to {
        "" => None,
        other => Some(Domain::parse(other).map_err(|_| {
            ApiError::invalid(
                "to",
                format!(
                    "unknown conversion `{}`; use continuous or discrete, or leave it empty",
                    other.chars().take(MAX_ECHO).collect::<String>()
                ),
            )
        })?),
    };
    match (domain, sample_time) {
        (None, None) => Ok(None),
        (Some(Domain::Discrete), ts) => Ok(Some((Domain::Discrete, ts))),
        (Some(Domain::Continuous), None) => Ok(Some((Domain::Continuous, None))),
        (_, Some(_)) => Err(ApiError::invalid(
            "sample_time",
            "a sample time applies only to a conversion to discrete time: set `to` to discrete \
             or leave `sample_time` out",
        )),
    }
}

/// An export failure of `sysid-export` on the error table. Its messages speak of the CLI's
/// `--ts`; here that is `sample_time`.
fn export_error(e: sysid_export::ExportError, converting: bool) -> ApiError {
    use sysid_export::ExportError as E;
    let message = e
        .to_string()
        .replace("--ts S", "`sample_time`")
        .replace("--ts", "`sample_time`");
    let field = if converting { "to" } else { "format" };
    match e {
        E::UnknownFormat(_) => ApiError::invalid("format", message),
        E::UnknownDomain(_) => ApiError::invalid("to", message),
        E::BadSampleTime(_) => ApiError::invalid("sample_time", message),
        E::Unsupported(_) | E::NoContinuousEquivalent(_) | E::BadModel(_) | E::Numerical(_) => {
            ApiError {
                code: Code::FailedPrecondition,
                message,
                field: Some(field.into()),
            }
        }
    }
}

/// A file-name-safe version of `s`.
fn file_stem(s: &str) -> String {
    s.chars()
        .take(64)
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Renders a stored model for `ExportModel`. JSON without a conversion is the stored fit
/// report itself (DESIGN.md's `--json` shape of a fit, the most complete record); every other
/// case is `sysid-export`'s file (for JSON: the converted model, its parameters and the
/// conversion notes). MATLAB and Python files are named `<vehicle>_<name>_v<version>` made a
/// valid identifier, so the script runs by its name.
fn render_export(
    row: &ModelRow,
    format: sysid_export::Format,
    conversion: Option<(sysid_export::Domain, Option<f64>)>,
) -> ApiResult<pb::ExportModelResponse> {
    let stem = format!(
        "{}_{}_v{}",
        file_stem(&row.vehicle),
        file_stem(&row.name),
        row.version
    );
    if format == sysid_export::Format::Json && conversion.is_none() {
        return Ok(pb::ExportModelResponse {
            content_type: format.content_type().into(),
            file_name: format!("{stem}.json"),
            content: row.report_json.as_bytes().to_vec(),
        });
    }
    let report: sysid_core::FitReport = serde_json::from_str(&row.report_json).map_err(|e| {
        ApiError::internal(format!(
            "the stored report of model `{}` cannot be read: {e}",
            row.id
        ))
    })?;
    let out = sysid_export::export_as(&report, format, conversion, &stem)
        .map_err(|e| export_error(e, conversion.is_some()))?;
    Ok(pb::ExportModelResponse {
        content_type: out.content_type.into(),
        file_name: out.file_name,
        content: out.content,
    })
}

impl App {
    /// One model by id.
    pub async fn get_model(&self, p: &Principal, req: pb::GetModelRequest) -> ApiResult<pb::Model> {
        p.require(Role::Read)?;
        let db = &self.inner.db;
        let row = model_row(db, p.fleet_id, "model_id", &req.model_id).await?;
        to_model(db, row).await
    }

    /// The highest version of (vehicle, name), its report without the plot-ready `series`
    /// unless `include_series`. `NotFound` names `vehicle` when the fleet has no such vehicle
    /// and `name` when the vehicle has no model of that name.
    pub async fn get_latest_model(
        &self,
        p: &Principal,
        req: pb::GetLatestModelRequest,
    ) -> ApiResult<pb::Model> {
        p.require(Role::Read)?;
        check_vehicle_name(&req.vehicle)?;
        check_key("name", "model name (such as `roll`)", &req.name)?;
        let db = &self.inner.db;
        // The hot path: the latest id from memory (see `memo`) or one indexed lookup (vehicles
        // by (fleet, name), models by (vehicle, name, version)), then the immutable message
        // from the cache. The error path finds out which part is missing.
        let memo = &self.inner.memo;
        if let Some(id) = memo.latest(p.fleet_id, &req.vehicle, &req.name)
            && let Some(m) = cache::get(&id, req.include_series)
        {
            return Ok(pb::Model::clone(&m));
        }
        let generation = memo.read_generation();
        let id: Option<String> = sqlx::query_scalar(
            "SELECT m.id FROM models m JOIN vehicles v ON v.id = m.vehicle_id \
             WHERE v.fleet_id = ? AND v.name = ? AND m.name = ? \
             ORDER BY m.version DESC LIMIT 1",
        )
        .bind(p.fleet_id)
        .bind(&req.vehicle)
        .bind(&req.name)
        .fetch_optional(db)
        .await?;
        let Some(id) = id else {
            let vid = vehicle_id(db, p.fleet_id, "vehicle", &req.vehicle).await?;
            require_model_name(db, vid, &req.vehicle, &req.name).await?;
            return Err(ApiError::internal(
                "the latest model vanished while it was read",
            ));
        };
        if let Some(g) = generation {
            memo.put_latest(g, p.fleet_id, &req.vehicle, &req.name, &id);
        }
        if let Some(m) = cache::get(&id, req.include_series) {
            return Ok(pb::Model::clone(&m));
        }
        let row = model_row_as(db, p.fleet_id, "name", &id, req.include_series).await?;
        let m = to_model(db, row).await?;
        cache::put(std::sync::Arc::new(m.clone()), req.include_series);
        Ok(m)
    }

    /// Models of the caller's fleet, newest first, optionally only one vehicle's and/or one
    /// name's. Pages of `page.limit` (default 50, at most 1000) models; pass `next_cursor` as
    /// `page.cursor` for the next page (empty on the last page). Reports leave out their
    /// plot-ready `series` unless `include_series`.
    pub async fn list_models(
        &self,
        p: &Principal,
        req: pb::ListModelsRequest,
    ) -> ApiResult<pb::ListModelsResponse> {
        p.require(Role::Read)?;
        let db = &self.inner.db;
        let limit = page::limit(req.page.as_ref());
        let after = page::decode(req.page.as_ref(), "models", 2)?;
        let vid = if req.vehicle.is_empty() {
            None
        } else {
            Some(vehicle_id(db, p.fleet_id, "vehicle", &req.vehicle).await?)
        };
        let name = if req.name.is_empty() {
            None
        } else {
            check_key("name", "model name (such as `roll`)", &req.name)?;
            Some(req.name.as_str())
        };
        let mut q: QueryBuilder<Sqlite> = QueryBuilder::new(if req.include_series {
            select_models!("WHERE m.fleet_id = ")
        } else {
            select_models!(summary, "WHERE m.fleet_id = ")
        });
        q.push_bind(p.fleet_id);
        if let Some(vid) = vid {
            q.push(" AND m.vehicle_id = ").push_bind(vid);
        }
        if let Some(name) = name {
            q.push(" AND m.name = ").push_bind(name.to_string());
        }
        if let Some(after) = &after {
            q.push(" AND (m.created_at < ")
                .push_bind(after[0].clone())
                .push(" OR (m.created_at = ")
                .push_bind(after[0].clone())
                .push(" AND m.id < ")
                .push_bind(after[1].clone())
                .push("))");
        }
        q.push(" ORDER BY m.created_at DESC, m.id DESC LIMIT ")
            .push_bind(i64::from(limit) + 1);
        let mut rows: Vec<ModelRow> = q.build_query_as().fetch_all(db).await?;
        let more = rows.len() > limit as usize;
        rows.truncate(limit as usize);
        let next_cursor = match (more, rows.last()) {
            (true, Some(last)) => page::encode("models", &[&last.created_at, &last.id]),
            _ => String::new(),
        };
        Ok(pb::ListModelsResponse {
            models: to_models(db, rows).await?,
            next_cursor,
        })
    }

    /// One parameter across the versions of (vehicle, name), oldest version first, with its
    /// standard error. Versions without the parameter (another model structure) are left out;
    /// a parameter no version has is `InvalidArgument` naming `parameter` and listing the
    /// latest version's parameters.
    pub async fn model_history(
        &self,
        p: &Principal,
        req: pb::ModelHistoryRequest,
    ) -> ApiResult<pb::ModelHistoryResponse> {
        p.require(Role::Read)?;
        check_key("name", "model name (such as `roll`)", &req.name)?;
        check_key("parameter", "parameter name (such as `a1`)", &req.parameter)?;
        let db = &self.inner.db;
        let vid = vehicle_id(db, p.fleet_id, "vehicle", &req.vehicle).await?;
        let rows: Vec<(String, i64, String, f64, Option<f64>)> = sqlx::query_as(
            "SELECT m.id, m.version, m.created_at, mp.value, mp.std \
             FROM models m JOIN model_parameters mp ON mp.model_id = m.id \
             WHERE m.fleet_id = ? AND m.vehicle_id = ? AND m.name = ? AND mp.name = ? \
             ORDER BY m.version",
        )
        .bind(p.fleet_id)
        .bind(vid)
        .bind(&req.name)
        .bind(&req.parameter)
        .fetch_all(db)
        .await?;
        if rows.is_empty() {
            require_model_name(db, vid, &req.vehicle, &req.name).await?;
            let names: Vec<String> = sqlx::query_scalar(
                "SELECT mp.name FROM model_parameters mp WHERE mp.model_id = \
                 (SELECT id FROM models WHERE vehicle_id = ? AND name = ? \
                  ORDER BY version DESC LIMIT 1) ORDER BY mp.ord",
            )
            .bind(vid)
            .bind(&req.name)
            .fetch_all(db)
            .await?;
            let mut listed = names
                .iter()
                .take(MAX_LISTED)
                .map(String::as_str)
                .collect::<Vec<_>>()
                .join(", ");
            if names.len() > MAX_LISTED {
                listed.push_str(", ...");
            }
            return Err(ApiError::invalid(
                "parameter",
                format!(
                    "no version of model `{}` of vehicle `{}` has a parameter `{}`; its \
                     parameters are: {listed}",
                    req.name,
                    req.vehicle,
                    req.parameter.chars().take(80).collect::<String>()
                ),
            ));
        }
        let points = rows
            .into_iter()
            .map(
                |(model_id, version, created_at, value, std)| pb::HistoryPoint {
                    model_id,
                    version: to_u32(version),
                    created_at,
                    value,
                    std,
                },
            )
            .collect();
        Ok(pb::ModelHistoryResponse { points })
    }

    /// Parameter deltas `b - a` in units of their combined uncertainty
    /// (`sigmas = |delta| / sqrt(std_a^2 + std_b^2)`, absent when either std is unknown), and
    /// both models' metrics as `metrics_json = {"a": {...}, "b": {...}}`. A parameter only one
    /// model has is listed with NaN (JSON `null`) for the other side and the delta.
    pub async fn compare_models(
        &self,
        p: &Principal,
        req: pb::CompareModelsRequest,
    ) -> ApiResult<pb::CompareModelsResponse> {
        p.require(Role::Read)?;
        let db = &self.inner.db;
        let a = model_row(db, p.fleet_id, "model_a", &req.model_a).await?;
        let b = model_row(db, p.fleet_id, "model_b", &req.model_b).await?;
        let metrics = serde_json::json!({
            "a": metrics_of(db, &a.id).await?,
            "b": metrics_of(db, &b.id).await?,
        });
        let mut models = to_models(db, vec![a, b]).await?.into_iter();
        let (Some(a), Some(b)) = (models.next(), models.next()) else {
            return Err(ApiError::internal("two model rows produced fewer messages"));
        };
        Ok(pb::CompareModelsResponse {
            parameters: deltas(&a.parameters, &b.parameters),
            metrics_json: metrics.to_string(),
        })
    }

    /// New versions of the caller's fleet, optionally only one vehicle's and/or one name's,
    /// from the moment of the call. A subscriber that falls behind misses the versions it was
    /// too slow for (logged) and goes on with the next; the stream ends only with the server.
    pub async fn watch_models(
        &self,
        p: &Principal,
        req: pb::WatchModelsRequest,
    ) -> ApiResult<ApiStream<pb::Model>> {
        p.require(Role::Read)?;
        if !req.vehicle.is_empty() {
            check_vehicle_name(&req.vehicle)?;
        }
        if !req.name.is_empty() {
            check_key("name", "model name (such as `roll`)", &req.name)?;
        }
        let fleet_id = p.fleet_id;
        let rx = self.inner.model_events.subscribe();
        let stream = BroadcastStream::new(rx).filter_map(move |item| {
            let out = match item {
                Ok(ev) => {
                    let m = ev.model;
                    let keep = ev.fleet_id == fleet_id
                        && (req.vehicle.is_empty() || m.vehicle == req.vehicle)
                        && (req.name.is_empty() || m.name == req.name);
                    keep.then_some(Ok(m))
                }
                Err(BroadcastStreamRecvError::Lagged(n)) => {
                    tracing::warn!(fleet_id, missed = n, "WatchModels subscriber fell behind");
                    None
                }
            };
            futures::future::ready(out)
        });
        Ok(stream.boxed())
    }

    /// A model in an exchange format: `json` (the default), `matlab`, `python` or `csv`,
    /// optionally converted `to` continuous or discrete time (at `sample_time` when given,
    /// else the model's own). JSON without a conversion is the stored fit report; everything
    /// else comes from `sysid-export`. Bad names are `InvalidArgument` naming `format`, `to`
    /// or `sample_time`; a model that cannot be exported or converted as asked (a measured
    /// frequency response has no coefficients) is `FailedPrecondition` naming `to` or
    /// `format`.
    pub async fn export_model(
        &self,
        p: &Principal,
        req: pb::ExportModelRequest,
    ) -> ApiResult<pb::ExportModelResponse> {
        p.require(Role::Read)?;
        let format = export_format(&req.format)?;
        let conversion = export_conversion(&req.to, req.sample_time)?;
        let row = model_row(&self.inner.db, p.fleet_id, "model_id", &req.model_id).await?;
        // Conversions (matrix logarithms, frequency grids) are short but CPU-bound: keep them
        // off the async runtime's threads.
        tokio::task::spawn_blocking(move || render_export(&row, format, conversion))
            .await
            .map_err(|e| ApiError::internal(format!("the export task failed: {e}")))?
    }

    /// The stored model `model_id` of fleet `fleet_id` as the API message (the jobs worker
    /// calls this after committing a model, to broadcast it).
    pub async fn model_by_id(&self, fleet_id: i64, model_id: &str) -> ApiResult<pb::Model> {
        let db = &self.inner.db;
        let row = model_row(db, fleet_id, "model_id", model_id).await?;
        to_model(db, row).await
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(super) mod tests {
    use std::sync::atomic::{AtomicU32, Ordering};

    use super::*;
    use crate::app::{ModelEvent, new_id, now_rfc3339};
    use crate::config::Config;

    /// A GetLatestModel request without series.
    fn latest_req(vehicle: &str, name: &str) -> pb::GetLatestModelRequest {
        pb::GetLatestModelRequest {
            vehicle: vehicle.into(),
            name: name.into(),
            include_series: false,
        }
    }

    /// An app on a fresh data directory (kept alive by the returned guard).
    pub(crate) async fn app() -> (App, tempfile::TempDir) {
        let dir = tempfile::tempdir().unwrap();
        let app = App::open(Config {
            data_dir: dir.path().into(),
            ..Config::default()
        })
        .await
        .unwrap();
        (app, dir)
    }

    /// A new fleet `name` and a principal of it with `role`.
    pub(crate) async fn fleet(app: &App, name: &str, role: Role) -> Principal {
        let fleet_id: i64 =
            sqlx::query_scalar("INSERT INTO fleets (name, created_at) VALUES (?, ?) RETURNING id")
                .bind(name)
                .bind(now_rfc3339())
                .fetch_one(app.db())
                .await
                .unwrap();
        Principal {
            fleet_id,
            fleet: name.into(),
            role,
            token_id: format!("token-{name}"),
        }
    }

    /// Distinct, increasing creation times, so "newest first" is deterministic.
    static CLOCK: AtomicU32 = AtomicU32::new(0);

    /// Inserts what the jobs worker writes for one successful job: a job row, the model
    /// (version `version` of (vehicle, name)), its parameters `(name, value, std)` and
    /// estimation metrics `(key, value)`. Returns the model id.
    pub(crate) async fn insert_model(
        app: &App,
        p: &Principal,
        vehicle: &str,
        name: &str,
        version: i64,
        params: &[(&str, f64, Option<f64>)],
        metrics: &[(&str, f64)],
    ) -> String {
        let db = app.db();
        let vid = app.ensure_vehicle(p.fleet_id, vehicle).await.unwrap();
        let tick = CLOCK.fetch_add(1, Ordering::SeqCst);
        let created_at = format!(
            "2026-12-13T{:02}:{:02}:{:02}.000Z",
            tick / 3600,
            tick / 60 % 60,
            tick % 60
        );
        let job_id = new_id();
        sqlx::query(
            "INSERT INTO jobs (id, seq, fleet_id, vehicle_id, log_id, name, estimator, \
             request_json, state, max_attempts, created_at, updated_at) \
             VALUES (?, (SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs), ?, ?, 'log-1', ?, 'arx', \
             '{}', 'succeeded', 3, ?, ?)",
        )
        .bind(&job_id)
        .bind(p.fleet_id)
        .bind(vid)
        .bind(name)
        .bind(&created_at)
        .bind(&created_at)
        .execute(db)
        .await
        .unwrap();
        let model_id = new_id();
        let report = serde_json::json!({
            "estimator": "arx", "estimator_version": 1,
            "parameters": params.iter().map(|(n, v, s)| serde_json::json!({"name": n, "value": v, "std": s})).collect::<Vec<_>>(),
        });
        sqlx::query(
            "INSERT INTO models (id, fleet_id, vehicle_id, name, version, job_id, log_id, \
             estimator, estimator_version, params_json, window_json, validation_json, \
             report_json, created_at) \
             VALUES (?, ?, ?, ?, ?, ?, 'log-1', 'arx', 1, '{}', '{}', 'null', ?, ?)",
        )
        .bind(&model_id)
        .bind(p.fleet_id)
        .bind(vid)
        .bind(name)
        .bind(version)
        .bind(&job_id)
        .bind(report.to_string())
        .bind(&created_at)
        .execute(db)
        .await
        .unwrap();
        for (ord, (pname, value, std)) in params.iter().enumerate() {
            sqlx::query(
                "INSERT INTO model_parameters (model_id, ord, name, value, std) \
                 VALUES (?, ?, ?, ?, ?)",
            )
            .bind(&model_id)
            .bind(ord as i64)
            .bind(*pname)
            .bind(*value)
            .bind(*std)
            .execute(db)
            .await
            .unwrap();
        }
        for (key, value) in metrics {
            sqlx::query(
                "INSERT INTO model_metrics (model_id, segment, key, value) \
                 VALUES (?, 'estimation', ?, ?)",
            )
            .bind(&model_id)
            .bind(*key)
            .bind(*value)
            .execute(db)
            .await
            .unwrap();
        }
        sqlx::query("UPDATE jobs SET model_id = ? WHERE id = ?")
            .bind(&model_id)
            .bind(&job_id)
            .execute(db)
            .await
            .unwrap();
        model_id
    }

    fn field(e: &ApiError) -> &str {
        e.field.as_deref().unwrap_or("")
    }

    #[tokio::test]
    async fn get_and_latest_return_the_stored_model_with_its_parameters_in_order() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Read).await;
        let v1 = insert_model(
            &app,
            &p,
            "q1",
            "roll",
            1,
            &[("a1", -0.9, Some(0.01)), ("b1", 0.2, None)],
            &[],
        )
        .await;
        let v2 = insert_model(
            &app,
            &p,
            "q1",
            "roll",
            2,
            &[("a1", -0.8, Some(0.02)), ("b1", 0.3, None)],
            &[],
        )
        .await;
        insert_model(&app, &p, "q1", "pitch", 7, &[("a1", 0.5, None)], &[]).await;

        let m = app
            .get_model(
                &p,
                pb::GetModelRequest {
                    model_id: v1.clone(),
                },
            )
            .await
            .unwrap();
        assert_eq!(
            (m.vehicle.as_str(), m.name.as_str(), m.version),
            ("q1", "roll", 1)
        );
        assert_eq!(m.estimator, "arx");
        assert_eq!(m.parameters.len(), 2);
        assert_eq!(
            (
                m.parameters[0].name.as_str(),
                m.parameters[0].value,
                m.parameters[0].std
            ),
            ("a1", -0.9, Some(0.01))
        );
        assert_eq!(
            (m.parameters[1].name.as_str(), m.parameters[1].std),
            ("b1", None)
        );
        let report: serde_json::Value = serde_json::from_str(&m.report_json).unwrap();
        assert_eq!(report["estimator"], "arx");
        assert_eq!(app.model_by_id(p.fleet_id, &v1).await.unwrap(), m);

        let latest = app
            .get_latest_model(&p, latest_req("q1", "roll"))
            .await
            .unwrap();
        assert_eq!((latest.model_id.as_str(), latest.version), (v2.as_str(), 2));
        assert_eq!(latest.parameters[0].value, -0.8);

        let e = app
            .get_latest_model(&p, latest_req("q9", "roll"))
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "vehicle"));
        let e = app
            .get_latest_model(&p, latest_req("q1", "yaw"))
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "name"));
        let e = app
            .get_latest_model(&p, latest_req("q 1", "roll"))
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::InvalidArgument, "vehicle"));
        let e = app
            .get_latest_model(&p, latest_req("q1", ""))
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::InvalidArgument, "name"));
        let e = app
            .get_model(
                &p,
                pb::GetModelRequest {
                    model_id: "nope".into(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "model_id"));
    }

    #[tokio::test]
    async fn list_pages_newest_first_with_filters_and_refuses_a_bad_cursor() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Read).await;
        let mut ids = Vec::new();
        for v in 1..=5 {
            ids.push(insert_model(&app, &p, "q1", "roll", v, &[("a1", v as f64, None)], &[]).await);
            insert_model(&app, &p, "q2", "roll", v, &[("a1", 0.0, None)], &[]).await;
        }
        insert_model(&app, &p, "q1", "pitch", 1, &[("a1", 0.0, None)], &[]).await;

        let all = app
            .list_models(&p, pb::ListModelsRequest::default())
            .await
            .unwrap();
        assert_eq!(all.models.len(), 11);
        assert!(all.next_cursor.is_empty());
        assert_eq!(
            (all.models[0].name.as_str(), all.models[0].vehicle.as_str()),
            ("pitch", "q1")
        );

        // q1/roll in pages of 2: versions 5 4 | 3 2 | 1, newest first.
        let mut seen = Vec::new();
        let mut cursor = String::new();
        let mut pages = 0;
        loop {
            let r = app
                .list_models(
                    &p,
                    pb::ListModelsRequest {
                        vehicle: "q1".into(),
                        name: "roll".into(),
                        page: Some(pb::Page {
                            limit: 2,
                            cursor: cursor.clone(),
                        }),
                        include_series: false,
                    },
                )
                .await
                .unwrap();
            pages += 1;
            seen.extend(r.models.iter().map(|m| (m.version, m.model_id.clone())));
            if r.next_cursor.is_empty() {
                break;
            }
            cursor = r.next_cursor;
        }
        assert_eq!(pages, 3);
        let versions: Vec<u32> = seen.iter().map(|s| s.0).collect();
        assert_eq!(versions, [5, 4, 3, 2, 1]);
        assert_eq!(seen[4].1, ids[0]);

        let by_name = app
            .list_models(
                &p,
                pb::ListModelsRequest {
                    name: "pitch".into(),
                    ..Default::default()
                },
            )
            .await
            .unwrap();
        assert_eq!(by_name.models.len(), 1);

        let e = app
            .list_models(
                &p,
                pb::ListModelsRequest {
                    page: Some(pb::Page {
                        limit: 2,
                        cursor: "not-a-cursor".into(),
                    }),
                    ..Default::default()
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::InvalidArgument, "page.cursor"));
        let e = app
            .list_models(
                &p,
                pb::ListModelsRequest {
                    vehicle: "q7".into(),
                    ..Default::default()
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "vehicle"));
    }

    #[tokio::test]
    async fn history_follows_one_parameter_by_version_with_its_std() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Read).await;
        // Inserted out of order: the history is ordered by version, not by insertion.
        insert_model(
            &app,
            &p,
            "q1",
            "roll",
            2,
            &[("a1", -0.85, Some(0.02)), ("b1", 0.1, None)],
            &[],
        )
        .await;
        insert_model(
            &app,
            &p,
            "q1",
            "roll",
            1,
            &[("a1", -0.9, Some(0.01)), ("b1", 0.1, None)],
            &[],
        )
        .await;
        insert_model(&app, &p, "q1", "roll", 3, &[("b1", 0.2, None)], &[]).await;
        insert_model(
            &app,
            &p,
            "q1",
            "roll",
            4,
            &[("a1", -0.7, None), ("b1", 0.2, None)],
            &[],
        )
        .await;
        let req = |parameter: &str| pb::ModelHistoryRequest {
            vehicle: "q1".into(),
            name: "roll".into(),
            parameter: parameter.into(),
        };
        let h = app.model_history(&p, req("a1")).await.unwrap();
        let got: Vec<(u32, f64, Option<f64>)> = h
            .points
            .iter()
            .map(|x| (x.version, x.value, x.std))
            .collect();
        assert_eq!(
            got,
            [
                (1, -0.9, Some(0.01)),
                (2, -0.85, Some(0.02)),
                (4, -0.7, None)
            ]
        );

        let e = app.model_history(&p, req("c1")).await.unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::InvalidArgument, "parameter"));
        assert!(e.message.contains("a1, b1"), "{e}");
        let e = app
            .model_history(
                &p,
                pb::ModelHistoryRequest {
                    name: "yaw".into(),
                    ..req("a1")
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "name"));
        let e = app.model_history(&p, req("")).await.unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::InvalidArgument, "parameter"));
    }

    #[tokio::test]
    async fn compare_states_deltas_in_combined_sigmas_and_lists_one_sided_parameters() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Read).await;
        let a = insert_model(
            &app,
            &p,
            "q1",
            "roll",
            1,
            &[
                ("a1", 1.0, Some(0.3)),
                ("b1", 2.0, None),
                ("c1", 5.0, Some(1.0)),
            ],
            &[("r2", 0.9), ("fit_percent", 80.0)],
        )
        .await;
        let b = insert_model(
            &app,
            &p,
            "q1",
            "roll",
            2,
            &[
                ("a1", 0.5, Some(0.4)),
                ("b1", 2.5, Some(0.1)),
                ("d1", 7.0, Some(1.0)),
            ],
            &[("r2", 0.95)],
        )
        .await;
        let r = app
            .compare_models(
                &p,
                pb::CompareModelsRequest {
                    model_a: a.clone(),
                    model_b: b.clone(),
                },
            )
            .await
            .unwrap();
        let names: Vec<&str> = r.parameters.iter().map(|d| d.name.as_str()).collect();
        assert_eq!(names, ["a1", "b1", "c1", "d1"]);
        // a1: delta = 0.5 - 1.0 = -0.5; combined std = sqrt(0.3^2 + 0.4^2) = 0.5; sigmas = 1.0.
        let a1 = &r.parameters[0];
        assert_eq!((a1.a, a1.b), (Some(1.0), Some(0.5)));
        assert!((a1.delta.unwrap() + 0.5).abs() < 1e-12);
        assert!((a1.sigmas.unwrap() - 1.0).abs() < 1e-12);
        // b1: delta = 0.5 but a has no std, so no sigmas.
        assert!((r.parameters[1].delta.unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(r.parameters[1].sigmas, None);
        // c1 only in a, d1 only in b: the missing side, the delta and sigmas are absent.
        let c1 = &r.parameters[2];
        assert_eq!(
            (c1.a, c1.b, c1.delta, c1.sigmas),
            (Some(5.0), None, None, None)
        );
        let d1 = &r.parameters[3];
        assert_eq!(
            (d1.a, d1.b, d1.delta, d1.sigmas),
            (None, Some(7.0), None, None)
        );
        // Over HTTP/JSON the absent side is null, not NaN.
        let json = serde_json::to_value(c1).unwrap();
        assert!(json["b"].is_null() && json["a"] == 5.0, "{json}");

        let m: serde_json::Value = serde_json::from_str(&r.metrics_json).unwrap();
        assert_eq!(m["a"]["model_id"], a.as_str());
        assert_eq!(m["a"]["estimation"]["fit_percent"], 80.0);
        assert_eq!(m["b"]["estimation"]["r2"], 0.95);
        assert!(m["b"]["validation"].is_null());

        let e = app
            .compare_models(
                &p,
                pb::CompareModelsRequest {
                    model_a: a,
                    model_b: "missing".into(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "model_b"));
        let e = app
            .compare_models(
                &p,
                pb::CompareModelsRequest {
                    model_a: String::new(),
                    model_b: b,
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::InvalidArgument, "model_a"));
    }

    #[test]
    fn sigmas_are_the_delta_over_the_root_sum_of_squares_of_the_stds() {
        // 3-4-5 triangle: |1.0| / sqrt(0.6^2 + 0.8^2) = 1.0 / 1.0.
        assert!((sigmas(-1.0, Some(0.6), Some(0.8)).unwrap() - 1.0).abs() < 1e-12);
        // |0.26| / sqrt(0.05^2 + 0.12^2) = 0.26 / 0.13 = 2.
        assert!((sigmas(0.26, Some(0.05), Some(0.12)).unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(sigmas(1.0, Some(0.0), Some(0.0)), None);
        assert_eq!(sigmas(1.0, None, Some(0.1)), None);
    }

    #[tokio::test]
    async fn another_fleet_sees_none_of_the_models() {
        let (app, _dir) = app().await;
        let a = fleet(&app, "a", Role::Admin).await;
        let b = fleet(&app, "b", Role::Admin).await;
        let id = insert_model(&app, &a, "q1", "roll", 1, &[("a1", 1.0, Some(0.1))], &[]).await;
        let e = app
            .get_model(
                &b,
                pb::GetModelRequest {
                    model_id: id.clone(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "model_id"));
        let e = app
            .get_latest_model(&b, latest_req("q1", "roll"))
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "vehicle"));
        assert!(
            app.list_models(&b, pb::ListModelsRequest::default())
                .await
                .unwrap()
                .models
                .is_empty()
        );
        let e = app
            .model_history(
                &b,
                pb::ModelHistoryRequest {
                    vehicle: "q1".into(),
                    name: "roll".into(),
                    parameter: "a1".into(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!(e.code, Code::NotFound);
        let own = insert_model(&app, &b, "q1", "roll", 1, &[("a1", 1.0, Some(0.1))], &[]).await;
        let e = app
            .compare_models(
                &b,
                pb::CompareModelsRequest {
                    model_a: own,
                    model_b: id.clone(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!((e.code, field(&e)), (Code::NotFound, "model_b"));
        let e = app
            .export_model(
                &b,
                pb::ExportModelRequest {
                    model_id: id.clone(),
                    format: "json".into(),
                    ..Default::default()
                },
            )
            .await
            .unwrap_err();
        assert_eq!(e.code, Code::NotFound);
        assert!(app.model_by_id(b.fleet_id, &id).await.is_err());
    }

    async fn next(s: &mut ApiStream<pb::Model>) -> String {
        let m = tokio::time::timeout(std::time::Duration::from_secs(5), s.next());
        m.await.unwrap().unwrap().unwrap().model_id
    }

    #[tokio::test]
    async fn watch_delivers_the_fleets_new_versions_and_filters_the_rest() {
        use tokio::time::{Duration, timeout};
        let (app, _dir) = app().await;
        let a = fleet(&app, "a", Role::Read).await;
        let b = fleet(&app, "b", Role::Read).await;
        let mut all = app
            .watch_models(&a, pb::WatchModelsRequest::default())
            .await
            .unwrap();
        let mut pitch = app
            .watch_models(
                &a,
                pb::WatchModelsRequest {
                    vehicle: "q1".into(),
                    name: "pitch".into(),
                },
            )
            .await
            .unwrap();
        let model = |vehicle: &str, name: &str, id: &str| pb::Model {
            model_id: id.into(),
            vehicle: vehicle.into(),
            name: name.into(),
            version: 1,
            ..Default::default()
        };
        let send = |fleet_id, m| {
            app.inner
                .model_events
                .send(ModelEvent { fleet_id, model: m })
                .unwrap();
        };
        send(b.fleet_id, model("q1", "pitch", "other-fleet"));
        send(a.fleet_id, model("q1", "roll", "roll-1"));
        send(a.fleet_id, model("q2", "pitch", "pitch-q2"));
        send(a.fleet_id, model("q1", "pitch", "pitch-q1"));
        assert_eq!(next(&mut all).await, "roll-1");
        assert_eq!(next(&mut all).await, "pitch-q2");
        assert_eq!(next(&mut all).await, "pitch-q1");
        assert_eq!(next(&mut pitch).await, "pitch-q1");
        assert!(
            timeout(Duration::from_millis(50), pitch.next())
                .await
                .is_err()
        );
    }

    #[tokio::test]
    async fn watch_keeps_going_after_a_subscriber_falls_behind() {
        use tokio::time::{Duration, timeout};
        let (app, _dir) = app().await;
        let a = fleet(&app, "a", Role::Read).await;
        let mut s = app
            .watch_models(&a, pb::WatchModelsRequest::default())
            .await
            .unwrap();
        // The channel holds 1024 events: 1100 without reading overflow it.
        for i in 0..1100 {
            let m = pb::Model {
                model_id: format!("m{i}"),
                ..Default::default()
            };
            app.inner
                .model_events
                .send(ModelEvent {
                    fleet_id: a.fleet_id,
                    model: m,
                })
                .unwrap();
        }
        let first = timeout(Duration::from_secs(5), s.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        assert_eq!(first.model_id, "m76");
        let m = pb::Model {
            model_id: "after".into(),
            ..Default::default()
        };
        app.inner
            .model_events
            .send(ModelEvent {
                fleet_id: a.fleet_id,
                model: m,
            })
            .unwrap();
        let mut last = first.model_id;
        while last != "after" {
            last = timeout(Duration::from_secs(5), s.next())
                .await
                .unwrap()
                .unwrap()
                .unwrap()
                .model_id;
        }
    }

    /// A real fit report: ARX(2, 2, 3) on the bundled dryer record (DaISy 96-006).
    fn dryer_report() -> sysid_core::FitReport {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/fixtures/datasets/daisy/dryer.dat"
        );
        let opts = sysid_core::DecodeOptions {
            columns: Some(vec!["u".into(), "y".into()]),
            sample_time: Some(0.08),
            ..Default::default()
        };
        let log = sysid_plugins::decode_file(std::path::Path::new(path), None, &opts).unwrap();
        let req = sysid_plugins::FitRequest {
            method: "arx".into(),
            params: sysid_core::RawParams::new()
                .with("na", "2")
                .with("nb", "2")
                .with("nk", "3"),
            spec: sysid_core::DatasetSpec::new(vec!["u".into()], "y".into()),
            validation: None,
            mode: None,
            trim_unsafe: false,
        };
        sysid_plugins::fit(&log, &req, &sysid_core::FitContext::with_seed(0)).unwrap()
    }

    #[tokio::test]
    async fn export_gives_the_report_as_json_and_the_other_formats_from_sysid_export() {
        let (app, _dir) = app().await;
        let p = fleet(&app, "a", Role::Read).await;
        let id = insert_model(
            &app,
            &p,
            "copter-7",
            "roll",
            3,
            &[("a1", 1.0, Some(0.1))],
            &[],
        )
        .await;
        let report = serde_json::to_string(&dryer_report()).unwrap();
        sqlx::query("UPDATE models SET report_json = ? WHERE id = ?")
            .bind(&report)
            .bind(&id)
            .execute(app.db())
            .await
            .unwrap();
        let req = |format: &str| pb::ExportModelRequest {
            model_id: id.clone(),
            format: format.into(),
            ..Default::default()
        };
        let out = app.export_model(&p, req("json")).await.unwrap();
        assert_eq!(out.content_type, "application/json");
        assert_eq!(out.file_name, "copter-7_roll_v3.json");
        assert_eq!(out.content, report.as_bytes());
        assert_eq!(
            app.export_model(&p, req("")).await.unwrap().content,
            out.content
        );

        // Scripts are named so that they run by their name (a valid identifier).
        let m = app.export_model(&p, req("matlab")).await.unwrap();
        assert_eq!(m.file_name, "copter_7_roll_v3.m");
        assert!(String::from_utf8(m.content).unwrap().contains("idpoly("));
        let py = app.export_model(&p, req("python")).await.unwrap();
        assert_eq!(py.file_name, "copter_7_roll_v3.py");
        assert!(
            String::from_utf8(py.content)
                .unwrap()
                .contains("control.tf(")
        );
        let csv = app.export_model(&p, req("csv")).await.unwrap();
        assert!(
            csv.content_type.starts_with("text/csv"),
            "{}",
            csv.content_type
        );
        assert!(!csv.content.is_empty());

        let continuous = app
            .export_model(
                &p,
                pb::ExportModelRequest {
                    to: "continuous".into(),
                    ..req("json")
                },
            )
            .await
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&continuous.content).unwrap();
        assert_eq!(v["conversion"]["to"], "continuous", "{v}");

        let bad = [
            (pb::ExportModelRequest { ..req("xml") }, "format"),
            (
                pb::ExportModelRequest {
                    to: "sideways".into(),
                    ..req("json")
                },
                "to",
            ),
            (
                pb::ExportModelRequest {
                    sample_time: Some(-1.0),
                    to: "discrete".into(),
                    ..req("json")
                },
                "sample_time",
            ),
            (
                pb::ExportModelRequest {
                    sample_time: Some(0.1),
                    ..req("matlab")
                },
                "sample_time",
            ),
            (
                pb::ExportModelRequest {
                    sample_time: Some(0.1),
                    to: "continuous".into(),
                    ..req("json")
                },
                "sample_time",
            ),
            (
                pb::ExportModelRequest {
                    model_id: String::new(),
                    ..req("json")
                },
                "model_id",
            ),
        ];
        for (r, want) in bad {
            let e = app.export_model(&p, r).await.unwrap_err();
            assert_eq!((e.code, field(&e)), (Code::InvalidArgument, want), "{e}");
        }
    }

    #[test]
    fn export_failures_map_onto_the_error_table_in_the_apis_words() {
        use sysid_export::ExportError as E;
        let e = export_error(
            E::Unsupported("--ts applies to discrete only; drop --ts".into()),
            true,
        );
        assert_eq!((e.code, field(&e)), (Code::FailedPrecondition, "to"));
        assert_eq!(
            e.message,
            "`sample_time` applies to discrete only; drop `sample_time`"
        );
        let e = export_error(E::BadModel("not finite".into()), false);
        assert_eq!((e.code, field(&e)), (Code::FailedPrecondition, "format"));
        let e = export_error(E::BadSampleTime("give --ts S".into()), true);
        assert_eq!(
            (e.code, field(&e), e.message.as_str()),
            (Code::InvalidArgument, "sample_time", "give `sample_time`")
        );
    }
}
