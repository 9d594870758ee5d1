//! Vehicle and fleet-statistics calls.
//!
//! (Skeleton: the models helper replaces the stubs.)

use super::{App, now_rfc3339, pb, unimplemented};
use crate::auth::Principal;
use crate::error::{ApiError, ApiResult};

impl App {
    /// Creates a vehicle of the caller's fleet.
    pub async fn create_vehicle(
        &self,
        p: &Principal,
        req: pb::CreateVehicleRequest,
    ) -> ApiResult<pb::Vehicle> {
        let _ = (p, req);
        Err(unimplemented("CreateVehicle"))
    }

    /// Vehicles of the caller's fleet.
    pub async fn list_vehicles(
        &self,
        p: &Principal,
        req: pb::ListVehiclesRequest,
    ) -> ApiResult<pb::ListVehiclesResponse> {
        let _ = (p, req);
        Err(unimplemented("ListVehicles"))
    }

    /// One vehicle by name.
    pub async fn get_vehicle(
        &self,
        p: &Principal,
        req: pb::GetVehicleRequest,
    ) -> ApiResult<pb::Vehicle> {
        let _ = (p, req);
        Err(unimplemented("GetVehicle"))
    }

    /// Per model name: each vehicle's latest parameters, fleet mean and spread, outliers.
    pub async fn fleet_summary(
        &self,
        p: &Principal,
        req: pb::FleetSummaryRequest,
    ) -> ApiResult<pb::FleetSummaryResponse> {
        let _ = (p, req);
        Err(unimplemented("FleetSummary"))
    }

    /// Versions that moved a parameter beyond its uncertainty band.
    pub async fn list_drift(
        &self,
        p: &Principal,
        req: pb::ListDriftRequest,
    ) -> ApiResult<pb::ListDriftResponse> {
        let _ = (p, req);
        Err(unimplemented("ListDrift"))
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
