//! MCAP ingest from bytes: the bytes are written to a file, opened with
//! `meshwatch_ingest::open_with` and read to the end, with every type
//! decoded (`decode_other`) and a decompression cap of 4 MiB, so that any
//! allocation much larger than the input is one the cap failed to bound
//! (scripts/fuzz.sh runs with `-malloc_limit_mb=64`).
#![no_main]

#[path = "common.rs"]
mod common;

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use meshwatch_ingest::{open_with, OpenOptions};

fn path() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| common::scratch_dir("mcap").join("input.mcap"))
}

fuzz_target!(|data: &[u8]| {
    std::fs::write(path(), data).expect("the scratch file can be written");
    let options = OpenOptions {
        decode_other: true,
        max_chunk_bytes: 4 << 20,
        ..OpenOptions::default()
    };
    if let Ok(reader) = open_with(path(), &options) {
        common::drain(reader);
    }
});
