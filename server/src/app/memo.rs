//! Short-lived memories for the read hot path (GetLatestModel and every authenticated call):
//! the principal of a token hash, and the latest model id of a (fleet, vehicle, name).
//!
//! Why: each of these is one indexed SQLite lookup, but through sqlx every query is a hand-off
//! to the connection's worker thread and back (two thread wake-ups), which on a 2-core machine
//! cost more than the lookup itself: profiled at 64 clients, the sqlx workers and the futex
//! wake-ups took a third of the CPU of a GetLatestModel.
//!
//! Correctness, in this process:
//! - **Tokens.** Revoking a token (or anything else that changes a token row) calls
//!   [`Memo::forget_tokens`] after its write, so a revoked token fails the very next call.
//! - **Latest ids.** A model commit is bracketed by [`Memo::commit_started`] and
//!   [`Memo::commit_finished`]. While any commit is in flight nothing is answered from memory,
//!   and every start or finish moves a generation counter; an entry is used only if it was read
//!   from the database under the current generation with no commit in flight. So once a caller
//!   can see a committed job (its commit has returned), the next GetLatestModel reads the
//!   database or a memory written after the commit.
//!
//! Other processes sharing the database (a second server on the same data directory) are seen
//! within [`TTL`]: every entry expires that long after it was read.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::auth::Principal;

/// How long an entry is used after it was read from the database.
pub const TTL: Duration = Duration::from_secs(1);

/// Entries kept at most per map; a full map is cleared (the database stays the truth).
const MAX_ENTRIES: usize = 10_000;

/// Latest model ids by fleet id, vehicle name and model name. Nested, so a lookup borrows
/// the two names instead of building a `String` key on every GetLatestModel.
#[derive(Default)]
struct LatestIds {
    by_fleet: HashMap<i64, HashMap<String, HashMap<String, Latest>>>,
    len: usize,
}

impl LatestIds {
    fn get(&self, fleet_id: i64, vehicle: &str, name: &str) -> Option<&Latest> {
        self.by_fleet.get(&fleet_id)?.get(vehicle)?.get(name)
    }

    fn insert(&mut self, fleet_id: i64, vehicle: &str, name: &str, entry: Latest) {
        if self.len >= MAX_ENTRIES {
            *self = LatestIds::default();
        }
        let names = self
            .by_fleet
            .entry(fleet_id)
            .or_default()
            .entry(vehicle.to_string())
            .or_default();
        if names.insert(name.to_string(), entry).is_none() {
            self.len += 1;
        }
    }
}

/// A latest-model entry: the model id (shared, so a hit copies no string), the generation it
/// was read under and when.
type Latest = (Arc<str>, u64, Instant);

/// See the module documentation.
#[derive(Default)]
pub struct Memo {
    tokens: Mutex<HashMap<Vec<u8>, (Principal, Instant)>>,
    latest: Mutex<LatestIds>,
    /// Moves at every commit start and finish.
    generation: AtomicU64,
    /// Model commits in flight.
    committing: AtomicU64,
}

impl Memo {
    /// The principal of token `hash`, if read from the database less than [`TTL`] ago.
    pub fn token(&self, hash: &[u8]) -> Option<Principal> {
        let map = self.tokens.lock().ok()?;
        let (p, at) = map.get(hash)?;
        (at.elapsed() < TTL).then(|| p.clone())
    }

    /// Remembers the principal of token `hash`, just read from the database.
    pub fn put_token(&self, hash: Vec<u8>, p: Principal) {
        if let Ok(mut map) = self.tokens.lock() {
            if map.len() >= MAX_ENTRIES {
                map.clear();
            }
            map.insert(hash, (p, Instant::now()));
        }
    }

    /// Forgets every token (after a token row changed).
    pub fn forget_tokens(&self) {
        if let Ok(mut map) = self.tokens.lock() {
            map.clear();
        }
    }

    /// The generation to pass to [`Memo::put_latest`] for a database read starting now, or
    /// `None` while a model commit is in flight (then the read must not be remembered).
    pub fn read_generation(&self) -> Option<u64> {
        // The order matters: a commit that starts after this load moves the generation, so
        // the entry written with `g` is never used.
        let g = self.generation.load(Ordering::SeqCst);
        (self.committing.load(Ordering::SeqCst) == 0).then_some(g)
    }

    /// The latest model id of (fleet, vehicle, name), when remembered under the current
    /// generation less than [`TTL`] ago and no commit is in flight.
    pub fn latest(&self, fleet_id: i64, vehicle: &str, name: &str) -> Option<Arc<str>> {
        let current = self.read_generation()?;
        let map = self.latest.lock().ok()?;
        let (id, g, at) = map.get(fleet_id, vehicle, name)?;
        (*g == current && at.elapsed() < TTL).then(|| Arc::clone(id))
    }

    /// Remembers `model_id` as the latest of (fleet, vehicle, name), read from the database
    /// after [`Memo::read_generation`] returned `generation`.
    pub fn put_latest(
        &self,
        generation: u64,
        fleet_id: i64,
        vehicle: &str,
        name: &str,
        model_id: &str,
    ) {
        let Ok(mut map) = self.latest.lock() else {
            return;
        };
        // Checked under the lock, so a commit cannot slip between the check and the insert
        // unnoticed: its start moves the generation, which the next `latest` compares.
        if self.generation.load(Ordering::SeqCst) != generation {
            return;
        }
        let entry = (Arc::from(model_id), generation, Instant::now());
        map.insert(fleet_id, vehicle, name, entry);
    }

    /// Call before a transaction that may write a model.
    pub fn commit_started(&self) {
        self.committing.fetch_add(1, Ordering::SeqCst);
        self.generation.fetch_add(1, Ordering::SeqCst);
    }

    /// Call after that transaction ended (committed, rolled back or failed).
    pub fn commit_finished(&self) {
        self.generation.fetch_add(1, Ordering::SeqCst);
        self.committing.fetch_sub(1, Ordering::SeqCst);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::auth::Role;

    fn principal() -> Principal {
        Principal {
            fleet_id: 1,
            fleet: "f".into(),
            role: Role::Read,
            token_id: "t".into(),
        }
    }

    #[test]
    fn a_remembered_token_comes_back_until_tokens_are_forgotten() {
        let m = Memo::default();
        assert!(m.token(b"h").is_none());
        m.put_token(b"h".to_vec(), principal());
        assert_eq!(m.token(b"h"), Some(principal()));
        assert!(m.token(b"other").is_none());
        m.forget_tokens();
        assert!(m.token(b"h").is_none());
    }

    #[test]
    fn a_latest_id_is_used_only_under_the_generation_it_was_read_in() {
        let m = Memo::default();
        let g = m.read_generation().unwrap();
        m.put_latest(g, 1, "q1", "roll", "m1");
        assert_eq!(m.latest(1, "q1", "roll").as_deref(), Some("m1"));
        assert!(m.latest(2, "q1", "roll").is_none(), "another fleet");
        assert!(m.latest(1, "q1", "pitch").is_none());
        assert!(
            m.latest(1, "q1r", "oll").is_none(),
            "the parts are compared apart"
        );

        m.commit_started();
        assert!(
            m.latest(1, "q1", "roll").is_none(),
            "nothing while committing"
        );
        assert!(m.read_generation().is_none());
        m.commit_finished();
        assert!(m.latest(1, "q1", "roll").is_none(), "stale after a commit");

        // A read that began before a commit is not remembered after it.
        let g = m.read_generation().unwrap();
        m.commit_started();
        m.commit_finished();
        m.put_latest(g, 1, "q1", "roll", "old");
        assert!(m.latest(1, "q1", "roll").is_none());

        let g = m.read_generation().unwrap();
        m.put_latest(g, 1, "q1", "roll", "m2");
        assert_eq!(m.latest(1, "q1", "roll").as_deref(), Some("m2"));
    }

    #[test]
    fn latest_ids_stay_bounded_and_a_rewrite_does_not_count_twice() {
        let mut ids = LatestIds::default();
        let at = Instant::now();
        for _ in 0..3 {
            ids.insert(1, "q1", "roll", (Arc::from("m1"), 0, at));
        }
        assert_eq!(ids.len, 1);
        for k in 0..MAX_ENTRIES {
            ids.insert(2, &format!("v{k}"), "roll", (Arc::from("m"), 0, at));
        }
        // The table was full before the last insert, so it started again from that entry.
        assert_eq!(ids.len, 1);
        assert!(ids.get(1, "q1", "roll").is_none());
        let last = format!("v{}", MAX_ENTRIES - 1);
        assert!(ids.get(2, &last, "roll").is_some());
    }
}
