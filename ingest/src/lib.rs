//! meshwatch-ingest: recordings in, decoded log-schema records out; and the
//! writers the simulator and the tests record logs with.
//!
//! It knows the formats (MCAP, rosbag2, CDR, ros2msg) and the log schema of
//! DESIGN.md (`meshwatch_analyze::schema`); it knows nothing of detectors or
//! Rerun. The format cores are sans-io: [`cdr`] encodes into a `Vec<u8>` and
//! decodes from `&[u8]`, [`msgdef`] holds the ros2msg definition texts; the
//! file readers and writers wrap them.
//!
//! Main types:
//! - [`LogWriter`] writes a recording in a [`Format`] (MCAP, rosbag2 with
//!   sqlite3 or MCAP storage): messages of any [`RosMessage`], metadata maps.
//! - [`open`] reads one (an `.mcap`, a rosbag2 directory, a `.db3` alone): a
//!   [`LogReader`] gives the metadata, the topics, and iterates [`Record`]s
//!   (`topic`, `log_time_ns`, [`Message`]) in log-time order; messages it
//!   cannot decode are counted in [`LogReader::skipped`], never yielded.
//! - [`RosMessage`] is CDR encode / `decode_into` for `Broadcast`,
//!   `Odometry`, `PoseStamped` and `Status`.
//!
//! Module map: [`msgdef`] (bundled ros2msg texts, schema text), [`cdr`]
//! (wire format), [`message`] (the schema types on the wire), [`mcap_write`] /
//! [`mcap_read`] (MCAP through the `mcap` crate), [`rosbag2`] (bag
//! directories, sqlite3 and MCAP storage), [`mod@write`] / [`mod@read`] (the fronts).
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
//! # Ok(()) }
//! ```

pub mod cdr;
pub mod mcap_read;
pub mod mcap_write;
pub mod message;
pub mod msgdef;
pub mod read;
pub mod rosbag2;
pub mod write;

pub use message::RosMessage;
pub use read::{open, KnownType, LogReader, Message, ReadError, Record, Skipped, TopicInfo};
pub use write::{Format, LogWriter, TopicCount, WriteError, WriteSummary};
