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
//! the file is read. The summary and every record are parsed by
//! [`crate::mcap_records`], each length checked against the bytes there are
//! before anything is allocated (the `mcap` crate's parsers allocate what a
//! string claims first). Chunks that overlap in time are held decompressed
//! together only up to [`crate::OpenOptions::max_held_chunk_bytes`]; past it
//! the reader hands out what it holds before loading more, and counts the
//! messages that come out of log-time order.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::accounting::{Loss, SkipCounter, Skipped, TopicInfo, Warning};
use crate::decoder::ChannelDecoder;
use crate::error::ReadError;
use crate::hash::{HashingFile, InputFile, InputHash};
use crate::mcap_records::{
    self as rec, count_messages, decompress, decompress_partial, index_chunk, op, parse_channel,
    parse_chunk, parse_footer, parse_message, parse_metadata, parse_schema, ChunkError, MessageRef,
    Summary, FOOTER_AND_MAGIC,
};
use crate::options::DecodeContext;
use crate::record::Record;
use crate::rosbag2::compression::{Decompressed, PayloadCodec, TempFile};
use crate::rosbag2::metadata::BagInfo;
use crate::summary_info::{seconds, Figure, PartFacts};

/// A chunk as the summary indexes it.
#[derive(Clone, Debug)]
struct ChunkSpan {
    start_time: u64,
    offset: u64,
    length: u64,
    uncompressed_size: u64,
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

/// What the summary section gave, kept for [`McapReader::facts`].
#[derive(Clone, Debug, Default)]
struct SummaryFacts {
    /// Statistics: message count, start and end log times.
    stats: Option<(u64, u64, u64)>,
    /// Least start and greatest end of the chunk indexes.
    chunk_bounds: Option<(u64, u64)>,
    /// Why there is no usable summary, when there is none.
    missing: Option<String>,
}

/// An open MCAP file; iterate it for records.
pub(crate) struct McapReader {
    path: PathBuf,
    file: BufReader<HashingFile>,
    /// The input's hash record (also for a decompressed file, whose
    /// compressed bytes were hashed when it was decompressed).
    hash: Option<InputHash>,
    /// The decompressed copy read, for a `.mcap.zstd`.
    temp: Option<TempFile>,
    /// Per-message zstd payloads ([`crate::rosbag2::compression`]).
    codec: PayloadCodec,
    /// Least and greatest log time of every message read.
    seen: Option<(u64, u64)>,
    summary_facts: SummaryFacts,
    finished: bool,
    distro: Option<String>,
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
    warnings: Vec<Warning>,
    /// The warnings already given, so that a repeated one is given once.
    warned: HashSet<Warning>,
    /// Overlapping chunks needed more than the held-bytes cap: some were
    /// read before chunks that start earlier.
    over_budget: bool,
    /// Log time of the last record handed out, and how many came before it.
    last_time: u64,
    out_of_order: u64,
    /// Chunks being merged, in load order (ties go to the earlier).
    active: Vec<Loaded>,
    spare: Vec<Loaded>,
    body: Vec<u8>,
    done: bool,
}

impl McapReader {
    /// Opens `path`, reads its summary (or, lacking one, scans its top-level
    /// records once for metadata and channels) and gets ready to stream;
    /// hashed as it is read when the context hashes inputs.
    pub(crate) fn open_input(path: &Path, ctx: &Arc<DecodeContext>) -> Result<Self, ReadError> {
        Self::open_named(path, path, ctx, ctx.input_hash(path, "mcap"), None)
    }

    /// A `.mcap.zstd` decompressed to `done`: read from there, named
    /// `path`; its hash (of the compressed bytes) is already complete.
    pub(crate) fn open_decompressed(
        path: &Path,
        done: Decompressed,
        hash: Option<InputHash>,
        ctx: &Arc<DecodeContext>,
    ) -> Result<Self, ReadError> {
        let mut r = Self::open_named(done.temp.path(), path, ctx, None, None)?;
        r.hash = hash;
        r.temp = Some(done.temp);
        Ok(r)
    }

    /// Reads `open_path`, naming it `path` in what it reports; `hash` is
    /// fed as it is read (complete once the reader is exhausted); `None`
    /// for a look at its topics or summary.
    pub(crate) fn open_named(
        open_path: &Path,
        path: &Path,
        ctx: &Arc<DecodeContext>,
        hash: Option<InputHash>,
        temp: Option<TempFile>,
    ) -> Result<Self, ReadError> {
        let io_err = |source| ReadError::Io {
            path: path.to_owned(),
            source,
        };
        let mut file = BufReader::new(HashingFile::new(
            File::open(open_path).map_err(io_err)?,
            hash.clone(),
        ));
        let file_size = file.get_ref().metadata().map_err(io_err)?.len();
        let mut magic = [0u8; 8];
        if file.read_exact(&mut magic).is_err() || &magic != rec::MAGIC {
            return Err(ReadError::BadMcap {
                path: path.to_owned(),
                why: "no MCAP magic at the start".into(),
            });
        }
        // A summary that cannot be read is the same as none: read linearly.
        let cap = ctx
            .max_chunk_bytes
            .max(crate::options::DEFAULT_MAX_CHUNK_BYTES);
        let (summary, missing) = match read_summary(&mut file, file_size, cap) {
            Ok(Ok(s)) => (Some(s), None),
            Ok(Err(why)) => (None, Some(why.to_owned())),
            Err(e) => (None, Some(format!("the summary could not be read ({e})"))),
        };
        let mut reader = McapReader {
            path: path.to_owned(),
            file,
            hash,
            temp,
            codec: PayloadCodec::new(false, ctx.max_chunk_bytes),
            seen: None,
            summary_facts: SummaryFacts {
                missing,
                ..SummaryFacts::default()
            },
            finished: false,
            distro: None,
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
            skipped: SkipCounter::new(path),
            losses: Vec::new(),
            warnings: Vec::new(),
            warned: HashSet::new(),
            over_budget: false,
            last_time: 0,
            out_of_order: 0,
            active: Vec::new(),
            spare: Vec::new(),
            body: Vec::new(),
            done: false,
        };
        match summary {
            Some(summary) if !summary.chunk_indexes.is_empty() => {
                reader.load_summary(&summary)?;
            }
            Some(summary) => {
                // No chunk indexes (an unchunked file, or no messages):
                // read linearly, but the statistics still say what it holds.
                reader.summary_facts.stats = summary
                    .stats
                    .as_ref()
                    .map(|s| (s.message_count, s.message_start_time, s.message_end_time));
                if reader.summary_facts.stats.is_none() {
                    reader.summary_facts.missing =
                        Some("the summary has no statistics record".into());
                }
                reader.scan_top_level()?;
            }
            None => reader.scan_top_level()?,
        }
        if reader
            .rosbag2_field("compression_mode")
            .is_some_and(|m| m.eq_ignore_ascii_case("message"))
        {
            reader.codec = PayloadCodec::new(true, ctx.max_chunk_bytes);
        }
        reader.distro = reader.rosbag2_field("ros_distro");
        Ok(reader)
    }

    /// A field of the bag metadata rosbag2 stores in the `rosbag2` metadata
    /// record (`serialized_metadata`), when there is one; empty is none.
    fn rosbag2_field(&self, field: &str) -> Option<String> {
        let text = self.metadata.get("rosbag2")?.get("serialized_metadata")?;
        let info = BagInfo::from_yaml_inner(text).ok()?;
        let value = match field {
            "ros_distro" => info.ros_distro?,
            "compression_mode" => info.compression_mode,
            "compression_format" => info.compression_format,
            _ => return None,
        };
        (!value.trim().is_empty()).then_some(value)
    }

    /// `ros_distro` of the `rosbag2` metadata record, when it says (an
    /// empty one says nothing).
    pub(crate) fn distro(&self) -> Option<&str> {
        self.distro.as_deref()
    }

    /// Per-message or per-file compression, when the file is compressed
    /// beyond its chunks.
    pub(crate) fn compression(&self) -> Option<String> {
        if self.temp.is_some() {
            return Some("zstd per file".into());
        }
        if self.codec.declared() {
            return Some("zstd per message".into());
        }
        (self.codec.frames > 0).then(|| "zstd per message, not declared".into())
    }

    /// Sets whether the bag's metadata declares per-message compression.
    pub(crate) fn declare_message_compression(&mut self, declared: bool) {
        if declared {
            self.codec = PayloadCodec::new(true, self.ctx.max_chunk_bytes);
        }
    }

    /// Least and greatest log time of every message read so far.
    pub(crate) fn seen_time_bounds(&self) -> Option<(u64, u64)> {
        self.seen
    }

    /// The file read, with its hash once the reader is exhausted.
    pub(crate) fn inputs(&self) -> Vec<InputFile> {
        match &self.hash {
            Some(h) => vec![h.get()],
            None => vec![InputFile {
                path: self.path.clone(),
                role: "mcap".into(),
                bytes: self.file_size,
                sha256: None,
                error: None,
            }],
        }
    }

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

    fn io_error(&self, source: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn load_summary(&mut self, summary: &Summary) -> Result<(), ReadError> {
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

    /// One pass over the top-level records, skipping chunk bodies: metadata
    /// records and the schemas and channels declared outside chunks. A
    /// cut-off file ends the scan quietly; the streaming pass reports it.
    fn scan_top_level(&mut self) -> Result<(), ReadError> {
        let mut pos = 8;
        while let Some((opcode, len)) = self.record_header(pos)? {
            let Some(end) = record_end(pos, len).filter(|&e| e <= self.file_size) else {
                break;
            };
            match opcode {
                op::METADATA | op::SCHEMA | op::CHANNEL if len <= self.ctx.max_chunk_bytes => {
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

    /// A schema, channel or metadata record outside the summary; a
    /// malformed one is a warning (its messages, if any, are then counted
    /// as on an undeclared channel).
    fn top_level_record(&mut self, opcode: u8, body: &[u8]) {
        let ok = match opcode {
            op::METADATA => parse_metadata(body).map(|m| {
                self.metadata.entry(m.name).or_insert(m.metadata);
            }),
            op::SCHEMA => parse_schema(body).map(|s| {
                self.schemas.entry(s.id).or_insert(SchemaInfo {
                    name: s.name.to_owned(),
                    encoding: s.encoding.to_owned(),
                    data: s.data.to_vec(),
                });
            }),
            op::CHANNEL => parse_channel(body)
                .map(|c| self.add_channel(c.id, c.schema_id, c.topic, c.message_encoding, None)),
            _ => Some(()),
        };
        if ok.is_none() {
            self.warn(
                None,
                format!(
                    "a {} record of {} bytes is malformed (a length in it runs past its end)",
                    rec::opcode_name(opcode),
                    body.len()
                ),
            );
        }
    }

    fn warn(&mut self, topic: Option<&str>, message: String) {
        let w = Warning {
            file: self.path.clone(),
            topic: topic.map(str::to_owned),
            message,
        };
        if self.warned.insert(w.clone()) {
            self.warnings.push(w);
        }
    }

    fn add_channel(
        &mut self,
        id: u16,
        schema_id: u16,
        topic: &str,
        encoding: &str,
        count: Option<u64>,
    ) {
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
        if let Some(why) = decoder.definition_error() {
            let why = why.to_owned();
            let topic = decoder.topic().to_owned();
            self.warn(Some(&topic), why);
        }
        add_topic(&mut self.topics, &decoder, count);
        self.channels.insert(id, decoder);
    }

    /// Opcode and length of the record at `pos`; `None` past the end or
    /// when fewer than 9 bytes remain.
    fn record_header(&mut self, pos: u64) -> Result<Option<(u8, u64)>, ReadError> {
        if pos.checked_add(9).is_none_or(|e| e > self.file_size) {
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
    /// caller has checked that it lies inside the file and under the cap.
    fn read_body(&mut self, pos: u64, len: u64) -> Result<Vec<u8>, ReadError> {
        let mut body = std::mem::take(&mut self.body);
        body.resize(usize::try_from(len).unwrap_or(0), 0);
        self.file
            .seek(SeekFrom::Start(pos + 9))
            .and_then(|_| self.file.read_exact(&mut body))
            .map_err(|e| self.io_error(e))?;
        Ok(body)
    }

    pub(crate) fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    pub(crate) fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub(crate) fn skipped(&self) -> impl Iterator<Item = &Skipped> {
        self.skipped.values()
    }

    pub(crate) fn losses(&self) -> &[Loss] {
        &self.losses
    }

    /// What was read but is not right: a malformed record outside a chunk,
    /// a channel whose definition is broken, chunks read out of order.
    pub(crate) fn warnings(&self) -> Vec<Warning> {
        let mut all = self.warnings.clone();
        if self.over_budget {
            all.push(Warning {
                file: self.path.clone(),
                topic: None,
                message: format!(
                    "chunks that overlap in log time would need more than {} bytes held \
                     decompressed (the cap): read partly in file order, {} messages out of \
                     log-time order",
                    self.ctx.max_held_chunk_bytes, self.out_of_order
                ),
            });
        }
        all
    }

    /// The statistics' message count, when the file has a summary.
    pub(crate) fn declared_message_count(&self) -> Option<u64> {
        self.declared
    }

    /// Read through the summary's chunk index, in log-time order (false
    /// once overlapping chunks went over the held-bytes cap).
    pub(crate) fn is_indexed(&self) -> bool {
        matches!(self.mode, Mode::Indexed { .. }) && !self.over_budget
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
            if m.log_time < self.last_time {
                self.out_of_order += 1;
            }
            self.last_time = m.log_time;
            self.seen = Some(match self.seen {
                Some((lo, hi)) => (lo.min(m.log_time), hi.max(m.log_time)),
                None => (m.log_time, m.log_time),
            });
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
        Err(i) => topics.insert(i, decoder.topic_info(count)),
    }
}

/// The summary section, when the file ends in a footer that points at one
/// (its CRC checked when it has one) no larger than `cap`; otherwise why
/// there is none to use.
fn read_summary(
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

/// Where the record at `pos` with body length `len` ends; `None` when that
/// is past `u64::MAX`.
fn record_end(pos: u64, len: u64) -> Option<u64> {
    pos.checked_add(9)?.checked_add(len)
}

/// A buffer holding exactly one record: opcode and body.
fn parse_whole_record(buf: &[u8]) -> Option<(u8, &[u8])> {
    let (&opcode, rest) = buf.split_first()?;
    let (len, body) = rest.split_first_chunk::<8>()?;
    let len = usize::try_from(u64::from_le_bytes(*len)).ok()?;
    Some((opcode, body.get(..len)?))
}
