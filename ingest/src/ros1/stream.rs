//! A ROS 1 bag's chunks, loaded and handed out as records: through the
//! index in log-time order, chunks that overlap merged (within the
//! held-bytes cap); or, without an index, scanned from the start in file
//! order. What cannot be read is a [`crate::Loss`], counted as well as the
//! bag allows: from the index's chunk infos, from the index data records
//! after a chunk, or from the whole message records of a cut-off chunk.

use super::chunk::{count_messages, decompress, decompress_partial, index_chunk, MessageRef};
use super::read::{ChunkSpan, Head, Ros1BagReader};
use super::records::{
    op, op_name, parse_chunk_header, parse_connection, parse_index_data, parse_message_data, Fields,
};
use crate::accounting::SkipCounter;
use crate::decoder::ChannelDecoder;
use crate::error::ReadError;
use crate::record::Record;

/// How the chunks are reached.
pub(super) enum Mode {
    /// Through the index: chunks by start time, then position.
    Indexed { chunks: Vec<ChunkSpan>, next: usize },
    /// From the start, record by record.
    Scan {
        pos: u64,
        /// A chunk that could not be read, whose index data records (which
        /// follow it) count what it held.
        pending: Option<Pending>,
        ended: bool,
    },
}

/// A loss waiting for the index data records after its chunk.
#[derive(Clone, Copy, Debug)]
pub(super) struct Pending {
    loss: usize,
    /// Messages of the chunk that were read nevertheless.
    found: u64,
    /// What its index data records have counted so far.
    counted: u64,
}

/// A decompressed chunk (or one message outside any) being handed out.
#[derive(Default)]
pub(super) struct Loaded {
    pub(super) data: Vec<u8>,
    messages: Vec<MessageRef>,
    next: usize,
}

impl Loaded {
    fn head_time(&self) -> Option<u64> {
        self.messages.get(self.next).map(|m| m.log_time)
    }
}

/// Why a chunk's records could not all be used.
enum ChunkFault {
    /// Nothing of it: the reason.
    Whole(String),
    /// Its records break off: the chunk with what came before, and why.
    Framing(Loaded, String),
}

impl Ros1BagReader {
    /// Reads the next record into `record`.
    pub(crate) fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        self.next_message(|chan, skipped, m, data| match chan {
            Some(chan) => chan.decode_into(skipped, m.log_time, data, record),
            None => {
                skipped.add(
                    &format!("<connection {}>", m.conn),
                    "",
                    m.log_time,
                    "message on an undeclared connection".into(),
                    format!("message on undeclared connection {}", m.conn),
                );
                false
            }
        })
    }

    /// The next message in order, given to `take` with its connection's
    /// decoder (`None` for an undeclared connection); `take` says whether
    /// it made a record of it (or counted it as skipped).
    fn next_message(
        &mut self,
        mut take: impl FnMut(Option<&ChannelDecoder>, &mut SkipCounter, &MessageRef, &[u8]) -> bool,
    ) -> Option<Result<(), ReadError>> {
        while !self.done {
            if let Err(e) = self.load_overlapping() {
                self.done = true;
                return Some(Err(e));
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
                    Mode::Indexed { ref chunks, next } if next < chunks.len() => {}
                    Mode::Indexed { .. } | Mode::Scan { ended: true, .. } => self.done = true,
                    Mode::Scan { .. } => {
                        if let Err(e) = self.advance_scan() {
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
            let ok = take(self.channels.get(&m.conn), &mut self.skipped, &m, data);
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

    /// Through the index: loads every chunk that may hold a message before
    /// the earliest one waiting, as long as the held bytes allow (at least
    /// one chunk is always held).
    fn load_overlapping(&mut self) -> Result<(), ReadError> {
        loop {
            let Mode::Indexed { chunks, next } = &self.mode else {
                return Ok(());
            };
            let Some(span) = chunks.get(*next).cloned() else {
                return Ok(());
            };
            let min_head = self.active.iter().filter_map(Loaded::head_time).min();
            if min_head.is_some_and(|t| span.start_ns > t) {
                return Ok(());
            }
            if !self.active.is_empty() {
                let held: u64 = self.active.iter().map(|c| c.data.len() as u64).sum();
                let size = self.chunk_size(&span)?;
                if held.saturating_add(size) > self.ctx.max_held_chunk_bytes {
                    self.over_budget = true;
                    return Ok(());
                }
            }
            if let Mode::Indexed { next, .. } = &mut self.mode {
                *next += 1;
            }
            self.load_indexed(&span)?;
        }
    }

    /// The uncompressed size a chunk declares (0 when its header cannot be
    /// read: loading it will say why), remembered.
    fn chunk_size(&mut self, span: &ChunkSpan) -> Result<u64, ReadError> {
        if let Some(size) = span.size {
            return Ok(size);
        }
        let size = match self.read_head(span.pos)? {
            Head::Whole { header, .. } => Fields::parse(&header)
                .as_ref()
                .and_then(parse_chunk_header)
                .map_or(0, |c| u64::from(c.size)),
            _ => 0,
        };
        if let Mode::Indexed { chunks, next } = &mut self.mode {
            if let Some(c) = chunks.get_mut(*next) {
                c.size = Some(size);
            }
        }
        Ok(size)
    }

    /// Reads and loads the indexed chunk `span`; what cannot be read of it
    /// is a loss counted from its chunk info.
    fn load_indexed(&mut self, span: &ChunkSpan) -> Result<(), ReadError> {
        let head = if span.pos < self.file_size {
            self.read_head(span.pos)?
        } else {
            Head::Cut { header: None }
        };
        let (header, data_pos, data_len) = match head {
            Head::Whole {
                header,
                data_pos,
                data_len,
                end,
            } if end <= self.file_size => (header, data_pos, data_len),
            _ => {
                self.loss(
                    format!(
                        "the index points at no whole record (chunk at byte {})",
                        span.pos
                    ),
                    Some(span.messages),
                    false,
                    0,
                );
                return Ok(());
            }
        };
        match self.load_chunk(&header, data_pos, data_len, span.pos)? {
            Ok(loaded) => {
                let found = loaded.messages.len() as u64;
                if found > span.messages {
                    self.warn(
                        None,
                        format!(
                            "the chunk at byte {} holds {found} messages, its chunk info says {}",
                            span.pos, span.messages
                        ),
                    );
                } else if found < span.messages {
                    self.loss(
                        format!(
                            "the chunk at byte {} holds {found} messages, its chunk info says {}",
                            span.pos, span.messages
                        ),
                        Some(span.messages - found),
                        false,
                        0,
                    );
                }
                self.active.push(loaded);
            }
            Err(ChunkFault::Whole(why)) => {
                self.loss(why, Some(span.messages), false, u64::from(data_len));
            }
            Err(ChunkFault::Framing(loaded, why)) => {
                let found = loaded.messages.len() as u64;
                let bytes = loaded.data.len() as u64;
                self.loss(why, Some(span.messages.saturating_sub(found)), false, bytes);
                self.active.push(loaded);
            }
        }
        Ok(())
    }

    /// Reads the chunk record whose header is `header` and decompresses
    /// and indexes its records; the connections inside it are declared.
    fn load_chunk(
        &mut self,
        header: &[u8],
        data_pos: u64,
        data_len: u32,
        pos: u64,
    ) -> Result<Result<Loaded, ChunkFault>, ReadError> {
        let fields = Fields::parse(header);
        let Some(chunk) = fields.as_ref().and_then(parse_chunk_header) else {
            let what = op_name(fields.as_ref().and_then(Fields::op));
            return Ok(Err(ChunkFault::Whole(format!(
                "no chunk at byte {pos}: a {what} record"
            ))));
        };
        let cap = self.ctx.max_chunk_bytes;
        if u64::from(data_len) > cap {
            return Ok(Err(ChunkFault::Whole(format!(
                "chunk record of {data_len} bytes is more than the cap of {cap}"
            ))));
        }
        self.note_compression(chunk.compression);
        let data = self.read_at(data_pos, data_len)?;
        let mut loaded = self.spare.pop().unwrap_or_default();
        loaded.next = 0;
        let result = decompress(chunk.compression, &data, chunk.size, cap, &mut loaded.data);
        self.data = data;
        if let Err(e) = result {
            loaded.messages.clear();
            self.spare.push(loaded);
            return Ok(Err(ChunkFault::Whole(format!("{e} (chunk at byte {pos})"))));
        }
        let mut declared = Vec::new();
        let framing = index_chunk(&loaded.data, &mut loaded.messages, |code, f, data| {
            if code == op::CONNECTION {
                declared.push((f.str("topic").map(str::to_owned), parse_owned(f, data)));
            }
        });
        for (topic, c) in declared {
            match c {
                Some((conn, topic, ty, def)) => self.add_connection(conn, &topic, &ty, &def, None),
                None => self.warn(
                    topic.as_deref(),
                    format!("a connection record in the chunk at byte {pos} is malformed"),
                ),
            }
        }
        Ok(match framing {
            Ok(()) => Ok(loaded),
            Err(at) => {
                let why = format!(
                    "records of the chunk at byte {pos} are malformed after byte {at} of {}",
                    loaded.data.len()
                );
                Err(ChunkFault::Framing(loaded, why))
            }
        })
    }

    /// Without an index: reads records from where the scan is until a
    /// chunk (or a message outside one) is loaded or the file ends.
    fn advance_scan(&mut self) -> Result<(), ReadError> {
        let Mode::Scan {
            mut pos,
            mut pending,
            mut ended,
        } = self.mode
        else {
            unreachable!("scan mode")
        };
        while !ended && self.active.is_empty() {
            if pos >= self.file_size {
                ended = true;
                if let Some(bag) = self.header.filter(|b| b.index_pos > self.file_size) {
                    self.loss(
                        format!(
                            "file cut off at byte {}: the index it declares at byte {} is missing",
                            self.file_size, bag.index_pos
                        ),
                        Some(0),
                        true,
                        0,
                    );
                }
                break;
            }
            let (header, data_pos, data_len, end) = match self.read_head(pos)? {
                Head::Whole {
                    header,
                    data_pos,
                    data_len,
                    end,
                } => (header, data_pos, data_len, end),
                Head::TooLarge { len, end } => {
                    let cap = self.ctx.max_chunk_bytes;
                    self.loss(
                        format!("a record header of {len} bytes at byte {pos} is more than the cap of {cap}"),
                        None,
                        false,
                        end.min(self.file_size) - pos,
                    );
                    pending = None;
                    pos = end;
                    continue;
                }
                Head::Cut { header } => {
                    let code = header
                        .as_deref()
                        .and_then(Fields::parse)
                        .as_ref()
                        .and_then(Fields::op);
                    self.cut_record(code.map(|c| (c, &[][..])), pos, 0, 0)?;
                    ended = true;
                    break;
                }
            };
            let fields = Fields::parse(&header);
            let code = fields.as_ref().and_then(Fields::op);
            if end > self.file_size {
                self.cut_record(code.map(|c| (c, &header[..])), pos, data_pos, data_len)?;
                ended = true;
                break;
            }
            if code != Some(op::INDEX_DATA) {
                pending = None;
            }
            let cap = self.ctx.max_chunk_bytes;
            match code {
                Some(op::CHUNK) => match self.load_chunk(&header, data_pos, data_len, pos)? {
                    Ok(loaded) => self.active.push(loaded),
                    Err(ChunkFault::Whole(why)) => {
                        let loss = self.loss(why, None, false, end - pos);
                        pending = Some(Pending {
                            loss,
                            found: 0,
                            counted: 0,
                        });
                    }
                    Err(ChunkFault::Framing(loaded, why)) => {
                        let found = loaded.messages.len() as u64;
                        let loss = self.loss(why, None, false, end - pos);
                        pending = Some(Pending {
                            loss,
                            found,
                            counted: 0,
                        });
                        self.active.push(loaded);
                    }
                },
                Some(op::INDEX_DATA) => {
                    let parsed = fields
                        .as_ref()
                        .and_then(|f| parse_index_data(f, u64::from(data_len)));
                    if let (Some(p), Some(idx)) = (pending.as_mut(), parsed) {
                        p.counted = p.counted.saturating_add(u64::from(idx.count));
                        self.losses[p.loss].messages = Some(p.counted.saturating_sub(p.found));
                    }
                }
                Some(op::CONNECTION) if u64::from(data_len) <= cap => {
                    let data = self.read_at(data_pos, data_len)?;
                    let parsed = fields.as_ref().and_then(|f| parse_owned(f, &data));
                    self.data = data;
                    match parsed {
                        Some((conn, topic, ty, def)) => {
                            self.add_connection(conn, &topic, &ty, &def, None)
                        }
                        None => self.warn(
                            None,
                            format!("the connection record at byte {pos} is malformed"),
                        ),
                    }
                }
                Some(op::MESSAGE_DATA) => self.load_lone_message(
                    fields.as_ref().and_then(parse_message_data),
                    data_pos,
                    data_len,
                    pos,
                )?,
                Some(op::CONNECTION) => self.warn(
                    None,
                    format!(
                        "the connection record at byte {pos} ({data_len} bytes) is more than the cap of {cap}: skipped"
                    ),
                ),
                Some(op::CHUNK_INFO | op::BAG_HEADER) => {}
                Some(other) => self.warn(
                    None,
                    format!("a record of unknown op 0x{other:02x} at byte {pos}: skipped"),
                ),
                None => {
                    self.loss(
                        format!("a record at byte {pos} has malformed header fields"),
                        None,
                        false,
                        end - pos,
                    );
                }
            }
            pos = end;
        }
        self.mode = Mode::Scan {
            pos,
            pending,
            ended,
        };
        Ok(())
    }

    /// A message data record outside any chunk (no recorder writes one,
    /// but the format allows it): loaded as a chunk of one message.
    fn load_lone_message(
        &mut self,
        message: Option<super::records::MessageData>,
        data_pos: u64,
        data_len: u32,
        pos: u64,
    ) -> Result<(), ReadError> {
        let cap = self.ctx.max_chunk_bytes;
        let Some(m) = message.filter(|_| u64::from(data_len) <= cap) else {
            self.loss(
                format!("the message data record at byte {pos} is malformed or over the cap"),
                Some(1),
                false,
                u64::from(data_len),
            );
            return Ok(());
        };
        let data = self.read_at(data_pos, data_len)?;
        let mut loaded = self.spare.pop().unwrap_or_default();
        loaded.next = 0;
        loaded.data.clear();
        loaded.data.extend_from_slice(&data);
        self.data = data;
        loaded.messages.clear();
        loaded.messages.push(MessageRef {
            log_time: m.time_ns,
            conn: m.conn,
            start: 0,
            end: loaded.data.len(),
        });
        self.active.push(loaded);
        Ok(())
    }

    /// The file ends inside the record at `pos` (its op and header, when
    /// they are whole): counts what can be counted.
    fn cut_record(
        &mut self,
        head: Option<(u8, &[u8])>,
        pos: u64,
        data_pos: u64,
        data_len: u32,
    ) -> Result<(), ReadError> {
        let bytes = self.file_size - pos;
        let reason = match head {
            Some((code, _)) => format!(
                "file cut off at byte {} inside its {} record at byte {pos}",
                self.file_size,
                op_name(Some(code))
            ),
            None => format!(
                "file cut off at byte {} inside its record at byte {pos}",
                self.file_size
            ),
        };
        let n = match head {
            Some((op::CHUNK, header)) => {
                let cap = self.ctx.max_chunk_bytes;
                let available = self.file_size.saturating_sub(data_pos).min(cap);
                let available = u32::try_from(available).unwrap_or(u32::MAX).min(data_len);
                let fields = Fields::parse(header);
                match fields.as_ref().and_then(parse_chunk_header) {
                    Some(c) => {
                        let compression = c.compression.to_owned();
                        self.note_compression(&compression);
                        let data = self.read_at(data_pos, available)?;
                        let part = decompress_partial(&compression, &data, c.size, cap);
                        self.data = data;
                        count_messages(&part)
                    }
                    None => 0,
                }
            }
            Some((op::MESSAGE_DATA, _)) => 1,
            _ => 0,
        };
        self.loss(reason, Some(n), true, bytes);
        Ok(())
    }
}

/// A message as the bag holds it: connection, log time, bytes.
#[cfg(test)]
pub(super) type RawMessage = (u32, u64, Vec<u8>);

#[cfg(test)]
impl Ros1BagReader {
    /// The next message as it is in the bag, undecoded: its connection,
    /// log time and bytes (for the reader's own tests, which must not
    /// depend on what the channel decoders make of ROS 1 payloads).
    pub(super) fn next_raw(&mut self) -> Option<Result<RawMessage, ReadError>> {
        let mut got = None;
        match self.next_message(|_, _, m, data| {
            got = Some((m.conn, m.log_time, data.to_vec()));
            true
        })? {
            Ok(()) => got.map(Ok),
            Err(e) => Some(Err(e)),
        }
    }
}

/// A connection record's fields, owned: `conn`, topic, type, definition.
fn parse_owned(header: &Fields<'_>, data: &[u8]) -> Option<(u32, String, String, Vec<u8>)> {
    let c = parse_connection(header, data)?;
    Some((
        c.conn,
        c.topic.to_owned(),
        c.type_name.to_owned(),
        c.definition.to_vec(),
    ))
}
