//! Why a recording could not be read ([`ReadError`]) or written
//! ([`WriteError`]).
//!
//! Each variant's text says what was being done and where; the error it
//! wraps, if any, is its [`std::error::Error::source`] and is not repeated in
//! its text: the CLI prints the whole chain, so a text that repeated its
//! source printed the OS error twice.

use std::path::{Path, PathBuf};

use crate::bundled::SchemaTextError;
use crate::definition::DefError;

/// Why a recording could not be opened or read on.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// A file or directory could not be read.
    #[error("{path}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the underlying library said.
        #[source]
        source: std::io::Error,
    },
    /// A file that starts as an MCAP but is not one.
    #[error("{path}: not an MCAP file: {why}")]
    BadMcap {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// A `.db3` that sqlite3 cannot read.
    #[error("{path}: sqlite3")]
    Sqlite {
        /// The file or directory.
        path: PathBuf,
        /// What the underlying library said.
        #[source]
        source: SqliteError,
    },
    /// A `metadata.yaml` that does not parse.
    #[error("{path}")]
    Yaml {
        /// The file or directory.
        path: PathBuf,
        /// What the underlying library said.
        #[source]
        source: serde_yaml::Error,
    },
    /// A `--msg-path` directory with a definition that does not parse.
    #[error("{}", definition_context(path, source))]
    Definition {
        /// The directory.
        path: PathBuf,
        /// What is wrong with the definition.
        #[source]
        source: DefError,
    },
    /// A rosbag2 storage other than sqlite3 and mcap.
    #[error("{path}: rosbag2 storage {storage:?} is not supported (sqlite3 and mcap are)")]
    UnsupportedStorage {
        /// The file or directory.
        path: PathBuf,
        /// The storage identifier `metadata.yaml` names.
        storage: String,
    },
    /// Not a recording meshwatch knows.
    #[error("{path}: not a recording meshwatch knows (expected an .mcap or .db3 file, a file-compressed .mcap.zstd or .db3.zstd, a ROS 1 .bag, or a rosbag2 directory)")]
    UnknownFormat {
        /// The file or directory.
        path: PathBuf,
    },
    /// A SQLite write-ahead log or shared-memory file, given instead of the
    /// `.db3` it belongs to.
    #[error("{path}: a SQLite journal file of {db3}, not a recording: give {db3} (or its bag directory); sqlite reads this file beside it")]
    SqliteCompanion {
        /// The file given.
        path: PathBuf,
        /// The storage file it belongs to.
        db3: PathBuf,
    },
    /// A ROS 1 bag of a format other than 2.0: what it is and what to do.
    #[error("{path}: a ROS 1 bag of format {version}; meshwatch reads ROS 1 bags of format 2.0 (ROS 1's `rosbag` tools read older bags and write 2.0: `rosbag filter {path} OUT.bag True`, then give OUT.bag)")]
    Ros1Bag {
        /// The file.
        path: PathBuf,
        /// Its format version (`1.2`).
        version: String,
    },
    /// A file that starts as a ROS 1 bag of format 2.0 but is not one.
    #[error("{path}: not a ROS 1 bag: {why}")]
    BadRos1Bag {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// A bag's `metadata.yaml` given instead of its directory.
    #[error("{path}: the metadata.yaml of a rosbag2 bag; give the bag's directory instead: {dir}")]
    MetadataYamlPath {
        /// The file.
        path: PathBuf,
        /// The bag's directory.
        dir: PathBuf,
    },
    /// A directory with no `metadata.yaml` and no storage file the
    /// reindexer would take.
    #[error("{}", no_storage_text(dir, recordings))]
    NoStorageFiles {
        /// The directory.
        dir: PathBuf,
        /// Other recordings found in it (files, `name/` for bags).
        recordings: Vec<String>,
    },
    /// A directory without `metadata.yaml` whose storage files are not all
    /// of one storage.
    #[error("{dir}: no metadata.yaml, and its storage files mix sqlite3 and mcap ({}): give them as files", files.join(", "))]
    MixedStorage {
        /// The directory.
        dir: PathBuf,
        /// Its storage files.
        files: Vec<String>,
    },
    /// A zstd-compressed storage file that cannot be decompressed, or
    /// decompresses past the cap.
    #[error("{path}: zstd-compressed storage that cannot be used: {why}")]
    Decompression {
        /// The compressed file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// No recording was given.
    #[error("no recording given")]
    NoInput,
}

fn no_storage_text(dir: &Path, recordings: &[String]) -> String {
    let mut text = format!(
        "{}: a directory with no metadata.yaml and no storage files named NAME_N.db3 or \
         NAME_N.mcap (as `ros2 bag reindex` looks for)",
        dir.display()
    );
    if recordings.is_empty() {
        text.push_str("; it holds no recording");
    } else {
        text.push_str(&format!(
            "; it holds recordings: {}; give them as paths",
            recordings.join(", ")
        ));
    }
    text
}

/// The text of [`ReadError::Definition`]: the directory, unless the error
/// it wraps names it already (the directory itself could not be read).
fn definition_context(path: &Path, source: &DefError) -> String {
    match source {
        DefError::Io { path: p, .. } if Path::new(p) == path => "message definitions".to_owned(),
        _ => format!("message definitions in {}", path.display()),
    }
}

/// A sqlite error, ending the chain: rusqlite's own `source()` repeats its
/// text when sqlite gave no message ("Error code 11: The database disk
/// image is malformed" twice).
#[derive(Debug)]
pub struct SqliteError(pub rusqlite::Error);

impl std::fmt::Display for SqliteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for SqliteError {}

/// Why writing a log failed.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// A file or directory could not be written.
    #[error("{path}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the underlying library said.
        #[source]
        source: std::io::Error,
    },
    /// The `mcap` crate's writer failed.
    #[error("MCAP")]
    Mcap(#[source] McapFailure),
    /// sqlite3 failed.
    #[error("sqlite3")]
    Sqlite(#[source] SqliteError),
    /// `metadata.yaml` could not be written.
    #[error("metadata.yaml")]
    Yaml(#[from] serde_yaml::Error),
    /// A type with no bundled definition.
    #[error(transparent)]
    Schema(#[from] SchemaTextError),
    /// A topic written with two types.
    #[error("topic {topic} was first written as {first}, now as {now}")]
    TopicTypeConflict {
        /// The topic.
        topic: String,
        /// The type it was first written as.
        first: &'static str,
        /// The type it is written as now.
        now: &'static str,
    },
    /// A log time past rosbag2's range.
    #[error("log time {log_time_ns} ns does not fit rosbag2's signed 64-bit timestamps")]
    TimeOutOfRange {
        /// The log time, ns since the epoch.
        log_time_ns: u64,
    },
    /// The destination of a bag already exists.
    #[error("{path} already exists")]
    Exists {
        /// The destination.
        path: PathBuf,
    },
    /// A format meshwatch reads but does not write (ROS 1 bags).
    #[error("{path}: meshwatch does not write {format} recordings (it writes mcap, rosbag2-sqlite3 and rosbag2-mcap)")]
    UnsupportedFormat {
        /// The destination.
        path: PathBuf,
        /// The format's name ([`crate::Format::name`]).
        format: &'static str,
    },
}

impl From<rusqlite::Error> for WriteError {
    fn from(e: rusqlite::Error) -> Self {
        WriteError::Sqlite(SqliteError(e))
    }
}

impl WriteError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        WriteError::Io {
            path: path.to_owned(),
            source,
        }
    }

    /// An error of the `mcap` crate's writer.
    pub(crate) fn mcap(e: ::mcap::McapError) -> Self {
        WriteError::Mcap(McapFailure(e))
    }
}

/// What the `mcap` crate's writer reported, kept opaque so that its error
/// type is not part of this crate's API: it displays, and gives its source,
/// as the `mcap` error does.
#[derive(Debug)]
pub struct McapFailure(::mcap::McapError);

impl std::fmt::Display for McapFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for McapFailure {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}
