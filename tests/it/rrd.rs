//! `meshwatch analyze --rrd`: the .rrd read back with Rerun's own reader
//! (tests/python/check_rrd.py, in the venv scripts/pyenv.sh makes) and
//! checked against the JSON report and the log, and `rerun rrd verify` on the
//! .rrd of every sample log.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::{meshwatch, python, run_ok, scratch};

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sample_logs")
        .join(format!("{name}.mcap"))
}

fn check_rrd() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_rrd.py")
}

/// `analyze LOG --rrd DIR/NAME.rrd --report DIR/NAME.json`.
fn analyze_to_rrd(dir: &Path, name: &str, log: &Path) -> (PathBuf, PathBuf) {
    analyze_to_rrd_with(dir, name, log, &[])
}

/// The same, with `extra` arguments.
fn analyze_to_rrd_with(dir: &Path, name: &str, log: &Path, extra: &[&str]) -> (PathBuf, PathBuf) {
    let rrd = dir.join(format!("{name}.rrd"));
    let report = dir.join(format!("{name}.json"));
    run_ok(
        meshwatch()
            .arg("analyze")
            .arg(log)
            .arg("--rrd")
            .arg(&rrd)
            .arg("--report")
            .arg(&report)
            .arg("--quiet")
            .args(extra),
    );
    let size = std::fs::metadata(&rrd).expect("the .rrd was written").len();
    assert!(size > 0, "{} is empty", rrd.display());
    (rrd, report)
}

/// Runs check_rrd.py and returns its JSON summary.
fn read_back(python: &Path, rrd: &Path, report: &Path) -> serde_json::Value {
    read_back_with(python, rrd, report, &[])
}

/// The same, with check_rrd.py's `extra` arguments (`--observer`).
fn read_back_with(python: &Path, rrd: &Path, report: &Path, extra: &[&str]) -> serde_json::Value {
    let out = run_ok(
        Command::new(python)
            .arg(check_rrd())
            .arg(rrd)
            .arg(report)
            .args(extra),
    );
    serde_json::from_slice(&out.stdout).expect("check_rrd.py prints JSON")
}

/// check_rrd.py's hash of a recording's content (without its random ids).
fn digest(python: &Path, rrd: &Path) -> String {
    let out = run_ok(
        Command::new(python)
            .arg(check_rrd())
            .arg("--digest")
            .arg(rrd),
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

#[test]
fn paper_sim_rrd_reads_back_as_the_report_says() {
    let dir = scratch("rrd_paper_sim");
    let (rrd, report) = analyze_to_rrd(&dir, "paper_sim_n10", &sample("paper_sim_n10"));
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("the scratch dir exists")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");

    let Some(python) = python() else { return };
    let summary = read_back(&python, &rrd, &report);
    assert_eq!(summary["robots"], 10, "{summary}");
    assert_eq!(summary["log_checked"], true, "{summary}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report).expect("the report was written"))
            .expect("the report is JSON");
    let events = json["events"].as_array().expect("events").len();
    assert_eq!(summary["events"], events, "{summary}");
    // Fig. 5: from vehicle 7's view CUSIGN leaves its bounds for 1, 2, 4, 8, 10.
    let checked = summary["events_checked_against_series"]
        .as_u64()
        .expect("a count");
    assert!(checked >= 5, "{summary}");
}

#[test]
fn a_per_link_attack_draws_its_links_from_their_first_tampered_broadcast() {
    // link_attack_n6: robot3's broadcasts falsified to robot1 and robot2
    // only, from 30 s. The map shows the two links the report names, and
    // every robot coloured by the robots' own view, as the rest of the
    // drawing checks.
    let dir = scratch("rrd_link_attack");
    let (rrd, report) = analyze_to_rrd(&dir, "link_attack_n6", &sample("link_attack_n6"));
    let Some(python) = python() else { return };
    let summary = read_back_with(&python, &rrd, &report, &["--observer", "robot4"]);
    assert_eq!(summary["links"], 2, "{summary}");
    assert_eq!(summary["log_checked"], true, "{summary}");
}

#[test]
fn more_threads_give_the_report_and_the_rrd_of_one() {
    // `--jobs 2` runs the forensic view's observers on a thread of their
    // own, `--jobs 3` the reader as well; `--jobs 1` keeps everything on
    // one. Same report, byte for byte, and the same drawing, on every
    // sample log.
    let dir = scratch("rrd_jobs");
    let python = python();
    for name in [
        "link_attack_n6",
        "paper_sim_n10",
        "turtlebot_exp_n5",
        "nominal_n10",
        "settled_attack_n6",
    ] {
        let log = sample(name);
        let one = analyze_to_rrd_with(&dir, &format!("{name}_j1"), &log, &["--jobs", "1"]);
        let text = |p: &Path| std::fs::read_to_string(p).expect("a report");
        let a = text(&one.1);
        assert!(a.contains("\"forensic\""), "{name}: no forensic view");
        // Two: the forensic bank and the probe's follower; three: the
        // reader too.
        for jobs in ["2", "3"] {
            let more =
                analyze_to_rrd_with(&dir, &format!("{name}_j{jobs}"), &log, &["--jobs", jobs]);
            let b = text(&more.1);
            assert!(
                a == b,
                "{name}: the reports of one and {jobs} threads differ"
            );
            if let Some(python) = &python {
                assert_eq!(
                    digest(python, &one.0),
                    digest(python, &more.0),
                    "{name}, {jobs}"
                );
            }
        }
    }
}

#[test]
fn the_same_log_gives_the_same_rrd_content() {
    let dir = scratch("rrd_deterministic");
    let log = sample("paper_sim_n10");
    let (a, _) = analyze_to_rrd(&dir, "a", &log);
    let (b, _) = analyze_to_rrd(&dir, "b", &log);
    let Some(python) = python() else { return };
    let (da, db) = (digest(&python, &a), digest(&python, &b));
    assert!(!da.is_empty());
    assert_eq!(da, db, "two drawings of one log differ");
}

#[test]
fn a_log_drawn_in_pieces_gives_the_same_content_as_in_one_go() {
    // The replay hands the drawing its detector series in pieces of
    // MESHWATCH_DRAW_PIECE samples, and with each piece the map up to a cut
    // behind the replay (robots, trails, offsets, springs, cut edges and
    // ranges, with what carries over between pieces); the sample log (about
    // 100 000 samples) is one piece by default, 98 series pieces and some
    // 75 map pieces here.
    let dir = scratch("rrd_pieces");
    let log = sample("paper_sim_n10");
    let (whole, _) = analyze_to_rrd(&dir, "whole", &log);
    let pieces = dir.join("pieces.rrd");
    run_ok(
        meshwatch()
            .env("MESHWATCH_DRAW_PIECE", "1000")
            .arg("analyze")
            .arg(&log)
            .arg("--rrd")
            .arg(&pieces)
            .arg("--quiet"),
    );
    let Some(python) = python() else { return };
    let (a, b) = (digest(&python, &whole), digest(&python, &pieces));
    assert!(!a.is_empty());
    assert_eq!(a, b, "the drawing in pieces differs from the one in one go");
}

#[test]
fn rerun_rrd_verify_accepts_the_rrd_of_every_sample_log() {
    let dir = scratch("rrd_verify");
    let mut logs = vec![("paper_sim_n10".to_string(), sample("paper_sim_n10"))];
    for scenario in ["turtlebot_exp_n5", "nominal_n10"] {
        let log = dir.join(format!("{scenario}.mcap"));
        run_ok(
            meshwatch()
                .args(["simulate", scenario, "--seed", "1", "--quiet", "--out"])
                .arg(&log),
        );
        logs.push((scenario.to_string(), log));
    }
    let rrds: Vec<PathBuf> = logs
        .iter()
        .map(|(name, log)| analyze_to_rrd(&dir, name, log).0)
        .collect();
    let Some(python) = python() else { return };
    let rerun = python.with_file_name("rerun");
    assert!(
        rerun.exists(),
        "{} does not exist: run scripts/pyenv.sh (it installs rerun-sdk)",
        rerun.display()
    );
    for rrd in &rrds {
        run_ok(Command::new(&rerun).args(["rrd", "verify"]).arg(rrd));
    }
}

#[test]
fn an_rrd_without_its_footer_holds_the_same_drawing_and_verifies_once_optimized() {
    let dir = scratch("rrd_without_footer");
    let log = sample("paper_sim_n10");
    let (with, _) = analyze_to_rrd(&dir, "with", &log);
    let (without, _) = analyze_to_rrd_with(&dir, "without", &log, &["--rrd-without-footer"]);
    let Some(python) = python() else { return };
    let drawn = digest(&python, &with);
    assert!(!drawn.is_empty());
    assert_eq!(drawn, digest(&python, &without), "the drawing differs");
    let rerun = python.with_file_name("rerun");
    let rrd = |args: &[&str], file: &Path| {
        Command::new(&rerun)
            .arg("rrd")
            .args(args)
            .arg(file)
            .output()
            .expect("rerun runs")
    };
    // Without its manifest, `rerun rrd verify` refuses the file, saying so...
    let refused = rrd(&["verify"], &without);
    let said = String::from_utf8_lossy(&refused.stderr) + String::from_utf8_lossy(&refused.stdout);
    assert!(
        !refused.status.success() && said.contains("footer"),
        "{said}"
    );
    // ...and `rerun rrd optimize` (what --help says to run) writes it back.
    let optimized = dir.join("optimized.rrd");
    let out = rrd(&["optimize"], &without);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(&optimized, &out.stdout).unwrap();
    run_ok(Command::new(&rerun).args(["rrd", "verify"]).arg(&optimized));
    // Its chunks compacted, its drawing the same.
    assert_eq!(drawn, digest(&python, &optimized), "optimized, it differs");
}

#[test]
fn view_without_a_viewer_on_path_says_how_to_install_one() {
    let dir = scratch("rrd_no_viewer");
    let out = meshwatch()
        .env("PATH", &dir)
        .arg("view")
        .arg(sample("paper_sim_n10"))
        .arg("--quiet")
        .output()
        .expect("meshwatch starts");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("pip install rerun-sdk==0.36.3"),
        "stderr:\n{stderr}"
    );
}

#[test]
fn connect_to_nothing_fails_at_once_with_the_url() {
    let out = meshwatch()
        .arg("analyze")
        .arg(sample("paper_sim_n10"))
        .args(["--quiet", "--connect", "127.0.0.1:9"])
        .output()
        .expect("meshwatch starts");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("rerun+http://127.0.0.1:9/proxy"),
        "stderr:\n{stderr}"
    );
}

#[test]
fn an_unknown_observer_is_refused_before_anything_is_written() {
    let dir = scratch("rrd_bad_observer");
    let rrd = dir.join("x.rrd");
    let out = meshwatch()
        .arg("analyze")
        .arg(sample("paper_sim_n10"))
        .arg("--rrd")
        .arg(&rrd)
        .args(["--quiet", "--observer", "robot99"])
        .output()
        .expect("meshwatch starts");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("robot99"));
    assert!(!rrd.exists());
}
