//! Content-addressed blob storage for uploaded logs, through `object_store` (a local directory
//! by default; the same code takes S3).
//!
//! A blob lives at `sha256/<lowercase hex digest>`. [`BlobStore::put_stream`] writes the
//! incoming chunks to a staging object while hashing and counting them, and only when the
//! count and the digest match what the client declared does the store rename the staging
//! object to its final name. A crash at any moment therefore leaves either nothing or a
//! whole, verified file under the final name; staging files a crash leaves behind are hidden
//! from listings and swept when the store is next opened.
//!
//! Writing: reads, lookups and deletes go through `object_store` whatever the store. Writes
//! to a local directory do not: `object_store`'s local multipart upload hands every part to
//! its own `spawn_blocking` call and seeks before each write, and the hashing then ran on the
//! async runtime's threads, between network reads. A local upload instead runs on one
//! blocking thread fed by a bounded channel ([`CHUNKS_IN_FLIGHT`] chunks): it hashes each
//! chunk and appends it to the staging file `sha256/<hex>#<random>` (the name
//! `object_store` itself uses for staging, so listings skip it and the sweep finds it) with
//! plain `std::fs` writes, while the runtime receives the next chunks. Other stores keep
//! `object_store`'s multipart upload, whose `complete` does the rename.
//!
//! Durability: the staging file is flushed to disk once, at the end (`fsync`), before it is
//! renamed, and the directory is flushed after the rename; nothing is synced per chunk. A
//! killed process (SIGKILL) loses nothing the kernel has: page-cache writes survive it, so
//! the end-of-upload sync is there for power cuts, where it makes a blob that has its final
//! name (and so may have a database row) whole on disk, not a renamed empty file.
//!
//! This module knows bytes and digests only; what a blob means (a log of a fleet) is in the
//! database and in `app::logs`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use bytes::Bytes;
use futures::{Stream, StreamExt};
use object_store::local::LocalFileSystem;
use object_store::path::Path as ObjectPath;
use object_store::{ObjectStore, WriteMultipart};
use sha2::{Digest, Sha256};

use crate::error::{ApiError, ApiResult, Code};

/// Size of the parts handed to the object store; at most [`PARTS_IN_FLIGHT`] + 1 of them are
/// in memory at once, whatever the upload's size.
const PART_BYTES: usize = 8 << 20;

/// Parts being written while the next one fills.
const PARTS_IN_FLIGHT: usize = 2;

/// Chunks queued for the local writer thread while it hashes and writes the one before.
const CHUNKS_IN_FLIGHT: usize = 8;

/// Staging files older than this are left over from a crash and removed on open.
const STALE_STAGING: Duration = Duration::from_secs(3600);

/// The blob store.
#[derive(Clone)]
pub struct BlobStore {
    /// The object store holding `sha256/<hex>` objects.
    pub store: Arc<dyn ObjectStore>,
    /// The directory behind `store` when it is a local file system (decoders then read the
    /// file directly instead of copying it into memory).
    local_root: Option<PathBuf>,
}

/// What [`BlobStore::put_stream`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PutOutcome {
    /// Bytes received (equal to the declared size).
    pub bytes: u64,
    /// False when the blob already existed: the bytes were verified but not written again.
    pub written: bool,
}

/// True for a SHA-256 digest in 64 lowercase hex digits, the only form blob names take.
pub fn is_sha256_hex(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'))
}

/// The object name of the blob with digest `sha256`.
pub fn blob_key(sha256: &str) -> ObjectPath {
    ObjectPath::from(format!("sha256/{sha256}"))
}

fn storage_error(what: &str, e: impl std::fmt::Display) -> ApiError {
    tracing::error!(error = %e, "blob store: {what}");
    ApiError::internal(format!("blob store: cannot {what}: {e}"))
}

impl BlobStore {
    /// A store rooted at `dir`, created if missing. Staging files left by a crash more than
    /// an hour ago are removed (younger ones may belong to an upload still running in
    /// another process sharing the directory).
    pub fn open_local(dir: &Path) -> ApiResult<BlobStore> {
        std::fs::create_dir_all(dir).map_err(|e| {
            ApiError::internal(format!(
                "cannot create blob directory `{}`: {e}",
                dir.display()
            ))
        })?;
        let fs = LocalFileSystem::new_with_prefix(dir)
            .map_err(|e| ApiError::internal(format!("blob store `{}`: {e}", dir.display())))?;
        sweep_staging(&dir.join("sha256"), STALE_STAGING);
        Ok(BlobStore {
            store: Arc::new(fs),
            local_root: Some(dir.to_path_buf()),
        })
    }

    /// The file of blob `sha256` when the store is a local directory (whether or not it
    /// exists), `None` for remote stores or a malformed digest.
    pub fn local_path(&self, sha256: &str) -> Option<PathBuf> {
        if !is_sha256_hex(sha256) {
            return None;
        }
        self.local_root
            .as_ref()
            .map(|root| root.join("sha256").join(sha256))
    }

    /// Whether blob `sha256` exists.
    pub async fn exists(&self, sha256: &str) -> ApiResult<bool> {
        match self.store.head(&blob_key(sha256)).await {
            Ok(_) => Ok(true),
            Err(object_store::Error::NotFound { .. }) => Ok(false),
            Err(e) => Err(storage_error("look a blob up", e)),
        }
    }

    /// The whole content of blob `sha256` (for stores that are not local; a local blob is
    /// better read through [`BlobStore::local_path`]).
    pub async fn get(&self, sha256: &str) -> ApiResult<Bytes> {
        let got = self
            .store
            .get(&blob_key(sha256))
            .await
            .map_err(|e| storage_error("read a blob", e))?;
        got.bytes()
            .await
            .map_err(|e| storage_error("read a blob", e))
    }

    /// Removes blob `sha256`; a blob already gone is not an error.
    pub async fn delete(&self, sha256: &str) -> ApiResult<()> {
        match self.store.delete(&blob_key(sha256)).await {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(storage_error("delete a blob", e)),
        }
    }

    /// Stores the bytes of `chunks` as blob `sha256`, checking them against the declared
    /// digest and `size` as they arrive. Never holds more than a few parts in memory and never
    /// reads past `size` bytes. When the blob already exists the bytes are only hashed.
    ///
    /// Errors name the upload's request fields: `metadata.size` when more or fewer bytes
    /// than declared arrive, `metadata.sha256` when the digest differs, `chunk` when the
    /// stream itself fails. On any error nothing is left behind: the staging object is
    /// removed and the final name never appears.
    pub async fn put_stream<S>(&self, sha256: &str, size: u64, chunks: S) -> ApiResult<PutOutcome>
    where
        S: Stream<Item = ApiResult<Bytes>> + Send + Unpin,
    {
        if !is_sha256_hex(sha256) {
            return Err(ApiError::invalid(
                "metadata.sha256",
                "the declared SHA-256 must be 64 lowercase hex digits",
            ));
        }
        match &self.local_root {
            Some(root) => {
                let exists = self.exists(sha256).await?;
                put_local(root, sha256, size, chunks, exists).await
            }
            None => self.put_object_store(sha256, size, chunks).await,
        }
    }

    /// [`BlobStore::put_stream`] through `object_store`'s multipart upload (stores that are
    /// not a local directory).
    async fn put_object_store<S>(
        &self,
        sha256: &str,
        size: u64,
        mut chunks: S,
    ) -> ApiResult<PutOutcome>
    where
        S: Stream<Item = ApiResult<Bytes>> + Send + Unpin,
    {
        let key = blob_key(sha256);
        let mut writer = if self.exists(sha256).await? {
            None
        } else {
            let upload = self
                .store
                .put_multipart(&key)
                .await
                .map_err(|e| storage_error("start writing a blob", e))?;
            Some(WriteMultipart::new_with_chunk_size(upload, PART_BYTES))
        };
        let written = writer.is_some();
        let mut hasher = Sha256::new();
        let mut received: u64 = 0;
        let result: ApiResult<()> = async {
            while let Some(chunk) = chunks.next().await {
                let chunk = chunk.map_err(|e| interrupted(e, received))?;
                received = check_more(received, chunk.len(), size)?;
                hasher.update(&chunk);
                if let Some(w) = writer.as_mut() {
                    w.wait_for_capacity(PARTS_IN_FLIGHT)
                        .await
                        .map_err(|e| storage_error("write a blob", e))?;
                    w.put(chunk);
                }
            }
            check_complete(received, size)?;
            check_digest(&hex::encode(hasher.finalize_reset()), sha256)
        }
        .await;
        match (result, writer) {
            (Ok(()), Some(w)) => {
                w.finish()
                    .await
                    .map_err(|e| storage_error("finish writing a blob", e))?;
            }
            (Ok(()), None) => {}
            (Err(e), Some(w)) => {
                if let Err(abort) = w.abort().await {
                    tracing::warn!(error = %abort, "blob store: cannot remove a staging object");
                }
                return Err(e);
            }
            (Err(e), None) => return Err(e),
        }
        Ok(PutOutcome {
            bytes: received,
            written,
        })
    }
}

/// The count after a chunk of `len` bytes; `metadata.size` when it passes the declared `size`.
fn check_more(received: u64, len: usize, size: u64) -> ApiResult<u64> {
    let total = received.saturating_add(len as u64);
    if total > size {
        return Err(ApiError::invalid(
            "metadata.size",
            format!(
                "more bytes arrived than the declared size of {size}; declare the file's exact \
                 size"
            ),
        ));
    }
    Ok(total)
}

/// `metadata.size` when the stream ended before the declared `size`.
fn check_complete(received: u64, size: u64) -> ApiResult<()> {
    if received != size {
        return Err(ApiError::invalid(
            "metadata.size",
            format!(
                "the upload ended after {received} bytes but {size} were declared; send the \
                 whole file or declare its exact size"
            ),
        ));
    }
    Ok(())
}

/// `metadata.sha256` when the bytes' `digest` is not the declared one.
fn check_digest(digest: &str, sha256: &str) -> ApiResult<()> {
    if digest != sha256 {
        return Err(ApiError::invalid(
            "metadata.sha256",
            format!(
                "the bytes received hash to {digest}, not the declared {sha256}; the file \
                 changed or was corrupted on the way: upload it again"
            ),
        ));
    }
    Ok(())
}

/// [`BlobStore::put_stream`] into the local directory `root`: the async side counts the
/// chunks and hands them to one blocking thread that hashes them and, unless the blob
/// `exists` already, appends them to a staging file; see the module documentation.
async fn put_local<S>(
    root: &Path,
    sha256: &str,
    size: u64,
    mut chunks: S,
    exists: bool,
) -> ApiResult<PutOutcome>
where
    S: Stream<Item = ApiResult<Bytes>> + Send + Unpin,
{
    let dir = root.join("sha256");
    let final_path = dir.join(sha256);
    let staging = if exists {
        None
    } else {
        std::fs::create_dir_all(&dir).map_err(|e| storage_error("create the blob directory", e))?;
        // Digits after the `#`, as `object_store` names its own staging files.
        Some(dir.join(format!("{sha256}#{}", uuid::Uuid::now_v7().as_u128())))
    };
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Bytes>(CHUNKS_IN_FLIGHT);
    let path = staging.clone();
    // Hashes and writes until the channel closes; then syncs the file and gives the digest.
    let writer = tokio::task::spawn_blocking(move || -> std::io::Result<String> {
        let mut file = match &path {
            Some(p) => Some(
                std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(p)?,
            ),
            None => None,
        };
        let mut hasher = Sha256::new();
        while let Some(chunk) = rx.blocking_recv() {
            hasher.update(&chunk);
            if let Some(f) = file.as_mut() {
                f.write_all(&chunk)?;
            }
        }
        if let Some(f) = file {
            f.sync_all()?;
        }
        Ok(hex::encode(hasher.finalize()))
    });

    let mut received: u64 = 0;
    let fed: ApiResult<()> = async {
        while let Some(chunk) = chunks.next().await {
            let chunk = chunk.map_err(|e| interrupted(e, received))?;
            received = check_more(received, chunk.len(), size)?;
            if tx.send(chunk).await.is_err() {
                // The writer stopped on an I/O error; it says which below.
                break;
            }
        }
        Ok(())
    }
    .await;
    drop(tx);
    let written = writer
        .await
        .map_err(|e| storage_error("write a blob", e))
        .and_then(|r| r.map_err(|e| storage_error("write a blob", e)));
    let result = fed.and(written).and_then(|digest| {
        check_complete(received, size)?;
        check_digest(&digest, sha256)
    });
    let Some(staging) = staging else {
        return result.map(|()| PutOutcome {
            bytes: received,
            written: false,
        });
    };
    let verified = result.is_ok();
    let finished = tokio::task::spawn_blocking(move || -> std::io::Result<()> {
        if verified {
            std::fs::rename(&staging, &final_path)?;
            // The new name is durable once its directory is.
            std::fs::File::open(&dir)?.sync_all()
        } else {
            std::fs::remove_file(&staging)
        }
    })
    .await
    .map_err(|e| std::io::Error::other(e.to_string()))
    .and_then(|r| r);
    match (result, finished) {
        (Ok(()), Ok(())) => Ok(PutOutcome {
            bytes: received,
            written: true,
        }),
        (Ok(()), Err(e)) => Err(storage_error("finish writing a blob", e)),
        (Err(e), Ok(())) => Err(e),
        (Err(e), Err(remove)) => {
            tracing::warn!(error = %remove, "blob store: cannot remove a staging file");
            Err(e)
        }
    }
}

/// The stream's own error, said to be an interrupted upload (keeping its code and field).
fn interrupted(e: ApiError, received: u64) -> ApiError {
    let code = if e.code == Code::Internal {
        Code::Unavailable
    } else {
        e.code
    };
    ApiError {
        code,
        message: format!(
            "the upload stream failed after {received} bytes ({}); nothing was stored: upload \
             the file again",
            e.message
        ),
        field: Some(e.field.unwrap_or_else(|| "chunk".into())),
    }
}

/// Removes `object_store` staging files (`<name>#<n>`) older than `age` under `dir`.
fn sweep_staging(dir: &Path, age: Duration) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let now = SystemTime::now();
    for entry in entries.flatten() {
        let name = entry.file_name();
        if !name.to_string_lossy().contains('#') {
            continue;
        }
        let old = entry
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| now.duration_since(t).ok())
            .is_some_and(|d| d >= age);
        if old && let Err(e) = std::fs::remove_file(entry.path()) {
            tracing::warn!(error = %e, path = %entry.path().display(), "cannot remove a stale staging file");
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn sha(bytes: &[u8]) -> String {
        hex::encode(Sha256::digest(bytes))
    }

    fn chunks(parts: Vec<ApiResult<Bytes>>) -> impl Stream<Item = ApiResult<Bytes>> + Send + Unpin {
        futures::stream::iter(parts)
    }

    /// Every file under `dir`, recursively.
    fn files_under(dir: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let mut todo = vec![dir.to_path_buf()];
        while let Some(d) = todo.pop() {
            for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
                if e.path().is_dir() {
                    todo.push(e.path());
                } else {
                    out.push(e.path());
                }
            }
        }
        out
    }

    #[tokio::test]
    async fn verified_bytes_land_under_their_digest_once() {
        let dir = tempfile::tempdir().unwrap();
        let store = BlobStore::open_local(dir.path()).unwrap();
        let data = b"t,x\n0,1\n1,2\n".to_vec();
        let h = sha(&data);
        let parts = || {
            chunks(vec![
                Ok(Bytes::copy_from_slice(&data[..5])),
                Ok(Bytes::copy_from_slice(&data[5..])),
            ])
        };
        let first = store
            .put_stream(&h, data.len() as u64, parts())
            .await
            .unwrap();
        assert_eq!(
            first,
            PutOutcome {
                bytes: data.len() as u64,
                written: true
            }
        );
        let path = store.local_path(&h).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), data);
        let second = store
            .put_stream(&h, data.len() as u64, parts())
            .await
            .unwrap();
        assert!(!second.written);
        assert_eq!(files_under(dir.path()), vec![path]);
        assert_eq!(store.get(&h).await.unwrap(), Bytes::from(data));
        store.delete(&h).await.unwrap();
        store.delete(&h).await.unwrap();
        assert!(!store.exists(&h).await.unwrap());
    }

    #[tokio::test]
    async fn wrong_size_digest_or_broken_stream_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let store = BlobStore::open_local(dir.path()).unwrap();
        let data = Bytes::from_static(b"0123456789");
        let h = sha(&data);
        let cases: Vec<(u64, String, Vec<ApiResult<Bytes>>, &str)> = vec![
            (9, h.clone(), vec![Ok(data.clone())], "metadata.size"),
            (11, h.clone(), vec![Ok(data.clone())], "metadata.size"),
            (10, sha(b"other"), vec![Ok(data.clone())], "metadata.sha256"),
            (
                10,
                h.clone(),
                vec![
                    Ok(data.slice(..4)),
                    Err(ApiError::new(Code::Internal, "connection reset")),
                ],
                "chunk",
            ),
        ];
        for (size, digest, parts, field) in cases {
            let e = store
                .put_stream(&digest, size, chunks(parts))
                .await
                .unwrap_err();
            assert_eq!(e.field.as_deref(), Some(field), "{e}");
            assert!(
                files_under(dir.path()).is_empty(),
                "{:?}",
                files_under(dir.path())
            );
        }
    }

    #[test]
    fn only_lowercase_64_digit_hex_is_a_digest() {
        assert!(is_sha256_hex(&"a".repeat(64)));
        assert!(!is_sha256_hex(&"A".repeat(64)));
        assert!(!is_sha256_hex(&"a".repeat(63)));
        assert!(!is_sha256_hex(&format!("../{}", "a".repeat(61))));
    }

    #[test]
    fn stale_staging_files_are_swept_and_blobs_kept() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("sha256");
        std::fs::create_dir_all(&sub).unwrap();
        std::fs::write(sub.join(format!("{}#1", "a".repeat(64))), b"half").unwrap();
        std::fs::write(sub.join("b".repeat(64)), b"whole").unwrap();
        sweep_staging(&sub, Duration::ZERO);
        let left: Vec<PathBuf> = files_under(dir.path());
        assert_eq!(left, vec![sub.join("b".repeat(64))]);
    }
}
