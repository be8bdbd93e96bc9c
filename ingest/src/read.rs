//! [`open`]: a recording as its metadata and a stream of decoded records;
//! [`open_many`]: several, merged into one log-time-ordered stream, each a
//! path or a [`LogSource`] (`NAME=PATH`).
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

use meshwatch_analyze::RobotTable;

use crate::accounting::{Accounting, Loss, SkipCounter, Skipped, TopicInfo, Warning};
use crate::detect::{refuse, sniff, FileKind};
use crate::error::ReadError;
use crate::format::Format;
use crate::hash::InputFile;
use crate::mcap_read::McapReader;
use crate::merge::{Merged, Part};
use crate::options::{DecodeContext, OpenOptions};
use crate::record::{Batch, Record};
use crate::ros1::Ros1BagReader;
use crate::rosbag2::compression::{decompress_file, decompressed_name};
use crate::rosbag2::Rosbag2Reader;
use crate::source::{AsLogSource, LogSource};
use crate::summary_info::PartFacts;

/// The sources a [`LogReader`] reads from.
enum Source {
    Mcap(Box<McapReader>),
    Rosbag2(Box<Rosbag2Reader>),
    Ros1(Box<Ros1BagReader>),
    Merged(Box<Merged<LogReader>>),
}

/// An open recording: its metadata, topics, and a time-ordered stream of
/// records (the iterator, or [`LogReader::next_into`] to reuse one record's
/// allocations). An `Err` item ends the stream.
pub struct LogReader {
    source: Source,
    /// Messages handed out (the records of a mapped message count once).
    yielded: u64,
    /// The robot it was opened for ([`LogSource::robot`]).
    robot: Option<String>,
    /// The records still to come of the last message a mapping read.
    batch: Batch,
    /// The robots whose names received broadcasts are read as
    /// ([`LogReader::resolve_names_in`]).
    names: Option<Arc<RobotTable>>,
}

/// Opens a recording: a rosbag2 directory (with `metadata.yaml`, or
/// without one: its storage files found and ordered as `ros2 bag reindex`
/// does), an `.mcap` file, a rosbag2 `.db3` given alone, a
/// file-compressed `.mcap.zstd` / `.db3.zstd` (decompressed to a temporary
/// file, within [`OpenOptions::max_decompressed_file_bytes`]), or a ROS 1
/// `.bag` (format 2.0). The file's first bytes decide, not its name; an
/// older ROS 1 bag (format 1.2) or a `metadata.yaml` is refused with what
/// to do.
pub fn open(path: impl AsRef<Path>) -> Result<LogReader, ReadError> {
    open_with(path, &OpenOptions::default())
}

/// [`open`] with options (a user's message definitions, dynamic decoding).
pub fn open_with(path: impl AsRef<Path>, options: &OpenOptions) -> Result<LogReader, ReadError> {
    open_in(&LogSource::path(path.as_ref()), &options.context()?)
}

/// Opens several recordings (one per robot is common) as one stream, merged
/// by log time (ties keep the order of `sources`). One is [`open_with`].
/// A source is a path, or a [`LogSource`] that assigns a recording's
/// un-namespaced schema topics to a robot (`tb1=run/tb1.mcap`: `/odom` is
/// read as `/tb1/odom`).
pub fn open_many<S: AsLogSource>(
    sources: &[S],
    options: &OpenOptions,
) -> Result<LogReader, ReadError> {
    let ctx = options.context()?;
    let mut readers = sources
        .iter()
        .map(|s| open_in(&s.to_log_source(), &ctx))
        .collect::<Result<Vec<_>, _>>()?;
    match readers.len() {
        0 => Err(ReadError::NoInput),
        1 => Ok(readers.pop().expect("one reader")),
        _ => Ok(LogReader {
            source: Source::Merged(Box::new(Merged::new(readers))),
            yielded: 0,
            robot: None,
            batch: Batch::default(),
            names: None,
        }),
    }
}

fn open_in(src: &LogSource, ctx: &Arc<DecodeContext>) -> Result<LogReader, ReadError> {
    let ctx = &match &src.robot {
        Some(robot) => Arc::new(ctx.with_robot(robot)),
        None => ctx.clone(),
    };
    let path = src.path.as_path();
    let source = if path.is_dir() {
        Source::Rosbag2(Box::new(Rosbag2Reader::open_dir(path, ctx)?))
    } else {
        match sniff(path)? {
            FileKind::Mcap => Source::Mcap(Box::new(McapReader::open_input(path, ctx)?)),
            FileKind::Sqlite => Source::Rosbag2(Box::new(Rosbag2Reader::open_db3(path, ctx)?)),
            FileKind::Zstd => open_compressed_file(path, ctx)?,
            FileKind::Ros1Bag => Source::Ros1(Box::new(Ros1BagReader::open(path, ctx)?)),
            other => return Err(refuse(path, other)),
        }
    };
    Ok(LogReader {
        source,
        yielded: 0,
        robot: src.robot.clone(),
        batch: Batch::default(),
        names: None,
    })
}

/// A lone `.mcap.zstd` or `.db3.zstd`: decompressed to a temporary file,
/// then read as what it holds.
fn open_compressed_file(path: &Path, ctx: &Arc<DecodeContext>) -> Result<Source, ReadError> {
    let hash = ctx.input_hash(path, "zstd");
    let done = decompress_file(
        path,
        &decompressed_name(path),
        ctx.max_decompressed_file_bytes,
        hash.as_ref(),
    )?;
    match sniff(done.temp.path())? {
        FileKind::Mcap => Ok(Source::Mcap(Box::new(McapReader::open_decompressed(
            path, done, hash, ctx,
        )?))),
        FileKind::Sqlite => Ok(Source::Rosbag2(Box::new(
            Rosbag2Reader::open_db3_decompressed(path, done, hash, ctx)?,
        ))),
        _ => Err(ReadError::Decompression {
            path: path.to_owned(),
            why: "it decompresses to neither an MCAP file nor a sqlite3 database".into(),
        }),
    }
}

impl LogReader {
    /// Reads the names of the received broadcasts of the log schema's
    /// typed channels as ids in `table`, where they would be copied as
    /// strings ([`Record::resolved_names`]): for a replay that looks them
    /// up in that table anyway. A copy whose names the table does not all
    /// have, or that a replay sets aside, is decoded as before; so is
    /// every record after `None`.
    pub fn resolve_names_in(&mut self, table: Option<Arc<RobotTable>>) {
        if let Source::Merged(m) = &mut self.source {
            for r in &mut m.readers {
                r.resolve_names_in(table.clone());
            }
        }
        self.names = table;
    }

    /// Metadata records by name (MCAP metadata, rosbag2 `custom_data`).
    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        match &self.source {
            Source::Mcap(r) => r.metadata(),
            Source::Rosbag2(r) => r.metadata(),
            Source::Ros1(r) => r.metadata(),
            Source::Merged(m) => &m.metadata,
        }
    }

    /// The topics the recording declares, sorted by name. (An MCAP read
    /// without a summary adds topics as its chunks reveal them.)
    pub fn topics(&self) -> &[TopicInfo] {
        match &self.source {
            Source::Mcap(r) => r.topics(),
            Source::Rosbag2(r) => r.topics(),
            Source::Ros1(r) => r.topics(),
            Source::Merged(m) => &m.topics,
        }
    }

    /// Messages that could not be decoded so far, by topic and reason.
    pub fn skipped(&self) -> Vec<Skipped> {
        match &self.source {
            Source::Mcap(r) => r.skipped().cloned().collect(),
            Source::Rosbag2(r) => r.skipped(),
            Source::Ros1(r) => r.skipped().cloned().collect(),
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
            Source::Ros1(r) => r.warnings(),
            Source::Merged(m) => m.readers.iter().flat_map(LogReader::warnings).collect(),
        }
    }

    /// What could not be read at all, so far (complete once the stream ended).
    pub fn losses(&self) -> Vec<Loss> {
        match &self.source {
            Source::Mcap(r) => r.losses().to_vec(),
            Source::Rosbag2(r) => r.losses(),
            Source::Ros1(r) => r.losses().to_vec(),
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
            Source::Ros1(r) => r.declared_message_count(),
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

    /// Whether records come in log-time order (false for an MCAP or a ROS
    /// 1 bag read linearly because it has no usable index: then chunks come
    /// in file order, each chunk's messages in log-time order).
    pub fn is_time_ordered(&self) -> bool {
        match &self.source {
            Source::Mcap(r) => r.is_indexed(),
            Source::Rosbag2(_) => true,
            Source::Ros1(r) => r.is_time_ordered(),
            Source::Merged(m) => m.readers.iter().all(LogReader::is_time_ordered),
        }
    }

    /// The form of the recording (of the first, when merged).
    pub fn format(&self) -> Format {
        match &self.source {
            Source::Mcap(_) => Format::Mcap,
            Source::Rosbag2(r) if r.storage_identifier() == "mcap" => Format::Rosbag2Mcap,
            Source::Rosbag2(_) => Format::Rosbag2Sqlite3,
            Source::Ros1(_) => Format::Ros1Bag,
            Source::Merged(m) => m.readers[0].format(),
        }
    }

    /// The ROS distribution that wrote a rosbag2 bag (its `metadata.yaml`,
    /// or what its storage stores: the sqlite `metadata` or `schema` table,
    /// an MCAP's `rosbag2` metadata record), when it says; an empty one
    /// says nothing.
    pub fn distro(&self) -> Option<&str> {
        match &self.source {
            Source::Mcap(r) => r.distro(),
            Source::Rosbag2(r) => r.distro(),
            Source::Ros1(_) => None,
            Source::Merged(m) => m.readers.iter().find_map(LogReader::distro),
        }
    }

    /// How the recording is compressed beyond its MCAP chunks, when it is:
    /// `zstd per message` or `zstd per file` (rosbag2's compression
    /// modes), with `, not declared` when only the payloads said so; a ROS
    /// 1 bag's `bz2 chunks` or `lz4 chunks`.
    pub fn compression(&self) -> Option<String> {
        match &self.source {
            Source::Mcap(r) => r.compression(),
            Source::Rosbag2(r) => r.compression(),
            Source::Ros1(r) => r.compression(),
            Source::Merged(m) => m.readers.iter().find_map(LogReader::compression),
        }
    }

    /// The robot the recording was opened for ([`LogSource::robot`]).
    pub fn robot(&self) -> Option<&str> {
        self.robot.as_deref()
    }

    /// The least and the greatest log time of every message read so far,
    /// decoded or not (complete once the stream has ended).
    pub fn seen_time_bounds(&self) -> Option<(u64, u64)> {
        match &self.source {
            Source::Mcap(r) => r.seen_time_bounds(),
            Source::Rosbag2(r) => r.seen_time_bounds(),
            Source::Ros1(r) => r.seen_time_bounds(),
            Source::Merged(m) => m
                .readers
                .iter()
                .filter_map(LogReader::seen_time_bounds)
                .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1))),
        }
    }

    /// Every input file read (storage files, `metadata.yaml`), with its
    /// size and SHA-256, hashed as it was read. The hashes are complete
    /// once the stream has ended; before that, or with
    /// [`OpenOptions::hash_inputs`] off, `sha256` is `None`.
    pub fn inputs(&self) -> Vec<InputFile> {
        match &self.source {
            Source::Mcap(r) => r.inputs(),
            Source::Rosbag2(r) => r.inputs(),
            Source::Ros1(r) => r.inputs(),
            Source::Merged(m) => m.readers.iter().flat_map(LogReader::inputs).collect(),
        }
    }

    /// What each recording says of itself, without reading its messages.
    pub(crate) fn facts(&self) -> Vec<PartFacts> {
        match &self.source {
            Source::Mcap(r) => vec![r.facts()],
            Source::Rosbag2(r) => vec![r.facts()],
            Source::Ros1(r) => vec![r.facts()],
            Source::Merged(m) => m.readers.iter().flat_map(LogReader::facts).collect(),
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
    ///
    /// A message a mapping reads as several records (one per element of a
    /// sliced array) gives them one call each, with its topic and log time;
    /// one that gives none (an empty array) is counted as read and passed.
    pub fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        let same = match (&record.names.table, &self.names) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (a, b) => a.is_none() && b.is_none(),
        };
        if !same {
            record.names.table = self.names.clone();
        }
        if self.batch.next_into(record) {
            return Some(Ok(()));
        }
        loop {
            let item = match &mut self.source {
                Source::Mcap(r) => r.next_into(record),
                Source::Rosbag2(r) => r.next_into(record),
                Source::Ros1(r) => r.next_into(record),
                Source::Merged(m) => m.next_into(record),
            };
            if let Some(Ok(())) = item {
                self.yielded += 1;
                if !self.batch.take_from(record) {
                    continue;
                }
            }
            return item;
        }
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
