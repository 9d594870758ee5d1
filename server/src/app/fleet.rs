//! Vehicle and fleet-statistics calls.
//!
//! (Skeleton: the models helper replaces the stubs.)

use super::{App, pb, unimplemented};
use crate::auth::Principal;
use crate::error::ApiResult;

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
}
