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

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use rusqlite::{params, Connection, OpenFlags, OptionalExtension};

use crate::msgdef;
use crate::write::WriteError;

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
                    let text = msgdef::schema_text(type_name)?;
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
    pub(crate) count: u64,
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
}

const PAGE: i64 = 1024;

impl SqliteReader {
    pub(crate) fn open(path: &Path) -> Result<Self, rusqlite::Error> {
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        Ok(SqliteReader {
            conn,
            after: None,
            page: VecDeque::new(),
            exhausted: false,
        })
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
                count: row.get::<_, i64>(4)? as u64,
            })
        })?;
        rows.collect()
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

    /// The next message in (timestamp, id) order.
    pub(crate) fn next_row(&mut self) -> Result<Option<SqliteRow>, rusqlite::Error> {
        if self.page.is_empty() && !self.exhausted {
            self.fill_page()?;
        }
        Ok(self.page.pop_front())
    }

    fn fill_page(&mut self) -> Result<(), rusqlite::Error> {
        let (ts, id) = self.after.unwrap_or((i64::MIN, i64::MIN));
        let mut stmt = self.conn.prepare_cached(
            "SELECT id, topic_id, timestamp, data FROM messages \
             WHERE (timestamp, id) > (?1, ?2) \
             ORDER BY timestamp, id LIMIT ?3",
        )?;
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
