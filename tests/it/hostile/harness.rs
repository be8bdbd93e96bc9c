//! The harness of the hostile cases: the manifest of expectations, running
//! the binary under a time and an address-space limit, and checking what it
//! produced.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::fs::File;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use serde_json::Value;

use super::inputs::base_mcap;
use crate::common;

/// How long one run may take.
pub(crate) const TIME_LIMIT: Duration = Duration::from_secs(10);
/// How much address space one run may take beyond the baseline.
pub(crate) const MEMORY_BEYOND_BASELINE: u64 = 256 << 20;

/// `tests/it/hostile/manifest.json`, read once.
pub(crate) fn manifest() -> &'static Value {
    static MANIFEST: OnceLock<Value> = OnceLock::new();
    MANIFEST.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/it/hostile/manifest.json");
        let text = std::fs::read_to_string(&path).expect("tests/it/hostile/manifest.json is there");
        serde_json::from_str(&text).expect("the manifest is JSON")
    })
}

pub(crate) fn spec(case: &str) -> &'static Value {
    manifest()["cases"]
        .get(case)
        .unwrap_or_else(|| panic!("case {case} is not in tests/it/hostile/manifest.json"))
}

// ------------------------------------------------------------------ running

/// What one run of the binary did.
pub(crate) struct Outcome {
    pub code: Option<i32>,
    pub signal: Option<i32>,
    pub timed_out: bool,
    pub elapsed: Duration,
    pub stdout: String,
    pub stderr: String,
    /// The JSON report, when one was written.
    pub report: Option<Value>,
}

impl Outcome {
    /// Everything the run said, for the `mentions` checks.
    pub(crate) fn text(&self) -> String {
        let report = self
            .report
            .as_ref()
            .map(Value::to_string)
            .unwrap_or_default();
        format!("{}\n{}\n{}", self.stdout, self.stderr, report)
    }

    pub(crate) fn messages(&self) -> &Value {
        &self.report.as_ref().expect("a report was written")["messages"]
    }
}

/// Runs `meshwatch ARGS` with its address space capped at `limit_kib` KiB
/// (through `sh -c 'ulimit -v'`, so that nothing else is needed), stdout and
/// stderr to files of `dir`, killed after [`TIME_LIMIT`].
pub(crate) fn run_with_limit(dir: &Path, args: &[OsString], limit_kib: u64) -> Outcome {
    let out = dir.join("stdout.txt");
    let err = dir.join("stderr.txt");
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg(r#"ulimit -v "$1" && shift && exec "$@""#)
        .arg("sh")
        .arg(limit_kib.to_string())
        .arg(env!("CARGO_BIN_EXE_meshwatch"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(File::create(&out).expect("scratch is writable"))
        .stderr(File::create(&err).expect("scratch is writable"));
    let started = Instant::now();
    let mut child = cmd.spawn().expect("sh runs");
    let mut timed_out = false;
    let status = loop {
        if let Some(status) = child.try_wait().expect("the child can be waited for") {
            break status;
        }
        if started.elapsed() > TIME_LIMIT {
            timed_out = true;
            let _ = child.kill();
            break child.wait().expect("the killed child can be waited for");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let elapsed = started.elapsed();
    let read =
        |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap_or_default()).into_owned();
    Outcome {
        code: status.code(),
        signal: status.signal(),
        timed_out,
        elapsed,
        stdout: read(&out),
        stderr: read(&err),
        report: None,
    }
}

/// The least address space (KiB, to 4 MiB) in which the binary analyses the
/// small base log: the baseline the limit of every case adds to.
pub(crate) fn baseline_kib() -> u64 {
    static BASELINE: OnceLock<u64> = OnceLock::new();
    *BASELINE.get_or_init(|| {
        let dir = common::scratch("hostile-baseline");
        let args: Vec<OsString> = vec![
            "analyze".into(),
            base_mcap().into(),
            "--report".into(),
            dir.join("r.json").into(),
            "-q".into(),
        ];
        let ok = |kib| run_with_limit(&dir, &args, kib).code == Some(0);
        let (mut lo, mut hi) = (16u64 << 10, 8u64 << 20);
        assert!(
            ok(hi),
            "meshwatch does not analyse the base log even with 8 GiB of address space"
        );
        while hi - lo > 4 << 10 {
            let mid = (lo + hi) / 2;
            if ok(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        eprintln!("hostile: baseline address space {} MiB", hi >> 10);
        hi
    })
}

/// A built input: the arguments after `analyze`, and the values the
/// manifest's `{placeholders}` stand for.
pub(crate) struct Built {
    pub dir: PathBuf,
    pub input: PathBuf,
    pub extra_args: Vec<OsString>,
    pub vars: BTreeMap<&'static str, String>,
}

impl Built {
    pub(crate) fn new(dir: &Path, input: PathBuf) -> Self {
        Built {
            dir: dir.to_owned(),
            input,
            extra_args: Vec::new(),
            vars: BTreeMap::new(),
        }
    }

    pub(crate) fn var(mut self, name: &'static str, value: impl ToString) -> Self {
        self.vars.insert(name, value.to_string());
        self
    }
}

/// The ways a text may name what `{placeholder}` stands for.
pub(crate) fn expansions(mention: &str, built: &Built) -> Vec<String> {
    let mut out = vec![mention.replace("{input}", &built.input.display().to_string())];
    if let Some(name) = built.input.file_name() {
        out = out
            .into_iter()
            .map(|m| m.replace("{input_name}", &name.to_string_lossy()))
            .collect();
    }
    for (k, v) in &built.vars {
        let key = format!("{{{k}}}");
        if *k == "log_time" {
            // A log time in ns, or in s since the epoch (ms precision).
            let ns: u64 = v.parse().expect("log_time is a number of ns");
            let secs = format!(
                "{}.{:03}",
                ns / 1_000_000_000,
                ns % 1_000_000_000 / 1_000_000
            );
            out = out
                .into_iter()
                .flat_map(|m| [m.replace(&key, v), m.replace(&key, &secs)])
                .collect();
        } else {
            out = out.into_iter().map(|m| m.replace(&key, v)).collect();
        }
    }
    out
}

/// Runs the case under its limits and checks the manifest's expectations;
/// returns the outcome for checks of its own.
pub(crate) fn check(case: &str, built: &Built) -> Outcome {
    let spec = spec(case);
    let report = built.dir.join("report.json");
    let _ = std::fs::remove_file(&report);
    let mut args: Vec<OsString> = vec!["analyze".into(), built.input.clone().into()];
    args.extend(built.extra_args.iter().cloned());
    args.extend(["--report".into(), report.clone().into(), "-q".into()]);
    let mut outcome = run_with_limit(
        &built.dir,
        &args,
        baseline_kib() + (MEMORY_BEYOND_BASELINE >> 10),
    );
    outcome.report = std::fs::read_to_string(&report)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());

    let mut problems = Vec::new();
    if outcome.timed_out {
        problems.push(format!("ran longer than {} s", TIME_LIMIT.as_secs()));
    } else if let Some(sig) = outcome.signal {
        problems.push(format!(
            "died of signal {sig} (6: an abort, e.g. a failed allocation under the memory limit or a stack overflow; 11: a segfault)"
        ));
    }
    if outcome.code == Some(101) || outcome.stderr.contains("panicked") {
        problems.push("panicked".into());
    }
    let exits: Vec<i64> = spec["exit"]
        .as_array()
        .expect("exit is a list")
        .iter()
        .map(|v| v.as_i64().expect("exit codes are numbers"))
        .collect();
    if !outcome.timed_out && !outcome.code.is_some_and(|c| exits.contains(&i64::from(c))) {
        problems.push(format!(
            "exit code {:?}, expected one of {exits:?}",
            outcome.code
        ));
    }
    let text = outcome.text();
    for mention in spec["mentions"].as_array().into_iter().flatten() {
        // A mention is a string or a list of alternatives.
        let alternatives: Vec<&str> = match mention {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
            _ => panic!("{case}: a mention is a string or a list of strings"),
        };
        let expanded: Vec<String> = alternatives
            .iter()
            .flat_map(|m| expansions(m, built))
            .collect();
        if !expanded.iter().any(|m| text.contains(m.as_str())) {
            problems.push(format!("the output does not mention {expanded:?}"));
        }
    }
    if spec["report"].as_bool() == Some(true) && outcome.report.is_none() {
        problems.push("no (valid JSON) report was written".into());
    }
    assert!(
        problems.is_empty(),
        "hostile case {case} ({}):\n  - {}\nexit {:?}, signal {:?}, {:.1} s\nstdout:\n{}\nstderr:\n{}",
        spec["what"].as_str().unwrap_or(""),
        problems.join("\n  - "),
        outcome.code,
        outcome.signal,
        outcome.elapsed.as_secs_f64(),
        tail(&outcome.stdout),
        tail(&outcome.stderr),
    );
    outcome
}

/// The last lines of a long output.
pub(crate) fn tail(s: &str) -> String {
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(40)..].join("\n")
}
