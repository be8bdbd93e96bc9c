//! Reading a ROS 1 bag (format 2.0) as records, streaming, accounting for
//! every message it cannot use: the reader's front (opening, the index,
//! what the reader reports). Loading, scanning and merging the chunks is
//! [`super::stream`]'s.
//!
//! A finished bag's header points at its index: every connection (topic,
//! type, definition) and one chunk info per chunk (where it is, its time
//! span, its messages per connection). With it the reader knows what the
//! bag declares before reading a message, reads the chunks in log-time
//! order and merges those that overlap, holding at most
//! [`crate::OpenOptions::max_held_chunk_bytes`] of them decompressed.
//! Without one (a recorder that did not close the bag: `index_pos` 0; a bag
//! cut off before its end; an index that does not parse or does not hold
//! what the bag header declares) the chunks are read from the start in file
//! order, each chunk's messages in log-time order; connections come as the
//! chunks reveal them. Either way a chunk that cannot be read (cut off,
//! undecompressable, larger than [`crate::OpenOptions::max_chunk_bytes`],
//! a size that lies) is a [`Loss`], counted from the index or from the
//! index data records after it, and the rest of the bag is read.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::records::{
    op, op_name, parse_bag_header, parse_chunk_header, parse_chunk_info, parse_connection,
    BagHeader, ChunkInfo, Fields, MAGIC,
};
use super::stream::{Loaded, Mode};
use crate::accounting::{HandedOut, Loss, SkipCounter, Skipped, TopicInfo, Warning};
use crate::decoder::ChannelDecoder;
use crate::error::ReadError;
use crate::hash::{HashingFile, InputFile, InputHash};
use crate::id_map::IdMap;
use crate::options::DecodeContext;
use crate::summary_info::{Figure, PartFacts};

/// The message (serialization) encoding of every ROS 1 connection.
pub(crate) const MESSAGE_ENCODING: &str = "ros1";
/// The encoding of a ROS 1 connection's `message_definition`.
pub(crate) const SCHEMA_ENCODING: &str = "ros1msg";
/// The source of the figures the index gives ([`Ros1BagReader::facts`]).
const INDEX_SOURCE: &str = "ROS 1 bag index (chunk infos)";

/// A chunk as the index describes it.
#[derive(Clone, Debug)]
pub(super) struct ChunkSpan {
    pub(super) pos: u64,
    pub(super) start_ns: u64,
    /// Messages the index says it holds.
    pub(super) messages: u64,
    /// Its uncompressed size, once its header has been read.
    pub(super) size: Option<u64>,
}

/// What is at a position of the file.
pub(super) enum Head {
    /// A whole record header; the data lies at `data_pos`, `data_len`
    /// bytes long, and may run past the end of the file (`end` says).
    Whole {
        header: Vec<u8>,
        data_pos: u64,
        data_len: u32,
        end: u64,
    },
    /// A header longer than the cap; the record ends at `end`.
    TooLarge { len: u32, end: u64 },
    /// The file ends inside the record's header, or right after it (then
    /// the header is given, when it is under the cap).
    Cut { header: Option<Vec<u8>> },
}

/// What the index said, kept for [`Ros1BagReader::facts`].
#[derive(Clone, Debug, Default)]
struct IndexFacts {
    /// Messages, least chunk start, greatest chunk end.
    figures: Option<(u64, u64, u64)>,
    /// Why there is no usable index, when there is none.
    missing: Option<String>,
}

/// An open ROS 1 bag; read it with [`Ros1BagReader::next_into`].
pub(crate) struct Ros1BagReader {
    pub(super) path: PathBuf,
    pub(super) file: BufReader<HashingFile>,
    hash: Option<InputHash>,
    pub(super) file_size: u64,
    pub(super) ctx: Arc<DecodeContext>,
    /// The bag header, when it could be read.
    pub(super) header: Option<BagHeader>,
    index_facts: IndexFacts,
    pub(super) mode: Mode,
    pub(super) channels: IdMap<u32, ChannelDecoder>,
    topics: Vec<TopicInfo>,
    declared: Option<u64>,
    /// The compressions of the chunks seen (`none` left out).
    pub(super) compressions: BTreeSet<String>,
    pub(super) skipped: SkipCounter,
    pub(super) losses: Vec<Loss>,
    warnings: Vec<Warning>,
    warned: HashSet<Warning>,
    /// Overlapping chunks needed more than the held-bytes cap.
    pub(super) over_budget: bool,
    /// The log times handed out: their bounds, and how many came out of
    /// order.
    pub(super) handed: HandedOut,
    /// Chunks being merged, in load order (ties go to the earlier).
    pub(super) active: Vec<Loaded>,
    pub(super) spare: Vec<Loaded>,
    /// A chunk's compressed data, kept for the next.
    pub(super) data: Vec<u8>,
    finished: bool,
    pub(super) done: bool,
}

impl Ros1BagReader {
    /// Opens `path`, reads its bag header and its index (or, lacking a
    /// usable one, gets ready to read its chunks from the start); hashed
    /// as it is read when the context hashes inputs.
    pub(crate) fn open(path: &Path, ctx: &Arc<DecodeContext>) -> Result<Self, ReadError> {
        let io_err = |source| ReadError::Io {
            path: path.to_owned(),
            source,
        };
        let hash = ctx.input_hash(path, "ros1-bag");
        let mut file = BufReader::new(HashingFile::new(
            File::open(path).map_err(io_err)?,
            hash.clone(),
        ));
        let file_size = file.get_ref().metadata().map_err(io_err)?.len();
        let mut magic = [0u8; MAGIC.len()];
        if file.read_exact(&mut magic).is_err() || &magic != MAGIC {
            return Err(bad_bag(path, "no `#ROSBAG V2.0` line at the start"));
        }
        let mut reader = Ros1BagReader {
            path: path.to_owned(),
            file,
            hash,
            file_size,
            ctx: ctx.clone(),
            header: None,
            index_facts: IndexFacts::default(),
            mode: Mode::Scan {
                pos: MAGIC.len() as u64,
                pending: None,
                ended: true,
            },
            channels: IdMap::default(),
            topics: Vec::new(),
            declared: None,
            compressions: BTreeSet::new(),
            skipped: SkipCounter::new(path),
            losses: Vec::new(),
            warnings: Vec::new(),
            warned: HashSet::new(),
            over_budget: false,
            handed: HandedOut::default(),
            active: Vec::new(),
            spare: Vec::new(),
            data: Vec::new(),
            finished: false,
            done: false,
        };
        let start = MAGIC.len() as u64;
        let data_start = match reader.read_head(start)? {
            Head::Whole { header, end, .. } => {
                let Some(bag) = as_bag_header(&header) else {
                    return Err(bad_bag(path, "its first record is not a bag header"));
                };
                if end > file_size {
                    reader.cut_in_bag_header(start);
                    return Ok(reader);
                }
                reader.header = Some(bag);
                end
            }
            Head::TooLarge { len, .. } => {
                return Err(bad_bag(
                    path,
                    &format!("its first record's header claims {len} bytes, more than the cap"),
                ));
            }
            Head::Cut {
                header: Some(header),
            } if as_bag_header(&header).is_none() => {
                return Err(bad_bag(path, "its first record is not a bag header"));
            }
            Head::Cut { .. } => {
                reader.cut_in_bag_header(start);
                return Ok(reader);
            }
        };
        let bag = reader.header.expect("read above");
        match reader.read_index(&bag, data_start)? {
            Ok((connections, chunks)) => reader.use_index(connections, chunks),
            Err(why) => {
                if bag.index_pos == 0 {
                    reader.warn(
                        None,
                        "the bag has no index (its recorder did not close it): read in file order"
                            .into(),
                    );
                }
                reader.index_facts.missing = Some(why);
                reader.mode = Mode::Scan {
                    pos: data_start,
                    pending: None,
                    ended: false,
                };
            }
        }
        reader.peek_compression(data_start)?;
        Ok(reader)
    }

    /// The file ends inside the bag header record: nothing to read.
    fn cut_in_bag_header(&mut self, start: u64) {
        self.index_facts.missing = Some("the file ends inside its bag header record".into());
        self.loss(
            format!(
                "file cut off at byte {} inside the bag header record",
                self.file_size
            ),
            Some(0),
            true,
            self.file_size.saturating_sub(start),
        );
    }

    /// The connections and chunk infos of the index the bag header points
    /// at; or why there is no usable index.
    fn read_index(
        &mut self,
        bag: &BagHeader,
        data_start: u64,
    ) -> Result<Result<Index, String>, ReadError> {
        let at = bag.index_pos;
        if at == 0 {
            return Ok(Err("the bag header points at no index (index_pos 0)".into()));
        }
        if at > self.file_size {
            return Ok(Err(format!(
                "the bag header points at an index at byte {at}, past the end of the file ({} bytes): cut off",
                self.file_size
            )));
        }
        if at < data_start {
            return Ok(Err(format!(
                "the bag header points at an index at byte {at}, inside the bag header"
            )));
        }
        let mut connections = Vec::new();
        let mut chunks = Vec::new();
        let mut pos = at;
        while pos < self.file_size {
            let Head::Whole {
                header,
                data_pos,
                data_len,
                end,
            } = self.read_head(pos)?
            else {
                return Ok(Err(format!("the index breaks off at byte {pos}")));
            };
            if end > self.file_size || u64::from(data_len) > self.ctx.max_chunk_bytes {
                return Ok(Err(format!("the index breaks off at byte {pos}")));
            }
            let data = self.read_at(data_pos, data_len)?;
            let fields = Fields::parse(&header);
            let code = fields.as_ref().and_then(Fields::op);
            let parsed = match (code, fields) {
                (Some(op::CONNECTION), Some(f)) => {
                    parse_connection(&f, &data).map(|c| connections.push(OwnedConnection::from(&c)))
                }
                (Some(op::CHUNK_INFO), Some(f)) => {
                    parse_chunk_info(&f, &data).map(|c| chunks.push(c))
                }
                _ => None,
            };
            self.data = data;
            if parsed.is_none() {
                return Ok(Err(format!(
                    "the index holds a malformed or unexpected {} record at byte {pos}",
                    op_name(code)
                )));
            }
            pos = end;
        }
        if connections.len() as u64 != u64::from(bag.conn_count)
            || chunks.len() as u64 != u64::from(bag.chunk_count)
        {
            return Ok(Err(format!(
                "the index holds {} connections and {} chunk infos, the bag header declares {} and {}",
                connections.len(),
                chunks.len(),
                bag.conn_count,
                bag.chunk_count
            )));
        }
        Ok(Ok((connections, chunks)))
    }

    /// Declares the index's connections and counts, and reads its chunks
    /// in log-time order.
    fn use_index(&mut self, connections: Vec<OwnedConnection>, infos: Vec<ChunkInfo>) {
        let mut per_conn: HashMap<u32, u64> = HashMap::new();
        for info in &infos {
            for &(conn, n) in &info.counts {
                let e = per_conn.entry(conn).or_default();
                *e = e.saturating_add(u64::from(n));
            }
        }
        for c in &connections {
            let count = per_conn.get(&c.conn).copied().unwrap_or(0);
            self.add_connection(c.conn, &c.topic, &c.type_name, &c.definition, Some(count));
        }
        let total = infos
            .iter()
            .fold(0u64, |acc, i| acc.saturating_add(i.message_count()));
        self.declared = Some(total);
        let bounds = infos
            .iter()
            .filter(|i| i.message_count() > 0)
            .map(|i| (i.start_ns, i.end_ns))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
        self.index_facts.figures = Some(match bounds {
            Some((s, e)) => (total, s, e),
            None => (total, 0, 0),
        });
        let mut chunks: Vec<ChunkSpan> = infos
            .iter()
            .map(|i| ChunkSpan {
                pos: i.chunk_pos,
                start_ns: i.start_ns,
                messages: i.message_count(),
                size: None,
            })
            .collect();
        chunks.sort_by_key(|c| (c.start_ns, c.pos));
        self.mode = Mode::Indexed { chunks, next: 0 };
    }

    /// Notes the compression of the first chunk, so that it is known before
    /// any is read (for `meshwatch info`).
    fn peek_compression(&mut self, data_start: u64) -> Result<(), ReadError> {
        let first = match &self.mode {
            Mode::Indexed { chunks, .. } => chunks.iter().map(|c| c.pos).min(),
            Mode::Scan { .. } => Some(data_start),
        };
        let Some(pos) = first.filter(|&p| p < self.file_size) else {
            return Ok(());
        };
        if let Head::Whole { header, .. } = self.read_head(pos)? {
            let chunk = Fields::parse(&header);
            if let Some(c) = chunk.as_ref().and_then(parse_chunk_header) {
                self.note_compression(c.compression);
            }
        }
        Ok(())
    }

    pub(super) fn note_compression(&mut self, compression: &str) {
        if compression != "none" && !self.compressions.contains(compression) {
            self.compressions.insert(compression.to_owned());
        }
    }

    /// Declares a connection (the first declaration of an id stands).
    pub(super) fn add_connection(
        &mut self,
        conn: u32,
        topic: &str,
        type_name: &str,
        definition: &[u8],
        count: Option<u64>,
    ) {
        if self.channels.contains_key(&conn) {
            return;
        }
        let decoder = ChannelDecoder::new(
            topic,
            type_name,
            MESSAGE_ENCODING,
            Some((SCHEMA_ENCODING, definition)),
            &self.ctx,
        );
        if let Some(why) = decoder.definition_error() {
            let why = why.to_owned();
            let topic = decoder.topic().to_owned();
            self.warn(Some(&topic), why);
        }
        add_topic(&mut self.topics, &decoder, count);
        self.channels.insert(conn, decoder);
    }

    /// The record header at `pos` (checked against the cap), and where
    /// its data lies.
    pub(super) fn read_head(&mut self, pos: u64) -> Result<Head, ReadError> {
        let Some(len) = self.read_u32(pos)? else {
            return Ok(Head::Cut { header: None });
        };
        let header_end = pos + 4 + u64::from(len);
        let within = u64::from(len) <= self.ctx.max_chunk_bytes;
        let Some(data_len) = self.read_u32(header_end)? else {
            let header = if within && header_end <= self.file_size {
                Some(self.read_at(pos + 4, len)?)
            } else {
                None
            };
            return Ok(Head::Cut { header });
        };
        let data_pos = header_end + 4;
        let end = data_pos + u64::from(data_len);
        if !within {
            return Ok(Head::TooLarge { len, end });
        }
        let header = self.read_at(pos + 4, len)?;
        Ok(Head::Whole {
            header,
            data_pos,
            data_len,
            end,
        })
    }

    /// The `u32` at `pos`; `None` when the file ends first.
    fn read_u32(&mut self, pos: u64) -> Result<Option<u32>, ReadError> {
        if pos.saturating_add(4) > self.file_size {
            return Ok(None);
        }
        let mut b = [0u8; 4];
        self.file
            .seek(SeekFrom::Start(pos))
            .and_then(|_| self.file.read_exact(&mut b))
            .map_err(|e| self.io_error(e))?;
        Ok(Some(u32::from_le_bytes(b)))
    }

    /// `len` bytes at `pos`, which the caller has checked lie in the file
    /// and under the cap; into the reused buffer (take it back after).
    pub(super) fn read_at(&mut self, pos: u64, len: u32) -> Result<Vec<u8>, ReadError> {
        let mut buf = std::mem::take(&mut self.data);
        buf.resize(len as usize, 0);
        self.file
            .seek(SeekFrom::Start(pos))
            .and_then(|_| self.file.read_exact(&mut buf))
            .map_err(|e| self.io_error(e))?;
        Ok(buf)
    }

    fn io_error(&self, source: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            source,
        }
    }

    pub(super) fn warn(&mut self, topic: Option<&str>, message: String) {
        let w = Warning {
            file: self.path.clone(),
            topic: topic.map(str::to_owned),
            message,
        };
        if self.warned.insert(w.clone()) {
            self.warnings.push(w);
        }
    }

    pub(super) fn loss(
        &mut self,
        reason: String,
        messages: Option<u64>,
        at_least: bool,
        bytes: u64,
    ) -> usize {
        self.losses.push(Loss {
            file: self.path.clone(),
            reason,
            messages,
            at_least,
            bytes,
        });
        self.losses.len() - 1
    }

    /// Hashes what is left of the file, once: at the end of the stream.
    pub(super) fn finish_file(&mut self) {
        if !self.finished {
            self.finished = true;
            self.file.get_mut().finish();
        }
    }

    /// No metadata: a ROS 1 bag has none.
    pub(crate) fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        static NONE: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
        &NONE
    }

    /// The topics of the index (or, without one, of the connections read so
    /// far), sorted by name.
    pub(crate) fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub(crate) fn skipped(&self) -> impl Iterator<Item = &Skipped> {
        self.skipped.values()
    }

    pub(crate) fn losses(&self) -> &[Loss] {
        &self.losses
    }

    /// What was read but is not right: a bag without an index, a broken
    /// definition, a chunk holding more than the index says, records of
    /// unknown kinds, chunks read out of log-time order.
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

    /// The messages the index declares; `None` without a usable index.
    pub(crate) fn declared_message_count(&self) -> Option<u64> {
        self.declared
    }

    /// Read through the index in log-time order (false without one, and
    /// once overlapping chunks went over the held-bytes cap).
    pub(crate) fn is_time_ordered(&self) -> bool {
        matches!(self.mode, Mode::Indexed { .. }) && !self.over_budget
    }

    /// The chunks' compression: `bz2 chunks`, `lz4 chunks` (both when both
    /// are seen); `None` for uncompressed chunks.
    pub(crate) fn compression(&self) -> Option<String> {
        if self.compressions.is_empty() {
            return None;
        }
        let names: Vec<&str> = self.compressions.iter().map(String::as_str).collect();
        Some(format!("{} chunks", names.join(" and ")))
    }

    /// Least and greatest log time of every message read so far.
    pub(crate) fn seen_time_bounds(&self) -> Option<(u64, u64)> {
        self.handed.bounds
    }

    /// The bag, with its hash once the reader is exhausted.
    pub(crate) fn inputs(&self) -> Vec<InputFile> {
        match &self.hash {
            Some(h) => vec![h.get()],
            None => vec![InputFile {
                path: self.path.clone(),
                role: "ros1-bag".into(),
                bytes: self.file_size,
                sha256: None,
                error: None,
            }],
        }
    }

    /// What the index says, without reading a chunk.
    pub(crate) fn facts(&self) -> PartFacts {
        let f = &self.index_facts;
        let (message_count, start, end) = match f.figures {
            Some((n, s, e)) if n > 0 => (
                Some(Figure::new(n, INDEX_SOURCE)),
                Some(Figure::new(s, INDEX_SOURCE)),
                Some(Figure::new(e, INDEX_SOURCE)),
            ),
            Some((n, _, _)) => (Some(Figure::new(n, INDEX_SOURCE)), None, None),
            None => (None, None, None),
        };
        PartFacts {
            path: self.path.clone(),
            message_count,
            start,
            end,
            complete: f.missing.is_none() && f.figures.is_some(),
            missing: f.missing.clone(),
            notes: Vec::new(),
        }
    }
}

/// What the index holds: its connections and chunk infos.
type Index = (Vec<OwnedConnection>, Vec<ChunkInfo>);

/// A connection record of the index, owned.
struct OwnedConnection {
    conn: u32,
    topic: String,
    type_name: String,
    definition: Vec<u8>,
}

impl From<&super::records::Connection<'_>> for OwnedConnection {
    fn from(c: &super::records::Connection<'_>) -> Self {
        OwnedConnection {
            conn: c.conn,
            topic: c.topic.to_owned(),
            type_name: c.type_name.to_owned(),
            definition: c.definition.to_vec(),
        }
    }
}

/// Adds (or merges) a connection's topic, keeping the list sorted: several
/// connections (publishers) of one topic make one topic.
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

fn as_bag_header(header: &[u8]) -> Option<BagHeader> {
    Fields::parse(header).and_then(|f| parse_bag_header(&f))
}

fn bad_bag(path: &Path, why: &str) -> ReadError {
    ReadError::BadRos1Bag {
        path: path.to_owned(),
        why: why.to_owned(),
    }
}
