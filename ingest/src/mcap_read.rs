//! Reading an MCAP file as log-schema records, streaming, accounting for
//! every message it cannot use.
//!
//! With a summary that indexes its chunks, chunks are read through the
//! index in log-time order; chunks that overlap in time are merged, so the
//! stream is time-ordered. Without one (an unfinished recording, a file cut
//! off when a robot lost power, an unchunked file) the file is read
//! linearly: chunks in file order, each chunk's messages in log-time order.
//! Either way only the chunks being merged are held in memory, never the
//! file.
//!
//! A chunk that is cut off, has a bad CRC, does not decompress, decompresses
//! to another size than it declares, or declares more than the cap
//! ([`crate::OpenOptions::max_chunk_bytes`]) is skipped and recorded as a
//! [`Loss`], with its message count from the message index when there is
//! one, or from the whole message records of a cut-off chunk. The rest of
//! the file is read. The summary comes from the `mcap` crate's sans-io
//! `SummaryReader`; the records are parsed by [`crate::mcap_records`].

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ::mcap::records::Record as McapRecord;
use ::mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use ::mcap::{McapError, Summary};

use crate::mcap_records::{
    self as rec, count_indexed_messages, count_messages, decompress, decompress_partial,
    index_chunk, message_index_len, op, parse_chunk, parse_message, ChunkError, MessageRef,
};
use crate::read::{
    ChannelDecoder, DecodeContext, Loss, ReadError, Record, SkipCounter, Skipped, TopicInfo,
};

/// A chunk as the summary indexes it.
#[derive(Clone, Debug)]
struct ChunkSpan {
    start_time: u64,
    offset: u64,
    length: u64,
    index_offset: Option<u64>,
    index_length: u64,
}

enum Mode {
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
struct Loaded {
    data: Vec<u8>,
    messages: Vec<MessageRef>,
    next: usize,
}

impl Loaded {
    fn head_time(&self) -> Option<u64> {
        self.messages.get(self.next).map(|m| m.log_time)
    }
}

struct SchemaInfo {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

/// An open MCAP file; iterate it for records.
pub struct McapReader {
    path: PathBuf,
    file: BufReader<File>,
    file_size: u64,
    ctx: Arc<DecodeContext>,
    mode: Mode,
    schemas: HashMap<u16, SchemaInfo>,
    channels: HashMap<u16, ChannelDecoder>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    topics: Vec<TopicInfo>,
    declared: Option<u64>,
    skipped: SkipCounter,
    losses: Vec<Loss>,
    /// Chunks being merged, in load order (ties go to the earlier).
    active: Vec<Loaded>,
    spare: Vec<Loaded>,
    body: Vec<u8>,
    done: bool,
}

impl McapReader {
    /// Opens `path`, reads its summary (or, lacking one, scans its top-level
    /// records once for metadata and channels) and gets ready to stream.
    pub(crate) fn open(path: &Path, ctx: &Arc<DecodeContext>) -> Result<Self, ReadError> {
        let io_err = |source| ReadError::Io {
            path: path.to_owned(),
            source,
        };
        let mut file = BufReader::new(File::open(path).map_err(io_err)?);
        let file_size = file.get_ref().metadata().map_err(io_err)?.len();
        let mut magic = [0u8; 8];
        if file.read_exact(&mut magic).is_err() || &magic != rec::MAGIC {
            return Err(ReadError::BadMcap {
                path: path.to_owned(),
                why: "no MCAP magic at the start".into(),
            });
        }
        // A summary that cannot be read is the same as none: read linearly.
        let summary = read_summary(&mut file, file_size).ok().flatten();
        let mut reader = McapReader {
            path: path.to_owned(),
            file,
            file_size,
            ctx: ctx.clone(),
            mode: Mode::Linear {
                pos: 8,
                pending_loss: None,
                ended: false,
            },
            schemas: HashMap::new(),
            channels: HashMap::new(),
            metadata: BTreeMap::new(),
            topics: Vec::new(),
            declared: None,
            skipped: SkipCounter::default(),
            losses: Vec::new(),
            active: Vec::new(),
            spare: Vec::new(),
            body: Vec::new(),
            done: false,
        };
        match summary {
            Some(summary) if !summary.chunk_indexes.is_empty() => {
                reader.load_summary(&summary)?;
            }
            _ => reader.scan_top_level()?,
        }
        Ok(reader)
    }

    fn io_error(&self, source: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn load_summary(&mut self, summary: &Summary) -> Result<(), ReadError> {
        let counts = summary.stats.as_ref().map(|s| &s.channel_message_counts);
        self.declared = summary.stats.as_ref().map(|s| s.message_count);
        for (id, schema) in &summary.schemas {
            self.schemas.insert(
                *id,
                SchemaInfo {
                    name: schema.name.clone(),
                    encoding: schema.encoding.clone(),
                    data: schema.data.to_vec(),
                },
            );
        }
        let mut ids: Vec<_> = summary.channels.keys().copied().collect();
        ids.sort_unstable();
        for id in ids {
            let channel = &summary.channels[&id];
            let schema = channel
                .schema
                .as_ref()
                .map(|s| (s.encoding.as_str(), &s.data[..]));
            let type_name = channel.schema.as_ref().map_or("", |s| s.name.as_str());
            let decoder = ChannelDecoder::new(
                &channel.topic,
                type_name,
                &channel.message_encoding,
                schema,
                &self.ctx,
            );
            let count = counts.map(|c| c.get(&id).copied().unwrap_or(0));
            add_topic(&mut self.topics, &decoder, count);
            self.channels.insert(id, decoder);
        }
        for index in &summary.metadata_indexes {
            let mut buf = vec![0; usize::try_from(index.length.min(self.file_size)).unwrap_or(0)];
            self.file
                .seek(SeekFrom::Start(index.offset))
                .and_then(|_| self.file.read_exact(&mut buf))
                .map_err(|e| self.io_error(e))?;
            match parse_whole_record(&buf) {
                Some(Ok(McapRecord::Metadata(m))) => {
                    self.metadata.insert(m.name, m.metadata);
                }
                _ => self.losses.push(Loss {
                    file: self.path.clone(),
                    reason: format!(
                        "metadata index points at no metadata (offset {})",
                        index.offset
                    ),
                    messages: Some(0),
                    at_least: false,
                    bytes: index.length,
                }),
            }
        }
        let mut chunks: Vec<ChunkSpan> = summary
            .chunk_indexes
            .iter()
            .map(|c| ChunkSpan {
                start_time: c.message_start_time,
                offset: c.chunk_start_offset,
                length: c.chunk_length,
                index_offset: c.message_index_offsets.values().min().copied(),
                index_length: c.message_index_length,
            })
            .collect();
        chunks.sort_by_key(|c| (c.start_time, c.offset));
        self.mode = Mode::Indexed { chunks, next: 0 };
        Ok(())
    }

    /// One pass over the top-level records, skipping chunk bodies: metadata
    /// records and the schemas and channels declared outside chunks. A
    /// cut-off file ends the scan quietly; the streaming pass reports it.
    fn scan_top_level(&mut self) -> Result<(), ReadError> {
        let mut pos = 8;
        while let Some((opcode, len)) = self.record_header(pos)? {
            let end = pos + 9 + len;
            if end > self.file_size {
                break;
            }
            match opcode {
                op::METADATA | op::SCHEMA | op::CHANNEL => {
                    let body = self.read_body(pos, len)?;
                    self.top_level_record(opcode, &body);
                }
                op::DATA_END | op::FOOTER => break,
                _ => {}
            }
            pos = end;
        }
        Ok(())
    }

    fn top_level_record(&mut self, opcode: u8, body: &[u8]) {
        match ::mcap::parse_record(opcode, body) {
            Ok(McapRecord::Metadata(m)) => {
                self.metadata.entry(m.name).or_insert(m.metadata);
            }
            Ok(McapRecord::Schema { header, data }) => {
                self.schemas.entry(header.id).or_insert(SchemaInfo {
                    name: header.name,
                    encoding: header.encoding,
                    data: data.to_vec(),
                });
            }
            Ok(McapRecord::Channel(c)) => {
                self.add_channel(c.id, c.schema_id, &c.topic, &c.message_encoding)
            }
            _ => {}
        }
    }

    fn add_channel(&mut self, id: u16, schema_id: u16, topic: &str, encoding: &str) {
        if self.channels.contains_key(&id) {
            return; // repeated: the first declaration stands
        }
        let schema = self.schemas.get(&schema_id);
        let decoder = ChannelDecoder::new(
            topic,
            schema.map_or("", |s| s.name.as_str()),
            encoding,
            schema.map(|s| (s.encoding.as_str(), &s.data[..])),
            &self.ctx,
        );
        add_topic(&mut self.topics, &decoder, None);
        self.channels.insert(id, decoder);
    }

    /// Opcode and length of the record at `pos`; `None` past the end or
    /// when fewer than 9 bytes remain.
    fn record_header(&mut self, pos: u64) -> Result<Option<(u8, u64)>, ReadError> {
        if pos + 9 > self.file_size {
            return Ok(None);
        }
        let mut h = [0u8; 9];
        self.file
            .seek(SeekFrom::Start(pos))
            .and_then(|_| self.file.read_exact(&mut h))
            .map_err(|e| self.io_error(e))?;
        let len = u64::from_le_bytes(h[1..9].try_into().expect("8 bytes"));
        Ok(Some((h[0], len)))
    }

    /// The body of the record at `pos` (whose header said `len`); the
    /// caller has checked that it lies inside the file.
    fn read_body(&mut self, pos: u64, len: u64) -> Result<Vec<u8>, ReadError> {
        let mut body = std::mem::take(&mut self.body);
        body.resize(usize::try_from(len).unwrap_or(0), 0);
        self.file
            .seek(SeekFrom::Start(pos + 9))
            .and_then(|_| self.file.read_exact(&mut body))
            .map_err(|e| self.io_error(e))?;
        Ok(body)
    }

    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub fn skipped(&self) -> impl Iterator<Item = &Skipped> {
        self.skipped.values()
    }

    pub fn losses(&self) -> &[Loss] {
        &self.losses
    }

    /// The statistics' message count, when the file has a summary.
    pub fn declared_message_count(&self) -> Option<u64> {
        self.declared
    }

    pub fn is_indexed(&self) -> bool {
        matches!(self.mode, Mode::Indexed { .. })
    }

    fn loss(&mut self, reason: String, messages: Option<u64>, at_least: bool, bytes: u64) -> usize {
        self.losses.push(Loss {
            file: self.path.clone(),
            reason,
            messages,
            at_least,
            bytes,
        });
        self.losses.len() - 1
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
        let Some((opcode, len)) = self.record_header(span.offset)?.filter(|_| fits) else {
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

    /// How many messages a chunk's message index records list.
    fn indexed_count(&mut self, span: &ChunkSpan) -> Result<Option<u64>, ReadError> {
        let Some(offset) = span.index_offset else {
            return Ok(Some(0)); // a chunk without message indexes holds none
        };
        let len = span.index_length;
        if offset.checked_add(len).is_none_or(|e| e > self.file_size) || len > (1 << 30) {
            return Ok(None);
        }
        let mut buf = vec![0; len as usize];
        self.file
            .seek(SeekFrom::Start(offset))
            .and_then(|_| self.file.read_exact(&mut buf))
            .map_err(|e| self.io_error(e))?;
        Ok(Some(count_indexed_messages(&buf)))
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
            let end = pos.saturating_add(9).saturating_add(len);
            if end > self.file_size {
                self.cut_record(opcode, pos, len)?;
                ended = true;
                break;
            }
            if opcode != op::MESSAGE_INDEX {
                pending_loss = None;
            }
            match opcode {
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
                        let body = self.read_body(pos, len)?;
                        let n = message_index_len(&body).unwrap_or(0);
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
        let available = self.file_size - pos - 9;
        let bytes = self.file_size - pos;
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
                    if min_head.is_none_or(|t| span.start_time <= t) {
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
            let data = &chunk.data[m.start..m.end];
            let ok = match self.channels.get(&m.channel_id) {
                Some(chan) => chan.decode_into(&mut self.skipped, m.log_time, data, record),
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
        None
    }
}

/// Adds (or merges) a channel's topic, keeping the list sorted.
fn add_topic(topics: &mut Vec<TopicInfo>, decoder: &ChannelDecoder, count: Option<u64>) {
    match topics.binary_search_by(|t| t.topic.as_str().cmp(decoder.topic())) {
        Ok(i) => {
            let t = &mut topics[i];
            t.message_count = match (t.message_count, count) {
                (Some(a), Some(b)) => Some(a + b),
                (a, b) => a.or(b),
            };
        }
        Err(i) => topics.insert(
            i,
            TopicInfo {
                topic: decoder.topic().to_owned(),
                type_name: decoder.type_name().to_owned(),
                message_count: count,
                definition: decoder.definition(),
            },
        ),
    }
}

fn read_summary(file: &mut BufReader<File>, size: u64) -> Result<Option<Summary>, McapError> {
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Parses a buffer holding exactly one record: opcode, u64 length, body.
fn parse_whole_record(buf: &[u8]) -> Option<Result<McapRecord<'_>, McapError>> {
    let (&opcode, rest) = buf.split_first()?;
    let (len, body) = rest.split_first_chunk::<8>()?;
    let len = usize::try_from(u64::from_le_bytes(*len)).ok()?;
    Some(::mcap::parse_record(opcode, body.get(..len)?))
}
