//! Maps keyed by small integers or addresses, looked up once per message:
//! a channel's id, a topic's `Arc`. SipHash guards a map against keys
//! chosen to collide, at a cost a per-message lookup feels (a few per cent
//! of reading a log, BENCHMARKS.md); these keys come from the recording
//! itself, and a log that collides them on purpose only slows its own read.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A hasher for one integer key: a multiply, its high bits folded down.
#[derive(Debug, Default)]
pub struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        let h = self.0.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        h ^ (h >> 32)
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = self.0.rotate_left(8) ^ u64::from(b);
        }
    }

    fn write_u16(&mut self, n: u16) {
        self.0 = u64::from(n);
    }

    fn write_u32(&mut self, n: u32) {
        self.0 = u64::from(n);
    }

    fn write_u64(&mut self, n: u64) {
        self.0 = n;
    }

    fn write_usize(&mut self, n: usize) {
        self.0 = n as u64;
    }
}

/// A `HashMap` keyed by an integer, hashed by [`IdHasher`].
pub type IdMap<K, V> = HashMap<K, V, BuildHasherDefault<IdHasher>>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_ids_spread_over_the_buckets() {
        // Dense ids (a recorder's 0, 1, 2, ...) and strided ones (addresses
        // 64 bytes apart) must not share their low bits.
        for stride in [1u64, 8, 64, 4096] {
            let mut low = std::collections::HashSet::new();
            for k in 0..256u64 {
                let mut h = IdHasher::default();
                h.write_u64(k * stride);
                low.insert(h.finish() & 255);
            }
            assert!(
                low.len() > 150,
                "stride {stride}: {} buckets of 256",
                low.len()
            );
        }
        let mut m: IdMap<u16, &str> = IdMap::default();
        m.insert(7, "seven");
        m.insert(65535, "last");
        assert_eq!(m.get(&7), Some(&"seven"));
        assert_eq!(m.get(&65535), Some(&"last"));
        assert_eq!(m.get(&8), None);
    }
}
