//! `--mission`, `--set` and `--profile`: the flags that say which mission a
//! log is replayed under and how, shared by `analyze`, `view`, `tune` and
//! `calibrate`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::Mission;
use meshwatch_analyze::Profile;

use crate::load::LogInfo;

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
    /// The text of `--mission`, when given.
    pub(crate) fn file_text(&self) -> Result<Option<String>> {
        self.mission
            .as_deref()
            .map(|p| std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display())))
            .transpose()
    }

    /// `--set`, then `extra` (a sweep's setting) after it.
    pub(crate) fn sets_with(&self, extra: &[(String, String)]) -> Vec<String> {
        let mut sets = self.sets.clone();
        sets.extend(extra.iter().map(|(k, v)| format!("{k}={v}")));
        sets
    }

    /// The detectors' numbers under the mission of `info`'s log, the mission
    /// file and `--set` (then `extra`).
    pub(crate) fn setup(
        &self,
        info: &LogInfo,
        extra: &[(String, String)],
    ) -> Result<DetectorSetup> {
        let text = self.file_text()?;
        let mission = Mission::layered(
            info.embedded_mission.as_deref(),
            text.as_deref(),
            &self.sets_with(extra),
        )
        .with_context(|| match &self.mission {
            Some(p) => format!(
                "mission (embedded in {}, then {}, then --set)",
                info.path,
                p.display()
            ),
            None => format!("mission (embedded in {}, then --set)", info.path),
        })?;
        Ok(DetectorSetup::new(&mission))
    }

    /// The profile to replay `info`'s log in.
    pub(crate) fn profile(&self, info: &LogInfo) -> Result<Profile> {
        info.profile(self.profile.as_deref())
    }
}
