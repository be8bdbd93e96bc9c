//! meshwatch-ingest: recordings in, decoded log-schema records out; and the
//! writers the simulator and the tests record logs with.
//!
//! It knows the formats (MCAP, rosbag2, CDR, ros2msg/ros2idl) and the log
//! schema of DESIGN.md (`meshwatch_analyze::schema`); it knows nothing of
//! detectors or Rerun. The format cores are sans-io: [`cdr`] encodes into a
//! `Vec<u8>` and decodes from `&[u8]`, [`definition`] parses definition text,
//! [`dynamic`] decodes any message from its definition, [`mcap_records`]
//! parses and decompresses MCAP records; the file readers and writers wrap
//! them.
//!
//! Main types:
//! - [`LogWriter`] writes a recording in a [`Format`] (MCAP, rosbag2 with
//!   sqlite3 or MCAP storage): messages of any [`RosMessage`], metadata maps.
//! - [`open`] / [`open_with`] read one (an `.mcap`, a rosbag2 directory, a
//!   `.db3` alone), [`open_many`] several merged by log time: a
//!   [`LogReader`] gives the metadata, the topics, and [`Record`]s
//!   (`topic`, `log_time_ns`, [`Message`]) through its iterator or, reusing
//!   one record's allocations, [`LogReader::next_into`]. Messages it cannot
//!   decode are counted in [`LogReader::skipped`], what it cannot read at
//!   all in [`LogReader::losses`]; [`LogReader::accounting`] adds them up
//!   against what the file declares.
//! - [`OpenOptions`]: a user's `.msg` directories (`--msg-path`), dynamic
//!   decoding of types outside the log schema into [`dynamic::Value`]s, the
//!   decompressed chunk cap.
//! - [`RosMessage`] is CDR encode / `decode_into` for `Broadcast`,
//!   `Odometry`, `PoseStamped` and `Status`: the typed fast path.
//! - [`MsgRegistry`] holds message definitions: bundled, a user's, and what a
//!   recording embeds.
//! - [`describe`] summarises recordings for `meshwatch info` ([`Info`],
//!   [`render`]).
//!
//! Module map: [`msgdef`] (bundled ros2msg texts, schema text),
//! [`definition`] (ros2msg and ros2idl parsers), [`registry`] (resolution of
//! nested types), [`cdr`] (wire format), [`message`] (the schema types on the
//! wire), [`dynamic`] (value trees), [`mcap_write`] / [`mcap_records`] /
//! [`mcap_read`] (MCAP), [`rosbag2`] (bag directories, sqlite3 and MCAP
//! storage), [`mod@write`] / [`mod@read`] (the fronts), [`info`].
//! Everything written is a pure function of the calls made: no clock is read.
//!
//! ```no_run
//! use meshwatch_analyze::schema::Broadcast;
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

pub mod cdr;
pub mod definition;
pub mod dynamic;
pub mod info;
pub mod mcap_read;
pub mod mcap_records;
pub mod mcap_write;
pub mod message;
pub mod msgdef;
pub mod read;
pub mod registry;
pub mod rosbag2;
pub mod write;

pub use info::{describe, describe_with, render, Info};
pub use message::RosMessage;
pub use read::{
    open, open_many, open_with, Accounting, KnownType, LogReader, Loss, Message, OpenOptions,
    ReadError, Record, Skipped, TopicInfo, Warning, DEFAULT_MAX_CHUNK_BYTES,
    DEFAULT_MAX_HELD_CHUNK_BYTES,
};
pub use registry::{DefinitionSource, MsgRegistry};
pub use write::{Format, LogWriter, TopicCount, WriteError, WriteSummary};
