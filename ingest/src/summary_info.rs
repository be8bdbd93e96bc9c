//! `info` in milliseconds: what a recording says of itself, without reading
//! its messages, as `mcap info` and `ros2 bag info` answer.
//!
//! - **MCAP**: the footer and the summary section only (no chunk is
//!   opened): the Statistics record gives the message count, start and end,
//!   `channel_message_counts` the per-topic counts, Channels and Schemas the
//!   topics, encodings and definitions, the `rosbag2` Metadata record the
//!   distro and compression. Start and end are checked against the chunk
//!   indexes (`rewriter_a_0.mcap` has a message at log time 0 while its
//!   statistics say 1 ms: its writer takes 0 for "unset"), the wider span
//!   taken, and the disagreement said.
//! - **rosbag2 bag**: counts from `metadata.yaml` (per topic and in all);
//!   the time span from its storage files, not from `metadata.yaml`, whose
//!   `starting_time` and `duration` are wrong in several real bags (each
//!   `.db3`'s least and greatest `timestamp`, an index lookup where
//!   `timestamp_idx` exists; each MCAP's summary), with the disagreement
//!   said. A lone `.db3`: its rows counted per topic by sqlite (no payload
//!   decoded). A directory without `metadata.yaml`: each file's own figures.
//! - Whether a topic can be decoded is judged from its encodings and
//!   definition (see `TopicInfo::undecodable`); a payload that
//!   fails to decode is found only by reading it.
//!
//! When a summary is missing or damaged (no footer, a bad CRC, a malformed
//! record, no statistics; a storage file that cannot be counted), the
//! recording is read in full instead and the info says why. Every figure
//! names its source (`Sources`).

use std::path::PathBuf;

/// A figure and where it came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Figure {
    pub(crate) value: u64,
    pub(crate) source: &'static str,
}

impl Figure {
    pub(crate) fn new(value: u64, source: &'static str) -> Self {
        Figure { value, source }
    }
}

/// What one opened recording (one part of a merge) says of itself.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct PartFacts {
    pub(crate) path: PathBuf,
    pub(crate) message_count: Option<Figure>,
    /// Least and greatest log time, ns.
    pub(crate) start: Option<Figure>,
    pub(crate) end: Option<Figure>,
    /// The figures can be trusted without reading the messages.
    pub(crate) complete: bool,
    /// Why not, when not.
    pub(crate) missing: Option<String>,
    /// Disagreements between the sources, and how they were settled.
    pub(crate) notes: Vec<String>,
}

/// `ns` as seconds with nine decimals.
pub(crate) fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// Joins the distinct sources of `figures`, in order.
pub(crate) fn sources<'a>(figures: impl Iterator<Item = &'a Figure>) -> String {
    let mut seen: Vec<&str> = Vec::new();
    for f in figures {
        if !seen.contains(&f.source) {
            seen.push(f.source);
        }
    }
    seen.join(" + ")
}
