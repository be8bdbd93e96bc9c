//! ROS 1 bag records (format 2.0), sans-io: the framing and what each
//! record says.
//!
//! A bag is the line `#ROSBAG V2.0`, then records. A record is a header
//! (`u32` byte length, then fields, each a `u32` byte length and
//! `name=value`, the value binary), then data (`u32` byte length, bytes).
//! The header's `op` field (one byte) says what the record is:
//!
//! | op | record | header | data |
//! |----|--------|--------|------|
//! | 0x03 | bag header | `index_pos`, `conn_count`, `chunk_count` | padding |
//! | 0x05 | chunk | `compression` (`none`, `bz2`, `lz4`), `size` (uncompressed) | connection and message data records, compressed |
//! | 0x07 | connection | `conn`, `topic` | fields: `topic`, `type`, `md5sum`, `message_definition`, maybe `callerid`, `latching` |
//! | 0x02 | message data | `conn`, `time` | the serialized message |
//! | 0x04 | index data | `ver` (1), `conn`, `count` | `count` entries of `time`, `u32` offset in the chunk |
//! | 0x06 | chunk info | `ver` (1), `chunk_pos`, `start_time`, `end_time`, `count` | `count` pairs of `u32` conn, `u32` messages |
//!
//! A time is two `u32`s, seconds then nanoseconds. The bag header (padded to
//! 4 KiB so that a writer can rewrite it in place) points at the index: the
//! connection records, then one chunk info record per chunk, after the last
//! chunk; each chunk is followed by its index data records.
//!
//! Everything takes `&[u8]` and returns values or `None` for a malformed
//! record; no length read from the input is trusted before it is checked
//! against the bytes there are. Chunks are decompressed in
//! [`super::chunk`]; the file reader ([`super::read`]) does the I/O.

pub(crate) const MAGIC: &[u8; 13] = b"#ROSBAG V2.0\n";

pub(crate) mod op {
    pub(crate) const MESSAGE_DATA: u8 = 0x02;
    pub(crate) const BAG_HEADER: u8 = 0x03;
    pub(crate) const INDEX_DATA: u8 = 0x04;
    pub(crate) const CHUNK: u8 = 0x05;
    pub(crate) const CHUNK_INFO: u8 = 0x06;
    pub(crate) const CONNECTION: u8 = 0x07;
}

/// A record's name, for messages.
pub(crate) fn op_name(op: Option<u8>) -> &'static str {
    match op {
        Some(op::MESSAGE_DATA) => "message data",
        Some(op::BAG_HEADER) => "bag header",
        Some(op::INDEX_DATA) => "index data",
        Some(op::CHUNK) => "chunk",
        Some(op::CHUNK_INFO) => "chunk info",
        Some(op::CONNECTION) => "connection",
        Some(_) => "unknown",
        None => "malformed",
    }
}

/// The fields of a record header, every length checked.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Fields<'a> {
    raw: &'a [u8],
}

impl<'a> Fields<'a> {
    /// `None` unless the fields fill `raw` exactly and each has a `=`.
    pub(crate) fn parse(raw: &'a [u8]) -> Option<Self> {
        let fields = Fields { raw };
        let mut pos = 0;
        while pos < raw.len() {
            let (_, _, next) = field_at(raw, pos)?;
            pos = next;
        }
        Some(fields)
    }

    fn iter(&self) -> impl Iterator<Item = (&'a [u8], &'a [u8])> + '_ {
        let mut pos = 0;
        std::iter::from_fn(move || {
            let (name, value, next) = field_at(self.raw, pos)?;
            pos = next;
            Some((name, value))
        })
    }

    /// The value of the first field called `name`.
    pub(crate) fn get(&self, name: &str) -> Option<&'a [u8]> {
        self.iter()
            .find(|(n, _)| *n == name.as_bytes())
            .map(|(_, v)| v)
    }

    /// The `op` field: exactly one byte.
    pub(crate) fn op(&self) -> Option<u8> {
        match self.get("op")? {
            [b] => Some(*b),
            _ => None,
        }
    }

    pub(crate) fn u32(&self, name: &str) -> Option<u32> {
        Some(u32::from_le_bytes(self.get(name)?.try_into().ok()?))
    }

    pub(crate) fn u64(&self, name: &str) -> Option<u64> {
        Some(u64::from_le_bytes(self.get(name)?.try_into().ok()?))
    }

    /// A time field as nanoseconds.
    pub(crate) fn time(&self, name: &str) -> Option<u64> {
        Some(time_ns(self.get(name)?.try_into().ok()?))
    }

    pub(crate) fn str(&self, name: &str) -> Option<&'a str> {
        std::str::from_utf8(self.get(name)?).ok()
    }
}

/// The field at `pos`: its name, value and where the next starts.
fn field_at(raw: &[u8], pos: usize) -> Option<(&[u8], &[u8], usize)> {
    let len = u32::from_le_bytes(raw.get(pos..pos.checked_add(4)?)?.try_into().ok()?);
    let start = pos + 4;
    let end = start.checked_add(usize::try_from(len).ok()?)?;
    let field = raw.get(start..end)?;
    let eq = field.iter().position(|&b| b == b'=')?;
    Some((&field[..eq], &field[eq + 1..], end))
}

/// `u32` seconds and `u32` nanoseconds as nanoseconds. A nanosecond count
/// of a second or more is taken as it is (as rosbags does; it cannot
/// overflow: 2^32 s is 4.3e18 ns).
pub(crate) fn time_ns(b: [u8; 8]) -> u64 {
    let sec = u32::from_le_bytes(b[..4].try_into().expect("4 bytes"));
    let nsec = u32::from_le_bytes(b[4..].try_into().expect("4 bytes"));
    u64::from(sec) * 1_000_000_000 + u64::from(nsec)
}

/// One whole record inside a buffer.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Frame<'a> {
    pub header: &'a [u8],
    /// Where its data starts and where the record ends, in the buffer.
    pub data_start: usize,
    pub end: usize,
}

impl<'a> Frame<'a> {
    pub(crate) fn data<'b>(&self, buf: &'b [u8]) -> &'b [u8] {
        &buf[self.data_start..self.end]
    }
}

/// The record at `pos` of `buf`, if it is whole.
pub(crate) fn frame(buf: &[u8], pos: usize) -> Option<Frame<'_>> {
    let header_len = u32::from_le_bytes(buf.get(pos..pos.checked_add(4)?)?.try_into().ok()?);
    let header_start = pos + 4;
    let header_end = header_start.checked_add(usize::try_from(header_len).ok()?)?;
    let header = buf.get(header_start..header_end)?;
    let data_len = u32::from_le_bytes(buf.get(header_end..header_end + 4)?.try_into().ok()?);
    let data_start = header_end + 4;
    let end = data_start.checked_add(usize::try_from(data_len).ok()?)?;
    (end <= buf.len()).then_some(Frame {
        header,
        data_start,
        end,
    })
}

/// The bag header record.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct BagHeader {
    /// Where the index starts; 0 while a recorder has not finished.
    pub index_pos: u64,
    pub conn_count: u32,
    pub chunk_count: u32,
}

pub(crate) fn parse_bag_header(f: &Fields<'_>) -> Option<BagHeader> {
    (f.op()? == op::BAG_HEADER).then_some(())?;
    Some(BagHeader {
        index_pos: f.u64("index_pos")?,
        conn_count: f.u32("conn_count")?,
        chunk_count: f.u32("chunk_count")?,
    })
}

/// A chunk record's header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct ChunkHeader<'a> {
    pub compression: &'a str,
    /// Bytes of its records, uncompressed.
    pub size: u32,
}

pub(crate) fn parse_chunk_header<'a>(f: &Fields<'a>) -> Option<ChunkHeader<'a>> {
    (f.op()? == op::CHUNK).then_some(())?;
    Some(ChunkHeader {
        compression: f.str("compression")?,
        size: f.u32("size")?,
    })
}

/// A connection record: a topic with its type and definition. (Its
/// `md5sum`, `callerid` and `latching` are not kept: meshwatch decodes
/// with the definition, and replays no subscription.)
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Connection<'a> {
    pub conn: u32,
    pub topic: &'a str,
    pub type_name: &'a str,
    /// The `message_definition` text; empty when the record has none.
    pub definition: &'a [u8],
}

/// `header` is the record's; `data` holds the connection's own fields.
pub(crate) fn parse_connection<'a>(header: &Fields<'a>, data: &'a [u8]) -> Option<Connection<'a>> {
    (header.op()? == op::CONNECTION).then_some(())?;
    let fields = Fields::parse(data)?;
    Some(Connection {
        conn: header.u32("conn")?,
        topic: header.str("topic").or_else(|| fields.str("topic"))?,
        type_name: fields.str("type")?,
        definition: fields.get("message_definition").unwrap_or_default(),
    })
}

/// A message data record's header: the connection and the log time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct MessageData {
    pub conn: u32,
    pub time_ns: u64,
}

pub(crate) fn parse_message_data(f: &Fields<'_>) -> Option<MessageData> {
    (f.op()? == op::MESSAGE_DATA).then_some(())?;
    Some(MessageData {
        conn: f.u32("conn")?,
        time_ns: f.time("time")?,
    })
}

/// An index data record: how many messages of one connection the chunk
/// before it holds (the entries themselves are not needed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct IndexData {
    pub conn: u32,
    pub count: u32,
}

/// `data_len` is the record's data length: `count` entries of 12 bytes.
pub(crate) fn parse_index_data(f: &Fields<'_>, data_len: u64) -> Option<IndexData> {
    (f.op()? == op::INDEX_DATA && f.u32("ver")? == 1).then_some(())?;
    let count = f.u32("count")?;
    (u64::from(count) * 12 == data_len).then_some(IndexData {
        conn: f.u32("conn")?,
        count,
    })
}

/// A chunk info record of the index.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct ChunkInfo {
    /// Where the chunk record starts.
    pub chunk_pos: u64,
    pub start_ns: u64,
    pub end_ns: u64,
    /// Messages per connection.
    pub counts: Vec<(u32, u32)>,
}

impl ChunkInfo {
    pub(crate) fn message_count(&self) -> u64 {
        self.counts.iter().map(|&(_, n)| u64::from(n)).sum()
    }
}

pub(crate) fn parse_chunk_info(f: &Fields<'_>, data: &[u8]) -> Option<ChunkInfo> {
    (f.op()? == op::CHUNK_INFO && f.u32("ver")? == 1).then_some(())?;
    let count = f.u32("count")?;
    if u64::from(count) * 8 != data.len() as u64 {
        return None;
    }
    let counts = data
        .chunks_exact(8)
        .map(|e| {
            let conn = u32::from_le_bytes(e[..4].try_into().expect("4 bytes"));
            let n = u32::from_le_bytes(e[4..].try_into().expect("4 bytes"));
            (conn, n)
        })
        .collect();
    Some(ChunkInfo {
        chunk_pos: f.u64("chunk_pos")?,
        start_ns: f.time("start_time")?,
        end_ns: f.time("end_time")?,
        counts,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Header fields as a writer lays them out.
    pub(crate) fn fields(pairs: &[(&str, &[u8])]) -> Vec<u8> {
        let mut out = Vec::new();
        for (name, value) in pairs {
            let len = (name.len() + 1 + value.len()) as u32;
            out.extend_from_slice(&len.to_le_bytes());
            out.extend_from_slice(name.as_bytes());
            out.push(b'=');
            out.extend_from_slice(value);
        }
        out
    }

    /// A whole record: header fields, then data.
    pub(crate) fn record(pairs: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
        let header = fields(pairs);
        let mut out = (header.len() as u32).to_le_bytes().to_vec();
        out.extend_from_slice(&header);
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        out.extend_from_slice(data);
        out
    }

    pub(crate) fn time(ns: u64) -> [u8; 8] {
        let mut b = [0; 8];
        b[..4].copy_from_slice(&((ns / 1_000_000_000) as u32).to_le_bytes());
        b[4..].copy_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
        b
    }

    pub(crate) fn message(conn: u32, ns: u64, data: &[u8]) -> Vec<u8> {
        record(
            &[
                ("op", &[op::MESSAGE_DATA]),
                ("conn", &conn.to_le_bytes()),
                ("time", &time(ns)),
            ],
            data,
        )
    }

    pub(crate) fn connection(conn: u32, topic: &str, ty: &str, def: &str) -> Vec<u8> {
        let data = fields(&[
            ("topic", topic.as_bytes()),
            ("type", ty.as_bytes()),
            ("md5sum", b"0123456789abcdef0123456789abcdef"),
            ("message_definition", def.as_bytes()),
        ]);
        record(
            &[
                ("op", &[op::CONNECTION]),
                ("conn", &conn.to_le_bytes()),
                ("topic", topic.as_bytes()),
            ],
            &data,
        )
    }

    #[test]
    fn records_parse_and_every_length_is_checked() {
        let mut buf = connection(3, "/robot1/odom", "nav_msgs/Odometry", "int32 x\n");
        let first_end = buf.len();
        buf.extend(message(3, 1_500_000_002, b"abcd"));
        let f = frame(&buf, 0).unwrap();
        assert_eq!(f.end, first_end);
        let h = Fields::parse(f.header).unwrap();
        assert_eq!(h.op(), Some(op::CONNECTION));
        let c = parse_connection(&h, f.data(&buf)).unwrap();
        assert_eq!(
            c,
            Connection {
                conn: 3,
                topic: "/robot1/odom",
                type_name: "nav_msgs/Odometry",
                definition: b"int32 x\n",
            }
        );
        let f = frame(&buf, first_end).unwrap();
        let m = parse_message_data(&Fields::parse(f.header).unwrap()).unwrap();
        assert_eq!(
            m,
            MessageData {
                conn: 3,
                time_ns: 1_500_000_002
            }
        );
        assert_eq!(f.data(&buf), b"abcd");
        // Cut anywhere: no whole record there.
        for cut in first_end..buf.len() {
            assert!(frame(&buf[..cut], first_end).is_none(), "cut at {cut}");
        }
        // A field claiming 4 GiB, one with no `=`, an `op` of two bytes.
        let mut huge = fields(&[("op", &[op::CHUNK])]);
        huge.extend_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
        assert!(Fields::parse(&huge).is_none());
        let mut no_eq = 3u32.to_le_bytes().to_vec();
        no_eq.extend_from_slice(b"abc");
        assert!(Fields::parse(&no_eq).is_none());
        let two = fields(&[("op", &[2, 2])]);
        assert_eq!(Fields::parse(&two).unwrap().op(), None);
        // A record whose header length runs past the buffer.
        let mut bad = 0xFFFF_FFFFu32.to_le_bytes().to_vec();
        bad.extend_from_slice(&[0; 16]);
        assert!(frame(&bad, 0).is_none());
    }

    #[test]
    fn index_records_parse_and_counts_must_match_their_data() {
        let mut entries = Vec::new();
        for (conn, n) in [(0u32, 5u32), (2, 7)] {
            entries.extend_from_slice(&conn.to_le_bytes());
            entries.extend_from_slice(&n.to_le_bytes());
        }
        let header = fields(&[
            ("op", &[op::CHUNK_INFO]),
            ("ver", &1u32.to_le_bytes()),
            ("chunk_pos", &4117u64.to_le_bytes()),
            ("start_time", &time(1_000_000_000)),
            ("end_time", &time(2_500_000_000)),
            ("count", &2u32.to_le_bytes()),
        ]);
        let f = Fields::parse(&header).unwrap();
        let info = parse_chunk_info(&f, &entries).unwrap();
        assert_eq!(info.chunk_pos, 4117);
        assert_eq!((info.start_ns, info.end_ns), (1_000_000_000, 2_500_000_000));
        assert_eq!(info.message_count(), 12);
        assert!(parse_chunk_info(&f, &entries[..8]).is_none());
        let idx = fields(&[
            ("op", &[op::INDEX_DATA]),
            ("ver", &1u32.to_le_bytes()),
            ("conn", &2u32.to_le_bytes()),
            ("count", &7u32.to_le_bytes()),
        ]);
        let f = Fields::parse(&idx).unwrap();
        assert_eq!(
            parse_index_data(&f, 84),
            Some(IndexData { conn: 2, count: 7 })
        );
        assert_eq!(parse_index_data(&f, 83), None);
        let bag = fields(&[
            ("op", &[op::BAG_HEADER]),
            ("index_pos", &9000u64.to_le_bytes()),
            ("conn_count", &2u32.to_le_bytes()),
            ("chunk_count", &1u32.to_le_bytes()),
        ]);
        assert_eq!(
            parse_bag_header(&Fields::parse(&bag).unwrap()),
            Some(BagHeader {
                index_pos: 9000,
                conn_count: 2,
                chunk_count: 1
            })
        );
        // The wrong op is no bag header.
        assert_eq!(parse_bag_header(&Fields::parse(&idx).unwrap()), None);
        // A nanosecond count of a second or more adds up as it is.
        let mut t = time(5_000_000_000);
        t[4..].copy_from_slice(&1_000_000_000u32.to_le_bytes());
        assert_eq!(time_ns(t), 6_000_000_000);
        assert_eq!(time_ns([0xff; 8]), 4_294_967_295 * 1_000_000_001);
    }
}
