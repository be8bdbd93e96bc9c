//! One storage file of a bag, sqlite3 or MCAP: made ready to read
//! (decompressed first when the file is compressed whole), what it says of
//! itself when the bag is opened (topics, counts, distro, stored metadata,
//! undeclared per-message compression), and a `.db3`'s channels.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::accounting::{TopicInfo, Warning};
use crate::decoder::ChannelDecoder;
use crate::error::{ReadError, SqliteError};
use crate::hash::{InputFile, InputHash};
use crate::mcap_read::McapReader;
use crate::options::DecodeContext;
use crate::rosbag2::compression::{
    decompress_file, decompressed_name, is_zstd_frame, Decompressed, TempFile,
};
use crate::rosbag2::metadata::BagInfo;
use crate::rosbag2::sqlite::SqliteReader;

use super::{Compression, Rosbag2Reader};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum StorageKind {
    Sqlite3,
    Mcap,
}

/// One storage file of a bag.
pub(super) struct StorageFile {
    /// As listed or found: named in losses, warnings and inputs.
    pub(super) path: PathBuf,
    /// What is opened: `path`, or the decompressed copy of a `.zstd`.
    pub(super) open: PathBuf,
    /// Keeps a decompressed copy until the reader is dropped.
    _temp: Option<TempFile>,
    role: &'static str,
    /// Its hash record (complete already for a decompressed file).
    pub(super) hash: Option<InputHash>,
    /// A non-empty `-wal` beside a `.db3`: sqlite reads it too.
    pub(super) wal: Option<(PathBuf, Option<InputHash>)>,
}

impl StorageFile {
    pub(super) fn plain(path: &Path, storage: StorageKind, ctx: &DecodeContext) -> Self {
        let role = match storage {
            StorageKind::Sqlite3 => "sqlite3",
            StorageKind::Mcap => "mcap",
        };
        let wal = match storage {
            StorageKind::Sqlite3 => {
                let mut w = path.as_os_str().to_owned();
                w.push("-wal");
                let w = PathBuf::from(w);
                (std::fs::metadata(&w).is_ok_and(|m| m.len() > 0)).then(|| {
                    let h = ctx.input_hash(&w, "sqlite3-wal");
                    (w, h)
                })
            }
            StorageKind::Mcap => None,
        };
        StorageFile {
            path: path.to_owned(),
            open: path.to_owned(),
            _temp: None,
            role,
            hash: ctx.input_hash(path, role),
            wal,
        }
    }

    pub(super) fn decompressed(
        path: &Path,
        done: Decompressed,
        hash: Option<InputHash>,
        role: &'static str,
    ) -> Self {
        StorageFile {
            path: path.to_owned(),
            open: done.temp.path().to_owned(),
            _temp: Some(done.temp),
            role,
            hash,
            wal: None,
        }
    }

    pub(super) fn is_decompressed(&self) -> bool {
        self._temp.is_some()
    }

    pub(super) fn inputs(&self) -> Vec<InputFile> {
        let entry = |path: &Path, role: &str, hash: &Option<InputHash>| match hash {
            Some(h) => h.get(),
            None => InputFile {
                path: path.to_owned(),
                role: role.to_owned(),
                bytes: std::fs::metadata(path).map_or(0, |m| m.len()),
                sha256: None,
                error: None,
            },
        };
        let mut all = vec![entry(&self.path, self.role, &self.hash)];
        if let Some((w, h)) = &self.wal {
            all.push(entry(w, "sqlite3-wal", h));
        }
        all
    }
}

pub(super) fn sqlite_error(path: &Path) -> impl Fn(rusqlite::Error) -> ReadError + '_ {
    move |source| ReadError::Sqlite {
        path: path.to_owned(),
        source: SqliteError(source),
    }
}

/// What one storage file says of itself when it is opened.
pub(super) struct FileLook {
    /// With their counts when asked for (a `.db3`: a scan of its rows).
    pub(super) topics: Vec<TopicInfo>,
    /// Messages it holds, when they could be counted.
    pub(super) rows: Option<u64>,
    /// Where the per-topic counts came from, when asked for.
    pub(super) count_source: &'static str,
    pub(super) distro: Option<String>,
    /// The bag metadata it stores (sqlite `metadata` table, Iron on).
    pub(super) stored: Option<BagInfo>,
}

/// The channels of a `.db3` with its topics (counted when `with_counts` and
/// the file allows); definition problems go to `warnings`. `path` names the
/// file in what is reported.
pub(super) fn sqlite_channels(
    reader: &SqliteReader,
    path: &Path,
    ctx: &DecodeContext,
    with_counts: bool,
    warnings: &mut Vec<Warning>,
) -> Result<(HashMap<i64, ChannelDecoder>, Vec<TopicInfo>), ReadError> {
    let defs = match reader.definitions() {
        Ok(defs) => defs,
        Err(e) => {
            warnings.push(Warning {
                file: path.to_owned(),
                topic: None,
                message: format!(
                    "the message_definitions table is unreadable ({e}): bundled definitions are used"
                ),
            });
            HashMap::new()
        }
    };
    let listed = if with_counts {
        reader.topics_counted_if_possible()
    } else {
        reader.topics(false)
    };
    let mut channels = HashMap::new();
    let mut topics = Vec::new();
    for t in listed.map_err(sqlite_error(path))? {
        // rosbag2 keys a service's definition by the service type, not
        // the event type its topic carries.
        let def = defs.get(&t.type_name).or_else(|| {
            t.type_name
                .strip_suffix("_Event")
                .filter(|base| base.contains("/srv/"))
                .and_then(|base| defs.get(base))
        });
        let schema = def
            .filter(|(encoding, _)| !encoding.is_empty() && encoding != "unknown")
            .map(|(encoding, text)| (encoding.as_str(), text.as_bytes()));
        let chan = ChannelDecoder::new(&t.name, &t.type_name, &t.serialization_format, schema, ctx);
        if let Some(why) = chan.definition_error() {
            warnings.push(Warning {
                file: path.to_owned(),
                topic: Some(chan.topic().to_owned()),
                message: why.to_owned(),
            });
        }
        topics.push(chan.topic_info(t.count));
        channels.insert(t.id, chan);
    }
    Ok((channels, topics))
}

impl Rosbag2Reader {
    /// A storage file ready to be read: decompressed first when it is a
    /// file-compressed one (by its contents: a zstd frame).
    pub(super) fn prepare_file(&mut self, path: &Path) -> Result<StorageFile, ReadError> {
        let compressed = self.compression == Compression::File
            || crate::detect::sniff(path)? == crate::detect::FileKind::Zstd;
        if !compressed {
            return Ok(StorageFile::plain(path, self.storage, &self.ctx));
        }
        let role = match self.storage {
            StorageKind::Sqlite3 => "sqlite3 (zstd)",
            StorageKind::Mcap => "mcap (zstd)",
        };
        let hash = self.ctx.input_hash(path, role);
        let cap = self
            .ctx
            .max_decompressed_file_bytes
            .saturating_sub(self.decompressed_bytes);
        let done = decompress_file(path, &decompressed_name(path), cap, hash.as_ref()).map_err(
            |e| match e {
                ReadError::Decompression { path, why } if self.decompressed_bytes > 0 => {
                    ReadError::Decompression {
                        path,
                        why: format!(
                            "{why} (what is left of it after the bag's earlier files took {} bytes)",
                            self.decompressed_bytes
                        ),
                    }
                }
                e => e,
            },
        )?;
        self.decompressed_bytes += done.bytes;
        if self.compression == Compression::None {
            self.compression = Compression::File;
        }
        Ok(StorageFile::decompressed(path, done, hash, role))
    }

    /// Opens a storage file to see its topics (with their counts when
    /// `per_topic`: for a `.db3` a scan of its rows, which sqlite can count
    /// in all on an index), definitions and distro; sniffs a `.db3`'s
    /// payloads for undeclared compression.
    pub(super) fn look_at(
        &mut self,
        file: &StorageFile,
        per_topic: bool,
    ) -> Result<FileLook, ReadError> {
        match self.storage {
            StorageKind::Sqlite3 => {
                let r = SqliteReader::open(&file.open).map_err(sqlite_error(&file.path))?;
                // What a damaged file cannot say is left out, not an error.
                let stored = r
                    .stored_metadata()
                    .ok()
                    .flatten()
                    .and_then(|text| BagInfo::from_yaml_inner(&text).ok());
                let indexed_rows = r.count_rows().ok();
                // Per-topic counts from the file's own metadata (Iron on,
                // and meshwatch's), when its total is the rows sqlite
                // counts: no scan of the payloads.
                let stored_counts: Option<HashMap<String, u64>> = stored
                    .as_ref()
                    .filter(|i| {
                        per_topic
                            && Some(i.message_count) == indexed_rows
                            && i.topics_with_message_count
                                .iter()
                                .map(|t| t.message_count)
                                .sum::<u64>()
                                == i.message_count
                    })
                    .map(|i| {
                        i.topics_with_message_count
                            .iter()
                            .map(|t| {
                                let name =
                                    self.ctx.exposed_topic(&t.topic_metadata.name).into_owned();
                                (name, t.message_count)
                            })
                            .collect()
                    });
                let scan = per_topic && stored_counts.is_none();
                let (_, mut topics) =
                    sqlite_channels(&r, &file.path, &self.ctx, scan, &mut self.warnings)?;
                if let Some(counts) = &stored_counts {
                    for t in &mut topics {
                        t.message_count = Some(counts.get(&t.topic).copied().unwrap_or(0));
                    }
                }
                let rows = if scan {
                    topics.iter().map(|t| t.message_count).sum()
                } else {
                    indexed_rows
                };
                let distro = stored
                    .as_ref()
                    .and_then(|i| i.ros_distro.clone())
                    .filter(|d| !d.trim().is_empty())
                    .or_else(|| r.distro().ok().flatten().filter(|d| !d.trim().is_empty()));
                let declared_here = stored
                    .as_ref()
                    .is_some_and(|i| i.compression_mode.eq_ignore_ascii_case("message"));
                if self.compression != Compression::Message && !declared_here {
                    if let Ok(Some(head)) = r.first_payload_head() {
                        if is_zstd_frame(&head) {
                            self.sniffed.insert(file.path.clone());
                            self.warnings.push(Warning {
                                file: file.path.clone(),
                                topic: None,
                                message: "its payloads are zstd frames (rosbag2's per-message compression) although nothing declares it (Foxy and Galactic .db3 files do not; their metadata.yaml does): they are decompressed before decoding".into(),
                            });
                        }
                    }
                }
                Ok(FileLook {
                    topics,
                    rows,
                    count_source: if scan {
                        "sqlite3 messages table (counted)"
                    } else {
                        "sqlite3 metadata table (its total checked against the rows)"
                    },
                    distro,
                    stored,
                })
            }
            StorageKind::Mcap => {
                let r = McapReader::open_named(&file.open, &file.path, &self.ctx, None, None)?;
                Ok(FileLook {
                    rows: r.topics().iter().map(|t| t.message_count).sum(),
                    count_source: "MCAP summary (statistics)",
                    topics: r.topics().to_vec(),
                    distro: r.distro().map(str::to_owned),
                    stored: None,
                })
            }
        }
    }
}
