//! Provenance: the size and SHA-256 of every input file, hashed while it is
//! read, with no second pass over the bulk of it
//! ([`crate::LogReader::inputs`], complete once the reader is exhausted).
//!
//! How each kind of input is hashed:
//! - **MCAP** (alone or as rosbag2 storage): the reader reads through a
//!   `HashingFile`, which keeps a SHA-256 state and a *frontier*: bytes
//!   before it are hashed. A read that reaches past the frontier feeds the
//!   new bytes; a read that starts a little past it (a message index the
//!   reader skipped, the header record) first reads the gap, at most
//!   [`GAP_FILL_BYTES`], through the hash; a read far ahead (the footer and
//!   summary, read first; a metadata record at the end) is kept aside, up
//!   to [`PENDING_BYTES`] in all, and fed when the frontier reaches it. When
//!   the reader is done, what is left between the frontier and the end of
//!   the file (normally only the summary kept aside) is fed, reading from
//!   the file what was not kept. Chunks are read in file order in every
//!   recording meshwatch or rosbag2 writes, so every byte is read once;
//!   chunks read out of file order, skipped as damaged, or kept aside past
//!   the cap are read again at the end.
//! - **`.db3`** (read by sqlite through its own file handle, in B-tree
//!   order): one sequential read of the file on a thread of its own, started
//!   when the reader opens the file for its rows and joined when its rows
//!   end, concurrent with sqlite's reads (which the page cache then mostly
//!   serves). A non-empty `-wal` beside it is an input too, hashed the same
//!   way.
//! - **`.zstd`** (file compression): the compressed bytes, as the
//!   decompressor reads them (once, sequentially).
//! - **`metadata.yaml`**: read whole, hashed as read.
//!
//! The digest covers the bytes from the start of the file to the end it
//! had when its hashing finished; `bytes` is their count.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use sha2::{Digest, Sha256};

/// A forward gap the MCAP hasher reads through itself rather than keep
/// the bytes after it aside.
pub(crate) const GAP_FILL_BYTES: u64 = 4 << 20;

/// The most bytes an MCAP hasher keeps aside (read ahead of the frontier);
/// beyond this they are read again at the end.
pub(crate) const PENDING_BYTES: usize = 16 << 20;

/// One input file: what it is, its size and SHA-256.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct InputFile {
    /// As the reader opened it (a rosbag2 directory's files are under it).
    pub path: PathBuf,
    /// `mcap`, `sqlite3`, `sqlite3-wal`, `metadata.yaml`, or a storage
    /// kind with ` (zstd)` for a file-compressed one.
    pub role: String,
    /// Bytes hashed (the file's size once complete); before that, its
    /// size when opened.
    pub bytes: u64,
    /// Lower-case hex SHA-256 of all its bytes; `None` until the reader
    /// has read it all (or when hashing is off or reading it failed).
    pub sha256: Option<String>,
    /// Why it has no hash although it was read, when that is so.
    pub error: Option<String>,
}

/// The shared, growing record of one input's hash.
#[derive(Clone, Debug)]
pub(crate) struct InputHash(Arc<Mutex<InputFile>>);

impl InputHash {
    pub(crate) fn new(path: &Path, role: impl Into<String>) -> Self {
        let bytes = std::fs::metadata(path).map_or(0, |m| m.len());
        InputHash(Arc::new(Mutex::new(InputFile {
            path: path.to_owned(),
            role: role.into(),
            bytes,
            sha256: None,
            error: None,
        })))
    }

    pub(crate) fn get(&self) -> InputFile {
        self.0
            .lock()
            .map_or_else(|e| e.into_inner().clone(), |g| g.clone())
    }

    fn complete(&self, sha: Sha256, bytes: u64) {
        let digest = sha.finalize();
        let mut hex = String::with_capacity(64);
        for b in digest {
            use std::fmt::Write as _;
            let _ = write!(hex, "{b:02x}");
        }
        if let Ok(mut g) = self.0.lock() {
            g.bytes = bytes;
            g.sha256 = Some(hex);
        }
    }

    fn fail(&self, why: String) {
        if let Ok(mut g) = self.0.lock() {
            g.error = Some(why);
        }
    }

    /// Hashes bytes already read whole (a `metadata.yaml`).
    pub(crate) fn complete_with(&self, data: &[u8]) {
        let mut sha = Sha256::new();
        sha.update(data);
        self.complete(sha, data.len() as u64);
    }

    #[cfg(test)]
    pub(crate) fn is_complete(&self) -> bool {
        self.get().sha256.is_some()
    }
}

/// A sequential reader that hashes what passes through it.
pub(crate) struct HashingReader<R> {
    inner: R,
    state: Option<(InputHash, Sha256, u64)>,
}

impl<R: Read> HashingReader<R> {
    pub(crate) fn new(inner: R, hash: Option<InputHash>) -> Self {
        HashingReader {
            inner,
            state: hash.map(|h| (h, Sha256::new(), 0)),
        }
    }

    /// Records the digest of everything read so far.
    pub(crate) fn finish(&mut self) {
        if let Some((hash, sha, n)) = self.state.take() {
            hash.complete(sha, n);
        }
    }
}

impl<R: Read> Read for HashingReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        if let Some((_, sha, count)) = &mut self.state {
            sha.update(&buf[..n]);
            *count += n as u64;
        }
        Ok(n)
    }
}

/// Hashes `path` in one sequential read on a thread of its own; join the
/// handle to wait for it.
pub(crate) fn hash_on_thread(path: &Path, hash: InputHash) -> std::thread::JoinHandle<()> {
    let path = path.to_owned();
    std::thread::spawn(move || {
        let result = (|| {
            let mut file = File::open(&path)?;
            let mut sha = Sha256::new();
            let mut buf = vec![0u8; 1 << 20];
            let mut n = 0u64;
            loop {
                match file.read(&mut buf) {
                    Ok(0) => break,
                    Ok(k) => {
                        sha.update(&buf[..k]);
                        n += k as u64;
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(e),
                }
            }
            Ok((sha, n))
        })();
        match result {
            Ok((sha, n)) => hash.complete(sha, n),
            Err(e) => hash.fail(e.to_string()),
        }
    })
}

/// A file read with seeks, hashed in file order as it is read (see the
/// module documentation).
pub(crate) struct HashingFile {
    file: File,
    pos: u64,
    frontier: Option<Box<Frontier>>,
}

struct Frontier {
    hash: InputHash,
    sha: Sha256,
    /// Bytes `[0, at)` are hashed.
    at: u64,
    /// Bytes read ahead of `at`, by offset (never overlapping `at`... until
    /// it reaches them).
    pending: BTreeMap<u64, Vec<u8>>,
    pending_bytes: usize,
    failed: Option<String>,
}

impl HashingFile {
    pub(crate) fn new(file: File, hash: Option<InputHash>) -> Self {
        HashingFile {
            file,
            pos: 0,
            frontier: hash.map(|hash| {
                Box::new(Frontier {
                    hash,
                    sha: Sha256::new(),
                    at: 0,
                    pending: BTreeMap::new(),
                    pending_bytes: 0,
                    failed: None,
                })
            }),
        }
    }

    pub(crate) fn metadata(&self) -> std::io::Result<std::fs::Metadata> {
        self.file.metadata()
    }

    /// Feeds what is left up to the end of the file and records the digest.
    /// Idempotent; does nothing when not hashing.
    pub(crate) fn finish(&mut self) {
        let Some(mut f) = self.frontier.take() else {
            return;
        };
        if let Some(why) = f.failed.take() {
            f.hash.fail(why);
            return;
        }
        match f.fill_to(&mut self.file, u64::MAX) {
            Ok(()) => {
                let _ = self.file.seek(SeekFrom::Start(self.pos));
                f.hash.complete(f.sha, f.at);
            }
            Err(e) => f.hash.fail(e.to_string()),
        }
    }
}

impl Frontier {
    /// Takes in the bytes `data` read at `start`.
    fn saw(&mut self, file: &mut File, pos: u64, start: u64, data: &[u8]) {
        let end = start + data.len() as u64;
        if end <= self.at || data.is_empty() {
            return;
        }
        if start > self.at && start - self.at > GAP_FILL_BYTES {
            self.keep(start, data);
            return;
        }
        if start > self.at {
            let result = self
                .fill_to(file, start)
                .and_then(|()| file.seek(SeekFrom::Start(pos)).map(|_| ()));
            if let Err(e) = result {
                self.failed.get_or_insert(e.to_string());
                return;
            }
        }
        if self.at >= start && end > self.at {
            let skip = (self.at - start) as usize;
            self.sha.update(&data[skip..]);
            self.at = end;
        }
        self.drain();
    }

    fn keep(&mut self, start: u64, data: &[u8]) {
        if self.pending_bytes + data.len() > PENDING_BYTES {
            return; // read again at the end
        }
        // Extend a segment that ends where this one starts.
        if let Some((&k, seg)) = self.pending.range_mut(..start).next_back() {
            if k + seg.len() as u64 == start {
                seg.extend_from_slice(data);
                self.pending_bytes += data.len();
                return;
            }
        }
        self.pending_bytes += data.len();
        self.pending.insert(start, data.to_vec());
    }

    /// Feeds kept segments the frontier has reached.
    fn drain(&mut self) {
        while let Some((&k, _)) = self.pending.first_key_value() {
            if k > self.at {
                break;
            }
            let seg = self.pending.remove(&k).expect("first key");
            self.pending_bytes -= seg.len();
            let end = k + seg.len() as u64;
            if end > self.at {
                self.sha.update(&seg[(self.at - k) as usize..]);
                self.at = end;
            }
        }
    }

    /// Moves the frontier to `to` (or the end of the file), from kept
    /// segments where they cover and from the file elsewhere. Leaves the
    /// file's position anywhere.
    fn fill_to(&mut self, file: &mut File, to: u64) -> std::io::Result<()> {
        // Gaps are mostly small (the message indexes between chunks).
        let mut buf = vec![0u8; to.saturating_sub(self.at).clamp(1, 1 << 20) as usize];
        loop {
            self.drain();
            if self.at >= to {
                return Ok(());
            }
            let next_kept = self.pending.keys().next().copied().unwrap_or(u64::MAX);
            let want = (to.min(next_kept) - self.at).min(buf.len() as u64) as usize;
            file.seek(SeekFrom::Start(self.at))?;
            let k = loop {
                match file.read(&mut buf[..want]) {
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    other => break other?,
                }
            };
            if k == 0 {
                // End of the file: what was kept beyond it cannot be.
                self.pending.clear();
                self.pending_bytes = 0;
                return Ok(());
            }
            self.sha.update(&buf[..k]);
            self.at += k as u64;
        }
    }
}

impl Read for HashingFile {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let start = self.pos;
        let n = self.file.read(buf)?;
        self.pos += n as u64;
        if let Some(f) = &mut self.frontier {
            f.saw(&mut self.file, self.pos, start, &buf[..n]);
        }
        Ok(n)
    }
}

impl Seek for HashingFile {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let p = self.file.seek(to)?;
        self.pos = p;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn sha_hex(data: &[u8]) -> String {
        Sha256::digest(data)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    fn scratch(name: &str, data: &[u8]) -> PathBuf {
        let p = std::env::temp_dir().join(format!("meshwatch-hash-{}-{name}", std::process::id()));
        std::fs::File::create(&p).unwrap().write_all(data).unwrap();
        p
    }

    #[test]
    fn reads_in_any_order_hash_as_the_whole_file() {
        let data: Vec<u8> = (0..10_000_000u32).map(|i| (i * 7 % 251) as u8).collect();
        let path = scratch("order", &data);
        let expect = sha_hex(&data);
        // tail first, then a jump forward past the gap limit, then from the start
        let plans: &[&[(u64, usize)]] = &[
            &[
                (9_999_000, 1000),
                (0, 8),
                (100, 50),
                (6_000_000, 10),
                (10, 5_000_000),
            ],
            &[(0, 10_000_000)],
            &[(5_000_000, 100)],
            &[],
            &[(0, 3), (2, 10), (1_000_000, 20), (500, 4)],
        ];
        for plan in plans {
            let hash = InputHash::new(&path, "mcap");
            let mut f = HashingFile::new(File::open(&path).unwrap(), Some(hash.clone()));
            for &(at, len) in *plan {
                let mut buf = vec![0u8; len];
                f.seek(SeekFrom::Start(at)).unwrap();
                f.read_exact(&mut buf).unwrap();
                assert_eq!(buf, data[at as usize..at as usize + len]);
            }
            assert!(!hash.is_complete());
            f.finish();
            let got = hash.get();
            assert_eq!(got.sha256.as_deref(), Some(expect.as_str()), "{plan:?}");
            assert_eq!(got.bytes, data.len() as u64);
        }
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_thread_and_a_reader_hash_the_same() {
        let data = b"hello, provenance".repeat(1000);
        let path = scratch("thread", &data);
        let h = InputHash::new(&path, "sqlite3");
        hash_on_thread(&path, h.clone()).join().unwrap();
        assert_eq!(h.get().sha256.unwrap(), sha_hex(&data));
        let h2 = InputHash::new(&path, "mcap");
        let mut r = HashingReader::new(File::open(&path).unwrap(), Some(h2.clone()));
        std::io::copy(&mut r, &mut std::io::sink()).unwrap();
        r.finish();
        assert_eq!(h2.get().sha256.unwrap(), sha_hex(&data));
        std::fs::remove_file(&path).unwrap();
    }
}
