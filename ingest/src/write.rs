//! [`LogWriter`]: one front for every format a recording is written in.
//!
//! The simulator and the tests write logs through it; the format is chosen at
//! `create` and nothing else in the calling code changes.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::accounting::WriteSummary;
use crate::error::WriteError;
use crate::format::Format;
use crate::mcap_write::McapLogWriter;
use crate::message::RosMessage;
use crate::rosbag2::Rosbag2Writer;

enum Backend {
    Mcap(Box<McapLogWriter<BufWriter<File>>>),
    Rosbag2(Box<Rosbag2Writer>),
}

/// Writes one recording in one [`Format`].
///
/// ```no_run
/// use meshwatch_ingest::{Format, LogWriter};
/// use meshwatch_analyze::Broadcast;
/// # fn main() -> Result<(), meshwatch_ingest::WriteError> {
/// let mut log = LogWriter::create("run.mcap", Format::Mcap)?;
/// log.write("/robot7/received", 1_000_000_000, &Broadcast::default())?;
/// log.write_metadata("mission", &Default::default())?;
/// log.finish()?;
/// # Ok(()) }
/// ```
pub struct LogWriter {
    backend: Backend,
    path: PathBuf,
}

impl LogWriter {
    /// Creates `path`: a file for [`Format::Mcap`] (replaced if it exists), a
    /// new directory for the rosbag2 formats (which must not exist yet, as
    /// `ros2 bag record` insists). [`Format::Ros1Bag`] is refused
    /// ([`WriteError::UnsupportedFormat`]): ROS 1 bags are only read.
    pub fn create(path: impl AsRef<Path>, format: Format) -> Result<Self, WriteError> {
        let path = path.as_ref().to_owned();
        let backend = match format {
            Format::Mcap => {
                let file = File::create(&path).map_err(|e| WriteError::io(&path, e))?;
                Backend::Mcap(Box::new(McapLogWriter::new(BufWriter::new(file))?))
            }
            Format::Rosbag2Sqlite3 | Format::Rosbag2Mcap => {
                Backend::Rosbag2(Box::new(Rosbag2Writer::create(&path, format)?))
            }
            Format::Ros1Bag => {
                return Err(WriteError::UnsupportedFormat {
                    path,
                    format: format.name(),
                })
            }
        };
        Ok(LogWriter { backend, path })
    }

    /// Writes `msg` on `topic` at `log_time_ns` (ns since the epoch of the run).
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        msg: &M,
    ) -> Result<(), WriteError> {
        match &mut self.backend {
            Backend::Mcap(w) => w.write(topic, log_time_ns, msg),
            Backend::Rosbag2(w) => w.write(topic, log_time_ns, msg),
        }
    }

    /// Stores a named string map: an MCAP metadata record, or an entry of
    /// `custom_data` in a rosbag2 `metadata.yaml`.
    pub fn write_metadata(
        &mut self,
        name: &str,
        map: &BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        match &mut self.backend {
            Backend::Mcap(w) => w.write_metadata(name, map),
            Backend::Rosbag2(w) => w.write_metadata(name, map),
        }
    }

    /// Completes the recording (summary, indexes, `metadata.yaml`).
    pub fn finish(self) -> Result<WriteSummary, WriteError> {
        match self.backend {
            Backend::Mcap(w) => {
                let (summary, sink) = w.finish()?;
                let file = sink
                    .into_inner()
                    .map_err(|e| WriteError::io(&self.path, e.into_error()))?;
                file.sync_all().map_err(|e| WriteError::io(&self.path, e))?;
                Ok(summary)
            }
            Backend::Rosbag2(w) => w.finish(),
        }
    }
}
