//! Reading a rosbag2 bag: a directory with `metadata.yaml` (versions 4 to
//! 9), or a `.db3` given alone. Storage files are read one after the other
//! (rosbag2 splits a bag by size or duration, so each file follows the one
//! before). A storage file listed but missing, or holding fewer messages
//! than `metadata.yaml` declares, is a [`Loss`]; the rest is read.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::mcap_read::McapReader;
use crate::read::{
    ChannelDecoder, DecodeContext, Loss, ReadError, Record, SkipCounter, Skipped, TopicInfo,
};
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
}

enum FileSource {
    Sqlite(Box<SqliteSource>),
    Mcap(Box<McapReader>),
}

/// An open rosbag2 bag; iterate it for records.
pub struct Rosbag2Reader {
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
    /// Losses of MCAP storage files already read through.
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

fn sqlite_channels(
    reader: &SqliteReader,
    path: &Path,
    ctx: &DecodeContext,
    with_counts: bool,
) -> Result<(HashMap<i64, ChannelDecoder>, FileTopics), ReadError> {
    let defs = reader.definitions().map_err(sqlite_error(path))?;
    let mut channels = HashMap::new();
    let mut topics = Vec::new();
    for t in reader.topics(with_counts).map_err(sqlite_error(path))? {
        let schema = defs
            .get(&t.type_name)
            .filter(|(encoding, text)| !text.is_empty() && encoding != "unknown")
            .map(|(encoding, text)| (encoding.as_str(), text.as_bytes()));
        let chan = ChannelDecoder::new(&t.name, &t.type_name, &t.serialization_format, schema, ctx);
        topics.push((
            t.name.clone(),
            t.type_name.clone(),
            Some(t.count),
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
            skipped: SkipCounter::default(),
            losses: Vec::new(),
            done: false,
        };
        // Up to version 3 paths were relative to the working directory; the
        // file name alone is what holds in every version.
        let mut present_count: Option<u64> = Some(0);
        let mut missing_count = 0;
        let mut storage_topics: BTreeMap<String, (String, DefinitionSource)> = BTreeMap::new();
        for rel in &info.relative_file_paths {
            let path = dir.join(Path::new(rel).file_name().unwrap_or(rel.as_ref()));
            if !path.is_file() {
                let listed = info
                    .files
                    .iter()
                    .find(|f| Path::new(&f.path).file_name() == path.file_name())
                    .map(|f| f.message_count);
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
            for (topic, ty, count, def) in reader.file_topics(&path)? {
                present_count = present_count.zip(count).map(|(a, b)| a + b);
                storage_topics.entry(topic).or_insert((ty, def));
            }
            reader.files.push(path);
        }
        if let Some(present) = present_count {
            let deficit = info.message_count.saturating_sub(present + missing_count);
            if deficit > 0 {
                reader.losses.push(Loss {
                    file: yaml_path.clone(),
                    reason: format!(
                        "metadata.yaml declares {} messages, the storage files hold {present}",
                        info.message_count
                    ),
                    messages: Some(deficit),
                    at_least: false,
                    bytes: 0,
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
    fn file_topics(&self, path: &Path) -> Result<FileTopics, ReadError> {
        Ok(match self.storage {
            StorageKind::Sqlite3 => {
                let r = SqliteReader::open(path).map_err(sqlite_error(path))?;
                sqlite_channels(&r, path, &self.ctx, true)?.1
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
        let (_, file_topics) = sqlite_channels(&reader, path, ctx, true)?;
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
        let held: u64 = topics.iter().filter_map(|t| t.message_count).sum();
        let info = reader
            .stored_metadata()
            .map_err(sqlite_error(path))?
            .and_then(|text| BagInfo::from_yaml_inner(&text).ok());
        let distro = match info.as_ref().and_then(|i| i.ros_distro.clone()) {
            Some(d) => Some(d),
            None => reader.distro().map_err(sqlite_error(path))?,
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
            // A lone file declares what it holds.
            declared: Some(held),
            topics,
            skipped: SkipCounter::default(),
            losses: Vec::new(),
            done: false,
        })
    }

    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// `ros_distro` of `metadata.yaml` (version 8 on) or of the sqlite
    /// `schema` table, when either says.
    pub fn distro(&self) -> Option<&str> {
        self.distro.as_deref()
    }

    /// `sqlite3` or `mcap`.
    pub fn storage_identifier(&self) -> &'static str {
        match self.storage {
            StorageKind::Sqlite3 => "sqlite3",
            StorageKind::Mcap => "mcap",
        }
    }

    /// `message_count` of `metadata.yaml` (or what a lone `.db3` holds).
    pub fn declared_message_count(&self) -> Option<u64> {
        self.declared
    }

    pub fn skipped(&self) -> Vec<Skipped> {
        let mut all = SkipCounter::default();
        all.absorb(self.skipped.values());
        if let Some(FileSource::Mcap(r)) = &self.current {
            all.absorb(r.skipped());
        }
        all.values().cloned().collect()
    }

    pub fn losses(&self) -> Vec<Loss> {
        let mut all = self.losses.clone();
        if let Some(FileSource::Mcap(r)) = &self.current {
            all.extend_from_slice(r.losses());
        }
        all
    }

    /// Drops the current file source, keeping its skip counts and losses.
    fn close_current(&mut self) {
        if let Some(FileSource::Mcap(r)) = self.current.take() {
            self.skipped.absorb(r.skipped());
            self.losses.extend_from_slice(r.losses());
        }
    }

    fn open_next_file(&mut self) -> Result<bool, ReadError> {
        self.close_current();
        let Some(path) = self.files.get(self.next_file).cloned() else {
            return Ok(false);
        };
        self.next_file += 1;
        self.current = Some(match self.storage {
            StorageKind::Mcap => FileSource::Mcap(Box::new(McapReader::open(&path, &self.ctx)?)),
            StorageKind::Sqlite3 => {
                let reader = SqliteReader::open(&path).map_err(sqlite_error(&path))?;
                let (channels, _) = sqlite_channels(&reader, &path, &self.ctx, false)?;
                FileSource::Sqlite(Box::new(SqliteSource {
                    path,
                    reader,
                    channels,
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
                    Err(e) => return Some(Err(sqlite_error(&src.path)(e))),
                    Ok(None) => self.current = None,
                    Ok(Some(row)) => {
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
