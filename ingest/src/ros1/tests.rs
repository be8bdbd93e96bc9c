//! The ROS 1 bag reader on bags written here, record by record: the index
//! and the scan, merging, caps, losses. (Bags rosbags writes are read in
//! `tests/it/ros1_*.rs`.) Messages are taken undecoded
//! (`Ros1BagReader::next_raw`), so that these tests are of the reader
//! alone.

use std::collections::BTreeMap;
use std::io::Read;
use std::sync::Arc;

use super::read::Ros1BagReader;
use super::records::op;
use super::records::tests::{connection, fields, message, record, time};
use super::stream::RawMessage;
use crate::options::{DecodeContext, OpenOptions};

/// Writes a ROS 1 bag as rosbag does: chunks, each followed by its index
/// data records, and the index at the end.
pub(crate) struct BagBuilder {
    out: Vec<u8>,
    compression: &'static str,
    conns: Vec<Vec<u8>>,
    chunk: Vec<u8>,
    chunk_index: BTreeMap<u32, Vec<(u64, u32)>>,
    infos: Vec<Vec<u8>>,
}

fn compress(compression: &str, data: &[u8]) -> Vec<u8> {
    match compression {
        "bz2" => {
            let mut out = Vec::new();
            bzip2::read::BzEncoder::new(data, bzip2::Compression::best())
                .read_to_end(&mut out)
                .unwrap();
            out
        }
        "lz4" => {
            let mut enc = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
            std::io::Write::write_all(&mut enc, data).unwrap();
            let (out, result) = enc.finish();
            result.unwrap();
            out
        }
        _ => data.to_vec(),
    }
}

fn bag_header(index_pos: u64, conns: u32, chunks: u32) -> Vec<u8> {
    let header = fields(&[
        ("op", &[op::BAG_HEADER]),
        ("index_pos", &index_pos.to_le_bytes()),
        ("conn_count", &conns.to_le_bytes()),
        ("chunk_count", &chunks.to_le_bytes()),
    ]);
    let mut out = (header.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(&header);
    // Padded to 4096 bytes from the record's start, as rosbag pads it.
    let pad = 4096 - 4 - header.len() - 4;
    out.extend_from_slice(&(pad as u32).to_le_bytes());
    out.extend(std::iter::repeat_n(b' ', pad));
    out
}

impl BagBuilder {
    pub(crate) fn new(compression: &'static str) -> Self {
        let mut out = super::records::MAGIC.to_vec();
        out.extend(bag_header(0, 0, 0));
        BagBuilder {
            out,
            compression,
            conns: Vec::new(),
            chunk: Vec::new(),
            chunk_index: BTreeMap::new(),
            infos: Vec::new(),
        }
    }

    /// Declares a connection in the current chunk (and the index).
    pub(crate) fn connection(&mut self, conn: u32, topic: &str, ty: &str, def: &str) -> &mut Self {
        let rec = connection(conn, topic, ty, def);
        self.chunk.extend_from_slice(&rec);
        self.conns.push(rec);
        self
    }

    pub(crate) fn message(&mut self, conn: u32, ns: u64, data: &[u8]) -> &mut Self {
        let offset = self.chunk.len() as u32;
        self.chunk_index.entry(conn).or_default().push((ns, offset));
        self.chunk.extend(message(conn, ns, data));
        self
    }

    /// Writes the current chunk and its index data records.
    pub(crate) fn chunk(&mut self) -> &mut Self {
        if self.chunk.is_empty() {
            return self;
        }
        let pos = self.out.len() as u64;
        let data = compress(self.compression, &self.chunk);
        self.out.extend(record(
            &[
                ("op", &[op::CHUNK]),
                ("compression", self.compression.as_bytes()),
                ("size", &(self.chunk.len() as u32).to_le_bytes()),
            ],
            &data,
        ));
        let mut counts = Vec::new();
        let (mut start, mut end) = (u64::MAX, 0);
        for (conn, entries) in &self.chunk_index {
            let mut data = Vec::new();
            for &(t, offset) in entries {
                data.extend_from_slice(&time(t));
                data.extend_from_slice(&offset.to_le_bytes());
                start = start.min(t);
                end = end.max(t);
            }
            self.out.extend(record(
                &[
                    ("op", &[op::INDEX_DATA]),
                    ("ver", &1u32.to_le_bytes()),
                    ("conn", &conn.to_le_bytes()),
                    ("count", &(entries.len() as u32).to_le_bytes()),
                ],
                &data,
            ));
            counts.extend_from_slice(&conn.to_le_bytes());
            counts.extend_from_slice(&(entries.len() as u32).to_le_bytes());
        }
        let n = self.chunk_index.len() as u32;
        self.infos.push(record(
            &[
                ("op", &[op::CHUNK_INFO]),
                ("ver", &1u32.to_le_bytes()),
                ("chunk_pos", &pos.to_le_bytes()),
                ("start_time", &time(if n == 0 { 0 } else { start })),
                ("end_time", &time(end)),
                ("count", &n.to_le_bytes()),
            ],
            &counts,
        ));
        self.chunk.clear();
        self.chunk_index.clear();
        self
    }

    /// The bag with its index, as a recorder closes it.
    pub(crate) fn finish(&mut self) -> Vec<u8> {
        self.chunk();
        let index_pos = self.out.len() as u64;
        let mut out = self.out.clone();
        for c in self.conns.iter().chain(&self.infos) {
            out.extend_from_slice(c);
        }
        let header = bag_header(index_pos, self.conns.len() as u32, self.infos.len() as u32);
        out[13..13 + header.len()].copy_from_slice(&header);
        out
    }

    /// The bag as a recorder leaves it when it dies: no index.
    pub(crate) fn unindexed(&mut self) -> Vec<u8> {
        self.chunk();
        self.out.clone()
    }
}

fn ctx(options: OpenOptions) -> Arc<DecodeContext> {
    options.context().unwrap()
}

fn open(name: &str, bytes: &[u8], options: OpenOptions) -> Ros1BagReader {
    let path =
        std::env::temp_dir().join(format!("meshwatch-ros1-{}-{name}.bag", std::process::id()));
    std::fs::write(&path, bytes).unwrap();
    let reader = Ros1BagReader::open(&path, &ctx(options)).unwrap();
    // The reader holds the file open: nothing is left in the temporary
    // directory.
    std::fs::remove_file(&path).unwrap();
    reader
}

/// Every message left, undecoded.
fn drain(r: &mut Ros1BagReader) -> Vec<RawMessage> {
    std::iter::from_fn(|| r.next_raw().map(|m| m.unwrap())).collect()
}

const STRING_DEF: &str = "string data\n";

/// Two connections; chunk k holds messages at times that interleave with
/// its neighbours' when `overlap`.
fn sample(compression: &'static str, overlap: bool) -> (BagBuilder, Vec<(u32, u64)>) {
    let mut b = BagBuilder::new(compression);
    b.connection(0, "/a", "std_msgs/String", STRING_DEF);
    b.connection(1, "/b", "std_msgs/String", STRING_DEF);
    let mut all = Vec::new();
    for chunk in 0..5u64 {
        for i in 0..6u64 {
            let t = if overlap {
                1_000_000_000 + i * 1000 + chunk * 10
            } else {
                1_000_000_000 + chunk * 10_000 + i * 1000
            };
            let conn = (i % 2) as u32;
            b.message(conn, t, format!("m{chunk}.{i}").as_bytes());
            all.push((conn, t));
        }
        b.chunk();
    }
    (b, all)
}

fn times(got: &[RawMessage]) -> Vec<u64> {
    got.iter().map(|m| m.1).collect()
}

#[test]
fn an_indexed_bag_yields_every_message_in_log_time_order_merging_overlapping_chunks() {
    for compression in ["none", "bz2", "lz4"] {
        let (mut b, mut all) = sample(compression, true);
        let mut r = open(compression, &b.finish(), OpenOptions::default());
        assert!(r.is_time_ordered());
        assert_eq!(r.declared_message_count(), Some(30));
        let topics: Vec<_> = r
            .topics()
            .iter()
            .map(|t| (t.topic.as_str(), t.message_count))
            .collect();
        assert_eq!(topics, [("/a", Some(15)), ("/b", Some(15))]);
        assert_eq!(r.topics()[0].message_encoding, "ros1");
        assert_eq!(r.topics()[0].schema_encoding, "ros1msg");
        let expect = (compression != "none").then(|| format!("{compression} chunks"));
        assert_eq!(r.compression(), expect, "known before any chunk is read");
        let got = drain(&mut r);
        all.sort_by_key(|m| m.1);
        let want: Vec<u64> = all.iter().map(|m| m.1).collect();
        assert_eq!(times(&got), want, "{compression}");
        assert_eq!(got[0].2, b"m0.0");
        assert!(r.losses().is_empty() && r.warnings().is_empty());
        assert_eq!(
            r.seen_time_bounds(),
            Some((*want.first().unwrap(), *want.last().unwrap()))
        );
        let facts = r.facts();
        assert!(facts.complete, "{facts:?}");
        assert_eq!(facts.message_count.unwrap().value, 30);
        assert_eq!(facts.start.unwrap().value, want[0]);
    }
}

#[test]
fn overlapping_chunks_past_the_held_cap_are_read_in_file_order_and_counted() {
    let (mut b, _) = sample("none", true);
    let options = OpenOptions {
        max_held_chunk_bytes: 1,
        ..OpenOptions::default()
    };
    let mut r = open("held", &b.finish(), options);
    let got = drain(&mut r);
    assert_eq!(got.len(), 30);
    let back = times(&got).windows(2).filter(|w| w[1] < w[0]).count();
    assert!(back > 0);
    assert!(!r.is_time_ordered());
    let w = r.warnings();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0]
        .message
        .contains(&format!("{back} messages out of log-time order")));
}

#[test]
fn a_bag_without_its_index_is_scanned_connections_from_its_chunks() {
    let (mut b, all) = sample("lz4", false);
    let mut r = open("unindexed", &b.unindexed(), OpenOptions::default());
    assert!(!r.is_time_ordered());
    assert_eq!(r.declared_message_count(), None);
    assert!(r.topics().is_empty(), "known once a chunk reveals them");
    assert_eq!(r.compression().as_deref(), Some("lz4 chunks"));
    let got = drain(&mut r);
    assert_eq!(times(&got), all.iter().map(|m| m.1).collect::<Vec<_>>());
    assert_eq!(r.topics().len(), 2);
    assert_eq!(r.topics()[0].message_count, None);
    assert!(r.losses().is_empty(), "{:?}", r.losses());
    let w = r.warnings();
    assert!(w[0].message.contains("no index"), "{w:?}");
    let facts = r.facts();
    assert!(!facts.complete);
    assert!(facts.missing.unwrap().contains("index_pos 0"));
}

/// Byte ranges of the chunk records of `bag`, in file order.
fn chunk_records(bag: &[u8]) -> Vec<(usize, usize)> {
    let mut pos = 13;
    let mut out = Vec::new();
    while let Some(f) = super::records::frame(bag, pos) {
        let fields = super::records::Fields::parse(f.header).unwrap();
        if fields.op() == Some(op::CHUNK) {
            out.push((pos, f.end));
        }
        pos = f.end;
    }
    out
}

#[test]
fn a_damaged_chunk_is_a_loss_counted_from_the_index_and_the_rest_is_read() {
    for compression in ["bz2", "lz4"] {
        let (mut b, _) = sample(compression, false);
        let mut bag = b.finish();
        let (start, end) = chunk_records(&bag)[2];
        bag[(start + end) / 2 + 8] ^= 0x5a;
        // Indexed: the chunk info counts it.
        let mut r = open("damaged", &bag, OpenOptions::default());
        assert_eq!(drain(&mut r).len(), 24, "{compression}");
        let losses = r.losses().to_vec();
        assert_eq!(losses.len(), 1, "{losses:?}");
        assert_eq!(losses[0].messages, Some(6));
        assert!(!losses[0].at_least);
        // Scanned: the index data records after it count it.
        let mut unindexed = bag.clone();
        unindexed[13..13 + 4096].copy_from_slice(&bag_header(0, 0, 0));
        let mut r = open("damaged-scan", &unindexed, OpenOptions::default());
        assert_eq!(drain(&mut r).len(), 24);
        assert_eq!(r.losses().len(), 1);
        assert_eq!(r.losses()[0].messages, Some(6), "{:?}", r.losses());
    }
}

#[test]
fn a_chunk_that_lies_about_its_size_or_exceeds_the_cap_is_a_loss() {
    let (mut b, _) = sample("bz2", false);
    let bag = b.finish();
    let (start, _) = chunk_records(&bag)[1];
    // The `size` field's value sits after `op=`, `compression=bz2`.
    let size_at = start + 4 + (4 + 4) + (4 + 15) + (4 + 5);
    let mut lie = bag.clone();
    lie[size_at] = lie[size_at].wrapping_add(1);
    let mut r = open("lie", &lie, OpenOptions::default());
    assert_eq!(drain(&mut r).len(), 24);
    let l = &r.losses()[0];
    assert!(l.reason.contains("but declares"), "{}", l.reason);
    assert_eq!(l.messages, Some(6));
    let mut huge = bag.clone();
    huge[size_at..size_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let options = OpenOptions {
        max_chunk_bytes: 1 << 20,
        ..OpenOptions::default()
    };
    let mut r = open("huge", &huge, options);
    assert_eq!(drain(&mut r).len(), 24);
    assert!(r.losses()[0].reason.contains("more than the cap"));
}

#[test]
fn a_bag_cut_anywhere_reads_its_whole_chunks_and_counts_the_rest() {
    let (mut b, _) = sample("none", false);
    let bag = b.finish();
    let chunks = chunk_records(&bag);
    for cut in (13..bag.len()).step_by(37).chain([bag.len() - 1]) {
        let mut r = open("cut", &bag[..cut], OpenOptions::default());
        let got = drain(&mut r);
        let whole = chunks.iter().filter(|c| c.1 <= cut).count() * 6;
        assert_eq!(got.len(), whole, "cut at {cut}");
        let losses = r.losses();
        assert_eq!(losses.len(), 1, "cut at {cut}: {losses:?}");
        assert!(losses[0].at_least && losses[0].reason.contains("cut off"));
        let lost = losses[0].messages.unwrap();
        assert!(whole as u64 + lost <= 30, "cut at {cut}");
        // An uncompressed chunk cut inside keeps its whole message records
        // countable.
        if let Some(c) = chunks.iter().find(|c| c.0 < cut && cut < c.1) {
            if cut > c.0 + 600 {
                assert!(lost > 0, "cut at {cut} in the chunk at {}", c.0);
            }
        }
    }
}

#[test]
fn hostile_bytes_anywhere_are_errors_or_losses_never_panics() {
    let (mut b, _) = sample("none", true);
    let bag = b.finish();
    let options = OpenOptions {
        max_chunk_bytes: 1 << 16,
        ..OpenOptions::default()
    };
    let path =
        std::env::temp_dir().join(format!("meshwatch-ros1-{}-hostile.bag", std::process::id()));
    let context = ctx(options);
    for at in (13..bag.len()).step_by(5) {
        for v in [0xff, 0x00, 0x7f] {
            let mut bad = bag.clone();
            bad[at] = v;
            std::fs::write(&path, &bad).unwrap();
            let Ok(mut r) = Ros1BagReader::open(&path, &context) else {
                continue;
            };
            let mut n = 0;
            while let Some(m) = r.next_raw() {
                if m.is_err() {
                    break;
                }
                n += 1;
                assert!(n <= 1000, "byte {at} = {v:#x}: no end");
            }
            let _ = (r.losses(), r.warnings(), r.facts(), r.topics());
        }
    }
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn junk_after_the_magic_is_an_error_and_a_cut_header_a_loss() {
    let path = std::env::temp_dir().join(format!("meshwatch-ros1-{}-junk.bag", std::process::id()));
    let mut junk = super::records::MAGIC.to_vec();
    junk.extend_from_slice(&[0, 0, 0, 0]);
    std::fs::write(&path, &junk).unwrap();
    let e = Ros1BagReader::open(&path, &ctx(OpenOptions::default()))
        .err()
        .unwrap();
    assert!(e.to_string().contains("not a bag header"), "{e}");
    std::fs::remove_file(&path).unwrap();
    let (mut b, _) = sample("none", false);
    let r = open("cut-header", &b.finish()[..200], OpenOptions::default());
    assert_eq!(r.losses().len(), 1);
    assert!(r.losses()[0].reason.contains("bag header"));
}
