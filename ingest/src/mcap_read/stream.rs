//! The data section of an MCAP file streamed as records: chunks loaded
//! through the summary's chunk indexes in log-time order, or, without them,
//! the top-level records read linearly; the chunks loaded held and merged
//! by log time under the held-bytes cap; a chunk that cannot be read
//! counted as a [`crate::Loss`] and the rest read on.

use std::io::{Read, Seek, SeekFrom};

use crate::error::ReadError;
use crate::mcap_records::{
    self as rec, count_messages, decompress, decompress_partial, index_chunk, op, parse_chunk,
    parse_message, ChunkError, MessageRef,
};
use crate::record::Record;

use super::summary::ChunkSpan;
use super::{record_end, McapReader};

pub(super) enum Mode {
    Indexed {
        chunks: Vec<ChunkSpan>,
        next: usize,
    },
    Linear {
        pos: u64,
        pending_loss: Option<usize>,
        ended: bool,
    },
}

/// A decompressed chunk (or one unchunked message) being handed out.
#[derive(Default)]
pub(super) struct Loaded {
    data: Vec<u8>,
    messages: Vec<MessageRef>,
    next: usize,
}

impl Loaded {
    fn head_time(&self) -> Option<u64> {
        self.messages.get(self.next).map(|m| m.log_time)
    }
}

impl McapReader {
    /// Hashes what is left of the file and notes per-message compression,
    /// once: at the end of the stream.
    fn finish_file(&mut self) {
        if self.finished {
            return;
        }
        self.finished = true;
        self.file.get_mut().finish();
        if let Some(note) = self.codec.note(false) {
            self.warn(None, note);
        }
    }

    /// Decompresses and indexes a chunk body into a [`Loaded`].
    fn load_chunk(&mut self, body: &[u8]) -> Result<Loaded, ChunkError> {
        let chunk = parse_chunk(body, false)?;
        let mut loaded = self.spare.pop().unwrap_or_default();
        loaded.next = 0;
        decompress(&chunk, self.ctx.max_chunk_bytes, &mut loaded.data)?;
        let mut declared = Vec::new();
        let framing = index_chunk(&loaded.data, &mut loaded.messages, |opcode, body| {
            if matches!(opcode, op::SCHEMA | op::CHANNEL) {
                declared.push((opcode, body.to_vec()));
            }
        });
        for (opcode, body) in declared {
            self.top_level_record(opcode, &body);
        }
        if let Err(at) = framing {
            let bytes = (loaded.data.len() - at) as u64;
            self.loss(
                format!(
                    "records of a chunk are malformed after byte {at} of {}",
                    loaded.data.len()
                ),
                None,
                false,
                bytes,
            );
        }
        Ok(loaded)
    }

    /// Reads and loads the indexed chunk `span`; a failure is a loss counted
    /// from the chunk's message index.
    fn load_indexed(&mut self, span: &ChunkSpan) -> Result<(), ReadError> {
        let fits = span
            .offset
            .checked_add(span.length)
            .is_some_and(|e| e <= self.file_size);
        let header = if fits {
            self.record_header(span.offset)?
        } else {
            None
        };
        let Some((opcode, len)) = header else {
            let n = self.indexed_count(span)?;
            self.loss(
                format!(
                    "chunk index points past the end of the file (offset {})",
                    span.offset
                ),
                n,
                false,
                span.length,
            );
            return Ok(());
        };
        if opcode != op::CHUNK || len.checked_add(9) != Some(span.length) {
            let n = self.indexed_count(span)?;
            self.loss(
                format!(
                    "chunk index points at no chunk of its length (offset {})",
                    span.offset
                ),
                n,
                false,
                span.length,
            );
            return Ok(());
        }
        if len > self.ctx.max_chunk_bytes {
            let n = self.indexed_count(span)?;
            let cap = self.ctx.max_chunk_bytes;
            self.loss(
                format!("chunk record of {len} bytes is more than the cap of {cap}"),
                n,
                false,
                span.length,
            );
            return Ok(());
        }
        let body = self.read_body(span.offset, len)?;
        let result = self.load_chunk(&body);
        self.body = body;
        match result {
            Ok(loaded) => self.active.push(loaded),
            Err(e) => {
                let n = self.indexed_count(span)?;
                self.loss(e.to_string(), n, false, span.length);
            }
        }
        Ok(())
    }

    /// How many messages a chunk's message index records list: their
    /// headers are read one by one, never the whole records.
    fn indexed_count(&mut self, span: &ChunkSpan) -> Result<Option<u64>, ReadError> {
        let Some(offset) = span.index_offset else {
            return Ok(Some(0)); // a chunk without message indexes holds none
        };
        let Some(end) = offset
            .checked_add(span.index_length)
            .filter(|&e| e <= self.file_size)
        else {
            return Ok(None);
        };
        let mut pos = offset;
        let mut n = 0u64;
        while pos < end {
            let Some((opcode, len)) = self.record_header(pos)? else {
                return Ok(None);
            };
            let Some(next) = record_end(pos, len).filter(|&e| e <= end) else {
                return Ok(None);
            };
            if opcode == op::MESSAGE_INDEX {
                // channel u16, then the entries' byte length u32
                let mut head = [0u8; 6];
                if len < 6 {
                    return Ok(None);
                }
                self.file
                    .seek(SeekFrom::Start(pos + 9))
                    .and_then(|_| self.file.read_exact(&mut head))
                    .map_err(|e| self.io_error(e))?;
                let bytes = u32::from_le_bytes(head[2..6].try_into().expect("4 bytes"));
                n += u64::from(bytes) / 16;
            }
            pos = next;
        }
        Ok(Some(n))
    }

    /// Reads top-level records from `pos` until a chunk or message is
    /// loaded or the data section ends.
    fn advance_linear(&mut self) -> Result<(), ReadError> {
        let Mode::Linear {
            mut pos,
            mut pending_loss,
            mut ended,
        } = self.mode
        else {
            unreachable!("linear mode")
        };
        while !ended && self.active.is_empty() {
            let Some((opcode, len)) = self.record_header(pos)? else {
                let left = self.file_size.saturating_sub(pos);
                self.loss(
                    format!(
                        "file cut off at byte {} (no data end record)",
                        self.file_size
                    ),
                    Some(0),
                    true,
                    left,
                );
                ended = true;
                break;
            };
            let Some(end) = record_end(pos, len).filter(|&e| e <= self.file_size) else {
                self.cut_record(opcode, pos, len)?;
                ended = true;
                break;
            };
            if opcode != op::MESSAGE_INDEX {
                pending_loss = None;
            }
            let cap = self.ctx.max_chunk_bytes;
            match opcode {
                op::MESSAGE | op::SCHEMA | op::CHANNEL | op::METADATA if len > cap => {
                    let name = rec::opcode_name(opcode);
                    let n = u64::from(opcode == op::MESSAGE);
                    self.loss(
                        format!("{name} record of {len} bytes is more than the cap of {cap}"),
                        Some(n),
                        false,
                        len + 9,
                    );
                }
                op::CHUNK if len > self.ctx.max_chunk_bytes => {
                    let cap = self.ctx.max_chunk_bytes;
                    let i = self.loss(
                        format!("chunk record of {len} bytes is more than the cap of {cap}"),
                        Some(0),
                        false,
                        len + 9,
                    );
                    pending_loss = Some(i);
                }
                op::CHUNK => {
                    let body = self.read_body(pos, len)?;
                    let result = self.load_chunk(&body);
                    self.body = body;
                    match result {
                        Ok(loaded) => self.active.push(loaded),
                        Err(e) => {
                            // Its message index records follow; they count it.
                            let i = self.loss(e.to_string(), Some(0), false, len + 9);
                            pending_loss = Some(i);
                        }
                    }
                }
                op::MESSAGE_INDEX => {
                    if let Some(i) = pending_loss {
                        let body = self.read_body(pos, len.min(6))?;
                        let n = rec::message_index_len(&body).unwrap_or(0);
                        self.body = body;
                        let l = &mut self.losses[i];
                        l.messages = Some(l.messages.unwrap_or(0) + n);
                    }
                }
                op::MESSAGE => {
                    let body = self.read_body(pos, len)?;
                    let mut loaded = self.spare.pop().unwrap_or_default();
                    loaded.next = 0;
                    loaded.messages.clear();
                    loaded.data.clear();
                    loaded.data.extend_from_slice(&body);
                    self.body = body;
                    if let Some((channel_id, log_time, _)) = parse_message(&loaded.data) {
                        loaded.messages.push(MessageRef {
                            log_time,
                            channel_id,
                            start: 22,
                            end: loaded.data.len(),
                        });
                        self.active.push(loaded);
                    } else {
                        self.loss("message record too short".into(), Some(1), false, len + 9);
                    }
                }
                op::SCHEMA | op::CHANNEL | op::METADATA => {
                    let body = self.read_body(pos, len)?;
                    self.top_level_record(opcode, &body);
                    self.body = body;
                }
                op::DATA_END | op::FOOTER => ended = true,
                _ => {}
            }
            pos = end;
        }
        self.mode = Mode::Linear {
            pos,
            pending_loss,
            ended,
        };
        Ok(())
    }

    /// The file ends inside the record at `pos`: count what can be counted.
    fn cut_record(&mut self, opcode: u8, pos: u64, len: u64) -> Result<(), ReadError> {
        let available = self.file_size.saturating_sub(pos).saturating_sub(9);
        let bytes = self.file_size.saturating_sub(pos);
        let name = rec::opcode_name(opcode);
        let reason = format!(
            "file cut off at byte {} inside a {name} record",
            self.file_size
        );
        match opcode {
            op::CHUNK => {
                let cap = self.ctx.max_chunk_bytes;
                let body = self.read_body(pos, available.min(cap))?;
                let n = match parse_chunk(&body, true) {
                    Ok(chunk) => count_messages(&decompress_partial(&chunk, cap)),
                    Err(_) => 0,
                };
                self.body = body;
                self.loss(reason, Some(n), true, bytes);
            }
            op::MESSAGE => {
                self.loss(reason, Some(1), true, bytes);
            }
            _ => {
                let _ = len;
                self.loss(reason, Some(0), true, bytes);
            }
        }
        Ok(())
    }

    /// Reads the next record into `record`.
    pub(crate) fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        while !self.done {
            // Indexed: load every chunk that may hold a message before the
            // earliest one waiting.
            if let Mode::Indexed { chunks, next } = &mut self.mode {
                let min_head = self.active.iter().filter_map(Loaded::head_time).min();
                if let Some(span) = chunks.get(*next) {
                    // Past the cap of bytes held, what is held goes out first.
                    let held: u64 = self.active.iter().map(|c| c.data.len() as u64).sum();
                    let within = self.active.is_empty()
                        || held.saturating_add(span.uncompressed_size)
                            <= self.ctx.max_held_chunk_bytes;
                    let overlaps = min_head.is_none_or(|t| span.start_time <= t);
                    if overlaps && !within {
                        self.over_budget = true;
                    }
                    if overlaps && within {
                        let span = span.clone();
                        *next += 1;
                        if let Err(e) = self.load_indexed(&span) {
                            self.done = true;
                            return Some(Err(e));
                        }
                        continue;
                    }
                }
            }
            let best = self
                .active
                .iter()
                .enumerate()
                .filter_map(|(i, c)| c.head_time().map(|t| (t, i)))
                .min();
            let Some((_, i)) = best else {
                // Nothing loaded: drop the drained, read on or end.
                self.spare.append(&mut self.active);
                match self.mode {
                    Mode::Indexed { .. } => self.done = true,
                    Mode::Linear { ended: true, .. } => self.done = true,
                    Mode::Linear { .. } => {
                        if let Err(e) = self.advance_linear() {
                            self.done = true;
                            return Some(Err(e));
                        }
                    }
                }
                continue;
            };
            let chunk = &mut self.active[i];
            let m = chunk.messages[chunk.next];
            chunk.next += 1;
            self.handed.note(m.log_time);
            let data = &chunk.data[m.start..m.end];
            let ok = match self.channels.get(&m.channel_id) {
                Some(chan) => {
                    self.codec
                        .decode_into(chan, &mut self.skipped, m.log_time, data, record)
                }
                None => {
                    self.skipped.add(
                        &format!("<channel {}>", m.channel_id),
                        "",
                        m.log_time,
                        "message on an undeclared channel".into(),
                        format!("message on undeclared channel {}", m.channel_id),
                    );
                    false
                }
            };
            if chunk.head_time().is_none() {
                let drained = self.active.remove(i);
                self.spare.push(drained);
            }
            if ok {
                return Some(Ok(()));
            }
        }
        self.finish_file();
        None
    }
}
