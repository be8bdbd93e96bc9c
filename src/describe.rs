//! What recordings hold (`meshwatch info`), from meshwatch-ingest.

use std::path::PathBuf;

use anyhow::Result;
use meshwatch_ingest::{Info, OpenOptions};

/// Describes recordings (merged by log time when several): format, robots,
/// profile, topics and counts; `msg_paths`: directories of .msg files.
pub fn describe(paths: &[PathBuf], msg_paths: &[PathBuf]) -> Result<Info> {
    let options = OpenOptions {
        msg_paths: msg_paths.to_vec(),
        ..Default::default()
    };
    Ok(meshwatch_ingest::describe_with(paths, &options)?)
}

/// Whether something in the description was lost or could not be decoded.
pub fn damaged(info: &Info) -> bool {
    !info.losses.is_empty() || info.accounting.skipped > 0
}
