//! A whole MCAP file's chunks, and what the report of a copy cut short says
//! of its messages: the accounting check that `truncated` (the paper's
//! sample, cut everywhere) and `hostile` (the TurtleBot sample, cut at a few
//! chunks) share. Losses are the report's `messages.skipped` entries `lost:
//! FILE: why` (exact), `lost (at least): ...` and `lost (count unknown, N
//! bytes): ...`.

use std::path::Path;

use serde_json::Value;

use crate::common;
use crate::mcap;

/// One chunk record of a whole file.
pub(crate) struct ChunkSpan {
    /// Where the chunk record starts.
    pub(crate) start: usize,
    /// Where the chunk record ends.
    pub(crate) end: usize,
    /// Where the message index records that follow it end.
    pub(crate) indexes_end: usize,
    /// How many messages its message index records list.
    pub(crate) messages: u64,
}

/// The chunks of a whole file in file order, and where its data section
/// ends (the data end record), when it has one.
pub(crate) fn chunk_spans(bytes: &[u8]) -> (Vec<ChunkSpan>, Option<usize>) {
    let mut chunks: Vec<ChunkSpan> = Vec::new();
    let mut data_end = None;
    for r in mcap::walk(bytes) {
        let end = r.offset + 9 + r.len as usize;
        match r.opcode {
            mcap::op::CHUNK => chunks.push(ChunkSpan {
                start: r.offset,
                end,
                indexes_end: end,
                messages: 0,
            }),
            mcap::op::MESSAGE_INDEX => {
                // Channel u16, then a u32 byte length of 16-byte (log time,
                // offset) entries.
                let body = &bytes[r.body_range()];
                let n = u32::from_le_bytes(body[2..6].try_into().expect("4 bytes"));
                let last = chunks.last_mut().expect("message indexes follow a chunk");
                last.indexes_end = end;
                last.messages += u64::from(n) / 16;
            }
            mcap::op::DATA_END => data_end = Some(r.offset),
            _ => {}
        }
    }
    (chunks, data_end)
}

/// What a report says of its messages.
#[derive(Debug)]
pub(crate) struct Counts {
    /// The exit code.
    pub(crate) code: i32,
    pub(crate) read: u64,
    pub(crate) used: u64,
    /// Skipped but read (ignored, undecodable, warnings): everything but
    /// the losses.
    pub(crate) skipped: u64,
    /// The report's losses, whether their count is only a lower bound, and
    /// their entries.
    pub(crate) lost: u64,
    pub(crate) lost_is_bound: bool,
    pub(crate) losses: Vec<String>,
}

/// `meshwatch analyze path --report report -q`, which must exit 0 or 2,
/// and the counts of its report.
pub(crate) fn analyse(path: &Path, report: &Path) -> Counts {
    let out = common::meshwatch()
        .arg("analyze")
        .arg(path)
        .arg("--report")
        .arg(report)
        .arg("-q")
        .output()
        .expect("meshwatch runs");
    let code = out.status.code().expect("meshwatch exits, not killed");
    assert!(
        matches!(code, 0 | 2),
        "{}: exit {code}\n{}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(report).expect("a report was written");
    let r: Value = serde_json::from_str(&text).expect("the report is JSON");
    let m = &r["messages"];
    let mut counts = Counts {
        code,
        read: m["read"].as_u64().expect("messages.read"),
        used: m["used"].as_u64().expect("messages.used"),
        skipped: 0,
        lost: 0,
        lost_is_bound: false,
        losses: Vec::new(),
    };
    for (reason, n) in m["skipped"].as_object().expect("messages.skipped") {
        let n = n.as_u64().expect("a count");
        if reason.starts_with("lost") {
            counts.lost += n;
            counts.lost_is_bound |= !reason.starts_with("lost: ");
            counts.losses.push(reason.clone());
        } else {
            counts.skipped += n;
        }
    }
    counts
}
