//! Log calls: upload (content-addressed, hash- and size-checked), get, list, channels,
//! channel data, delete.
//!
//! (Skeleton: the logs helper replaces the stubs.)

use std::sync::Arc;

use bytes::Bytes;
use futures::Stream;

use super::{App, pb, unimplemented};
use crate::auth::Principal;
use crate::error::ApiResult;
use sysid_core::FlightLog;

impl App {
    /// Stores an uploaded log: `meta` first, then the byte chunks in order.
    pub async fn upload_log<S>(
        &self,
        p: &Principal,
        meta: pb::UploadMetadata,
        chunks: S,
    ) -> ApiResult<pb::UploadLogResponse>
    where
        S: Stream<Item = ApiResult<Bytes>> + Send + Unpin,
    {
        let _ = (p, meta, chunks);
        Err(unimplemented("UploadLog"))
    }

    /// One log of the caller's fleet.
    pub async fn get_log(&self, p: &Principal, req: pb::GetLogRequest) -> ApiResult<pb::Log> {
        let _ = (p, req);
        Err(unimplemented("GetLog"))
    }

    /// Logs of the caller's fleet, filtered, newest first, paged.
    pub async fn list_logs(
        &self,
        p: &Principal,
        req: pb::ListLogsRequest,
    ) -> ApiResult<pb::ListLogsResponse> {
        let _ = (p, req);
        Err(unimplemented("ListLogs"))
    }

    /// The channels of a stored log.
    pub async fn list_channels(
        &self,
        p: &Principal,
        req: pb::ListChannelsRequest,
    ) -> ApiResult<pb::ListChannelsResponse> {
        let _ = (p, req);
        Err(unimplemented("ListChannels"))
    }

    /// A window of one channel, decimated for plotting.
    pub async fn get_channel_data(
        &self,
        p: &Principal,
        req: pb::GetChannelDataRequest,
    ) -> ApiResult<pb::ChannelData> {
        let _ = (p, req);
        Err(unimplemented("GetChannelData"))
    }

    /// Deletes a log record (the blob goes when no log of any fleet refers to it).
    pub async fn delete_log(
        &self,
        p: &Principal,
        req: pb::DeleteLogRequest,
    ) -> ApiResult<pb::DeleteLogResponse> {
        let _ = (p, req);
        Err(unimplemented("DeleteLog"))
    }

    /// The decoded log `log_id` of fleet `fleet_id` (from a cache when recently used), for
    /// job validation, fits and channel data. `NotFound` naming `log_id` when absent.
    pub async fn load_log(&self, fleet_id: i64, log_id: &str) -> ApiResult<Arc<FlightLog>> {
        let _ = (fleet_id, log_id);
        Err(unimplemented("load_log"))
    }
}
