//! A rosbag2 directory without `metadata.yaml` (a recorder that crashed
//! leaves one behind; `ros2 bag reindex` repairs it): its storage files,
//! found and ordered as the reindexer finds them.
//!
//! `rosbag2_cpp`'s reindexer takes the directory entries whose whole name
//! matches `.+_(\d+)\.([a-zA-Z0-9])+` (`bag_0.db3`, `bag_12.mcap`; not
//! `bag.mcap`, not `bag_0.db3-wal`) and sorts them by the **number** `N`
//! (so `_2` before `_10`), not by name. meshwatch does the same for `.db3`
//! and `.mcap` files, and in addition takes file-compressed ones
//! (`bag_N.db3.zstd`, `bag_N.mcap.zstd`; the reindexer does not support
//! compressed bags). The files must all be of one storage (`.db3` or
//! `.mcap`). Numbers that skip (`_0`, `_1`, `_3`) or repeat are reported:
//! a file may be missing, and without `metadata.yaml` nothing says what it
//! held.

use std::path::{Path, PathBuf};

use crate::error::ReadError;

/// The storage files of a directory without `metadata.yaml`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct FoundStorage {
    /// In reindex order.
    pub(crate) files: Vec<PathBuf>,
    /// `sqlite3` or `mcap`.
    pub(crate) storage: &'static str,
    /// The number of each file, in the same order.
    pub(crate) numbers: Vec<u128>,
    /// What is odd in the numbering (gaps, repeats, not starting at 0).
    pub(crate) numbering_notes: Vec<String>,
}

/// A directory entry's name as a storage file: its number, storage and
/// whether it is zstd-compressed; `None` when the reindexer would not take it.
pub(crate) fn storage_file_number(name: &str) -> Option<(u128, &'static str, bool)> {
    let (name, compressed) = match name.strip_suffix(".zstd") {
        Some(n) => (n, true),
        None => (name, false),
    };
    let (stem, ext) = name.rsplit_once('.')?;
    if ext.is_empty() || !ext.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return None;
    }
    let (prefix, digits) = stem.rsplit_once('_')?;
    if prefix.is_empty() || digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let storage = match ext {
        "db3" => "sqlite3",
        "mcap" => "mcap",
        _ => return None,
    };
    // More digits than a u128 holds sort last, among themselves by text.
    let n = digits.parse::<u128>().unwrap_or(u128::MAX);
    Some((n, storage, compressed))
}

/// Finds the storage files of `dir` (which has no `metadata.yaml`).
pub(crate) fn find_storage(dir: &Path) -> Result<FoundStorage, ReadError> {
    let io = |source| ReadError::Io {
        path: dir.to_owned(),
        source,
    };
    let mut found: Vec<(u128, String, &'static str)> = Vec::new();
    let mut others: Vec<String> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if path.is_dir() {
            if path.join("metadata.yaml").is_file() {
                others.push(format!("{name}/ (a rosbag2 bag)"));
            }
            continue;
        }
        match storage_file_number(&name) {
            Some((n, storage, _)) if path.is_file() => found.push((n, name, storage)),
            _ => {
                let lower = name.to_ascii_lowercase();
                if [".mcap", ".db3", ".bag", ".mcap.zstd", ".db3.zstd"]
                    .iter()
                    .any(|e| lower.ends_with(e))
                {
                    others.push(name);
                }
            }
        }
    }
    others.sort();
    if found.is_empty() {
        return Err(ReadError::NoStorageFiles {
            dir: dir.to_owned(),
            recordings: others,
        });
    }
    found.sort_by(|a, b| (a.0, &a.1).cmp(&(b.0, &b.1)));
    let mut kinds: Vec<&'static str> = found.iter().map(|f| f.2).collect();
    kinds.dedup();
    kinds.sort_unstable();
    kinds.dedup();
    if kinds.len() > 1 {
        return Err(ReadError::MixedStorage {
            dir: dir.to_owned(),
            files: found.iter().map(|f| f.1.clone()).collect(),
        });
    }
    let numbers: Vec<u128> = found.iter().map(|f| f.0).collect();
    let mut numbering_notes = Vec::new();
    if numbers[0] != 0 {
        numbering_notes.push(format!(
            "the first storage file is numbered {}, not 0",
            numbers[0]
        ));
    }
    for w in numbers.windows(2) {
        if w[1] == w[0] {
            numbering_notes.push(format!("two storage files are numbered {}", w[0]));
        } else if w[1] > w[0] + 1 {
            let missing = if w[1] == w[0] + 2 {
                format!("number {} is", w[0] + 1)
            } else {
                format!("numbers {} to {} are", w[0] + 1, w[1] - 1)
            };
            numbering_notes.push(format!(
                "{missing} missing between storage files {} and {}",
                w[0], w[1]
            ));
        }
    }
    Ok(FoundStorage {
        files: found.iter().map(|f| dir.join(&f.1)).collect(),
        storage: kinds[0],
        numbers,
        numbering_notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_as_the_reindexer_matches_them() {
        assert_eq!(
            storage_file_number("bag_0.db3"),
            Some((0, "sqlite3", false))
        );
        assert_eq!(
            storage_file_number("a_b_12.mcap"),
            Some((12, "mcap", false))
        );
        assert_eq!(
            storage_file_number("x_3.db3.zstd"),
            Some((3, "sqlite3", true))
        );
        for no in [
            "bag.mcap",
            "bag_0.db3-wal",
            "_0.db3",
            "bag_.db3",
            "bag_0.",
            "bag_0.yaml",
            "bag_x.db3",
        ] {
            assert_eq!(storage_file_number(no), None, "{no}");
        }
    }

    #[test]
    fn files_sort_by_number_not_name_and_gaps_are_noted() {
        let dir = std::env::temp_dir().join(format!("meshwatch-reindex-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for n in [
            "b_10.db3",
            "b_2.db3",
            "b_0.db3",
            "b_1.db3",
            "notes.txt",
            "b_0.db3-wal",
        ] {
            std::fs::write(dir.join(n), b"").unwrap();
        }
        let found = find_storage(&dir).unwrap();
        let names: Vec<_> = found
            .files
            .iter()
            .map(|p| p.file_name().unwrap().to_str().unwrap().to_owned())
            .collect();
        assert_eq!(names, ["b_0.db3", "b_1.db3", "b_2.db3", "b_10.db3"]);
        assert_eq!(found.storage, "sqlite3");
        assert_eq!(
            found.numbering_notes,
            ["numbers 3 to 9 are missing between storage files 2 and 10"]
        );
        std::fs::write(dir.join("b_3.mcap"), b"").unwrap();
        assert!(matches!(
            find_storage(&dir),
            Err(ReadError::MixedStorage { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
