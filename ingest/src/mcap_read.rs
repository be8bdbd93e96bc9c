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
//!
//! This module is the reader's front: opening a file, what its schema,
//! channel and metadata records declare, and what the reader reports. The
//! summary section, and what it says of the file, is [`summary`]'s; the data
//! section, its chunks loaded, held and merged into one stream of records,
//! is [`stream`]'s.

mod stream;
mod summary;

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::accounting::{HandedOut, Loss, SkipCounter, Skipped, TopicInfo, Warning};
use crate::decoder::ChannelDecoder;
use crate::error::ReadError;
use crate::hash::{HashingFile, InputFile, InputHash};
use crate::id_map::IdMap;
use crate::mcap_records::{self as rec, op, parse_channel, parse_metadata, parse_schema};
use crate::options::DecodeContext;
use crate::rosbag2::compression::{Decompressed, PayloadCodec, TempFile};
use crate::rosbag2::metadata::BagInfo;

use stream::{Loaded, Mode};
use summary::{read_summary, SummaryFacts};

struct SchemaInfo {
    name: String,
    encoding: String,
    data: Vec<u8>,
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
    summary_facts: SummaryFacts,
    finished: bool,
    distro: Option<String>,
    file_size: u64,
    ctx: Arc<DecodeContext>,
    mode: Mode,
    schemas: HashMap<u16, SchemaInfo>,
    channels: IdMap<u16, ChannelDecoder>,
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
    /// The log times handed out: their bounds, and how many came out of
    /// order.
    handed: HandedOut,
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
            channels: IdMap::default(),
            metadata: BTreeMap::new(),
            topics: Vec::new(),
            declared: None,
            skipped: SkipCounter::new(path),
            losses: Vec::new(),
            warnings: Vec::new(),
            warned: HashSet::new(),
            over_budget: false,
            handed: HandedOut::default(),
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
        self.handed.bounds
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

    fn io_error(&self, source: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            source,
        }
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
            all.push(Warning::held_cap(
                &self.path,
                self.ctx.max_held_chunk_bytes,
                self.handed.out_of_order,
            ));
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

/// Where the record at `pos` with body length `len` ends; `None` when that
/// is past `u64::MAX`.
fn record_end(pos: u64, len: u64) -> Option<u64> {
    pos.checked_add(9)?.checked_add(len)
}
