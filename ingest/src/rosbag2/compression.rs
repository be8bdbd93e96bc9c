//! rosbag2's compression, as Foxy and later write it (zstd is the only
//! compressor rosbag2 ships):
//!
//! - `compression_mode: message`: every stored payload (each `.db3` row,
//!   each MCAP message) is one zstd frame holding the CDR payload. Read by
//!   `PayloadCodec`: a payload that starts with the zstd magic
//!   `28 B5 2F FD` is decompressed before it is decoded, whatever the
//!   metadata says (valid CDR always starts with byte `0x00`, so the two
//!   cannot be confused). Foxy and Galactic `.db3` files say nothing of
//!   their compression (only their `metadata.yaml` does), so a `.db3` given
//!   alone is sniffed, and read decompressed with a warning. A frame is
//!   decompressed only when its channel is decoded (a type outside the log
//!   schema passes undecoded, compressed or not), into a buffer of at most
//!   the per-message cap ([`crate::OpenOptions::max_chunk_bytes`]): a frame
//!   that declares or reaches more is skipped with that reason.
//! - `compression_mode: file`: every storage file is one zstd frame
//!   (`x.db3.zstd`, `x.mcap.zstd`). `decompress_file` decompresses it to
//!   a **temporary file** (in [`std::env::temp_dir`], removed when the
//!   reader is dropped; never next to the input, which rosbag2 does), of at
//!   most [`crate::OpenOptions::max_decompressed_file_bytes`] in all for one
//!   open. sqlite needs a file, and the MCAP reader seeks, so memory was not
//!   an option for either. A decompressed `.db3` in WAL mode (header bytes
//!   18-19 `02 02`, as rosbag2 leaves them) is switched to rollback mode
//!   (`01 01`) in the temporary copy, so that sqlite opens it read-only
//!   without a `-shm` beside it; the frame holds no `-wal`, so nothing is
//!   lost by it.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::accounting::SkipCounter;
use crate::decoder::ChannelDecoder;
use crate::error::ReadError;
use crate::hash::HashingReader;
use crate::mcap_records::zstd_into_capacity;
use crate::record::Record;

/// The four bytes every zstd frame starts with.
pub(crate) const ZSTD_MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];

/// Whether `data` starts like a zstd frame (a CDR payload starts with 0x00).
pub(crate) fn is_zstd_frame(data: &[u8]) -> bool {
    data.starts_with(&ZSTD_MAGIC)
}

/// Why one zstd frame could not be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum FrameError {
    #[error("zstd frame declares {declared} bytes decompressed, more than the cap of {cap}")]
    TooLarge { declared: u64, cap: u64 },
    #[error("zstd frame decompresses to more than the cap of {cap} bytes")]
    GrowsPastCap { cap: u64 },
    #[error("zstd frame does not decompress: {0}")]
    Bad(String),
    #[error("zstd frame decompresses to {actual} bytes, but declares {declared}")]
    SizeMismatch { declared: u64, actual: u64 },
}

impl FrameError {
    /// Without the numbers, so that equal failures group.
    pub(crate) fn reason(&self) -> String {
        match self {
            FrameError::TooLarge { .. } | FrameError::GrowsPastCap { .. } => {
                "zstd frame larger than the decompression cap".into()
            }
            FrameError::Bad(_) => "zstd frame does not decompress".into(),
            FrameError::SizeMismatch { .. } => {
                "zstd frame size differs from its declared size".into()
            }
        }
    }
}

/// Decompresses one zstd frame into `out` (cleared first), at most `cap`
/// bytes. A frame that declares its size (rosbag2's always do) is
/// decompressed into exactly that much room; one that does not is
/// streamed, stopping one byte past the cap.
pub(crate) fn decompress_frame(data: &[u8], cap: u64, out: &mut Vec<u8>) -> Result<(), FrameError> {
    out.clear();
    let declared = zstd::zstd_safe::get_frame_content_size(data)
        .map_err(|_| FrameError::Bad("invalid frame header".into()))?;
    match declared {
        Some(n) if n > cap => Err(FrameError::TooLarge { declared: n, cap }),
        Some(n) => {
            out.reserve_exact(n as usize);
            zstd_into_capacity(data, out).map_err(|e| FrameError::Bad(e.to_string()))?;
            if out.len() as u64 != n {
                return Err(FrameError::SizeMismatch {
                    declared: n,
                    actual: out.len() as u64,
                });
            }
            Ok(())
        }
        None => {
            let decoder = zstd::stream::read::Decoder::with_buffer(data)
                .map_err(|e| FrameError::Bad(e.to_string()))?;
            decoder
                .take(cap.saturating_add(1))
                .read_to_end(out)
                .map_err(|e| FrameError::Bad(e.to_string()))?;
            if out.len() as u64 > cap {
                out.clear();
                return Err(FrameError::GrowsPastCap { cap });
            }
            Ok(())
        }
    }
}

/// Per-message decompression for one storage file's payloads.
#[derive(Debug)]
pub(crate) struct PayloadCodec {
    /// The metadata says the payloads are compressed per message.
    declared: bool,
    cap: u64,
    buf: Vec<u8>,
    /// Payloads that were zstd frames.
    pub(crate) frames: u64,
    /// Payloads that were not, although `declared`.
    pub(crate) plain: u64,
}

impl PayloadCodec {
    pub(crate) fn new(declared: bool, cap: u64) -> Self {
        PayloadCodec {
            declared,
            cap,
            buf: Vec::new(),
            frames: 0,
            plain: 0,
        }
    }

    /// Decodes one payload through `chan` (see [`ChannelDecoder::decode_into`]),
    /// decompressing it first when it is a zstd frame and `chan` reads
    /// payloads; a frame that cannot be decompressed is counted as skipped.
    pub(crate) fn decode_into(
        &mut self,
        chan: &ChannelDecoder,
        skipped: &mut SkipCounter,
        log_time_ns: u64,
        data: &[u8],
        record: &mut Record,
    ) -> bool {
        if !is_zstd_frame(data) {
            if self.declared {
                self.plain += 1;
            }
            return chan.decode_into(skipped, log_time_ns, data, record);
        }
        self.frames += 1;
        if !chan.reads_payload() {
            return chan.decode_into(skipped, log_time_ns, data, record);
        }
        match decompress_frame(data, self.cap, &mut self.buf) {
            Ok(()) => chan.decode_into(skipped, log_time_ns, &self.buf, record),
            Err(e) => {
                skipped.add(
                    chan.topic(),
                    chan.type_name(),
                    log_time_ns,
                    e.reason(),
                    e.to_string(),
                );
                false
            }
        }
    }

    /// Whether the metadata declares per-message compression.
    pub(crate) fn declared(&self) -> bool {
        self.declared
    }

    /// What to say of the file once its payloads were read: frames nothing
    /// declared (unless `sniffed`: said when the file was opened), or plain
    /// payloads where frames were declared.
    pub(crate) fn note(&self, sniffed: bool) -> Option<String> {
        if !self.declared && self.frames > 0 && !sniffed {
            Some(format!(
                "{} payloads are zstd frames (per-message compression) although nothing declares \
                 it: they were decompressed before decoding",
                self.frames
            ))
        } else if self.declared && self.plain > 0 {
            Some(format!(
                "the metadata says compression_mode message (zstd), but {} payloads are not zstd \
                 frames: they were read as they are",
                self.plain
            ))
        } else {
            None
        }
    }
}

/// A file meshwatch made and removes when dropped (with the `-journal`,
/// `-wal` and `-shm` siblings sqlite may leave beside a database).
#[derive(Debug)]
pub(crate) struct TempFile {
    path: PathBuf,
}

impl TempFile {
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// A copy of `src` in the system's temporary directory, named after it,
    /// with its write-ahead log `wal` beside the copy (`<copy>-wal`), so that
    /// sqlite reads both there and writes its index there, not beside `src`.
    pub(crate) fn copy_with_wal(src: &Path, wal: &Path) -> std::io::Result<TempFile> {
        let (temp, mut out) = TempFile::create(src)?;
        std::io::copy(&mut std::fs::File::open(src)?, &mut out)?;
        let mut to = temp.path.clone().into_os_string();
        to.push("-wal");
        std::fs::copy(wal, PathBuf::from(to))?;
        Ok(temp)
    }

    /// A new, empty file in the system's temporary directory, named after
    /// `like` (its file name kept, so its extension says what it is).
    fn create(like: &Path) -> std::io::Result<(TempFile, std::fs::File)> {
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let name = like
            .file_name()
            .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
        let dir = std::env::temp_dir();
        loop {
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let path = dir.join(format!("meshwatch-{}-{n}-{name}", std::process::id()));
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(file) => return Ok((TempFile { path }, file)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        for suffix in ["-journal", "-wal", "-shm"] {
            let mut p = self.path.clone().into_os_string();
            p.push(suffix);
            let _ = std::fs::remove_file(PathBuf::from(p));
        }
    }
}

/// `x.db3` for `x.db3.zstd` (the name rosbag2 gives it decompressed).
pub(crate) fn decompressed_name(path: &Path) -> PathBuf {
    let name = path.file_name().map(Path::new).unwrap_or(path);
    match name.extension() {
        Some(e) if e.eq_ignore_ascii_case("zstd") || e.eq_ignore_ascii_case("zst") => {
            name.with_extension("")
        }
        _ => name.to_owned(),
    }
}

/// A file-compressed storage file, decompressed.
#[derive(Debug)]
pub(crate) struct Decompressed {
    pub(crate) temp: TempFile,
    /// Bytes written to it.
    pub(crate) bytes: u64,
}

/// Decompresses the whole-file zstd frame at `src` into a temporary file
/// of at most `cap` bytes, feeding the compressed bytes to `hash` as they
/// are read (the one read of the input). `name` is the storage file's name
/// without `.zstd` (`x.db3`), for the temporary file's.
pub(crate) fn decompress_file(
    src: &Path,
    name: &Path,
    cap: u64,
    hash: Option<&crate::hash::InputHash>,
) -> Result<Decompressed, ReadError> {
    let io = |source| ReadError::Io {
        path: src.to_owned(),
        source,
    };
    let bad = |why: String| ReadError::Decompression {
        path: src.to_owned(),
        why,
    };
    let file = std::fs::File::open(src).map_err(io)?;
    let mut input = HashingReader::new(file, hash.cloned());
    // The frame header says the size when the writer knew it (rosbag2's
    // does): refuse before writing anything.
    let mut head = [0u8; 18];
    let n = read_up_to(&mut input, &mut head).map_err(io)?;
    let head = &head[..n];
    if !is_zstd_frame(head) {
        return Err(bad("not a zstd frame (no zstd magic at its start)".into()));
    }
    if let Ok(Some(declared)) = zstd::zstd_safe::get_frame_content_size(head) {
        if declared > cap {
            return Err(bad(format!(
                "it declares {declared} bytes decompressed, more than the cap of {cap} \
                 (OpenOptions::max_decompressed_file_bytes)"
            )));
        }
    }
    let (temp, mut out) = TempFile::create(name).map_err(|source| ReadError::Io {
        path: std::env::temp_dir(),
        source,
    })?;
    let temp_io = |source| ReadError::Io {
        path: temp.path().to_owned(),
        source,
    };
    let chained = std::io::Cursor::new(head.to_vec()).chain(&mut input);
    let decoder = zstd::stream::read::Decoder::new(chained).map_err(|e| bad(e.to_string()))?;
    let mut limited = decoder.take(cap.saturating_add(1));
    let mut buf = vec![0u8; 256 * 1024];
    let mut bytes: u64 = 0;
    let mut first = true;
    loop {
        let k = match limited.read(&mut buf) {
            Ok(0) => break,
            Ok(k) => k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(bad(format!("after {bytes} bytes: {e}"))),
        };
        bytes += k as u64;
        if bytes > cap {
            return Err(bad(format!(
                "it decompresses to more than the cap of {cap} bytes \
                 (OpenOptions::max_decompressed_file_bytes)"
            )));
        }
        let chunk = &mut buf[..k];
        if first && chunk.len() >= 20 && chunk.starts_with(b"SQLite format 3\0") {
            // WAL mode to rollback mode: see the module's documentation.
            if chunk[18] == 2 && chunk[19] == 2 {
                chunk[18] = 1;
                chunk[19] = 1;
            }
        }
        first = false;
        out.write_all(chunk).map_err(temp_io)?;
    }
    // Whatever follows the frames (nothing, normally) is hashed too.
    drop(limited);
    std::io::copy(&mut input, &mut std::io::sink()).map_err(io)?;
    input.finish();
    out.flush().map_err(temp_io)?;
    Ok(Decompressed { temp, bytes })
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_decompresses_within_the_cap_and_not_past_it() {
        let payload = [0u8, 1, 0, 0, 42, 42, 42, 42];
        let frame = zstd::bulk::compress(&payload, 3).unwrap();
        assert!(is_zstd_frame(&frame));
        let mut out = Vec::new();
        decompress_frame(&frame, 64, &mut out).unwrap();
        assert_eq!(out, payload);
        let e = decompress_frame(&frame, 4, &mut out).unwrap_err();
        assert_eq!(
            e,
            FrameError::TooLarge {
                declared: 8,
                cap: 4
            }
        );
    }

    #[test]
    fn a_bomb_without_a_declared_size_stops_at_the_cap() {
        // Streamed frames do not declare their size.
        let mut enc = zstd::stream::write::Encoder::new(Vec::new(), 19).unwrap();
        enc.include_contentsize(false).unwrap();
        enc.write_all(&vec![0u8; 1 << 20]).unwrap();
        let frame = enc.finish().unwrap();
        assert!(frame.len() < 1024, "{} bytes", frame.len());
        let mut out = Vec::new();
        let e = decompress_frame(&frame, 4096, &mut out).unwrap_err();
        assert_eq!(e, FrameError::GrowsPastCap { cap: 4096 });
        decompress_frame(&frame, 1 << 20, &mut out).unwrap();
        assert_eq!(out.len(), 1 << 20);
    }

    #[test]
    fn garbage_after_the_magic_is_a_bad_frame() {
        let mut out = Vec::new();
        let e = decompress_frame(&[0x28, 0xB5, 0x2F, 0xFD, 0xFF], 64, &mut out).unwrap_err();
        assert!(matches!(e, FrameError::Bad(_)), "{e:?}");
    }
}
