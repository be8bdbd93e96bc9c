//! How recordings are opened ([`OpenOptions`]), and what every channel
//! decoder of one open shares ([`DecodeContext`]).

use std::path::PathBuf;
use std::sync::Arc;

use crate::error::ReadError;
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
}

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
        }))
    }
}
