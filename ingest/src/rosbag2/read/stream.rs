//! A bag's records: its storage files read one after the other, each as
//! its storage reads (an MCAP through [`McapReader`], a `.db3` row by row,
//! hashed beside sqlite's reads); a `.db3` cut short or whose rows stop at
//! a sqlite error read up to the damage, what it held beyond a
//! [`crate::Loss`].

use std::collections::HashMap;
use std::path::PathBuf;
use std::thread::JoinHandle;

use crate::accounting::{Loss, Warning};
use crate::decoder::ChannelDecoder;
use crate::error::ReadError;
use crate::hash::hash_on_thread;
use crate::mcap_read::McapReader;
use crate::record::Record;
use crate::rosbag2::compression::PayloadCodec;
use crate::rosbag2::sqlite::SqliteReader;

use super::storage::{sqlite_channels, sqlite_error, StorageKind};
use super::{merge_bounds, Compression, Rosbag2Reader};

pub(super) struct SqliteSource {
    path: PathBuf,
    reader: SqliteReader,
    channels: HashMap<i64, ChannelDecoder>,
    /// Rows read so far.
    rows: u64,
    /// Rows the file should hold: its own count, else `metadata.yaml`'s.
    expected: Option<u64>,
    codec: PayloadCodec,
    /// Hashing the file (and its `-wal`) beside sqlite's reads.
    hashing: Vec<JoinHandle<()>>,
}

pub(super) enum FileSource {
    Sqlite(Box<SqliteSource>),
    Mcap(Box<McapReader>),
}

impl Rosbag2Reader {
    /// Drops the current file source, keeping its skip counts, losses,
    /// warnings and the log times it saw.
    fn close_current(&mut self) {
        if let Some(FileSource::Mcap(r)) = self.current.take() {
            self.skipped.absorb(r.skipped());
            self.losses.extend_from_slice(r.losses());
            self.warnings.extend(r.warnings());
            self.seen = merge_bounds(self.seen, r.seen_time_bounds());
        }
    }

    /// The rows of the current `.db3` ended, at its end or at `error`: a cut
    /// file or an error loses what the file held beyond the rows read.
    fn end_sqlite(&mut self, error: Option<rusqlite::Error>) {
        let Some(FileSource::Sqlite(src)) = self.current.take() else {
            return;
        };
        let SqliteSource {
            path,
            reader,
            rows,
            expected,
            codec,
            hashing,
            ..
        } = *src;
        for h in hashing {
            let _ = h.join();
        }
        if let Some(note) = codec.note(self.sniffed.contains(&path)) {
            self.warnings.push(Warning {
                file: path.clone(),
                topic: None,
                message: note,
            });
        }
        let mut why: Vec<String> = reader.cut().map(str::to_owned).into_iter().collect();
        if let Some(e) = error {
            why.push(format!("sqlite3 error after {rows} rows: {e}"));
        }
        if why.is_empty() {
            return;
        }
        let size = std::fs::metadata(&path).map_or(0, |m| m.len());
        self.losses.push(Loss {
            file: path.clone(),
            reason: format!("{}; {rows} rows read before it", why.join("; ")),
            messages: expected.map(|n| n.saturating_sub(rows)),
            at_least: false,
            bytes: if expected.is_some() { 0 } else { size },
        });
    }

    fn open_next_file(&mut self) -> Result<bool, ReadError> {
        self.close_current();
        let Some(file) = self.files.get(self.next_file) else {
            return Ok(false);
        };
        self.next_file += 1;
        let path = file.path.clone();
        self.skipped.set_file(&path);
        let declared = self.compression == Compression::Message;
        self.current = Some(match self.storage {
            StorageKind::Mcap => {
                // A decompressed copy's hash (of the compressed bytes) is done.
                let hash = (!file.is_decompressed())
                    .then(|| file.hash.clone())
                    .flatten();
                let mut r = McapReader::open_named(&file.open, &path, &self.ctx, hash, None)?;
                r.declare_message_compression(declared);
                FileSource::Mcap(Box::new(r))
            }
            StorageKind::Sqlite3 => {
                let reader = SqliteReader::open(&file.open).map_err(sqlite_error(&path))?;
                let mut hashing = Vec::new();
                if !file.is_decompressed() {
                    if let Some(h) = &file.hash {
                        hashing.push(hash_on_thread(&file.open, h.clone()));
                    }
                }
                if let Some((w, Some(h))) = &file.wal {
                    hashing.push(hash_on_thread(w, h.clone()));
                }
                // Definition warnings were gathered when the bag was opened.
                let (channels, _) =
                    sqlite_channels(&reader, &path, &self.ctx, false, &mut Vec::new())?;
                let expected = self.expected.get(&path).copied();
                FileSource::Sqlite(Box::new(SqliteSource {
                    path,
                    reader,
                    channels,
                    rows: 0,
                    expected,
                    codec: PayloadCodec::new(declared, self.ctx.max_chunk_bytes),
                    hashing,
                }))
            }
        });
        Ok(true)
    }

    fn next_record(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        loop {
            let Some(current) = &mut self.current else {
                match self.open_next_file() {
                    Ok(true) => continue,
                    Ok(false) => return None,
                    Err(e) => return Some(Err(e)),
                }
            };
            match current {
                FileSource::Mcap(r) => match r.next_into(record) {
                    Some(item) => return Some(item),
                    // Exhausted: the loop opens the next file.
                    None => self.close_current(),
                },
                FileSource::Sqlite(src) => match src.reader.next_row() {
                    Err(e) => self.end_sqlite(Some(e)),
                    Ok(None) => self.end_sqlite(None),
                    Ok(Some(row)) => {
                        src.rows += 1;
                        let log_time = u64::try_from(row.timestamp).unwrap_or(0);
                        self.seen = merge_bounds(self.seen, Some((log_time, log_time)));
                        let Some(chan) = src.channels.get(&row.topic_id) else {
                            self.skipped.add(
                                &format!("<topic id {}>", row.topic_id),
                                "",
                                log_time,
                                "message of an undeclared topic".into(),
                                format!("message of undeclared topic id {}", row.topic_id),
                            );
                            continue;
                        };
                        if src.codec.decode_into(
                            chan,
                            &mut self.skipped,
                            log_time,
                            &row.data,
                            record,
                        ) {
                            return Some(Ok(()));
                        }
                    }
                },
            }
        }
    }

    pub(crate) fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        if self.done {
            return None;
        }
        let item = self.next_record(record);
        if !matches!(item, Some(Ok(()))) {
            self.done = true;
        }
        item
    }
}
