//! `--mission`, `--set` and `--profile`: the flags that say which mission a
//! log is replayed under and how, shared by `analyze`, `view`, `tune` and
//! `calibrate`.

use std::path::PathBuf;

use meshwatch::{MissionFile, MissionOptions};

/// The mission in force: the log's, then `--mission`, then `--set`.
#[derive(clap::Args, Debug, Clone, Default)]
pub(crate) struct MissionArgs {
    /// A mission file (TOML) over the one each log embeds.
    #[arg(long)]
    pub(crate) mission: Option<PathBuf>,
    /// Override a mission key, e.g. --set detector.tau=4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) sets: Vec<String>,
    // The help is given as a string, not as this field's doc comment: its
    // `/<r>/` would be an HTML tag to rustdoc.
    #[arg(
        long,
        help = "Input profile: received or odometry (default: received when the log has /<r>/received topics)"
    )]
    pub(crate) profile: Option<String>,
}

impl MissionArgs {
    /// The flags as the library takes them (the file read when used).
    pub(crate) fn options(&self) -> MissionOptions {
        MissionOptions {
            file: self.mission.clone().map(MissionFile::Path),
            sets: self.sets.clone(),
            profile: self.profile.clone(),
        }
    }
}
