//! The forms a recording comes in: what a reader found and what a writer
//! writes.

/// The forms a recording is written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// A single `.mcap` file, zstd chunks.
    Mcap,
    /// A rosbag2 directory: `metadata.yaml` and one `.db3` (sqlite3 storage).
    Rosbag2Sqlite3,
    /// A rosbag2 directory: `metadata.yaml` and one `.mcap` (MCAP storage).
    Rosbag2Mcap,
}

impl Format {
    /// The names the CLI uses: `mcap`, `rosbag2-sqlite3`, `rosbag2-mcap`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Mcap => "mcap",
            Format::Rosbag2Sqlite3 => "rosbag2-sqlite3",
            Format::Rosbag2Mcap => "rosbag2-mcap",
        }
    }
}

impl std::str::FromStr for Format {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mcap" => Ok(Format::Mcap),
            "rosbag2-sqlite3" => Ok(Format::Rosbag2Sqlite3),
            "rosbag2-mcap" => Ok(Format::Rosbag2Mcap),
            _ => Err(format!(
                "unknown format {s:?} (expected mcap, rosbag2-sqlite3 or rosbag2-mcap)"
            )),
        }
    }
}
