//! [`describe`]: what a recording holds, for `meshwatch info`: its format,
//! storage and distro, start and duration, the robots its topic namespaces
//! name, the input profile (`meshwatch_analyze::Profile`), and per topic its type, message
//! count and where its definition came from. [`render`] prints it for people;
//! `serde_json` prints it for scripts.
//!
//! Counts are counted, not taken from the index, so that the three forms of
//! one log (MCAP, rosbag2 sqlite3, rosbag2 MCAP) report the same numbers and
//! a damaged file reports what it really yields.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::PathBuf;

use meshwatch_analyze::TopicRole;
use serde::Serialize;

use crate::accounting::{Accounting, Loss};
use crate::error::ReadError;
use crate::options::OpenOptions;
use crate::read::open_many;
use crate::record::{KnownType, Record};
use crate::registry::DefinitionSource;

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
    /// Log time of the first message, ns.
    pub start_ns: Option<u64>,
    /// From the first message to the last, s.
    pub duration_s: f64,
    /// Messages read (decoded or skipped as undecodable).
    pub message_count: u64,
    /// Every topic, sorted by name.
    pub topics: Vec<TopicSummary>,
    /// What could not be read at all.
    pub losses: Vec<Loss>,
    /// Read, skipped and lost messages against what the recordings declare.
    pub accounting: Accounting,
}

/// One file given to [`describe`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FileInfo {
    /// The path given.
    pub path: PathBuf,
    /// `mcap`, `rosbag2-sqlite3` or `rosbag2-mcap`.
    pub format: &'static str,
    /// `mcap` or `sqlite3`.
    pub storage: &'static str,
    /// The ROS distribution that wrote a rosbag2 bag, when it says.
    pub distro: Option<String>,
}

/// One topic of the recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TopicSummary {
    /// The topic's name.
    pub name: String,
    #[serde(rename = "type")]
    /// Its type, as the recording names it.
    pub type_name: String,
    /// Messages read (decoded or skipped as undecodable).
    pub count: u64,
    /// What the index declares, when it declares it.
    pub declared: Option<u64>,
    /// `embedded`, `user`, `bundled` or `missing`.
    pub definition: DefinitionSource,
}

/// Describes the recordings at `paths` (merged, as `open_many` reads them).
pub fn describe(paths: &[PathBuf]) -> Result<Info, ReadError> {
    describe_with(paths, &OpenOptions::default())
}

/// [`describe`] with options (a user's message definitions).
pub fn describe_with(paths: &[PathBuf], options: &OpenOptions) -> Result<Info, ReadError> {
    let mut reader = open_many(paths, options)?;
    let files: Vec<FileInfo> = if reader.parts().is_empty() {
        vec![file_info(&paths[0], &reader)]
    } else {
        paths
            .iter()
            .zip(reader.parts())
            .map(|(p, r)| file_info(p, r))
            .collect()
    };
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut bounds: Option<(u64, u64)> = None;
    let mut record = Record::default();
    let mut last_topic: Option<(std::sync::Arc<str>, u64)> = None;
    while let Some(r) = reader.next_into(&mut record) {
        r?;
        let t = record.log_time_ns;
        bounds = Some(bounds.map_or((t, t), |(lo, hi)| (lo.min(t), hi.max(t))));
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
    let mut topics: Vec<TopicSummary> = reader
        .topics()
        .iter()
        .map(|t| TopicSummary {
            name: t.topic.clone(),
            type_name: t.type_name.clone(),
            count: counts.get(&t.topic).copied().unwrap_or(0),
            declared: t.message_count,
            definition: t.definition,
        })
        .collect();
    // Messages on topics the index did not declare still count.
    for (name, &count) in &counts {
        if !topics.iter().any(|t| &t.name == name) {
            topics.push(TopicSummary {
                name: name.clone(),
                type_name: String::new(),
                count,
                declared: None,
                definition: DefinitionSource::Missing,
            });
        }
    }
    topics.sort_by(|a, b| a.name.cmp(&b.name));
    let mut robots = BTreeSet::new();
    let mut received = false;
    let mut odometry = false;
    for t in &topics {
        if let Some(role) = TopicRole::classify(&t.name) {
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
    let (start_ns, duration_s) = match bounds {
        Some((lo, hi)) => (Some(lo), (hi - lo) as f64 * 1e-9),
        None => (None, 0.0),
    };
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
        duration_s,
        message_count: topics.iter().map(|t| t.count).sum(),
        topics,
        losses: reader.losses(),
        accounting: reader.accounting(),
    })
}

fn file_info(path: &std::path::Path, reader: &crate::read::LogReader) -> FileInfo {
    let format = reader.format();
    FileInfo {
        path: path.to_owned(),
        format: format.name(),
        storage: match format {
            crate::Format::Rosbag2Sqlite3 => "sqlite3",
            _ => "mcap",
        },
        distro: reader.distro().map(str::to_owned),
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
        let _ = writeln!(
            out,
            "file      {}  ({}, storage {}{})",
            f.path.display(),
            f.format,
            f.storage,
            f.distro
                .as_deref()
                .map_or_else(String::new, |d| format!(", distro {d}"))
        );
    }
    match info.start_ns {
        Some(ns) => {
            let _ = writeln!(
                out,
                "start     {}.{:09} s",
                ns / 1_000_000_000,
                ns % 1_000_000_000
            );
        }
        None => out.push_str("start     (no messages)\n"),
    }
    let _ = writeln!(out, "duration  {:.3} s", info.duration_s);
    let _ = writeln!(out, "messages  {}", info.message_count);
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
    let _ = writeln!(
        out,
        "\n{:<name_w$}  {:<type_w$}  {:>9}  definition",
        "topic", "type", "count"
    );
    for t in &info.topics {
        let _ = writeln!(
            out,
            "{:<name_w$}  {:<type_w$}  {:>9}  {}",
            t.name,
            t.type_name,
            t.count,
            t.definition.name()
        );
    }
    let a = &info.accounting;
    if !info.losses.is_empty() || a.skipped > 0 {
        let _ = writeln!(
            out,
            "\nread {} of {} declared messages; {} undecodable; {}{} lost",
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
    out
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
