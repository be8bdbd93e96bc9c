//! rosbag2 ingest: the input is a `metadata.yaml` and a `.db3` (see
//! `common::split2`), written into a bag directory and read as a bag, then
//! the `.db3` read alone.
#![no_main]

#[path = "common.rs"]
mod common;

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use meshwatch_ingest::{open_with, OpenOptions};

fn dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| common::scratch_dir("rosbag2"))
}

fuzz_target!(|data: &[u8]| {
    let (yaml, db3) = common::split2(data);
    let dir = dir();
    std::fs::write(dir.join("metadata.yaml"), yaml).expect("scratch is writable");
    let db = dir.join("bag_0.db3");
    // sqlite keeps journals beside the file; a stale one must not leak
    // from one input into the next.
    for stale in ["bag_0.db3-journal", "bag_0.db3-wal", "bag_0.db3-shm"] {
        let _ = std::fs::remove_file(dir.join(stale));
    }
    std::fs::write(&db, db3).expect("scratch is writable");
    let options = OpenOptions {
        decode_other: true,
        max_chunk_bytes: 4 << 20,
        ..OpenOptions::default()
    };
    if let Ok(reader) = open_with(dir, &options) {
        common::drain(reader);
    }
    if let Ok(reader) = open_with(&db, &options) {
        common::drain(reader);
    }
});
