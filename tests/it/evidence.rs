//! meshwatch never writes beside its evidence. A WAL-mode sqlite3 bag is
//! copied into a directory of read-only files (0444) in a read-only
//! directory (0555) and read by every command that reads a log (`info`,
//! `info --scan`, `analyze --report --rrd`, `tune`, `calibrate`, then
//! `verify` of the report) as a user who cannot write there: as root, the
//! commands run as `nobody` (`setpriv`, else `runuser`), which owns only
//! the directory the outputs go to, and whose `TMPDIR` is in it. After
//! them the bag's listing and every file's SHA-256 are what they were (no
//! `-shm` or `-wal` made or removed), and the temporary copy a pending
//! write-ahead log is read from is gone. The counts `info` prints are
//! rosbags' (`tests/python/check_rosbag2.py`).
//!
//! Two bags. Galactic's `message_compression` test bag, assembled in
//! `../shared/realdata` (skipped when absent): WAL mode, no `-wal` beside
//! it, and no robot in it, so `analyze` judges nothing and `calibrate`
//! refuses it, each for that reason and not for one of writing. And a
//! simulated bag of the log schema whose last messages a recorder left in
//! its `-wal` only (`tests/python/pending_wal.py`), which every command
//! reads whole: the `.db3` alone holds fewer.

use std::collections::BTreeMap;
use std::ffi::{OsStr, OsString};
use std::io::Read;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

use crate::common::{meshwatch, python, run_ok, run_python_json, scratch, sha256sum};
use crate::realdata::realdata;

#[test]
fn a_public_wal_mode_bag_is_read_by_a_user_who_cannot_write_beside_it() {
    let Some(realdata) = realdata() else { return };
    let source = realdata.join("assembled/galactic_message_compression");
    // rosbags reads a copy: nothing of a test touches shared/.
    let expected = python().map(|python| {
        let copy = scratch("evidence_galactic_rosbags");
        copy_files(&source, &copy);
        run_python_json(
            &python,
            "tests/python/check_rosbag2.py",
            &["--raw".as_ref(), copy.as_os_str()],
        )
    });
    let evidence = Evidence::new("galactic", |bag| copy_files(&source, bag));
    let before = listing(&evidence.bag);
    assert!(
        before.keys().any(|n| n.ends_with(".db3"))
            && !before
                .keys()
                .any(|n| n.ends_with("-wal") || n.ends_with("-shm")),
        "a bag of .db3 files alone: {before:#?}"
    );
    assert_wal_mode(&evidence.bag);
    let runs = evidence.run_every_command();
    if let Some(expected) = &expected {
        runs.assert_counts_are(expected);
    }
    // The bag names no robot: nothing to judge, nothing to calibrate.
    assert_ended(&runs.analyze, 4, "the log names no robot");
    assert_ended(&runs.calibrate, 1, "the log has 0 robots");
    evidence.assert_untouched(&before);
}

#[test]
fn messages_left_in_a_write_ahead_log_are_read_by_a_user_who_cannot_write_beside_it() {
    let Some(python) = python() else { return };
    let dir = scratch("evidence_pending_wal");
    let source = dir.join("bag");
    run_ok(
        meshwatch()
            .args(["simulate", "nominal_n10", "--seed", "1", "--robots", "3"])
            .args(["--duration", "40", "--format", "rosbag2-sqlite3", "--quiet"])
            .arg("--out")
            .arg(&source),
    );
    let expected = run_python_json(
        &python,
        "tests/python/check_rosbag2.py",
        &[source.as_os_str()],
    );
    let total = expected["message_count"].as_u64().expect("a count");
    const IN_WAL_ONLY: u64 = 600;
    let mut pending = Value::Null;
    let evidence = Evidence::new("pending_wal", |bag| {
        std::fs::copy(source.join("metadata.yaml"), bag.join("metadata.yaml")).unwrap();
        pending = run_python_json(
            &python,
            "tests/python/pending_wal.py",
            &[
                source.join("bag_0.db3").as_os_str(),
                bag.join("bag_0.db3").as_os_str(),
                IN_WAL_ONLY.to_string().as_ref(),
            ],
        );
    });
    assert_eq!(pending["moved"], IN_WAL_ONLY, "{pending}");
    assert_eq!(pending["rows"], total, "{pending}");
    assert_eq!(pending["rows_in_file"], total - IN_WAL_ONLY, "{pending}");
    let wal = evidence.bag.join("bag_0.db3-wal");
    assert!(pending["wal_bytes"].as_u64().is_some_and(|n| n > 0));
    assert_wal_mode(&evidence.bag);
    let before = listing(&evidence.bag);

    let runs = evidence.run_every_command();
    // Every message, those in the write-ahead log too.
    runs.assert_counts_are(&expected);
    let all_used = format!("messages: {total} read, {total} used, 0 skipped");
    assert_ended(&runs.analyze, 0, &all_used);
    assert_ended(&runs.calibrate, 0, "[noise]");
    assert_eq!(runs.report["messages"]["read"], total);
    assert!(evidence.out.join("calibration.json").is_file());
    // The log is named as an input, with its SHA-256, wherever meshwatch
    // says what it read.
    let wal_path = wal.display().to_string();
    let named = |inputs: &Value| {
        inputs
            .as_array()
            .expect("a list of inputs")
            .iter()
            .find(|i| i["path"] == wal_path.as_str())
            .cloned()
            .unwrap_or_else(|| panic!("{wal_path} is not among {inputs:#}"))
    };
    assert_eq!(named(&runs.info["inputs"])["role"], "sqlite3-wal");
    // And `info` says what it did with the log.
    let notes = runs.info["notes"].to_string();
    assert!(
        notes.contains(&format!("{wal_path} holds")) && notes.contains("private copy"),
        "no note of the write-ahead log: {notes}"
    );
    let in_report = named(&runs.report["provenance"]["inputs"]);
    assert_eq!(in_report["role"], "sqlite3-wal");
    assert_eq!(in_report["sha256"], sha256sum(&wal).as_str());
    evidence.assert_untouched(&before);
}

/// A bag where a user without write permission reads it: `<root>/bag` (its
/// files 0444, the directory 0555) and `<root>/out`, that user's, for what
/// the commands write (`out/tmp` their `TMPDIR`), `<root>` 0555 under the
/// system's temporary directory, where that user can reach it. Removed when
/// dropped.
struct Evidence {
    root: PathBuf,
    bag: PathBuf,
    out: PathBuf,
    reader: Reader,
}

impl Evidence {
    /// The directory for test `name`, `fill` putting the bag's files into
    /// `bag` before it is made read-only.
    fn new(name: &str, fill: impl FnOnce(&Path)) -> Evidence {
        let root =
            std::env::temp_dir().join(format!("meshwatch-evidence-{name}-{}", std::process::id()));
        remove(&root);
        let (bag, out) = (root.join("bag"), root.join("out"));
        std::fs::create_dir_all(&bag).unwrap();
        std::fs::create_dir_all(out.join("tmp")).unwrap();
        let reader = Reader::find();
        let evidence = Evidence {
            root,
            bag,
            out,
            reader,
        };
        fill(&evidence.bag);
        for dir in [evidence.out.clone(), evidence.out.join("tmp")] {
            evidence.reader.give(&dir);
        }
        for entry in std::fs::read_dir(&evidence.bag).unwrap() {
            set_mode(&entry.unwrap().path(), 0o444);
        }
        set_mode(&evidence.bag, 0o555);
        set_mode(&evidence.root, 0o555);
        evidence
    }

    /// `meshwatch ARGS` as the reader.
    fn meshwatch(&self, args: &[&OsStr]) -> Output {
        let mut cmd = self
            .reader
            .command(Path::new(env!("CARGO_BIN_EXE_meshwatch")));
        cmd.args(args).env("TMPDIR", self.out.join("tmp"));
        let out = cmd.output().expect("the command starts");
        let all = text(&out).to_lowercase();
        for written in [
            "permission denied",
            "read-only",
            "readonly",
            "attempt to write",
            "unable to open",
        ] {
            assert!(
                !all.contains(written),
                "{args:?} failed to write beside the bag:\n{}",
                text(&out)
            );
        }
        out
    }

    /// Every command on the bag, with its outputs in `out`; those that
    /// cannot refuse a readable bag (`info`, `tune`, `verify`) succeed.
    fn run_every_command(&self) -> Runs {
        let bag = self.bag.as_os_str();
        let output = |name: &str| self.out.join(name).into_os_string();
        let (report, drawing) = (output("report.json"), output("drawing.rrd"));
        let (table, calibration) = (output("tune.csv"), output("calibration.json"));
        let ok = |out: Output| {
            assert_eq!(out.status.code(), Some(0), "{}", text(&out));
            out
        };
        let json = |out: Output| -> Value {
            serde_json::from_slice(&ok(out).stdout).expect("info prints JSON")
        };
        let printed = ok(self.meshwatch(&[OsStr::new("info"), bag]));
        let info = json(self.meshwatch(&["info".as_ref(), "--json".as_ref(), bag]));
        let scan =
            json(self.meshwatch(&["info".as_ref(), "--scan".as_ref(), "--json".as_ref(), bag]));
        let total = info["message_count"].as_u64().expect("a message count");
        assert!(stdout(&printed).contains(&format!("messages  {total}")));
        let analyze = self.meshwatch(&[
            "analyze".as_ref(),
            bag,
            "--report".as_ref(),
            &report,
            "--rrd".as_ref(),
            &drawing,
        ]);
        assert!(Path::new(&drawing).is_file(), "{}", text(&analyze));
        let report_json: Value =
            serde_json::from_slice(&std::fs::read(&report).expect("a report")).unwrap();
        ok(self.meshwatch(&[
            "tune".as_ref(),
            bag,
            "--grid".as_ref(),
            "detector.tau=3,4".as_ref(),
            "--out".as_ref(),
            &table,
            "--quiet".as_ref(),
        ]));
        assert!(Path::new(&table).is_file());
        let calibrate =
            self.meshwatch(&["calibrate".as_ref(), bag, "--out".as_ref(), &calibration]);
        let verify = ok(self.meshwatch(&["verify".as_ref(), &report]));
        assert!(
            stdout(&verify).starts_with("reproduced"),
            "{}",
            text(&verify)
        );
        Runs {
            info,
            scan,
            analyze,
            report: report_json,
            calibrate,
        }
    }

    /// The bag is as it was, and no temporary file is left.
    fn assert_untouched(&self, before: &BTreeMap<String, String>) {
        assert_eq!(&listing(&self.bag), before, "the bag changed");
        let left: Vec<_> = std::fs::read_dir(self.out.join("tmp"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert!(left.is_empty(), "temporary files left: {left:?}");
    }
}

impl Drop for Evidence {
    fn drop(&mut self) {
        remove(&self.root);
    }
}

/// What the commands printed and wrote.
struct Runs {
    /// `info --json`.
    info: Value,
    /// `info --scan --json`.
    scan: Value,
    analyze: Output,
    report: Value,
    calibrate: Output,
}

impl Runs {
    /// `info`'s counts, from the bag's summary and by reading every
    /// message, are rosbags' (`check_rosbag2.py`'s JSON).
    fn assert_counts_are(&self, rosbags: &Value) {
        let expected: BTreeMap<String, u64> = rosbags["topics"]
            .as_object()
            .expect("rosbags' topics")
            .iter()
            .map(|(topic, t)| (topic.clone(), t["count"].as_u64().expect("a count")))
            .collect();
        for info in [&self.info, &self.scan] {
            let counts: BTreeMap<String, u64> = info["topics"]
                .as_array()
                .expect("info's topics")
                .iter()
                .map(|t| {
                    let name = t["name"].as_str().expect("a topic name").to_owned();
                    (name, t["count"].as_u64().expect("a count"))
                })
                .collect();
            assert_eq!(counts, expected, "info ({}) against rosbags", info["read"]);
            assert_eq!(info["message_count"], rosbags["message_count"]);
        }
        assert_eq!(self.scan["read"], "scan");
    }
}

/// Who runs the commands: this process's user when it is not root (the
/// bag is read-only to it too), else `nobody`.
struct Reader {
    /// What runs the binary as that user (`setpriv ...`, `runuser ...`).
    prefix: Vec<OsString>,
    /// Its uid and gid, when it is not this process's user.
    ids: Option<(u32, u32)>,
}

impl Reader {
    fn find() -> Reader {
        let root = std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0);
        let reader = if !root {
            Reader {
                prefix: Vec::new(),
                ids: None,
            }
        } else if let Some(setpriv) = tool("setpriv") {
            Reader {
                prefix: vec![
                    setpriv.into(),
                    "--reuid=65534".into(),
                    "--regid=65534".into(),
                    "--clear-groups".into(),
                ],
                ids: Some((65534, 65534)),
            }
        } else if let Some(runuser) = tool("runuser") {
            let id = |flag: &str| -> u32 {
                let out = run_ok(Command::new("id").args([flag, "nobody"]));
                String::from_utf8_lossy(&out.stdout)
                    .trim()
                    .parse()
                    .expect("an id")
            };
            Reader {
                prefix: vec![runuser.into(), "-u".into(), "nobody".into(), "--".into()],
                ids: Some((id("-u"), id("-g"))),
            }
        } else {
            panic!("running as root without setpriv or runuser: no user to read the bag as");
        };
        let binary = Path::new(env!("CARGO_BIN_EXE_meshwatch"));
        let out = reader.command(binary).arg("--version").output();
        assert!(
            out.is_ok_and(|o| o.status.success()),
            "{} must be executable by the user the commands run as ({:?})",
            binary.display(),
            reader.ids
        );
        reader
    }

    fn command(&self, binary: &Path) -> Command {
        let Some((tool, args)) = self.prefix.split_first() else {
            return Command::new(binary);
        };
        let mut cmd = Command::new(tool);
        cmd.args(args).arg(binary);
        cmd
    }

    /// Makes `dir` the reader's.
    fn give(&self, dir: &Path) {
        if let Some((uid, gid)) = self.ids {
            std::os::unix::fs::chown(dir, Some(uid), Some(gid)).expect("root may chown");
        }
    }
}

/// `name` on `PATH`, or in the system directories root's tools live in.
fn tool(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/usr/bin", "/sbin", "/bin"].map(PathBuf::from))
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

/// Every entry under `dir`: its kind, mode, size, modification time and,
/// for a file, its SHA-256.
fn listing(dir: &Path) -> BTreeMap<String, String> {
    fn visit(dir: &Path, top: &Path, out: &mut BTreeMap<String, String>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let m = std::fs::symlink_metadata(&path).unwrap();
            let mut what = format!(
                "mode {:o}, {} bytes, modified {}.{:09}",
                m.mode(),
                m.len(),
                m.mtime(),
                m.mtime_nsec()
            );
            if m.is_file() {
                what.push_str(&format!(", sha256 {}", sha256sum(&path)));
            }
            let name = path.strip_prefix(top).unwrap().display().to_string();
            out.insert(name, what);
            if m.is_dir() {
                visit(&path, top, out);
            }
        }
    }
    let mut out = BTreeMap::new();
    visit(dir, dir, &mut out);
    out
}

/// Copies the files of `from` (not its subdirectories) into `to`.
fn copy_files(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        if path.is_file() {
            std::fs::copy(&path, to.join(path.file_name().unwrap())).unwrap();
        }
    }
}

fn set_mode(path: &Path, mode: u32) {
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// Removes `dir` and what is in it, read-only as it may be.
fn remove(dir: &Path) {
    fn writable(dir: &Path) {
        if std::fs::symlink_metadata(dir).is_ok_and(|m| m.is_dir()) {
            set_mode(dir, 0o755);
            for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                writable(&entry.path());
            }
        }
    }
    writable(dir);
    let _ = std::fs::remove_dir_all(dir);
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Every `.db3` in `dir` is in WAL journal mode: its header's file format
/// write and read versions (bytes 18 and 19) are 2.
fn assert_wal_mode(dir: &Path) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "db3") {
            let mut header = [0u8; 20];
            std::fs::File::open(&path)
                .and_then(|mut f| f.read_exact(&mut header))
                .unwrap();
            assert_eq!(header[18..], [2, 2], "{}", path.display());
        }
    }
}

/// `out` ended with exit code `code`, saying `why`.
fn assert_ended(out: &Output, code: i32, why: &str) {
    assert_eq!(out.status.code(), Some(code), "{}", text(out));
    assert!(text(out).contains(why), "{}", text(out));
}

/// Both streams and the exit status, for a failure's message.
fn text(out: &Output) -> String {
    format!(
        "{}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        stdout(out),
        String::from_utf8_lossy(&out.stderr)
    )
}
