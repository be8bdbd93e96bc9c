//! How recordings are opened ([`OpenOptions`]), and what every channel
//! decoder of one open shares ([`DecodeContext`]).

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use meshwatch_analyze::TopicMapping;

use crate::error::ReadError;
use crate::hash::InputHash;
use crate::mapping::Latest;
use crate::registry::MsgRegistry;

/// How recordings are opened.
#[derive(Clone, Debug)]
pub struct OpenOptions {
    /// Directories of a user's `.msg` files ([`MsgRegistry::add_dir`]).
    pub msg_paths: Vec<PathBuf>,
    /// Decode types outside the log schema into [`Message::Value`](crate::Message::Value) (off:
    /// they pass as [`Message::Other`](crate::Message::Other) without decoding).
    pub decode_other: bool,
    /// The largest decompressed MCAP chunk accepted, in bytes; a larger one
    /// is skipped as a loss. Also the largest schema, channel, metadata or
    /// unchunked message record (a summary section may take this or
    /// [`DEFAULT_MAX_CHUNK_BYTES`], the larger).
    pub max_chunk_bytes: u64,
    /// The most bytes of decompressed MCAP chunks held at once. Chunks that
    /// overlap in log time are merged, so all of them are held; past this
    /// cap the reader hands out what it holds before it loads the next
    /// chunk, and warns with the count of messages that came out of
    /// log-time order. At least one chunk is always held.
    pub max_held_chunk_bytes: u64,
    /// The most bytes a file-compressed bag (`.db3.zstd`, `.mcap.zstd`)
    /// may decompress to, all its files together, in temporary files
    /// (removed when the reader is dropped); past it the open fails.
    pub max_decompressed_file_bytes: u64,
    /// Hash every input file (SHA-256) while it is read, for
    /// [`LogReader::inputs`](crate::LogReader::inputs). On by default.
    pub hash_inputs: bool,
    /// A team's own types read as the log schema (the mission's
    /// `[[topics]]`): a channel the first matching mapping reads yields
    /// records on its schema topic (`/tb3_1/received`), one per element of
    /// a sliced array.
    pub mappings: Vec<TopicMapping>,
}

/// 4 GiB of temporary files for a file-compressed bag: an hour of a
/// 30-robot fleet log is 1.2 GB; a zstd bomb cannot fill a disk.
pub const DEFAULT_MAX_DECOMPRESSED_FILE_BYTES: u64 = 4 << 30;

/// 64 MiB: far above any recorder's chunk size (rosbag2 and Foxglove write
/// a few MiB), low enough that a hostile file cannot exhaust memory.
pub const DEFAULT_MAX_CHUNK_BYTES: u64 = 64 << 20;

/// 128 MiB: two chunks at the cap, or dozens of a recorder's that overlap.
pub const DEFAULT_MAX_HELD_CHUNK_BYTES: u64 = 128 << 20;

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions {
            msg_paths: Vec::new(),
            decode_other: false,
            max_chunk_bytes: DEFAULT_MAX_CHUNK_BYTES,
            max_held_chunk_bytes: DEFAULT_MAX_HELD_CHUNK_BYTES,
            max_decompressed_file_bytes: DEFAULT_MAX_DECOMPRESSED_FILE_BYTES,
            hash_inputs: true,
            mappings: Vec::new(),
        }
    }
}

/// What every channel decoder of one open needs.
#[derive(Debug)]
pub(crate) struct DecodeContext {
    pub(crate) registry: MsgRegistry,
    pub(crate) decode_other: bool,
    pub(crate) max_chunk_bytes: u64,
    pub(crate) max_held_chunk_bytes: u64,
    pub(crate) max_decompressed_file_bytes: u64,
    pub(crate) hash_inputs: bool,
    pub(crate) mappings: Arc<[TopicMapping]>,
    /// The latest message of each topic a mapping's paths read besides
    /// the mapped one.
    pub(crate) latest: Arc<Latest>,
    /// The robot un-namespaced schema topics are exposed under
    /// ([`LogSource`](crate::LogSource)).
    pub(crate) robot: Option<String>,
}

impl DecodeContext {
    /// This context for a recording assigned to `robot`.
    pub(crate) fn with_robot(&self, robot: &str) -> Self {
        DecodeContext {
            registry: self.registry.clone(),
            robot: Some(robot.to_owned()),
            mappings: self.mappings.clone(),
            latest: self.latest.clone(),
            ..*self
        }
    }

    /// The name a topic of the recording is exposed under.
    pub(crate) fn exposed_topic<'a>(&self, topic: &'a str) -> Cow<'a, str> {
        crate::source::exposed_topic(self.robot.as_deref(), topic)
    }

    /// The hash record of an input, when inputs are hashed.
    pub(crate) fn input_hash(&self, path: &Path, role: &str) -> Option<InputHash> {
        self.hash_inputs.then(|| InputHash::new(path, role))
    }
}

impl OpenOptions {
    /// The bundled definitions with every `msg_paths` directory added.
    pub fn registry(&self) -> Result<MsgRegistry, ReadError> {
        let mut registry = MsgRegistry::bundled();
        for dir in &self.msg_paths {
            registry
                .add_dir(dir)
                .map_err(|source| ReadError::Definition {
                    path: dir.clone(),
                    source,
                })?;
        }
        Ok(registry)
    }

    pub(crate) fn context(&self) -> Result<Arc<DecodeContext>, ReadError> {
        Ok(Arc::new(DecodeContext {
            registry: self.registry()?,
            decode_other: self.decode_other,
            max_chunk_bytes: self.max_chunk_bytes,
            max_held_chunk_bytes: self.max_held_chunk_bytes,
            max_decompressed_file_bytes: self.max_decompressed_file_bytes,
            hash_inputs: self.hash_inputs,
            mappings: self.mappings.clone().into(),
            latest: Arc::default(),
            robot: None,
        }))
    }
}
