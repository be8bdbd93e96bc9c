//! Which mission a log is replayed under, and in which input profile: the
//! mission the log embeds, then a mission file, then `KEY=VALUE` overrides
//! (`--set`), then a sweep's setting.

use std::path::PathBuf;

use anyhow::{Context, Result};
use meshwatch_analyze::{DetectorSetup, Mission, Profile, TopicMapping};

use crate::load::LogInfo;

/// A mission file (TOML) over the one each log embeds.
#[derive(Clone, Debug)]
pub enum MissionFile {
    /// Read from this path each time it is needed (as `--mission` is).
    Path(PathBuf),
    /// Already read: its text, and the name messages give it (e.g. the
    /// path it was read from on another machine).
    Text {
        /// The name messages give it.
        name: String,
        /// The TOML text.
        text: String,
    },
}

impl MissionFile {
    /// The file's text (`reading PATH: ...` when it cannot be read).
    pub fn text(&self) -> Result<String> {
        match self {
            MissionFile::Path(p) => {
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))
            }
            MissionFile::Text { text, .. } => Ok(text.clone()),
        }
    }

    /// The name messages give it.
    pub fn name(&self) -> String {
        match self {
            MissionFile::Path(p) => p.display().to_string(),
            MissionFile::Text { name, .. } => name.clone(),
        }
    }
}

/// The mission in force and the profile: the log's mission, then `file`,
/// then `sets`.
#[derive(Clone, Debug, Default)]
pub struct MissionOptions {
    /// A mission file over the one each log embeds.
    pub file: Option<MissionFile>,
    /// Mission keys over both, `KEY=VALUE` (e.g. `detector.tau=4`).
    pub sets: Vec<String>,
    /// `received` or `odometry` (default: received when the log has
    /// `/<r>/received` topics).
    pub profile: Option<String>,
}

impl MissionOptions {
    /// The text of the mission file, when there is one.
    pub fn file_text(&self) -> Result<Option<String>> {
        self.file.as_ref().map(MissionFile::text).transpose()
    }

    /// `sets`, then `extra` (a sweep's setting) after them.
    pub fn sets_with(&self, extra: &[(String, String)]) -> Vec<String> {
        let mut sets = self.sets.clone();
        sets.extend(extra.iter().map(|(k, v)| format!("{k}={v}")));
        sets
    }

    /// The detectors' numbers under the mission of `info`'s log, the mission
    /// file and `sets` (then `extra`).
    pub fn setup(&self, info: &LogInfo, extra: &[(String, String)]) -> Result<DetectorSetup> {
        Ok(DetectorSetup::new(&self.mission(info, extra)?))
    }

    /// The mission of `info`'s log, then the mission file, then `sets`
    /// (then `extra`), validated.
    pub fn mission(&self, info: &LogInfo, extra: &[(String, String)]) -> Result<Mission> {
        let text = self.file_text()?;
        Mission::layered(
            info.embedded_mission.as_deref(),
            text.as_deref(),
            &self.sets_with(extra),
        )
        .with_context(|| match &self.file {
            Some(f) => format!(
                "mission (embedded in {}, then {}, then --set)",
                info.path,
                f.name()
            ),
            None => format!("mission (embedded in {}, then --set)", info.path),
        })
    }

    /// The `[[topics]]` mappings of the mission file and `sets`: what the
    /// recordings are opened with, before the mission they embed is known
    /// (a log meshwatch wrote needs none).
    pub fn mappings(&self) -> Result<Vec<TopicMapping>> {
        let text = self.file_text()?;
        let mission = Mission::layered(None, text.as_deref(), &self.sets).with_context(|| {
            match &self.file {
                Some(f) => format!("mission {} (then --set)", f.name()),
                None => "mission (--set)".to_owned(),
            }
        })?;
        Ok(mission.topics)
    }

    /// The profile to replay `info`'s log in.
    pub fn profile(&self, info: &LogInfo) -> Result<Profile> {
        info.profile(self.profile.as_deref())
    }
}
