//! Where decoded numbers go: a per-topic tree of field paths, and the channel buffers.
//!
//! Every message encoding walks its payload and reports each numeric leaf as (path node,
//! value). Path nodes live in a [`PathTree`] per MCAP channel, so a field's name is built
//! once, the first time it is met; later messages find the node through a hash of
//! (parent node, field key), which keeps the per-field cost to one small-integer hash lookup.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Elements of one array (fixed, bounded or sequence) that become channels; the rest are read
/// past and counted in a warning.
pub const ARRAY_CAP: usize = 64;

/// A cheap hasher for small integer keys (FNV-1a over the written bytes). The keys are
/// (node, field) pairs the decoder makes itself, so hash flooding is not a concern.
#[derive(Default, Clone, Copy)]
pub struct Fnv(u64);

impl Hasher for Fnv {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        let mut h = if self.0 == 0 {
            0xcbf2_9ce4_8422_2325
        } else {
            self.0
        };
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        self.0 = h;
    }
    fn write_u32(&mut self, n: u32) {
        self.write(&n.to_le_bytes());
    }
    fn write_u64(&mut self, n: u64) {
        // One multiply-xor round is enough to spread (node << 32 | key).
        let h = (self.0 ^ n).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        self.0 = h ^ (h >> 29);
    }
}

/// Hash map with the [`Fnv`] hasher.
pub type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<Fnv>>;

/// What a path node means to the decoder beyond being a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// An ordinary field.
    Plain,
    /// `header.stamp.sec` (or `stamp.sec` on a log topic).
    StampSec,
    /// `header.stamp.nanosec` (or `stamp.nanosec` on a log topic).
    StampNanosec,
}

/// One field path, e.g. `angular_velocity.x` or `ranges[3]`.
#[derive(Debug)]
pub struct Node {
    /// The path below the topic; empty for the root.
    pub path: String,
    /// Output channel index, once a number arrived here.
    pub channel: Option<usize>,
    /// Special meaning.
    pub role: Role,
    /// Children found by name (JSON keys).
    named: HashMap<Box<str>, u32>,
}

/// The field paths of one MCAP channel.
#[derive(Debug)]
pub struct PathTree {
    nodes: Vec<Node>,
    keyed: FastMap<u64, u32>,
    /// Children of the root by small key, without hashing: most fields of most messages are
    /// top-level fields.
    root_direct: Vec<u32>,
    stamp_sec: &'static str,
    stamp_nanosec: &'static str,
}

/// Marks an array index in a key, so it never collides with a field key.
const INDEX_BIT: u32 = 1 << 31;

/// Root children with keys below this are found by index.
const ROOT_DIRECT: usize = 1024;

impl PathTree {
    /// An empty tree; `log_topic` selects `stamp.*` instead of `header.stamp.*` as the stamp.
    pub fn new(log_topic: bool) -> Self {
        let (stamp_sec, stamp_nanosec) = if log_topic {
            ("stamp.sec", "stamp.nanosec")
        } else {
            ("header.stamp.sec", "header.stamp.nanosec")
        };
        PathTree {
            nodes: vec![Node {
                path: String::new(),
                channel: None,
                role: Role::Plain,
                named: HashMap::new(),
            }],
            keyed: FastMap::default(),
            root_direct: Vec::new(),
            stamp_sec,
            stamp_nanosec,
        }
    }

    /// The root node (the whole message).
    pub const ROOT: u32 = 0;

    /// The node for a node id.
    pub fn node(&self, id: u32) -> &Node {
        &self.nodes[id as usize]
    }

    /// Records the output channel of a node.
    pub fn set_channel(&mut self, id: u32, channel: usize) {
        self.nodes[id as usize].channel = Some(channel);
    }

    fn push(&mut self, path: String) -> u32 {
        let role = if path == self.stamp_sec {
            Role::StampSec
        } else if path == self.stamp_nanosec {
            Role::StampNanosec
        } else {
            Role::Plain
        };
        self.nodes.push(Node {
            path,
            channel: None,
            role,
            named: HashMap::new(),
        });
        (self.nodes.len() - 1) as u32
    }

    fn field_path(&self, parent: u32, name: &str) -> String {
        let base = &self.nodes[parent as usize].path;
        if base.is_empty() {
            name.to_string()
        } else {
            format!("{base}.{name}")
        }
    }

    /// The child for field `key` (an index the caller keeps stable per parent, e.g. the field's
    /// position or number); `name` is asked for only when the child is new.
    pub fn field(&mut self, parent: u32, key: u32, name: impl FnOnce() -> String) -> u32 {
        let direct = parent == Self::ROOT && (key as usize) < ROOT_DIRECT;
        if direct
            && let Some(&id) = self.root_direct.get(key as usize)
            && id != u32::MAX
        {
            return id;
        }
        let k = (u64::from(parent) << 32) | u64::from(key & !INDEX_BIT);
        if direct {
            let id = match self.keyed.get(&k) {
                Some(id) => *id,
                None => {
                    let path = self.field_path(parent, &name());
                    let id = self.push(path);
                    self.keyed.insert(k, id);
                    id
                }
            };
            if self.root_direct.len() <= key as usize {
                self.root_direct.resize(key as usize + 1, u32::MAX);
            }
            self.root_direct[key as usize] = id;
            return id;
        }
        if let Some(id) = self.keyed.get(&k) {
            return *id;
        }
        let path = self.field_path(parent, &name());
        let id = self.push(path);
        self.keyed.insert(k, id);
        id
    }

    /// The child for a field found by name (JSON keys). Names are used raw: a key `a.b` is one
    /// field, never split.
    pub fn named(&mut self, parent: u32, name: &str) -> u32 {
        if let Some(id) = self.nodes[parent as usize].named.get(name) {
            return *id;
        }
        let path = self.field_path(parent, name);
        let id = self.push(path);
        self.nodes[parent as usize].named.insert(name.into(), id);
        id
    }

    /// The child for element `index` of an array node: `path[index]`.
    pub fn index(&mut self, parent: u32, index: usize) -> u32 {
        let key = INDEX_BIT | (index as u32 & !INDEX_BIT);
        let k = (u64::from(parent) << 32) | u64::from(key);
        if let Some(id) = self.keyed.get(&k) {
            return *id;
        }
        let path = format!("{}[{index}]", self.nodes[parent as usize].path);
        let id = self.push(path);
        self.keyed.insert(k, id);
        id
    }
}

/// What one message produced, before its time is known.
#[derive(Debug, Default)]
pub struct Scratch {
    /// (node, value) for each numeric leaf.
    pub numbers: Vec<(u32, f64)>,
    /// (node, text) for string leaves, collected only on log topics.
    pub texts: Vec<(u32, String)>,
    /// Collect strings (log topics only: strings are not channels).
    pub want_text: bool,
    /// Arrays that had more than [`ARRAY_CAP`] elements: (array node, length).
    pub capped: Vec<(u32, usize)>,
}

impl Scratch {
    /// Clears for the next message.
    pub fn clear(&mut self) {
        self.numbers.clear();
        self.texts.clear();
        self.capped.clear();
    }

    /// A numeric leaf.
    #[inline]
    pub fn number(&mut self, node: u32, value: f64) {
        self.numbers.push((node, value));
    }

    /// Notes an array longer than the cap.
    pub fn cap(&mut self, node: u32, len: usize) {
        self.capped.push((node, len));
    }
}

/// Full channel name from a topic prefix and a field path.
pub fn channel_name(prefix: &str, path: &str) -> String {
    match (prefix.is_empty(), path.is_empty()) {
        (true, _) => path.to_string(),
        (false, true) => prefix.to_string(),
        (false, false) => format!("{prefix}/{path}"),
    }
}

/// Seconds from a nanosecond count, as exactly as f64 allows: whole seconds and the
/// fraction are converted separately, so times near 1.6e18 ns keep their precision
/// instead of rounding the nanosecond count to f64 first.
pub fn ns_to_s(ns: i128) -> f64 {
    // Convert the magnitude so negative times are as exact as positive ones.
    let a = ns.unsigned_abs();
    // u64 division is much cheaper than u128's, and every real time fits.
    let v = match u64::try_from(a) {
        Ok(a) => (a / 1_000_000_000) as f64 + (a % 1_000_000_000) as f64 / 1e9,
        Err(_) => (a / 1_000_000_000) as f64 + (a % 1_000_000_000) as f64 / 1e9,
    };
    if ns < 0 { -v } else { v }
}

/// Sorts a channel by time where needed and drops samples that repeat a time stamp (the
/// first is kept). Times are integer nanoseconds, so the order is exact. Returns (was
/// unsorted, number dropped).
pub fn make_strictly_increasing(ns: &mut Vec<i64>, values: &mut Vec<f64>) -> (bool, usize) {
    if ns.windows(2).all(|w| w[0] < w[1]) {
        return (false, 0);
    }
    let unsorted = !ns.windows(2).all(|w| w[0] <= w[1]);
    let mut idx: Vec<usize> = (0..ns.len()).collect();
    if unsorted {
        // Stable: among equal times the first in file order is kept.
        idx.sort_by_key(|&i| ns[i]);
    }
    let mut out_ns = Vec::with_capacity(ns.len());
    let mut out_v = Vec::with_capacity(ns.len());
    for i in idx {
        if out_ns.last().is_none_or(|&l| ns[i] > l) {
            out_ns.push(ns[i]);
            out_v.push(values[i]);
        }
    }
    let dropped = ns.len() - out_ns.len();
    *ns = out_ns;
    *values = out_v;
    (unsorted, dropped)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_join_fields_with_dots_and_indices_with_brackets() {
        let mut t = PathTree::new(false);
        let a = t.field(PathTree::ROOT, 0, || "angular_velocity".into());
        let x = t.field(a, 0, || "x".into());
        let r = t.field(PathTree::ROOT, 1, || "ranges".into());
        let r3 = t.index(r, 3);
        assert_eq!(t.node(x).path, "angular_velocity.x");
        assert_eq!(t.node(r3).path, "ranges[3]");
        // The same key finds the same node without asking for the name again.
        assert_eq!(t.field(a, 0, || unreachable!()), x);
        let s = t.field(PathTree::ROOT, 2, || "header".into());
        let st = t.field(s, 0, || "stamp".into());
        let sec = t.field(st, 0, || "sec".into());
        assert_eq!(t.node(sec).role, Role::StampSec);
    }

    #[test]
    fn named_children_keep_dots_and_brackets_in_one_segment() {
        let mut t = PathTree::new(false);
        let a = t.named(PathTree::ROOT, "a.b");
        let b = t.named(PathTree::ROOT, "xyz[0]");
        assert_eq!(t.node(a).path, "a.b");
        assert_eq!(t.node(b).path, "xyz[0]");
        assert_eq!(t.named(PathTree::ROOT, "a.b"), a);
    }

    #[test]
    fn nanoseconds_convert_without_losing_epoch_precision() {
        let ns: i128 = 1_586_406_456_763_032_325;
        let t = ns_to_s(ns);
        // The nearest f64 to 1586406456.763032325 s (Python: float(Fraction(ns, 10**9))).
        assert_eq!(t, 1_586_406_456.763_032_4);
        assert_eq!(ns_to_s(-1), -1e-9);
    }

    #[test]
    fn unsorted_channels_are_sorted_and_repeated_times_dropped() {
        let mut t = vec![0, 2, 1, 2, 3];
        let mut v = vec![0.0, 20.0, 10.0, 21.0, 30.0];
        let (unsorted, dropped) = make_strictly_increasing(&mut t, &mut v);
        assert!(unsorted);
        assert_eq!(dropped, 1);
        assert_eq!(t, vec![0, 1, 2, 3]);
        assert_eq!(v, vec![0.0, 10.0, 20.0, 30.0]);
    }
}
