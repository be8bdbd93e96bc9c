//! meshwatch-ingest: recordings in, decoded log-schema records out; and the
//! writers the simulator and the tests record logs with.
//!
//! It knows the formats (MCAP, rosbag2, CDR, ros2msg/ros2idl; ROS 1 bags,
//! their serialization and ros1msg, read only) and the log schema
//! (`meshwatch_analyze::Broadcast` and the other schema types); it knows
//! nothing of detectors or Rerun. The format cores are sans-io: the CDR
//! codec encodes into a `Vec<u8>` and decodes from `&[u8]` ([`RosMessage`]),
//! the definition parsers take text ([`parse_schema`]), [`decode_value`]
//! decodes any message from its definition ([`decode_ros1_value`] a ROS 1
//! one), the MCAP framing parses and
//! decompresses records; the file readers and writers wrap them.
//!
//! Main types:
//! - [`LogWriter`] writes a recording in a [`Format`] (MCAP, rosbag2 with
//!   sqlite3 or MCAP storage): messages of any [`RosMessage`], metadata maps.
//! - [`open`] / [`open_with`] read one (an `.mcap`, a rosbag2 directory with
//!   or without `metadata.yaml`, a `.db3` alone, a file-compressed
//!   `.mcap.zstd` / `.db3.zstd`; bags compressed per message too; a ROS 1
//!   `.bag` of format 2.0, uncompressed or with bz2 or lz4 chunks),
//!   [`open_many`] several merged by log time, each a path or a
//!   [`LogSource`] (`NAME=PATH`: a robot's own recording, its `/odom`,
//!   `/received`, `/status` read under `/NAME/`): a [`LogReader`] gives the
//!   metadata, the topics, and [`Record`]s (`topic`, `log_time_ns`,
//!   [`Message`]) through its iterator or, reusing one record's allocations,
//!   [`LogReader::next_into`]. Messages it cannot decode are counted in
//!   [`LogReader::skipped`], what it cannot read at all in
//!   [`LogReader::losses`]; [`LogReader::accounting`] adds them up against
//!   what the file declares. [`LogReader::inputs`] gives every input file's
//!   size and SHA-256, hashed as it was read.
//! - [`OpenOptions`]: a user's `.msg` directories (`--msg-path`), dynamic
//!   decoding of types outside the log schema into [`Value`]s, the
//!   decompression caps (chunks, held chunks, whole files), hashing.
//! - [`RosMessage`] is CDR encode / `decode_into` for `Broadcast`,
//!   `Odometry`, `PoseStamped` and `Status`: the typed fast path.
//! - [`MsgRegistry`] holds message definitions: bundled, a user's, and what a
//!   recording embeds.
//! - [`describe`] summarises recordings for `meshwatch info` ([`Info`],
//!   [`render`]) from what they say of themselves (an MCAP summary, a bag's
//!   `metadata.yaml`), each figure with its source, or by reading every
//!   message ([`describe_opts`], [`DescribeOptions::scan`]).
//! - [`AtomicFile`] writes an output whole or not at all (a temporary file,
//!   renamed): reports, tables, `.rrd` files and plots.
//!
//! Module map (private; the API is re-exported here): `bundled` (the
//! definition texts of the schema types, [`schema_text`]), `definition` (what a
//! definition parses into; `ros2msg` and `ros2idl`, the two parsers, and
//! `ros1msg`, ros2msg's ROS 1 dialect),
//! `registry` (resolution of nested types), `cdr` (the wire format),
//! `message` (the schema types on the wire), `dynamic` (value trees),
//! `mcap_records` (sans-io MCAP framing) with `mcap_read` (the reader's
//! front, over `summary`, the summary section, and `stream`, the data
//! section's chunks merged by log time) and `mcap_write`, `rosbag2` (bag
//! directories, sqlite3 and MCAP storage: `read`, the bag reader, over
//! `open`, how a bag's storage files are found, `storage`, one storage file,
//! and `stream`, their records in turn; `compression`: rosbag2's
//! per-message and per-file zstd), `reindex` (bag directories
//! without `metadata.yaml`), `ros1` (ROS 1 bags: `records`, the sans-io
//! framing, `chunk`, chunks decompressed and indexed, `read`, the reader's
//! front over `stream`, its chunks loaded and merged; `decode`, the ROS 1
//! serialization into value trees); the reading front `read` over `detect` (what a
//! file is, from its first bytes), `source` (`NAME=PATH`), `record` (what it
//! yields), `decoder` (one channel's payloads), `accounting` (the counts of
//! messages read, and written), `hash` (the inputs' SHA-256, as read),
//! `merge` (several recordings as one) and `options`; the writing front
//! `write`; `format` and `error`, which both fronts share; `info` over
//! `summary_info` (what a recording says of itself); `atomic`, the one way
//! an output file is written (whole or not at all), for every crate.
//!
//! Everything written is a pure function of the calls made: no clock is read.
//!
//! ```no_run
//! use meshwatch_analyze::Broadcast;
//! use meshwatch_ingest::{open, Format, LogWriter, Message};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut log = LogWriter::create("run.mcap", Format::Mcap)?;
//! let b = Broadcast { sender: "robot4".into(), receiver: "robot7".into(), ..Default::default() };
//! log.write("/robot7/received", 100_000_000, &b)?;
//! log.finish()?;
//!
//! let mut reader = open("run.mcap")?;
//! for record in &mut reader {
//!     if let Message::Broadcast(b) = record?.message {
//!         println!("{} heard {}", b.receiver, b.sender);
//!     }
//! }
//! assert!(reader.skipped().is_empty());
//! assert!(reader.accounting().balances());
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

mod accounting;
mod atomic;
mod bundled;
mod cdr;
mod decoder;
mod definition;
mod detect;
mod dynamic;
mod error;
mod format;
mod hash;
mod id_map;
mod info;
mod mapping;
mod mcap_read;
mod mcap_records;
mod mcap_write;
mod merge;
mod message;
mod options;
mod read;
mod record;
mod registry;
mod reindex;
mod ros1;
mod rosbag2;
mod source;
mod summary_info;
mod write;

pub use accounting::{Accounting, Loss, Skipped, TopicCount, TopicInfo, Warning, WriteSummary};
pub use atomic::{write_atomically, AtomicFile, AtomicWriteError};
pub use bundled::{schema_text, SchemaTextError};
pub use cdr::CdrError;
pub use definition::{
    parse_idl, parse_msg, parse_msg_schema, parse_schema, ArrayKind, BaseType, Constant, DefError,
    Field, FieldType, MsgSpec, Primitive,
};
pub use dynamic::{decode_value, decoded_budget, Value};
pub use error::{McapFailure, ReadError, SqliteError, WriteError};
pub use format::Format;
pub use hash::InputFile;
pub use id_map::{IdHasher, IdMap};
pub use info::{
    describe, describe_opts, describe_with, render, DescribeOptions, FileInfo, Info, Sources,
    TopicSummary,
};
pub use message::RosMessage;
pub use options::{
    OpenOptions, DEFAULT_MAX_CHUNK_BYTES, DEFAULT_MAX_DECOMPRESSED_FILE_BYTES,
    DEFAULT_MAX_HELD_CHUNK_BYTES,
};
pub use read::{open, open_many, open_with, LogReader};
pub use record::{KnownType, Message, Record};
pub use registry::{DefinitionSource, FieldKind, LayoutField, MsgLayout, MsgRegistry};
pub use ros1::decode_ros1_value;
pub use source::{
    is_robot_name, is_unnamespaced_schema_topic, suggested_robot_name, AsLogSource, LogSource,
    SourceError, UNNAMESPACED_SCHEMA_LEAVES,
};
pub use write::LogWriter;
