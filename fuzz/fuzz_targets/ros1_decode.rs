//! The ROS 1 decoder: any ros1msg definition, any payload.
//!
//! Input (see `common::split2`): a definition part, its first line the type
//! (`pkg/Type`), the rest the `message_definition` text (ROS 1's `.msg`
//! with `MSG:` sections); then the serialized message. Checks, besides "no
//! panic": the decoded value serialises to JSON, and decoding allocates no
//! more than the decoder's bound on a tree (`decoded_budget`, 128 times the
//! payload and 64 KiB) plus 64 KiB.
#![no_main]

#[path = "common.rs"]
mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use libfuzzer_sys::fuzz_target;
use meshwatch_ingest::{decode_ros1_value, decoded_budget, MsgRegistry};

/// Counts live and peak heap bytes.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

fuzz_target!(|data: &[u8]| {
    let (def, payload) = common::split2(data);
    let Ok(def) = std::str::from_utf8(def) else {
        return;
    };
    let (name, text) = def.split_once('\n').unwrap_or((def, ""));
    let Ok((layout, _)) = MsgRegistry::bundled().resolve_schema(name, "ros1msg", text.as_bytes())
    else {
        return;
    };
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let value = decode_ros1_value(&layout, payload);
    let peak = PEAK.load(Ordering::Relaxed) - before;
    let bound = decoded_budget(payload.len()) + (64 << 10);
    assert!(
        peak <= bound,
        "decoding {} payload bytes of {} allocated {peak} bytes (bound {bound})",
        payload.len(),
        layout.name
    );
    if let Ok(v) = value {
        serde_json::to_string(&v).expect("a decoded value serialises");
    }
});
