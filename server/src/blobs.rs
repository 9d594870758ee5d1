//! Content-addressed blob storage for uploaded logs, through `object_store` (a local directory
//! by default; the same code takes S3).
//!
//! (Skeleton: the logs helper completes this module.)

use std::path::Path;
use std::sync::Arc;

use object_store::local::LocalFileSystem;

use crate::error::{ApiError, ApiResult};

/// The blob store.
#[derive(Clone)]
pub struct BlobStore {
    /// The object store holding `sha256/<hex>` objects.
    pub store: Arc<dyn object_store::ObjectStore>,
}

impl BlobStore {
    /// A store rooted at `dir`, created if missing.
    pub fn open_local(dir: &Path) -> ApiResult<BlobStore> {
        std::fs::create_dir_all(dir).map_err(|e| {
            ApiError::internal(format!(
                "cannot create blob directory `{}`: {e}",
                dir.display()
            ))
        })?;
        let fs = LocalFileSystem::new_with_prefix(dir)
            .map_err(|e| ApiError::internal(format!("blob store `{}`: {e}", dir.display())))?;
        Ok(BlobStore {
            store: Arc::new(fs),
        })
    }
}
