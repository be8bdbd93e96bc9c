//! Just enough MCAP to build broken files byte by byte: records, chunks
//! (uncompressed, or zstd made of RLE blocks so that a few bytes expand to
//! hundreds of MiB), a summary with chunk indexes, and a walker over the
//! top-level records of an existing file. The `mcap` crate would refuse to
//! write most of what these tests need.

use std::collections::BTreeMap;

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
    pub(crate) const DATA_END: u8 = 0x0F;
}

fn str_field(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn map_field(out: &mut Vec<u8>, map: &BTreeMap<String, String>) {
    let mut body = Vec::new();
    for (k, v) in map {
        str_field(&mut body, k);
        str_field(&mut body, v);
    }
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
}

/// One record: opcode, u64 length, body.
pub(crate) fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut out = vec![opcode];
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
    out
}

pub(crate) fn header() -> Vec<u8> {
    let mut b = Vec::new();
    str_field(&mut b, "ros2");
    str_field(&mut b, "meshwatch hostile tests");
    record(op::HEADER, &b)
}

pub(crate) fn schema(id: u16, name: &str, encoding: &str, text: &[u8]) -> Vec<u8> {
    let mut b = id.to_le_bytes().to_vec();
    str_field(&mut b, name);
    str_field(&mut b, encoding);
    b.extend_from_slice(&(text.len() as u32).to_le_bytes());
    b.extend_from_slice(text);
    record(op::SCHEMA, &b)
}

pub(crate) fn channel(id: u16, schema_id: u16, topic: &str) -> Vec<u8> {
    let mut b = id.to_le_bytes().to_vec();
    b.extend_from_slice(&schema_id.to_le_bytes());
    str_field(&mut b, topic);
    str_field(&mut b, "cdr");
    map_field(&mut b, &BTreeMap::new());
    record(op::CHANNEL, &b)
}

/// The body of a message record before its payload.
pub(crate) fn message_head(channel_id: u16, sequence: u32, log_time: u64) -> Vec<u8> {
    let mut b = channel_id.to_le_bytes().to_vec();
    b.extend_from_slice(&sequence.to_le_bytes());
    b.extend_from_slice(&log_time.to_le_bytes());
    b.extend_from_slice(&log_time.to_le_bytes());
    b
}

pub(crate) fn message(channel_id: u16, sequence: u32, log_time: u64, payload: &[u8]) -> Vec<u8> {
    let mut b = message_head(channel_id, sequence, log_time);
    b.extend_from_slice(payload);
    record(op::MESSAGE, &b)
}

/// A chunk record around `compressed` records (`compression` "" or
/// "zstd"); `uncompressed_size` and `crc` as declared (crc 0: none).
pub(crate) fn chunk(
    times: (u64, u64),
    uncompressed_size: u64,
    crc: u32,
    compression: &str,
    compressed: &[u8],
) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&times.0.to_le_bytes());
    b.extend_from_slice(&times.1.to_le_bytes());
    b.extend_from_slice(&uncompressed_size.to_le_bytes());
    b.extend_from_slice(&crc.to_le_bytes());
    str_field(&mut b, compression);
    b.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
    b.extend_from_slice(compressed);
    record(op::CHUNK, &b)
}

/// An uncompressed chunk of `records`, with its true size and CRC.
pub(crate) fn plain_chunk(times: (u64, u64), records: &[u8]) -> Vec<u8> {
    chunk(times, records.len() as u64, crc32(records), "", records)
}

pub(crate) struct ChunkIndex {
    pub times: (u64, u64),
    pub offset: u64,
    pub length: u64,
    pub uncompressed_size: u64,
}

pub(crate) fn chunk_index(c: &ChunkIndex) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&c.times.0.to_le_bytes());
    b.extend_from_slice(&c.times.1.to_le_bytes());
    b.extend_from_slice(&c.offset.to_le_bytes());
    b.extend_from_slice(&c.length.to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes()); // no message indexes
    b.extend_from_slice(&0u64.to_le_bytes());
    str_field(&mut b, "zstd");
    b.extend_from_slice(&c.length.to_le_bytes());
    b.extend_from_slice(&c.uncompressed_size.to_le_bytes());
    record(op::CHUNK_INDEX, &b)
}

/// Data end, then a footer pointing at `summary` (written right after the
/// data end; empty: no summary), then the closing magic.
pub(crate) fn finish(mut file: Vec<u8>, summary: &[u8]) -> Vec<u8> {
    file.extend_from_slice(&record(op::DATA_END, &0u32.to_le_bytes()));
    let summary_start = if summary.is_empty() {
        0
    } else {
        file.len() as u64
    };
    file.extend_from_slice(summary);
    let mut footer = summary_start.to_le_bytes().to_vec();
    footer.extend_from_slice(&0u64.to_le_bytes());
    footer.extend_from_slice(&0u32.to_le_bytes());
    file.extend_from_slice(&record(op::FOOTER, &footer));
    file.extend_from_slice(MAGIC);
    file
}

/// Magic and header: the start of every file built here.
pub(crate) fn start() -> Vec<u8> {
    let mut f = MAGIC.to_vec();
    f.extend_from_slice(&header());
    f
}

/// CRC-32 (IEEE), bit by bit: the inputs here are small.
pub(crate) fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// A zstd frame that decompresses to `prefix` followed by `zeros` zero
/// bytes: one raw block, then RLE blocks of 128 KiB (4 bytes each).
pub(crate) fn zstd_bomb(prefix: &[u8], zeros: u64) -> Vec<u8> {
    const BLOCK: u64 = 128 << 10;
    let mut out = vec![0x28, 0xB5, 0x2F, 0xFD];
    // Frame header descriptor: no content size, no checksum, no
    // dictionary; window descriptor 2^17 (128 KiB).
    out.push(0x00);
    out.push(0x38);
    let block_header = |out: &mut Vec<u8>, last: bool, kind: u32, size: u32| {
        let h = u32::from(last) | (kind << 1) | (size << 3);
        out.extend_from_slice(&h.to_le_bytes()[..3]);
    };
    let mut left = zeros;
    block_header(&mut out, left == 0, 0, prefix.len() as u32);
    out.extend_from_slice(prefix);
    while left > 0 {
        let n = left.min(BLOCK);
        left -= n;
        block_header(&mut out, left == 0, 1, n as u32);
        out.push(0);
    }
    out
}

/// A top-level record of an existing file.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Top {
    pub offset: usize,
    pub opcode: u8,
    pub len: u64,
}

impl Top {
    pub(crate) fn body_range(&self) -> std::ops::Range<usize> {
        self.offset + 9..self.offset + 9 + self.len as usize
    }
}

/// The top-level records of a whole MCAP file, in file order.
pub(crate) fn walk(file: &[u8]) -> Vec<Top> {
    assert_eq!(&file[..8], MAGIC, "an MCAP file");
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= file.len() {
        let opcode = file[pos];
        let len = u64::from_le_bytes(file[pos + 1..pos + 9].try_into().expect("8 bytes"));
        out.push(Top {
            offset: pos,
            opcode,
            len,
        });
        if opcode == op::FOOTER {
            break;
        }
        pos += 9 + len as usize;
    }
    out
}

/// The chunk records of a whole MCAP file.
pub(crate) fn chunks(file: &[u8]) -> Vec<Top> {
    walk(file)
        .into_iter()
        .filter(|r| r.opcode == op::CHUNK)
        .collect()
}

/// Offsets inside a chunk record's body.
pub(crate) mod chunk_body {
    /// `uncompressed_size: u64`.
    pub(crate) const UNCOMPRESSED_SIZE: usize = 16;
    /// `uncompressed_crc: u32`.
    pub(crate) const CRC: usize = 24;
    /// `compression: string` (u32 length, bytes), then `records: u64 + bytes`.
    pub(crate) const COMPRESSION: usize = 28;

    /// Where the compressed records start in a chunk body.
    pub(crate) fn records_start(body: &[u8]) -> usize {
        let n = u32::from_le_bytes(body[COMPRESSION..COMPRESSION + 4].try_into().expect("4"));
        COMPRESSION + 4 + n as usize + 8
    }
}
