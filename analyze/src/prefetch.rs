//! Asking the memory for state before it is used: with a hundred robots a
//! received broadcast's detector state (its pair, its sender's history, the
//! pair's counts) is no longer in any cache, and each of them is a miss the
//! replay waits on (BENCHMARKS.md, *Large fleets*). The reading
//! lane has the next records' robots resolved already
//! ([`crate::ResolvedBroadcast`]), so the replay asks for a record's state a
//! few records ahead ([`crate::Replay::prefetch`]).
//!
//! A prefetch is a hint: it reads nothing and changes no result.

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
