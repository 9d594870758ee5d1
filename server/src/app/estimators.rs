//! `ListEstimators`: the estimator registry with its parameter tables.

use super::{App, pb};
use crate::auth::{Principal, Role};
use crate::error::ApiResult;

impl App {
    /// Every estimator the server runs, with its parameter specs.
    pub async fn list_estimators(
        &self,
        p: &Principal,
        _req: pb::ListEstimatorsRequest,
    ) -> ApiResult<pb::ListEstimatorsResponse> {
        p.require(Role::Read)?;
        let estimators = sysid_plugins::estimators()
            .iter()
            .map(|e| {
                let info = e.info();
                pb::EstimatorInfo {
                    id: info.id,
                    version: info.version,
                    summary: info.summary,
                    params: info
                        .params
                        .iter()
                        .map(|s| pb::ParamSpec {
                            name: s.name.clone(),
                            default: s.default.clone().unwrap_or_default(),
                            kind_json: serde_json::to_string(&s.kind).unwrap_or_default(),
                            doc: s.doc.clone(),
                        })
                        .collect(),
                }
            })
            .collect();
        Ok(pb::ListEstimatorsResponse { estimators })
    }
}
