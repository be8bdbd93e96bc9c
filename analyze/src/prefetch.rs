//! Asking the memory for state before it is used: with a hundred robots a
//! received broadcast's detector state (its pair, its sender's history, the
//! pair's counts) is no longer in any cache, and each of them is a miss the
//! replay waits on (BENCHMARKS.md, *Large fleets*). The reading
//! lane has the next records' robots resolved already
//! ([`crate::ResolvedBroadcast`]), so the replay asks for a record's state a
//! few records ahead ([`crate::Replay::prefetch`]).
//!
//! A prefetch is a hint: it reads nothing and changes no result.

/// From this many robots a team's detector state no longer stays in the
/// caches, and asking for it ahead pays; with fewer it stays there, and the
/// hints only cost (BENCHMARKS.md, *Large fleets*: alternating A/Bs with and
/// without them, 10 robots slower with them, 30 the same, 100 over 600 s
/// faster).
const FROM_ROBOTS: usize = 50;

/// Whether a team of `robots` is asked for its state ahead.
#[inline]
pub(crate) fn pays(robots: usize) -> bool {
    robots >= FROM_ROBOTS
}

/// Asks for every cache line of `value` to be loaded.
#[inline]
pub(crate) fn lines_of<T>(value: &T) {
    let start = value as *const T as usize;
    let end = start + std::mem::size_of::<T>().max(1);
    let mut at = start & !(LINE - 1);
    while at < end {
        line(at);
        at += LINE;
    }
}

/// Asks for the cache line of `value` (its first) to be loaded.
#[inline]
pub(crate) fn first_line_of<T>(value: &T) {
    line(value as *const T as usize);
}

const LINE: usize = 64;

#[inline]
fn line(at: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: `prefetcht0` is a hint: it reads nothing into the program
        // and cannot fault, whatever the address (Intel SDM, PREFETCHh), and
        // SSE, which it needs, is in every x86_64 CPU. This is the crate's
        // only `unsafe`: stable Rust has no safe prefetch.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(at as *const i8) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hints_on_any_value_read_and_change_nothing() {
        let lines = [7u64; 100];
        lines_of(&lines);
        first_line_of(&lines);
        lines_of(&());
        lines_of(&lines[99]);
        assert_eq!(lines, [7u64; 100]);
    }

    #[test]
    fn large_teams_only_are_asked_for_ahead() {
        // The team sizes BENCHMARKS.md's A/Bs measured.
        assert!(!pays(10) && !pays(30));
        assert!(pays(100));
    }
}
