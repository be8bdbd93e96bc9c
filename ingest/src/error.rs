//! Why a recording could not be read ([`ReadError`]) or written
//! ([`WriteError`]).

use std::path::{Path, PathBuf};

use crate::bundled::SchemaTextError;
use crate::definition::DefError;

/// Why a recording could not be opened or read on.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// A file or directory could not be read.
    #[error("{path}: {source}")]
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
    #[error("{path}: sqlite3: {source}")]
    Sqlite {
        /// The file or directory.
        path: PathBuf,
        /// What the underlying library said.
        #[source]
        source: rusqlite::Error,
    },
    /// A `metadata.yaml` that does not parse.
    #[error("{path}: {source}")]
    Yaml {
        /// The file or directory.
        path: PathBuf,
        /// What the underlying library said.
        #[source]
        source: serde_yaml::Error,
    },
    /// A `--msg-path` directory with a definition that does not parse.
    #[error("{path}: {source}")]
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
    #[error("{path}: not a recording meshwatch knows (expected an .mcap or .db3 file or a rosbag2 directory)")]
    UnknownFormat {
        /// The file or directory.
        path: PathBuf,
    },
    /// No recording was given.
    #[error("no recording given")]
    NoInput,
}

/// Why writing a log failed.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// A file or directory could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the underlying library said.
        #[source]
        source: std::io::Error,
    },
    /// The `mcap` crate's writer failed.
    #[error("MCAP: {0}")]
    Mcap(#[source] McapFailure),
    /// sqlite3 failed.
    #[error("sqlite3: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// `metadata.yaml` could not be written.
    #[error("metadata.yaml: {0}")]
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
