//! Job calls: submit (validated against the stored log before queuing), get, list, cancel,
//! watch.
//!
//! (Skeleton: the jobs helper replaces the stubs; the worker lives in `crate::worker`.)

use super::{ApiStream, App, pb, unimplemented};
use crate::auth::Principal;
use crate::error::ApiResult;

impl App {
    /// Validates and queues a job.
    pub async fn submit_job(&self, p: &Principal, req: pb::SubmitJobRequest) -> ApiResult<pb::Job> {
        let _ = (p, req);
        Err(unimplemented("SubmitJob"))
    }

    /// One job by id.
    pub async fn get_job(&self, p: &Principal, req: pb::GetJobRequest) -> ApiResult<pb::Job> {
        let _ = (p, req);
        Err(unimplemented("GetJob"))
    }

    /// Jobs of the caller's fleet, newest first, paged.
    pub async fn list_jobs(
        &self,
        p: &Principal,
        req: pb::ListJobsRequest,
    ) -> ApiResult<pb::ListJobsResponse> {
        let _ = (p, req);
        Err(unimplemented("ListJobs"))
    }

    /// Cancels a queued or running job.
    pub async fn cancel_job(&self, p: &Principal, req: pb::CancelJobRequest) -> ApiResult<pb::Job> {
        let _ = (p, req);
        Err(unimplemented("CancelJob"))
    }

    /// The job's current state, then every change until it ends.
    pub async fn watch_job(
        &self,
        p: &Principal,
        req: pb::WatchJobRequest,
    ) -> ApiResult<ApiStream<pb::Job>> {
        let _ = (p, req);
        Err(unimplemented("WatchJob"))
    }
}
