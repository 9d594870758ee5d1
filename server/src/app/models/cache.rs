//! A bounded in-memory cache of model messages by model id, for the GetLatestModel hot path.
//!
//! A stored model never changes (a new fit is a new version with a new id), so an entry can
//! never be stale: the caller always asks the database which id is the latest first (which
//! also applies the fleet filter) and only the message for that id comes from here. What the
//! cache saves is reading the report JSON (up to a few hundred kB with its plot series) and
//! the parameters on every call. A model is kept in two forms, keyed apart: whole, and with
//! its report's `series` left out (what GetLatestModel answers by default). Entries are evicted oldest first once their size passes
//! [`BUDGET_BYTES`]. The cache is process-wide because model ids (UUID v7) are unique across
//! every database this process opens.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, OnceLock};

use crate::app::pb;

/// Bytes (mostly report JSON) the process-wide cache holds at most.
const BUDGET_BYTES: usize = 64 << 20;

struct Cache {
    budget: usize,
    /// `by_id[series as usize]`: one map a form, so a lookup takes the id as `&str`
    /// (a `(String, bool)` key would build a `String` on every GetLatestModel).
    by_id: [HashMap<String, Arc<pb::Model>>; 2],
    /// Insertion order of (id, series), oldest first.
    order: VecDeque<(String, bool)>,
    bytes: usize,
}

fn size(m: &pb::Model) -> usize {
    m.report_json.len() + 64 * m.parameters.len() + 256
}

impl Cache {
    fn new(budget: usize) -> Cache {
        Cache {
            budget,
            by_id: [HashMap::new(), HashMap::new()],
            order: VecDeque::new(),
            bytes: 0,
        }
    }

    fn get(&self, id: &str, series: bool) -> Option<Arc<pb::Model>> {
        self.by_id[usize::from(series)].get(id).cloned()
    }

    fn put(&mut self, model: Arc<pb::Model>, series: bool) {
        let n = size(&model);
        if n > self.budget || self.by_id[usize::from(series)].contains_key(&model.model_id) {
            return;
        }
        while self.bytes + n > self.budget {
            let Some((old, old_series)) = self.order.pop_front() else {
                break;
            };
            if let Some(m) = self.by_id[usize::from(old_series)].remove(&old) {
                self.bytes -= size(&m);
            }
        }
        self.bytes += n;
        self.order.push_back((model.model_id.clone(), series));
        self.by_id[usize::from(series)].insert(model.model_id.clone(), model);
    }
}

fn global() -> &'static Mutex<Cache> {
    static CACHE: OnceLock<Mutex<Cache>> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(Cache::new(BUDGET_BYTES)))
}

/// The cached message of model `id`, whole when `series`, else without the report's series.
pub(super) fn get(id: &str, series: bool) -> Option<Arc<pb::Model>> {
    global().lock().ok()?.get(id, series)
}

/// Remembers `model`, whole when `series` (one larger than the whole budget is not kept).
pub(super) fn put(model: Arc<pb::Model>, series: bool) {
    if let Ok(mut c) = global().lock() {
        c.put(model, series);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn model(id: &str, report_bytes: usize) -> Arc<pb::Model> {
        Arc::new(pb::Model {
            model_id: id.into(),
            report_json: "x".repeat(report_bytes),
            ..Default::default()
        })
    }

    #[test]
    fn a_cached_model_comes_back_by_its_id_and_the_budget_evicts_the_oldest() {
        // Each entry is its report plus 256 bytes: three of 2256 exceed a 5000-byte budget.
        let mut c = Cache::new(5000);
        c.put(model("a", 2000), true);
        c.put(model("b", 2000), true);
        assert!(c.get("a", true).is_some() && c.get("b", true).is_some());
        assert!(c.get("a", false).is_none(), "the forms are kept apart");
        c.put(model("c", 2000), true);
        assert!(c.get("a", true).is_none());
        assert!(c.get("b", true).is_some() && c.get("c", true).is_some());
        assert_eq!(c.bytes, 2 * 2256);
        c.put(model("too-big", 5000), true);
        assert!(c.get("too-big", true).is_none());
        assert!(c.get("never-stored", true).is_none());
    }

    #[test]
    fn the_process_wide_cache_returns_what_was_put() {
        let id = crate::app::new_id();
        put(model(&id, 10), false);
        assert_eq!(get(&id, false).unwrap().report_json.len(), 10);
        assert!(get(&id, true).is_none());
    }
}
