//! Loss accounting of the ROS 1 bag reader: a bag rosbags wrote, cut at 20
//! points, yields every message of its complete chunks and counts what it
//! lost; a damaged chunk, or one whose size lies, is skipped, counted from
//! the index, and the rest read (used + skipped + lost add up to what the
//! index declares). Hostile bags (lengths that claim gigabytes, unknown op
//! codes, bz2 and lz4 bombs past the cap) are errors or losses, never a
//! panic or a huge allocation.
//!
//! Messages are counted as read whether a channel decoder made a record of
//! them or skipped them: these tests are of the bag reader.

use std::io::Read;

use crate::common::*;
use crate::fixtures::*;
use crate::ros1_peer::{peer_bag, peer_read, PEER_MESSAGES};
use meshwatch_ingest::{open, open_with, LogReader, OpenOptions, ReadError};

/// Messages read (decoded or skipped) and the log times of those decoded.
fn read_all(reader: &mut LogReader) -> (u64, Vec<u64>) {
    let mut times = Vec::new();
    for r in &mut *reader {
        let r = r.expect("a data fault is a loss, not an error");
        times.push(r.log_time_ns);
    }
    let acc = reader.accounting();
    (acc.yielded + acc.skipped, times)
}

/// Where each chunk record ends, with its messages, in file order.
fn chunk_ends(bag: &[u8], peer: &serde_json::Value) -> Vec<(usize, u64)> {
    let u32_at = |p: usize| u32::from_le_bytes(bag[p..p + 4].try_into().unwrap()) as usize;
    let mut ends: Vec<(usize, u64)> = peer["chunks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let pos = c["pos"].as_u64().unwrap() as usize;
            let header = u32_at(pos);
            let data = u32_at(pos + 4 + header);
            (pos + 8 + header + data, c["count"].as_u64().unwrap())
        })
        .collect();
    ends.sort();
    ends
}

#[test]
fn a_bag_cut_at_20_points_yields_its_complete_chunks_and_counts_the_rest() {
    for compression in ["none", "lz4"] {
        let name = format!("ros1_cut_source_{compression}.bag");
        let Some(path) = peer_bag(&name, compression, 1024) else {
            return;
        };
        let bytes = std::fs::read(&path).unwrap();
        let ends = chunk_ends(&bytes, &peer_read(&path));
        assert!(ends.len() >= 8, "{} chunks", ends.len());
        assert_eq!(ends.iter().map(|e| e.1).sum::<u64>(), PEER_MESSAGES);
        let cut_path = scratch_path(&format!("ros1_cut_{compression}.bag"));
        // 16 spread over the file (from the end of the magic line), and at a
        // chunk's end, one byte either side of it, and one byte short.
        let mut cuts: Vec<usize> = (0..16).map(|i| 13 + i * (bytes.len() - 13) / 16).collect();
        let (mid, _) = ends[ends.len() / 2];
        cuts.extend([mid - 1, mid, mid + 1, bytes.len() - 1]);
        for cut in cuts {
            std::fs::write(&cut_path, &bytes[..cut]).unwrap();
            let mut reader = open(&cut_path).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
            let (read, times) = read_all(&mut reader);
            let whole: u64 = ends.iter().filter(|e| e.0 <= cut).map(|e| e.1).sum();
            assert_eq!(read, whole, "{compression} cut at {cut}");
            // Chunks in file order, each chunk's messages in log-time
            // order: the times go back at most once per chunk.
            let chunks = ends.iter().filter(|e| e.0 <= cut).count();
            let back = times.windows(2).filter(|w| w[1] < w[0]).count();
            assert!(back < chunks.max(1), "cut at {cut}: {back} steps back");
            assert!(!reader.is_time_ordered(), "read without its index");
            let acc = reader.accounting();
            assert_eq!(acc.declared, None, "the index is cut off");
            assert!(read + acc.lost <= PEER_MESSAGES, "cut at {cut}: {acc:?}");
            let losses = reader.losses();
            assert_eq!(losses.len(), 1, "cut at {cut}: {losses:?}");
            assert!(losses[0].at_least);
            assert!(losses[0].reason.contains("cut off"), "{}", losses[0].reason);
            assert!(losses[0].bytes <= cut as u64);
            assert_eq!(losses[0].file, cut_path);
        }
    }
}

/// The peer's bag with chunk `k` (in file order) changed by `patch`, read.
fn patched(
    name: &str,
    compression: &str,
    k: usize,
    patch: impl Fn(&mut Vec<u8>, usize),
) -> Option<(LogReader, u64)> {
    let path = peer_bag(&format!("{name}_source.bag"), compression, 1024)?;
    let peer = peer_read(&path);
    let mut bytes = std::fs::read(&path).unwrap();
    let mut chunks: Vec<(usize, u64)> = peer["chunks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["pos"].as_u64().unwrap() as usize,
                c["count"].as_u64().unwrap(),
            )
        })
        .collect();
    chunks.sort();
    let (pos, count) = chunks[k];
    patch(&mut bytes, pos);
    let bad = scratch_path(&format!("{name}.bag"));
    std::fs::write(&bad, &bytes).unwrap();
    Some((open(&bad).unwrap(), count))
}

#[test]
fn a_damaged_chunk_is_skipped_counted_from_the_index_and_the_rest_read() {
    for compression in ["bz2", "lz4"] {
        let Some((mut reader, lost)) = patched(
            &format!("ros1_damaged_{compression}"),
            compression,
            2,
            |b, pos| {
                b[pos + 200] ^= 0x5a;
            },
        ) else {
            return;
        };
        assert!(reader.is_time_ordered(), "read through the index");
        let (read, _) = read_all(&mut reader);
        assert_eq!(read, PEER_MESSAGES - lost);
        let losses = reader.losses();
        assert_eq!(losses.len(), 1, "{losses:?}");
        assert_eq!(losses[0].messages, Some(lost));
        assert!(!losses[0].at_least);
        assert!(reader.accounting().balances(), "{:?}", reader.accounting());
    }
}

#[test]
fn a_chunk_whose_size_lies_is_a_loss_and_the_rest_is_read() {
    // The `size` value of a chunk record's header follows the `op` and
    // `compression=lz4` fields.
    let size_at = |pos: usize| pos + 4 + (4 + 4) + (4 + 15) + (4 + 5);
    for (label, size) in [("smaller", -1i64), ("larger", 1), ("huge", 1 << 31)] {
        let Some((mut reader, lost)) =
            patched(&format!("ros1_size_{label}"), "lz4", 1, |b, pos| {
                let at = size_at(pos);
                let old = u32::from_le_bytes(b[at..at + 4].try_into().unwrap());
                let new = (i64::from(old) + size) as u32;
                b[at..at + 4].copy_from_slice(&new.to_le_bytes());
            })
        else {
            return;
        };
        let (read, _) = read_all(&mut reader);
        assert_eq!(read, PEER_MESSAGES - lost, "{label}");
        let losses = reader.losses();
        assert_eq!(losses.len(), 1, "{label}: {losses:?}");
        assert_eq!(losses[0].messages, Some(lost));
        let why = &losses[0].reason;
        match label {
            "huge" => assert!(why.contains("more than the cap"), "{why}"),
            _ => assert!(why.contains("decompresses to"), "{why}"),
        }
        assert!(reader.accounting().balances());
    }
}

// A bag written here, record by record, for what no writer would write.

fn field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut f = ((name.len() + 1 + value.len()) as u32)
        .to_le_bytes()
        .to_vec();
    f.extend_from_slice(name.as_bytes());
    f.push(b'=');
    f.extend_from_slice(value);
    f
}

fn record(fields: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
    let header: Vec<u8> = fields.iter().flat_map(|(n, v)| field(n, v)).collect();
    let mut r = (header.len() as u32).to_le_bytes().to_vec();
    r.extend_from_slice(&header);
    r.extend_from_slice(&(data.len() as u32).to_le_bytes());
    r.extend_from_slice(data);
    r
}

/// The magic line and a bag header pointing at no index.
fn unindexed_head() -> Vec<u8> {
    let mut b = b"#ROSBAG V2.0\n".to_vec();
    b.extend(record(
        &[
            ("op", &[0x03]),
            ("index_pos", &0u64.to_le_bytes()),
            ("conn_count", &0u32.to_le_bytes()),
            ("chunk_count", &0u32.to_le_bytes()),
        ],
        &[b' '; 64],
    ));
    b
}

fn chunk(compression: &str, size: u32, data: &[u8]) -> Vec<u8> {
    record(
        &[
            ("op", &[0x05]),
            ("compression", compression.as_bytes()),
            ("size", &size.to_le_bytes()),
        ],
        data,
    )
}

/// One uncompressed chunk holding one std_msgs/String message.
fn good_chunk() -> Vec<u8> {
    let conn = record(
        &[
            ("op", &[0x07]),
            ("conn", &0u32.to_le_bytes()),
            ("topic", b"/chatter"),
        ],
        &[
            field("topic", b"/chatter"),
            field("type", b"std_msgs/String"),
            field("md5sum", b"992ce8a1687cec8c8bd883ec73ca41d1"),
            field("message_definition", b"string data\n"),
        ]
        .concat(),
    );
    let mut time = 5u32.to_le_bytes().to_vec();
    time.extend_from_slice(&0u32.to_le_bytes());
    let msg = record(
        &[
            ("op", &[0x02]),
            ("conn", &0u32.to_le_bytes()),
            ("time", &time),
        ],
        &[2, 0, 0, 0, b'h', b'i'],
    );
    let records = [conn, msg].concat();
    chunk("none", records.len() as u32, &records)
}

fn read_bytes(name: &str, bytes: &[u8]) -> Result<LogReader, ReadError> {
    let path = scratch_path(name);
    std::fs::write(&path, bytes).unwrap();
    let options = OpenOptions {
        max_chunk_bytes: 4 << 20,
        ..OpenOptions::default()
    };
    open_with(&path, &options)
}

fn compress(compression: &str, data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    match compression {
        "bz2" => {
            bzip2::read::BzEncoder::new(data, bzip2::Compression::best())
                .read_to_end(&mut out)
                .unwrap();
        }
        _ => {
            let mut enc = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
            std::io::Write::write_all(&mut enc, data).unwrap();
            let (o, r) = enc.finish();
            r.unwrap();
            out = o;
        }
    }
    out
}

#[test]
fn bz2_and_lz4_bombs_past_the_cap_are_losses_and_the_rest_is_read() {
    let zeros = vec![0u8; 32 << 20];
    for compression in ["bz2", "lz4"] {
        let bomb = compress(compression, &zeros);
        assert!(bomb.len() < 1 << 20, "{compression}: {}", bomb.len());
        // Declared as what it is, 32 MiB: over the 4 MiB cap, never inflated.
        let mut bag = unindexed_head();
        bag.extend(chunk(compression, 32 << 20, &bomb));
        bag.extend(good_chunk());
        // Declared small: inflated only one byte past what it declares.
        bag.extend(chunk(compression, 1000, &bomb));
        bag.extend(good_chunk());
        let mut reader = read_bytes(&format!("ros1_bomb_{compression}.bag"), &bag).unwrap();
        let (read, _) = read_all(&mut reader);
        assert_eq!(read, 2, "{compression}");
        let losses = reader.losses();
        assert_eq!(losses.len(), 2, "{losses:?}");
        assert!(losses[0].reason.contains("more than the cap"), "{losses:?}");
        assert!(
            losses[1].reason.contains("decompresses to 1001 bytes"),
            "{losses:?}"
        );
    }
}

#[test]
fn hostile_lengths_and_op_codes_are_errors_or_losses_never_panics() {
    // A first record that claims 4 GiB of header.
    let mut bag = b"#ROSBAG V2.0\n".to_vec();
    bag.extend_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    bag.extend_from_slice(&[0; 64]);
    let r = read_bytes("ros1_hostile_header.bag", &bag);
    assert!(r.is_ok(), "a cut-off bag header: a loss");
    assert_eq!(r.unwrap().losses().len(), 1);
    // A first record that is no bag header.
    let mut bag = b"#ROSBAG V2.0\n".to_vec();
    bag.extend(good_chunk());
    let e = read_bytes("ros1_hostile_first.bag", &bag).err().unwrap();
    let text = assert_no_repeat(&e);
    assert!(text.contains("not a ROS 1 bag"), "{text}");
    // Unknown op codes, a record with no op, a record whose data claims 4
    // GiB, and between them whole chunks, which are read.
    let mut bag = unindexed_head();
    bag.extend(good_chunk());
    bag.extend(record(&[("op", &[0x42])], b"whatever"));
    bag.extend(good_chunk());
    bag.extend(record(&[("xx", b"1")], b""));
    bag.extend(good_chunk());
    let mut huge = record(&[("op", &[0x07]), ("conn", &9u32.to_le_bytes())], b"");
    let n = huge.len();
    huge[n - 4..].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    bag.extend(huge);
    let mut reader = read_bytes("ros1_hostile_ops.bag", &bag).unwrap();
    let (read, _) = read_all(&mut reader);
    assert_eq!(read, 3);
    let warnings = reader.warnings();
    assert!(
        warnings
            .iter()
            .any(|w| w.message.contains("unknown op 0x42")),
        "{warnings:?}"
    );
    let losses = reader.losses();
    assert_eq!(losses.len(), 2, "{losses:?}");
    assert!(losses[0].reason.contains("malformed header fields"));
    assert!(losses[1].reason.contains("cut off"));
    // An index that points at chunks that are not there: each a loss of
    // what its chunk info says; an index that does not parse: the bag is
    // read from the start.
    let mut bag = unindexed_head();
    let chunk_pos = bag.len() as u64;
    bag.extend(good_chunk());
    let index_pos = bag.len() as u64;
    let mut counts = 0u32.to_le_bytes().to_vec();
    counts.extend_from_slice(&1u32.to_le_bytes());
    for pos in [chunk_pos, chunk_pos + 3, 1 << 40] {
        let mut time = 5u32.to_le_bytes().to_vec();
        time.extend_from_slice(&0u32.to_le_bytes());
        bag.extend(record(
            &[
                ("op", &[0x06]),
                ("ver", &1u32.to_le_bytes()),
                ("chunk_pos", &pos.to_le_bytes()),
                ("start_time", &time),
                ("end_time", &time),
                ("count", &1u32.to_le_bytes()),
            ],
            &counts,
        ));
    }
    // Rewrite index_pos and chunk_count in the bag header, whose fields
    // start at byte 17 (conn_count stays 0: the chunk's own connection
    // record declares /chatter).
    let index_value_at = 17 + (4 + 4) + (4 + 10);
    bag[index_value_at..index_value_at + 8].copy_from_slice(&index_pos.to_le_bytes());
    let chunks_value_at = index_value_at + 8 + (4 + 11) + 4 + (4 + 12);
    bag[chunks_value_at..chunks_value_at + 4].copy_from_slice(&3u32.to_le_bytes());
    let mut reader = read_bytes("ros1_hostile_index.bag", &bag).unwrap();
    assert!(reader.is_time_ordered(), "the index is used");
    assert_eq!(reader.accounting().declared, Some(3));
    let (read, _) = read_all(&mut reader);
    assert_eq!(read, 1);
    let losses = reader.losses();
    assert_eq!(losses.len(), 2, "{losses:?}");
    assert!(losses.iter().all(|l| l.messages == Some(1)), "{losses:?}");
    assert!(reader.accounting().balances());
    // The same with a chunk info cut short: no usable index.
    let mut reader = read_bytes("ros1_hostile_index_cut.bag", &bag[..bag.len() - 3]).unwrap();
    assert!(!reader.is_time_ordered());
    let (read, _) = read_all(&mut reader);
    assert_eq!(read, 1);
}

#[test]
fn an_old_ros1_bag_is_refused_with_what_to_do() {
    let path = scratch_path("ros1_old.bag");
    std::fs::write(&path, b"#ROSRECORD V1.2\n\0\0\0\0").unwrap();
    let e = open(&path).err().unwrap();
    let text = assert_no_repeat(&e);
    assert!(
        text.contains("format 1.2") && text.contains("2.0"),
        "{text}"
    );
    assert!(matches!(e, ReadError::Ros1Bag { .. }));
}

#[test]
fn ros1_bags_are_read_not_written() {
    use meshwatch_ingest::{Format, LogWriter, WriteError};
    let path = scratch_path("ros1_written.bag");
    let e = LogWriter::create(&path, Format::Ros1Bag).err().unwrap();
    assert!(matches!(e, WriteError::UnsupportedFormat { .. }), "{e}");
    assert!(e.to_string().contains("does not write ros1-bag"), "{e}");
    assert!(!path.exists(), "nothing is created");
    let e = "ros1-bag".parse::<Format>().unwrap_err();
    assert!(e.contains("read, not written"), "{e}");
}
