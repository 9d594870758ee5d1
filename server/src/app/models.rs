//! Model calls: get, latest, list, history, compare, watch, export.
//!
//! (Skeleton: the models helper replaces the stubs.)

use super::{ApiStream, App, pb, unimplemented};
use crate::auth::Principal;
use crate::error::ApiResult;

impl App {
    /// One model by id.
    pub async fn get_model(&self, p: &Principal, req: pb::GetModelRequest) -> ApiResult<pb::Model> {
        let _ = (p, req);
        Err(unimplemented("GetModel"))
    }

    /// The highest version of (vehicle, name).
    pub async fn get_latest_model(
        &self,
        p: &Principal,
        req: pb::GetLatestModelRequest,
    ) -> ApiResult<pb::Model> {
        let _ = (p, req);
        Err(unimplemented("GetLatestModel"))
    }

    /// Models of the caller's fleet, filtered, paged.
    pub async fn list_models(
        &self,
        p: &Principal,
        req: pb::ListModelsRequest,
    ) -> ApiResult<pb::ListModelsResponse> {
        let _ = (p, req);
        Err(unimplemented("ListModels"))
    }

    /// One parameter across the versions of (vehicle, name).
    pub async fn model_history(
        &self,
        p: &Principal,
        req: pb::ModelHistoryRequest,
    ) -> ApiResult<pb::ModelHistoryResponse> {
        let _ = (p, req);
        Err(unimplemented("ModelHistory"))
    }

    /// Parameter deltas in units of their combined uncertainty, and both models' metrics.
    pub async fn compare_models(
        &self,
        p: &Principal,
        req: pb::CompareModelsRequest,
    ) -> ApiResult<pb::CompareModelsResponse> {
        let _ = (p, req);
        Err(unimplemented("CompareModels"))
    }

    /// New versions of the caller's fleet, optionally only one vehicle or name.
    pub async fn watch_models(
        &self,
        p: &Principal,
        req: pb::WatchModelsRequest,
    ) -> ApiResult<ApiStream<pb::Model>> {
        let _ = (p, req);
        Err(unimplemented("WatchModels"))
    }

    /// A model in an exchange format.
    pub async fn export_model(
        &self,
        p: &Principal,
        req: pb::ExportModelRequest,
    ) -> ApiResult<pb::ExportModelResponse> {
        let _ = (p, req);
        Err(unimplemented("ExportModel"))
    }

    /// The stored model `model_id` of fleet `fleet_id` as the API message (the jobs worker
    /// calls this after committing a model, to broadcast it).
    pub async fn model_by_id(&self, fleet_id: i64, model_id: &str) -> ApiResult<pb::Model> {
        let _ = (fleet_id, model_id);
        Err(unimplemented("model_by_id"))
    }
}
