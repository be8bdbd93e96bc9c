//! Every public recording of `../shared/realdata/` (issue 13; PROVENANCE.md
//! there: rosbag2's test bags from Dashing to Rolling, a Nav2 TurtleBot run,
//! compressed bags, folders without `metadata.yaml`) through the binary:
//! `info`, `info --json` and `analyze --report --rrd`, each bounded in time,
//! none panicking, each ending with an exit code of the documented set and,
//! for a failure, a one-line error that names the path. Where `analyze`
//! succeeds (0, 2, 3 or 4) its report is JSON whose times are finite and not
//! negative, and its `.rrd` is there and passes `rerun rrd verify`.
//!
//! The recordings are read where they lie, never copied into the project:
//! `<project root>/../shared/realdata`, or `MESHWATCH_REALDATA` when set (the
//! convention of ingest's realdata tests). A user's clone has no shared/:
//! the tests then print that they skipped and pass.
//!
//! The commands run on a few threads at once: the whole file (119
//! recordings, 361 runs of the debug binary, `rerun rrd verify` of 117
//! files) takes 17-23 s on 2 cores with a build or a fuzzer beside (load
//! 3-6); the slowest single run 0.7 s.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::common::{meshwatch, repo_root, scratch};

/// `../shared/realdata` from the project root, or `MESHWATCH_REALDATA`;
/// `None` (and a note) when it is absent.
pub(crate) fn realdata() -> Option<PathBuf> {
    let dir = std::env::var_os("MESHWATCH_REALDATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/realdata"));
    if !dir.is_dir() {
        eprintln!(
            "skipped: no public recordings at {} (MESHWATCH_REALDATA names another folder)",
            dir.display()
        );
        return None;
    }
    Some(dir)
}

/// The recordings under `root`: every `.mcap` and `.db3`, and every folder
/// that is a bag (a `metadata.yaml`, or storage files of its own).
fn recordings(root: &Path) -> Vec<PathBuf> {
    fn visit(dir: &Path, root: &Path, out: &mut Vec<PathBuf>) {
        let entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .expect("realdata is readable")
            .map(|e| e.expect("a directory entry").path())
            .collect();
        let storage = |p: &&PathBuf| {
            p.is_file() && matches!(p.extension().and_then(|e| e.to_str()), Some("mcap" | "db3"))
        };
        let is_bag = dir.join("metadata.yaml").is_file() || entries.iter().any(|p| storage(&p));
        if is_bag && dir != root {
            out.push(dir.to_owned());
        }
        out.extend(entries.iter().filter(storage).cloned());
        for sub in entries.iter().filter(|p| p.is_dir()) {
            visit(sub, root, out);
        }
    }
    let mut out = Vec::new();
    visit(root, root, &mut out);
    out.sort();
    out
}

// ------------------------------------------------------------------ runs

/// How long one run may take on real recordings.
const TIME_LIMIT: Duration = Duration::from_secs(60);

/// What one bounded run of the binary did.
pub(crate) struct Run {
    /// The command line, for messages.
    pub what: String,
    /// How it ended (`code` is `None` when a signal ended it).
    pub status: std::process::ExitStatus,
    pub code: Option<i32>,
    /// Killed at the time limit.
    pub timed_out: bool,
    pub elapsed: Duration,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    /// `meshwatch ARGS`, killed after `limit`; stdout and stderr read as it
    /// runs (on threads, so that a full pipe cannot stall it).
    pub(crate) fn of(args: &[&std::ffi::OsStr], limit: Duration) -> Run {
        let what = format!(
            "meshwatch {}",
            args.iter()
                .map(|a| a.to_string_lossy())
                .collect::<Vec<_>>()
                .join(" ")
        );
        let child = meshwatch()
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("meshwatch starts");
        // A watchdog kills the child (by its id: ours) when it outlives the
        // limit; `wait_with_output` reads both pipes meanwhile.
        let pid = child.id().to_string();
        let (done, finished) = std::sync::mpsc::channel::<()>();
        let watchdog = std::thread::spawn(move || {
            let late = finished.recv_timeout(limit).is_err();
            if late {
                let _ = Command::new("kill").args(["-KILL", &pid]).status();
            }
            late
        });
        let started = Instant::now();
        let out = child
            .wait_with_output()
            .expect("the child can be waited for");
        let elapsed = started.elapsed();
        let _ = done.send(());
        let timed_out = watchdog.join().expect("the watchdog thread");
        Run {
            what,
            status: out.status,
            code: out.status.code(),
            timed_out,
            elapsed,
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }

    /// What is wrong with how the run ended: a panic, a signal, a timeout,
    /// a NaN printed, an exit code outside 0-4, a failure (1) without a
    /// one-line error that names `path`.
    pub(crate) fn problems(&self, path: &Path, limit: Duration) -> Vec<String> {
        let mut problems = Vec::new();
        if self.timed_out {
            problems.push(format!("ran longer than {} s", limit.as_secs()));
        }
        if let Some(sig) = self.status.signal() {
            problems.push(format!("died of signal {sig}"));
        }
        if self.code == Some(101) || self.stderr.contains("panicked") {
            problems.push("panicked".into());
        }
        // JSON cannot hold a NaN (serde_json writes null): the texts can.
        if self.stdout.contains("NaN") || self.stderr.contains("NaN") {
            problems.push("prints NaN".into());
        }
        match self.code {
            Some(0 | 2 | 3 | 4) => {}
            Some(1) => {
                let lines: Vec<&str> = self.stderr.trim().lines().collect();
                let named = self.stderr.contains(&path.display().to_string());
                if lines.len() != 1 || !lines[0].starts_with("meshwatch: error: ") || !named {
                    problems.push("exit 1 without a one-line error naming the path".into());
                }
            }
            code if !self.timed_out => problems.push(format!("exit code {code:?}")),
            _ => {}
        }
        problems
    }

    /// The problems, as a panic message, when there are any.
    pub(crate) fn describe(&self, problems: &[String]) -> String {
        format!(
            "{} ({:.2} s, exit {:?}):\n  - {}\nstdout:\n{}\nstderr:\n{}",
            self.what,
            self.elapsed.as_secs_f64(),
            self.code,
            problems.join("\n  - "),
            self.stdout,
            self.stderr
        )
    }
}

/// Every number under a key ending `_s` (a time, a delay, a window: a
/// number, or lists and maps of them), with the key's path.
pub(crate) fn times(v: &Value) -> Vec<(String, f64)> {
    fn numbers(v: &Value, path: &str, out: &mut Vec<(String, f64)>) {
        match v {
            Value::Number(n) => out.push((path.to_owned(), n.as_f64().unwrap_or(f64::NAN))),
            Value::Array(a) => a
                .iter()
                .enumerate()
                .for_each(|(i, x)| numbers(x, &format!("{path}[{i}]"), out)),
            Value::Object(o) => o
                .iter()
                .for_each(|(k, x)| numbers(x, &format!("{path}/{k}"), out)),
            _ => {}
        }
    }
    fn walk(v: &Value, path: &str, out: &mut Vec<(String, f64)>) {
        match v {
            Value::Array(a) => a
                .iter()
                .enumerate()
                .for_each(|(i, x)| walk(x, &format!("{path}[{i}]"), out)),
            Value::Object(o) => {
                for (k, x) in o {
                    let path = format!("{path}/{k}");
                    if k.ends_with("_s") {
                        numbers(x, &path, out);
                    } else {
                        walk(x, &path, out);
                    }
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(v, "", &mut out);
    out
}

/// The times of `v` that are negative, not finite, or beyond `span_s`.
pub(crate) fn bad_times(v: &Value, span_s: f64) -> Vec<String> {
    times(v)
        .into_iter()
        .filter(|&(_, t)| !t.is_finite() || t < 0.0 || t > span_s)
        .map(|(path, t)| format!("{path} = {t}"))
        .collect()
}

/// The venv's `rerun` (scripts/pyenv.sh makes it; beside
/// `MESHWATCH_PYTHON` when that is set), or `None` with a note: the
/// recordings are checked without it.
pub(crate) fn rerun() -> Option<PathBuf> {
    let python = std::env::var_os("MESHWATCH_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".venv/bin/python"));
    let rerun = python.with_file_name("rerun");
    let skip = std::env::var("MESHWATCH_SKIP_PYTHON").as_deref() == Ok("1");
    if skip || !rerun.exists() {
        eprintln!(
            "skipped rerun rrd verify: no {} (scripts/pyenv.sh installs it)",
            rerun.display()
        );
        return None;
    }
    Some(rerun)
}

/// `meshwatch analyze LOG --report --rrd -q` into `dir`; its report, when
/// it wrote one, and the `.rrd`'s path.
fn analyze(log: &std::ffi::OsStr, dir: &Path) -> (Run, Option<Value>, PathBuf) {
    let (report, rrd) = (dir.join("report.json"), dir.join("drawing.rrd"));
    let run = Run::of(
        &[
            "analyze".as_ref(),
            log,
            "--report".as_ref(),
            report.as_os_str(),
            "--rrd".as_ref(),
            rrd.as_os_str(),
            "-q".as_ref(),
        ],
        TIME_LIMIT,
    );
    let json = std::fs::read_to_string(&report)
        .ok()
        .map(|t| serde_json::from_str(&t).unwrap_or(Value::Null));
    (run, json, rrd)
}

/// The runs of one recording, and the `.rrd` its analysis wrote; the
/// problems found, each with its run.
fn check_recording(log: &Path, dir: &Path) -> (Vec<String>, Option<PathBuf>, Duration) {
    let mut problems = Vec::new();
    let mut note = |run: &Run, mut found: Vec<String>, extra: &mut Vec<String>| {
        found.append(extra);
        if !found.is_empty() {
            problems.push(run.describe(&found));
        }
    };
    let mut slowest = Duration::ZERO;
    let info = Run::of(&["info".as_ref(), log.as_os_str()], TIME_LIMIT);
    note(&info, info.problems(log, TIME_LIMIT), &mut vec![]);
    let json = Run::of(
        &["info".as_ref(), "--json".as_ref(), log.as_os_str()],
        TIME_LIMIT,
    );
    let mut extra = Vec::new();
    if matches!(json.code, Some(0 | 2)) {
        match serde_json::from_str::<Value>(&json.stdout) {
            Ok(v) => extra.extend(bad_times(&v, f64::INFINITY)),
            Err(e) => extra.push(format!("info --json printed no JSON: {e}")),
        }
    }
    note(&json, json.problems(log, TIME_LIMIT), &mut extra);
    let (run, report, rrd) = analyze(log.as_os_str(), dir);
    let mut extra = Vec::new();
    let mut drawn = None;
    if matches!(run.code, Some(0 | 2 | 3 | 4)) {
        match &report {
            None => extra.push("no report written".into()),
            Some(Value::Null) => extra.push("the report is not JSON".into()),
            Some(v) => extra.extend(bad_times(v, f64::INFINITY)),
        }
        match std::fs::metadata(&rrd) {
            Ok(m) if m.len() > 0 => drawn = Some(rrd),
            _ => extra.push(format!("no .rrd (or an empty one) at {}", rrd.display())),
        }
    }
    note(&run, run.problems(log, TIME_LIMIT), &mut extra);
    for r in [&info, &json, &run] {
        slowest = slowest.max(r.elapsed);
    }
    (problems, drawn, slowest)
}

/// `f` on every item, on a few threads; the results in order.
pub(crate) fn in_parallel<T: Sync, R: Send>(
    items: &[T],
    f: impl Fn(usize, &T) -> R + Sync,
) -> Vec<R> {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get().clamp(2, 4));
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::with_capacity(items.len()));
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let r = f(i, item);
                results.lock().expect("no worker panicked").push((i, r));
            });
        }
    });
    let mut results = results.into_inner().expect("no worker panicked");
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

// ------------------------------------------------------------------ tests

/// Every file under `dir`, with its size and modification time.
fn files_under(dir: &Path) -> Vec<(PathBuf, u64, std::time::SystemTime)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("realdata is readable") {
            let p = e.expect("a directory entry").path();
            let m = std::fs::metadata(&p).expect("a file's metadata");
            if m.is_dir() {
                stack.push(p);
            } else {
                out.push((p, m.len(), m.modified().expect("a modification time")));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn every_real_recording_goes_through_info_and_analyze_with_an_exit_code_that_says_what_happened() {
    let Some(root) = realdata() else { return };
    let started = Instant::now();
    // A recording is evidence: reading it writes nothing beside it (sqlite
    // once left -shm and -wal files by the WAL-mode bags).
    let before = files_under(&root);
    let logs = recordings(&root);
    assert!(logs.len() >= 119, "{} recordings found", logs.len());
    let base = scratch("realdata-matrix");
    let results = in_parallel(&logs, |i, log| {
        let dir = base.join(i.to_string());
        std::fs::create_dir_all(&dir).expect("scratch is writable");
        check_recording(log, &dir)
    });
    let problems: Vec<&String> = results.iter().flat_map(|(p, _, _)| p).collect();
    let rrds: Vec<&PathBuf> = results.iter().filter_map(|(_, r, _)| r.as_ref()).collect();
    let slowest = results.iter().map(|(_, _, t)| *t).max().unwrap_or_default();
    println!(
        "{} recordings, {} drawn, slowest run {:.2} s, all in {:.1} s",
        logs.len(),
        rrds.len(),
        slowest.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    assert!(
        problems.is_empty(),
        "{} of {} recordings went wrong:\n{}",
        problems.len(),
        logs.len(),
        problems
            .iter()
            .map(|p| p.as_str())
            .collect::<Vec<_>>()
            .join("\n\n")
    );
    let after = files_under(&root);
    let changed: Vec<_> = after.iter().filter(|f| !before.contains(f)).collect();
    assert!(
        changed.is_empty(),
        "reading the recordings wrote beside them: {changed:?}"
    );
    // Only the two folders of separate recordings are refused; everything
    // else is analysed and drawn.
    assert!(rrds.len() + 2 >= logs.len(), "{} drawn", rrds.len());
    let Some(rerun) = rerun() else { return };
    let out = Command::new(&rerun)
        .args(["rrd", "verify"])
        .args(&rrds)
        .output()
        .expect("rerun starts");
    assert!(
        out.status.success(),
        "rerun rrd verify failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_nav2_turtlebot_run_is_one_robot_over_its_sim_time_with_no_pair_judged() {
    let Some(root) = realdata() else { return };
    let nav2 = root.join("evo/nav2_turtlebot.mcap");
    let tb3 = format!("tb3={}", nav2.display());
    let info = Run::of(
        &["info".as_ref(), "--json".as_ref(), tb3.as_ref()],
        TIME_LIMIT,
    );
    assert_eq!(info.code, Some(0), "{}", info.describe(&[]));
    let v: Value = serde_json::from_str(&info.stdout).expect("info --json prints JSON");
    assert_eq!(v["robots"], serde_json::json!(["tb3"]), "{}", info.stdout);
    assert_eq!(v["profile"], "odometry", "{}", info.stdout);

    let dir = scratch("realdata-nav2");
    let (run, report, rrd) = analyze(tb3.as_ref(), &dir);
    assert_eq!(run.code, Some(4), "{}", run.describe(&[]));
    let report = report.expect("a report");
    let robots = report["robots"].as_object().expect("robots");
    assert_eq!(robots.keys().collect::<Vec<_>>(), ["tb3"]);
    // Sim-time stamps (928-1025 s) mapped onto the log's wall clock.
    let duration = report["duration_s"].as_f64().expect("duration_s");
    assert!(90.0 < duration && duration < 100.0, "duration {duration} s");
    assert!(
        bad_times(&report, 100.0).is_empty(),
        "{:?}",
        bad_times(&report, 100.0)
    );
    assert!(std::fs::metadata(&rrd).expect("the .rrd").len() > 0);
    // The summary says why nothing was judged.
    let loud = Run::of(&["analyze".as_ref(), tb3.as_ref()], TIME_LIMIT);
    assert_eq!(loud.code, Some(4), "{}", loud.describe(&[]));
    assert!(
        loud.stdout.lines().any(|l| l.starts_with("no pair judged")),
        "{}",
        loud.stdout
    );

    // Given plainly, its /odom has no robot namespace: nothing to analyse,
    // and the hint names the NAME=PATH form.
    let plain = Run::of(&["analyze".as_ref(), nav2.as_os_str()], TIME_LIMIT);
    assert_eq!(plain.code, Some(4), "{}", plain.describe(&[]));
    assert!(
        format!("{}{}", plain.stdout, plain.stderr).contains("NAME=PATH"),
        "{}",
        plain.describe(&[])
    );
}

#[test]
fn info_counts_the_compressed_bag_and_the_folder_without_metadata() {
    let Some(root) = realdata() else { return };
    for (rel, count) in [
        ("assembled/galactic_message_compression", 1127),
        (
            "rosbag2-rolling/rosbag2_py/test/resources/sqlite3/reindex_test_bags/multiple_files",
            3177,
        ),
    ] {
        let path = root.join(rel);
        let run = Run::of(
            &["info".as_ref(), "--json".as_ref(), path.as_os_str()],
            TIME_LIMIT,
        );
        assert_eq!(run.code, Some(0), "{}", run.describe(&[]));
        let v: Value = serde_json::from_str(&run.stdout).expect("info --json prints JSON");
        assert_eq!(v["message_count"], count, "{rel}");
    }
}
