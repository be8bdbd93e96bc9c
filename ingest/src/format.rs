//! The forms a recording comes in: what a reader found and what a writer
//! writes.

/// The forms a recording comes in. Every one but [`Format::Ros1Bag`] is
/// also written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// A single `.mcap` file, zstd chunks.
    Mcap,
    /// A rosbag2 directory: `metadata.yaml` and one `.db3` (sqlite3 storage).
    Rosbag2Sqlite3,
    /// A rosbag2 directory: `metadata.yaml` and one `.mcap` (MCAP storage).
    Rosbag2Mcap,
    /// A ROS 1 bag (`.bag`, format 2.0): read, not written.
    Ros1Bag,
}

impl Format {
    /// The names the CLI uses: `mcap`, `rosbag2-sqlite3`, `rosbag2-mcap`,
    /// and `ros1-bag` for what is only read.
    pub fn name(self) -> &'static str {
        match self {
            Format::Mcap => "mcap",
            Format::Rosbag2Sqlite3 => "rosbag2-sqlite3",
            Format::Rosbag2Mcap => "rosbag2-mcap",
            Format::Ros1Bag => "ros1-bag",
        }
    }
}

/// The formats written: `ros1-bag` is refused with what to use instead.
impl std::str::FromStr for Format {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mcap" => Ok(Format::Mcap),
            "rosbag2-sqlite3" => Ok(Format::Rosbag2Sqlite3),
            "rosbag2-mcap" => Ok(Format::Rosbag2Mcap),
            "ros1-bag" => Err(
                "ros1-bag is read, not written (write mcap, rosbag2-sqlite3 or rosbag2-mcap)"
                    .into(),
            ),
            _ => Err(format!(
                "unknown format {s:?} (expected mcap, rosbag2-sqlite3 or rosbag2-mcap)"
            )),
        }
    }
}
