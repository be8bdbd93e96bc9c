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
//! Paths in `relative_file_paths` are tried as rosbag2 tries them: under
//! the bag directory as listed, then by their file name alone (Galactic
//! wrote version 4 files prefixed with the bag's name), and for versions
//! before 4 under the bag directory's parent. A path that is absolute or
//! climbs out (`..`) is taken by its file name alone.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use std::thread::JoinHandle;

use crate::accounting::{Loss, SkipCounter, Skipped, TopicInfo, Warning};
use crate::decoder::{not_cdr, ChannelDecoder};
use crate::error::{ReadError, SqliteError};
use crate::hash::{hash_on_thread, InputFile, InputHash};
use crate::mcap_read::McapReader;
use crate::options::DecodeContext;
use crate::record::Record;
use crate::registry::DefinitionSource;
use crate::rosbag2::compression::{
    decompress_file, decompressed_name, is_zstd_frame, Decompressed, PayloadCodec, TempFile,
};
use crate::rosbag2::metadata::{unflatten_custom_data, BagInfo};
use crate::rosbag2::sqlite::SqliteReader;
use crate::summary_info::{seconds, Figure, PartFacts};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum StorageKind {
    Sqlite3,
    Mcap,
}

/// rosbag2's compression modes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Compression {
    None,
    /// Each payload a zstd frame, as the metadata declares.
    Message,
    /// Each storage file a zstd frame.
    File,
}

/// One storage file of a bag.
struct StorageFile {
    /// As listed or found: named in losses, warnings and inputs.
    path: PathBuf,
    /// What is opened: `path`, or the decompressed copy of a `.zstd`.
    open: PathBuf,
    /// Keeps a decompressed copy until the reader is dropped.
    _temp: Option<TempFile>,
    role: &'static str,
    /// Its hash record (complete already for a decompressed file).
    hash: Option<InputHash>,
    /// A non-empty `-wal` beside a `.db3`: sqlite reads it too.
    wal: Option<(PathBuf, Option<InputHash>)>,
}

impl StorageFile {
    fn plain(path: &Path, storage: StorageKind, ctx: &DecodeContext) -> Self {
        let role = match storage {
            StorageKind::Sqlite3 => "sqlite3",
            StorageKind::Mcap => "mcap",
        };
        let wal = match storage {
            StorageKind::Sqlite3 => {
                let mut w = path.as_os_str().to_owned();
                w.push("-wal");
                let w = PathBuf::from(w);
                (std::fs::metadata(&w).is_ok_and(|m| m.len() > 0)).then(|| {
                    let h = ctx.input_hash(&w, "sqlite3-wal");
                    (w, h)
                })
            }
            StorageKind::Mcap => None,
        };
        StorageFile {
            path: path.to_owned(),
            open: path.to_owned(),
            _temp: None,
            role,
            hash: ctx.input_hash(path, role),
            wal,
        }
    }

    fn decompressed(
        path: &Path,
        done: Decompressed,
        hash: Option<InputHash>,
        role: &'static str,
    ) -> Self {
        StorageFile {
            path: path.to_owned(),
            open: done.temp.path().to_owned(),
            _temp: Some(done.temp),
            role,
            hash,
            wal: None,
        }
    }

    fn is_decompressed(&self) -> bool {
        self._temp.is_some()
    }

    fn inputs(&self) -> Vec<InputFile> {
        let entry = |path: &Path, role: &str, hash: &Option<InputHash>| match hash {
            Some(h) => h.get(),
            None => InputFile {
                path: path.to_owned(),
                role: role.to_owned(),
                bytes: std::fs::metadata(path).map_or(0, |m| m.len()),
                sha256: None,
                error: None,
            },
        };
        let mut all = vec![entry(&self.path, self.role, &self.hash)];
        if let Some((w, h)) = &self.wal {
            all.push(entry(w, "sqlite3-wal", h));
        }
        all
    }
}

struct SqliteSource {
    path: PathBuf,
    reader: SqliteReader,
    channels: HashMap<i64, ChannelDecoder>,
    /// Rows read so far.
    rows: u64,
    /// Rows the file should hold: its own count, else `metadata.yaml`'s.
    expected: Option<u64>,
    codec: PayloadCodec,
    /// Hashing the file (and its `-wal`) beside sqlite's reads.
    hashing: Vec<JoinHandle<()>>,
}

enum FileSource {
    Sqlite(Box<SqliteSource>),
    Mcap(Box<McapReader>),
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

fn sqlite_error(path: &Path) -> impl Fn(rusqlite::Error) -> ReadError + '_ {
    move |source| ReadError::Sqlite {
        path: path.to_owned(),
        source: SqliteError(source),
    }
}

/// What one storage file says of itself when it is opened.
struct FileLook {
    /// With their counts when asked for (a `.db3`: a scan of its rows).
    topics: Vec<TopicInfo>,
    /// Messages it holds, when they could be counted.
    rows: Option<u64>,
    /// Where the per-topic counts came from, when asked for.
    count_source: &'static str,
    distro: Option<String>,
    /// The bag metadata it stores (sqlite `metadata` table, Iron on).
    stored: Option<BagInfo>,
}

/// The channels of a `.db3` with its topics (counted when `with_counts` and
/// the file allows); definition problems go to `warnings`. `path` names the
/// file in what is reported.
fn sqlite_channels(
    reader: &SqliteReader,
    path: &Path,
    ctx: &DecodeContext,
    with_counts: bool,
    warnings: &mut Vec<Warning>,
) -> Result<(HashMap<i64, ChannelDecoder>, Vec<TopicInfo>), ReadError> {
    let defs = match reader.definitions() {
        Ok(defs) => defs,
        Err(e) => {
            warnings.push(Warning {
                file: path.to_owned(),
                topic: None,
                message: format!(
                    "the message_definitions table is unreadable ({e}): bundled definitions are used"
                ),
            });
            HashMap::new()
        }
    };
    let listed = if with_counts {
        reader.topics_counted_if_possible()
    } else {
        reader.topics(false)
    };
    let mut channels = HashMap::new();
    let mut topics = Vec::new();
    for t in listed.map_err(sqlite_error(path))? {
        // rosbag2 keys a service's definition by the service type, not
        // the event type its topic carries.
        let def = defs.get(&t.type_name).or_else(|| {
            t.type_name
                .strip_suffix("_Event")
                .filter(|base| base.contains("/srv/"))
                .and_then(|base| defs.get(base))
        });
        let schema = def
            .filter(|(encoding, _)| !encoding.is_empty() && encoding != "unknown")
            .map(|(encoding, text)| (encoding.as_str(), text.as_bytes()));
        let chan = ChannelDecoder::new(&t.name, &t.type_name, &t.serialization_format, schema, ctx);
        if let Some(why) = chan.definition_error() {
            warnings.push(Warning {
                file: path.to_owned(),
                topic: Some(chan.topic().to_owned()),
                message: why.to_owned(),
            });
        }
        topics.push(chan.topic_info(t.count));
        channels.insert(t.id, chan);
    }
    Ok((channels, topics))
}

/// Where a `relative_file_paths` entry is, and how it was found when not
/// as listed.
fn resolve_storage_path(dir: &Path, rel: &str, version: u32) -> (PathBuf, Option<String>) {
    let rel_path = Path::new(rel);
    let name = rel_path.file_name().map_or(rel_path, Path::new);
    let contained = rel_path
        .components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
    let direct = dir.join(rel_path);
    if contained && direct.is_file() {
        return (direct, None);
    }
    let by_name = dir.join(name);
    if by_name.is_file() {
        let note = (rel_path != name).then(|| {
            "metadata.yaml lists storage files under another directory (Galactic wrote version 4 compressed bags so, with the bag's name prefixed): they were found in the bag's directory by their file names, as rosbag2 does".to_owned()
        });
        return (by_name, note);
    }
    if version < 4 && contained {
        if let Some(parent) = dir.parent() {
            let p = parent.join(rel_path);
            if p.is_file() {
                let note = format!(
                    "metadata.yaml (version {version}) lists storage files relative to the bag's parent directory: found there, as rosbag2 reads versions before 4"
                );
                return (p, Some(note));
            }
        }
    }
    (by_name, None)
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

    /// Opens a bag directory through its `metadata.yaml`, or, without one,
    /// through the storage files in it.
    pub(crate) fn open_dir(dir: &Path, ctx: &Arc<DecodeContext>) -> Result<Self, ReadError> {
        let yaml_path = dir.join("metadata.yaml");
        if !yaml_path.exists() {
            return Self::open_reindexed(dir, ctx);
        }
        let io = |source| ReadError::Io {
            path: yaml_path.clone(),
            source,
        };
        let bytes = std::fs::read(&yaml_path).map_err(io)?;
        let yaml_hash = ctx.input_hash(&yaml_path, "metadata.yaml");
        if let Some(h) = &yaml_hash {
            h.complete_with(&bytes);
        }
        let text = String::from_utf8(bytes)
            .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?;
        let info = BagInfo::from_yaml_file(&text).map_err(|source| ReadError::Yaml {
            path: yaml_path.clone(),
            source,
        })?;
        let storage = match info.storage_identifier.as_str() {
            "sqlite3" => StorageKind::Sqlite3,
            "mcap" => StorageKind::Mcap,
            other => {
                return Err(ReadError::UnsupportedStorage {
                    path: yaml_path,
                    storage: other.to_owned(),
                })
            }
        };
        let mode = info.compression_mode.trim().to_ascii_uppercase();
        let format = info.compression_format.trim();
        let compression = match mode.as_str() {
            "" | "NONE" => Compression::None,
            "MESSAGE" | "FILE" if format.eq_ignore_ascii_case("zstd") || format.is_empty() => {
                if mode == "MESSAGE" {
                    Compression::Message
                } else {
                    Compression::File
                }
            }
            _ => {
                return Err(ReadError::UnsupportedStorage {
                    path: yaml_path,
                    storage: format!(
                        "{} compressed by {} with {:?} (zstd is)",
                        info.storage_identifier, info.compression_mode, info.compression_format
                    ),
                })
            }
        };
        let mut reader = Rosbag2Reader::new(
            storage,
            ctx,
            dir,
            Origin::MetadataYaml {
                start_ns: info.starting_time.nanoseconds_since_epoch,
                duration_ns: info.duration.nanoseconds,
            },
        );
        reader.compression = compression;
        reader.yaml = Some((yaml_path.clone(), yaml_hash));
        reader.metadata = info
            .custom_data
            .as_ref()
            .map(unflatten_custom_data)
            .unwrap_or_default();
        reader.distro = info.ros_distro.clone().filter(|d| !d.trim().is_empty());
        reader.declared = Some(info.message_count);
        let mut present_count: Option<u64> = Some(0);
        let mut missing_count = 0;
        let mut storage_topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
        // `files` by file name (the first entry of a name stands).
        let mut listed_counts: HashMap<&std::ffi::OsStr, u64> = HashMap::new();
        for f in &info.files {
            if let Some(name) = Path::new(&f.path).file_name() {
                listed_counts.entry(name).or_insert(f.message_count);
            }
        }
        for rel in &info.relative_file_paths {
            let (path, note) = resolve_storage_path(dir, rel, info.version);
            // One note for all the files found the same way.
            if let Some(note) = note {
                if !reader.notes.iter().any(|n| n == &note) {
                    reader.notes.push(note);
                }
            }
            let listed = path.file_name().and_then(|n| listed_counts.get(n)).copied();
            if !path.is_file() {
                missing_count += listed.unwrap_or(0);
                reader.losses.push(Loss {
                    file: path.clone(),
                    reason: "storage file listed in metadata.yaml is missing".into(),
                    messages: listed,
                    at_least: false,
                    bytes: 0,
                });
                continue;
            }
            let file = reader.prepare_file(&path)?;
            // metadata.yaml counts per topic; of the file, only its rows.
            let look = reader.look_at(&file, false)?;
            let file_count = look.rows;
            for t in look.topics {
                storage_topics.entry(t.topic.clone()).or_insert(t);
            }
            if reader.distro.is_none() {
                reader.distro = look.distro;
            }
            present_count = present_count.zip(file_count).map(|(a, b)| a + b);
            if let Some(n) = file_count.or(listed) {
                reader.expected.insert(path.clone(), n);
            }
            reader.files.push(file);
        }
        if let Some(present) = present_count {
            let accounted = present + missing_count;
            let declared = info.message_count;
            if declared > accounted {
                reader.losses.push(Loss {
                    file: yaml_path.clone(),
                    reason: format!(
                        "metadata.yaml declares {declared} messages, the storage files hold {present}"
                    ),
                    messages: Some(declared - accounted),
                    at_least: false,
                    bytes: 0,
                });
            } else if declared < accounted {
                reader.warnings.push(Warning {
                    file: yaml_path.clone(),
                    topic: None,
                    message: format!(
                        "metadata.yaml declares {declared} messages, the storage files hold {present} ({} more than declared)",
                        accounted - declared
                    ),
                });
            }
        }
        let mut topics: Vec<TopicInfo> = Vec::new();
        for t in &info.topics_with_message_count {
            let meta = &t.topic_metadata;
            let name = ctx.exposed_topic(&meta.name).into_owned();
            let stored = storage_topics.get(&name);
            if let Some(s) = stored {
                let disagree = |yaml: String, storage: String, then: &str| Warning {
                    file: yaml_path.clone(),
                    topic: Some(name.clone()),
                    message: format!(
                        "metadata.yaml says {yaml}, the storage file says {storage}: {then}"
                    ),
                };
                if s.message_encoding != meta.serialization_format {
                    reader.warnings.push(disagree(
                        format!("serialization_format {:?}", meta.serialization_format),
                        format!("{:?}", s.message_encoding),
                        "read as the storage file says",
                    ));
                }
                if s.type_name != meta.type_name {
                    reader.warnings.push(disagree(
                        format!("type {}", meta.type_name),
                        s.type_name.clone(),
                        "its messages are read as the storage file says",
                    ));
                }
            }
            topics.push(TopicInfo {
                topic: name,
                type_name: stored.map_or_else(|| meta.type_name.clone(), |s| s.type_name.clone()),
                message_count: Some(t.message_count),
                definition: stored
                    .map(|s| s.definition)
                    .unwrap_or_else(|| bundled_or_missing(ctx, &meta.type_name)),
                message_encoding: stored.map_or_else(
                    || meta.serialization_format.clone(),
                    |s| s.message_encoding.clone(),
                ),
                schema_encoding: stored.map_or_else(String::new, |s| s.schema_encoding.clone()),
                undecodable: match stored {
                    Some(s) => s.undecodable.clone(),
                    None if meta.serialization_format != "cdr" => {
                        Some(not_cdr(&meta.serialization_format))
                    }
                    None => None,
                },
            });
        }
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        reader.topics = topics;
        Ok(reader)
    }

    /// A directory without `metadata.yaml`: its storage files in reindex
    /// order, each declaring what it holds.
    fn open_reindexed(dir: &Path, ctx: &Arc<DecodeContext>) -> Result<Self, ReadError> {
        let found = crate::reindex::find_storage(dir)?;
        let storage = if found.storage == "mcap" {
            StorageKind::Mcap
        } else {
            StorageKind::Sqlite3
        };
        let mut reader = Rosbag2Reader::new(storage, ctx, dir, Origin::Reindexed);
        let names: Vec<String> = found
            .files
            .iter()
            .map(|p| {
                p.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        reader.warnings.push(Warning {
            file: dir.to_owned(),
            topic: None,
            message: format!(
                "no metadata.yaml: read the {} storage files found ({}), in the order of their numbers as `ros2 bag reindex` orders them; what they hold is counted from the files themselves",
                names.len(),
                names.join(", ")
            ),
        });
        for note in &found.numbering_notes {
            reader.warnings.push(Warning {
                file: dir.to_owned(),
                topic: None,
                message: format!(
                    "{note}: a storage file may be missing, and without metadata.yaml nothing says what it held"
                ),
            });
        }
        let mut declared = Some(0u64);
        let mut topics: Vec<TopicInfo> = Vec::new();
        let mut last_stored: Option<BagInfo> = None;
        for path in &found.files {
            let file = reader.prepare_file(path)?;
            let look = reader.look_at(&file, true)?;
            let held = look.rows;
            if let Some(n) = held {
                reader.expected.insert(file.path.clone(), n);
            }
            declared = declared.zip(held).map(|(a, b)| a + b);
            for t in look.topics {
                match topics.iter_mut().find(|x| x.topic == t.topic) {
                    Some(x) => {
                        x.message_count = x.message_count.zip(t.message_count).map(|(a, b)| a + b);
                    }
                    None => topics.push(t),
                }
            }
            if look.distro.is_some() {
                reader.distro = look.distro;
            }
            if look.stored.is_some() {
                last_stored = look.stored;
            }
            reader.files.push(file);
        }
        reader.metadata = last_stored
            .as_ref()
            .and_then(|i| i.custom_data.as_ref())
            .map(unflatten_custom_data)
            .unwrap_or_default();
        if let Some(info) = &last_stored {
            if info.compression_mode.eq_ignore_ascii_case("message") {
                reader.compression = Compression::Message;
            }
        }
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        reader.topics = topics;
        reader.declared = declared;
        Ok(reader)
    }

    /// A storage file ready to be read: decompressed first when it is a
    /// file-compressed one (by its contents: a zstd frame).
    fn prepare_file(&mut self, path: &Path) -> Result<StorageFile, ReadError> {
        let compressed = self.compression == Compression::File
            || crate::detect::sniff(path)? == crate::detect::FileKind::Zstd;
        if !compressed {
            return Ok(StorageFile::plain(path, self.storage, &self.ctx));
        }
        let role = match self.storage {
            StorageKind::Sqlite3 => "sqlite3 (zstd)",
            StorageKind::Mcap => "mcap (zstd)",
        };
        let hash = self.ctx.input_hash(path, role);
        let cap = self
            .ctx
            .max_decompressed_file_bytes
            .saturating_sub(self.decompressed_bytes);
        let done = decompress_file(path, &decompressed_name(path), cap, hash.as_ref()).map_err(
            |e| match e {
                ReadError::Decompression { path, why } if self.decompressed_bytes > 0 => {
                    ReadError::Decompression {
                        path,
                        why: format!(
                            "{why} (what is left of it after the bag's earlier files took {} bytes)",
                            self.decompressed_bytes
                        ),
                    }
                }
                e => e,
            },
        )?;
        self.decompressed_bytes += done.bytes;
        if self.compression == Compression::None {
            self.compression = Compression::File;
        }
        Ok(StorageFile::decompressed(path, done, hash, role))
    }

    /// Opens a storage file to see its topics (with their counts when
    /// `per_topic`: for a `.db3` a scan of its rows, which sqlite can count
    /// in all on an index), definitions and distro; sniffs a `.db3`'s
    /// payloads for undeclared compression.
    fn look_at(&mut self, file: &StorageFile, per_topic: bool) -> Result<FileLook, ReadError> {
        match self.storage {
            StorageKind::Sqlite3 => {
                let r = SqliteReader::open(&file.open).map_err(sqlite_error(&file.path))?;
                // What a damaged file cannot say is left out, not an error.
                let stored = r
                    .stored_metadata()
                    .ok()
                    .flatten()
                    .and_then(|text| BagInfo::from_yaml_inner(&text).ok());
                let indexed_rows = r.count_rows().ok();
                // Per-topic counts from the file's own metadata (Iron on,
                // and meshwatch's), when its total is the rows sqlite
                // counts: no scan of the payloads.
                let stored_counts: Option<HashMap<String, u64>> = stored
                    .as_ref()
                    .filter(|i| {
                        per_topic
                            && Some(i.message_count) == indexed_rows
                            && i.topics_with_message_count
                                .iter()
                                .map(|t| t.message_count)
                                .sum::<u64>()
                                == i.message_count
                    })
                    .map(|i| {
                        i.topics_with_message_count
                            .iter()
                            .map(|t| {
                                let name =
                                    self.ctx.exposed_topic(&t.topic_metadata.name).into_owned();
                                (name, t.message_count)
                            })
                            .collect()
                    });
                let scan = per_topic && stored_counts.is_none();
                let (_, mut topics) =
                    sqlite_channels(&r, &file.path, &self.ctx, scan, &mut self.warnings)?;
                if let Some(counts) = &stored_counts {
                    for t in &mut topics {
                        t.message_count = Some(counts.get(&t.topic).copied().unwrap_or(0));
                    }
                }
                let rows = if scan {
                    topics.iter().map(|t| t.message_count).sum()
                } else {
                    indexed_rows
                };
                let distro = stored
                    .as_ref()
                    .and_then(|i| i.ros_distro.clone())
                    .filter(|d| !d.trim().is_empty())
                    .or_else(|| r.distro().ok().flatten().filter(|d| !d.trim().is_empty()));
                let declared_here = stored
                    .as_ref()
                    .is_some_and(|i| i.compression_mode.eq_ignore_ascii_case("message"));
                if self.compression != Compression::Message && !declared_here {
                    if let Ok(Some(head)) = r.first_payload_head() {
                        if is_zstd_frame(&head) {
                            self.sniffed.insert(file.path.clone());
                            self.warnings.push(Warning {
                                file: file.path.clone(),
                                topic: None,
                                message: "its payloads are zstd frames (rosbag2's per-message compression) although nothing declares it (Foxy and Galactic .db3 files do not; their metadata.yaml does): they are decompressed before decoding".into(),
                            });
                        }
                    }
                }
                Ok(FileLook {
                    topics,
                    rows,
                    count_source: if scan {
                        "sqlite3 messages table (counted)"
                    } else {
                        "sqlite3 metadata table (its total checked against the rows)"
                    },
                    distro,
                    stored,
                })
            }
            StorageKind::Mcap => {
                let r = McapReader::open_named(&file.open, &file.path, &self.ctx, None, None)?;
                Ok(FileLook {
                    rows: r.topics().iter().map(|t| t.message_count).sum(),
                    count_source: "MCAP summary (statistics)",
                    topics: r.topics().to_vec(),
                    distro: r.distro().map(str::to_owned),
                    stored: None,
                })
            }
        }
    }

    /// Opens a `.db3` without its `metadata.yaml`: topics and counts come
    /// from its tables, metadata from its `metadata` table when it has one.
    pub(crate) fn open_db3(path: &Path, ctx: &Arc<DecodeContext>) -> Result<Self, ReadError> {
        let file = StorageFile::plain(path, StorageKind::Sqlite3, ctx);
        Self::open_lone(file, ctx, Compression::None)
    }

    /// A `.db3.zstd` given alone, decompressed to `done`.
    pub(crate) fn open_db3_decompressed(
        path: &Path,
        done: Decompressed,
        hash: Option<InputHash>,
        ctx: &Arc<DecodeContext>,
    ) -> Result<Self, ReadError> {
        let bytes = done.bytes;
        let file = StorageFile::decompressed(path, done, hash, "sqlite3 (zstd)");
        let mut r = Self::open_lone(file, ctx, Compression::File)?;
        r.decompressed_bytes = bytes;
        Ok(r)
    }

    fn open_lone(
        file: StorageFile,
        ctx: &Arc<DecodeContext>,
        compression: Compression,
    ) -> Result<Self, ReadError> {
        let path = file.path.clone();
        let mut reader = Rosbag2Reader::new(StorageKind::Sqlite3, ctx, &path, Origin::Lone);
        reader.compression = compression;
        let look = reader.look_at(&file, true)?;
        reader.lone_count_source = look.count_source;
        let mut topics = look.topics;
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        // A lone file declares what it holds, when it could be counted.
        let held = look.rows;
        if let Some(info) = &look.stored {
            if info.compression_mode.eq_ignore_ascii_case("message") {
                reader.compression = Compression::Message;
            }
        }
        reader.metadata = look
            .stored
            .as_ref()
            .and_then(|i| i.custom_data.as_ref())
            .map(unflatten_custom_data)
            .unwrap_or_default();
        reader.distro = look.distro;
        reader.declared = held;
        reader.topics = topics;
        if let Some(n) = held {
            reader.expected.insert(path, n);
        }
        reader.files.push(file);
        Ok(reader)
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

    /// Drops the current file source, keeping its skip counts, losses,
    /// warnings and the log times it saw.
    fn close_current(&mut self) {
        if let Some(FileSource::Mcap(r)) = self.current.take() {
            self.skipped.absorb(r.skipped());
            self.losses.extend_from_slice(r.losses());
            self.warnings.extend(r.warnings());
            self.seen = merge_bounds(self.seen, r.seen_time_bounds());
        }
    }

    /// The rows of the current `.db3` ended, at its end or at `error`: a cut
    /// file or an error loses what the file held beyond the rows read.
    fn end_sqlite(&mut self, error: Option<rusqlite::Error>) {
        let Some(FileSource::Sqlite(src)) = self.current.take() else {
            return;
        };
        let SqliteSource {
            path,
            reader,
            rows,
            expected,
            codec,
            hashing,
            ..
        } = *src;
        for h in hashing {
            let _ = h.join();
        }
        if let Some(note) = codec.note(self.sniffed.contains(&path)) {
            self.warnings.push(Warning {
                file: path.clone(),
                topic: None,
                message: note,
            });
        }
        let mut why: Vec<String> = reader.cut().map(str::to_owned).into_iter().collect();
        if let Some(e) = error {
            why.push(format!("sqlite3 error after {rows} rows: {e}"));
        }
        if why.is_empty() {
            return;
        }
        let size = std::fs::metadata(&path).map_or(0, |m| m.len());
        self.losses.push(Loss {
            file: path.clone(),
            reason: format!("{}; {rows} rows read before it", why.join("; ")),
            messages: expected.map(|n| n.saturating_sub(rows)),
            at_least: false,
            bytes: if expected.is_some() { 0 } else { size },
        });
    }

    fn open_next_file(&mut self) -> Result<bool, ReadError> {
        self.close_current();
        let Some(file) = self.files.get(self.next_file) else {
            return Ok(false);
        };
        self.next_file += 1;
        let path = file.path.clone();
        self.skipped.set_file(&path);
        let declared = self.compression == Compression::Message;
        self.current = Some(match self.storage {
            StorageKind::Mcap => {
                // A decompressed copy's hash (of the compressed bytes) is done.
                let hash = (!file.is_decompressed())
                    .then(|| file.hash.clone())
                    .flatten();
                let mut r = McapReader::open_named(&file.open, &path, &self.ctx, hash, None)?;
                r.declare_message_compression(declared);
                FileSource::Mcap(Box::new(r))
            }
            StorageKind::Sqlite3 => {
                let reader = SqliteReader::open(&file.open).map_err(sqlite_error(&path))?;
                let mut hashing = Vec::new();
                if !file.is_decompressed() {
                    if let Some(h) = &file.hash {
                        hashing.push(hash_on_thread(&file.open, h.clone()));
                    }
                }
                if let Some((w, Some(h))) = &file.wal {
                    hashing.push(hash_on_thread(w, h.clone()));
                }
                // Definition warnings were gathered when the bag was opened.
                let (channels, _) =
                    sqlite_channels(&reader, &path, &self.ctx, false, &mut Vec::new())?;
                let expected = self.expected.get(&path).copied();
                FileSource::Sqlite(Box::new(SqliteSource {
                    path,
                    reader,
                    channels,
                    rows: 0,
                    expected,
                    codec: PayloadCodec::new(declared, self.ctx.max_chunk_bytes),
                    hashing,
                }))
            }
        });
        Ok(true)
    }

    fn next_record(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        loop {
            let Some(current) = &mut self.current else {
                match self.open_next_file() {
                    Ok(true) => continue,
                    Ok(false) => return None,
                    Err(e) => return Some(Err(e)),
                }
            };
            match current {
                FileSource::Mcap(r) => match r.next_into(record) {
                    Some(item) => return Some(item),
                    // Exhausted: the loop opens the next file.
                    None => self.close_current(),
                },
                FileSource::Sqlite(src) => match src.reader.next_row() {
                    Err(e) => self.end_sqlite(Some(e)),
                    Ok(None) => self.end_sqlite(None),
                    Ok(Some(row)) => {
                        src.rows += 1;
                        let log_time = u64::try_from(row.timestamp).unwrap_or(0);
                        self.seen = merge_bounds(self.seen, Some((log_time, log_time)));
                        let Some(chan) = src.channels.get(&row.topic_id) else {
                            self.skipped.add(
                                &format!("<topic id {}>", row.topic_id),
                                "",
                                log_time,
                                "message of an undeclared topic".into(),
                                format!("message of undeclared topic id {}", row.topic_id),
                            );
                            continue;
                        };
                        if src.codec.decode_into(
                            chan,
                            &mut self.skipped,
                            log_time,
                            &row.data,
                            record,
                        ) {
                            return Some(Ok(()));
                        }
                    }
                },
            }
        }
    }

    pub(crate) fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        if self.done {
            return None;
        }
        let item = self.next_record(record);
        if !matches!(item, Some(Ok(()))) {
            self.done = true;
        }
        item
    }
}

fn merge_bounds(a: Option<(u64, u64)>, b: Option<(u64, u64)>) -> Option<(u64, u64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, b) => a.or(b),
    }
}

fn bundled_or_missing(ctx: &DecodeContext, type_name: &str) -> DefinitionSource {
    ctx.registry
        .get(type_name)
        .map_or(DefinitionSource::Missing, |(_, s)| s)
}
