//! The summary section of an MCAP file: read record by record (its CRC
//! checked), loaded into the reader (schemas, channels, metadata through
//! their indexes, the chunk indexes the stream reads by), and what it says
//! of the file without reading the data ([`McapReader::facts`]). A summary
//! that cannot be used is the same as none: the file is read linearly.

use std::io::{BufReader, Read, Seek, SeekFrom};

use crate::error::ReadError;
use crate::hash::HashingFile;
use crate::mcap_records::{op, parse_footer, parse_metadata, Summary, FOOTER_AND_MAGIC};
use crate::summary_info::{seconds, Figure, PartFacts};

use super::stream::Mode;
use super::{record_end, McapReader, SchemaInfo};

/// A chunk as the summary indexes it.
#[derive(Clone, Debug)]
pub(super) struct ChunkSpan {
    pub(super) start_time: u64,
    pub(super) offset: u64,
    pub(super) length: u64,
    pub(super) uncompressed_size: u64,
    pub(super) index_offset: Option<u64>,
    pub(super) index_length: u64,
}

/// What the summary section gave, kept for [`McapReader::facts`].
#[derive(Clone, Debug, Default)]
pub(super) struct SummaryFacts {
    /// Statistics: message count, start and end log times.
    pub(super) stats: Option<(u64, u64, u64)>,
    /// Least start and greatest end of the chunk indexes.
    pub(super) chunk_bounds: Option<(u64, u64)>,
    /// Why there is no usable summary, when there is none.
    pub(super) missing: Option<String>,
}

impl McapReader {
    /// What the summary says, without reading the data
    /// ([`crate::summary_info`]).
    pub(crate) fn facts(&self) -> PartFacts {
        let f = &self.summary_facts;
        let mut notes = Vec::new();
        let (start, end) = match (f.stats, f.chunk_bounds) {
            (Some((n, s, e)), Some((cs, ce))) => {
                if n > 0 && (s != cs || e != ce) {
                    notes.push(format!(
                        "the statistics say log times {} to {}, the chunk indexes {} to {}: the wider span is taken",
                        seconds(s),
                        seconds(e),
                        seconds(cs),
                        seconds(ce)
                    ));
                }
                let source = if s == cs && e == ce {
                    "MCAP summary (statistics)"
                } else {
                    "MCAP summary (statistics and chunk indexes)"
                };
                if n == 0 {
                    (None, None)
                } else {
                    (
                        Some(Figure::new(s.min(cs), source)),
                        Some(Figure::new(e.max(ce), source)),
                    )
                }
            }
            (Some((n, s, e)), None) if n > 0 => (
                Some(Figure::new(s, "MCAP summary (statistics)")),
                Some(Figure::new(e, "MCAP summary (statistics)")),
            ),
            (None, Some((cs, ce))) => (
                Some(Figure::new(cs, "MCAP summary (chunk indexes)")),
                Some(Figure::new(ce, "MCAP summary (chunk indexes)")),
            ),
            _ => (None, None),
        };
        PartFacts {
            path: self.path.clone(),
            message_count: f
                .stats
                .map(|(n, _, _)| Figure::new(n, "MCAP summary (statistics)")),
            start,
            end,
            complete: f.missing.is_none() && f.stats.is_some(),
            missing: f.missing.clone(),
            notes,
        }
    }

    pub(super) fn load_summary(&mut self, summary: &Summary) -> Result<(), ReadError> {
        let counts = summary.stats.as_ref().map(|s| &s.channel_message_counts);
        self.declared = summary.stats.as_ref().map(|s| s.message_count);
        self.summary_facts.stats = summary
            .stats
            .as_ref()
            .map(|s| (s.message_count, s.message_start_time, s.message_end_time));
        if self.summary_facts.stats.is_none() {
            self.summary_facts.missing = Some("the summary has no statistics record".into());
        }
        // A summary that points outside the file cannot be taken at its
        // word (the reader counts what it loses there).
        if summary.chunk_indexes.iter().any(|c| {
            c.chunk_start_offset < 8
                || c.chunk_start_offset
                    .checked_add(c.chunk_length)
                    .is_none_or(|e| e > self.file_size)
        }) {
            self.summary_facts.missing = Some("a chunk index points outside the file".into());
        }
        self.summary_facts.chunk_bounds = summary
            .chunk_indexes
            .iter()
            .map(|c| (c.message_start_time, c.message_end_time))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
        for (id, schema) in &summary.schemas {
            self.schemas.insert(
                *id,
                SchemaInfo {
                    name: schema.name.clone(),
                    encoding: schema.encoding.clone(),
                    data: schema.data.clone(),
                },
            );
        }
        for (&id, channel) in &summary.channels {
            let count = counts.map(|c| c.get(&id).copied().unwrap_or(0));
            self.add_channel(
                id,
                channel.schema_id,
                &channel.topic,
                &channel.message_encoding,
                count,
            );
        }
        for index in &summary.metadata_indexes {
            let fits = index
                .offset
                .checked_add(index.length)
                .is_some_and(|e| e <= self.file_size);
            let parsed = if fits && index.length <= self.ctx.max_chunk_bytes {
                let mut buf = vec![0; usize::try_from(index.length).unwrap_or(0)];
                self.file
                    .seek(SeekFrom::Start(index.offset))
                    .and_then(|_| self.file.read_exact(&mut buf))
                    .map_err(|e| self.io_error(e))?;
                parse_whole_record(&buf)
                    .filter(|(opcode, _)| *opcode == op::METADATA)
                    .and_then(|(_, body)| parse_metadata(body))
            } else {
                None
            };
            match parsed {
                Some(m) => {
                    self.metadata.insert(m.name, m.metadata);
                }
                None => {
                    self.loss(
                        format!(
                            "metadata index {:?} points at no metadata record (offset {}, {} bytes)",
                            index.name, index.offset, index.length
                        ),
                        Some(0),
                        false,
                        index.length,
                    );
                }
            }
        }
        let mut chunks: Vec<ChunkSpan> = summary
            .chunk_indexes
            .iter()
            .map(|c| ChunkSpan {
                start_time: c.message_start_time,
                offset: c.chunk_start_offset,
                length: c.chunk_length,
                uncompressed_size: c.uncompressed_size,
                index_offset: c.message_index_start,
                index_length: c.message_index_length,
            })
            .collect();
        chunks.sort_by_key(|c| (c.start_time, c.offset));
        self.mode = Mode::Indexed { chunks, next: 0 };
        Ok(())
    }
}

/// The summary section, when the file ends in a footer that points at one
/// (its CRC checked when it has one) no larger than `cap`; otherwise why
/// there is none to use.
pub(super) fn read_summary(
    file: &mut BufReader<HashingFile>,
    size: u64,
    cap: u64,
) -> std::io::Result<Result<Summary, &'static str>> {
    let Some(footer_at) = size.checked_sub(FOOTER_AND_MAGIC).filter(|&p| p >= 8) else {
        return Ok(Err("the file is too short to end in a footer"));
    };
    let mut tail = [0u8; FOOTER_AND_MAGIC as usize];
    file.seek(SeekFrom::Start(footer_at))?;
    file.read_exact(&mut tail)?;
    let Some(footer) = parse_footer(&tail) else {
        return Ok(Err(
            "the file does not end in a footer (cut off or unfinished)",
        ));
    };
    let start = footer.summary_start;
    if start == 0 {
        return Ok(Err("the footer points at no summary section"));
    }
    if start < 8 || start > footer_at {
        return Ok(Err("the footer points outside the file"));
    }
    if footer_at - start > cap {
        return Ok(Err("the summary section is larger than the cap"));
    }
    // Record by record, never the whole section: the summary of an
    // hour-long log is 1.6 MB (its chunk indexes), which made the peak
    // memory grow with the log.
    file.seek(SeekFrom::Start(start))?;
    // The CRC covers the summary and the footer up to the CRC itself.
    let mut crc = crc32fast::Hasher::new();
    let mut summary = Summary::default();
    let mut body = Vec::new();
    let mut pos = start;
    while pos < footer_at {
        let mut head = [0u8; 9];
        if footer_at - pos < 9 {
            return Ok(Err("the summary section's records break off"));
        }
        file.read_exact(&mut head)?;
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        let Some(end) = record_end(pos, len).filter(|&e| e <= footer_at) else {
            return Ok(Err("the summary section's records break off"));
        };
        body.resize(len as usize, 0);
        file.read_exact(&mut body)?;
        crc.update(&head);
        crc.update(&body);
        if summary.add(head[0], &body, pos - start).is_err() {
            // malformed: the file is read linearly instead
            return Ok(Err("a summary record is malformed"));
        }
        pos = end;
    }
    if footer.summary_crc != 0 {
        crc.update(&tail[..9 + 16]);
        if crc.finalize() != footer.summary_crc {
            return Ok(Err("the summary's CRC does not match"));
        }
    }
    Ok(Ok(summary))
}

/// A buffer holding exactly one record: opcode and body.
fn parse_whole_record(buf: &[u8]) -> Option<(u8, &[u8])> {
    let (&opcode, rest) = buf.split_first()?;
    let (len, body) = rest.split_first_chunk::<8>()?;
    let len = usize::try_from(u64::from_le_bytes(*len)).ok()?;
    Some((opcode, body.get(..len)?))
}
