//! Reading a rosbag2 bag: a directory with `metadata.yaml` (versions 1 to
//! 9), a directory without one (its storage files found as `ros2 bag
//! reindex` finds them, [`crate::reindex`]), or a `.db3` given alone (also
//! file-compressed, `.db3.zstd`). Storage files are read one after the
//! other (rosbag2 splits a bag by size or duration, so each file follows the
//! one before). A storage file listed but missing, or holding fewer
//! messages than `metadata.yaml` declares, is a [`Loss`]; one holding more
//! is a [`Warning`]. A `.db3` cut short, or whose rows stop at a sqlite
//! error, is read up to the damage and what it held beyond is a [`Loss`]
//! (counted from `metadata.yaml`, or from the file's own count when it
//! could be taken); the rest of the bag is read.
//!
//! Compression ([`crate::rosbag2::compression`]): `compression_mode:
//! message` payloads are decompressed per message; `file` storage files
//! are decompressed whole to temporary files when the bag is opened. A
//! `.db3` whose first payload is a zstd frame although nothing declares it
//! (a Foxy or Galactic file given alone, or a folder without
//! `metadata.yaml`) is read decompressed, with a warning.
//!
//! This module holds the reader's state and what it says of the bag: its
//! topics, metadata, losses and warnings, and [`Rosbag2Reader::facts`].
//! Finding the storage files and what the bag declares of them is
//! [`open`]'s; one storage file, sqlite3 or MCAP (decompressed, looked at
//! when the bag is opened, its channels), is [`storage`]'s; reading the
//! files one after the other as records is [`stream`]'s.

mod open;
mod storage;
mod stream;

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::accounting::{Loss, SkipCounter, Skipped, TopicInfo, Warning};
use crate::hash::{InputFile, InputHash};
use crate::mcap_read::McapReader;
use crate::options::DecodeContext;
use crate::rosbag2::sqlite::SqliteReader;
use crate::summary_info::{seconds, Figure, PartFacts};

use storage::{StorageFile, StorageKind};
use stream::FileSource;

/// rosbag2's compression modes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Compression {
    None,
    /// Each payload a zstd frame, as the metadata declares.
    Message,
    /// Each storage file a zstd frame.
    File,
}

/// How the bag was found, for [`Rosbag2Reader::facts`].
#[derive(Clone, Copy, Debug)]
enum Origin {
    /// `metadata.yaml`'s `starting_time` and `duration`.
    MetadataYaml { start_ns: u64, duration_ns: u64 },
    /// A directory without `metadata.yaml`.
    Reindexed,
    /// A `.db3` given alone.
    Lone,
}

/// An open rosbag2 bag; iterate it for records.
pub(crate) struct Rosbag2Reader {
    storage: StorageKind,
    compression: Compression,
    ctx: Arc<DecodeContext>,
    files: Vec<StorageFile>,
    next_file: usize,
    current: Option<FileSource>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    topics: Vec<TopicInfo>,
    distro: Option<String>,
    declared: Option<u64>,
    skipped: SkipCounter,
    losses: Vec<Loss>,
    warnings: Vec<Warning>,
    /// What is worth saying but is not wrong (how a listed path was found).
    notes: Vec<String>,
    /// Per storage file: the rows it was counted to hold when opened, else
    /// what `metadata.yaml` lists for it.
    expected: HashMap<PathBuf, u64>,
    /// `metadata.yaml`, hashed.
    yaml: Option<(PathBuf, Option<InputHash>)>,
    origin: Origin,
    /// Files found at open to hold zstd frames that nothing declared.
    sniffed: HashSet<PathBuf>,
    /// Bytes decompressed into temporary files so far (against the cap).
    decompressed_bytes: u64,
    /// Where a lone file's counts came from.
    lone_count_source: &'static str,
    seen: Option<(u64, u64)>,
    done: bool,
}

impl Rosbag2Reader {
    fn new(storage: StorageKind, ctx: &Arc<DecodeContext>, first: &Path, origin: Origin) -> Self {
        Rosbag2Reader {
            storage,
            compression: Compression::None,
            ctx: ctx.clone(),
            files: Vec::new(),
            next_file: 0,
            current: None,
            metadata: BTreeMap::new(),
            topics: Vec::new(),
            distro: None,
            declared: None,
            skipped: SkipCounter::new(first),
            losses: Vec::new(),
            warnings: Vec::new(),
            notes: Vec::new(),
            expected: HashMap::new(),
            yaml: None,
            origin,
            sniffed: HashSet::new(),
            decompressed_bytes: 0,
            lone_count_source: "sqlite3 messages table (counted)",
            seen: None,
            done: false,
        }
    }

    pub(crate) fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    pub(crate) fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// `ros_distro` of `metadata.yaml` (version 8 on), else of the first
    /// storage file (its sqlite `metadata` or `schema` table, its MCAP
    /// `rosbag2` record), when one says; an empty one says nothing.
    pub(crate) fn distro(&self) -> Option<&str> {
        self.distro.as_deref()
    }

    /// `zstd per message` or `zstd per file` when compressed (with `, not
    /// declared` when only the payloads said so).
    pub(crate) fn compression(&self) -> Option<String> {
        match self.compression {
            Compression::Message => Some("zstd per message".into()),
            Compression::File => Some("zstd per file".into()),
            Compression::None if !self.sniffed.is_empty() => {
                Some("zstd per message, not declared".into())
            }
            Compression::None => None,
        }
    }

    /// `sqlite3` or `mcap`.
    pub(crate) fn storage_identifier(&self) -> &'static str {
        match self.storage {
            StorageKind::Sqlite3 => "sqlite3",
            StorageKind::Mcap => "mcap",
        }
    }

    /// `message_count` of `metadata.yaml` (or what a lone `.db3`, or the
    /// files of a directory without `metadata.yaml`, hold).
    pub(crate) fn declared_message_count(&self) -> Option<u64> {
        self.declared
    }

    pub(crate) fn skipped(&self) -> Vec<Skipped> {
        let mut all = SkipCounter::default();
        all.absorb(self.skipped.values());
        if let Some(FileSource::Mcap(r)) = &self.current {
            all.absorb(r.skipped());
        }
        all.values().cloned().collect()
    }

    pub(crate) fn losses(&self) -> Vec<Loss> {
        let mut all = self.losses.clone();
        if let Some(FileSource::Mcap(r)) = &self.current {
            all.extend_from_slice(r.losses());
        }
        all
    }

    pub(crate) fn warnings(&self) -> Vec<Warning> {
        let mut all = self.warnings.clone();
        if let Some(FileSource::Mcap(r)) = &self.current {
            all.extend(r.warnings());
        }
        all
    }

    /// Least and greatest log time of every message read so far.
    pub(crate) fn seen_time_bounds(&self) -> Option<(u64, u64)> {
        let current = match &self.current {
            Some(FileSource::Mcap(r)) => r.seen_time_bounds(),
            _ => None,
        };
        merge_bounds(self.seen, current)
    }

    /// `metadata.yaml` and every storage file, with their hashes once read.
    pub(crate) fn inputs(&self) -> Vec<InputFile> {
        let mut all = Vec::new();
        if let Some((path, hash)) = &self.yaml {
            all.push(match hash {
                Some(h) => h.get(),
                None => InputFile {
                    path: path.clone(),
                    role: "metadata.yaml".into(),
                    bytes: std::fs::metadata(path).map_or(0, |m| m.len()),
                    sha256: None,
                    error: None,
                },
            });
        }
        for f in &self.files {
            all.extend(f.inputs());
        }
        all
    }

    /// What the bag says of itself without reading its messages
    /// ([`crate::summary_info`]): the declared count, and the time span of
    /// its storage files (each `.db3`'s least and greatest timestamp, each
    /// MCAP's summary), checked against `metadata.yaml`'s.
    pub(crate) fn facts(&self) -> PartFacts {
        let mut notes = self.notes.clone();
        for f in &self.files {
            if let Some((wal, _)) = &f.wal {
                let bytes = std::fs::metadata(wal).map_or(0, |m| m.len());
                notes.push(format!(
                    "{} holds {bytes} bytes of writes not yet in {} (a recording cut before its database was closed): both were read from a private copy under the temporary directory, so its messages count and nothing is written beside the recording",
                    wal.display(),
                    f.path.display()
                ));
            }
        }
        let mut bounds: Option<(u64, u64)> = None;
        let mut missing = None;
        let mut span_source = "storage files";
        for f in &self.files {
            match self.storage {
                StorageKind::Sqlite3 => {
                    span_source = "storage files (sqlite3 least and greatest timestamp)";
                    let got = SqliteReader::open(&f.open).and_then(|r| r.time_bounds());
                    match got {
                        Ok(Some((lo, hi))) => {
                            let b = (
                                u64::try_from(lo).unwrap_or(0),
                                u64::try_from(hi).unwrap_or(0),
                            );
                            bounds = merge_bounds(bounds, Some(b));
                        }
                        Ok(None) => {}
                        Err(e) => {
                            missing.get_or_insert(format!(
                                "{}: its time span could not be read ({e})",
                                f.path.display()
                            ));
                        }
                    }
                }
                StorageKind::Mcap => {
                    span_source = "storage files (MCAP summaries)";
                    match McapReader::open_named(&f.open, &f.path, &self.ctx, None, None) {
                        Ok(r) => {
                            let pf = r.facts();
                            if let Some(why) = pf.missing {
                                missing.get_or_insert(format!("{}: {why}", f.path.display()));
                            }
                            notes.extend(pf.notes);
                            if let (Some(s), Some(e)) = (pf.start, pf.end) {
                                bounds = merge_bounds(bounds, Some((s.value, e.value)));
                            }
                        }
                        Err(e) => {
                            missing.get_or_insert(format!("{e}"));
                        }
                    }
                }
            }
        }
        let count_source = match self.origin {
            Origin::MetadataYaml { .. } => "metadata.yaml",
            Origin::Reindexed => "storage files (no metadata.yaml)",
            Origin::Lone => self.lone_count_source,
        };
        if let Origin::MetadataYaml {
            start_ns,
            duration_ns,
        } = self.origin
        {
            if let Some((lo, hi)) = bounds {
                let yaml_end = start_ns.saturating_add(duration_ns);
                if start_ns != lo || yaml_end != hi {
                    notes.push(format!(
                        "metadata.yaml says starting_time {} s and duration {} s (to {} s); its storage files span {} s to {} s: the files' span is taken",
                        seconds(start_ns),
                        seconds(duration_ns),
                        seconds(yaml_end),
                        seconds(lo),
                        seconds(hi)
                    ));
                }
            }
        }
        let counted = self.topics.iter().all(|t| t.message_count.is_some());
        // What metadata.yaml declares is not what can be read when a file
        // it lists is missing or holds fewer messages: then count.
        if !self.losses.is_empty() {
            let more = match self.losses.len() {
                1 => String::new(),
                n => format!(" (and {} more losses)", n - 1),
            };
            missing.get_or_insert(format!("{}{more}", self.losses[0].reason));
        }
        PartFacts {
            path: self
                .yaml
                .as_ref()
                .and_then(|(p, _)| p.parent().map(Path::to_owned))
                .unwrap_or_else(|| {
                    self.files
                        .first()
                        .map(|f| f.path.clone())
                        .unwrap_or_default()
                }),
            message_count: self.declared.map(|n| Figure::new(n, count_source)),
            start: bounds.map(|b| Figure::new(b.0, span_source)),
            end: bounds.map(|b| Figure::new(b.1, span_source)),
            complete: missing.is_none() && counted && self.declared.is_some(),
            missing: missing.or_else(|| {
                (!counted || self.declared.is_none())
                    .then(|| "some storage file could not be counted".to_owned())
            }),
            notes,
        }
    }
}

fn merge_bounds(a: Option<(u64, u64)>, b: Option<(u64, u64)>) -> Option<(u64, u64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, b) => a.or(b),
    }
}
