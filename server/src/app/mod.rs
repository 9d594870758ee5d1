//! The application calls: one method per API call, taking the authenticated [`Principal`] and
//! the request message, returning the response message or an [`ApiError`]. The gRPC services
//! and the HTTP routes are thin adapters over these methods, so both APIs do exactly the same
//! thing. Every method filters by the principal's fleet: nothing of another fleet is visible.
//!
//! Requests and responses are the `sysid.v1` messages; conversion from the plugin layer's
//! domain types (`FlightLog`, `FitReport`) happens here, at the edge.

mod estimators;
mod fleet;
mod jobs;
mod logs;
pub(crate) mod memo;
mod models;
mod tokens;

use std::collections::HashMap;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use futures::stream::BoxStream;
use sqlx::SqlitePool;
use tokio::sync::broadcast;

use crate::blobs::BlobStore;
use crate::config::Config;
use crate::error::{ApiError, ApiResult, Code};
use crate::metrics::Metrics;

pub use sysid_proto::v1 as pb;

/// A server-stream of messages or errors.
pub type ApiStream<T> = BoxStream<'static, ApiResult<T>>;

/// A new model version, as broadcast to `WatchModels` subscribers.
#[derive(Debug, Clone)]
pub struct ModelEvent {
    /// The fleet the model belongs to; subscribers of other fleets never see it.
    pub fleet_id: i64,
    /// The model.
    pub model: pb::Model,
}

/// A job's new state or progress, as broadcast to `WatchJob` subscribers.
#[derive(Debug, Clone)]
pub struct JobEvent {
    /// The fleet the job belongs to.
    pub fleet_id: i64,
    /// The job after the change.
    pub job: pb::Job,
}

/// The application: database, blobs, configuration, event channels and the CPU pool.
/// Cheap to clone.
#[derive(Clone)]
pub struct App {
    pub(crate) inner: Arc<Inner>,
}

pub(crate) struct Inner {
    pub(crate) db: SqlitePool,
    pub(crate) blobs: BlobStore,
    pub(crate) config: Config,
    pub(crate) metrics: Metrics,
    pub(crate) job_events: broadcast::Sender<JobEvent>,
    pub(crate) model_events: broadcast::Sender<ModelEvent>,
    /// Fits run here, never on the async runtime's threads.
    pub(crate) cpu: rayon::ThreadPool,
    /// Cancellation flags of the fits running in this process, by job id.
    pub(crate) running: Mutex<HashMap<String, Arc<AtomicBool>>>,
    /// This process's lease-owner id.
    pub(crate) worker_id: String,
    /// Remembered tokens and latest model ids for the read hot path.
    pub(crate) memo: memo::Memo,
}

impl App {
    /// Opens the data directory (database with migrations, blob store) and builds the CPU pool.
    /// Workers are not started: see [`App::start_workers`].
    pub async fn open(config: Config) -> ApiResult<App> {
        std::fs::create_dir_all(&config.data_dir).map_err(|e| {
            ApiError::new(
                Code::Unavailable,
                format!(
                    "cannot create data directory `{}`: {e}",
                    config.data_dir.display()
                ),
            )
        })?;
        let db = crate::store::open(&config.database_path())
            .await
            .map_err(|e| {
                ApiError::new(
                    Code::Unavailable,
                    format!(
                        "cannot open database `{}`: {e}",
                        config.database_path().display()
                    ),
                )
            })?;
        let blobs = BlobStore::open_local(&config.blob_dir())?;
        let cpu = rayon::ThreadPoolBuilder::new()
            .num_threads(config.workers)
            .thread_name(|i| format!("sysid-fit-{i}"))
            .build()
            .map_err(|e| ApiError::internal(format!("cannot start the CPU pool: {e}")))?;
        let (job_events, _) = broadcast::channel(1024);
        let (model_events, _) = broadcast::channel(1024);
        Ok(App {
            inner: Arc::new(Inner {
                db,
                blobs,
                config,
                metrics: Metrics::default(),
                job_events,
                model_events,
                cpu,
                running: Mutex::new(HashMap::new()),
                worker_id: new_id(),
                memo: memo::Memo::default(),
            }),
        })
    }

    /// The configuration the app was opened with.
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// The database pool (for tests and the token command).
    pub fn db(&self) -> &SqlitePool {
        &self.inner.db
    }

    /// The metric families.
    pub fn metrics(&self) -> &Metrics {
        &self.inner.metrics
    }
}

/// A new unique id (UUID v7: time-ordered, so ids sort by creation).
pub fn new_id() -> String {
    uuid::Uuid::now_v7().simple().to_string()
}

/// The current time as RFC 3339 UTC with millisecond precision.
pub fn now_rfc3339() -> String {
    let now = time::OffsetDateTime::now_utc();
    let now = now
        .replace_nanosecond(now.millisecond() as u32 * 1_000_000)
        .unwrap_or(now);
    now.format(&time::format_description::well_known::Rfc3339)
        .unwrap_or_else(|_| now.unix_timestamp().to_string())
}

/// The current time in Unix milliseconds (lease deadlines).
pub fn now_ms() -> i64 {
    (time::OffsetDateTime::now_utc().unix_timestamp_nanos() / 1_000_000) as i64
}
