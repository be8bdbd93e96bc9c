//! [`describe`]: what a recording holds, for `meshwatch info`: its format,
//! storage, distro and compression, start, end and duration, the robots its
//! topic namespaces name, the input profile (`meshwatch_analyze::Profile`),
//! and per topic its
//! type, message count, encodings, where its definition came from and, when
//! none of its messages can be decoded, why. [`render`] prints it for
//! people; `serde_json` prints it for scripts.
//!
//! By default the figures come from what the recording says of itself (an
//! MCAP summary, a bag's `metadata.yaml`, a `.db3`'s tables:
//! `summary_info`), in milliseconds, each naming its source
//! ([`Info::sources`]); [`DescribeOptions::scan`] reads every message
//! instead (as does a recording whose summary is missing or damaged, and
//! then the info says so), so that a damaged file reports what it really
//! yields. Either way the three forms of one log (MCAP, rosbag2 sqlite3,
//! rosbag2 MCAP) report the same numbers.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::PathBuf;

use meshwatch_analyze::TopicRole;
use serde::Serialize;

use crate::accounting::{Accounting, Loss, TopicInfo, Warning};
use crate::error::ReadError;
use crate::hash::InputFile;
use crate::options::OpenOptions;
use crate::read::{open_many, LogReader};
use crate::record::{KnownType, Record};
use crate::registry::DefinitionSource;
use crate::source::{is_unnamespaced_schema_topic, AsLogSource};
use crate::summary_info::{seconds, sources as join_sources};

/// A recording (or several, merged), described.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Info {
    /// Each file given.
    pub files: Vec<FileInfo>,
    /// Robots found from topic namespaces, in natural order (`robot2`
    /// before `robot10`).
    pub robots: Vec<String>,
    /// `received` if any `/<r>/received` topic exists, else `odometry` if
    /// Odometry topics do, else `None`.
    pub profile: Option<&'static str>,
    /// Log time of the first message, ns (decoded or not).
    pub start_ns: Option<u64>,
    /// Log time of the last message, ns.
    pub end_ns: Option<u64>,
    /// From the first message to the last, s.
    pub duration_s: f64,
    /// Messages read (decoded or skipped as undecodable); from a summary,
    /// what it declares.
    pub message_count: u64,
    /// `summary` (the recording's own figures) or `scan` (every message
    /// read).
    pub read: &'static str,
    /// Where `message_count`, `start_ns` and `end_ns` came from.
    pub sources: Sources,
    /// Every topic, sorted by name.
    pub topics: Vec<TopicSummary>,
    /// Why no message can be decoded, when there are messages and none can.
    pub undecodable: Option<String>,
    /// What could not be read at all.
    pub losses: Vec<Loss>,
    /// What was read but is not right (a missing `metadata.yaml`, a
    /// definition that cannot be used, undeclared compression, ...).
    pub warnings: Vec<Warning>,
    /// How the figures were settled where sources disagree, and why a scan
    /// was needed when it was.
    pub notes: Vec<String>,
    /// After a scan: used, skipped and lost messages. From a summary: what
    /// it predicts (messages of topics that cannot be decoded as skipped,
    /// the losses found on opening as lost, the rest as used).
    pub accounting: Accounting,
    /// Every input file with its size; its SHA-256 after a scan (when
    /// [`OpenOptions::hash_inputs`]).
    pub inputs: Vec<InputFile>,
}

/// The source of each figure of an [`Info`]: `MCAP summary (statistics)`,
/// `metadata.yaml`, `storage files (sqlite3 least and greatest timestamp)`,
/// `scan`, ...; several joined by ` + ` for merged recordings.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Sources {
    /// Of [`Info::message_count`].
    pub message_count: String,
    /// Of [`Info::start_ns`].
    pub start: String,
    /// Of [`Info::end_ns`].
    pub end: String,
}

/// One file given to [`describe`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FileInfo {
    /// The path given.
    pub path: PathBuf,
    /// `mcap`, `rosbag2-sqlite3` or `rosbag2-mcap`.
    pub format: &'static str,
    /// `mcap`, `sqlite3` or `ros1 bag`.
    pub storage: &'static str,
    /// The ROS distribution that wrote a rosbag2 bag, when it says (`None`
    /// when it says `""`).
    pub distro: Option<String>,
    /// `zstd per message`, `zstd per file`, `zstd per message, not
    /// declared`; `None` when not compressed beyond MCAP chunks.
    pub compression: Option<String>,
    /// The robot it was opened for (`NAME=PATH`).
    pub robot: Option<String>,
    /// Its log-schema topics without a namespace (`/odom`, `/received`,
    /// `/status`): a robot's own recording, to be opened as `NAME=PATH`
    /// ([`LogSource`](crate::LogSource)). Empty when it was opened so.
    pub unnamespaced_schema_topics: Vec<String>,
}

/// One topic of the recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TopicSummary {
    /// The topic's name.
    pub name: String,
    #[serde(rename = "type")]
    /// Its type, as the recording names it.
    pub type_name: String,
    /// Messages read (decoded or skipped as undecodable); from a summary,
    /// what it declares.
    pub count: u64,
    /// What the index declares, when it declares it.
    pub declared: Option<u64>,
    /// `embedded`, `user`, `bundled` or `missing`.
    pub definition: DefinitionSource,
    /// The message encoding (`cdr` for ROS 2).
    pub message_encoding: String,
    /// The embedded definition's encoding (`ros2msg`, `ros2idl`,
    /// `jsonschema`, ...); empty when none is embedded.
    pub schema_encoding: String,
    /// Why none of its messages can be decoded, when none can.
    pub undecodable: Option<String>,
    /// What reads it: `schema` (a log-schema topic of its type),
    /// `topics[i] as /<r>/received` (a mapping of the mission), or empty
    /// (nothing: outside the log schema).
    pub read_by: String,
    /// A `[[topics]]` block that would read it, for a type outside the log
    /// schema that holds a position and a velocity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub starter_mapping: Option<String>,
}

/// What reads a topic: the log schema, a mapping, or nothing.
fn read_by(t: &TopicInfo) -> String {
    if let Some((i, topic)) = &t.mapped {
        return format!("topics[{i}] as {topic}");
    }
    let schema = TopicRole::classify(&t.topic).is_some_and(|role| {
        KnownType::from_type_name(&t.type_name) == Some(KnownType::of_role(&role))
    });
    if schema && t.undecodable.is_none() {
        "schema".into()
    } else {
        String::new()
    }
}

/// How [`describe_opts`] reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DescribeOptions {
    /// Read every message (`info --scan`) instead of answering from the
    /// recording's summary or metadata.
    pub scan: bool,
}

/// Describes the recordings at `sources` (merged, as `open_many` reads
/// them; paths or [`crate::LogSource`]s), from their summaries where they
/// have them.
pub fn describe<S: AsLogSource>(sources: &[S]) -> Result<Info, ReadError> {
    describe_with(sources, &OpenOptions::default())
}

/// [`describe`] with options (a user's message definitions).
pub fn describe_with<S: AsLogSource>(
    sources: &[S],
    options: &OpenOptions,
) -> Result<Info, ReadError> {
    describe_opts(sources, options, DescribeOptions::default())
}

/// [`describe`] with open options and describe options (`scan`).
pub fn describe_opts<S: AsLogSource>(
    sources: &[S],
    options: &OpenOptions,
    how: DescribeOptions,
) -> Result<Info, ReadError> {
    let mut reader = open_many(sources, options)?;
    let files: Vec<FileInfo> = if reader.parts().is_empty() {
        vec![file_info(&sources[0].to_log_source().path, &reader)]
    } else {
        sources
            .iter()
            .zip(reader.parts())
            .map(|(p, r)| file_info(&p.to_log_source().path, r))
            .collect()
    };
    let facts = reader.facts();
    let mut notes: Vec<String> = facts.iter().flat_map(|f| f.notes.clone()).collect();
    let summary_ok = !how.scan
        && facts.iter().all(|f| f.complete)
        && reader.topics().iter().all(|t| t.message_count.is_some());
    if !how.scan && !summary_ok {
        for f in &facts {
            if let Some(why) = &f.missing {
                notes.push(format!(
                    "{}: {why}: counted by reading the file",
                    f.path.display()
                ));
            }
        }
        if notes.is_empty() {
            notes
                .push("the summary does not count every topic: counted by reading the file".into());
        }
    }
    let (counts, bounds, sources_of, read) = if summary_ok {
        let counts: BTreeMap<String, u64> = reader
            .topics()
            .iter()
            .map(|t| (t.topic.clone(), t.message_count.unwrap_or(0)))
            .collect();
        let starts: Vec<_> = facts.iter().filter_map(|f| f.start).collect();
        let ends: Vec<_> = facts.iter().filter_map(|f| f.end).collect();
        let bounds = match (
            starts.iter().map(|f| f.value).min(),
            ends.iter().map(|f| f.value).max(),
        ) {
            (Some(a), Some(b)) => Some((a, b)),
            _ => None,
        };
        let src = Sources {
            message_count: join_sources(facts.iter().filter_map(|f| f.message_count.as_ref())),
            start: join_sources(starts.iter()),
            end: join_sources(ends.iter()),
        };
        (counts, bounds, src, "summary")
    } else {
        let counts = scan(&mut reader)?;
        let src = Sources {
            message_count: "scan".into(),
            start: "scan".into(),
            end: "scan".into(),
        };
        (counts, reader.seen_time_bounds(), src, "scan")
    };
    let skipped = reader.skipped();
    let mut topics: Vec<TopicSummary> = reader
        .topics()
        .iter()
        .map(|t| {
            let count = counts.get(&t.topic).copied().unwrap_or(0);
            let skipped_here: u64 = skipped
                .iter()
                .filter(|s| s.topic == t.topic)
                .map(|s| s.count)
                .sum();
            let undecodable = t.undecodable.clone().or_else(|| {
                (count > 0 && skipped_here == count).then(|| {
                    let mut reasons: Vec<&str> = skipped
                        .iter()
                        .filter(|s| s.topic == t.topic)
                        .map(|s| s.reason.as_str())
                        .collect();
                    reasons.dedup();
                    reasons.join("; ")
                })
            });
            TopicSummary {
                name: t.topic.clone(),
                type_name: t.type_name.clone(),
                count,
                declared: t.message_count,
                definition: t.definition,
                message_encoding: t.message_encoding.clone(),
                schema_encoding: t.schema_encoding.clone(),
                read_by: read_by(t),
                starter_mapping: t.starter_mapping.clone(),
                undecodable,
            }
        })
        .collect();
    // Messages on topics the index did not declare still count.
    for (name, &count) in &counts {
        if !topics.iter().any(|t| &t.name == name) {
            let reasons: Vec<&str> = skipped
                .iter()
                .filter(|s| &s.topic == name)
                .map(|s| s.reason.as_str())
                .collect();
            topics.push(TopicSummary {
                name: name.clone(),
                type_name: String::new(),
                count,
                declared: None,
                definition: DefinitionSource::Missing,
                message_encoding: String::new(),
                schema_encoding: String::new(),
                undecodable: (!reasons.is_empty()).then(|| reasons.join("; ")),
                read_by: String::new(),
                starter_mapping: None,
            });
        }
    }
    topics.sort_by(|a, b| a.name.cmp(&b.name));
    let mut robots = BTreeSet::new();
    let mut received = false;
    let mut odometry = false;
    for t in &topics {
        let read_as = t
            .read_by
            .split_once(" as ")
            .map_or(t.name.as_str(), |(_, s)| s);
        if let Some(role) = TopicRole::classify(read_as).filter(TopicRole::names_a_robot) {
            robots.insert(role.robot().to_owned());
            match role {
                TopicRole::Received(_) => received = true,
                TopicRole::Odometry(_)
                    if KnownType::from_type_name(&t.type_name) == Some(KnownType::Odometry) =>
                {
                    odometry = true
                }
                _ => {}
            }
        }
    }
    let mut robots: Vec<String> = robots.into_iter().collect();
    robots.sort_by_key(|r| natural_key(r));
    let (start_ns, end_ns, duration_s) = match bounds {
        Some((lo, hi)) => (Some(lo), Some(hi), hi.saturating_sub(lo) as f64 * 1e-9),
        None => (None, None, 0.0),
    };
    let message_count: u64 = topics.iter().map(|t| t.count).sum();
    let losses = reader.losses();
    let accounting = if read == "scan" {
        reader.accounting()
    } else {
        predicted_accounting(&facts, &topics, &losses)
    };
    let undecodable = (message_count > 0
        && topics
            .iter()
            .all(|t| t.count == 0 || t.undecodable.is_some()))
    .then(|| nothing_decodes(&topics, message_count));
    Ok(Info {
        files,
        robots,
        profile: if received {
            Some("received")
        } else if odometry {
            Some("odometry")
        } else {
            None
        },
        start_ns,
        end_ns,
        duration_s,
        message_count,
        read,
        sources: sources_of,
        topics,
        undecodable,
        losses,
        warnings: reader.warnings(),
        notes,
        accounting,
        inputs: reader.inputs(),
    })
}

/// Reads every message, counting per topic (decoded or skipped).
fn scan(reader: &mut LogReader) -> Result<BTreeMap<String, u64>, ReadError> {
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut record = Record::default();
    let mut last_topic: Option<(std::sync::Arc<str>, u64)> = None;
    while let Some(r) = reader.next_into(&mut record) {
        r?;
        // Runs of one topic are common; count them before touching the map.
        match &mut last_topic {
            Some((topic, n)) if std::sync::Arc::ptr_eq(topic, &record.topic) => *n += 1,
            _ => {
                if let Some((topic, n)) = last_topic.take() {
                    *counts.entry(topic.to_string()).or_default() += n;
                }
                last_topic = Some((record.topic.clone(), 1));
            }
        }
    }
    if let Some((topic, n)) = last_topic {
        *counts.entry(topic.to_string()).or_default() += n;
    }
    for s in reader.skipped() {
        *counts.entry(s.topic).or_default() += s.count;
    }
    Ok(counts)
}

/// What a summary predicts reading would give (see [`Info::accounting`]).
fn predicted_accounting(
    facts: &[crate::summary_info::PartFacts],
    topics: &[TopicSummary],
    losses: &[Loss],
) -> Accounting {
    let declared = facts
        .iter()
        .map(|f| f.message_count.map(|c| c.value))
        .sum::<Option<u64>>();
    let lost: u64 = losses.iter().filter_map(|l| l.messages).sum();
    let total = declared.unwrap_or_else(|| topics.iter().map(|t| t.count).sum());
    let readable = total.saturating_sub(lost);
    let skipped = topics
        .iter()
        .filter(|t| t.undecodable.is_some())
        .map(|t| t.count)
        .sum::<u64>()
        .min(readable);
    Accounting {
        declared,
        yielded: readable - skipped,
        skipped,
        lost,
        lost_unknown: losses.iter().any(|l| l.messages.is_none()),
    }
}

/// One line: why none of the messages can be decoded, by reason.
fn nothing_decodes(topics: &[TopicSummary], total: u64) -> String {
    let mut by_reason: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for t in topics.iter().filter(|t| t.count > 0) {
        by_reason
            .entry(t.undecodable.as_deref().unwrap_or("unknown"))
            .or_default()
            .push(&t.name);
    }
    let parts: Vec<String> = by_reason
        .iter()
        .map(|(why, names)| format!("{}: {why}", names.join(", ")))
        .collect();
    format!(
        "none of the {total} messages can be decoded ({}); nothing to analyse",
        parts.join("; ")
    )
}

fn file_info(path: &std::path::Path, reader: &LogReader) -> FileInfo {
    let format = reader.format();
    FileInfo {
        path: path.to_owned(),
        format: format.name(),
        storage: match format {
            crate::Format::Rosbag2Sqlite3 => "sqlite3",
            crate::Format::Ros1Bag => "ros1 bag",
            _ => "mcap",
        },
        distro: reader
            .distro()
            .filter(|d| !d.trim().is_empty())
            .map(str::to_owned),
        compression: reader.compression(),
        robot: reader.robot().map(str::to_owned),
        unnamespaced_schema_topics: reader
            .topics()
            .iter()
            .filter(|t| is_unnamespaced_schema_topic(&t.topic))
            .map(|t| t.topic.clone())
            .collect(),
    }
}

/// `robot10` after `robot2`: text, then the number that ends the name.
fn natural_key(name: &str) -> (String, u64, String) {
    let digits = name.len() - name.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    let (stem, num) = name.split_at(name.len() - digits);
    (stem.to_owned(), num.parse().unwrap_or(0), name.to_owned())
}

/// `Info` for people: one line per fact, then a table of topics.
pub fn render(info: &Info) -> String {
    let mut out = String::new();
    for f in &info.files {
        let distro = match (&f.distro, f.format) {
            (Some(d), _) => format!(", distro {d}"),
            // A ROS 1 bag, and an MCAP, name no distro of their own.
            (None, "mcap" | "ros1-bag") => String::new(),
            (None, _) => ", distro unknown".into(),
        };
        let compression = f
            .compression
            .as_deref()
            .map_or_else(String::new, |c| format!(", compressed {c}"));
        let robot = f
            .robot
            .as_deref()
            .map_or_else(String::new, |r| format!(", robot {r}"));
        let _ = writeln!(
            out,
            "file      {}  ({}, storage {}{distro}{compression}{robot})",
            f.path.display(),
            f.format,
            f.storage,
        );
    }
    let from = |source: &str| {
        if info.read == "summary" {
            format!("  ({source})")
        } else {
            String::new()
        }
    };
    match (info.start_ns, info.end_ns) {
        (Some(start), Some(end)) => {
            let _ = writeln!(
                out,
                "start     {} s{}",
                seconds(start),
                from(&info.sources.start)
            );
            let _ = writeln!(
                out,
                "end       {} s{}",
                seconds(end),
                from(&info.sources.end)
            );
        }
        _ => out.push_str("start     (no messages)\n"),
    }
    let _ = writeln!(out, "duration  {:.3} s", info.duration_s);
    let _ = writeln!(
        out,
        "messages  {}{}",
        info.message_count,
        from(&info.sources.message_count)
    );
    let _ = writeln!(
        out,
        "robots    {}",
        if info.robots.is_empty() {
            "(none found)".to_owned()
        } else {
            info.robots.join(" ")
        }
    );
    let _ = writeln!(
        out,
        "profile   {}",
        info.profile
            .unwrap_or("(none: no received or odometry topics)")
    );
    for f in &info.files {
        if !f.unnamespaced_schema_topics.is_empty() {
            let _ = writeln!(
                out,
                "hint      {} in {} has no robot namespace: give it as NAME=PATH (e.g. {}={}) to read it as robot NAME's",
                f.unnamespaced_schema_topics.join(", "),
                f.path.display(),
                crate::source::suggested_robot_name(&f.path),
                f.path.display()
            );
        }
    }
    if let Some(why) = &info.undecodable {
        let _ = writeln!(out, "decoding  {why}");
    }
    let name_w = info
        .topics
        .iter()
        .map(|t| t.name.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let type_w = info
        .topics
        .iter()
        .map(|t| t.type_name.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let read_w = info
        .topics
        .iter()
        .map(|t| t.read_by.len().max(1))
        .max()
        .unwrap_or(7)
        .max(7);
    let _ = writeln!(
        out,
        "\n{:<name_w$}  {:<type_w$}  {:>9}  {:<read_w$}  definition",
        "topic", "type", "count", "read by"
    );
    for t in &info.topics {
        let definition = match (&t.undecodable, info.undecodable.is_some()) {
            (Some(why), false) => format!("{}; not decodable: {why}", t.definition.name()),
            _ => t.definition.name().to_owned(),
        };
        let read_by = if t.read_by.is_empty() {
            "-"
        } else {
            &t.read_by
        };
        let _ = writeln!(
            out,
            "{:<name_w$}  {:<type_w$}  {:>9}  {read_by:<read_w$}  {definition}",
            t.name, t.type_name, t.count,
        );
    }
    render_starters(&mut out, &info.topics);
    let a = &info.accounting;
    if !info.losses.is_empty() || a.skipped > 0 {
        let _ = writeln!(
            out,
            "\n{} {} of {} declared messages; {} undecodable; {}{} lost",
            if info.read == "scan" {
                "read"
            } else {
                "readable"
            },
            a.yielded,
            a.declared.map_or_else(|| "?".to_owned(), |d| d.to_string()),
            a.skipped,
            if a.lost_unknown { "at least " } else { "" },
            a.lost
        );
        for l in &info.losses {
            let _ = writeln!(
                out,
                "  {}: {} ({} messages, {} bytes)",
                l.file.display(),
                l.reason,
                match l.messages {
                    Some(n) if l.at_least => format!("at least {n}"),
                    Some(n) => n.to_string(),
                    None => "unknown".into(),
                },
                l.bytes
            );
        }
    }
    if !info.warnings.is_empty() {
        out.push('\n');
        for w in &info.warnings {
            let topic = w
                .topic
                .as_deref()
                .map_or_else(String::new, |t| format!(" {t}"));
            let _ = writeln!(out, "warning   {}{topic}: {}", w.file.display(), w.message);
        }
    }
    if !info.notes.is_empty() {
        out.push('\n');
        for n in &info.notes {
            let _ = writeln!(out, "note      {n}");
        }
    }
    out
}

/// The starter mappings of the topics nothing reads, one per distinct
/// block (the topics of every robot share one pattern).
fn render_starters(out: &mut String, topics: &[TopicSummary]) {
    let mut blocks: Vec<&str> = Vec::new();
    for t in topics {
        if let Some(b) = t.starter_mapping.as_deref() {
            // Its first line names the topic; the rest is the mapping.
            let body = b.split_once('\n').map_or(b, |(_, rest)| rest);
            if !blocks
                .iter()
                .any(|seen| seen.split_once('\n').map(|(_, r)| r) == Some(body))
            {
                blocks.push(b);
            }
        }
    }
    if blocks.is_empty() {
        return;
    }
    out.push_str(
        "\nNothing reads the topics below, but their types hold a robot's state. \
         To read them, paste into the mission (--mission FILE) and check each path:\n\n",
    );
    for b in blocks {
        out.push_str(b);
        out.push('\n');
    }
}

impl std::fmt::Display for Info {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&render(self))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robots_sort_naturally() {
        let mut r = vec!["robot10", "robot2", "tb3_4", "robot1"];
        r.sort_by_key(|r| natural_key(r));
        assert_eq!(r, ["robot1", "robot2", "robot10", "tb3_4"]);
    }
}
