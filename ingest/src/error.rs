//! Why a recording could not be read ([`ReadError`]) or written
//! ([`WriteError`]).

use std::path::{Path, PathBuf};

use crate::bundled::SchemaTextError;
use crate::definition::DefError;

/// Why a recording could not be opened or read on.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not an MCAP file: {why}")]
    BadMcap { path: PathBuf, why: String },
    #[error("{path}: sqlite3: {source}")]
    Sqlite {
        path: PathBuf,
        #[source]
        source: rusqlite::Error,
    },
    #[error("{path}: {source}")]
    Yaml {
        path: PathBuf,
        #[source]
        source: serde_yaml::Error,
    },
    #[error("{path}: {source}")]
    Definition {
        path: PathBuf,
        #[source]
        source: DefError,
    },
    #[error("{path}: rosbag2 storage {storage:?} is not supported (sqlite3 and mcap are)")]
    UnsupportedStorage { path: PathBuf, storage: String },
    #[error("{path}: not a recording meshwatch knows (expected an .mcap or .db3 file or a rosbag2 directory)")]
    UnknownFormat { path: PathBuf },
    #[error("no recording given")]
    NoInput,
}

/// Why writing a log failed.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("MCAP: {0}")]
    Mcap(#[source] McapFailure),
    #[error("sqlite3: {0}")]
    Sqlite(#[from] rusqlite::Error),
    #[error("metadata.yaml: {0}")]
    Yaml(#[from] serde_yaml::Error),
    #[error(transparent)]
    Schema(#[from] SchemaTextError),
    #[error("topic {topic} was first written as {first}, now as {now}")]
    TopicTypeConflict {
        topic: String,
        first: &'static str,
        now: &'static str,
    },
    #[error("log time {log_time_ns} ns does not fit rosbag2's signed 64-bit timestamps")]
    TimeOutOfRange { log_time_ns: u64 },
    #[error("{path} already exists")]
    Exists { path: PathBuf },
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
