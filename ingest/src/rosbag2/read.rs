//! Reading a rosbag2 bag: a directory with `metadata.yaml`, or a `.db3` given
//! alone. Storage files are read one after the other (rosbag2 splits a bag
//! by time, so each file follows the one before).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use crate::mcap_read::McapReader;
use crate::read::{ChannelDecoder, ReadError, Record, SkipCounter, Skipped, TopicInfo};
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
    files: Vec<PathBuf>,
    next_file: usize,
    current: Option<FileSource>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    topics: Vec<TopicInfo>,
    distro: Option<String>,
    skipped: SkipCounter,
    done: bool,
}

fn sqlite_error(path: &Path) -> impl Fn(rusqlite::Error) -> ReadError + '_ {
    move |source| ReadError::Sqlite {
        path: path.to_owned(),
        source,
    }
}

impl Rosbag2Reader {
    /// Opens a bag directory through its `metadata.yaml`.
    pub fn open_dir(dir: &Path) -> Result<Self, ReadError> {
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
        // Up to version 3 paths were relative to the working directory; the
        // file name alone is what holds in every version.
        let files = info
            .relative_file_paths
            .iter()
            .map(|p| dir.join(Path::new(p).file_name().unwrap_or(p.as_ref())))
            .collect::<Vec<_>>();
        if let Some(missing) = files.iter().find(|f| !f.is_file()) {
            return Err(ReadError::Io {
                path: missing.clone(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "storage file listed in metadata.yaml is missing",
                ),
            });
        }
        let mut topics: Vec<TopicInfo> = info
            .topics_with_message_count
            .iter()
            .map(|t| TopicInfo {
                topic: t.topic_metadata.name.clone(),
                type_name: t.topic_metadata.type_name.clone(),
                message_count: Some(t.message_count),
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        Ok(Rosbag2Reader {
            storage,
            files,
            next_file: 0,
            current: None,
            metadata: info
                .custom_data
                .as_ref()
                .map(unflatten_custom_data)
                .unwrap_or_default(),
            topics,
            distro: info.ros_distro.clone(),
            skipped: SkipCounter::default(),
            done: false,
        })
    }

    /// Opens a `.db3` without its `metadata.yaml`: topics and counts come
    /// from its tables, metadata from its `metadata` table when it has one.
    pub fn open_db3(path: &Path) -> Result<Self, ReadError> {
        let reader = SqliteReader::open(path).map_err(sqlite_error(path))?;
        let mut topics: Vec<TopicInfo> = reader
            .topics()
            .map_err(sqlite_error(path))?
            .into_iter()
            .map(|t| TopicInfo {
                topic: t.name,
                type_name: t.type_name,
                message_count: Some(t.count),
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        let info = reader
            .stored_metadata()
            .map_err(sqlite_error(path))?
            .and_then(|text| BagInfo::from_yaml_inner(&text).ok());
        Ok(Rosbag2Reader {
            storage: StorageKind::Sqlite3,
            files: vec![path.to_owned()],
            next_file: 0,
            current: None,
            metadata: info
                .as_ref()
                .and_then(|i| i.custom_data.as_ref())
                .map(unflatten_custom_data)
                .unwrap_or_default(),
            distro: info.and_then(|i| i.ros_distro),
            topics,
            skipped: SkipCounter::default(),
            done: false,
        })
    }

    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// `ros_distro` of `metadata.yaml` (version 8 on), when it says.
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

    pub fn skipped(&self) -> Vec<Skipped> {
        let mut all = SkipCounter::default();
        all.absorb(self.skipped.values());
        if let Some(FileSource::Mcap(r)) = &self.current {
            all.absorb(r.skipped());
        }
        all.values().cloned().collect()
    }

    fn open_next_file(&mut self) -> Result<bool, ReadError> {
        if let Some(FileSource::Mcap(r)) = self.current.take() {
            self.skipped.absorb(r.skipped());
        }
        let Some(path) = self.files.get(self.next_file).cloned() else {
            return Ok(false);
        };
        self.next_file += 1;
        self.current = Some(match self.storage {
            StorageKind::Mcap => FileSource::Mcap(Box::new(McapReader::open(&path)?)),
            StorageKind::Sqlite3 => {
                let reader = SqliteReader::open(&path).map_err(sqlite_error(&path))?;
                let channels = reader
                    .topics()
                    .map_err(sqlite_error(&path))?
                    .into_iter()
                    .map(|t| {
                        let chan =
                            ChannelDecoder::new(&t.name, &t.type_name, &t.serialization_format);
                        (t.id, chan)
                    })
                    .collect();
                FileSource::Sqlite(Box::new(SqliteSource {
                    path,
                    reader,
                    channels,
                }))
            }
        });
        Ok(true)
    }

    fn next_record(&mut self) -> Option<Result<Record, ReadError>> {
        loop {
            let Some(current) = &mut self.current else {
                match self.open_next_file() {
                    Ok(true) => continue,
                    Ok(false) => return None,
                    Err(e) => return Some(Err(e)),
                }
            };
            match current {
                FileSource::Mcap(r) => match r.next() {
                    Some(item) => return Some(item),
                    // Exhausted: the loop opens the next file. Its skip
                    // counts are kept by open_next_file.
                    None => continue_with_next(&mut self.current, &mut self.skipped),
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
                        if let Some(record) = chan.decode(&mut self.skipped, log_time, &row.data) {
                            return Some(Ok(record));
                        }
                    }
                },
            }
        }
    }
}

/// Drops an exhausted MCAP file source, keeping its skip counts.
fn continue_with_next(current: &mut Option<FileSource>, skipped: &mut SkipCounter) {
    if let Some(FileSource::Mcap(r)) = current.take() {
        skipped.absorb(r.skipped());
    }
}

impl Iterator for Rosbag2Reader {
    type Item = Result<Record, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.next_record();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}
