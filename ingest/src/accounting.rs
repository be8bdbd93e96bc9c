//! The counts of messages: what a reader says of what it read (the topics a
//! recording declares, messages it could not decode ([`Skipped`]), parts it
//! could not read at all ([`Loss`]), what is not right but lost nothing
//! ([`Warning`]), and the sum of it all against what the recording declares
//! ([`Accounting`])), and what a finished writer wrote ([`WriteSummary`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::registry::DefinitionSource;

/// A topic as the recording declares it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    /// The topic's name.
    pub topic: String,
    /// Its type, as the recording names it.
    pub type_name: String,
    /// From the recording's index; `None` when it has none.
    pub message_count: Option<u64>,
    /// Where the definition its messages are decoded with comes from.
    pub definition: DefinitionSource,
    /// The message (serialization) encoding: `cdr` for ROS 2.
    pub message_encoding: String,
    /// The encoding of the definition the recording embeds (`ros2msg`,
    /// `ros2idl`, `jsonschema`, ...); empty when it embeds none.
    pub schema_encoding: String,
    /// Why none of its messages can be decoded, when that is known without
    /// reading them: a message encoding other than CDR, a definition that
    /// contradicts the log schema's, no usable definition for dynamic
    /// decoding.
    pub undecodable: Option<String>,
    /// The mapping that reads it (the mission's `topics[i]`) and the schema
    /// topic its records are read as, when one does.
    pub mapped: Option<(usize, String)>,
    /// For a type outside the log schema that holds a position and a
    /// velocity: a `[[topics]]` block that would read it, to paste into a
    /// mission.
    pub starter_mapping: Option<String>,
}

/// Part of a recording that could not be read at all: a cut-off end, a chunk
/// with a bad CRC or bad compressed data, a storage file that holds fewer
/// messages than its index declares.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Loss {
    /// The file that was damaged.
    pub file: PathBuf,
    /// What the damage was.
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
    /// The file read.
    pub file: PathBuf,
    /// The topic it concerns, when it concerns one.
    pub topic: Option<String>,
    /// What is not right.
    pub message: String,
}

/// The log times a reader handed out: their least and greatest, and how
/// many came before the one handed out just before them.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct HandedOut {
    last: u64,
    /// Messages that came out of log-time order.
    pub(crate) out_of_order: u64,
    /// The least and the greatest log time.
    pub(crate) bounds: Option<(u64, u64)>,
}

impl HandedOut {
    /// A message of log time `t` was handed out.
    pub(crate) fn note(&mut self, t: u64) {
        if t < self.last {
            self.out_of_order += 1;
        }
        self.last = t;
        self.bounds = Some(
            self.bounds
                .map_or((t, t), |(lo, hi)| (lo.min(t), hi.max(t))),
        );
    }
}

impl Warning {
    /// Chunks that overlap in log time went over the held-bytes cap `cap`
    /// (MCAP and ROS 1 bags alike): `out_of_order` messages came out of
    /// log-time order.
    pub(crate) fn held_cap(file: &std::path::Path, cap: u64, out_of_order: u64) -> Warning {
        Warning {
            file: file.to_owned(),
            topic: None,
            message: format!(
                "chunks that overlap in log time would need more than {cap} bytes held \
                 decompressed (the cap): read partly in file order, {out_of_order} messages out of \
                 log-time order"
            ),
        }
    }
}

/// Every message a recording declares, as used, skipped or lost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Accounting {
    /// What the file's statistics or `metadata.yaml` declare; `None` when
    /// it declares nothing (an MCAP cut before its summary).
    pub declared: Option<u64>,
    /// Records handed out.
    pub yielded: u64,
    /// Messages read but not decodable ([`LogReader::skipped`](crate::LogReader::skipped)).
    pub skipped: u64,
    /// Messages known lost ([`LogReader::losses`](crate::LogReader::losses)).
    pub lost: u64,
    /// Some loss has no known message count.
    pub lost_unknown: bool,
}

impl Accounting {
    /// Whether used + skipped + lost is what the file declares.
    pub fn balances(&self) -> bool {
        self.declared == Some(self.yielded + self.skipped + self.lost)
    }

    pub(crate) fn add(&mut self, other: &Accounting) {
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

/// Messages of one topic that could not be decoded for one reason.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Skipped {
    /// The file the first of them was read from.
    pub file: PathBuf,
    /// Their topic.
    pub topic: String,
    /// Their type, as the recording names it (empty when it names none).
    pub type_name: String,
    /// What went wrong, without offsets, so that equal failures group.
    pub reason: String,
    /// The first failure in full, with its offset.
    pub first_error: String,
    /// Log time of the first of them, ns since the epoch.
    pub first_log_time_ns: u64,
    /// How many.
    pub count: u64,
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

/// How many messages one topic received.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicCount {
    /// The topic.
    pub topic: String,
    /// Its type, `pkg/msg/Type`.
    pub type_name: String,
    /// Messages written on it.
    pub count: u64,
}

/// What a finished writer wrote, topics sorted by name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WriteSummary {
    /// Every topic written, sorted by name.
    pub topics: Vec<TopicCount>,
}

impl WriteSummary {
    /// Messages written, over every topic.
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }
}
