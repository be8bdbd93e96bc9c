//! What a file given to [`crate::open`] is, from its first bytes (never
//! its name): MCAP (`89 4D 43 41 50 30 0D 0A`), sqlite3 (`SQLite format
//! 3\0`, a rosbag2 `.db3`), a zstd frame (`28 B5 2F FD`: a file-compressed
//! `.db3.zstd` or `.mcap.zstd`), a ROS 1 bag (`#ROSBAG V2.0`), or one
//! meshwatch does not read but can name: an older ROS 1 bag (`#ROSRECORD
//! V1.2`) or a rosbag2 `metadata.yaml` (its first key
//! `rosbag2_bagfile_information`).

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::ReadError;
use crate::rosbag2::compression::is_zstd_frame;

pub(crate) const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
pub(crate) const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// What a file is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum FileKind {
    Mcap,
    Sqlite,
    Zstd,
    /// A ROS 1 bag of format 2.0, which meshwatch reads.
    Ros1Bag,
    /// A ROS 1 bag of another format, with its version (`1.2`).
    OldRos1Bag(String),
    MetadataYaml,
    Unknown,
}

/// The kind of the file at `path`.
pub(crate) fn sniff(path: &Path) -> Result<FileKind, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_owned(),
        source,
    };
    let mut head = [0u8; 512];
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(io(e)),
        }
    }
    Ok(kind_of(&head[..n]))
}

/// The kind of a file that starts with `head`.
pub(crate) fn kind_of(head: &[u8]) -> FileKind {
    if head.starts_with(MCAP_MAGIC) {
        return FileKind::Mcap;
    }
    if head.starts_with(SQLITE_MAGIC) {
        return FileKind::Sqlite;
    }
    if is_zstd_frame(head) {
        return FileKind::Zstd;
    }
    for magic in ["#ROSBAG V", "#ROSRECORD V"] {
        if let Some(rest) = head.strip_prefix(magic.as_bytes()) {
            let version: String = rest
                .iter()
                .take_while(|b| b.is_ascii_digit() || **b == b'.')
                .map(|&b| b as char)
                .collect();
            if magic == "#ROSBAG V" && version == "2.0" {
                return FileKind::Ros1Bag;
            }
            return FileKind::OldRos1Bag(version);
        }
    }
    let text = String::from_utf8_lossy(head);
    let first_key = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#') && *l != "---");
    if first_key.is_some_and(|l| l.starts_with("rosbag2_bagfile_information:")) {
        return FileKind::MetadataYaml;
    }
    FileKind::Unknown
}

/// The error for a file of a kind meshwatch names but does not read.
pub(crate) fn refuse(path: &Path, kind: FileKind) -> ReadError {
    match kind {
        FileKind::OldRos1Bag(version) => ReadError::Ros1Bag {
            path: path.to_owned(),
            version,
        },
        FileKind::MetadataYaml => ReadError::MetadataYamlPath {
            path: path.to_owned(),
            dir: match path.parent() {
                Some(p) if p.as_os_str().is_empty() => Path::new(".").to_owned(),
                Some(p) => p.to_owned(),
                None => Path::new(".").to_owned(),
            },
        },
        _ => match sqlite_companion(path) {
            Some(db3) => ReadError::SqliteCompanion {
                path: path.to_owned(),
                db3,
            },
            None => ReadError::UnknownFormat {
                path: path.to_owned(),
            },
        },
    }
}

/// The `.db3` a SQLite write-ahead log or shared-memory file belongs to
/// (`x.db3-wal`, `x.db3-shm`): sqlite reads them beside it.
fn sqlite_companion(path: &Path) -> Option<PathBuf> {
    let name = path.file_name()?.to_str()?;
    let db3 = name
        .strip_suffix("-wal")
        .or_else(|| name.strip_suffix("-shm"))?;
    db3.ends_with(".db3").then(|| path.with_file_name(db3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sqlite_journal_names_its_storage_file() {
        assert_eq!(
            sqlite_companion(Path::new("bag/run_0.db3-wal")),
            Some(PathBuf::from("bag/run_0.db3"))
        );
        assert_eq!(
            sqlite_companion(Path::new("run_0.db3-shm")),
            Some(PathBuf::from("run_0.db3"))
        );
        assert_eq!(sqlite_companion(Path::new("notes-wal")), None);
    }

    #[test]
    fn magic_bytes_name_the_kind() {
        assert_eq!(kind_of(b"\x89MCAP0\r\n\x01"), FileKind::Mcap);
        assert_eq!(kind_of(b"SQLite format 3\0xyz"), FileKind::Sqlite);
        assert_eq!(kind_of(&[0x28, 0xB5, 0x2F, 0xFD, 0]), FileKind::Zstd);
        assert_eq!(kind_of(b"#ROSBAG V2.0\n\0\0"), FileKind::Ros1Bag);
        assert_eq!(
            kind_of(b"#ROSRECORD V1.2\n"),
            FileKind::OldRos1Bag("1.2".into())
        );
        assert_eq!(
            kind_of(b"#ROSBAG V3.1\n"),
            FileKind::OldRos1Bag("3.1".into())
        );
        assert_eq!(
            kind_of(b"# comment\nrosbag2_bagfile_information:\n  version: 5\n"),
            FileKind::MetadataYaml
        );
        assert_eq!(kind_of(b"hello"), FileKind::Unknown);
        assert_eq!(kind_of(b""), FileKind::Unknown);
    }
}
