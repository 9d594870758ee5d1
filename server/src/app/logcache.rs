//! Process-wide state of the log calls that does not belong in the database: a small cache of
//! decoded logs, and one lock per blob so that storing and removing the same bytes never
//! interleave.
//!
//! Both are keyed by the blob directory as well as the digest, so several [`super::App`]s in
//! one process (the tests) never see each other's entries.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard, Weak};

use sysid_core::FlightLog;

/// Decoded logs kept at most.
const MAX_ENTRIES: usize = 4;

/// Bytes of decoded samples kept at most over all entries: 512 MiB. A log bigger than this is
/// decoded on every use rather than evicting everything else.
const MAX_BYTES: usize = 512 << 20;

/// Cache key: blob directory, digest and decoder id.
type Key = (PathBuf, String, String);

struct Entry {
    key: Key,
    log: Arc<FlightLog>,
    bytes: usize,
}

/// Bytes the samples of `log` hold: 8 per value, and 8 per time of each time vector once,
/// however many channels share it (the channels of one topic or message type share theirs).
fn sample_bytes(log: &FlightLog) -> usize {
    let mut times = std::collections::HashSet::new();
    let mut n = 0usize;
    for c in &log.channels {
        n = n.saturating_add(c.values.len());
        if times.insert(c.time.as_slice().as_ptr()) {
            n = n.saturating_add(c.time.len());
        }
    }
    n.saturating_mul(8)
}

/// A least-recently-used list of decoded logs, bounded in entries and in sample bytes.
struct LogCache {
    /// Most recently used first.
    entries: Vec<Entry>,
    max_entries: usize,
    max_bytes: usize,
}

impl LogCache {
    const fn new(max_entries: usize, max_bytes: usize) -> Self {
        LogCache {
            entries: Vec::new(),
            max_entries,
            max_bytes,
        }
    }

    fn get(&mut self, k: &Key) -> Option<Arc<FlightLog>> {
        let i = self.entries.iter().position(|e| &e.key == k)?;
        let entry = self.entries.remove(i);
        let log = Arc::clone(&entry.log);
        self.entries.insert(0, entry);
        Some(log)
    }

    fn put(&mut self, k: Key, log: Arc<FlightLog>) {
        let bytes = sample_bytes(&log);
        if bytes > self.max_bytes {
            return;
        }
        self.entries.retain(|e| e.key != k);
        self.entries.insert(0, Entry { key: k, log, bytes });
        let mut total = 0usize;
        let mut keep = 0usize;
        for e in &self.entries {
            if keep == self.max_entries || total + e.bytes > self.max_bytes {
                break;
            }
            total += e.bytes;
            keep += 1;
        }
        self.entries.truncate(keep);
    }

    fn evict(&mut self, dir: &Path, sha256: &str) {
        self.entries
            .retain(|e| !(e.key.0 == dir && e.key.1 == sha256));
    }
}

static CACHE: Mutex<LogCache> = Mutex::new(LogCache::new(MAX_ENTRIES, MAX_BYTES));

type LockMap = HashMap<(PathBuf, String), Weak<tokio::sync::Mutex<()>>>;

static BLOB_LOCKS: Mutex<Option<LockMap>> = Mutex::new(None);

/// A poisoned lock only means another thread panicked while holding it; the data (a cache)
/// is still consistent enough to use.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn key(dir: &Path, sha256: &str, format: &str) -> Key {
    (dir.to_path_buf(), sha256.to_string(), format.to_string())
}

/// The cached decode of blob `sha256` by decoder `format`, marking it most recently used.
pub(super) fn get(dir: &Path, sha256: &str, format: &str) -> Option<Arc<FlightLog>> {
    lock(&CACHE).get(&key(dir, sha256, format))
}

/// Remembers a decode, evicting the least recently used entries beyond the bounds.
pub(super) fn put(dir: &Path, sha256: &str, format: &str, log: Arc<FlightLog>) {
    lock(&CACHE).put(key(dir, sha256, format), log);
}

/// Forgets every decode of blob `sha256` (the blob was removed).
pub(super) fn evict(dir: &Path, sha256: &str) {
    lock(&CACHE).evict(dir, sha256);
}

/// The lock of blob `sha256`: held while bytes are stored and their database rows written,
/// and while an unreferenced blob is removed.
pub(super) fn blob_lock(dir: &Path, sha256: &str) -> Arc<tokio::sync::Mutex<()>> {
    let mut guard = lock(&BLOB_LOCKS);
    let map = guard.get_or_insert_with(HashMap::new);
    let k = (dir.to_path_buf(), sha256.to_string());
    if let Some(existing) = map.get(&k).and_then(Weak::upgrade) {
        return existing;
    }
    // Drop the entries of locks nobody holds any more, so the map stays as small as the
    // number of uploads in flight.
    map.retain(|_, w| w.strong_count() > 0);
    let fresh = Arc::new(tokio::sync::Mutex::new(()));
    map.insert(k, Arc::downgrade(&fresh));
    fresh
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use sysid_core::Channel;

    /// A log of `channels` channels of `samples` samples each, sharing one time vector.
    fn log_of(samples: usize, channels: usize) -> Arc<FlightLog> {
        let time: sysid_core::Times = (0..samples).map(|i| i as f64).collect();
        Arc::new(FlightLog {
            format: "csv".into(),
            channels: (0..channels)
                .map(|i| Channel {
                    name: format!("x{i}"),
                    unit: None,
                    time: time.clone(),
                    values: vec![0.0; samples],
                })
                .collect(),
            ..FlightLog::default()
        })
    }

    fn log(samples: usize) -> Arc<FlightLog> {
        log_of(samples, 1)
    }

    #[test]
    fn a_shared_time_vector_counts_once_in_the_cache_budget() {
        // 3 channels of 10 samples with one time vector: 30 values + 10 times.
        assert_eq!(sample_bytes(&log_of(10, 3)), 8 * 40);
        // The same channels each with a time vector of their own: 30 + 30.
        let mut own = (*log_of(10, 3)).clone();
        for c in &mut own.channels {
            c.time = c.time.to_vec().into();
        }
        assert_eq!(sample_bytes(&own), 8 * 60);
    }

    #[test]
    fn the_cache_keeps_the_most_recently_used_logs_within_its_bounds() {
        // Room for 10 samples of one channel: 160 bytes.
        let mut cache = LogCache::new(4, 160);
        let d = Path::new("/blobs");
        let k = |s: &str| key(d, s, "csv");
        for i in 0..5 {
            cache.put(k(&i.to_string()), log(2));
        }
        assert!(cache.get(&k("0")).is_none());
        // Using 1 makes 2 the oldest; a sixth entry then evicts 2.
        assert!(cache.get(&k("1")).is_some());
        cache.put(k("5"), log(2));
        assert!(cache.get(&k("2")).is_none());
        for s in ["1", "3", "4", "5"] {
            assert!(cache.get(&k(s)).is_some(), "{s}");
        }
        assert!(cache.get(&key(d, "1", "ulog")).is_none());
        assert!(cache.get(&key(Path::new("/other"), "1", "csv")).is_none());
        cache.evict(d, "1");
        assert!(cache.get(&k("1")).is_none());
        // Bytes bound: a 7-sample log (112 bytes) leaves room for one 2-sample log only.
        cache.put(k("big"), log(7));
        assert_eq!(cache.entries.len(), 2);
        // A log above the whole budget is not kept and evicts nothing.
        cache.put(k("huge"), log(11));
        assert!(cache.get(&k("huge")).is_none());
        assert_eq!(cache.entries.len(), 2);
    }

    #[test]
    fn one_blob_has_one_lock_while_anybody_holds_it() {
        let dir = tempfile::tempdir().unwrap();
        let a = blob_lock(dir.path(), "aa");
        let b = blob_lock(dir.path(), "aa");
        assert!(Arc::ptr_eq(&a, &b));
        let c = blob_lock(dir.path(), "bb");
        assert!(!Arc::ptr_eq(&a, &c));
        drop((a, b));
        let d = blob_lock(dir.path(), "aa");
        assert_eq!(Arc::strong_count(&d), 1);
    }
}
