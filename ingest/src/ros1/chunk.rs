//! A ROS 1 chunk's records, sans-io: decompression (`none`, `bz2`, `lz4`:
//! roslz4 writes the LZ4 frame format) checked against the size the chunk
//! declares and a cap, and the connection and message data records inside,
//! the messages indexed in log-time order.
//!
//! The declared size is checked against the cap before anything is
//! allocated, and a decompressor never writes past it: a bomb that inflates
//! beyond what it declares is an error, whatever it would grow to.

use std::io::Read;

use super::records::{frame, op, parse_message_data, Fields};

/// Why a chunk could not be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum ChunkError {
    #[error("chunk compression {0:?} is not supported (none, bz2 and lz4 are)")]
    UnknownCompression(String),
    #[error("chunk declares {declared} bytes decompressed, more than the cap of {cap}")]
    TooLarge { declared: u64, cap: u64 },
    #[error("chunk data does not decompress: {0}")]
    BadCompressed(String),
    #[error("chunk decompresses to {actual} bytes, but declares {declared}")]
    SizeMismatch { declared: u64, actual: u64 },
}

/// Decompresses a chunk's `data` into `out` (cleared first): `size` bytes,
/// as its header declares, at most `cap`.
pub(crate) fn decompress(
    compression: &str,
    data: &[u8],
    size: u32,
    cap: u64,
    out: &mut Vec<u8>,
) -> Result<(), ChunkError> {
    out.clear();
    let declared = u64::from(size);
    if declared > cap {
        return Err(ChunkError::TooLarge { declared, cap });
    }
    let bad = |e: std::io::Error| ChunkError::BadCompressed(e.to_string());
    match compression {
        "none" => out.extend_from_slice(data),
        // One byte past the declared size is enough to see a lie.
        "bz2" => {
            out.reserve_exact(size as usize);
            bzip2::read::BzDecoder::new(data)
                .take(declared + 1)
                .read_to_end(out)
                .map_err(bad)?;
        }
        "lz4" => {
            out.reserve_exact(size as usize);
            lz4::Decoder::new(data)
                .map_err(bad)?
                .take(declared + 1)
                .read_to_end(out)
                .map_err(bad)?;
        }
        other => return Err(ChunkError::UnknownCompression(other.to_owned())),
    }
    if out.len() as u64 != declared {
        return Err(ChunkError::SizeMismatch {
            declared,
            actual: out.len() as u64,
        });
    }
    Ok(())
}

/// Decompresses as much of a cut-off chunk's `data` as its bytes allow
/// (at most `cap`, and at most the declared `size`).
pub(crate) fn decompress_partial(compression: &str, data: &[u8], size: u32, cap: u64) -> Vec<u8> {
    let limit = cap.min(u64::from(size));
    let mut out = Vec::new();
    match compression {
        "none" => out.extend_from_slice(&data[..(data.len() as u64).min(limit) as usize]),
        "bz2" => read_until_error(bzip2::read::BzDecoder::new(data).take(limit), &mut out),
        "lz4" => {
            if let Ok(d) = lz4::Decoder::new(data) {
                read_until_error(d.take(limit), &mut out);
            }
        }
        _ => {}
    }
    out
}

/// Reads into `out` until the end or the first error, keeping what came.
fn read_until_error(mut r: impl Read, out: &mut Vec<u8>) {
    let mut buf = [0u8; 16 * 1024];
    while let Ok(n @ 1..) = r.read(&mut buf) {
        out.extend_from_slice(&buf[..n]);
    }
}

/// A message inside a decompressed chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct MessageRef {
    pub log_time: u64,
    pub conn: u32,
    /// Byte range of the serialized message in the chunk's records.
    pub start: usize,
    pub end: usize,
}

/// Walks the records of a decompressed chunk: message data records go to
/// `messages` (cleared first, then sorted by log time, stably), the others
/// (connection records) to `other` with their header fields and data.
/// Returns `Err` with the offset where the framing broke (a record cut
/// short, malformed header fields, a message data record without its
/// connection or time); what came before is kept.
pub(crate) fn index_chunk(
    records: &[u8],
    messages: &mut Vec<MessageRef>,
    mut other: impl FnMut(u8, &Fields<'_>, &[u8]),
) -> Result<(), usize> {
    messages.clear();
    let mut pos = 0;
    let result = loop {
        if pos == records.len() {
            break Ok(());
        }
        let Some(f) = frame(records, pos) else {
            break Err(pos);
        };
        let Some(fields) = Fields::parse(f.header) else {
            break Err(pos);
        };
        match fields.op() {
            Some(op::MESSAGE_DATA) => {
                let Some(m) = parse_message_data(&fields) else {
                    break Err(pos);
                };
                messages.push(MessageRef {
                    log_time: m.time_ns,
                    conn: m.conn,
                    start: f.data_start,
                    end: f.end,
                });
            }
            Some(code) => other(code, &fields, f.data(records)),
            None => break Err(pos),
        }
        pos = f.end;
    };
    if !messages.is_sorted_by_key(|m| m.log_time) {
        messages.sort_by_key(|m| m.log_time);
    }
    result
}

/// How many whole message data records `records` starts with.
pub(crate) fn count_messages(records: &[u8]) -> u64 {
    let mut pos = 0;
    let mut n = 0;
    while let Some(f) = frame(records, pos) {
        let Some(fields) = Fields::parse(f.header) else {
            break;
        };
        if fields.op() == Some(op::MESSAGE_DATA) {
            n += 1;
        }
        pos = f.end;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros1::records::tests::{connection, message};

    fn records() -> Vec<u8> {
        let mut r = connection(1, "/a", "std_msgs/String", "string data\n");
        r.extend(message(1, 30, b"c"));
        r.extend(message(2, 10, b"a"));
        r.extend(message(1, 20, b"bb"));
        r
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

    #[test]
    fn every_compression_decompresses_and_messages_come_in_log_time_order() {
        let recs = records();
        for compression in ["none", "bz2", "lz4"] {
            let data = compress(compression, &recs);
            let mut out = Vec::new();
            decompress(compression, &data, recs.len() as u32, 1 << 20, &mut out).unwrap();
            assert_eq!(out, recs, "{compression}");
            let mut msgs = Vec::new();
            let mut others = Vec::new();
            index_chunk(&out, &mut msgs, |code, f, _| {
                others.push((code, f.str("topic").unwrap().to_owned()))
            })
            .unwrap();
            let got: Vec<_> = msgs
                .iter()
                .map(|m| (m.log_time, m.conn, &out[m.start..m.end]))
                .collect();
            assert_eq!(
                got,
                [(10, 2, &b"a"[..]), (20, 1, &b"bb"[..]), (30, 1, &b"c"[..])]
            );
            assert_eq!(others, [(op::CONNECTION, "/a".to_owned())]);
            assert_eq!(count_messages(&out), 3);
        }
    }

    #[test]
    fn size_lies_bombs_and_unknown_compressions_are_errors() {
        let recs = records();
        let n = recs.len() as u32;
        let mut out = Vec::new();
        for compression in ["none", "bz2", "lz4"] {
            let data = compress(compression, &recs);
            for size in [n - 1, n + 1] {
                assert!(
                    matches!(
                        decompress(compression, &data, size, 1 << 20, &mut out),
                        Err(ChunkError::SizeMismatch { .. })
                    ),
                    "{compression} declared {size}"
                );
            }
            assert_eq!(
                decompress(compression, &data, n, 10, &mut out),
                Err(ChunkError::TooLarge {
                    declared: n.into(),
                    cap: 10
                })
            );
        }
        // 16 MiB of zeros in a few KiB, declared small: never inflated
        // past the declaration.
        let bomb_bz2 = compress("bz2", &vec![0; 16 << 20]);
        assert!(bomb_bz2.len() < 10_000, "{}", bomb_bz2.len());
        let bomb_lz4 = compress("lz4", &vec![0; 16 << 20]);
        assert!(bomb_lz4.len() < 100_000, "{}", bomb_lz4.len());
        for (c, bomb) in [("bz2", &bomb_bz2), ("lz4", &bomb_lz4)] {
            let e = decompress(c, bomb, 4096, 1 << 20, &mut out).unwrap_err();
            assert_eq!(
                e,
                ChunkError::SizeMismatch {
                    declared: 4096,
                    actual: 4097
                }
            );
            assert!(out.capacity() < 1 << 20, "{c}: {}", out.capacity());
            // Declared as what it is: over the cap, refused before inflating.
            assert!(matches!(
                decompress(c, bomb, 16 << 20, 4 << 20, &mut out),
                Err(ChunkError::TooLarge { .. })
            ));
            assert!(decompress_partial(c, bomb, u32::MAX, 4096).len() <= 4096);
        }
        assert!(matches!(
            decompress("zstd", &recs, n, 1 << 20, &mut out),
            Err(ChunkError::UnknownCompression(_))
        ));
        let mut garbage = compress("bz2", &recs);
        garbage[20] ^= 0x55;
        assert!(decompress("bz2", &garbage, n, 1 << 20, &mut out).is_err());
        assert!(decompress("lz4", b"not lz4 at all", n, 1 << 20, &mut out).is_err());
    }

    #[test]
    fn a_cut_off_chunk_yields_the_messages_its_bytes_hold() {
        let mut recs = Vec::new();
        let mut x = 12345u32;
        for t in 0..3000 {
            // Incompressible payloads, so that a cut loses messages.
            let data: Vec<u8> = (0..40)
                .map(|_| {
                    x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                    (x >> 16) as u8
                })
                .collect();
            recs.extend(message(1, t, &data));
        }
        for compression in ["none", "lz4"] {
            let data = compress(compression, &recs);
            let whole = decompress_partial(compression, &data, recs.len() as u32, 1 << 30);
            assert_eq!(count_messages(&whole), 3000, "{compression}");
            let half = decompress_partial(compression, &data[..data.len() / 2], u32::MAX, 1 << 30);
            let n = count_messages(&half);
            assert!(n > 0 && n < 3000, "{compression}: {n}");
        }
        // bzip2 gives nothing of a block it has not read whole.
        let data = compress("bz2", &recs);
        let half = decompress_partial("bz2", &data[..data.len() / 2], u32::MAX, 1 << 30);
        assert!(count_messages(&half) < 3000);
    }

    #[test]
    fn broken_framing_keeps_what_came_before() {
        let mut recs = records();
        let good = recs.len();
        recs.extend_from_slice(&[0xff, 0xff, 0xff, 0x7f, 1, 2, 3]);
        let mut msgs = Vec::new();
        assert_eq!(index_chunk(&recs, &mut msgs, |_, _, _| {}), Err(good));
        assert_eq!(msgs.len(), 3);
        // A message data record without its time.
        let mut recs = records();
        recs.extend(crate::ros1::records::tests::record(
            &[("op", &[op::MESSAGE_DATA]), ("conn", &1u32.to_le_bytes())],
            b"x",
        ));
        assert_eq!(index_chunk(&recs, &mut msgs, |_, _, _| {}), Err(good));
        // Whole, though malformed: a record a loss counts.
        assert_eq!(count_messages(&recs), 4);
    }
}
