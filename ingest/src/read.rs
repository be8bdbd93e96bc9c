//! [`open`]: a recording as its metadata and a stream of decoded records.
//!
//! Messages whose type is not in the log schema come through as
//! [`Message::Other`]; a message that cannot be decoded is not yielded but
//! counted in [`LogReader::skipped`] with its topic, log time and reason.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use meshwatch_analyze::schema::{Broadcast, Odometry, PoseStamped, Status};

use crate::cdr::CdrError;
use crate::mcap_read::McapReader;
use crate::message::RosMessage;
use crate::msgdef::normalize_type_name;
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
}

/// A topic as the recording declares it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    pub topic: String,
    pub type_name: String,
    /// From the recording's index; `None` when it has none.
    pub message_count: Option<u64>,
}

/// Messages of one topic that could not be decoded for one reason.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Skipped {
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
    #[error("{path}: rosbag2 storage {storage:?} is not supported (sqlite3 and mcap are)")]
    UnsupportedStorage { path: PathBuf, storage: String },
    #[error("{path}: not a recording meshwatch knows (expected an .mcap or .db3 file or a rosbag2 directory)")]
    UnknownFormat { path: PathBuf },
}

/// The sources a [`LogReader`] reads from.
enum Source {
    Mcap(Box<McapReader>),
    Rosbag2(Box<Rosbag2Reader>),
}

/// An open recording: its metadata, topics, and a time-ordered stream of
/// records (the iterator). An `Err` item ends the stream.
pub struct LogReader {
    source: Source,
}

/// Opens a recording: a rosbag2 directory (with `metadata.yaml`), an
/// `.mcap` file, or a rosbag2 `.db3` given alone. The file's first bytes
/// decide, not its name.
pub fn open(path: impl AsRef<Path>) -> Result<LogReader, ReadError> {
    let path = path.as_ref();
    let io_err = |source| ReadError::Io {
        path: path.to_owned(),
        source,
    };
    let source = if path.is_dir() {
        Source::Rosbag2(Box::new(Rosbag2Reader::open_dir(path)?))
    } else {
        let mut magic = [0u8; 16];
        let mut file = std::fs::File::open(path).map_err(io_err)?;
        let n = read_up_to(&mut file, &mut magic).map_err(io_err)?;
        let magic = &magic[..n];
        if magic.starts_with(MCAP_MAGIC) {
            Source::Mcap(Box::new(McapReader::open(path)?))
        } else if magic.starts_with(SQLITE_MAGIC) {
            Source::Rosbag2(Box::new(Rosbag2Reader::open_db3(path)?))
        } else {
            return Err(ReadError::UnknownFormat {
                path: path.to_owned(),
            });
        }
    };
    Ok(LogReader { source })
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
        }
    }

    /// The topics the recording declares, sorted by name.
    pub fn topics(&self) -> &[TopicInfo] {
        match &self.source {
            Source::Mcap(r) => r.topics(),
            Source::Rosbag2(r) => r.topics(),
        }
    }

    /// Messages that could not be decoded so far, by topic and reason.
    pub fn skipped(&self) -> Vec<Skipped> {
        match &self.source {
            Source::Mcap(r) => r.skipped().cloned().collect(),
            Source::Rosbag2(r) => r.skipped(),
        }
    }

    /// Whether records come in log-time order (false for an MCAP read
    /// linearly because it has no usable index: then they come in file order).
    pub fn is_time_ordered(&self) -> bool {
        match &self.source {
            Source::Mcap(r) => r.is_indexed(),
            Source::Rosbag2(_) => true,
        }
    }

    /// The form of the recording.
    pub fn format(&self) -> Format {
        match &self.source {
            Source::Mcap(_) => Format::Mcap,
            Source::Rosbag2(r) if r.storage_identifier() == "mcap" => Format::Rosbag2Mcap,
            Source::Rosbag2(_) => Format::Rosbag2Sqlite3,
        }
    }

    /// The ROS distribution that wrote a rosbag2 bag, when it says.
    pub fn distro(&self) -> Option<&str> {
        match &self.source {
            Source::Mcap(_) => None,
            Source::Rosbag2(r) => r.distro(),
        }
    }
}

impl Iterator for LogReader {
    type Item = Result<Record, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        match &mut self.source {
            Source::Mcap(r) => r.next(),
            Source::Rosbag2(r) => r.next(),
        }
    }
}

/// How one topic's payloads are turned into [`Record`]s.
#[derive(Clone, Debug)]
pub(crate) struct ChannelDecoder {
    topic: Arc<str>,
    type_name: Arc<str>,
    decoder: Decoder,
}

#[derive(Clone, Debug)]
enum Decoder {
    Known(KnownType),
    /// Outside the log schema: yielded as [`Message::Other`].
    Other,
    /// Cannot be decoded at all (not CDR); every message is skipped.
    Unusable(String),
}

impl ChannelDecoder {
    /// `encoding` is the message (serialization) encoding, `cdr` for ROS 2.
    pub(crate) fn new(topic: &str, type_name: &str, encoding: &str) -> Self {
        let decoder = if encoding != "cdr" {
            Decoder::Unusable(format!("message encoding {encoding:?} is not CDR"))
        } else {
            match KnownType::from_type_name(type_name) {
                Some(kind) => Decoder::Known(kind),
                None => Decoder::Other,
            }
        };
        ChannelDecoder {
            topic: topic.into(),
            type_name: type_name.into(),
            decoder,
        }
    }

    /// The record of one payload, or `None` with the failure counted.
    pub(crate) fn decode(
        &self,
        skipped: &mut SkipCounter,
        log_time_ns: u64,
        data: &[u8],
    ) -> Option<Record> {
        let message = match &self.decoder {
            Decoder::Known(kind) => match kind.decode(data) {
                Ok(m) => m,
                Err(e) => {
                    skipped.add(
                        &self.topic,
                        &self.type_name,
                        log_time_ns,
                        e.reason(),
                        e.to_string(),
                    );
                    return None;
                }
            },
            Decoder::Other => Message::Other {
                type_name: self.type_name.clone(),
            },
            Decoder::Unusable(why) => {
                skipped.add(
                    &self.topic,
                    &self.type_name,
                    log_time_ns,
                    why.clone(),
                    why.clone(),
                );
                return None;
            }
        };
        Some(Record {
            topic: self.topic.clone(),
            log_time_ns,
            message,
        })
    }
}

/// Counts undecodable messages by `(topic, reason)`.
#[derive(Debug, Default)]
pub(crate) struct SkipCounter {
    entries: BTreeMap<(String, String), Skipped>,
}

impl SkipCounter {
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
