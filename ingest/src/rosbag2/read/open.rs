//! Opening a bag: through its `metadata.yaml` (what it declares checked
//! against what its storage files hold), a directory without one (its
//! storage files in `ros2 bag reindex` order, [`crate::reindex`]), or a
//! `.db3` given alone.
//!
//! Paths in `relative_file_paths` are tried as rosbag2 tries them: under
//! the bag directory as listed, then by their file name alone (Galactic
//! wrote version 4 files prefixed with the bag's name), and for versions
//! before 4 under the bag directory's parent. A path that is absolute or
//! climbs out (`..`) is taken by its file name alone.

use std::collections::{BTreeMap, HashMap};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

use crate::accounting::{Loss, TopicInfo, Warning};
use crate::decoder::not_cdr;
use crate::error::ReadError;
use crate::hash::InputHash;
use crate::options::DecodeContext;
use crate::registry::DefinitionSource;
use crate::rosbag2::compression::Decompressed;
use crate::rosbag2::metadata::{unflatten_custom_data, BagInfo};

use super::storage::{StorageFile, StorageKind};
use super::{Compression, Origin, Rosbag2Reader};

impl Rosbag2Reader {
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
                mapped: stored.and_then(|s| s.mapped.clone()),
                starter_mapping: stored.and_then(|s| s.starter_mapping.clone()),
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

fn bundled_or_missing(ctx: &DecodeContext, type_name: &str) -> DefinitionSource {
    ctx.registry
        .get(type_name)
        .map_or(DefinitionSource::Missing, |(_, s)| s)
}
