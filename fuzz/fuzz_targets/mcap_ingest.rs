//! MCAP ingest from bytes: the bytes are written to a file, opened with
//! `meshwatch_ingest::open_with` and read to the end, with every type
//! decoded (`decode_other`) and a decompression cap of 4 MiB, so that any
//! allocation much larger than the input is one the cap failed to bound
//! (scripts/fuzz.sh runs with `-malloc_limit_mb=64`). Read a second time
//! with received broadcasts' names as ids (`LogReader::resolve_names_in`),
//! it must give the same records, but for the names of those it resolved,
//! and the same skips.
#![no_main]

#[path = "common.rs"]
mod common;

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use libfuzzer_sys::fuzz_target;
use meshwatch_analyze::RobotTable;
use meshwatch_ingest::{open_with, Message, OpenOptions, Record};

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
    let (Ok(mut plain), Ok(mut resolving)) =
        (open_with(path(), &options), open_with(path(), &options))
    else {
        return;
    };
    let names: Vec<String> = (1..=10).map(|i| format!("robot{i}")).collect();
    resolving.resolve_names_in(Some(Arc::new(RobotTable::new(&names))));
    let (mut a, mut b) = (Record::default(), Record::default());
    for _ in 0..1_000_000u64 {
        match (plain.next_into(&mut a), resolving.next_into(&mut b)) {
            (Some(Ok(())), Some(Ok(()))) => {}
            (None, None) | (Some(Err(_)), Some(Err(_))) => break,
            (x, y) => panic!("the reads part: {x:?} against {y:?}"),
        }
        assert_eq!((&a.topic, a.log_time_ns), (&b.topic, b.log_time_ns));
        // By their `Debug` forms, which hold a NaN equal to itself.
        let same = |x: &dyn std::fmt::Debug, y: &dyn std::fmt::Debug| {
            assert_eq!(format!("{x:?}"), format!("{y:?}"))
        };
        match (b.resolved_names(), &a.message, &b.message) {
            (None, x, y) => same(x, y),
            (Some(_), Message::Broadcast(x), Message::Broadcast(y)) => same(
                &(&x.header, x.position, x.velocity, &x.obstacles),
                &(&y.header, y.position, y.velocity, &y.obstacles),
            ),
            (Some(_), x, y) => panic!("resolved names on {y:?}, read plainly as {x:?}"),
        }
    }
    assert_eq!(plain.skipped(), resolving.skipped());
});
