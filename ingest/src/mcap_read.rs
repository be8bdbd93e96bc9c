//! Reading an MCAP file as log-schema records, streaming.
//!
//! With a summary that indexes its chunks the file is read through the
//! summary, chunk by chunk, in log-time order (the `mcap` crate's sans-io
//! `IndexedReader`, fed from the file). Without one (an unfinished recording,
//! an unchunked file) it is read linearly, in file order. Either way only a
//! chunk or a record is held in memory at a time, never the file.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use ::mcap::records::{op, Record as McapRecord};
use ::mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader};
use ::mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use ::mcap::sans_io::message_reader::{MessageReadEvent, MessageReader};
use ::mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use ::mcap::{McapError, Summary};

use crate::read::{ChannelDecoder, ReadError, Record, SkipCounter, Skipped, TopicInfo};

enum Mode {
    Indexed(Box<IndexedReader>),
    Linear(Box<MessageReader>),
}

/// An open MCAP file; iterate it for records.
pub struct McapReader {
    path: PathBuf,
    file: BufReader<File>,
    mode: Mode,
    channels: HashMap<u16, ChannelDecoder>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    topics: Vec<TopicInfo>,
    skipped: SkipCounter,
    chunk_buf: Vec<u8>,
    done: bool,
}

impl McapReader {
    /// Opens `path`, reads its summary (or, lacking one, scans it once for
    /// metadata and channels) and gets ready to stream.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let io_err = |source| ReadError::Io {
            path: path.to_owned(),
            source,
        };
        let mcap_err = |source| ReadError::Mcap {
            path: path.to_owned(),
            source,
        };
        let mut file = BufReader::new(File::open(path).map_err(io_err)?);
        let size = file.get_ref().metadata().map_err(io_err)?.len();
        // A summary that cannot be read is the same as none: read linearly.
        let summary = read_summary(&mut file, size).ok().flatten();
        let mut reader = McapReader {
            path: path.to_owned(),
            file,
            mode: Mode::Linear(Box::default()),
            channels: HashMap::new(),
            metadata: BTreeMap::new(),
            topics: Vec::new(),
            skipped: SkipCounter::default(),
            chunk_buf: Vec::new(),
            done: false,
        };
        match summary {
            Some(summary) if !summary.chunk_indexes.is_empty() => {
                reader.load_summary(&summary)?;
                reader.mode =
                    Mode::Indexed(Box::new(IndexedReader::new(&summary).map_err(mcap_err)?));
            }
            _ => {
                reader.file.seek(SeekFrom::Start(0)).map_err(io_err)?;
                reader.scan_top_level()?;
                reader.file.seek(SeekFrom::Start(0)).map_err(io_err)?;
            }
        }
        Ok(reader)
    }

    fn io_error(&self, source: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn mcap_error(&self, source: McapError) -> ReadError {
        ReadError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    fn load_summary(&mut self, summary: &Summary) -> Result<(), ReadError> {
        let counts = summary.stats.as_ref().map(|s| &s.channel_message_counts);
        for (id, channel) in &summary.channels {
            self.channels.insert(*id, chan_of(channel));
            self.topics.push(TopicInfo {
                topic: channel.topic.clone(),
                type_name: channel
                    .schema
                    .as_ref()
                    .map_or_else(String::new, |s| s.name.clone()),
                message_count: counts.map(|c| c.get(id).copied().unwrap_or(0)),
            });
        }
        self.topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        for index in &summary.metadata_indexes {
            let mut buf = vec![
                0;
                usize::try_from(index.length)
                    .unwrap_or(usize::MAX)
                    .min(1 << 30)
            ];
            self.file
                .seek(SeekFrom::Start(index.offset))
                .map_err(|e| self.io_error(e))?;
            self.file
                .read_exact(&mut buf)
                .map_err(|e| self.io_error(e))?;
            match parse_whole_record(&buf) {
                Some(Ok(McapRecord::Metadata(m))) => {
                    self.metadata.insert(m.name, m.metadata);
                }
                Some(Err(e)) => return Err(self.mcap_error(e)),
                _ => return Err(self.mcap_error(McapError::BadIndex)),
            }
        }
        Ok(())
    }

    /// One pass over the top-level records without decompressing chunks:
    /// metadata records, and the channels declared outside chunks.
    fn scan_top_level(&mut self) -> Result<(), ReadError> {
        let mut linear = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_emit_chunks(true)
                .with_skip_end_magic(true),
        );
        let mut schemas: HashMap<u16, String> = HashMap::new();
        let mut topics: BTreeMap<String, String> = BTreeMap::new();
        while let Some(event) = linear.next_event() {
            // A cut-off file ends the scan; the streaming pass reports it.
            let Ok(event) = event else { break };
            match event {
                LinearReadEvent::ReadRequest(n) => {
                    let read = self
                        .file
                        .read(linear.insert(n))
                        .map_err(|e| self.io_error(e))?;
                    linear.notify_read(read);
                }
                LinearReadEvent::Record { opcode, data } => {
                    if !matches!(opcode, op::METADATA | op::SCHEMA | op::CHANNEL) {
                        continue;
                    }
                    match ::mcap::parse_record(opcode, data) {
                        Ok(McapRecord::Metadata(m)) => {
                            self.metadata.insert(m.name, m.metadata);
                        }
                        Ok(McapRecord::Schema { header, .. }) => {
                            schemas.insert(header.id, header.name);
                        }
                        Ok(McapRecord::Channel(c)) => {
                            let ty = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                            topics.insert(c.topic, ty);
                        }
                        _ => {}
                    }
                }
            }
        }
        self.topics = topics
            .into_iter()
            .map(|(topic, type_name)| TopicInfo {
                topic,
                type_name,
                message_count: None,
            })
            .collect();
        Ok(())
    }

    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub fn skipped(&self) -> impl Iterator<Item = &Skipped> {
        self.skipped.values()
    }

    pub fn is_indexed(&self) -> bool {
        matches!(self.mode, Mode::Indexed(_))
    }

    fn next_indexed(&mut self) -> Option<Result<Record, ReadError>> {
        loop {
            let Mode::Indexed(indexed) = &mut self.mode else {
                unreachable!("called in indexed mode")
            };
            match indexed.next_event()? {
                Ok(IndexedReadEvent::ReadChunkRequest { offset, length }) => {
                    self.chunk_buf.resize(length, 0);
                    let read = self
                        .file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| self.file.read_exact(&mut self.chunk_buf));
                    if let Err(e) = read {
                        return Some(Err(self.io_error(e)));
                    }
                    if let Err(e) = indexed.insert_chunk_record_data(offset, &self.chunk_buf) {
                        return Some(Err(self.mcap_error(e)));
                    }
                }
                Ok(IndexedReadEvent::Message { header, data }) => {
                    if let Some(record) = decode(
                        &self.channels,
                        &mut self.skipped,
                        header.channel_id,
                        header.log_time,
                        data,
                    ) {
                        return Some(Ok(record));
                    }
                }
                Err(e) => return Some(Err(self.mcap_error(e))),
            }
        }
    }

    fn next_linear(&mut self) -> Option<Result<Record, ReadError>> {
        loop {
            let Mode::Linear(linear) = &mut self.mode else {
                unreachable!("called in linear mode")
            };
            match linear.next_event()? {
                Ok(MessageReadEvent::ReadRequest(n)) => match self.file.read(linear.insert(n)) {
                    Ok(read) => linear.notify_read(read),
                    Err(e) => return Some(Err(self.io_error(e))),
                },
                Ok(MessageReadEvent::Message(msg)) => {
                    let id = msg.channel.id;
                    self.channels
                        .entry(id)
                        .or_insert_with(|| chan_of(&msg.channel));
                    if let Some(record) = decode(
                        &self.channels,
                        &mut self.skipped,
                        id,
                        msg.log_time,
                        &msg.data,
                    ) {
                        return Some(Ok(record));
                    }
                }
                Err(e) => return Some(Err(self.mcap_error(e))),
            }
        }
    }
}

impl Iterator for McapReader {
    type Item = Result<Record, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = match self.mode {
            Mode::Indexed(_) => self.next_indexed(),
            Mode::Linear(_) => self.next_linear(),
        };
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}

fn chan_of(channel: &::mcap::Channel<'_>) -> ChannelDecoder {
    let type_name = channel.schema.as_ref().map_or("", |s| s.name.as_str());
    ChannelDecoder::new(&channel.topic, type_name, &channel.message_encoding)
}

/// Decodes a message of `channel_id`; one on an undeclared channel is skipped.
fn decode(
    channels: &HashMap<u16, ChannelDecoder>,
    skipped: &mut SkipCounter,
    channel_id: u16,
    log_time: u64,
    data: &[u8],
) -> Option<Record> {
    let Some(chan) = channels.get(&channel_id) else {
        skipped.add(
            &format!("<channel {channel_id}>"),
            "",
            log_time,
            "message on an undeclared channel".into(),
            format!("message on undeclared channel {channel_id}"),
        );
        return None;
    };
    chan.decode(skipped, log_time, data)
}

fn read_summary(file: &mut BufReader<File>, size: u64) -> Result<Option<Summary>, McapError> {
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Parses a buffer holding exactly one record: opcode, u64 length, body.
fn parse_whole_record(buf: &[u8]) -> Option<Result<McapRecord<'_>, McapError>> {
    let (&opcode, rest) = buf.split_first()?;
    let (len, body) = rest.split_first_chunk::<8>()?;
    let len = usize::try_from(u64::from_le_bytes(*len)).ok()?;
    Some(::mcap::parse_record(opcode, body.get(..len)?))
}
