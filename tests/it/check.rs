//! `meshwatch check` (issue 22): the four sample logs held to the outcomes
//! sample_logs/README.md tells of them (`tests/data/paper_outcomes.toml`)
//! pass; under `detector.tau = 8` the check fails (exit 1) and names every
//! attacked robot that mission no longer finds compromised in time; the
//! JUnit files of both runs validate against the JUnit XSD the test
//! carries (`tests/data/junit.xsd`, with Python's xmlschema); the Markdown
//! summary has a row per expectation and each log's tables.
//!
//! Each check runs once (a `OnceLock`) and serves every test that reads it.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

use crate::common::{meshwatch, python, repo_root, scratch};

/// The sample logs, in order.
fn sample_logs() -> Vec<PathBuf> {
    let mut logs: Vec<PathBuf> = std::fs::read_dir(repo_root().join("sample_logs"))
        .expect("sample_logs/ is there")
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    logs.sort();
    assert_eq!(logs.len(), 4, "{logs:?}");
    logs
}

fn expectations() -> PathBuf {
    repo_root().join("tests/data/paper_outcomes.toml")
}

/// One run of `meshwatch check` over the sample logs.
struct Checked {
    code: Option<i32>,
    stdout: String,
    junit: PathBuf,
    summary: PathBuf,
}

fn check_samples(case: &str, extra: &[&str]) -> Checked {
    let dir = scratch(&format!("check-{case}"));
    let (junit, summary) = (dir.join("check.xml"), dir.join("summary.md"));
    let out = meshwatch()
        .arg("check")
        .args(sample_logs())
        .arg("--expect")
        .arg(expectations())
        .arg("--junit")
        .arg(&junit)
        .arg("--summary-md")
        .arg(&summary)
        .args(extra)
        .output()
        .expect("meshwatch starts");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        junit.exists() && summary.exists(),
        "check wrote no JUnit or summary:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Checked {
        code: out.status.code(),
        stdout,
        junit,
        summary,
    }
}

/// The check under the sample logs' own missions.
fn passing() -> &'static Checked {
    static RUN: OnceLock<Checked> = OnceLock::new();
    RUN.get_or_init(|| check_samples("pass", &[]))
}

/// The check with `detector.tau = 8`.
fn tau_8() -> &'static Checked {
    static RUN: OnceLock<Checked> = OnceLock::new();
    RUN.get_or_init(|| check_samples("tau8", &["--set", "detector.tau=8"]))
}

#[test]
fn the_sample_logs_hold_to_the_papers_outcomes() {
    let run = passing();
    assert_eq!(run.code, Some(0), "{}", run.stdout);
    for log in sample_logs() {
        let line = format!("{}: all ", log.display());
        assert!(
            run.stdout.contains(&line)
                && !run.stdout.contains(&format!("{}: robot", log.display())),
            "{line:?} not in\n{}",
            run.stdout
        );
    }
    assert!(run.stdout.contains(": every one holds"), "{}", run.stdout);
}

#[test]
fn tau_8_fails_naming_every_attacked_robot_it_misses() {
    let run = tau_8();
    assert_eq!(run.code, Some(1), "{}", run.stdout);
    // What tau = 8 misses, from its own reports: an attacked robot that
    // does not end compromised, or is first isolated late or never.
    let dir = scratch("check-tau8-reports");
    let mut missed = BTreeSet::new();
    for log in sample_logs() {
        let report = dir.join("report.json");
        let out = meshwatch()
            .arg("analyze")
            .arg(&log)
            .args(["--set", "detector.tau=8", "--quiet", "--report"])
            .arg(&report)
            .output()
            .expect("meshwatch starts");
        assert!(out.status.code().is_some_and(|c| c != 1), "{log:?}");
        let r: Value =
            serde_json::from_str(&std::fs::read_to_string(&report).expect("a report")).unwrap();
        for robot in r["score"]["attacked"].as_array().expect("a score") {
            let robot = robot.as_str().expect("a name");
            let delay = r["score"]["first_detection_delay_s"][robot].as_f64();
            let compromised = r["robots"][robot]["verdict"] == "compromised";
            if !compromised || delay.is_none_or(|d| d > 10.0) {
                missed.insert(format!("{}: {robot} ", log.display()));
            }
        }
    }
    assert!(
        !missed.is_empty(),
        "tau = 8 no longer misses anything: choose a mission that does"
    );
    for m in &missed {
        assert!(
            run.stdout.lines().any(|l| l.starts_with(m.as_str())),
            "{m:?} not named in\n{}",
            run.stdout
        );
    }
    let last = run.stdout.lines().last().unwrap_or("");
    assert!(
        last.starts_with("check: ") && last.contains(" failed of 20 expectations on 4 logs"),
        "{last}"
    );
}

#[test]
fn the_junit_files_validate_against_the_junit_schema() {
    let (pass, fail) = (passing(), tau_8());
    let text = std::fs::read_to_string(&fail.junit).expect("the JUnit file");
    assert!(
        text.contains("<testsuites name=\"meshwatch check\" tests=\"20\""),
        "{text}"
    );
    assert!(text.contains("<failure message=\"robot4 "), "{text}");
    let suites = text.matches("<testsuite ").count();
    let cases = text.matches("<testcase ").count();
    assert_eq!((suites, cases), (4, 20), "{text}");
    // The virtual environment is made by scripts/pyenv.sh (CI makes it
    // first); without it this check is skipped, saying so.
    if std::env::var_os("MESHWATCH_PYTHON").is_none()
        && !repo_root().join(".venv/bin/python").exists()
    {
        eprintln!("note: no .venv/bin/python (run scripts/pyenv.sh): the JUnit files are not validated against tests/data/junit.xsd");
        return;
    }
    let Some(python) = python() else { return };
    // A document the schema must refuse (a suite without its counts)
    // shows that it constrains what it validates.
    let script = r#"
import sys, xmlschema
schema = xmlschema.XMLSchema(sys.argv[1])
assert not schema.is_valid('<testsuites><testsuite name="x"/></testsuites>')
for path in sys.argv[2:]:
    schema.validate(path)
print("valid")
"#;
    let out = Command::new(python)
        .arg("-c")
        .arg(script)
        .arg(repo_root().join("tests/data/junit.xsd"))
        .arg(&pass.junit)
        .arg(&fail.junit)
        .output()
        .expect("python starts");
    assert!(
        out.status.success(),
        "the JUnit files do not validate (is xmlschema installed? run scripts/pyenv.sh):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_markdown_summary_has_a_row_per_expectation_and_each_logs_tables() {
    let text = std::fs::read_to_string(&tau_8().summary).expect("the summary");
    assert!(
        text.starts_with("## meshwatch check: 20 expectations on 4 logs, "),
        "{text}"
    );
    let rows = text
        .lines()
        .filter(|l| l.contains(" | `") && (l.contains("✅") || l.contains("❌")))
        .count();
    assert_eq!(rows, 20, "{text}");
    // The failures come first.
    let first = text.lines().find(|l| l.contains(" | `")).expect("a row");
    assert!(first.contains("❌"), "{first}");
    for log in sample_logs() {
        assert!(
            text.contains(&format!("## meshwatch: {}", log.display())),
            "no summary of {log:?}"
        );
    }
    assert!(text.contains("| robot | verdict |"), "{text}");
}

#[test]
fn an_expectation_file_with_an_unknown_key_is_refused_naming_it() {
    let dir = scratch("check-unknown-key");
    let file = dir.join("expect.toml");
    std::fs::write(&file, "[all]\nmax_delay_s = 10.0\n").expect("scratch is writable");
    let out = meshwatch()
        .arg("check")
        .arg(repo_root().join("sample_logs/paper_sim_n10.mcap"))
        .arg("--expect")
        .arg(&file)
        .output()
        .expect("meshwatch starts");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("unknown field `max_delay_s`") && stderr.contains("expect.toml"),
        "{stderr}"
    );
}
