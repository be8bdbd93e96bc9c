//! Helpers shared by the fuzz targets (included with `#[path]`, not a crate).

#![allow(dead_code)]

use std::path::PathBuf;

/// Splits `data` into two parts: a little-endian `u16` length of the first
/// part, the first part (cut to what there is), the rest. Structure-aware
/// inputs (a definition and a payload, a `metadata.yaml` and a `.db3`) use
/// it; `fuzz/make_seeds.py` writes seeds in this form.
pub fn split2(data: &[u8]) -> (&[u8], &[u8]) {
    let Some((len, rest)) = data.split_first_chunk::<2>() else {
        return (&[], data);
    };
    let n = (u16::from_le_bytes(*len) as usize).min(rest.len());
    rest.split_at(n)
}

/// A scratch directory of this fuzzing process (on tmpfs when there is one),
/// emptied first.
pub fn scratch_dir(name: &str) -> PathBuf {
    let base = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let dir = base.join(format!("meshwatch-fuzz-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("the scratch directory can be made");
    dir
}

/// Reads a whole recording, as `meshwatch analyze` does, and asks it for
/// everything it reports. Nothing here may panic, whatever the file.
pub fn drain(mut reader: meshwatch_ingest::LogReader) {
    let _ = reader.metadata().len();
    let _ = reader.topics().len();
    let _ = reader.is_time_ordered();
    let _ = reader.format();
    let mut record = meshwatch_ingest::Record::default();
    // A hostile file cannot make the stream longer than its bytes allow;
    // the bound only keeps a bug from looking like a hang.
    for _ in 0..10_000_000u64 {
        match reader.next_into(&mut record) {
            Some(Ok(())) => {}
            Some(Err(e)) => {
                let _ = e.to_string();
                break;
            }
            None => break,
        }
    }
    for s in reader.skipped() {
        let _ = (s.reason.len(), s.first_error.len());
    }
    for l in reader.losses() {
        let _ = l.reason.len();
    }
    let a = reader.accounting();
    let _ = a.balances();
}
