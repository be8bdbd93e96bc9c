//! ROS 1 bag ingest from bytes: the bytes are written to a `.bag` file,
//! opened with `meshwatch_ingest::open_with` and read to the end, with
//! every type decoded (`decode_other`) and a decompression cap of 4 MiB, so
//! that any allocation much larger than the input is one the cap failed to
//! bound (scripts/fuzz.sh runs with `-malloc_limit_mb=64`). An input that
//! does not start with the format 2.0 line gets it, so that the fuzzer
//! spends its time past the magic.
#![no_main]

#[path = "common.rs"]
mod common;

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use meshwatch_ingest::{open_with, OpenOptions};

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

fn path() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| common::scratch_dir("ros1bag").join("input.bag"))
}

fuzz_target!(|data: &[u8]| {
    let bytes = if data.starts_with(MAGIC) {
        data.to_vec()
    } else {
        [MAGIC, data].concat()
    };
    std::fs::write(path(), bytes).expect("the scratch file can be written");
    let options = OpenOptions {
        decode_other: true,
        max_chunk_bytes: 4 << 20,
        ..OpenOptions::default()
    };
    if let Ok(reader) = open_with(path(), &options) {
        common::drain(reader);
    }
});
