//! [`open`]: a recording as its metadata and a stream of decoded records;
//! [`open_many`]: several, merged into one log-time-ordered stream.
//!
//! Messages whose type is not in the log schema come through as
//! [`Message::Other`] (or, with [`OpenOptions::decode_other`], as a
//! [`Message::Value`] tree); a message that cannot be decoded is not yielded
//! but counted in [`LogReader::skipped`] with its topic, log time and reason;
//! what could not be read at all (a cut-off file, a corrupt chunk) is a
//! [`Loss`]. [`LogReader::accounting`] adds them up against what the file
//! declares.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use meshwatch_analyze::schema::{Broadcast, Odometry, PoseStamped, Status};

use crate::cdr::CdrError;
use crate::definition::DefError;
use crate::dynamic::{decode_value, Value};
use crate::mcap_read::McapReader;
use crate::message::RosMessage;
use crate::msgdef::normalize_type_name;
use crate::registry::{DefinitionSource, MsgLayout, MsgRegistry};
use crate::rosbag2::Rosbag2Reader;
use crate::write::Format;

/// One decoded message of the log schema.
// Odometry's covariances make it large; moving it is cheaper than a box per
// message.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum Message {
    Broadcast(Broadcast),
    Odometry(Odometry),
    Pose(PoseStamped),
    Status(Status),
    /// A type outside the log schema; its payload was not decoded.
    Other {
        type_name: Arc<str>,
    },
    /// A type outside the log schema, decoded from its definition (with
    /// [`OpenOptions::decode_other`]).
    Value {
        type_name: Arc<str>,
        value: Value,
    },
}

/// The log-schema types a reader decodes, found from a schema name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KnownType {
    Broadcast,
    Odometry,
    Pose,
    Status,
}

impl KnownType {
    /// `pkg/msg/Type` or `pkg/Type`.
    pub fn from_type_name(name: &str) -> Option<Self> {
        let full = normalize_type_name(name)?;
        match full.as_str() {
            <Broadcast as RosMessage>::TYPE_NAME => Some(KnownType::Broadcast),
            <Odometry as RosMessage>::TYPE_NAME => Some(KnownType::Odometry),
            <PoseStamped as RosMessage>::TYPE_NAME => Some(KnownType::Pose),
            <Status as RosMessage>::TYPE_NAME => Some(KnownType::Status),
            _ => None,
        }
    }

    /// Decodes a CDR payload of this type into `msg`, reusing its
    /// allocations when it already holds this type.
    pub fn decode_into(self, payload: &[u8], msg: &mut Message) -> Result<(), CdrError> {
        match (self, &mut *msg) {
            (KnownType::Broadcast, Message::Broadcast(m)) => m.decode_into(payload),
            (KnownType::Odometry, Message::Odometry(m)) => m.decode_into(payload),
            (KnownType::Pose, Message::Pose(m)) => m.decode_into(payload),
            (KnownType::Status, Message::Status(m)) => m.decode_into(payload),
            _ => {
                *msg = self.empty();
                self.decode_into(payload, msg)
            }
        }
    }

    /// An empty message of this type.
    fn empty(self) -> Message {
        match self {
            KnownType::Broadcast => Message::Broadcast(Broadcast::default()),
            KnownType::Odometry => Message::Odometry(Odometry::default()),
            KnownType::Pose => Message::Pose(PoseStamped::default()),
            KnownType::Status => Message::Status(Status::default()),
        }
    }

    /// The full type name.
    pub fn type_name(self) -> &'static str {
        match self {
            KnownType::Broadcast => <Broadcast as RosMessage>::TYPE_NAME,
            KnownType::Odometry => <Odometry as RosMessage>::TYPE_NAME,
            KnownType::Pose => <PoseStamped as RosMessage>::TYPE_NAME,
            KnownType::Status => <Status as RosMessage>::TYPE_NAME,
        }
    }

    /// Decodes a CDR payload of this type.
    pub fn decode(self, payload: &[u8]) -> Result<Message, CdrError> {
        Ok(match self {
            KnownType::Broadcast => Message::Broadcast(Broadcast::decode(payload)?),
            KnownType::Odometry => Message::Odometry(Odometry::decode(payload)?),
            KnownType::Pose => Message::Pose(PoseStamped::decode(payload)?),
            KnownType::Status => Message::Status(Status::decode(payload)?),
        })
    }
}

/// One message of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub topic: Arc<str>,
    pub log_time_ns: u64,
    pub message: Message,
    /// The messages of the other log-schema types this record held before.
    spares: Spares,
}

/// Messages kept for their buffers, at most one per [`KnownType`]: a log
/// interleaves broadcasts, odometry and status, and reading into one
/// [`Record`] reuses every type's strings and vectors, not only the last's.
/// Not part of what a record is: equal whatever it holds.
#[derive(Clone, Debug, Default)]
struct Spares(Vec<Message>);

impl PartialEq for Spares {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

fn known_type(m: &Message) -> Option<KnownType> {
    match m {
        Message::Broadcast(_) => Some(KnownType::Broadcast),
        Message::Odometry(_) => Some(KnownType::Odometry),
        Message::Pose(_) => Some(KnownType::Pose),
        Message::Status(_) => Some(KnownType::Status),
        Message::Other { .. } | Message::Value { .. } => None,
    }
}

impl Record {
    /// Makes `message` a `kind`, with a spare's buffers when there is one.
    fn prepare(&mut self, kind: KnownType) {
        if known_type(&self.message) == Some(kind) {
            return;
        }
        let spare = self
            .spares
            .0
            .iter()
            .position(|m| known_type(m) == Some(kind));
        let fresh = match spare {
            Some(i) => self.spares.0.swap_remove(i),
            None => kind.empty(),
        };
        let old = std::mem::replace(&mut self.message, fresh);
        if known_type(&old).is_some() {
            self.spares.0.push(old);
        }
    }
}

impl Default for Record {
    /// An empty record to read into; allocation-free (one shared `""`).
    fn default() -> Self {
        static EMPTY: std::sync::OnceLock<Arc<str>> = std::sync::OnceLock::new();
        let empty = EMPTY.get_or_init(|| Arc::from(""));
        Record {
            topic: empty.clone(),
            log_time_ns: 0,
            message: Message::Other {
                type_name: empty.clone(),
            },
            spares: Spares::default(),
        }
    }
}

/// A topic as the recording declares it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    pub topic: String,
    pub type_name: String,
    /// From the recording's index; `None` when it has none.
    pub message_count: Option<u64>,
    /// Where the definition its messages are decoded with comes from.
    pub definition: DefinitionSource,
}

/// Part of a recording that could not be read at all: a cut-off end, a chunk
/// with a bad CRC or bad compressed data, a storage file that holds fewer
/// messages than its index declares.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Loss {
    pub file: PathBuf,
    pub reason: String,
    /// Messages lost, when that can be known (from a message index, or by
    /// counting the whole records of a cut-off chunk: then `at_least`).
    pub messages: Option<u64>,
    /// `messages` is a lower bound.
    pub at_least: bool,
    /// Bytes of the file that could not be used.
    pub bytes: u64,
}

/// Something read that is not right but lost no message: a channel whose
/// embedded definition is broken (decoded with the bundled one, or not at
/// all), a malformed record outside the chunks, a `metadata.yaml` that
/// declares fewer messages than its storage holds, chunks read out of
/// log-time order.
#[derive(Clone, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub struct Warning {
    pub file: PathBuf,
    /// The topic it concerns, when it concerns one.
    pub topic: Option<String>,
    pub message: String,
}

/// Every message a recording declares, as used, skipped or lost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Accounting {
    /// What the file's statistics or `metadata.yaml` declare; `None` when
    /// it declares nothing (an MCAP cut before its summary).
    pub declared: Option<u64>,
    /// Records handed out.
    pub yielded: u64,
    /// Messages read but not decodable ([`LogReader::skipped`]).
    pub skipped: u64,
    /// Messages known lost ([`LogReader::losses`]).
    pub lost: u64,
    /// Some loss has no known message count.
    pub lost_unknown: bool,
}

impl Accounting {
    /// Whether used + skipped + lost is what the file declares.
    pub fn balances(&self) -> bool {
        self.declared == Some(self.yielded + self.skipped + self.lost)
    }

    fn add(&mut self, other: &Accounting) {
        self.declared = match (self.declared, other.declared) {
            (Some(a), Some(b)) => Some(a + b),
            _ => None,
        };
        self.yielded += other.yielded;
        self.skipped += other.skipped;
        self.lost += other.lost;
        self.lost_unknown |= other.lost_unknown;
    }
}

/// How recordings are opened.
#[derive(Clone, Debug)]
pub struct OpenOptions {
    /// Directories of a user's `.msg` files ([`MsgRegistry::add_dir`]).
    pub msg_paths: Vec<PathBuf>,
    /// Decode types outside the log schema into [`Message::Value`] (off:
    /// they pass as [`Message::Other`] without decoding).
    pub decode_other: bool,
    /// The largest decompressed MCAP chunk accepted, in bytes; a larger one
    /// is skipped as a loss. Also the largest schema, channel, metadata or
    /// unchunked message record (a summary section may take this or
    /// [`DEFAULT_MAX_CHUNK_BYTES`], the larger).
    pub max_chunk_bytes: u64,
    /// The most bytes of decompressed MCAP chunks held at once. Chunks that
    /// overlap in log time are merged, so all of them are held; past this
    /// cap the reader hands out what it holds before it loads the next
    /// chunk, and warns with the count of messages that came out of
    /// log-time order. At least one chunk is always held.
    pub max_held_chunk_bytes: u64,
}

/// 64 MiB: far above any recorder's chunk size (rosbag2 and Foxglove write
/// a few MiB), low enough that a hostile file cannot exhaust memory.
pub const DEFAULT_MAX_CHUNK_BYTES: u64 = 64 << 20;

/// 128 MiB: two chunks at the cap, or dozens of a recorder's that overlap.
pub const DEFAULT_MAX_HELD_CHUNK_BYTES: u64 = 128 << 20;

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions {
            msg_paths: Vec::new(),
            decode_other: false,
            max_chunk_bytes: DEFAULT_MAX_CHUNK_BYTES,
            max_held_chunk_bytes: DEFAULT_MAX_HELD_CHUNK_BYTES,
        }
    }
}

/// What every channel decoder of one open needs.
#[derive(Debug)]
pub(crate) struct DecodeContext {
    pub(crate) registry: MsgRegistry,
    pub(crate) decode_other: bool,
    pub(crate) max_chunk_bytes: u64,
    pub(crate) max_held_chunk_bytes: u64,
}

impl OpenOptions {
    /// The bundled definitions with every `msg_paths` directory added.
    pub fn registry(&self) -> Result<MsgRegistry, ReadError> {
        let mut registry = MsgRegistry::bundled();
        for dir in &self.msg_paths {
            registry
                .add_dir(dir)
                .map_err(|source| ReadError::Definition {
                    path: dir.clone(),
                    source,
                })?;
        }
        Ok(registry)
    }

    pub(crate) fn context(&self) -> Result<Arc<DecodeContext>, ReadError> {
        Ok(Arc::new(DecodeContext {
            registry: self.registry()?,
            decode_other: self.decode_other,
            max_chunk_bytes: self.max_chunk_bytes,
            max_held_chunk_bytes: self.max_held_chunk_bytes,
        }))
    }
}

/// Messages of one topic that could not be decoded for one reason.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Skipped {
    /// The file the first of them was read from.
    pub file: PathBuf,
    pub topic: String,
    pub type_name: String,
    /// What went wrong, without offsets, so that equal failures group.
    pub reason: String,
    /// The first failure in full, with its offset.
    pub first_error: String,
    pub first_log_time_ns: u64,
    pub count: u64,
}

/// Why a recording could not be opened or read on.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: MCAP: {source}")]
    Mcap {
        path: PathBuf,
        #[source]
        source: ::mcap::McapError,
    },
    #[error("{path}: not an MCAP file: {why}")]
    BadMcap { path: PathBuf, why: String },
    #[error("{path}: sqlite3: {source}")]
    Sqlite {
        path: PathBuf,
        #[source]
        source: rusqlite::Error,
    },
    #[error("{path}: {source}")]
    Yaml {
        path: PathBuf,
        #[source]
        source: serde_yaml::Error,
    },
    #[error("{path}: {source}")]
    Definition {
        path: PathBuf,
        #[source]
        source: DefError,
    },
    #[error("{path}: rosbag2 storage {storage:?} is not supported (sqlite3 and mcap are)")]
    UnsupportedStorage { path: PathBuf, storage: String },
    #[error("{path}: not a recording meshwatch knows (expected an .mcap or .db3 file or a rosbag2 directory)")]
    UnknownFormat { path: PathBuf },
    #[error("no recording given")]
    NoInput,
}

/// The sources a [`LogReader`] reads from.
enum Source {
    Mcap(Box<McapReader>),
    Rosbag2(Box<Rosbag2Reader>),
    Merged(Box<Merged>),
}

/// An open recording: its metadata, topics, and a time-ordered stream of
/// records (the iterator, or [`LogReader::next_into`] to reuse one record's
/// allocations). An `Err` item ends the stream.
pub struct LogReader {
    source: Source,
    yielded: u64,
}

/// Opens a recording: a rosbag2 directory (with `metadata.yaml`), an
/// `.mcap` file, or a rosbag2 `.db3` given alone. The file's first bytes
/// decide, not its name.
pub fn open(path: impl AsRef<Path>) -> Result<LogReader, ReadError> {
    open_with(path, &OpenOptions::default())
}

/// [`open`] with options (a user's message definitions, dynamic decoding).
pub fn open_with(path: impl AsRef<Path>, options: &OpenOptions) -> Result<LogReader, ReadError> {
    open_in(path.as_ref(), &options.context()?)
}

/// Opens several recordings (one per robot is common) as one stream, merged
/// by log time (ties keep the order of `paths`). One path is [`open_with`].
pub fn open_many<P: AsRef<Path>>(
    paths: &[P],
    options: &OpenOptions,
) -> Result<LogReader, ReadError> {
    let ctx = options.context()?;
    let mut readers = paths
        .iter()
        .map(|p| open_in(p.as_ref(), &ctx))
        .collect::<Result<Vec<_>, _>>()?;
    match readers.len() {
        0 => Err(ReadError::NoInput),
        1 => Ok(readers.pop().expect("one reader")),
        _ => Ok(LogReader {
            source: Source::Merged(Box::new(Merged::new(readers))),
            yielded: 0,
        }),
    }
}

fn open_in(path: &Path, ctx: &Arc<DecodeContext>) -> Result<LogReader, ReadError> {
    let io_err = |source| ReadError::Io {
        path: path.to_owned(),
        source,
    };
    let source = if path.is_dir() {
        Source::Rosbag2(Box::new(Rosbag2Reader::open_dir(path, ctx)?))
    } else {
        let mut magic = [0u8; 16];
        let mut file = std::fs::File::open(path).map_err(io_err)?;
        let n = read_up_to(&mut file, &mut magic).map_err(io_err)?;
        let magic = &magic[..n];
        if magic.starts_with(MCAP_MAGIC) {
            Source::Mcap(Box::new(McapReader::open(path, ctx)?))
        } else if magic.starts_with(SQLITE_MAGIC) {
            Source::Rosbag2(Box::new(Rosbag2Reader::open_db3(path, ctx)?))
        } else {
            return Err(ReadError::UnknownFormat {
                path: path.to_owned(),
            });
        }
    };
    Ok(LogReader { source, yielded: 0 })
}

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

fn read_up_to(file: &mut std::fs::File, buf: &mut [u8]) -> std::io::Result<usize> {
    use std::io::Read;
    let mut n = 0;
    while n < buf.len() {
        match file.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

impl LogReader {
    /// Metadata records by name (MCAP metadata, rosbag2 `custom_data`).
    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        match &self.source {
            Source::Mcap(r) => r.metadata(),
            Source::Rosbag2(r) => r.metadata(),
            Source::Merged(m) => &m.metadata,
        }
    }

    /// The topics the recording declares, sorted by name. (An MCAP read
    /// without a summary adds topics as its chunks reveal them.)
    pub fn topics(&self) -> &[TopicInfo] {
        match &self.source {
            Source::Mcap(r) => r.topics(),
            Source::Rosbag2(r) => r.topics(),
            Source::Merged(m) => &m.topics,
        }
    }

    /// Messages that could not be decoded so far, by topic and reason.
    pub fn skipped(&self) -> Vec<Skipped> {
        match &self.source {
            Source::Mcap(r) => r.skipped().cloned().collect(),
            Source::Rosbag2(r) => r.skipped(),
            Source::Merged(m) => {
                let mut all = SkipCounter::new(Path::new(""));
                for r in &m.readers {
                    all.absorb(r.skipped().iter());
                }
                all.values().cloned().collect()
            }
        }
    }

    /// What was read but is not right, so far (see [`Warning`]).
    pub fn warnings(&self) -> Vec<Warning> {
        match &self.source {
            Source::Mcap(r) => r.warnings(),
            Source::Rosbag2(r) => r.warnings(),
            Source::Merged(m) => m.readers.iter().flat_map(LogReader::warnings).collect(),
        }
    }

    /// What could not be read at all, so far (complete once the stream ended).
    pub fn losses(&self) -> Vec<Loss> {
        match &self.source {
            Source::Mcap(r) => r.losses().to_vec(),
            Source::Rosbag2(r) => r.losses(),
            Source::Merged(m) => m.readers.iter().flat_map(LogReader::losses).collect(),
        }
    }

    /// Used, skipped and lost messages so far against what the recording
    /// declares; once the stream has ended, [`Accounting::balances`] says
    /// whether every declared message is accounted for.
    pub fn accounting(&self) -> Accounting {
        if let Source::Merged(m) = &self.source {
            let mut total = Accounting {
                declared: Some(0),
                ..Accounting::default()
            };
            for r in &m.readers {
                total.add(&r.accounting());
            }
            // Records waiting in the merge's heads were counted by their
            // reader but not yet handed out.
            total.yielded = self.yielded;
            return total;
        }
        let declared = match &self.source {
            Source::Mcap(r) => r.declared_message_count(),
            Source::Rosbag2(r) => r.declared_message_count(),
            Source::Merged(_) => unreachable!("handled above"),
        };
        let losses = self.losses();
        Accounting {
            declared,
            yielded: self.yielded,
            skipped: self.skipped().iter().map(|s| s.count).sum(),
            lost: losses.iter().filter_map(|l| l.messages).sum(),
            lost_unknown: losses.iter().any(|l| l.messages.is_none()),
        }
    }

    /// Whether records come in log-time order (false for an MCAP read
    /// linearly because it has no usable index: then chunks come in file
    /// order, each chunk's messages in log-time order).
    pub fn is_time_ordered(&self) -> bool {
        match &self.source {
            Source::Mcap(r) => r.is_indexed(),
            Source::Rosbag2(_) => true,
            Source::Merged(m) => m.readers.iter().all(LogReader::is_time_ordered),
        }
    }

    /// The form of the recording (of the first, when merged).
    pub fn format(&self) -> Format {
        match &self.source {
            Source::Mcap(_) => Format::Mcap,
            Source::Rosbag2(r) if r.storage_identifier() == "mcap" => Format::Rosbag2Mcap,
            Source::Rosbag2(_) => Format::Rosbag2Sqlite3,
            Source::Merged(m) => m.readers[0].format(),
        }
    }

    /// The ROS distribution that wrote a rosbag2 bag, when it says.
    pub fn distro(&self) -> Option<&str> {
        match &self.source {
            Source::Mcap(_) => None,
            Source::Rosbag2(r) => r.distro(),
            Source::Merged(m) => m.readers.iter().find_map(LogReader::distro),
        }
    }

    /// The recordings merged into this one (empty unless [`open_many`]
    /// merged several).
    pub fn parts(&self) -> &[LogReader] {
        match &self.source {
            Source::Merged(m) => &m.readers,
            _ => &[],
        }
    }

    /// Reads the next record into `record`, reusing its strings and vectors
    /// when it holds a message of the same type: the allocation-light way
    /// through a long log. `None` at the end.
    pub fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        let item = match &mut self.source {
            Source::Mcap(r) => r.next_into(record),
            Source::Rosbag2(r) => r.next_into(record),
            Source::Merged(m) => m.next_into(record),
        };
        if let Some(Ok(())) = item {
            self.yielded += 1;
        }
        item
    }
}

impl Iterator for LogReader {
    type Item = Result<Record, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let mut record = Record::default();
        self.next_into(&mut record).map(|r| r.map(|()| record))
    }
}

/// Several readers merged by log time: a head record per reader, the least
/// handed out next (k-way merge; k is small, a scan beats a heap).
struct Merged {
    readers: Vec<LogReader>,
    heads: Vec<Option<Record>>,
    started: bool,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    topics: Vec<TopicInfo>,
}

impl Merged {
    fn new(readers: Vec<LogReader>) -> Self {
        let mut metadata: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
        let mut topics: Vec<TopicInfo> = Vec::new();
        for r in &readers {
            for (name, map) in r.metadata() {
                let entry = metadata.entry(name.clone()).or_default();
                for (k, v) in map {
                    entry.entry(k.clone()).or_insert_with(|| v.clone());
                }
            }
            for t in r.topics() {
                match topics.iter_mut().find(|x| x.topic == t.topic) {
                    Some(x) => {
                        x.message_count = match (x.message_count, t.message_count) {
                            (Some(a), Some(b)) => Some(a + b),
                            _ => None,
                        }
                    }
                    None => topics.push(t.clone()),
                }
            }
        }
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        let heads = readers.iter().map(|_| None).collect();
        Merged {
            readers,
            heads,
            started: false,
            metadata,
            topics,
        }
    }

    fn fill(&mut self, i: usize) -> Result<(), ReadError> {
        let mut rec = self.heads[i].take().unwrap_or_default();
        match self.readers[i].next_into(&mut rec) {
            Some(Ok(())) => self.heads[i] = Some(rec),
            Some(Err(e)) => return Err(e),
            None => {}
        }
        Ok(())
    }

    fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        if !self.started {
            self.started = true;
            for i in 0..self.readers.len() {
                if let Err(e) = self.fill(i) {
                    return Some(Err(e));
                }
            }
        }
        let i = self
            .heads
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.as_ref().map(|h| (h.log_time_ns, i)))
            .min()?
            .1;
        let head = self.heads[i].as_mut().expect("chosen head is present");
        std::mem::swap(head, record);
        // The swapped-out record's allocations are refilled in place.
        let mut spare = self.heads[i].take().expect("chosen head is present");
        match self.readers[i].next_into(&mut spare) {
            Some(Ok(())) => self.heads[i] = Some(spare),
            Some(Err(e)) => return Some(Err(e)),
            None => {}
        }
        Some(Ok(()))
    }
}

/// How one topic's payloads are turned into [`Record`]s.
#[derive(Clone, Debug)]
pub(crate) struct ChannelDecoder {
    topic: Arc<str>,
    type_name: Arc<str>,
    decoder: Decoder,
    definition: DefinitionSource,
    /// The embedded definition could not be used: why, and what was done.
    definition_error: Option<String>,
}

#[derive(Clone, Debug)]
enum Decoder {
    Known(KnownType),
    /// Outside the log schema, decoded to a value tree.
    Dynamic(Arc<MsgLayout>),
    /// Outside the log schema: yielded as [`Message::Other`].
    Other,
    /// Cannot be decoded at all (not CDR, a definition that contradicts the
    /// log schema's); every message is skipped.
    Unusable(String),
}

/// An embedded schema: its encoding (`ros2msg`, `ros2idl`) and text.
pub(crate) type SchemaRef<'a> = Option<(&'a str, &'a [u8])>;

impl ChannelDecoder {
    /// `encoding` is the message (serialization) encoding, `cdr` for ROS 2;
    /// `schema` the definition the recording embeds, if any.
    pub(crate) fn new(
        topic: &str,
        type_name: &str,
        encoding: &str,
        schema: SchemaRef<'_>,
        ctx: &DecodeContext,
    ) -> Self {
        let (schema_encoding, schema_text) = schema.unwrap_or(("ros2msg", b""));
        let resolved = ctx
            .registry
            .resolve_schema(type_name, schema_encoding, schema_text);
        let definition = match &resolved {
            Ok((_, source)) => *source,
            Err(_) if !schema_text.is_empty() => DefinitionSource::Embedded,
            Err(_) => ctx
                .registry
                .get(type_name)
                .map_or(DefinitionSource::Missing, |(_, s)| s),
        };
        let known = KnownType::from_type_name(type_name);
        let definition_error = match &resolved {
            Err(e) if !schema_text.is_empty() => Some(match known {
                Some(_) => format!(
                    "the recording's definition of {type_name} is unusable ({e}): decoded with the log schema's"
                ),
                None if ctx.decode_other => {
                    format!("the recording's definition of {type_name} is unusable ({e}): its messages are skipped")
                }
                None => format!(
                    "the recording's definition of {type_name} is unusable ({e}); its messages are outside the log schema and not decoded"
                ),
            }),
            _ => None,
        };
        let decoder = if encoding != "cdr" {
            Decoder::Unusable(format!("message encoding {encoding:?} is not CDR"))
        } else if let Some(kind) = known {
            known_decoder(kind, &resolved)
        } else {
            match resolved {
                Ok((layout, _)) if ctx.decode_other => Decoder::Dynamic(layout),
                Err(e) if ctx.decode_other => {
                    Decoder::Unusable(format!("no usable definition: {e}"))
                }
                _ => Decoder::Other,
            }
        };
        ChannelDecoder {
            topic: topic.into(),
            type_name: type_name.into(),
            decoder,
            definition,
            definition_error,
        }
    }

    /// Why the recording's own definition of this channel's type could not
    /// be used, when it could not (a parse error, a type that refers to
    /// itself, nesting too deep), and what was done instead.
    pub(crate) fn definition_error(&self) -> Option<&str> {
        self.definition_error.as_deref()
    }

    pub(crate) fn topic(&self) -> &str {
        &self.topic
    }

    pub(crate) fn type_name(&self) -> &str {
        &self.type_name
    }

    pub(crate) fn definition(&self) -> DefinitionSource {
        self.definition
    }

    /// Decodes one payload into `record`; `false` with the failure counted.
    pub(crate) fn decode_into(
        &self,
        skipped: &mut SkipCounter,
        log_time_ns: u64,
        data: &[u8],
        record: &mut Record,
    ) -> bool {
        let result = match &self.decoder {
            Decoder::Known(kind) => {
                record.prepare(*kind);
                kind.decode_into(data, &mut record.message)
            }
            Decoder::Dynamic(layout) => decode_value(layout, data).map(|value| {
                record.message = Message::Value {
                    type_name: self.type_name.clone(),
                    value,
                };
            }),
            Decoder::Other => {
                record.message = Message::Other {
                    type_name: self.type_name.clone(),
                };
                Ok(())
            }
            Decoder::Unusable(why) => {
                skipped.add(
                    &self.topic,
                    &self.type_name,
                    log_time_ns,
                    why.clone(),
                    why.clone(),
                );
                return false;
            }
        };
        if let Err(e) = result {
            skipped.add(
                &self.topic,
                &self.type_name,
                log_time_ns,
                e.reason(),
                e.to_string(),
            );
            return false;
        }
        if !Arc::ptr_eq(&record.topic, &self.topic) {
            record.topic = self.topic.clone();
        }
        record.log_time_ns = log_time_ns;
        true
    }
}

/// The typed decoder of `kind`, unless the recording embeds a definition of
/// it that differs from the log schema's: then decoding it as ours would
/// misread every field, and its messages are skipped with that reason.
fn known_decoder(
    kind: KnownType,
    resolved: &Result<(Arc<MsgLayout>, DefinitionSource), DefError>,
) -> Decoder {
    let Ok((layout, DefinitionSource::Embedded)) = resolved else {
        return Decoder::Known(kind);
    };
    match MsgRegistry::bundled().resolve(kind.type_name()) {
        Ok(ours) if same_wire_layout(&ours, layout) => Decoder::Known(kind),
        Ok(_) => Decoder::Unusable(format!(
            "the recording's definition of {} differs from the log schema's",
            kind.type_name()
        )),
        Err(_) => Decoder::Known(kind),
    }
}

/// Same fields, names and types, all the way down (names of nested types
/// aside: `geometry_msgs/Point` and `Vector3` have the same wire form).
fn same_wire_layout(a: &MsgLayout, b: &MsgLayout) -> bool {
    use crate::registry::FieldKind;
    a.fields.len() == b.fields.len()
        && a.fields.iter().zip(&b.fields).all(|(x, y)| {
            x.name == y.name
                && x.array == y.array
                && match (&x.kind, &y.kind) {
                    (FieldKind::Message(m), FieldKind::Message(n)) => same_wire_layout(m, n),
                    (FieldKind::Primitive(p), FieldKind::Primitive(q)) => p == q,
                    (FieldKind::String { .. }, FieldKind::String { .. }) => true,
                    (FieldKind::WString { .. }, FieldKind::WString { .. }) => true,
                    _ => false,
                }
        })
}

/// Counts undecodable messages by `(topic, reason)`, naming the file the
/// first of them came from.
#[derive(Debug, Default)]
pub(crate) struct SkipCounter {
    file: PathBuf,
    entries: BTreeMap<(String, String), Skipped>,
}

impl SkipCounter {
    pub(crate) fn new(file: &Path) -> Self {
        SkipCounter {
            file: file.to_owned(),
            entries: BTreeMap::new(),
        }
    }

    /// The file that new entries name.
    pub(crate) fn set_file(&mut self, file: &Path) {
        file.clone_into(&mut self.file);
    }

    pub(crate) fn add(
        &mut self,
        topic: &str,
        type_name: &str,
        log_time_ns: u64,
        reason: String,
        full: String,
    ) {
        self.entries
            .entry((topic.to_owned(), reason.clone()))
            .or_insert_with(|| Skipped {
                file: self.file.clone(),
                topic: topic.to_owned(),
                type_name: type_name.to_owned(),
                reason,
                first_error: full,
                first_log_time_ns: log_time_ns,
                count: 0,
            })
            .count += 1;
    }

    /// Adds counts gathered elsewhere (another file of the same bag).
    pub(crate) fn absorb<'a>(&mut self, other: impl Iterator<Item = &'a Skipped>) {
        for s in other {
            let entry = self
                .entries
                .entry((s.topic.clone(), s.reason.clone()))
                .or_insert_with(|| Skipped {
                    count: 0,
                    ..s.clone()
                });
            entry.count += s.count;
        }
    }

    pub(crate) fn values(&self) -> impl Iterator<Item = &Skipped> {
        self.entries.values()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_keeps_each_types_buffers_across_interleaved_types() {
        let mut record = Record::default();
        record.prepare(KnownType::Broadcast);
        let Message::Broadcast(b) = &mut record.message else {
            panic!("a broadcast was prepared, got {:?}", record.message);
        };
        b.neighbors = Vec::with_capacity(16);
        b.neighbors.push("robot2".into());
        let buffer = b.neighbors.as_ptr();
        for kind in [KnownType::Odometry, KnownType::Status, KnownType::Pose] {
            record.prepare(kind);
            assert_eq!(known_type(&record.message), Some(kind));
        }
        record.prepare(KnownType::Broadcast);
        let Message::Broadcast(b) = &record.message else {
            panic!("a broadcast was prepared, got {:?}", record.message);
        };
        assert_eq!(
            b.neighbors.as_ptr(),
            buffer,
            "the broadcast's vector was reallocated"
        );
        assert_eq!(record.spares.0.len(), 3, "one spare per other type");
    }
}
