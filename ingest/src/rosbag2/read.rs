//! Reading a rosbag2 bag: a directory with `metadata.yaml` (versions 4 to
//! 9), or a `.db3` given alone. Storage files are read one after the other
//! (rosbag2 splits a bag by size or duration, so each file follows the one
//! before). A storage file listed but missing, or holding fewer messages
//! than `metadata.yaml` declares, is a [`Loss`]; one holding more is a
//! [`Warning`]. A `.db3` cut short, or whose rows stop at a sqlite error, is
//! read up to the damage and what it held beyond is a [`Loss`] (counted from
//! `metadata.yaml`, or from the file's own count when it could be taken);
//! the rest of the bag is read.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::accounting::{Loss, SkipCounter, Skipped, TopicInfo, Warning};
use crate::decoder::ChannelDecoder;
use crate::error::ReadError;
use crate::mcap_read::McapReader;
use crate::options::DecodeContext;
use crate::record::Record;
use crate::registry::DefinitionSource;
use crate::rosbag2::metadata::{unflatten_custom_data, BagInfo};
use crate::rosbag2::sqlite::SqliteReader;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum StorageKind {
    Sqlite3,
    Mcap,
}

struct SqliteSource {
    path: PathBuf,
    reader: SqliteReader,
    channels: HashMap<i64, ChannelDecoder>,
    /// Rows read so far.
    rows: u64,
    /// Rows the file should hold: its own count, else `metadata.yaml`'s.
    expected: Option<u64>,
}

enum FileSource {
    Sqlite(Box<SqliteSource>),
    Mcap(Box<McapReader>),
}

/// An open rosbag2 bag; iterate it for records.
pub(crate) struct Rosbag2Reader {
    storage: StorageKind,
    ctx: Arc<DecodeContext>,
    files: Vec<PathBuf>,
    next_file: usize,
    current: Option<FileSource>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    topics: Vec<TopicInfo>,
    distro: Option<String>,
    declared: Option<u64>,
    skipped: SkipCounter,
    losses: Vec<Loss>,
    warnings: Vec<Warning>,
    /// Per storage file: the rows it was counted to hold when opened, else
    /// what `metadata.yaml` lists for it.
    expected: HashMap<PathBuf, u64>,
    done: bool,
}

fn sqlite_error(path: &Path) -> impl Fn(rusqlite::Error) -> ReadError + '_ {
    move |source| ReadError::Sqlite {
        path: path.to_owned(),
        source,
    }
}

/// Per topic: message count and definition source, as one storage file has them.
type FileTopics = Vec<(String, String, Option<u64>, DefinitionSource)>;

/// The channels of a `.db3` with its topics (counted when `with_counts` and
/// the file allows); definition problems go to `warnings`.
fn sqlite_channels(
    reader: &SqliteReader,
    path: &Path,
    ctx: &DecodeContext,
    with_counts: bool,
    warnings: &mut Vec<Warning>,
) -> Result<(HashMap<i64, ChannelDecoder>, FileTopics), ReadError> {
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
        let schema = defs
            .get(&t.type_name)
            .filter(|(encoding, text)| !text.is_empty() && encoding != "unknown")
            .map(|(encoding, text)| (encoding.as_str(), text.as_bytes()));
        let chan = ChannelDecoder::new(&t.name, &t.type_name, &t.serialization_format, schema, ctx);
        if let Some(why) = chan.definition_error() {
            warnings.push(Warning {
                file: path.to_owned(),
                topic: Some(t.name.clone()),
                message: why.to_owned(),
            });
        }
        topics.push((
            t.name.clone(),
            t.type_name.clone(),
            t.count,
            chan.definition(),
        ));
        channels.insert(t.id, chan);
    }
    Ok((channels, topics))
}

impl Rosbag2Reader {
    /// Opens a bag directory through its `metadata.yaml`.
    pub(crate) fn open_dir(dir: &Path, ctx: &Arc<DecodeContext>) -> Result<Self, ReadError> {
        let yaml_path = dir.join("metadata.yaml");
        let text = std::fs::read_to_string(&yaml_path).map_err(|source| ReadError::Io {
            path: yaml_path.clone(),
            source,
        })?;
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
        if !info.compression_mode.is_empty() && !info.compression_mode.eq_ignore_ascii_case("none")
        {
            return Err(ReadError::UnsupportedStorage {
                path: yaml_path,
                storage: format!(
                    "{} compressed by {}",
                    info.storage_identifier, info.compression_mode
                ),
            });
        }
        let mut reader = Rosbag2Reader {
            storage,
            ctx: ctx.clone(),
            files: Vec::new(),
            next_file: 0,
            current: None,
            metadata: info
                .custom_data
                .as_ref()
                .map(unflatten_custom_data)
                .unwrap_or_default(),
            topics: Vec::new(),
            distro: info.ros_distro.clone(),
            declared: Some(info.message_count),
            skipped: SkipCounter::new(dir),
            losses: Vec::new(),
            warnings: Vec::new(),
            expected: HashMap::new(),
            done: false,
        };
        // Up to version 3 paths were relative to the working directory; the
        // file name alone is what holds in every version.
        let mut present_count: Option<u64> = Some(0);
        let mut missing_count = 0;
        let mut storage_topics: BTreeMap<String, (String, DefinitionSource)> = BTreeMap::new();
        // `files` by file name (the first entry of a name stands).
        let mut listed_counts: HashMap<&std::ffi::OsStr, u64> = HashMap::new();
        for f in &info.files {
            if let Some(name) = Path::new(&f.path).file_name() {
                listed_counts.entry(name).or_insert(f.message_count);
            }
        }
        for rel in &info.relative_file_paths {
            let path = dir.join(Path::new(rel).file_name().unwrap_or(rel.as_ref()));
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
            let mut file_count = Some(0);
            for (topic, ty, count, def) in reader.file_topics(&path)? {
                file_count = file_count.zip(count).map(|(a, b)| a + b);
                storage_topics.entry(topic).or_insert((ty, def));
            }
            present_count = present_count.zip(file_count).map(|(a, b)| a + b);
            if let Some(n) = file_count.or(listed) {
                reader.expected.insert(path.clone(), n);
            }
            reader.files.push(path);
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
        let mut topics: Vec<TopicInfo> = info
            .topics_with_message_count
            .iter()
            .map(|t| TopicInfo {
                topic: t.topic_metadata.name.clone(),
                type_name: t.topic_metadata.type_name.clone(),
                message_count: Some(t.message_count),
                definition: storage_topics
                    .get(&t.topic_metadata.name)
                    .map(|(_, d)| *d)
                    .unwrap_or_else(|| bundled_or_missing(ctx, &t.topic_metadata.type_name)),
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        reader.topics = topics;
        Ok(reader)
    }

    /// Topics, counts and definition sources of one storage file.
    fn file_topics(&mut self, path: &Path) -> Result<FileTopics, ReadError> {
        Ok(match self.storage {
            StorageKind::Sqlite3 => {
                let r = SqliteReader::open(path).map_err(sqlite_error(path))?;
                sqlite_channels(&r, path, &self.ctx, true, &mut self.warnings)?.1
            }
            StorageKind::Mcap => McapReader::open(path, &self.ctx)?
                .topics()
                .iter()
                .map(|t| {
                    (
                        t.topic.clone(),
                        t.type_name.clone(),
                        t.message_count,
                        t.definition,
                    )
                })
                .collect(),
        })
    }

    /// Opens a `.db3` without its `metadata.yaml`: topics and counts come
    /// from its tables, metadata from its `metadata` table when it has one.
    pub(crate) fn open_db3(path: &Path, ctx: &Arc<DecodeContext>) -> Result<Self, ReadError> {
        let reader = SqliteReader::open(path).map_err(sqlite_error(path))?;
        let mut warnings = Vec::new();
        let (_, file_topics) = sqlite_channels(&reader, path, ctx, true, &mut warnings)?;
        let mut topics: Vec<TopicInfo> = file_topics
            .into_iter()
            .map(|(topic, type_name, count, definition)| TopicInfo {
                topic,
                type_name,
                message_count: count,
                definition,
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        // A lone file declares what it holds, when it could be counted.
        let held: Option<u64> = topics.iter().map(|t| t.message_count).sum();
        // What a damaged file cannot say is left out, not an error.
        let info = reader
            .stored_metadata()
            .ok()
            .flatten()
            .and_then(|text| BagInfo::from_yaml_inner(&text).ok());
        let distro = match info.as_ref().and_then(|i| i.ros_distro.clone()) {
            Some(d) => Some(d),
            None => reader.distro().ok().flatten(),
        };
        Ok(Rosbag2Reader {
            storage: StorageKind::Sqlite3,
            ctx: ctx.clone(),
            files: vec![path.to_owned()],
            next_file: 0,
            current: None,
            metadata: info
                .as_ref()
                .and_then(|i| i.custom_data.as_ref())
                .map(unflatten_custom_data)
                .unwrap_or_default(),
            distro,
            declared: held,
            topics,
            skipped: SkipCounter::new(path),
            losses: Vec::new(),
            warnings,
            expected: held.map(|n| (path.to_owned(), n)).into_iter().collect(),
            done: false,
        })
    }

    pub(crate) fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    pub(crate) fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// `ros_distro` of `metadata.yaml` (version 8 on) or of the sqlite
    /// `schema` table, when either says.
    pub(crate) fn distro(&self) -> Option<&str> {
        self.distro.as_deref()
    }

    /// `sqlite3` or `mcap`.
    pub(crate) fn storage_identifier(&self) -> &'static str {
        match self.storage {
            StorageKind::Sqlite3 => "sqlite3",
            StorageKind::Mcap => "mcap",
        }
    }

    /// `message_count` of `metadata.yaml` (or what a lone `.db3` holds).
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

    /// Drops the current file source, keeping its skip counts, losses and
    /// warnings.
    fn close_current(&mut self) {
        if let Some(FileSource::Mcap(r)) = self.current.take() {
            self.skipped.absorb(r.skipped());
            self.losses.extend_from_slice(r.losses());
            self.warnings.extend(r.warnings());
        }
    }

    /// The rows of the current `.db3` ended, at its end or at `error`: a cut
    /// file or an error loses what the file held beyond the rows read.
    fn end_sqlite(&mut self, error: Option<rusqlite::Error>) {
        let Some(FileSource::Sqlite(src)) = self.current.take() else {
            return;
        };
        let mut why: Vec<String> = src.reader.cut().map(str::to_owned).into_iter().collect();
        if let Some(e) = error {
            why.push(format!("sqlite3 error after {} rows: {e}", src.rows));
        }
        if why.is_empty() {
            return;
        }
        let size = std::fs::metadata(&src.path).map_or(0, |m| m.len());
        self.losses.push(Loss {
            file: src.path.clone(),
            reason: format!("{}; {} rows read before it", why.join("; "), src.rows),
            messages: src.expected.map(|n| n.saturating_sub(src.rows)),
            at_least: false,
            bytes: if src.expected.is_some() { 0 } else { size },
        });
    }

    fn open_next_file(&mut self) -> Result<bool, ReadError> {
        self.close_current();
        let Some(path) = self.files.get(self.next_file).cloned() else {
            return Ok(false);
        };
        self.next_file += 1;
        self.skipped.set_file(&path);
        self.current = Some(match self.storage {
            StorageKind::Mcap => FileSource::Mcap(Box::new(McapReader::open(&path, &self.ctx)?)),
            StorageKind::Sqlite3 => {
                let reader = SqliteReader::open(&path).map_err(sqlite_error(&path))?;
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
                        if chan.decode_into(&mut self.skipped, log_time, &row.data, record) {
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

fn bundled_or_missing(ctx: &DecodeContext, type_name: &str) -> DefinitionSource {
    ctx.registry
        .get(type_name)
        .map_or(DefinitionSource::Missing, |(_, s)| s)
}
