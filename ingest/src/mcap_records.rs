//! MCAP records, sans-io: the framing (`opcode u8, length u64, body`), chunk
//! headers, decompression checked against the declared size, a cap and the
//! CRC, and the message records of a chunk, indexed in log-time order.
//!
//! Everything takes `&[u8]` and returns values or a [`ChunkError`]; the file
//! reader ([`crate::mcap_read`]) does the I/O. No length read from the input
//! is trusted before it is checked against what remains.

use std::collections::BTreeMap;
use std::io::Read;

pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

pub(crate) mod op {
    pub(crate) const HEADER: u8 = 0x01;
    pub(crate) const FOOTER: u8 = 0x02;
    pub(crate) const SCHEMA: u8 = 0x03;
    pub(crate) const CHANNEL: u8 = 0x04;
    pub(crate) const MESSAGE: u8 = 0x05;
    pub(crate) const CHUNK: u8 = 0x06;
    pub(crate) const MESSAGE_INDEX: u8 = 0x07;
    pub(crate) const CHUNK_INDEX: u8 = 0x08;
    pub(crate) const STATISTICS: u8 = 0x0B;
    pub(crate) const METADATA: u8 = 0x0C;
    pub(crate) const METADATA_INDEX: u8 = 0x0D;
    pub(crate) const DATA_END: u8 = 0x0F;
}

/// A record's name, for messages.
pub(crate) fn opcode_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        0x09 => "attachment",
        0x0A => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        0x0E => "summary offset",
        op::DATA_END => "data end",
        _ => "unknown",
    }
}

/// Why a chunk could not be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum ChunkError {
    #[error("chunk record is malformed: {0}")]
    Malformed(&'static str),
    #[error("chunk compression {0:?} is not supported (zstd, lz4 and none are)")]
    UnknownCompression(String),
    #[error("chunk declares {declared} bytes decompressed, more than the cap of {cap}")]
    TooLarge { declared: u64, cap: u64 },
    #[error("chunk data does not decompress: {0}")]
    BadCompressed(String),
    #[error("chunk decompresses to {actual} bytes, but declares {declared}")]
    SizeMismatch { declared: u64, actual: u64 },
    #[error("chunk CRC mismatch: declared {declared:08x}, computed {actual:08x}")]
    BadCrc { declared: u32, actual: u32 },
}

/// Little-endian reads over a record body.
pub(crate) struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Cursor { buf, pos: 0 }
    }

    pub(crate) fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub(crate) fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if n > self.remaining() {
            return None;
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Some(s)
    }

    pub(crate) fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }

    pub(crate) fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }

    pub(crate) fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }

    pub(crate) fn str(&mut self) -> Option<&'a str> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).ok()
    }

    pub(crate) fn rest(&mut self) -> &'a [u8] {
        let s = &self.buf[self.pos..];
        self.pos = self.buf.len();
        s
    }
}

/// A schema record: `id u16, name string, encoding string, data bytes`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct SchemaRecord<'a> {
    pub id: u16,
    pub name: &'a str,
    pub encoding: &'a str,
    pub data: &'a [u8],
}

/// A channel record: `id u16, schema_id u16, topic string, message_encoding
/// string, metadata map<string, string>` (the metadata is checked, not kept).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct ChannelRecord<'a> {
    pub id: u16,
    pub schema_id: u16,
    pub topic: &'a str,
    pub message_encoding: &'a str,
}

/// A metadata record: `name string, metadata map<string, string>`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct MetadataRecord {
    pub name: String,
    pub metadata: BTreeMap<String, String>,
}

impl<'a> Cursor<'a> {
    /// `u32` byte length, then that many bytes.
    pub(crate) fn bytes(&mut self) -> Option<&'a [u8]> {
        let n = usize::try_from(self.u32()?).ok()?;
        self.take(n)
    }

    /// A `map<string, string>`: a `u32` byte length, then key/value pairs
    /// filling exactly that many bytes. Every length is checked against the
    /// bytes there are before anything is allocated.
    pub(crate) fn string_map(&mut self) -> Option<BTreeMap<String, String>> {
        let mut inner = Cursor::new(self.bytes()?);
        let mut map = BTreeMap::new();
        while inner.remaining() > 0 {
            let k = inner.str()?;
            let v = inner.str()?;
            map.insert(k.to_owned(), v.to_owned());
        }
        Some(map)
    }

    /// The least value of a `map<u16, u64>`, every entry checked; `Some(None)`
    /// for an empty map. A chunk index's map of message index offsets is
    /// only ever asked for its start, and holding the maps of every chunk of
    /// an hour-long log made the reader's memory grow with the log.
    pub(crate) fn u16_u64_map_min(&mut self) -> Option<Option<u64>> {
        let mut inner = Cursor::new(self.bytes()?);
        let mut least: Option<u64> = None;
        while inner.remaining() > 0 {
            let _channel = inner.u16()?;
            let v = inner.u64()?;
            least = Some(least.map_or(v, |l| l.min(v)));
        }
        Some(least)
    }

    /// A `map<u16, u64>` (`u32` byte length, 10-byte entries).
    pub(crate) fn u16_u64_map(&mut self) -> Option<BTreeMap<u16, u64>> {
        let mut inner = Cursor::new(self.bytes()?);
        let mut map = BTreeMap::new();
        while inner.remaining() > 0 {
            let k = inner.u16()?;
            map.insert(k, inner.u64()?);
        }
        Some(map)
    }
}

/// Parses a schema record body; `None` when it is malformed.
pub(crate) fn parse_schema(body: &[u8]) -> Option<SchemaRecord<'_>> {
    let mut c = Cursor::new(body);
    Some(SchemaRecord {
        id: c.u16()?,
        name: c.str()?,
        encoding: c.str()?,
        data: c.bytes()?,
    })
}

/// Parses a channel record body; `None` when it is malformed.
pub(crate) fn parse_channel(body: &[u8]) -> Option<ChannelRecord<'_>> {
    let mut c = Cursor::new(body);
    let record = ChannelRecord {
        id: c.u16()?,
        schema_id: c.u16()?,
        topic: c.str()?,
        message_encoding: c.str()?,
    };
    // The metadata map must be well formed too (but is not kept): walk it
    // without allocating.
    let mut m = Cursor::new(c.bytes()?);
    while m.remaining() > 0 {
        m.str()?;
        m.str()?;
    }
    Some(record)
}

/// Parses a metadata record body; `None` when it is malformed.
pub(crate) fn parse_metadata(body: &[u8]) -> Option<MetadataRecord> {
    let mut c = Cursor::new(body);
    let name = c.str()?.to_owned();
    Some(MetadataRecord {
        name,
        metadata: c.string_map()?,
    })
}

/// A chunk index record of the summary.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct ChunkIndexRecord {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub chunk_start_offset: u64,
    pub chunk_length: u64,
    /// Offset of the chunk's first message index record (the least of the
    /// record's map of them by channel); `None` when it has none.
    pub message_index_start: Option<u64>,
    pub message_index_length: u64,
    pub uncompressed_size: u64,
}

/// A metadata index record of the summary: where a metadata record is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct MetadataIndexRecord {
    pub offset: u64,
    pub length: u64,
    pub name: String,
}

/// The statistics record of the summary (the counts meshwatch uses).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct StatisticsRecord {
    pub message_count: u64,
    /// Log time of the earliest and the latest message (0 and 0 when the
    /// file holds none; some writers leave a start of 0 as "unset").
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub channel_message_counts: BTreeMap<u16, u64>,
}

/// An owned schema of the summary.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct SummarySchema {
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// An owned channel of the summary.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct SummaryChannel {
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
}

/// The summary section of an MCAP file, parsed by meshwatch: the records a
/// reader needs, every length checked against the section's bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct Summary {
    pub schemas: BTreeMap<u16, SummarySchema>,
    pub channels: BTreeMap<u16, SummaryChannel>,
    pub chunk_indexes: Vec<ChunkIndexRecord>,
    pub metadata_indexes: Vec<MetadataIndexRecord>,
    pub stats: Option<StatisticsRecord>,
}

/// Why a summary section cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum SummaryError {
    #[error("summary record {0} at byte {1} of the summary is malformed")]
    Malformed(&'static str, usize),
}

/// The footer record (the last record before the closing magic):
/// `summary_start u64, summary_offset_start u64, summary_crc u32`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Footer {
    pub summary_start: u64,
    pub summary_offset_start: u64,
    pub summary_crc: u32,
}

/// Bytes of the footer record with the closing magic.
pub(crate) const FOOTER_AND_MAGIC: u64 = 9 + 20 + 8;

/// Parses the last [`FOOTER_AND_MAGIC`] bytes of a file.
pub(crate) fn parse_footer(tail: &[u8]) -> Option<Footer> {
    let mut c = Cursor::new(tail);
    if c.take(1)? != [op::FOOTER] || c.u64()? != 20 {
        return None;
    }
    let footer = Footer {
        summary_start: c.u64()?,
        summary_offset_start: c.u64()?,
        summary_crc: c.u32()?,
    };
    (c.take(8)? == MAGIC).then_some(footer)
}

impl Summary {
    /// Adds one record of a summary section, found at `pos` in it (for the
    /// error), so that a section can be parsed as it is read.
    pub(crate) fn add(&mut self, opcode: u8, body: &[u8], pos: u64) -> Result<(), SummaryError> {
        let pos = usize::try_from(pos).unwrap_or(usize::MAX);
        let bad = |what| SummaryError::Malformed(what, pos);
        match opcode {
            op::SCHEMA => {
                let s = parse_schema(body).ok_or(bad("schema"))?;
                self.schemas.entry(s.id).or_insert(SummarySchema {
                    name: s.name.to_owned(),
                    encoding: s.encoding.to_owned(),
                    data: s.data.to_vec(),
                });
            }
            op::CHANNEL => {
                let c = parse_channel(body).ok_or(bad("channel"))?;
                self.channels.entry(c.id).or_insert(SummaryChannel {
                    schema_id: c.schema_id,
                    topic: c.topic.to_owned(),
                    message_encoding: c.message_encoding.to_owned(),
                });
            }
            op::CHUNK_INDEX => {
                let mut c = Cursor::new(body);
                let index = (|| {
                    let message_start_time = c.u64()?;
                    let message_end_time = c.u64()?;
                    let chunk_start_offset = c.u64()?;
                    let chunk_length = c.u64()?;
                    let message_index_start = c.u16_u64_map_min()?;
                    let message_index_length = c.u64()?;
                    let _compression = c.str()?;
                    let _compressed_size = c.u64()?;
                    let uncompressed_size = c.u64()?;
                    Some(ChunkIndexRecord {
                        message_start_time,
                        message_end_time,
                        chunk_start_offset,
                        chunk_length,
                        message_index_start,
                        message_index_length,
                        uncompressed_size,
                    })
                })()
                .ok_or(bad("chunk index"))?;
                self.chunk_indexes.push(index);
            }
            op::METADATA_INDEX => {
                let mut c = Cursor::new(body);
                let index = (|| {
                    Some(MetadataIndexRecord {
                        offset: c.u64()?,
                        length: c.u64()?,
                        name: c.str()?.to_owned(),
                    })
                })()
                .ok_or(bad("metadata index"))?;
                self.metadata_indexes.push(index);
            }
            op::STATISTICS => {
                let mut c = Cursor::new(body);
                let stats = (|| {
                    let message_count = c.u64()?;
                    // schema u16, channel, attachment, metadata, chunk
                    // counts u32, then message start and end times u64.
                    c.take(2 + 4 * 4)?;
                    let message_start_time = c.u64()?;
                    let message_end_time = c.u64()?;
                    Some(StatisticsRecord {
                        message_count,
                        message_start_time,
                        message_end_time,
                        channel_message_counts: c.u16_u64_map()?,
                    })
                })()
                .ok_or(bad("statistics"))?;
                self.stats = Some(stats);
            }
            _ => {}
        }
        Ok(())
    }
}

/// A chunk record's header and (possibly cut-off) compressed records.
#[derive(Debug)]
pub(crate) struct ChunkHeader<'a> {
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: &'a str,
    /// The compressed records; shorter than declared when the chunk was
    /// cut off and `allow_partial` was given.
    pub records: &'a [u8],
}

/// Parses a chunk body. With `allow_partial`, a body cut inside its records
/// yields what there is (`partial`).
pub(crate) fn parse_chunk(body: &[u8], allow_partial: bool) -> Result<ChunkHeader<'_>, ChunkError> {
    let mut c = Cursor::new(body);
    let short = ChunkError::Malformed("header cut short");
    // The message start and end times: the summary's chunk index has them.
    c.u64().ok_or(short.clone())?;
    c.u64().ok_or(short.clone())?;
    let uncompressed_size = c.u64().ok_or(short.clone())?;
    let uncompressed_crc = c.u32().ok_or(short.clone())?;
    let compression = c
        .str()
        .ok_or(ChunkError::Malformed("bad compression name"))?;
    let declared = c.u64().ok_or(short)?;
    let rest = c.rest();
    let records = if declared <= rest.len() as u64 {
        &rest[..declared as usize]
    } else if allow_partial {
        rest
    } else {
        return Err(ChunkError::Malformed("records longer than the chunk"));
    };
    Ok(ChunkHeader {
        uncompressed_size,
        uncompressed_crc,
        compression,
        records,
    })
}

/// Decompresses a whole chunk into `out` (cleared first), checking the size
/// against the declaration and `cap`, and the CRC when one is given.
pub(crate) fn decompress(
    chunk: &ChunkHeader<'_>,
    cap: u64,
    out: &mut Vec<u8>,
) -> Result<(), ChunkError> {
    out.clear();
    let declared = chunk.uncompressed_size;
    if declared > cap {
        return Err(ChunkError::TooLarge { declared, cap });
    }
    let size = declared as usize;
    match chunk.compression {
        "" => out.extend_from_slice(chunk.records),
        "zstd" => {
            // The output buffer holds exactly the declared size.
            out.reserve_exact(size);
            zstd_into_capacity(chunk.records, out)
                .map_err(|e| ChunkError::BadCompressed(e.to_string()))?;
        }
        "lz4" => {
            let decoder = lz4::Decoder::new(chunk.records)
                .map_err(|e| ChunkError::BadCompressed(e.to_string()))?;
            out.reserve_exact(size);
            decoder
                .take(declared + 1)
                .read_to_end(out)
                .map_err(|e| ChunkError::BadCompressed(e.to_string()))?;
        }
        other => return Err(ChunkError::UnknownCompression(other.to_owned())),
    }
    if out.len() as u64 != declared {
        return Err(ChunkError::SizeMismatch {
            declared,
            actual: out.len() as u64,
        });
    }
    if chunk.uncompressed_crc != 0 {
        let actual = crc32fast::hash(out);
        if actual != chunk.uncompressed_crc {
            return Err(ChunkError::BadCrc {
                declared: chunk.uncompressed_crc,
                actual,
            });
        }
    }
    Ok(())
}

/// Decompresses the zstd frame `data` into the room `out` has reserved, and
/// never past it: a frame that decompresses to more fails instead of
/// growing. One decompression context per thread: making one per chunk
/// showed in profiles.
pub(crate) fn zstd_into_capacity(data: &[u8], out: &mut Vec<u8>) -> std::io::Result<usize> {
    thread_local! {
        static ZSTD: std::cell::RefCell<Option<zstd::bulk::Decompressor<'static>>> =
            const { std::cell::RefCell::new(None) };
    }
    ZSTD.with_borrow_mut(|d| {
        let d = match d {
            Some(d) => d,
            None => d.insert(zstd::bulk::Decompressor::new()?),
        };
        d.decompress_to_buffer(data, out)
    })
}

/// Decompresses as much of a cut-off chunk as its bytes allow (at most `cap`).
pub(crate) fn decompress_partial(chunk: &ChunkHeader<'_>, cap: u64) -> Vec<u8> {
    let mut out = Vec::new();
    let limit = cap.min(chunk.uncompressed_size);
    let _ = match chunk.compression {
        "" => {
            let n = (chunk.records.len() as u64).min(limit) as usize;
            out.extend_from_slice(&chunk.records[..n]);
            Ok(0)
        }
        "zstd" => match zstd::stream::read::Decoder::with_buffer(chunk.records) {
            Ok(d) => read_until_error(d.take(limit), &mut out),
            Err(e) => Err(e),
        },
        "lz4" => match lz4::Decoder::new(chunk.records) {
            Ok(d) => read_until_error(d.take(limit), &mut out),
            Err(e) => Err(e),
        },
        _ => Ok(0),
    };
    out
}

/// Reads into `out` until the end or the first error, keeping what came.
fn read_until_error(mut r: impl Read, out: &mut Vec<u8>) -> std::io::Result<usize> {
    let mut buf = [0u8; 16 * 1024];
    loop {
        match r.read(&mut buf) {
            Ok(0) => return Ok(out.len()),
            Ok(n) => out.extend_from_slice(&buf[..n]),
            Err(e) => return Err(e),
        }
    }
}

/// A message inside a decompressed chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct MessageRef {
    pub log_time: u64,
    pub channel_id: u16,
    /// Byte range of the payload in the chunk's records.
    pub start: usize,
    pub end: usize,
}

/// Bytes of a message record before its payload.
const MESSAGE_HEADER: usize = 2 + 4 + 8 + 8;

/// Parses a message record body: channel, log time, payload.
pub(crate) fn parse_message(body: &[u8]) -> Option<(u16, u64, &[u8])> {
    let mut c = Cursor::new(body);
    let channel_id = c.u16()?;
    let _sequence = c.u32()?;
    let log_time = c.u64()?;
    let _publish_time = c.u64()?;
    Some((channel_id, log_time, c.rest()))
}

/// Walks the records of a decompressed chunk: messages go to `messages`
/// (then sorted by log time, stably), other records to `other`. Returns
/// `Err` with the offset where the framing broke; what came before is kept.
pub(crate) fn index_chunk(
    records: &[u8],
    messages: &mut Vec<MessageRef>,
    mut other: impl FnMut(u8, &[u8]),
) -> Result<(), usize> {
    messages.clear();
    let mut pos = 0;
    let result = loop {
        if pos == records.len() {
            break Ok(());
        }
        let Some((opcode, start, end)) = frame(records, pos) else {
            break Err(pos);
        };
        let body = &records[start..end];
        if opcode == op::MESSAGE {
            let Some((channel_id, log_time, _)) = parse_message(body) else {
                break Err(pos);
            };
            messages.push(MessageRef {
                log_time,
                channel_id,
                start: start + MESSAGE_HEADER,
                end,
            });
        } else {
            other(opcode, body);
        }
        pos = end;
    };
    if !messages.is_sorted_by_key(|m| m.log_time) {
        messages.sort_by_key(|m| m.log_time);
    }
    result
}

/// The record at `pos`: opcode and body range, if it is whole.
fn frame(buf: &[u8], pos: usize) -> Option<(u8, usize, usize)> {
    let opcode = *buf.get(pos)?;
    let len = u64::from_le_bytes(buf.get(pos + 1..pos + 9)?.try_into().ok()?);
    let start = pos + 9;
    let end = start.checked_add(usize::try_from(len).ok()?)?;
    (end <= buf.len()).then_some((opcode, start, end))
}

/// How many whole message records `records` starts with.
pub(crate) fn count_messages(records: &[u8]) -> u64 {
    let mut pos = 0;
    let mut n = 0;
    while let Some((opcode, _, end)) = frame(records, pos) {
        if opcode == op::MESSAGE {
            n += 1;
        }
        pos = end;
    }
    n
}

/// Entries of a message index record body (`channel u16`, then a byte
/// array of 16-byte `(log_time, offset)` entries).
pub(crate) fn message_index_len(body: &[u8]) -> Option<u64> {
    let mut c = Cursor::new(body);
    let _channel = c.u16()?;
    let n = c.u32()?;
    Some(u64::from(n) / 16)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![opcode];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn message(channel: u16, t: u64, data: &[u8]) -> Vec<u8> {
        let mut b = channel.to_le_bytes().to_vec();
        b.extend_from_slice(&0u32.to_le_bytes());
        b.extend_from_slice(&t.to_le_bytes());
        b.extend_from_slice(&t.to_le_bytes());
        b.extend_from_slice(data);
        record(op::MESSAGE, &b)
    }

    fn chunk(compression: &str, records: &[u8], crc: u32, size: u64) -> Vec<u8> {
        let compressed = match compression {
            "zstd" => zstd::bulk::compress(records, 3).unwrap(),
            _ => records.to_vec(),
        };
        let mut b = Vec::new();
        b.extend_from_slice(&0u64.to_le_bytes());
        b.extend_from_slice(&0u64.to_le_bytes());
        b.extend_from_slice(&size.to_le_bytes());
        b.extend_from_slice(&crc.to_le_bytes());
        b.extend_from_slice(&(compression.len() as u32).to_le_bytes());
        b.extend_from_slice(compression.as_bytes());
        b.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
        b.extend_from_slice(&compressed);
        b
    }

    fn records() -> Vec<u8> {
        let mut r = message(1, 30, b"c");
        r.extend(message(2, 10, b"a"));
        r.extend(record(op::CHANNEL, b"xx"));
        r.extend(message(1, 20, b"bb"));
        r
    }

    #[test]
    fn chunk_messages_are_indexed_in_log_time_order() {
        let recs = records();
        let body = chunk("zstd", &recs, crc32fast::hash(&recs), recs.len() as u64);
        let header = parse_chunk(&body, false).unwrap();
        let mut out = Vec::new();
        decompress(&header, 1 << 20, &mut out).unwrap();
        let mut msgs = Vec::new();
        let mut others = Vec::new();
        index_chunk(&out, &mut msgs, |op, b| others.push((op, b.to_vec()))).unwrap();
        let got: Vec<_> = msgs
            .iter()
            .map(|m| (m.log_time, m.channel_id, &out[m.start..m.end]))
            .collect();
        assert_eq!(
            got,
            [(10, 2, &b"a"[..]), (20, 1, &b"bb"[..]), (30, 1, &b"c"[..])]
        );
        assert_eq!(others, [(op::CHANNEL, b"xx".to_vec())]);
        assert_eq!(count_messages(&out), 3);
    }

    #[test]
    fn bad_crc_size_and_cap_are_errors() {
        let recs = records();
        let mut out = Vec::new();
        let body = chunk("", &recs, 0xdead_beef, recs.len() as u64);
        let h = parse_chunk(&body, false).unwrap();
        assert!(matches!(
            decompress(&h, 1 << 20, &mut out),
            Err(ChunkError::BadCrc { .. })
        ));
        let body = chunk("zstd", &recs, 0, recs.len() as u64 - 1);
        let h = parse_chunk(&body, false).unwrap();
        assert!(decompress(&h, 1 << 20, &mut out).is_err());
        let body = chunk("zstd", &recs, 0, recs.len() as u64 + 5);
        let h = parse_chunk(&body, false).unwrap();
        assert!(matches!(
            decompress(&h, 1 << 20, &mut out),
            Err(ChunkError::SizeMismatch { .. })
        ));
        let body = chunk("zstd", &recs, 0, recs.len() as u64);
        let h = parse_chunk(&body, false).unwrap();
        assert!(matches!(
            decompress(&h, 10, &mut out),
            Err(ChunkError::TooLarge { cap: 10, .. })
        ));
        let mut body = chunk("zstd", &recs, 0, recs.len() as u64);
        let n = body.len();
        body[n - 3] ^= 0xff;
        let h = parse_chunk(&body, false).unwrap();
        assert!(decompress(&h, 1 << 20, &mut out).is_err());
        let body = chunk("brotli", &recs, 0, recs.len() as u64);
        let h = parse_chunk(&body, false).unwrap();
        assert!(matches!(
            decompress(&h, 1 << 20, &mut out),
            Err(ChunkError::UnknownCompression(_))
        ));
    }

    #[test]
    fn a_cut_off_chunk_yields_the_messages_its_bytes_hold() {
        let mut recs = Vec::new();
        let mut x = 12345u32;
        // Over two zstd blocks (128 KiB each): a decoder yields whole blocks.
        for t in 0..6000 {
            // Incompressible payloads, so that a cut loses messages.
            let data: Vec<u8> = (0..40)
                .map(|_| {
                    x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                    (x >> 16) as u8
                })
                .collect();
            recs.extend(message(1, t, &data));
        }
        let body = chunk("zstd", &recs, 0, recs.len() as u64);
        assert!(body.len() > 4000);
        for cut in [50, body.len() / 3, body.len() / 2, body.len() - 1] {
            let h = parse_chunk(&body[..cut], true).unwrap();
            assert!(h.records.len() < recs.len(), "cut at {cut}");
            let part = decompress_partial(&h, 1 << 20);
            assert!(count_messages(&part) < 6000, "cut at {cut}");
        }
        assert!(parse_chunk(&body[..10], true).is_err());
        let h = parse_chunk(&body[..body.len() - 1], true).unwrap();
        assert!(count_messages(&decompress_partial(&h, 1 << 20)) > 0);
    }

    #[test]
    fn summary_records_parse_and_claimed_lengths_are_checked_first() {
        let string = |s: &str| {
            let mut b = (s.len() as u32).to_le_bytes().to_vec();
            b.extend_from_slice(s.as_bytes());
            b
        };
        let mut schema = 1u16.to_le_bytes().to_vec();
        schema.extend(string("pkg/msg/T"));
        schema.extend(string("ros2msg"));
        schema.extend(string("int32 x"));
        let mut channel = 3u16.to_le_bytes().to_vec();
        channel.extend_from_slice(&1u16.to_le_bytes());
        channel.extend(string("/robot1/received"));
        channel.extend(string("cdr"));
        let mut map = string("k");
        map.extend(string("v"));
        channel.extend((map.len() as u32).to_le_bytes());
        channel.extend(map);
        let mut stats = 42u64.to_le_bytes().to_vec();
        stats.extend_from_slice(&[0; 2 + 16 + 16]);
        stats.extend_from_slice(&10u32.to_le_bytes());
        stats.extend_from_slice(&3u16.to_le_bytes());
        stats.extend_from_slice(&42u64.to_le_bytes());
        // Record by record, as the reader adds them while it reads the section.
        let mut summary = Summary::default();
        let mut pos = 0;
        for (opcode, body) in [
            (op::SCHEMA, &schema),
            (op::CHANNEL, &channel),
            (op::STATISTICS, &stats),
        ] {
            summary.add(opcode, body, pos).unwrap();
            pos += record(opcode, body).len() as u64;
        }
        assert_eq!(summary.schemas[&1].name, "pkg/msg/T");
        assert_eq!(summary.schemas[&1].data, b"int32 x");
        assert_eq!(summary.channels[&3].topic, "/robot1/received");
        let stats = summary.stats.unwrap();
        assert_eq!(stats.message_count, 42);
        assert_eq!(stats.channel_message_counts[&3], 42);
        // A topic that claims 4 GiB in a record of a few bytes: an error,
        // found before anything is allocated.
        let mut huge = 9u16.to_le_bytes().to_vec();
        huge.extend_from_slice(&1u16.to_le_bytes());
        huge.extend_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
        let at = record(op::SCHEMA, &schema).len() as u64;
        assert_eq!(
            Summary::default().add(op::CHANNEL, &huge, at),
            Err(SummaryError::Malformed("channel", at as usize))
        );
        assert_eq!(parse_channel(&huge), None);
    }

    #[test]
    fn broken_framing_keeps_what_came_before() {
        let mut recs = records();
        recs.extend_from_slice(&[op::MESSAGE, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f]);
        let mut msgs = Vec::new();
        assert_eq!(
            index_chunk(&recs, &mut msgs, |_, _| {}),
            Err(records().len())
        );
        assert_eq!(msgs.len(), 3);
    }
}
