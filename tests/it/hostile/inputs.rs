//! The inputs of the hostile cases: the good logs they start from (a small
//! simulated log, the sample), and the ways to break them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use meshwatch_analyze::{Broadcast, Header, Time};
use meshwatch_ingest::CdrError;
use meshwatch_ingest::{open, Format, LogWriter, Message, RosMessage};

use super::harness::Built;
use crate::common;
use crate::mcap;

// ------------------------------------------------------------------ base logs

pub(crate) fn simulate(out: &Path, format: &str) {
    common::run_ok(
        common::meshwatch()
            .args([
                "simulate",
                "turtlebot_exp_n5",
                "--duration",
                "10",
                "--seed",
                "1",
                "--quiet",
                "--format",
                format,
                "--out",
            ])
            .arg(out),
    );
}

/// A small simulated log: five TurtleBots, 10 s (made once per run).
pub(crate) fn base_mcap() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let path = common::scratch("hostile-base-mcap").join("base.mcap");
        simulate(&path, "mcap");
        path
    })
}

/// The same run as a rosbag2 directory with sqlite3 storage.
pub(crate) fn base_bag() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let path = common::scratch("hostile-base-bag").join("bag");
        simulate(&path, "rosbag2-sqlite3");
        path
    })
}

pub(crate) fn sample() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_logs/turtlebot_exp_n5.mcap")
}

/// The records and metadata of a good log.
pub(crate) struct Log {
    pub records: Vec<(String, u64, Message)>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

pub(crate) fn base_log() -> &'static Log {
    static LOG: OnceLock<Log> = OnceLock::new();
    LOG.get_or_init(|| {
        let mut reader = open(base_mcap()).expect("the base log opens");
        let metadata = reader.metadata().clone();
        let records = (&mut reader)
            .map(|r| {
                let r = r.expect("the base log reads");
                (r.topic.to_string(), r.log_time_ns, r.message)
            })
            .collect();
        Log { records, metadata }
    })
}

impl Log {
    pub(crate) fn start(&self) -> u64 {
        self.records[0].1
    }
}

/// A payload written as-is under the schema of `M` (the bundled one).
pub(crate) struct Raw<M>(Vec<u8>, std::marker::PhantomData<M>);

impl<M: RosMessage> RosMessage for Raw<M> {
    const TYPE_NAME: &'static str = M::TYPE_NAME;

    fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.0);
    }

    fn decode_into(&mut self, bytes: &[u8]) -> Result<(), CdrError> {
        self.0 = bytes.to_vec();
        Ok(())
    }
}

pub(crate) fn raw<M: RosMessage>(bytes: Vec<u8>) -> Raw<M> {
    Raw(bytes, std::marker::PhantomData)
}

/// One record to write: a log-schema message, or a raw payload.
// Odometry makes `Message` large; the records of these small logs are few.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Out {
    Msg(Message),
    RawBroadcast(Vec<u8>),
}

/// Writes `records` (and the base log's metadata) with [`LogWriter`].
pub(crate) fn write_log(
    path: &Path,
    format: Format,
    records: impl IntoIterator<Item = (String, u64, Out)>,
) {
    write_log_with(path, format, &base_log().metadata, records);
}

pub(crate) fn write_log_with(
    path: &Path,
    format: Format,
    metadata: &BTreeMap<String, BTreeMap<String, String>>,
    records: impl IntoIterator<Item = (String, u64, Out)>,
) {
    let mut w = LogWriter::create(path, format).expect("the log can be created");
    for (name, map) in metadata {
        w.write_metadata(name, map).expect("metadata is written");
    }
    for (topic, t, out) in records {
        let r = match &out {
            Out::Msg(Message::Broadcast(m)) => w.write(&topic, t, m),
            Out::Msg(Message::Odometry(m)) => w.write(&topic, t, &**m),
            Out::Msg(Message::Pose(m)) => w.write(&topic, t, m),
            Out::Msg(Message::Status(m)) => w.write(&topic, t, m),
            Out::Msg(_) => continue,
            Out::RawBroadcast(bytes) => w.write(&topic, t, &raw::<Broadcast>(bytes.clone())),
        };
        r.expect("the record is written");
    }
    w.finish().expect("the log is finished");
}

/// The base log's records, transformed (`None` drops one).
pub(crate) fn rewritten(f: impl Fn(&str, u64, &Message) -> Option<(u64, Message)>) -> Records {
    base_log()
        .records
        .iter()
        .filter_map(|(topic, t, m)| f(topic, *t, m).map(|(t, m)| (topic.clone(), t, Out::Msg(m))))
        .collect()
}

pub(crate) fn encode<M: RosMessage>(m: &M) -> Vec<u8> {
    let mut out = Vec::new();
    m.encode(&mut out);
    out
}

pub(crate) fn broadcast(sec: i32, sender: &str, receiver: &str) -> Broadcast {
    Broadcast {
        header: Header {
            stamp: Time { sec, nanosec: 0 },
            frame_id: "world".into(),
        },
        sender: sender.into(),
        receiver: receiver.into(),
        position: [1.0, 2.0, 0.0],
        velocity: [0.1, 0.0, 0.0],
        obstacles: vec![[3.0, 3.0, 0.0]],
        neighbors: vec!["robot1".into()],
    }
}

/// The base log with one raw payload on `/robot1/received` 2 s in.
pub(crate) fn with_bad_broadcast(dir: &Path, payload: Vec<u8>) -> Built {
    let log = base_log();
    let t = log.start() + 2_000_000_000 + 1;
    let mut records = rewritten(|_, t, m| Some((t, m.clone())));
    records.push(("/robot1/received".into(), t, Out::RawBroadcast(payload)));
    records.sort_by_key(|r| r.1);
    let path = dir.join("log.mcap");
    write_log(&path, Format::Mcap, records);
    Built::new(dir, path)
        .var("topic", "/robot1/received")
        .var("log_time", t)
}

// ------------------------------------------------------------------ MCAP bytes

pub(crate) fn sample_bytes() -> Vec<u8> {
    std::fs::read(sample()).expect("the sample log is there")
}

/// `bytes` written to `dir/name`.
pub(crate) fn file(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).expect("scratch is writable");
    path
}

/// The sample log cut to `fraction` of its bytes.
pub(crate) fn cut_sample(case: &str, fraction: f64) -> Built {
    let dir = common::scratch(case);
    let bytes = sample_bytes();
    let n = (bytes.len() as f64 * fraction) as usize;
    let path = file(&dir, "cut.mcap", &bytes[..n]);
    Built::new(&dir, path)
}

/// The sample log with the body of its third chunk changed by `f`.
pub(crate) fn patch_third_chunk(case: &str, f: impl FnOnce(&mut [u8])) -> Built {
    let dir = common::scratch(case);
    let mut bytes = sample_bytes();
    let chunk = mcap::chunks(&bytes)[2];
    f(&mut bytes[chunk.body_range()]);
    let path = file(&dir, "patched.mcap", &bytes);
    Built::new(&dir, path)
}

/// Good broadcasts on `/robot1/received` and `/robot2/received` as message
/// records of channels 1 and 2 (schema 1, the bundled Broadcast).
pub(crate) fn good_records(start: u64, n: u32) -> Vec<u8> {
    let mut out = Vec::new();
    for k in 0..n {
        let t = start + u64::from(k) * 100_000_000;
        let sec = (t / 1_000_000_000) as i32;
        out.extend(mcap::message(
            1,
            k,
            t,
            &encode(&broadcast(sec, "robot2", "robot1")),
        ));
        out.extend(mcap::message(
            2,
            k,
            t,
            &encode(&broadcast(sec, "robot1", "robot2")),
        ));
    }
    out
}

pub(crate) const T0: u64 = 1_000_000_000_000_000_000;

/// A file of its own: the bundled Broadcast schema and channels 1 and 2,
/// then `body` (records of the data section), unchunked, no summary.
pub(crate) fn handmade(body: &[u8]) -> Vec<u8> {
    let text = meshwatch_ingest::schema_text(Broadcast::TYPE_NAME).expect("bundled");
    let mut f = mcap::start();
    f.extend(mcap::schema(
        1,
        Broadcast::TYPE_NAME,
        "ros2msg",
        text.as_bytes(),
    ));
    f.extend(mcap::channel(1, 1, "/robot1/received"));
    f.extend(mcap::channel(2, 1, "/robot2/received"));
    f.extend_from_slice(body);
    mcap::finish(f, &[])
}

/// A handmade file with a channel `topic` of type `type_name`, embedding
/// `schema` (`encoding` ros2msg or ros2idl), one message on it 1 s in, and
/// good broadcasts around it.
pub(crate) fn handmade_typed(
    dir: &Path,
    topic: &str,
    type_name: &str,
    encoding: &str,
    schema: &[u8],
) -> Built {
    let mut body = mcap::schema(7, type_name, encoding, schema);
    body.extend(mcap::channel(7, 7, topic));
    body.extend(good_records(T0, 5));
    let t = T0 + 1_000_000_000 + 1;
    // A broadcast its topic's robot received, in case the type is ours.
    let receiver = topic
        .trim_start_matches('/')
        .split('/')
        .next()
        .unwrap_or("");
    body.extend(mcap::message(
        7,
        0,
        t,
        &encode(&broadcast(1, "robot2", receiver)),
    ));
    body.extend(good_records(T0 + 2_000_000_000, 5));
    let path = file(dir, "typed.mcap", &handmade(&body));
    Built::new(dir, path)
        .var("topic", topic)
        .var("type", type_name)
        .var("log_time", t)
}

/// A schema of `depth` ros2msg sections, each type holding the next.
pub(crate) fn nested_msg_schema(depth: usize) -> String {
    let mut s = String::from("deep_pkg/T1 next\n");
    for i in 1..depth {
        s.push_str(&format!(
            "{}\nMSG: deep_pkg/T{i}\ndeep_pkg/T{} next\n",
            "=".repeat(40),
            i + 1
        ));
    }
    s.push_str(&format!(
        "{}\nMSG: deep_pkg/T{depth}\nint32 x\n",
        "=".repeat(40)
    ));
    s
}

// ------------------------------------------------------------------ rosbag2

/// A copy of the base bag in `dir/bag`.
pub(crate) fn copy_bag(dir: &Path) -> PathBuf {
    let bag = dir.join("bag");
    std::fs::create_dir_all(&bag).expect("scratch is writable");
    for entry in std::fs::read_dir(base_bag()).expect("the base bag is there") {
        let entry = entry.expect("a directory entry");
        std::fs::copy(entry.path(), bag.join(entry.file_name())).expect("copies");
    }
    bag
}

/// `metadata.yaml` with the bag-wide `message_count` (the one indented by
/// two spaces) replaced by `f` of it.
pub(crate) fn edit_declared_count(bag: &Path, f: impl Fn(u64) -> u64) -> u64 {
    let path = bag.join("metadata.yaml");
    let text = std::fs::read_to_string(&path).expect("metadata.yaml is there");
    let mut new = None;
    let lines: Vec<String> = text
        .lines()
        .map(|l| match l.strip_prefix("  message_count: ") {
            Some(n) => {
                let n = f(n.trim().parse().expect("a count"));
                new = Some(n);
                format!("  message_count: {n}")
            }
            None => l.to_owned(),
        })
        .collect();
    std::fs::write(&path, lines.join("\n") + "\n").expect("metadata.yaml is written");
    new.expect("metadata.yaml has a bag-wide message_count")
}

/// Records to write: topic, log time, what.
pub(crate) type Records = Vec<(String, u64, Out)>;

/// A `metadata.yaml` for sqlite3 files `files` (name, records).
pub(crate) fn bag_yaml(files: &[(&str, &Records)]) -> String {
    let mut topics: BTreeMap<&str, (&'static str, u64)> = BTreeMap::new();
    let mut all = 0u64;
    for (_, records) in files {
        for (topic, _, out) in records.iter() {
            let ty = match out {
                Out::Msg(Message::Broadcast(_)) | Out::RawBroadcast(_) => Broadcast::TYPE_NAME,
                Out::Msg(Message::Odometry(_)) => "nav_msgs/msg/Odometry",
                Out::Msg(Message::Pose(_)) => "geometry_msgs/msg/PoseStamped",
                Out::Msg(Message::Status(_)) => "meshwatch_msgs/msg/Status",
                Out::Msg(_) => continue,
            };
            topics.entry(topic).or_insert((ty, 0)).1 += 1;
            all += 1;
        }
    }
    let start = files[0].1[0].1;
    let mut y = format!(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: sqlite3\n  duration:\n    nanoseconds: 10000000000\n  starting_time:\n    nanoseconds_since_epoch: {start}\n  message_count: {all}\n  topics_with_message_count:\n"
    );
    for (topic, (ty, n)) in &topics {
        y.push_str(&format!(
            "    - topic_metadata:\n        name: \"{topic}\"\n        type: {ty}\n        serialization_format: cdr\n        offered_qos_profiles: []\n        type_description_hash: \"\"\n      message_count: {n}\n"
        ));
    }
    y.push_str("  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n");
    for (name, _) in files {
        y.push_str(&format!("    - {name}\n"));
    }
    y.push_str("  files:\n");
    for (name, records) in files {
        y.push_str(&format!(
            "    - path: {name}\n      starting_time:\n        nanoseconds_since_epoch: {}\n      duration:\n        nanoseconds: 1\n      message_count: {}\n",
            records[0].1,
            records.len()
        ));
    }
    y.push_str("  custom_data:\n");
    for (name, map) in &base_log().metadata {
        for (k, v) in map {
            let value = serde_json::to_string(v).expect("a string serialises");
            y.push_str(&format!("    \"{name}/{k}\": {value}\n"));
        }
    }
    y.push_str("  ros_distro: meshwatch\n");
    y
}

/// A bag split in two storage files at 5 s, as `ros2 bag record
/// --max-bag-duration` leaves it.
pub(crate) fn split_bag(dir: &Path) -> PathBuf {
    let log = base_log();
    let half = log.start() + 5_000_000_000;
    let first = rewritten(|_, t, m| (t < half).then(|| (t, m.clone())));
    let second = rewritten(|_, t, m| (t >= half).then(|| (t, m.clone())));
    let bag = dir.join("bag");
    std::fs::create_dir_all(&bag).expect("scratch is writable");
    for (name, records) in [("bag_0.db3", &first), ("bag_1.db3", &second)] {
        let part = dir.join(format!("part-{name}"));
        let again = records
            .iter()
            .map(|(topic, t, out)| {
                let Out::Msg(m) = out else {
                    unreachable!("only messages")
                };
                (topic.clone(), *t, Out::Msg(m.clone()))
            })
            .collect::<Vec<_>>();
        write_log(&part, Format::Rosbag2Sqlite3, again);
        let db3 = std::fs::read_dir(&part)
            .expect("the part is a directory")
            .filter_map(Result::ok)
            .map(|e| e.path())
            .find(|p| p.extension().is_some_and(|e| e == "db3"))
            .expect("the part has a .db3");
        std::fs::rename(db3, bag.join(name)).expect("moves");
    }
    let yaml = bag_yaml(&[("bag_0.db3", &first), ("bag_1.db3", &second)]);
    std::fs::write(bag.join("metadata.yaml"), yaml).expect("scratch is writable");
    bag
}

/// An embedded mission: the base log with its `meshwatch/mission` replaced.
pub(crate) fn with_mission(case: &str, mission: &str) -> Built {
    let dir = common::scratch(case);
    let mut metadata = base_log().metadata.clone();
    metadata
        .entry("meshwatch".into())
        .or_default()
        .insert("mission".into(), mission.into());
    let path = dir.join("log.mcap");
    write_log_with(
        &path,
        Format::Mcap,
        &metadata,
        rewritten(|_, t, m| Some((t, m.clone()))),
    );
    Built::new(&dir, path)
}
