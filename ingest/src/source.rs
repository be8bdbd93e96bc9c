//! [`LogSource`]: a recording to open, optionally assigned to a robot: the
//! `NAME=PATH` form of a LOG argument.
//!
//! A robot that recorded itself writes its topics without a namespace
//! (`/odom`, not `/tb3/odom`). Opened as `tb3=run.mcap`, such a recording's
//! **un-namespaced schema topics** are exposed under the robot's name:
//! `/odom` → `/tb3/odom`, `/received` → `/tb3/received`, `/status` →
//! `/tb3/status`. Only these three leaf names, and only without a namespace
//! (`/odom`, or `odom` as a relative name); every other topic keeps its
//! name (`/tf`, `/amcl_pose`, `/robot2/odom`, `/ground_truth/...`). So
//! `open_many(&[tb1=run/tb1.mcap, tb2=run/tb2.mcap])` has `/tb1/odom` and
//! `/tb2/odom`.
//!
//! Parsing an argument ([`LogSource::parse`]): when the whole text names an
//! existing file or directory, it is that path, `=` or not (so a path that
//! contains `=` is always usable as it is). Otherwise a text with `=` is
//! split at its first `=` into NAME and PATH, and NAME must be a valid ROS
//! name segment ([`is_robot_name`]); a text without `=` is a path.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// The leaf names of the log schema's per-robot topics that a robot's own
/// recording writes without a namespace.
pub const UNNAMESPACED_SCHEMA_LEAVES: [&str; 3] = ["odom", "received", "status"];

/// A recording to open, and the robot its un-namespaced schema topics
/// belong to, when one was named.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct LogSource {
    /// The recording: a file or a bag directory.
    pub path: PathBuf,
    /// The robot its un-namespaced schema topics belong to (`NAME` of
    /// `NAME=PATH`).
    pub robot: Option<String>,
}

/// Why a LOG argument is not usable.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SourceError {
    /// `NAME=PATH` whose NAME is no ROS name segment (and which names no
    /// existing path as a whole).
    #[error(
        "{arg:?} is not an existing path, and {name:?} before its '=' is not a robot name \
         (NAME=PATH needs a ROS name segment: a letter or '_', then letters, digits or '_', \
         no \"__\")"
    )]
    BadName {
        /// The argument as given.
        arg: String,
        /// What stands before its first `=`.
        name: String,
    },
    /// `NAME=` with no path.
    #[error("{arg:?}: NAME=PATH with nothing after the '='")]
    EmptyPath {
        /// The argument as given.
        arg: String,
    },
}

impl LogSource {
    /// A recording opened as it is.
    pub fn path(path: impl Into<PathBuf>) -> Self {
        LogSource {
            path: path.into(),
            robot: None,
        }
    }

    /// A recording whose un-namespaced schema topics belong to `robot`.
    pub fn named(robot: &str, path: impl Into<PathBuf>) -> Result<Self, SourceError> {
        let path = path.into();
        if !is_robot_name(robot) {
            return Err(SourceError::BadName {
                arg: format!("{robot}={}", path.display()),
                name: robot.to_owned(),
            });
        }
        Ok(LogSource {
            path,
            robot: Some(robot.to_owned()),
        })
    }

    /// A LOG argument: `PATH` or `NAME=PATH` (see the module documentation
    /// for how a path with `=` in it is told apart).
    pub fn parse(arg: &str) -> Result<Self, SourceError> {
        if Path::new(arg).exists() {
            return Ok(LogSource::path(arg));
        }
        let Some((name, path)) = arg.split_once('=') else {
            return Ok(LogSource::path(arg));
        };
        if !is_robot_name(name) {
            return Err(SourceError::BadName {
                arg: arg.to_owned(),
                name: name.to_owned(),
            });
        }
        if path.is_empty() {
            return Err(SourceError::EmptyPath {
                arg: arg.to_owned(),
            });
        }
        Ok(LogSource {
            path: path.into(),
            robot: Some(name.to_owned()),
        })
    }

    /// The name a topic of this recording is exposed under.
    pub fn exposed_topic<'a>(&self, topic: &'a str) -> Cow<'a, str> {
        exposed_topic(self.robot.as_deref(), topic)
    }
}

impl std::fmt::Display for LogSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.robot {
            Some(r) => write!(f, "{r}={}", self.path.display()),
            None => write!(f, "{}", self.path.display()),
        }
    }
}

/// Whether `name` is a valid ROS name segment, usable as a robot's
/// namespace: a letter or `_` first, then letters, digits and `_`, with no
/// `__` (reserved by ROS 2).
pub fn is_robot_name(name: &str) -> bool {
    let mut chars = name.chars();
    let Some(first) = chars.next() else {
        return false;
    };
    (first.is_ascii_alphabetic() || first == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !name.contains("__")
}

/// A robot name to suggest for a recording given without one (`NAME=PATH`):
/// its file or directory name without extension when that is a valid robot
/// name (`tb1.mcap` -> `tb1`), else `tb3`.
pub fn suggested_robot_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| is_robot_name(s))
        .unwrap_or_else(|| "tb3".to_string())
}

/// Whether `topic` is one of the log schema's per-robot topics written
/// without a namespace (`/odom`, `/received`, `/status`, or without the
/// leading `/`).
pub fn is_unnamespaced_schema_topic(topic: &str) -> bool {
    let leaf = topic.strip_prefix('/').unwrap_or(topic);
    UNNAMESPACED_SCHEMA_LEAVES.contains(&leaf)
}

/// `topic` under `robot`'s namespace when it is an un-namespaced schema
/// topic and a robot is given; otherwise as it is.
pub(crate) fn exposed_topic<'a>(robot: Option<&str>, topic: &'a str) -> Cow<'a, str> {
    match robot {
        Some(r) if is_unnamespaced_schema_topic(topic) => {
            let leaf = topic.strip_prefix('/').unwrap_or(topic);
            Cow::Owned(format!("/{r}/{leaf}"))
        }
        _ => Cow::Borrowed(topic),
    }
}

/// What [`crate::open_many`] and [`crate::describe`] take: a path (opened as
/// it is) or a [`LogSource`]. A `str` or `String` is a path, not parsed as
/// `NAME=PATH` (use [`LogSource::parse`] for that).
pub trait AsLogSource {
    /// The recording to open, and the robot it is assigned to, if any.
    fn to_log_source(&self) -> LogSource;
}

impl AsLogSource for LogSource {
    fn to_log_source(&self) -> LogSource {
        self.clone()
    }
}

impl AsLogSource for Path {
    fn to_log_source(&self) -> LogSource {
        LogSource::path(self)
    }
}

impl AsLogSource for PathBuf {
    fn to_log_source(&self) -> LogSource {
        LogSource::path(self.as_path())
    }
}

impl AsLogSource for str {
    fn to_log_source(&self) -> LogSource {
        LogSource::path(self)
    }
}

impl AsLogSource for String {
    fn to_log_source(&self) -> LogSource {
        LogSource::path(self.as_str())
    }
}

impl<T: AsLogSource + ?Sized> AsLogSource for &T {
    fn to_log_source(&self) -> LogSource {
        (**self).to_log_source()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_ros_name_segments() {
        for ok in ["tb3", "robot_1", "_x", "A9"] {
            assert!(is_robot_name(ok), "{ok}");
        }
        for bad in ["", "3tb", "tb-3", "a__b", "a/b", "tb 3", "é"] {
            assert!(!is_robot_name(bad), "{bad}");
        }
    }

    #[test]
    fn name_equals_path_splits_at_the_first_equals_unless_the_whole_exists() {
        assert_eq!(
            LogSource::parse("tb1=run/tb1.mcap").unwrap(),
            LogSource {
                path: "run/tb1.mcap".into(),
                robot: Some("tb1".into())
            }
        );
        assert_eq!(
            LogSource::parse("tb1=a=b.mcap").unwrap().path,
            Path::new("a=b.mcap")
        );
        assert_eq!(
            LogSource::parse("plain.mcap").unwrap(),
            LogSource::path("plain.mcap")
        );
        assert!(matches!(
            LogSource::parse("no such=x.mcap"),
            Err(SourceError::BadName { .. })
        ));
        assert!(matches!(
            LogSource::parse("tb1="),
            Err(SourceError::EmptyPath { .. })
        ));
        // An existing path with '=' in it is that path.
        let dir = std::env::temp_dir().join(format!("meshwatch-src-{}", std::process::id()));
        let file = dir.join("tb1=x.mcap");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(&file, b"").unwrap();
        let arg = file.to_str().unwrap();
        assert_eq!(LogSource::parse(arg).unwrap(), LogSource::path(arg));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn only_unnamespaced_schema_topics_move_under_the_robot() {
        let s = LogSource::named("tb3", "x.mcap").unwrap();
        assert_eq!(s.exposed_topic("/odom"), "/tb3/odom");
        assert_eq!(s.exposed_topic("received"), "/tb3/received");
        assert_eq!(s.exposed_topic("/status"), "/tb3/status");
        for same in ["/tf", "/amcl_pose", "/robot2/odom", "/odom/x", "/odometry"] {
            assert_eq!(s.exposed_topic(same), same);
        }
        assert_eq!(LogSource::path("x").exposed_topic("/odom"), "/odom");
    }
}
