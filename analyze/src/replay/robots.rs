//! The robots of a log by id ([`RobotTable`]): every broadcast names its
//! sender, receiver and neighbours, so a name is looked up several times per
//! message, by hash rather than by comparing.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use crate::observer::RobotId;
use crate::schema::Broadcast;

/// The names of the robots, by id.
#[derive(Clone, Debug, Default)]
pub struct RobotTable {
    names: Vec<String>,
    /// Every broadcast names its sender, receiver and neighbours: this is
    /// looked up several times per message, so by hash, not by comparing.
    /// Names of up to 16 bytes (every name a fleet has in practice) are
    /// found in `short`; longer ones in `index`.
    short: ShortNames,
    index: HashMap<Box<str>, RobotId, BuildHasherDefault<NameHasher>>,
}

/// An open-addressing table of names of up to 16 bytes, each read as a
/// `u128` and its length ([`ShortNames::key`]): a lookup is a few loads, a
/// multiply and whole-key compares, where a byte-wise hash and `memcmp`
/// cost about a tenth of `analyze --report` (callgrind, BENCHMARKS.md).
#[derive(Clone, Debug, Default)]
struct ShortNames {
    /// Keys, with `lens`; the length is a power of two, at least twice the
    /// entries.
    keys: Vec<u128>,
    /// Each slot's name length, [`ShortNames::EMPTY`] for an empty slot.
    lens: Vec<u8>,
    ids: Vec<RobotId>,
    len: usize,
}

impl ShortNames {
    const EMPTY: u8 = u8::MAX;

    /// The name as two overlapping little-endian words, the first and the
    /// last bytes of it: with the length, that fixes every byte. `None` past
    /// 16 bytes.
    fn key(b: &[u8]) -> Option<(u128, u8)> {
        let n = b.len();
        let word = |at: usize, w: usize| -> u64 {
            let mut x = 0u64;
            for (k, &byte) in b[at..at + w].iter().enumerate() {
                x |= u64::from(byte) << (8 * k);
            }
            x
        };
        let (lo, hi) = match n {
            0..=3 => (word(0, n), 0),
            4..=7 => {
                let first = u32::from_le_bytes(b[..4].try_into().expect("4 bytes"));
                let last = u32::from_le_bytes(b[n - 4..].try_into().expect("4 bytes"));
                (u64::from(first) | u64::from(last) << 32, 0)
            }
            8..=16 => (
                u64::from_le_bytes(b[..8].try_into().expect("8 bytes")),
                u64::from_le_bytes(b[n - 8..].try_into().expect("8 bytes")),
            ),
            _ => return None,
        };
        Some((u128::from(lo) | u128::from(hi) << 64, n as u8))
    }

    /// The slot of `key`, or of the empty slot where it would go.
    fn slot(&self, (key, len): (u128, u8)) -> usize {
        let mask = self.keys.len() - 1;
        let h = ((key as u64) ^ ((key >> 64) as u64).rotate_left(29) ^ u64::from(len))
            .wrapping_mul(0x9e37_79b9_7f4a_7c15);
        // The top bits: a product's low bits see only the key's low bits.
        let mut i = (h >> (64 - self.keys.len().trailing_zeros())) as usize & mask;
        while self.lens[i] != Self::EMPTY && (self.keys[i] != key || self.lens[i] != len) {
            i = (i + 1) & mask;
        }
        i
    }

    fn get(&self, key: (u128, u8)) -> Option<RobotId> {
        if self.keys.is_empty() {
            return None;
        }
        let i = self.slot(key);
        (self.lens[i] != Self::EMPTY).then(|| self.ids[i])
    }

    fn insert(&mut self, key: (u128, u8), id: RobotId) {
        if 2 * (self.len + 1) > self.keys.len() {
            let old: Vec<((u128, u8), RobotId)> = (0..self.keys.len())
                .filter(|&i| self.lens[i] != Self::EMPTY)
                .map(|i| ((self.keys[i], self.lens[i]), self.ids[i]))
                .collect();
            let size = (2 * (self.len + 1)).next_power_of_two().max(16);
            self.keys = vec![0; size];
            self.lens = vec![Self::EMPTY; size];
            self.ids = vec![0; size];
            for (k, id) in old {
                let i = self.slot(k);
                (self.keys[i], self.lens[i], self.ids[i]) = (k.0, k.1, id);
            }
        }
        let i = self.slot(key);
        if self.lens[i] == Self::EMPTY {
            self.len += 1;
        }
        (self.keys[i], self.lens[i], self.ids[i]) = (key.0, key.1, id);
    }
}

/// FNV-1a: robot names are short, and a table holds a few hundred at most,
/// so a simple hash beats SipHash's set-up (names come from logs, but a
/// log that collides them on purpose only slows its own replay).
pub(crate) struct NameHasher(u64);

impl Default for NameHasher {
    fn default() -> Self {
        NameHasher(0xcbf2_9ce4_8422_2325)
    }
}

impl Hasher for NameHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        let mut h = self.0;
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        self.0 = h;
    }
}

impl RobotTable {
    /// A table with `names` in natural order (`robot2` before `robot10`).
    pub fn new<S: AsRef<str>>(names: &[S]) -> Self {
        let mut sorted: Vec<String> = names.iter().map(|s| s.as_ref().to_string()).collect();
        sorted.sort_by(|a, b| natural_cmp(a, b));
        sorted.dedup();
        let mut t = RobotTable::default();
        for n in sorted {
            t.id(&n);
        }
        t
    }

    /// The id of `name`, adding it when new.
    pub fn id(&mut self, name: &str) -> RobotId {
        let key = ShortNames::key(name.as_bytes());
        let known = match key {
            Some(k) => self.short.get(k),
            None => self.index.get(name).copied(),
        };
        if let Some(id) = known {
            return id;
        }
        let id = self.names.len() as RobotId;
        self.names.push(name.to_string());
        match key {
            Some(k) => self.short.insert(k, id),
            None => {
                self.index.insert(name.into(), id);
            }
        }
        id
    }

    /// The id of `name`, if the table has it.
    pub fn get(&self, name: &str) -> Option<RobotId> {
        self.get_bytes(name.as_bytes())
    }

    /// The id of the name whose UTF-8 bytes are `name`, if the table has
    /// it: a name as a payload holds it, found without checking or copying
    /// it first (bytes that are not UTF-8 are no name of the table's).
    pub fn get_bytes(&self, name: &[u8]) -> Option<RobotId> {
        match ShortNames::key(name) {
            Some(k) => self.short.get(k),
            None => std::str::from_utf8(name)
                .ok()
                .and_then(|s| self.index.get(s).copied()),
        }
    }

    /// The name of `id` (which the table gave out).
    pub fn name(&self, id: RobotId) -> &str {
        &self.names[id as usize]
    }

    /// Every name, by id.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// How many robots the table holds.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether the table is empty.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

/// Compares names with their digit runs as numbers: `robot2 < robot10`.
pub(crate) fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let key = |s: &str| -> Vec<(String, u64)> {
        let mut out = Vec::new();
        let mut text = String::new();
        let mut chars = s.chars().peekable();
        while let Some(c) = chars.next() {
            if c.is_ascii_digit() {
                let mut n = c.to_digit(10).unwrap_or(0) as u64;
                while let Some(d) = chars.peek().and_then(|d| d.to_digit(10)) {
                    n = n.saturating_mul(10).saturating_add(d as u64);
                    chars.next();
                }
                out.push((std::mem::take(&mut text), n));
            } else {
                text.push(c);
            }
        }
        out.push((text, 0));
        out
    };
    key(a).cmp(&key(b)).then_with(|| a.cmp(b))
}

/// A received broadcast's robots as ids, resolved from its names where the
/// record was read ([`ResolvedBroadcast::resolve`]; as the payload is
/// decoded, [`ResolvedBroadcast::start`] and
/// [`ResolvedBroadcast::add_neighbor`]), so that the replay's thread looks
/// up no name ([`Replay::push_received_at`](super::Replay::push_received_at)).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ResolvedBroadcast {
    pub(super) receiver: RobotId,
    pub(super) sender: RobotId,
    pub(super) neighbors: Vec<RobotId>,
}

impl ResolvedBroadcast {
    /// `robot`'s copy of `msg`, its names resolved in `table`, the table
    /// the replay was made with: false, and the replay resolves the copy
    /// itself, when a name is not in it, or when the replay sets the copy
    /// aside (no sender, the receiver's own, another robot's copy).
    pub fn resolve(&mut self, table: &RobotTable, robot: &str, msg: &Broadcast) -> bool {
        self.start(table, robot, msg.sender.as_bytes(), msg.receiver.as_bytes())
            && msg
                .neighbors
                .iter()
                .all(|n| self.add_neighbor(table, n.as_bytes()))
    }

    /// Starts [`ResolvedBroadcast::resolve`] from a payload's names, as
    /// UTF-8 bytes (unchecked: bytes that are not UTF-8 resolve to no
    /// robot): `robot`'s copy of `sender`'s broadcast addressed to
    /// `receiver`, with no neighbours yet. False as `resolve` is.
    pub fn start(
        &mut self,
        table: &RobotTable,
        robot: &str,
        sender: &[u8],
        receiver: &[u8],
    ) -> bool {
        if super::aside(robot.as_bytes(), sender, receiver).is_some() {
            return false;
        }
        let (Some(receiver), Some(sender)) = (table.get(robot), table.get_bytes(sender)) else {
            return false;
        };
        (self.receiver, self.sender) = (receiver, sender);
        self.neighbors.clear();
        true
    }

    /// The robot that received the copy.
    pub fn receiver(&self) -> RobotId {
        self.receiver
    }

    /// The robot that broadcast it.
    pub fn sender(&self) -> RobotId {
        self.sender
    }

    /// The sender's control neighbours, in the broadcast's order.
    pub fn neighbors(&self) -> &[RobotId] {
        &self.neighbors
    }

    /// Adds the next of the sender's neighbours, by its name's bytes: false
    /// when `table` does not have it.
    pub fn add_neighbor(&mut self, table: &RobotTable, name: &[u8]) -> bool {
        match table.get_bytes(name) {
            Some(id) => {
                self.neighbors.push(id);
                true
            }
            None => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_names_sort_naturally() {
        let t = RobotTable::new(&["robot10", "robot2", "robot1", "tb3_4", "robot2"]);
        assert_eq!(t.names(), ["robot1", "robot2", "robot10", "tb3_4"]);
    }

    #[test]
    fn names_short_and_long_keep_their_ids_as_the_table_grows() {
        let long = "a_robot_name_longer_than_fifteen_bytes";
        let mut names: Vec<String> = (0..500).map(|i| format!("robot{i}")).collect();
        names.extend(
            [
                "",
                "x",
                "abc",
                "abcd",
                "abcdefg",
                "abcdefgh",
                "fifteen_bytes__",
                "sixteen_bytes___",
            ]
            .map(String::from),
        );
        names.extend(["seventeen_bytes__", long].map(String::from));
        names.push(format!("{long}_2"));
        let mut t = RobotTable::default();
        for (i, n) in names.iter().enumerate() {
            assert_eq!(t.id(n), i as RobotId, "{n:?} is new");
        }
        for (i, n) in names.iter().enumerate() {
            assert_eq!(t.id(n), i as RobotId, "{n:?} again");
            assert_eq!(t.get(n), Some(i as RobotId));
            assert_eq!(t.name(i as RobotId), n);
        }
        assert_eq!(t.len(), names.len());
        // A name that differs only in its length (a trailing NUL), or in
        // one byte, is another name.
        for absent in [
            "robot",
            "robot5000",
            "robot1\0",
            "ab",
            "abce",
            "abcdefh",
            "fifteen_bytes_",
            "sixteen_bytes__",
            "sixteen_bytes___x",
        ] {
            assert_eq!(t.get(absent), None, "{absent:?}");
        }
        // By their bytes, as a payload holds them: the same ids, and bytes
        // that are not UTF-8 are no name, short or long.
        for (i, n) in names.iter().enumerate() {
            assert_eq!(t.get_bytes(n.as_bytes()), t.get(n), "{i}: {n:?}");
        }
        let mut bad = b"robot1".to_vec();
        bad[5] = 0xff;
        assert_eq!(t.get_bytes(&bad), None);
        let mut bad_long = long.as_bytes().to_vec();
        bad_long[20] = 0xc3;
        assert_eq!(t.get_bytes(&bad_long), None);
    }

    #[test]
    fn a_copy_resolves_from_bytes_as_from_its_names_and_is_set_aside_alike() {
        let t = RobotTable::new(&["r1", "r2", "r3"]);
        let copy = |sender: &str, receiver: &str, neighbors: &[&str]| Broadcast {
            sender: sender.into(),
            receiver: receiver.into(),
            neighbors: neighbors.iter().map(|n| n.to_string()).collect(),
            ..Broadcast::default()
        };
        let mut names = ResolvedBroadcast::default();
        assert!(names.resolve(&t, "r2", &copy("r1", "r2", &["r3", "r2"])));
        let ids = |n: &[&str]| -> Vec<RobotId> { n.iter().map(|n| t.get(n).unwrap()).collect() };
        assert_eq!(
            (names.receiver(), names.sender(), names.neighbors()),
            (
                t.get("r2").unwrap(),
                t.get("r1").unwrap(),
                &ids(&["r3", "r2"])[..]
            )
        );
        // Off the air (no receiver named) it is the robot's own copy.
        assert!(names.resolve(&t, "r2", &copy("r1", "", &[])));
        assert!(names.neighbors().is_empty());
        for (sender, receiver, neighbors) in [
            ("r1", "r3", &[][..]), // another robot's copy
            ("r2", "r2", &[]),     // the receiver's own
            ("", "r2", &[]),       // no sender
            ("r4", "r2", &[]),     // a sender the table lacks
            ("r1", "r2", &["r4"]), // a neighbour it lacks
        ] {
            let msg = copy(sender, receiver, neighbors);
            let aside = super::super::set_aside("r2", &msg).is_some();
            assert!(!names.resolve(&t, "r2", &msg), "{msg:?}");
            assert_eq!(
                names.start(&t, "r2", sender.as_bytes(), receiver.as_bytes()),
                !aside && sender != "r4",
                "{msg:?}"
            );
        }
        // A robot the table lacks receives nothing resolved.
        assert!(!names.resolve(&t, "r9", &copy("r1", "", &[])));
    }
}
