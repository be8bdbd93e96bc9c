//! What recordings hold (`meshwatch info`), from meshwatch-ingest.

use std::path::PathBuf;

use anyhow::Result;
use meshwatch_ingest::{DescribeOptions, Info, LogSource, OpenOptions};

/// Describes recordings (merged by log time when several): format, robots,
/// profile, topics and counts; `msg_paths`: directories of .msg files.
/// From the recordings' summaries, or, with `scan`, by reading every
/// message (also when a summary is missing or damaged).
pub fn describe(sources: &[LogSource], msg_paths: &[PathBuf], scan: bool) -> Result<Info> {
    let options = OpenOptions {
        msg_paths: msg_paths.to_vec(),
        ..Default::default()
    };
    Ok(meshwatch_ingest::describe_opts(
        sources,
        &options,
        DescribeOptions { scan },
    )?)
}

/// Whether something in the description was lost or could not be decoded.
pub fn damaged(info: &Info) -> bool {
    !info.losses.is_empty() || info.accounting.skipped > 0
}
