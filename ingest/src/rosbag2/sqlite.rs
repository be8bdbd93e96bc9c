//! rosbag2's sqlite3 storage: the tables as Humble to Jazzy lay them out.
//!
//! Writing uses schema version 4 (Jazzy: `schema`, `metadata`, `topics` with
//! `type_description_hash`, `message_definitions`, `messages`), in one
//! transaction. Reading opens the file read-only and pages through `messages`
//! in timestamp order (keyed on `(timestamp, id)`, which the timestamp index
//! serves), so memory stays bounded. It needs only what every layout from
//! Foxy to Jazzy has (`topics(id, name, type, serialization_format)`,
//! `messages(id, topic_id, timestamp, data)`) and uses the `schema`,
//! `metadata` and `message_definitions` tables when they are there.
//!
//! A file shorter than its header declares (a recorder that died, a copy
//! cut short) is read in rowid order, the order rows were written in, up
//! to the first page that is gone: the timestamp index may have lost pages
//! the rows it points at still have. A sqlite error while paging ends the
//! file's rows; the rows before it are handed out first.

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use rusqlite::{params, Connection, OpenFlags, OptionalExtension};

use super::compression::TempFile;

use crate::bundled;
use crate::error::WriteError;

const SCHEMA: &str = "
CREATE TABLE schema(
  schema_version INTEGER PRIMARY KEY,
  ros_distro TEXT NOT NULL
);
CREATE TABLE metadata(
  id INTEGER PRIMARY KEY,
  metadata_version INTEGER NOT NULL,
  metadata TEXT NOT NULL
);
CREATE TABLE topics(
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL,
  type TEXT NOT NULL,
  serialization_format TEXT NOT NULL,
  offered_qos_profiles TEXT NOT NULL,
  type_description_hash TEXT NOT NULL
);
CREATE TABLE message_definitions(
  id INTEGER PRIMARY KEY,
  topic_type TEXT NOT NULL,
  encoding TEXT NOT NULL,
  encoded_message_definition TEXT NOT NULL,
  type_description_hash TEXT NOT NULL
);
CREATE TABLE messages(
  id INTEGER PRIMARY KEY,
  topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL,
  data BLOB NOT NULL
);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
";

/// Writes one `.db3`.
pub(crate) struct SqliteWriter {
    conn: Connection,
    topic_ids: HashMap<String, i64>,
    defined: Vec<&'static str>,
}

impl SqliteWriter {
    pub(crate) fn create(path: &Path, distro: &str) -> Result<Self, WriteError> {
        let conn = Connection::open(path)?;
        conn.execute_batch(SCHEMA)?;
        conn.execute(
            "INSERT INTO schema(schema_version, ros_distro) VALUES (4, ?1)",
            params![distro],
        )?;
        conn.execute_batch("BEGIN")?;
        Ok(SqliteWriter {
            conn,
            topic_ids: HashMap::new(),
            defined: Vec::new(),
        })
    }

    pub(crate) fn write(
        &mut self,
        topic: &str,
        type_name: &'static str,
        timestamp: i64,
        payload: &[u8],
    ) -> Result<(), WriteError> {
        let topic_id = match self.topic_ids.get(topic) {
            Some(&id) => id,
            None => {
                if !self.defined.contains(&type_name) {
                    let text = bundled::schema_text(type_name)?;
                    self.conn.execute(
                        "INSERT INTO message_definitions(topic_type, encoding, \
                         encoded_message_definition, type_description_hash) \
                         VALUES (?1, 'ros2msg', ?2, '')",
                        params![type_name, text],
                    )?;
                    self.defined.push(type_name);
                }
                self.conn.execute(
                    "INSERT INTO topics(name, type, serialization_format, \
                     offered_qos_profiles, type_description_hash) \
                     VALUES (?1, ?2, 'cdr', '', '')",
                    params![topic, type_name],
                )?;
                let id = self.conn.last_insert_rowid();
                self.topic_ids.insert(topic.to_owned(), id);
                id
            }
        };
        self.conn
            .prepare_cached("INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)")?
            .execute(params![topic_id, timestamp, payload])?;
        Ok(())
    }

    /// Stores the bag's metadata text (as the `metadata` table holds it) and commits.
    pub(crate) fn finish(
        self,
        metadata_version: u32,
        metadata_yaml: &str,
    ) -> Result<(), WriteError> {
        self.conn.execute(
            "INSERT INTO metadata(metadata_version, metadata) VALUES (?1, ?2)",
            params![metadata_version, metadata_yaml],
        )?;
        self.conn.execute_batch("COMMIT")?;
        self.conn.close().map_err(|(_, e)| e)?;
        Ok(())
    }
}

/// One topic as a `.db3` declares it.
#[derive(Clone, Debug)]
pub(crate) struct SqliteTopic {
    pub(crate) id: i64,
    pub(crate) name: String,
    pub(crate) type_name: String,
    pub(crate) serialization_format: String,
    /// Rows of the topic; `None` when they could not be counted (a damaged
    /// file) or were not asked for.
    pub(crate) count: Option<u64>,
}

/// One stored message.
pub(crate) struct SqliteRow {
    pub(crate) topic_id: i64,
    pub(crate) timestamp: i64,
    pub(crate) data: Vec<u8>,
}

/// Reads one `.db3`, read-only, in timestamp order.
pub(crate) struct SqliteReader {
    conn: Connection,
    /// Key of the last row handed out: (timestamp, id).
    after: Option<(i64, i64)>,
    page: VecDeque<SqliteRow>,
    exhausted: bool,
    /// Why the file is shorter than its header says, when it is.
    cut: Option<String>,
    /// The error that ended paging, handed out after the rows before it.
    failed: Option<rusqlite::Error>,
    /// The temporary copy read instead of a file with a pending `-wal`,
    /// removed with the reader (after the connection: fields drop in order).
    _copy: Option<TempFile>,
}

/// The `file:` URI of `path` opened immutable (nothing written beside it),
/// its bytes outside the URI's unreserved set percent-encoded.
fn immutable_uri(path: &Path) -> String {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut uri = String::from("file:");
    for &b in absolute.as_os_str().as_encoded_bytes() {
        if b.is_ascii_alphanumeric() || b"/-_.~".contains(&b) {
            uri.push(b as char);
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri.push_str("?immutable=1");
    uri
}

/// Whether a `.db3` is shorter than its header declares: the page size
/// (bytes 16-17, big-endian, 1 meaning 65536) times the page count (bytes
/// 28-31, valid when bytes 92-95 equal the change counter at 24-27).
pub(crate) fn cut_off(path: &Path) -> Option<String> {
    use std::io::Read;
    let mut file = std::fs::File::open(path).ok()?;
    let size = file.metadata().ok()?.len();
    let mut h = [0u8; 100];
    if file.read_exact(&mut h).is_err() {
        return Some(format!(
            "file cut off at byte {size}, inside the 100-byte sqlite3 header"
        ));
    }
    let be32 = |at: usize| u32::from_be_bytes(h[at..at + 4].try_into().expect("4 bytes"));
    let page_size = match u16::from_be_bytes([h[16], h[17]]) {
        1 => 65536,
        n => u64::from(n),
    };
    if page_size < 512 {
        return None;
    }
    let pages = u64::from(be32(28));
    let declared = if be32(92) == be32(24) && pages > 0 {
        pages * page_size
    } else {
        size.div_ceil(page_size) * page_size
    };
    (size < declared).then(|| {
        format!(
            "file cut off at byte {size}: its sqlite3 header declares {declared} bytes ({} pages of {page_size})",
            declared / page_size
        )
    })
}

const PAGE: i64 = 1024;

impl SqliteReader {
    /// Opens a `.db3` for reading without writing anything beside it: a
    /// recording is evidence, maybe on read-only media. sqlite opens even a
    /// read-only connection of a WAL-mode database (rosbag2's Galactic and
    /// later) by creating `-shm` and `-wal` files beside it; opened
    /// `immutable` it reads the file alone and writes nothing. A non-empty
    /// `-wal` beside it holds committed messages not yet in the file (a
    /// recorder that stopped before a checkpoint): then the two are read
    /// from a temporary copy, so that none of them is lost.
    pub(crate) fn open(path: &Path) -> Result<Self, rusqlite::Error> {
        let mut wal = path.as_os_str().to_owned();
        wal.push("-wal");
        let wal = std::path::PathBuf::from(wal);
        let pending = std::fs::metadata(&wal).is_ok_and(|m| m.len() > 0);
        let read_only = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let (conn, copy) = if pending {
            let copy = TempFile::copy_with_wal(path, &wal).map_err(|e| {
                rusqlite::Error::SqliteFailure(
                    rusqlite::ffi::Error::new(rusqlite::ffi::SQLITE_CANTOPEN),
                    Some(format!(
                        "copying it with its write-ahead log {} to a temporary directory: {e}",
                        wal.display()
                    )),
                )
            })?;
            (
                Connection::open_with_flags(copy.path(), read_only)?,
                Some(copy),
            )
        } else {
            let uri = immutable_uri(path);
            let flags = read_only | OpenFlags::SQLITE_OPEN_URI;
            (Connection::open_with_flags(uri, flags)?, None)
        };
        let cut = cut_off(path);
        if cut.is_some() {
            // sqlite refuses a file shorter than its header declares unless
            // the schema is "writable": then it takes the file's own length,
            // and a page past the cut is an error only when it is reached.
            // (The connection stays read-only.)
            conn.execute_batch("PRAGMA writable_schema = ON")?;
        }
        Ok(SqliteReader {
            conn,
            _copy: copy,
            after: None,
            page: VecDeque::new(),
            exhausted: false,
            cut,
            failed: None,
        })
    }

    /// Why the file is shorter than its header declares, if it is.
    pub(crate) fn cut(&self) -> Option<&str> {
        self.cut.as_deref()
    }

    fn has_column(&self, table: &str, column: &str) -> Result<bool, rusqlite::Error> {
        let mut stmt = self.conn.prepare(&format!("PRAGMA table_info({table})"))?;
        let names = stmt.query_map([], |row| row.get::<_, String>(1))?;
        for name in names {
            if name? == column {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The topics with their message counts (a scan of `messages`; `0`
    /// without `with_counts`), by id.
    pub(crate) fn topics(&self, with_counts: bool) -> Result<Vec<SqliteTopic>, rusqlite::Error> {
        let sql = if with_counts {
            "SELECT topics.id, name, type, serialization_format, count(messages.id) \
             FROM topics LEFT JOIN messages ON topics.id = messages.topic_id \
             GROUP BY topics.id ORDER BY topics.id"
        } else {
            "SELECT id, name, type, serialization_format, 0 FROM topics ORDER BY id"
        };
        let mut stmt = self.conn.prepare(sql)?;
        let rows = stmt.query_map([], |row| {
            Ok(SqliteTopic {
                id: row.get(0)?,
                name: row.get(1)?,
                type_name: row.get(2)?,
                serialization_format: row.get(3)?,
                count: with_counts
                    .then(|| row.get::<_, i64>(4))
                    .transpose()?
                    .map(|n| n as u64),
            })
        })?;
        rows.collect()
    }

    /// [`SqliteReader::topics`] with counts, or without them when counting
    /// fails (a damaged `messages` table: the topics may still be there).
    pub(crate) fn topics_counted_if_possible(&self) -> Result<Vec<SqliteTopic>, rusqlite::Error> {
        if self.cut.is_none() {
            if let Ok(topics) = self.topics(true) {
                return Ok(topics);
            }
        }
        self.topics(false)
    }

    /// The bag metadata YAML that Iron and later store in the file, if any.
    pub(crate) fn stored_metadata(&self) -> Result<Option<String>, rusqlite::Error> {
        if !self.has_column("metadata", "metadata")? {
            return Ok(None);
        }
        self.conn
            .query_row(
                "SELECT metadata FROM metadata ORDER BY id DESC LIMIT 1",
                [],
                |row| row.get(0),
            )
            .optional()
    }

    fn has_table(&self, table: &str) -> Result<bool, rusqlite::Error> {
        self.conn
            .query_row(
                "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = ?1",
                params![table],
                |row| row.get::<_, i64>(0),
            )
            .map(|n| n > 0)
    }

    /// The `ros_distro` of the `schema` table (Humble on), if any.
    pub(crate) fn distro(&self) -> Result<Option<String>, rusqlite::Error> {
        if !self.has_column("schema", "ros_distro")? {
            return Ok(None);
        }
        self.conn
            .query_row(
                "SELECT ros_distro FROM schema ORDER BY schema_version DESC LIMIT 1",
                [],
                |row| row.get(0),
            )
            .optional()
    }

    /// The `message_definitions` table (Iron on): type name to encoding and
    /// text. Empty for older bags.
    pub(crate) fn definitions(&self) -> Result<HashMap<String, (String, String)>, rusqlite::Error> {
        if !self.has_table("message_definitions")? {
            return Ok(HashMap::new());
        }
        let mut stmt = self.conn.prepare(
            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions",
        )?;
        let rows = stmt.query_map([], |row| {
            Ok((row.get::<_, String>(0)?, (row.get(1)?, row.get(2)?)))
        })?;
        rows.collect()
    }

    /// The rows of `messages` (sqlite counts them on its smallest index,
    /// `timestamp_idx` where it exists, not through the payloads).
    pub(crate) fn count_rows(&self) -> Result<u64, rusqlite::Error> {
        if self.cut.is_some() {
            // The index may have lost pages the rows still have.
            return Err(rusqlite::Error::InvalidQuery);
        }
        self.conn
            .query_row("SELECT count(*) FROM messages", [], |row| {
                row.get::<_, i64>(0)
            })
            .map(|n| n as u64)
    }

    /// The least and the greatest `timestamp` of `messages` (an index
    /// lookup where `timestamp_idx` exists); `None` when it is empty.
    pub(crate) fn time_bounds(&self) -> Result<Option<(i64, i64)>, rusqlite::Error> {
        // Two queries: sqlite answers a lone min() or max() from the index,
        // both in one by scanning (0.15 s against 0.01 s on 690 000 rows).
        let one = |sql| {
            self.conn
                .query_row(sql, [], |row| row.get::<_, Option<i64>>(0))
        };
        Ok(one("SELECT min(timestamp) FROM messages")?
            .zip(one("SELECT max(timestamp) FROM messages")?))
    }

    /// The first 4 bytes of the first stored payload, when there is one:
    /// enough to tell a zstd frame from CDR.
    pub(crate) fn first_payload_head(&self) -> Result<Option<Vec<u8>>, rusqlite::Error> {
        self.conn
            .query_row(
                "SELECT substr(data, 1, 4) FROM messages ORDER BY id LIMIT 1",
                [],
                |row| row.get::<_, Vec<u8>>(0),
            )
            .optional()
    }

    /// The next message in (timestamp, id) order (rowid order in a cut
    /// file). An error comes after the rows read before it, and ends them.
    pub(crate) fn next_row(&mut self) -> Result<Option<SqliteRow>, rusqlite::Error> {
        if self.page.is_empty() && !self.exhausted {
            if let Err(e) = self.fill_page() {
                self.exhausted = true;
                self.failed = Some(e);
            }
        }
        match self.page.pop_front() {
            Some(row) => Ok(Some(row)),
            None => self.failed.take().map_or(Ok(None), Err),
        }
    }

    fn fill_page(&mut self) -> Result<(), rusqlite::Error> {
        let (ts, id) = self.after.unwrap_or((i64::MIN, i64::MIN));
        let sql = if self.cut.is_some() {
            "SELECT id, topic_id, timestamp, data FROM messages \
             WHERE id > ?2 AND ?1 = ?1 ORDER BY id LIMIT ?3"
        } else {
            "SELECT id, topic_id, timestamp, data FROM messages \
             WHERE (timestamp, id) > (?1, ?2) \
             ORDER BY timestamp, id LIMIT ?3"
        };
        let mut stmt = self.conn.prepare_cached(sql)?;
        let mut rows = stmt.query(params![ts, id, PAGE])?;
        let mut fetched = 0;
        while let Some(row) = rows.next()? {
            let id: i64 = row.get(0)?;
            let timestamp: i64 = row.get(2)?;
            self.page.push_back(SqliteRow {
                topic_id: row.get(1)?,
                timestamp,
                data: row.get(3)?,
            });
            self.after = Some((timestamp, id));
            fetched += 1;
        }
        if fetched < PAGE {
            self.exhausted = true;
        }
        Ok(())
    }
}
