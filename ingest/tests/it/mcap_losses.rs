//! Loss accounting of the MCAP reader (issue 8): a file cut at any byte
//! yields every message of its complete chunks and counts what it lost; a
//! chunk with bad data is skipped, counted from its message index, and the
//! rest read; a chunk over the decompression cap likewise. Used + skipped +
//! lost adds up to the file's statistics.

use std::collections::BTreeMap;

use crate::common::*;
use crate::fixtures::*;
use meshwatch_ingest::{open, open_with, Message, OpenOptions, RosMessage};

/// Writes `n` broadcasts in small zstd chunks; returns the bytes.
fn many_chunks(path: &std::path::Path, n: u32) -> Vec<u8> {
    write_chunks(path, n, |k| 1_000_000_000 + u64::from(k) * 1_000_000)
}

/// Writes `n` broadcasts in small zstd chunks whose log times alternate
/// between early and late, so that every chunk overlaps every other.
fn overlapping_chunks(path: &std::path::Path, n: u32) {
    write_chunks(path, n, |k| {
        1_000_000_000 + u64::from(k % 2) * 1_000_000_000_000 + u64::from(k) * 1_000_000
    });
}

/// Writes `n` broadcasts in small zstd chunks, the `k`-th at `log_time(k)`;
/// returns the bytes.
fn write_chunks(path: &std::path::Path, n: u32, log_time: impl Fn(u32) -> u64) -> Vec<u8> {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(4096))
        .create(file)
        .unwrap();
    let schema_text = meshwatch_ingest::schema_text("meshwatch_msgs/msg/Broadcast").unwrap();
    let schema = w
        .add_schema(
            "meshwatch_msgs/msg/Broadcast",
            "ros2msg",
            schema_text.as_bytes(),
        )
        .unwrap();
    let ch = w
        .add_channel(schema, "/robot7/received", "cdr", &BTreeMap::new())
        .unwrap();
    let mut payload = Vec::new();
    for k in 0..n {
        payload.clear();
        broadcast(k).encode(&mut payload);
        let t = log_time(k);
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: k,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, &payload).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    std::fs::read(path).unwrap()
}

#[test]
fn overlapping_chunks_past_the_held_cap_are_read_in_file_order_and_counted() {
    let n = 400;
    let path = scratch_path("losses_overlap.mcap");
    overlapping_chunks(&path, n);
    // Under the default cap: merged, in log-time order, nothing to say.
    let mut reader = open(&path).unwrap();
    let times: Vec<u64> = (&mut reader).map(|r| r.unwrap().log_time_ns).collect();
    assert_eq!(times.len(), n as usize);
    assert!(times.is_sorted());
    assert!(reader.is_time_ordered());
    assert!(reader.warnings().is_empty(), "{:?}", reader.warnings());
    // A cap of one chunk: each chunk is handed out before the next is
    // loaded; every message is still read, those out of order counted.
    let options = OpenOptions {
        max_held_chunk_bytes: 1,
        ..OpenOptions::default()
    };
    let mut reader = open_with(&path, &options).unwrap();
    let times: Vec<u64> = (&mut reader).map(|r| r.unwrap().log_time_ns).collect();
    assert_eq!(times.len(), n as usize);
    let back = times.windows(2).filter(|w| w[1] < w[0]).count();
    assert!(back > 0);
    assert!(!reader.is_time_ordered());
    assert!(reader.accounting().balances(), "{:?}", reader.accounting());
    let warnings = reader.warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0]
            .message
            .contains(&format!("{back} messages out of log-time order")),
        "{warnings:?}"
    );
    assert_eq!(warnings[0].file, path);
}

/// (chunk record end offset, messages in it), in file order.
fn chunk_ends(bytes: &[u8]) -> Vec<(u64, u64)> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let mut ends: Vec<_> = summary
        .chunk_indexes
        .iter()
        .map(|c| {
            let n = summary
                .read_message_indexes(bytes, c)
                .unwrap()
                .values()
                .map(|v| v.len() as u64)
                .sum();
            (c.chunk_start_offset + c.chunk_length, n)
        })
        .collect();
    ends.sort();
    ends
}

fn read_all(reader: &mut meshwatch_ingest::LogReader) -> Vec<u32> {
    let mut seqs = Vec::new();
    for r in reader {
        let r = r.expect("a data fault is a loss, not an error");
        let Message::Broadcast(b) = r.message else {
            panic!("a broadcast")
        };
        seqs.push(((r.log_time_ns - 1_000_000_000) / 1_000_000) as u32);
        assert_eq!(b.receiver, "robot7");
    }
    seqs
}

#[test]
fn a_cut_at_any_byte_yields_every_complete_chunk_and_counts_the_rest() {
    let n = 600;
    let path = scratch_path("losses_source.mcap");
    let bytes = many_chunks(&path, n);
    let ends = chunk_ends(&bytes);
    assert!(ends.len() >= 8, "{} chunks", ends.len());
    assert_eq!(ends.iter().map(|e| e.1).sum::<u64>(), n as u64);
    let data_end = ends.last().unwrap().0;
    let cut_path = scratch_path("losses_cut.mcap");
    let step = (bytes.len() / 211).max(1);
    let mut cuts: Vec<usize> = (8..bytes.len()).step_by(step).collect();
    // Exactly at chunk boundaries, and one byte either side.
    for &(end, _) in &ends {
        cuts.extend([end as usize - 1, end as usize, end as usize + 1]);
    }
    for cut in cuts {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let mut reader = open(&cut_path).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        let seqs = read_all(&mut reader);
        let whole: u64 = ends
            .iter()
            .filter(|(end, _)| *end as usize <= cut)
            .map(|e| e.1)
            .sum();
        assert_eq!(seqs.len() as u64, whole, "cut at {cut}");
        // Chunks come whole and in order.
        assert!(seqs.iter().enumerate().all(|(i, s)| *s == i as u32));
        let acc = reader.accounting();
        assert_eq!(acc.yielded, whole);
        assert!(acc.yielded + acc.lost <= n as u64, "cut at {cut}: {acc:?}");
        if (cut as u64) < data_end {
            let losses = reader.losses();
            assert_eq!(losses.len(), 1, "cut at {cut}: {losses:?}");
            assert!(losses[0].at_least);
            assert!(losses[0].reason.contains("cut off"), "{}", losses[0].reason);
            assert!(losses[0].bytes <= cut as u64);
        }
    }
}

#[test]
fn a_chunk_with_bad_data_is_skipped_counted_and_the_rest_read() {
    let n = 400;
    let path = scratch_path("losses_crc_source.mcap");
    let mut bytes = many_chunks(&path, n);
    let ends = chunk_ends(&bytes);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    let victim = &chunks[2];
    let lost = ends[2].1;
    // A byte in the middle of its compressed records.
    let at =
        (victim.chunk_start_offset + victim.chunk_length - victim.compressed_size / 2) as usize;
    bytes[at] ^= 0x5a;
    let bad = scratch_path("losses_crc.mcap");
    std::fs::write(&bad, &bytes).unwrap();

    let mut reader = open(&bad).unwrap();
    assert!(reader.is_time_ordered(), "read through the summary");
    let seqs = read_all(&mut reader);
    assert_eq!(seqs.len() as u64, n as u64 - lost);
    let losses = reader.losses();
    assert_eq!(losses.len(), 1, "{losses:?}");
    assert_eq!(losses[0].messages, Some(lost));
    assert!(!losses[0].at_least);
    let acc = reader.accounting();
    assert_eq!(acc.declared, Some(n as u64));
    assert!(acc.balances(), "{acc:?}");

    // The same file without its summary reads linearly; the message index
    // records after the bad chunk count it.
    let linear = scratch_path("losses_crc_linear.mcap");
    std::fs::write(&linear, &bytes[..ends.last().unwrap().0 as usize]).unwrap();
    let mut reader = open(&linear).unwrap();
    assert!(!reader.is_time_ordered());
    let seqs = read_all(&mut reader);
    assert_eq!(seqs.len() as u64, n as u64 - lost);
    let counted: Vec<_> = reader.losses().iter().map(|l| l.messages).collect();
    assert!(counted.contains(&Some(lost)), "{:?}", reader.losses());
}

#[test]
fn chunks_over_the_decompression_cap_are_losses_not_allocations() {
    let n = 100;
    let path = scratch_path("losses_cap.mcap");
    many_chunks(&path, n);
    let options = OpenOptions {
        max_chunk_bytes: 1000,
        ..OpenOptions::default()
    };
    let mut reader = open_with(&path, &options).unwrap();
    assert!(read_all(&mut reader).is_empty());
    let acc = reader.accounting();
    assert_eq!(acc.lost, n as u64);
    assert!(acc.balances(), "{acc:?}");
    assert!(reader
        .losses()
        .iter()
        .all(|l| l.reason.contains("more than the cap")));
}

#[test]
fn a_whole_file_balances_with_nothing_lost() {
    let path = scratch_path("losses_whole.mcap");
    many_chunks(&path, 250);
    let mut reader = open(&path).unwrap();
    assert_eq!(read_all(&mut reader).len(), 250);
    let acc = reader.accounting();
    assert_eq!(
        (acc.declared, acc.yielded, acc.lost, acc.skipped),
        (Some(250), 250, 0, 0)
    );
    assert!(acc.balances());
}

#[test]
fn a_byte_flipped_anywhere_never_panics_and_never_invents_messages() {
    let n = 120;
    let path = scratch_path("losses_flip_source.mcap");
    let bytes = many_chunks(&path, n);
    let flipped = scratch_path("losses_flip.mcap");
    let step = (bytes.len() / 150).max(1);
    for at in (0..bytes.len()).step_by(step) {
        let mut b = bytes.clone();
        b[at] ^= 0xa5;
        std::fs::write(&flipped, &b).unwrap();
        let Ok(mut reader) = open(&flipped) else {
            continue; // the magic itself: not an MCAP, an error, not a panic
        };
        let mut yielded = 0u64;
        for r in &mut reader {
            if r.is_err() {
                break;
            }
            yielded += 1;
        }
        assert!(yielded <= n as u64, "flip at {at}");
        let acc = reader.accounting();
        assert!(
            acc.yielded + acc.skipped <= n as u64 + 1,
            "flip at {at}: {acc:?}"
        );
    }
}
