//! Hostile header stamps and log times for every command that takes a log
//! (issue 13): a small simulated log (3 robots, 8 s, 1200 messages), its
//! stamps or log times rewritten, run through `info`, `info --json`,
//! `info --scan --json`, `analyze --report --rrd`, `tune --grid` and
//! `calibrate`. Each run must end within 10 s (an earlier `analyze --rrd`
//! took 89-120 s on such logs: the drawing's work grew with the stamps'
//! span), never panic, exit with a documented code (0 ok, 1 failure with an
//! error naming the log, 2 some input unusable, 3 model misfit, 4 nothing
//! judged), and no JSON it writes may hold a negative or NaN time or one
//! beyond the log's span, and none prints NaN. A fragment `calibrate`
//! proposes is a mission the same analysis accepts; with no sample it fails
//! and says why. Where a wild stamp was planted, the report's skips count it
//! as off its robot's clock.
//!
//! A `header.stamp` is `int32` seconds and `uint32` nanoseconds: 2^62 ns
//! (4.6e18) does not fit (the largest is about 2.1e18 ns). It stands here
//! as what a recorder that truncated it to `int32` seconds writes (1980),
//! beside the largest stamp there is (i32::MAX s and u32::MAX ns, an
//! out-of-range nanosecond field too).
//!
//! The variants are built here, from the records `meshwatch_ingest` reads,
//! with its `LogWriter`, or byte by byte (`tests/it/mcap.rs`) where the
//! chunks themselves must be out of order; a log with no record at all
//! joins them (issue 13's crash: a drawing of no robot). Each is also drawn
//! in this process through the library. Two variants the product gets wrong
//! today are checked by an ignored test that says what is wrong.
//!
//! Runtime: the file's tests (10 variants through 7 runs each, 12 drawn in
//! process) take 2-10 s on 2 cores (idle to busy) with the debug binary;
//! the ignored one 3 s.

use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use meshwatch::{AnalyzeOptions, MissionOptions};
use meshwatch_analyze::{Broadcast, Header, Odometry, PoseStamped, Status};
use meshwatch_ingest::{open, schema_text, Format, LogSource, LogWriter, Message, RosMessage};
use meshwatch_viz::{DrawOptions, Drawing, Sink};
use serde_json::Value;

use crate::common::{meshwatch, run_ok, scratch};
use crate::mcap;
use crate::realdata::{bad_times, in_parallel, rerun, Run};

/// How long one run may take.
const TIME_LIMIT: Duration = Duration::from_secs(10);

/// The records of the base log (topic, log time, message) and its metadata
/// (the mission, the ground truth).
struct Base {
    records: Vec<(String, u64, Message)>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// The base log: `simulate turtlebot_exp_n5` with 3 robots over 8 s, made
/// once per test run.
fn base() -> &'static Base {
    static BASE: OnceLock<Base> = OnceLock::new();
    BASE.get_or_init(|| {
        let path = scratch("stamps-base").join("base.mcap");
        run_ok(
            meshwatch()
                .args(["simulate", "turtlebot_exp_n5", "--robots", "3"])
                .args(["--duration", "8", "--seed", "1", "--quiet", "--out"])
                .arg(&path),
        );
        let mut base = Base {
            records: Vec::new(),
            metadata: BTreeMap::new(),
        };
        let mut reader = open(&path).expect("the base log opens");
        base.metadata.clone_from(reader.metadata());
        for r in reader.by_ref().map(|r| r.expect("the base log reads")) {
            base.records
                .push((r.topic.to_string(), r.log_time_ns, r.message));
        }
        base
    })
}

fn header(m: &mut Message) -> Option<&mut Header> {
    match m {
        Message::Broadcast(b) => Some(&mut b.header),
        Message::Odometry(o) => Some(&mut o.header),
        Message::Pose(p) => Some(&mut p.header),
        Message::Status(s) => Some(&mut s.header),
        _ => None,
    }
}

/// A rewritten base log: the records, and what its report must say.
struct Variant {
    name: &'static str,
    records: Vec<(String, u64, Message)>,
    /// Stamps on a robot's clock planted off it, which the report must
    /// count as such (`None`: not counted here).
    planted: Option<u64>,
    /// Every stamp keeps to its robot's clock (mapped onto the log's time
    /// base): the report's duration is the base log's.
    honest: bool,
    /// What the report must find every robot's clock to be: `log` (the
    /// base's wall clock, whatever was planted) or `mapped` (simulation
    /// time); `None`: not checked.
    clock: Option<&'static str>,
    /// Written byte by byte in chunks of this many records, the chunks in
    /// reverse order, with no summary (else: `LogWriter`, one chunk).
    reversed_chunks: Option<usize>,
}

/// The base log with the stamp of record `i` of `n` set by `f` (`None`
/// keeps it); every changed stamp counts as planted when `wild` (each is
/// on a robot's clock: a true pose on its robot's, with which the replay
/// puts it on the log's time base).
fn restamped(
    name: &'static str,
    wild: bool,
    f: impl Fn(usize, usize, (i32, u32)) -> Option<(i32, u32)>,
) -> Variant {
    let n = base().records.len();
    let mut planted = 0;
    let records = base()
        .records
        .iter()
        .enumerate()
        .map(|(i, (topic, t, m))| {
            let mut m = m.clone();
            if let Some(h) = header(&mut m) {
                if let Some((sec, nanosec)) = f(i, n, (h.stamp.sec, h.stamp.nanosec)) {
                    (h.stamp.sec, h.stamp.nanosec) = (sec, nanosec);
                    planted += u64::from(wild);
                }
            }
            (topic.clone(), *t, m)
        })
        .collect();
    Variant {
        name,
        records,
        planted: Some(planted),
        honest: !wild,
        clock: Some(if wild { "log" } else { "mapped" }),
        reversed_chunks: None,
    }
}

/// The base log with the log times of the records changed by `f` and
/// reordered by `order`; the stamps kept.
fn relogged(
    name: &'static str,
    f: impl Fn(usize, usize, u64) -> u64,
    order: impl FnOnce(&mut Vec<(String, u64, Message)>),
) -> Variant {
    let n = base().records.len();
    let mut records: Vec<_> = base()
        .records
        .iter()
        .enumerate()
        .map(|(i, (topic, t, m))| (topic.clone(), f(i, n, *t), m.clone()))
        .collect();
    order(&mut records);
    Variant {
        name,
        records,
        planted: Some(0),
        honest: true,
        clock: Some("log"),
        reversed_chunks: None,
    }
}

/// The record, half-way through, that a single wild stamp is planted on:
/// the first from there that `pick` picks.
fn halfway(pick: impl Fn(&str, &Message) -> bool) -> usize {
    let records = &base().records;
    (records.len() / 2..records.len())
        .find(|&i| pick(&records[i].0, &records[i].2))
        .expect("the base log has such a record in its second half")
}

/// A fixed permutation of `records` (a linear congruential shuffle: no
/// randomness crate for one test).
fn shuffle<T>(records: &mut [T]) {
    let mut state: u64 = 13;
    for i in (1..records.len()).rev() {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        records.swap(i, (state >> 33) as usize % (i + 1));
    }
}

/// 2^62 ns as a recorder that truncates its seconds to `int32` stamps it.
const TRUNCATED_2_POW_62: (i32, u32) = (
    ((1u64 << 62) / 1_000_000_000) as u32 as i32,
    ((1u64 << 62) % 1_000_000_000) as u32,
);

/// Seconds between the simulated log's wall clock and a simulator's clock
/// (the Nav2 run's stamps are 928-1025 s against log times of 1.78e9 s).
const SIM_TIME_OFFSET_S: i32 = 1_767_224_000;

/// Stamps that run 20 times faster than the log's clock from the first
/// one: each step within the guard's slack of the last, 150 s ahead by the
/// end of an 8 s log.
fn fast_clock() -> Variant {
    let t0 = stamp_ns(base().records[0].2.clone());
    Variant {
        planted: None,
        honest: false,
        clock: None,
        ..restamped("fast_clock", false, move |_, _, (sec, nanosec)| {
            let t = i64::from(sec) * 1_000_000_000 + i64::from(nanosec);
            let fast = t0 + (t - t0) * 20;
            Some(((fast / 1_000_000_000) as i32, (fast % 1_000_000_000) as u32))
        })
    }
}

fn stamp_ns(mut m: Message) -> i64 {
    let stamp = header(&mut m).expect("a schema message").stamp;
    i64::from(stamp.sec) * 1_000_000_000 + i64::from(stamp.nanosec)
}

/// The log's mission and nothing else: no robot, no message.
fn no_records() -> Variant {
    Variant {
        records: vec![],
        honest: false,
        clock: None,
        ..relogged("no_records", |_, _, t| t, |_| {})
    }
}

/// The variants the product gets wrong today (see the ignored test).
const KNOWN_BUGS: &[&str] = &["fast_clock"];

fn variants() -> Vec<Variant> {
    let half = |i: usize, n: usize| i >= n / 2;
    // A broadcast (a message every observer hears), a true pose.
    let one = halfway(|_, m| matches!(m, Message::Broadcast(_)));
    let truth = halfway(|topic, _| topic.starts_with("/ground_truth/"));
    vec![
        restamped("back_to_zero", true, |i, n, _| half(i, n).then_some((0, 0))),
        restamped("negative", true, |i, n, (s, ns)| {
            half(i, n).then_some((-s, ns))
        }),
        restamped("int32_max", true, |i, _, _| {
            (i == one).then_some((i32::MAX, u32::MAX))
        }),
        restamped("truth_stamp_int32_max", true, |i, _, _| {
            (i == truth).then_some((i32::MAX, 0))
        }),
        restamped("truncated_2_pow_62_ns", true, |i, _, _| {
            (i == one).then_some(TRUNCATED_2_POW_62)
        }),
        restamped("sim_time", false, |_, _, (s, ns)| {
            Some((s - SIM_TIME_OFFSET_S, ns))
        }),
        relogged(
            "log_time_2_pow_62_ns",
            |i, _, t| if i == one { 1 << 62 } else { t },
            |_| {},
        ),
        relogged("log_times_shuffled", |_, _, t| t, |r| shuffle(r)),
        relogged(
            "log_times_reversed",
            |_, _, t| t,
            |r: &mut Vec<_>| r.reverse(),
        ),
        Variant {
            reversed_chunks: Some(100),
            ..relogged("chunks_out_of_order", |_, _, t| t, |_| {})
        },
        fast_clock(),
        no_records(),
    ]
}

/// Writes one record of the log schema with `LogWriter`.
fn write_record(w: &mut LogWriter, topic: &str, t: u64, m: &Message) {
    match m {
        Message::Broadcast(b) => w.write(topic, t, b),
        Message::Odometry(o) => w.write(topic, t, &**o),
        Message::Pose(p) => w.write(topic, t, p),
        Message::Status(s) => w.write(topic, t, s),
        _ => return,
    }
    .expect("the record is written");
}

/// A record's CDR payload.
fn payload(m: &Message) -> Vec<u8> {
    let mut out = Vec::new();
    match m {
        Message::Broadcast(b) => b.encode(&mut out),
        Message::Odometry(o) => o.encode(&mut out),
        Message::Pose(p) => p.encode(&mut out),
        Message::Status(s) => s.encode(&mut out),
        _ => {}
    }
    out
}

impl Variant {
    /// Writes the variant to `dir/NAME.mcap`.
    fn write(&self, dir: &Path) -> PathBuf {
        let path = dir.join(format!("{}.mcap", self.name));
        let mut w = LogWriter::create(&path, Format::Mcap).expect("the log can be created");
        for (name, map) in &base().metadata {
            w.write_metadata(name, map).expect("metadata is written");
        }
        let Some(per_chunk) = self.reversed_chunks else {
            for (topic, t, m) in &self.records {
                write_record(&mut w, topic, *t, m);
            }
            w.finish().expect("the log is finished");
            return path;
        };
        // The metadata records of a LogWriter file, then schemas, channels
        // and chunks built here.
        w.finish().expect("the log is finished");
        let written = std::fs::read(&path).expect("the log was written");
        let mut file = mcap::start();
        for top in mcap::walk(&written).iter().filter(|r| r.opcode == 0x0C) {
            file.extend_from_slice(&written[top.offset..top.body_range().end]);
        }
        let mut channels: BTreeMap<&str, u16> = BTreeMap::new();
        let types = [
            Broadcast::TYPE_NAME,
            Odometry::TYPE_NAME,
            PoseStamped::TYPE_NAME,
            Status::TYPE_NAME,
        ];
        for (id, ty) in (1u16..).zip(types) {
            let text = schema_text(ty).expect("a bundled schema");
            file.extend(mcap::schema(id, ty, "ros2msg", text.as_bytes()));
        }
        for (topic, _, m) in &self.records {
            let next = channels.len() as u16 + 1;
            if !channels.contains_key(topic.as_str()) {
                channels.insert(topic.as_str(), next);
                let schema = types
                    .iter()
                    .position(|t| *t == m.type_name())
                    .expect("a schema type");
                file.extend(mcap::channel(next, schema as u16 + 1, topic));
            }
        }
        let chunks: Vec<Vec<u8>> = self
            .records
            .chunks(per_chunk)
            .map(|piece| {
                let mut body = Vec::new();
                for (k, (topic, t, m)) in piece.iter().enumerate() {
                    body.extend(mcap::message(
                        channels[topic.as_str()],
                        k as u32,
                        *t,
                        &payload(m),
                    ));
                }
                let times = piece.iter().map(|r| r.1);
                let span = (times.clone().min().unwrap_or(0), times.max().unwrap_or(0));
                mcap::plain_chunk(span, &body)
            })
            .collect();
        for chunk in chunks.iter().rev() {
            file.extend_from_slice(chunk);
        }
        std::fs::write(&path, mcap::finish(file, &[])).expect("scratch is writable");
        path
    }
}

// ------------------------------------------------------------------ runs

/// The mission keys every replaying command gets: a window of 10 steps, so
/// that 8 s leave calibrate samples after its 3-window settling.
const SET: [&str; 2] = ["--set", "detector.ell=10"];

/// Runs every command on the variant written at `log`; the problems found.
fn check_variant(v: &Variant, log: &Path, dir: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    let mut report = |run: &Run, mut extra: Vec<String>| {
        let mut found = run.problems(log, TIME_LIMIT);
        found.append(&mut extra);
        if !found.is_empty() {
            problems.push(format!("{}: {}", v.name, run.describe(&found)));
        }
    };
    let path = |name: &str| dir.join(name).into_os_string();
    let cmd = |args: &[&OsStr]| Run::of(args, TIME_LIMIT);
    let log = log.as_os_str();

    let text = cmd(&["info".as_ref(), log]);
    report(&text, vec![]);
    let mut span_s = f64::INFINITY;
    for scan in [false, true] {
        let mut args: Vec<&OsStr> = vec!["info".as_ref(), "--json".as_ref(), log];
        if scan {
            args.push("--scan".as_ref());
        }
        let run = cmd(&args);
        let mut extra = Vec::new();
        if matches!(run.code, Some(0 | 2)) {
            match serde_json::from_str::<Value>(&run.stdout) {
                Ok(info) => {
                    span_s = info["duration_s"].as_f64().unwrap_or(f64::NAN);
                    extra.extend(bad_times(&info, f64::INFINITY));
                }
                Err(e) => extra.push(format!("no JSON: {e}")),
            }
        } else {
            extra.push("info does not describe the log".into());
        }
        report(&run, extra);
    }
    // A time may round up past the log's span by a step at most.
    let bound_s = span_s + 0.2;

    let (json, rrd) = (path("report.json"), path("drawing.rrd"));
    let run = cmd(&[
        "analyze".as_ref(),
        log,
        SET[0].as_ref(),
        SET[1].as_ref(),
        "--report".as_ref(),
        &json,
        "--rrd".as_ref(),
        &rrd,
        "-q".as_ref(),
    ]);
    let mut extra = Vec::new();
    if matches!(run.code, Some(0 | 2 | 3 | 4)) {
        match std::fs::read_to_string(&json).map(|t| serde_json::from_str::<Value>(&t)) {
            Ok(Ok(r)) => {
                extra.extend(bad_times(&r, bound_s));
                let off = off_clock(&r);
                if v.planted.is_some_and(|n| n != off) {
                    extra.push(format!(
                        "{off} stamps set aside as off their robot's clock, {:?} planted: {}",
                        v.planted, r["messages"]["skipped"]
                    ));
                }
                if r["messages"]["read"] != v.records.len() {
                    extra.push(format!("read {} messages", r["messages"]["read"]));
                }
                let clocks = r["clocks"]["robots"]
                    .as_object()
                    .cloned()
                    .unwrap_or_default();
                let wrong: Vec<_> = clocks
                    .iter()
                    .filter(|(_, c)| v.clock.is_some_and(|k| c["clock"] != k))
                    .collect();
                if !wrong.is_empty() {
                    extra.push(format!("clocks {wrong:?}, expected {:?}", v.clock));
                }
                let duration = r["duration_s"].as_f64().unwrap_or(f64::NAN);
                let (first, last) = (
                    base().records[0].1,
                    base().records.last().expect("records").1,
                );
                let span = (last - first) as f64 / 1e9;
                if v.honest && (duration - span).abs() > 0.5 {
                    extra.push(format!(
                        "analysed {duration} s of the {span} s the robots' clocks span"
                    ));
                }
            }
            _ => extra.push("no JSON report".into()),
        }
        if std::fs::metadata(&rrd).map_or(true, |m| m.len() == 0) {
            extra.push("no .rrd".into());
        }
    }
    report(&run, extra);

    let csv = path("tune.csv");
    let tune = cmd(&[
        "tune".as_ref(),
        log,
        SET[0].as_ref(),
        SET[1].as_ref(),
        "--grid".as_ref(),
        "detector.tau=2,3".as_ref(),
        "--out".as_ref(),
        &csv,
        "-q".as_ref(),
    ]);
    let mut extra = Vec::new();
    if tune.code == Some(0) {
        let table = std::fs::read_to_string(&csv).unwrap_or_default();
        extra.extend(bad_columns(&table, bound_s));
    }
    report(&tune, extra);

    let cal = path("calibration.json");
    let calibrate = cmd(&[
        "calibrate".as_ref(),
        log,
        SET[0].as_ref(),
        SET[1].as_ref(),
        "--out".as_ref(),
        &cal,
    ]);
    let mut extra = Vec::new();
    match calibrate.code {
        Some(0) => {
            match std::fs::read_to_string(&cal).map(|t| serde_json::from_str::<Value>(&t)) {
                Ok(Ok(c)) => extra.extend(bad_times(&c, bound_s)),
                _ => extra.push("no JSON calibration".into()),
            }
            extra.extend(fragment_problems(&calibrate.stdout, log, dir));
        }
        Some(1) => {} // `problems` holds it to a one-line error naming the log
        code => extra.push(format!("calibrate exits {code:?}")),
    }
    report(&calibrate, extra);
    println!(
        "{:<22} info {:?} analyze {:?} ({:.2} s) tune {:?} calibrate {:?}, {:?} planted",
        v.name,
        text.code,
        run.code,
        run.elapsed.as_secs_f64(),
        tune.code,
        calibrate.code,
        v.planted
    );
    problems
}

/// The messages the report set aside as stamped off their robot's clock.
fn off_clock(report: &Value) -> u64 {
    report["messages"]["skipped"]
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(reason, _)| reason.starts_with("header.stamp off"))
        .map(|(_, n)| n.as_u64().unwrap_or(0))
        .sum()
}

/// Cells of a tune table's time columns (`*_s`) that are not empty and
/// not a time within `[0, bound_s]`; any NaN cell.
fn bad_columns(table: &str, bound_s: f64) -> Vec<String> {
    let mut lines = table.lines();
    let head: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let mut bad = Vec::new();
    if head.len() < 2 {
        bad.push(format!("no table: {table:?}"));
    }
    for line in lines {
        for (col, cell) in head.iter().zip(line.split(',')) {
            let time = col.ends_with("_s") && !cell.is_empty();
            let ok = |t: f64| t.is_finite() && (0.0..=bound_s).contains(&t);
            if cell.contains("NaN") || (time && !cell.parse().is_ok_and(ok)) {
                bad.push(format!("tune: {col} = {cell}"));
            }
        }
    }
    bad
}

/// What is wrong with the mission fragment calibrate printed: it must be
/// TOML the same analysis accepts as `--mission`.
fn fragment_problems(stdout: &str, log: &OsStr, dir: &Path) -> Vec<String> {
    let Some(at) = stdout.find("\n[detector]") else {
        return vec![format!("no mission fragment in {stdout:?}")];
    };
    let fragment = dir.join("fragment.toml");
    std::fs::write(&fragment, &stdout[at..]).expect("scratch is writable");
    let run = Run::of(
        &[
            "analyze".as_ref(),
            log,
            SET[0].as_ref(),
            SET[1].as_ref(),
            "--mission".as_ref(),
            fragment.as_os_str(),
            "-q".as_ref(),
        ],
        TIME_LIMIT,
    );
    if matches!(run.code, Some(0 | 2 | 3 | 4)) {
        vec![]
    } else {
        vec![format!(
            "the fragment {:?} is refused: {}",
            &stdout[at..],
            run.describe(&[])
        )]
    }
}

/// Writes and checks the variants `pick` picks, on a few threads, into
/// scratch directory `case`; fails with every problem found.
fn assert_variants_pass(case: &str, pick: impl Fn(&str) -> bool) {
    let dir = scratch(case);
    let variants: Vec<Variant> = variants().into_iter().filter(|v| pick(v.name)).collect();
    let problems: Vec<String> = in_parallel(&variants, |_, v| {
        let dir = dir.join(v.name);
        std::fs::create_dir_all(&dir).expect("scratch is writable");
        let log = v.write(&dir);
        check_variant(v, &log, &dir)
    })
    .into_iter()
    .flatten()
    .collect();
    assert!(
        problems.is_empty(),
        "{} problems:\n{}",
        problems.len(),
        problems.join("\n\n")
    );
}

#[test]
fn hostile_stamps_and_log_times_through_every_command() {
    assert_variants_pass("stamps", |name| !KNOWN_BUGS.contains(&name));
}

/// Reproduce: `cargo test --test it stamps::known -- --ignored`, or by hand
/// with the files this writes under target/tmp/meshwatch/stamps-known/.
#[test]
#[ignore = "limitation: fast_clock: stamps running 20x the log's clock are all \
            accepted (the guard bounds each step, not the drift; telling a fast clock \
            from latency needs the clock's rate, which the clock map does not \
            measure), and the report's times reach 150 s of an 8 s log"]
fn known_stamp_bugs_through_every_command() {
    assert_variants_pass("stamps-known", |name| KNOWN_BUGS.contains(&name));
}

/// The drawing's half of the path that the fuzz target `analyze_replay`
/// stops short of (fuzz/fuzz_targets/analyze_replay.rs says why): every
/// variant replayed and drawn in this process, through the library as
/// `analyze --rrd` does it, each within the time limit, into an `.rrd` that
/// `rerun rrd verify` accepts (when the venv has it).
#[test]
fn every_variant_is_drawn_in_process_within_the_limit() {
    let dir = scratch("stamps-drawn");
    let variants = variants();
    let drawn: Vec<Result<PathBuf, String>> = in_parallel(&variants, |_, v| {
        let log = v.write(&dir);
        let rrd = dir.join(format!("{}.rrd", v.name));
        let options = AnalyzeOptions {
            logs: vec![LogSource::path(&log)],
            mission: MissionOptions {
                sets: vec![SET[1].to_string()],
                ..MissionOptions::default()
            },
            ..AnalyzeOptions::default()
        };
        let sink = Sink::Rrd(rrd.clone());
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut drawing = Drawing::new(vec![sink], "stamps", DrawOptions::default());
            let drawn = meshwatch::analyze(&options, Some(&mut drawing), &mut ())
                .and_then(|outcome| meshwatch::finish_drawing(&outcome, drawing));
            let _ = done.send(drawn.map_err(|e| format!("{e:#}")));
        });
        match finished.recv_timeout(TIME_LIMIT) {
            Err(_) => Err(format!("{}: not drawn within {TIME_LIMIT:?}", v.name)),
            Ok(Err(e)) => Err(format!("{}: {e}", v.name)),
            Ok(Ok(stats)) if stats.iter().all(|s| s.bytes.unwrap_or(0) > 0) => Ok(rrd),
            Ok(Ok(stats)) => Err(format!("{}: an empty drawing {stats:?}", v.name)),
        }
    });
    let problems: Vec<&String> = drawn.iter().filter_map(|d| d.as_ref().err()).collect();
    assert!(problems.is_empty(), "{problems:#?}");
    let Some(rerun) = rerun() else { return };
    let rrds: Vec<&PathBuf> = drawn.iter().filter_map(|d| d.as_ref().ok()).collect();
    run_ok(
        std::process::Command::new(rerun)
            .args(["rrd", "verify"])
            .args(rrds),
    );
}

#[test]
fn the_variants_plant_what_they_say() {
    let n = base().records.len() as u64;
    let planted: BTreeMap<&str, u64> = variants()
        .iter()
        .filter_map(|v| Some((v.name, v.planted?)))
        .collect();
    assert_eq!(n, 1200);
    assert!(
        (1..=n / 2 + 1).contains(&planted["back_to_zero"]),
        "{planted:?}"
    );
    assert_eq!(planted["int32_max"], 1);
    assert_eq!(planted["sim_time"], 0);
    assert_eq!(TRUNCATED_2_POW_62, (316_718_722, 427_387_904));
}
