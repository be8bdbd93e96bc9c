//! `meshwatch diff` (issue 22) on reports of paper_sim_n10: between
//! `detector.tau = 3` and `4` it names every verdict and every detection
//! delay that moved (found from the two reports here, not written down)
//! and exits 2; between two runs of the same input it says nothing changed
//! and exits 0; `--markdown` gives the same as tables. And `analyze
//! --summary-md`, written by the same runs.
//!
//! The three analyses run once (a `OnceLock`) for every test.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

use serde_json::Value;

use crate::common::{meshwatch, repo_root, run_ok, scratch};

struct Reports {
    tau3: PathBuf,
    tau4: PathBuf,
    tau3_again: PathBuf,
    summary: PathBuf,
}

fn reports() -> &'static Reports {
    static REPORTS: OnceLock<Reports> = OnceLock::new();
    REPORTS.get_or_init(|| {
        let dir = scratch("diff");
        let log = repo_root().join("sample_logs/paper_sim_n10.mcap");
        let analyze = |tau: u32, name: &str, extra: &[&std::ffi::OsStr]| {
            let report = dir.join(name);
            run_ok(
                meshwatch()
                    .arg("analyze")
                    .arg(&log)
                    .args([
                        "--set",
                        &format!("detector.tau={tau}"),
                        "--quiet",
                        "--report",
                    ])
                    .arg(&report)
                    .args(extra),
            );
            report
        };
        let summary = dir.join("summary.md");
        Reports {
            tau3: analyze(
                3,
                "tau3.json",
                &["--summary-md".as_ref(), summary.as_os_str()],
            ),
            tau4: analyze(4, "tau4.json", &[]),
            tau3_again: analyze(3, "tau3_again.json", &[]),
            summary,
        }
    })
}

fn diff(old: &Path, new: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let out: Output = meshwatch()
        .arg("diff")
        .arg(old)
        .arg(new)
        .args(extra)
        .output()
        .expect("meshwatch starts");
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("a report")).expect("JSON")
}

/// A number as the diff prints it: three decimals at most, no trailing
/// zeros.
fn shown(x: f64) -> String {
    let s = format!("{x:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The lines the diff must print under `heading`, from the two reports:
/// every verdict (the robot's, and each observer's) and every detection
/// delay (the first, and each observer's) that differs.
fn moved(old: &Value, new: &Value) -> (BTreeSet<String>, BTreeSet<String>) {
    let mut verdicts = BTreeSet::new();
    let robots = old["robots"].as_object().expect("robots");
    for (robot, o) in robots {
        let n = &new["robots"][robot];
        if o["verdict"] != n["verdict"] {
            verdicts.insert(format!(
                "  {robot}: {} -> {}",
                o["verdict"].as_str().unwrap(),
                n["verdict"].as_str().unwrap()
            ));
        }
        for (observer, v) in o["observers"].as_object().expect("observers") {
            let w = &n["observers"][observer];
            if v != w {
                verdicts.insert(format!(
                    "  {robot} (held by {observer}): {} -> {}",
                    v.as_str().unwrap(),
                    w.as_str().unwrap()
                ));
            }
        }
    }
    let mut delays = BTreeSet::new();
    let line = |what: String, a: f64, b: f64| {
        let change = b - a;
        let sign = if change > 0.0 { "+" } else { "" };
        format!(
            "  {what}: {} s -> {} s ({sign}{} s)",
            shown(a),
            shown(b),
            shown(change)
        )
    };
    let first = &old["score"]["first_detection_delay_s"];
    for (robot, a) in first.as_object().expect("first delays") {
        let (a, b) = (
            a.as_f64().unwrap(),
            new["score"]["first_detection_delay_s"][robot]
                .as_f64()
                .unwrap(),
        );
        if (a - b).abs() > 1e-6 {
            delays.insert(line(format!("{robot} first detected"), a, b));
        }
    }
    for (robot, by) in old["score"]["detection_delay_s"]
        .as_object()
        .expect("delays")
    {
        for (observer, a) in by.as_object().expect("per observer") {
            let a = a.as_f64().unwrap();
            let b = new["score"]["detection_delay_s"][robot][observer]
                .as_f64()
                .expect("the same observers detect under both");
            if (a - b).abs() > 1e-6 {
                delays.insert(line(format!("{robot} detected by {observer}"), a, b));
            }
        }
    }
    (verdicts, delays)
}

/// The lines under `heading:` in the diff's text.
fn section(text: &str, heading: &str) -> BTreeSet<String> {
    text.lines()
        .skip_while(|l| *l != format!("{heading}:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .map(str::to_string)
        .collect()
}

#[test]
fn tau_3_against_tau_4_names_every_verdict_and_delay_that_moved() {
    let r = reports();
    let (old, new) = (json(&r.tau3), json(&r.tau4));
    let (verdicts, delays) = moved(&old, &new);
    assert!(!delays.is_empty(), "tau 4 moved no delay: nothing to test");
    let (code, text) = diff(&r.tau3, &r.tau4, &[]);
    assert_eq!(code, Some(2), "{text}");
    assert_eq!(section(&text, "verdicts"), verdicts, "{text}");
    // The delays printed are the ones that moved, with the numbers.
    let printed = section(&text, "detection delays");
    assert_eq!(printed, delays, "{text}");
    assert!(
        section(&text, "parameters").contains("  detector.tau: 3 -> 4 (+1)"),
        "{text}"
    );
    assert!(!section(&text, "accusations").is_empty(), "{text}");
}

#[test]
fn two_runs_of_the_same_input_have_nothing_changed() {
    let r = reports();
    let (code, text) = diff(&r.tau3, &r.tau3_again, &[]);
    assert_eq!(code, Some(0), "{text}");
    assert_eq!(
        text,
        format!(
            "nothing changed between {} and {}\n",
            r.tau3.display(),
            r.tau3_again.display()
        )
    );
    let (code, md) = diff(&r.tau3, &r.tau3_again, &["--markdown"]);
    assert_eq!(code, Some(0), "{md}");
    assert!(
        md.starts_with("## meshwatch diff: nothing changed\n"),
        "{md}"
    );
}

#[test]
fn the_markdown_diff_has_the_same_changes_as_tables() {
    let r = reports();
    let (code, md) = diff(&r.tau3, &r.tau4, &["--markdown"]);
    assert_eq!(code, Some(2), "{md}");
    let (_, text) = diff(&r.tau3, &r.tau4, &[]);
    let changes = text
        .lines()
        .last()
        .expect("a count")
        .split(' ')
        .next()
        .unwrap()
        .to_string();
    assert!(
        md.starts_with(&format!("## meshwatch diff: {changes} changes\n")),
        "{md}"
    );
    assert!(md.contains("| mission key | old | new | change |\n| --- | --- | --- | --- |\n| detector.tau | 3 | 4 | +1 |"), "{md}");
    assert!(
        md.contains("| robot4 first detected | 3.6 s | 3.3 s | -0.3 s |"),
        "{md}"
    );
}

#[test]
fn what_is_not_a_report_is_refused() {
    let dir = scratch("diff-not-a-report");
    let file = dir.join("rows.json");
    std::fs::write(&file, "[1, 2]").expect("scratch is writable");
    let out = meshwatch()
        .arg("diff")
        .arg(&file)
        .arg(&reports().tau3)
        .output()
        .expect("meshwatch starts");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a meshwatch report"));
}

#[test]
fn analyze_writes_its_summary_as_markdown_tables() {
    let text = std::fs::read_to_string(&reports().summary).expect("the summary");
    let report = json(&reports().tau3);
    assert!(
        text.starts_with("## meshwatch: paper_sim_n10.mcap\n"),
        "{text}"
    );
    for (robot, r) in report["robots"].as_object().expect("robots") {
        let first = r["first_isolation_s"]
            .as_f64()
            .map_or(String::new(), |t| format!("{t:.1}"));
        let row = format!("| {robot} | {} | {first} |", r["verdict"].as_str().unwrap());
        assert!(text.contains(&row), "{row:?} not in\n{text}");
    }
    let read = format!("| read | {} |", report["messages"]["read"]);
    let attacked: Vec<&str> = report["score"]["attacked"]
        .as_array()
        .expect("a score")
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    let attacked = format!("| attacked | {} |", attacked.join(", "));
    for row in [read, attacked] {
        assert!(text.contains(&row), "{row:?} not in\n{text}");
    }
    assert!(text.contains("<details><summary>Accusations ("), "{text}");
}
