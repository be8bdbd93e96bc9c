//! rosbag2 bags: a directory holding `metadata.yaml` and storage files,
//! sqlite3 (`.db3`) or MCAP (`.mcap`).
//!
//! Written as Jazzy writes them (metadata version 9, sqlite schema version 4
//! with `message_definitions`), one storage file per bag. Read from metadata
//! version 1 on (fields added later default), sqlite3 storage opened
//! read-only; compressed bags ([`compression`]) and directories without
//! `metadata.yaml` ([`crate::reindex`]) too.

pub(crate) mod compression;
pub(crate) mod metadata;
mod read;
mod sqlite;
mod write;

pub(crate) use read::Rosbag2Reader;
pub(crate) use write::Rosbag2Writer;
