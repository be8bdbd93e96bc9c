//! Opening a recording and turning its records into replay events: shared
//! by `analyze` (streaming) and `tune` (decoded once, replayed many times).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use meshwatch_analyze::GroundTruth;
use meshwatch_analyze::TopicRole;
use meshwatch_analyze::{LogEvent, MessageUse, OwnedEvent, Profile};
use meshwatch_ingest::{LogReader, Message, OpenOptions};

/// What a recording says about itself before its messages are read.
pub(crate) struct LogInfo {
    pub path: String,
    /// The mission the log embeds (metadata `meshwatch/mission`).
    pub embedded_mission: Option<String>,
    pub truth: Option<GroundTruth>,
    /// Robots named by the schema topics.
    pub robots: Vec<String>,
    /// The log has `/<r>/received` topics.
    pub has_received: bool,
    /// Messages the recording declares, when it says.
    pub declared: Option<u64>,
}

impl LogInfo {
    /// The profile to replay: as asked, or received when the log allows.
    pub(crate) fn profile(&self, asked: Option<&str>) -> Result<Profile> {
        Ok(match asked {
            Some("received") => Profile::Received,
            Some("odometry") => Profile::Odometry,
            Some(other) => anyhow::bail!("--profile {other}: expected received or odometry"),
            None if self.has_received => Profile::Received,
            None => Profile::Odometry,
        })
    }
}

/// Opens recordings (merged by log time when several) and reads what they
/// say about themselves.
pub(crate) fn open_log(paths: &[PathBuf], msg_paths: &[PathBuf]) -> Result<(LogReader, LogInfo)> {
    let options = OpenOptions {
        msg_paths: msg_paths.to_vec(),
        ..OpenOptions::default()
    };
    let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    let reader = meshwatch_ingest::open_many(paths, &options)
        .with_context(|| format!("opening {}", names.join(", ")))?;
    let path = names.join(" + ");
    let meta = reader.metadata().get("meshwatch");
    let embedded_mission = meta.and_then(|m| m.get("mission")).cloned();
    // The complete ground truth is written last; a log cut before it still
    // has the part known before the run. Both are checked when present.
    let mut truth = None;
    for record in ["meshwatch", "meshwatch_run"] {
        if let Some(text) = reader
            .metadata()
            .get(record)
            .and_then(|m| m.get("ground_truth"))
        {
            let parsed = GroundTruth::from_json(text).with_context(|| {
                format!("{path}: metadata {record}/ground_truth is not valid ground truth")
            })?;
            truth = Some(parsed);
        }
    }
    // A recording cut before its summary declares no topics: find them by
    // reading it once (the damaged-file path only).
    let mut topic_names: Vec<String> = reader.topics().iter().map(|t| t.topic.clone()).collect();
    if topic_names.is_empty() {
        let mut scan = meshwatch_ingest::open_many(paths, &options)
            .with_context(|| format!("opening {}", names.join(", ")))?;
        let mut seen = std::collections::BTreeSet::new();
        for record in &mut scan {
            let record = record?;
            if seen.insert(record.topic.clone()) {
                topic_names.push(record.topic.to_string());
            }
        }
    }
    let roles: Vec<TopicRole> = topic_names
        .iter()
        .filter_map(|t| TopicRole::classify(t))
        .collect();
    let info = LogInfo {
        path,
        embedded_mission,
        truth,
        robots: roles.iter().map(|r| r.robot().to_string()).collect(),
        has_received: roles.iter().any(|r| matches!(r, TopicRole::Received(_))),
        declared: reader.topics().iter().map(|t| t.message_count).sum(),
    };
    Ok((reader, info))
}

/// What one record is to the replay.
pub(crate) enum Classified<'a> {
    Event(LogEvent<'a>),
    /// Outside the log schema (e.g. `/tf`): counted, not a problem.
    Ignored(String),
    /// On a schema topic but unusable: counted, and the run is incomplete.
    Unusable(String),
}

/// Maps a record of `topic` (whose role is `role`) to a replay event; the
/// reasons for what is not one name the type and the topic.
pub(crate) fn classify<'a>(
    role: &'a Option<TopicRole>,
    topic: &str,
    message: &'a Message,
) -> Classified<'a> {
    match (role, message) {
        (Some(TopicRole::Received(r)), Message::Broadcast(m)) => {
            Classified::Event(LogEvent::Received { robot: r, msg: m })
        }
        (Some(TopicRole::Odometry(r)), Message::Odometry(m)) => {
            Classified::Event(LogEvent::Odometry { robot: r, msg: m })
        }
        (Some(TopicRole::GroundTruth(r)), Message::Pose(m)) => {
            Classified::Event(LogEvent::GroundTruth { robot: r, msg: m })
        }
        (Some(TopicRole::Status(r)), Message::Status(m)) => {
            Classified::Event(LogEvent::Status { robot: r, msg: m })
        }
        (Some(role), m) => Classified::Unusable(format!(
            "a {} on {topic}, a schema topic of {}",
            type_of(m),
            role_type(role)
        )),
        (None, m) => Classified::Ignored(format!(
            "ignored: {} on {topic}, outside the log schema",
            type_of(m)
        )),
    }
}

/// The type a schema topic carries.
fn role_type(role: &TopicRole) -> &'static str {
    match role {
        TopicRole::Received(_) => "meshwatch_msgs/msg/Broadcast",
        TopicRole::Odometry(_) => "nav_msgs/msg/Odometry",
        TopicRole::GroundTruth(_) => "geometry_msgs/msg/PoseStamped",
        TopicRole::Status(_) => "meshwatch_msgs/msg/Status",
    }
}

fn type_of(m: &Message) -> String {
    match m {
        Message::Broadcast(_) => "meshwatch_msgs/msg/Broadcast".into(),
        Message::Odometry(_) => "nav_msgs/msg/Odometry".into(),
        Message::Pose(_) => "geometry_msgs/msg/PoseStamped".into(),
        Message::Status(_) => "meshwatch_msgs/msg/Status".into(),
        Message::Other { type_name } | Message::Value { type_name, .. } => type_name.to_string(),
    }
}

/// A log time in ns since the epoch as seconds, to the nanosecond.
fn log_time(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// Reader-side losses: messages the reader could not decode (named by
/// type, topic and file, with the first one's log time and error, which
/// names its field), messages lost to damage (a cut, a bad chunk, a missing
/// bag piece), by reason; and the reader's warnings, with a count of 0 (they
/// lost nothing, but make the run incomplete unless they concern only
/// topics outside the log schema: then they start with `ignored`).
pub(crate) fn reader_losses(reader: &LogReader, into: &mut MessageUse) {
    for s in reader.skipped() {
        let what = if s.type_name.is_empty() {
            format!("undecodable message on {}", s.topic)
        } else {
            format!("undecodable {} on {}", s.type_name, s.topic)
        };
        *into
            .skipped
            .entry(format!(
                "{what} in {}: {} (the first at log time {} s: {})",
                s.file.display(),
                s.reason,
                log_time(s.first_log_time_ns),
                s.first_error
            ))
            .or_default() += s.count;
    }
    for w in reader.warnings() {
        let key = match &w.topic {
            Some(topic) if TopicRole::classify(topic).is_none() => {
                format!("ignored: {topic} in {}: {}", w.file.display(), w.message)
            }
            Some(topic) => format!("warning: {topic} in {}: {}", w.file.display(), w.message),
            None => format!("warning: {}: {}", w.file.display(), w.message),
        };
        into.skipped.entry(key).or_default();
    }
    for l in reader.losses() {
        let bound = if l.at_least { " (at least)" } else { "" };
        let key = match l.messages {
            Some(_) => format!("lost{bound}: {}: {}", l.file.display(), l.reason),
            None => format!(
                "lost (count unknown, {} bytes): {}: {}",
                l.bytes,
                l.file.display(),
                l.reason
            ),
        };
        *into.skipped.entry(key).or_default() += l.messages.unwrap_or(0);
    }
}

/// A recording decoded once, kept in memory.
pub(crate) struct Loaded {
    pub info: LogInfo,
    pub start_ns: u64,
    pub events: Vec<OwnedEvent>,
    pub read: u64,
    /// Ignored and undecodable messages, by reason.
    pub unread: MessageUse,
}

/// Decodes a whole recording into memory.
pub(crate) fn load(path: &Path) -> Result<Loaded> {
    let (mut reader, info) = open_log(&[path.to_path_buf()], &[])?;
    let mut events = Vec::new();
    let mut unread = MessageUse::default();
    let mut read = 0u64;
    let mut start_ns = None;
    let mut roles: std::collections::BTreeMap<Arc<str>, (Option<TopicRole>, Arc<str>)> =
        Default::default();
    for record in &mut reader {
        let record = record?;
        read += 1;
        start_ns.get_or_insert(record.log_time_ns);
        let (role, robot) = roles.entry(record.topic.clone()).or_insert_with(|| {
            let role = TopicRole::classify(&record.topic);
            let robot: Arc<str> = role.as_ref().map_or("", |r| r.robot()).into();
            (role, robot)
        });
        match classify(role, &record.topic, &record.message) {
            Classified::Event(e) => events.push(OwnedEvent::from_event(&e, robot)),
            Classified::Ignored(reason) => unread.skip(&reason),
            Classified::Unusable(reason) => events.push(OwnedEvent::Unusable {
                reason: reason.into(),
            }),
        }
    }
    reader_losses(&reader, &mut unread);
    Ok(Loaded {
        info,
        start_ns: start_ns.unwrap_or(0),
        events,
        read,
        unread,
    })
}
