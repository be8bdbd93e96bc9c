//! Writing a rosbag2 directory: `<dir>/metadata.yaml` and one storage file
//! `<dir>/<name>_0.db3` or `<name>_0.mcap`, as `ros2 bag record -o <dir>` lays
//! them out.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::accounting::{TopicCount, WriteSummary};
use crate::error::WriteError;
use crate::format::Format;
use crate::mcap_write::McapLogWriter;
use crate::message::RosMessage;
use crate::rosbag2::metadata::{
    flatten_custom_data, BagInfo, FileInfo, Nanoseconds, SinceEpoch, TopicMetadata, TopicWithCount,
    DISTRO, WRITE_VERSION,
};
use crate::rosbag2::sqlite::SqliteWriter;

enum Storage {
    Sqlite(SqliteWriter),
    Mcap(Box<McapLogWriter<BufWriter<File>>>),
}

struct Topic {
    name: String,
    type_name: &'static str,
    count: u64,
}

/// Writes one rosbag2 bag.
pub(crate) struct Rosbag2Writer {
    dir: PathBuf,
    file_name: String,
    storage_identifier: &'static str,
    storage: Storage,
    /// In order of first use, as rosbag2 lists them.
    topics: Vec<Topic>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    time_bounds: Option<(u64, u64)>,
    payload: Vec<u8>,
}

impl Rosbag2Writer {
    /// Creates the directory `dir` (which must not exist) and its storage file.
    pub(crate) fn create(dir: &Path, format: Format) -> Result<Self, WriteError> {
        if dir.exists() {
            return Err(WriteError::Exists {
                path: dir.to_owned(),
            });
        }
        if format == Format::Ros1Bag {
            return Err(WriteError::UnsupportedFormat {
                path: dir.to_owned(),
                format: format.name(),
            });
        }
        std::fs::create_dir_all(dir).map_err(|e| WriteError::io(dir, e))?;
        let stem = dir
            .file_name()
            .map_or_else(|| "bag".into(), |n| n.to_string_lossy().into_owned());
        let (storage_identifier, file_name, storage) = match format {
            Format::Rosbag2Sqlite3 => {
                let name = format!("{stem}_0.db3");
                let w = SqliteWriter::create(&dir.join(&name), DISTRO)?;
                ("sqlite3", name, Storage::Sqlite(w))
            }
            Format::Ros1Bag => unreachable!("refused before the directory is made"),
            Format::Rosbag2Mcap | Format::Mcap => {
                let name = format!("{stem}_0.mcap");
                let path = dir.join(&name);
                let file = File::create(&path).map_err(|e| WriteError::io(&path, e))?;
                // rosbag2's MCAP storage gives every channel its QoS profiles.
                let channel_metadata =
                    BTreeMap::from([("offered_qos_profiles".to_owned(), String::new())]);
                let w =
                    McapLogWriter::with_channel_metadata(BufWriter::new(file), channel_metadata)?;
                ("mcap", name, Storage::Mcap(Box::new(w)))
            }
        };
        Ok(Rosbag2Writer {
            dir: dir.to_owned(),
            file_name,
            storage_identifier,
            storage,
            topics: Vec::new(),
            metadata: BTreeMap::new(),
            time_bounds: None,
            payload: Vec::new(),
        })
    }

    pub(crate) fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        msg: &M,
    ) -> Result<(), WriteError> {
        let timestamp =
            i64::try_from(log_time_ns).map_err(|_| WriteError::TimeOutOfRange { log_time_ns })?;
        match self.topics.iter_mut().find(|t| t.name == topic) {
            Some(t) if t.type_name != M::TYPE_NAME => {
                return Err(WriteError::TopicTypeConflict {
                    topic: topic.to_owned(),
                    first: t.type_name,
                    now: M::TYPE_NAME,
                })
            }
            Some(t) => t.count += 1,
            None => self.topics.push(Topic {
                name: topic.to_owned(),
                type_name: M::TYPE_NAME,
                count: 1,
            }),
        }
        self.time_bounds = Some(match self.time_bounds {
            None => (log_time_ns, log_time_ns),
            Some((lo, hi)) => (lo.min(log_time_ns), hi.max(log_time_ns)),
        });
        match &mut self.storage {
            Storage::Sqlite(w) => {
                self.payload.clear();
                msg.encode(&mut self.payload);
                w.write(topic, M::TYPE_NAME, timestamp, &self.payload)
            }
            Storage::Mcap(w) => w.write(topic, log_time_ns, msg),
        }
    }

    /// Kept for `custom_data` (as `name/key`); in MCAP storage also written
    /// as a metadata record.
    pub(crate) fn write_metadata(
        &mut self,
        name: &str,
        map: &BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        if let Storage::Mcap(w) = &mut self.storage {
            w.write_metadata(name, map)?;
        }
        self.metadata
            .entry(name.to_owned())
            .or_default()
            .extend(map.iter().map(|(k, v)| (k.clone(), v.clone())));
        Ok(())
    }

    fn bag_info(&self) -> BagInfo {
        let (start, end) = self.time_bounds.unwrap_or((0, 0));
        let message_count = self.topics.iter().map(|t| t.count).sum();
        let custom = flatten_custom_data(&self.metadata);
        BagInfo {
            version: WRITE_VERSION,
            storage_identifier: self.storage_identifier.to_owned(),
            duration: Nanoseconds {
                nanoseconds: end - start,
            },
            starting_time: SinceEpoch {
                nanoseconds_since_epoch: start,
            },
            message_count,
            topics_with_message_count: self
                .topics
                .iter()
                .map(|t| TopicWithCount {
                    topic_metadata: TopicMetadata {
                        name: t.name.clone(),
                        type_name: t.type_name.to_owned(),
                        serialization_format: "cdr".into(),
                        offered_qos_profiles: serde_yaml::Value::Sequence(Vec::new()),
                        type_description_hash: String::new(),
                    },
                    message_count: t.count,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec![self.file_name.clone()],
            files: vec![FileInfo {
                path: self.file_name.clone(),
                starting_time: SinceEpoch {
                    nanoseconds_since_epoch: start,
                },
                duration: Nanoseconds {
                    nanoseconds: end - start,
                },
                message_count,
            }],
            custom_data: (!custom.is_empty()).then_some(custom),
            ros_distro: Some(DISTRO.to_owned()),
        }
    }

    /// Completes the storage file, then writes `metadata.yaml`.
    pub(crate) fn finish(self) -> Result<WriteSummary, WriteError> {
        let info = self.bag_info();
        let inner = info.to_yaml_inner()?;
        match self.storage {
            Storage::Sqlite(w) => w.finish(WRITE_VERSION, &inner)?,
            Storage::Mcap(mut w) => {
                let record = BTreeMap::from([("serialized_metadata".to_owned(), inner)]);
                w.write_metadata("rosbag2", &record)?;
                let path = self.dir.join(&self.file_name);
                let (_, sink) = w.finish()?;
                let file = sink
                    .into_inner()
                    .map_err(|e| WriteError::io(&path, e.into_error()))?;
                file.sync_all().map_err(|e| WriteError::io(&path, e))?;
            }
        }
        let yaml_path = self.dir.join("metadata.yaml");
        std::fs::write(&yaml_path, info.to_yaml_file()?)
            .map_err(|e| WriteError::io(&yaml_path, e))?;
        let mut topics: Vec<TopicCount> = self
            .topics
            .iter()
            .map(|t| TopicCount {
                topic: t.name.clone(),
                type_name: t.type_name.to_owned(),
                count: t.count,
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        Ok(WriteSummary { topics })
    }
}
