//! `meshwatch check` (issue 22): the sample logs held to the outcomes
//! sample_logs/README.md tells of them (`tests/data/paper_outcomes.toml`)
//! pass; under `detector.tau = 8` with Corollary 2's bounds
//! (`detector.bounds = "paper"`) the check fails (exit 1) and names, with
//! their numbers, every attacked robot detected late or never and every one
//! that does not end compromised; a detection later than allowed is named
//! with its delay; the JUnit files of both runs validate against the JUnit
//! XSD the test carries (`tests/data/junit.xsd`, with Python's xmlschema);
//! the Markdown summary has a row per expectation and each log's tables.
//!
//! Each check runs once (a `OnceLock`) and serves every test that reads it.
//! No test counts the sample logs: it reads them.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

use crate::common::{meshwatch, python, repo_root, run_ok, scratch};

/// The sample logs, in order.
fn sample_logs() -> Vec<PathBuf> {
    let mut logs: Vec<PathBuf> = std::fs::read_dir(repo_root().join("sample_logs"))
        .expect("sample_logs/ is there")
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    logs.sort();
    for paper in ["paper_sim_n10.mcap", "turtlebot_exp_n5.mcap"] {
        assert!(
            logs.iter().any(|l| l.ends_with(paper)),
            "no {paper} in {logs:?}"
        );
    }
    logs
}

/// `N expectations on K logs`, as the Markdown summary's title says it.
fn tally(summary: &Path) -> (usize, usize) {
    let text = std::fs::read_to_string(summary).expect("the summary");
    let title = text.lines().next().unwrap_or("");
    let words: Vec<&str> = title.split_whitespace().collect();
    let at = |w: &str| {
        words
            .iter()
            .position(|x| x.trim_end_matches(',') == w)
            .and_then(|k| words.get(k.checked_sub(1)?))
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no count of {w} in {title:?}"))
    };
    (at("expectations"), at("logs"))
}

/// The lines of a check's output that say a case failed (`LOG: ...`, not
/// the `LOG: all N expectations hold` of a log that passed).
fn failure_lines(stdout: &str) -> Vec<&str> {
    stdout
        .lines()
        .filter(|l| {
            sample_logs()
                .iter()
                .any(|log| l.starts_with(&format!("{}: ", log.display())))
                && !l.ends_with(" hold")
                && !l.ends_with(" holds")
        })
        .collect()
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

/// `detector.tau = 8` with Corollary 2's bounds. Under the default budget
/// bounds, which follow tau (quantiles of the MRE's law at that tau), tau =
/// 8 (or 12, or 20) still detects every attack of the sample logs within
/// 10 s; with the paper's bounds it does not.
const TAU_8: [&str; 4] = ["--set", "detector.tau=8", "--set", "detector.bounds=paper"];

/// The check with [`TAU_8`].
fn tau_8() -> &'static Checked {
    static RUN: OnceLock<Checked> = OnceLock::new();
    RUN.get_or_init(|| check_samples("tau8", &TAU_8))
}

#[test]
fn the_sample_logs_hold_to_the_papers_outcomes() {
    let run = passing();
    assert_eq!(run.code, Some(0), "{}", run.stdout);
    for log in sample_logs() {
        let line = format!("{}: all ", log.display());
        assert!(
            run.stdout.contains(&line),
            "{line:?} not in\n{}",
            run.stdout
        );
    }
    assert!(failure_lines(&run.stdout).is_empty(), "{}", run.stdout);
    assert!(run.stdout.contains(": every one holds"), "{}", run.stdout);
}

/// A log's report under [`TAU_8`].
fn report_tau_8(log: &Path, dir: &Path) -> Value {
    let report = dir.join("report.json");
    let out = meshwatch()
        .arg("analyze")
        .arg(log)
        .args(TAU_8)
        .args(["--quiet", "--report"])
        .arg(&report)
        .output()
        .expect("meshwatch starts");
    assert!(out.status.code().is_some_and(|c| c != 1), "{log:?}");
    serde_json::from_str(&std::fs::read_to_string(&report).expect("a report")).expect("JSON")
}

/// What [`TAU_8`] does to the sample logs (`meshwatch check
/// sample_logs/*.mcap --expect tests/data/paper_outcomes.toml --set
/// detector.tau=8 --set detector.bounds=paper`). When this was written:
/// paper_sim_n10's robot8 detected 61.2 s after its attack began (10 s
/// allowed), settled_attack_n6's robot3 left suspect, not compromised, and
/// honest robots isolated (the paper's bounds, read literally, isolate
/// honest vehicles every few minutes). Under the budget bounds alone, tau =
/// 8 had failed on turtlebot_exp_n5's robot4 as "model misfit": its
/// openings held 5.3 s of its attack, and two CUSIGN alarms where one was
/// expected read as twice `E[A]`; the model-fit check now asks an alarm
/// count to be off by more than chance allows (Poisson, `fit.rs`).
///
/// The test holds the output to the reports of tau = 8, whatever they say:
/// every attacked robot detected late or never is named under
/// `max_detection_delay_s` with its delay and the 10 s allowed; every one
/// that ends model misfit is named under `compromised`, with its delay,
/// and under `model_fits`; every other one that does not end compromised
/// is named under `compromised` with what it ends.
#[test]
fn tau_8_fails_naming_each_late_or_missed_detection_and_each_discounted_one() {
    let run = tau_8();
    assert_eq!(run.code, Some(1), "{}", run.stdout);
    let dir = scratch("check-tau8-reports");
    let failures = failure_lines(&run.stdout);
    let named = |prefix: &str, rest: &[&str]| {
        assert!(
            failures
                .iter()
                .any(|l| l.starts_with(prefix) && rest.iter().all(|r| l.contains(r))),
            "no line {prefix:?}... with {rest:?} in\n{}",
            run.stdout
        );
    };
    let mut explained = 0;
    for log in sample_logs() {
        let r = report_tau_8(&log, &dir);
        let Some(attacked) = r["score"]["attacked"].as_array() else {
            continue;
        };
        let path = log.display();
        for robot in attacked {
            let robot = robot.as_str().expect("a name");
            let delay = r["score"]["first_detection_delay_s"][robot].as_f64();
            let verdict = r["robots"][robot]["verdict"].as_str().unwrap_or("");
            let delay_text =
                delay.map(|d| format!("detected {} s after its attack began", round3(d)));
            match delay {
                None => {
                    named(
                        &format!("{path}: max_detection_delay_s = 10: {robot} never detected"),
                        &["allowed 10 s"],
                    );
                    explained += 1;
                }
                Some(d) if d > 10.0 => {
                    named(
                        &format!("{path}: max_detection_delay_s = 10: {robot} "),
                        &[delay_text.as_deref().unwrap_or(""), "allowed 10 s"],
                    );
                    explained += 1;
                }
                Some(_) => {}
            }
            match verdict {
                "compromised" => {}
                "model_misfit" => {
                    named(
                        &format!("{path}: compromised = "),
                        &[
                            &format!("{robot} ends model misfit, not compromised"),
                            delay_text.as_deref().unwrap_or("never detected"),
                        ],
                    );
                    named(
                        &format!("{path}: model_fits = true: "),
                        &[robot, "alarm rate"],
                    );
                    explained += 1;
                }
                // A per-link attack's verdict is the lead's to hold (issue 22's note).
                "links_tampered" => {}
                other => {
                    named(
                        &format!("{path}: compromised = "),
                        &[&format!("{robot} ends {}", other.replace('_', " "))],
                    );
                    explained += 1;
                }
            }
        }
    }
    assert!(
        explained > 0,
        "tau = 8 fails on nothing the reports explain:\n{}",
        run.stdout
    );
    let (cases, logs) = tally(&run.summary);
    let last = run.stdout.lines().last().unwrap_or("");
    assert!(
        last.starts_with("check: ")
            && last.ends_with(&format!(" failed of {cases} expectations on {logs} logs")),
        "{last}"
    );
}

/// `x` as the check prints a number: at most 3 decimals, no trailing zero.
fn round3(x: f64) -> String {
    let s = format!("{x:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A detection later than the expectation file allows is named with its
/// delay and the delay allowed; one in time is not named.
#[test]
fn a_detection_later_than_allowed_is_named_with_its_delay() {
    let dir = scratch("check-late");
    let log = repo_root().join("sample_logs/paper_sim_n10.mcap");
    let report = dir.join("report.json");
    run_ok(
        meshwatch()
            .arg("analyze")
            .arg(&log)
            .args(["--quiet", "--report"])
            .arg(&report),
    );
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("a report")).expect("JSON");
    let mut delays: Vec<(String, f64)> = r["score"]["first_detection_delay_s"]
        .as_object()
        .expect("delays")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_f64().expect("a delay")))
        .collect();
    delays.sort_by(|a, b| a.1.total_cmp(&b.1));
    let ((early, d0), (late, d1)) = (
        delays.first().cloned().expect("a detection"),
        delays.last().cloned().expect("a detection"),
    );
    assert!(
        d1 - d0 > 0.2,
        "the two attacks are detected as fast: {delays:?}"
    );
    let allowed = round3((d0 + d1) / 2.0);
    let file = dir.join("late.toml");
    std::fs::write(&file, format!("[all]\nmax_detection_delay_s = {allowed}\n")).expect("scratch");
    let out = meshwatch()
        .arg("check")
        .arg(&log)
        .arg("--expect")
        .arg(&file)
        .output()
        .expect("meshwatch starts");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    let line = format!(
        "{}: max_detection_delay_s = {allowed}: {late} detected {} s after its attack began, allowed {allowed} s",
        log.display(),
        round3(d1)
    );
    assert!(
        stdout.lines().any(|l| l == line),
        "{line:?} not in\n{stdout}"
    );
    assert!(!stdout.contains(&format!(": {early} ")), "{stdout}");
}

#[test]
fn the_junit_files_validate_against_the_junit_schema() {
    let (pass, fail) = (passing(), tau_8());
    let text = std::fs::read_to_string(&fail.junit).expect("the JUnit file");
    let (expectations, logs) = tally(&fail.summary);
    assert!(
        text.contains(&format!(
            "<testsuites name=\"meshwatch check\" tests=\"{expectations}\""
        )),
        "{text}"
    );
    let suites = text.matches("<testsuite ").count();
    let cases = text.matches("<testcase ").count();
    assert_eq!((suites, cases), (logs, expectations), "{text}");
    // A failure per failed case, its message the first failure's numbers.
    let failed = text.matches("<failure message=\"").count();
    let last = fail.stdout.lines().last().unwrap_or("");
    assert!(
        failed > 0 && last.starts_with(&format!("check: {failed} failed of ")),
        "{failed} failures in the JUnit file, the check says {last:?}"
    );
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
    let (expectations, logs) = tally(&tau_8().summary);
    assert_eq!(logs, sample_logs().len(), "{text}");
    assert!(
        text.starts_with(&format!(
            "## meshwatch check: {expectations} expectations on {logs} logs, "
        )),
        "{text}"
    );
    let rows = text
        .lines()
        .filter(|l| l.contains(" | `") && (l.contains("✅") || l.contains("❌")))
        .count();
    assert_eq!(rows, expectations, "{text}");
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
