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
use std::path::Path;
use std::sync::Arc;

use crate::accounting::{Accounting, Loss, SkipCounter, Skipped, TopicInfo, Warning};
use crate::error::ReadError;
use crate::format::Format;
use crate::mcap_read::McapReader;
use crate::merge::{Merged, Part};
use crate::options::{DecodeContext, OpenOptions};
use crate::record::Record;
use crate::rosbag2::Rosbag2Reader;

/// The sources a [`LogReader`] reads from.
enum Source {
    Mcap(Box<McapReader>),
    Rosbag2(Box<Rosbag2Reader>),
    Merged(Box<Merged<LogReader>>),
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

impl Part for LogReader {
    fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        LogReader::next_into(self, record)
    }

    fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        LogReader::metadata(self)
    }

    fn topics(&self) -> &[TopicInfo] {
        LogReader::topics(self)
    }
}

impl Iterator for LogReader {
    type Item = Result<Record, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let mut record = Record::default();
        self.next_into(&mut record).map(|r| r.map(|()| record))
    }
}
