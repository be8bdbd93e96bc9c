//! Writing the log schema to MCAP through the `mcap` crate: one ros2msg
//! schema and one CDR channel per topic, registered on first use, zstd chunks,
//! metadata records, a summary with statistics.
//!
//! Output is a pure function of the calls made: nothing reads a clock, and
//! zstd runs single-threaded (its multi-threaded frames differ from the
//! single-threaded ones).

use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

use ::mcap::records::{MessageHeader, Metadata};
use ::mcap::{Compression, WriteOptions};

use crate::accounting::{TopicCount, WriteSummary};
use crate::bundled;
use crate::error::WriteError;
use crate::message::RosMessage;

/// What the writer puts in the MCAP header's `library` field.
pub(crate) const LIBRARY: &str = concat!("meshwatch-ingest ", env!("CARGO_PKG_VERSION"));

/// Chunk size before compression; small enough that a cut file loses little.
const CHUNK_SIZE: u64 = 512 * 1024;

struct Topic {
    channel_id: u16,
    type_name: &'static str,
    sequence: u32,
    count: u64,
}

/// An MCAP writer for the log schema, over any seekable sink.
pub(crate) struct McapLogWriter<W: Write + Seek> {
    writer: ::mcap::Writer<W>,
    topics: HashMap<String, Topic>,
    schemas: HashMap<&'static str, u16>,
    /// Metadata that each new channel carries (rosbag2's MCAP storage sets
    /// `offered_qos_profiles`).
    channel_metadata: BTreeMap<String, String>,
    payload: Vec<u8>,
}

impl<W: Write + Seek> McapLogWriter<W> {
    /// Starts an MCAP with profile `ros2` on `sink`.
    pub(crate) fn new(sink: W) -> Result<Self, WriteError> {
        Self::with_channel_metadata(sink, BTreeMap::new())
    }

    /// As [`Self::new`], every channel carrying `channel_metadata`.
    pub(crate) fn with_channel_metadata(
        sink: W,
        channel_metadata: BTreeMap<String, String>,
    ) -> Result<Self, WriteError> {
        let options = WriteOptions::new()
            .profile("ros2")
            .library(LIBRARY)
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(CHUNK_SIZE));
        Ok(McapLogWriter {
            writer: options.create(sink).map_err(WriteError::mcap)?,
            topics: HashMap::new(),
            schemas: HashMap::new(),
            channel_metadata,
            payload: Vec::new(),
        })
    }

    fn topic(&mut self, topic: &str, type_name: &'static str) -> Result<&mut Topic, WriteError> {
        if !self.topics.contains_key(topic) {
            let schema_id = match self.schemas.get(type_name) {
                Some(&id) => id,
                None => {
                    let text = bundled::schema_text(type_name)?;
                    let id = self
                        .writer
                        .add_schema(type_name, "ros2msg", text.as_bytes())
                        .map_err(WriteError::mcap)?;
                    self.schemas.insert(type_name, id);
                    id
                }
            };
            let channel_id = self
                .writer
                .add_channel(schema_id, topic, "cdr", &self.channel_metadata)
                .map_err(WriteError::mcap)?;
            self.topics.insert(
                topic.to_owned(),
                Topic {
                    channel_id,
                    type_name,
                    sequence: 0,
                    count: 0,
                },
            );
        }
        let entry = self.topics.get_mut(topic).expect("inserted above");
        if entry.type_name != type_name {
            return Err(WriteError::TopicTypeConflict {
                topic: topic.to_owned(),
                first: entry.type_name,
                now: type_name,
            });
        }
        Ok(entry)
    }

    /// Writes `msg` on `topic`, registering its schema and channel on first
    /// use. `log_time_ns` is also the publish time.
    pub(crate) fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        msg: &M,
    ) -> Result<(), WriteError> {
        let mut payload = std::mem::take(&mut self.payload);
        payload.clear();
        msg.encode(&mut payload);
        let result = self.write_payload(topic, M::TYPE_NAME, log_time_ns, &payload);
        self.payload = payload;
        result
    }

    /// Writes an already encoded CDR payload of a bundled type.
    pub(crate) fn write_payload(
        &mut self,
        topic: &str,
        type_name: &'static str,
        log_time_ns: u64,
        payload: &[u8],
    ) -> Result<(), WriteError> {
        let entry = self.topic(topic, type_name)?;
        entry.sequence = entry.sequence.wrapping_add(1);
        entry.count += 1;
        let header = MessageHeader {
            channel_id: entry.channel_id,
            sequence: entry.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.writer
            .write_to_known_channel(&header, payload)
            .map_err(WriteError::mcap)?;
        Ok(())
    }

    /// Writes a metadata record `name` holding `map`.
    pub(crate) fn write_metadata(
        &mut self,
        name: &str,
        map: &BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        self.writer
            .write_metadata(&Metadata {
                name: name.to_owned(),
                metadata: map.clone(),
            })
            .map_err(WriteError::mcap)?;
        Ok(())
    }

    /// Writes the summary section and returns what was written and the sink.
    pub(crate) fn finish(mut self) -> Result<(WriteSummary, W), WriteError> {
        self.writer.finish().map_err(WriteError::mcap)?;
        let mut topics: Vec<TopicCount> = self
            .topics
            .iter()
            .map(|(name, t)| TopicCount {
                topic: name.clone(),
                type_name: t.type_name.to_owned(),
                count: t.count,
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        Ok((WriteSummary { topics }, self.writer.into_inner()))
    }
}
