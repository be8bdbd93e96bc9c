//! What recordings hold (`meshwatch info`), from meshwatch-ingest.

use anyhow::Result;
use meshwatch_ingest::{DescribeOptions, Info, LogSource};

use crate::load::Decoding;

/// Describes recordings (merged by log time when several): format, robots,
/// profile, topics and counts, and what reads each topic (the log schema,
/// or one of `decoding`'s mappings). From the recordings' summaries, or,
/// with `scan`, by reading every message (also when a summary is missing
/// or damaged).
pub fn describe(sources: &[LogSource], decoding: &Decoding, scan: bool) -> Result<Info> {
    let options = decoding.open_options(true);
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
