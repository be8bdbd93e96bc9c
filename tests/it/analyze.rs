//! `meshwatch analyze` on the sample logs, in each of their three forms: the
//! forensic story sample_logs/README.md tells of each, from the JSON report.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::common::{meshwatch, run_ok, scratch};

/// Writes `scenario` in all three forms into `dir`.
fn three_forms(dir: &Path, scenario: &str, extra: &[&str]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for (format, name) in [
        ("mcap", format!("{scenario}.mcap")),
        ("rosbag2-sqlite3", format!("{scenario}_sqlite3")),
        ("rosbag2-mcap", format!("{scenario}_bag_mcap")),
    ] {
        let path = dir.join(name);
        run_ok(
            meshwatch()
                .args([
                    "simulate", scenario, "--seed", "1", "--quiet", "--format", format, "--out",
                ])
                .arg(&path)
                .args(extra),
        );
        out.push(path);
    }
    out
}

fn analyze(log: &Path, report: &Path) -> Value {
    let out = meshwatch()
        .arg("analyze")
        .arg(log)
        .arg("--report")
        .arg(report)
        .arg("--quiet")
        .output()
        .expect("runs");
    assert_eq!(
        out.status.code(),
        Some(0),
        "analyze {} exited {:?}: {}",
        log.display(),
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&std::fs::read(report).expect("report written")).expect("report is JSON")
}

fn names(v: &Value) -> BTreeSet<String> {
    v.as_array()
        .expect("an array of names")
        .iter()
        .map(|n| n.as_str().expect("a name").to_string())
        .collect()
}

fn set(items: &[&str]) -> BTreeSet<String> {
    items.iter().map(|s| s.to_string()).collect()
}

/// Subjects that `observer` placed in its R_i, and whose signature it recognised.
fn view_of(report: &Value, observer: &str) -> (BTreeSet<String>, BTreeSet<String>) {
    let mut isolated = BTreeSet::new();
    let mut signature = BTreeSet::new();
    for (subject, r) in report["robots"].as_object().expect("robots") {
        if names(&r["isolated_by"]).contains(observer) {
            isolated.insert(subject.trim_start_matches("robot").to_string());
        }
        if names(&r["signature_seen_by"]).contains(observer) {
            signature.insert(subject.trim_start_matches("robot").to_string());
        }
    }
    (isolated, signature)
}

/// The parts of a report that must not depend on the log's form.
fn story(report: &Value) -> Value {
    serde_json::json!({
        "robots": report["robots"],
        "events": report["events"],
        "object_estimates": report["object_estimates"],
        "score": report["score"],
        "fidelity": report["fidelity"],
        "messages": report["messages"],
    })
}

#[test]
fn paper_sim_tells_the_papers_story_in_every_form() {
    let dir = scratch("analyze_paper_sim");
    let mut stories = Vec::new();
    for log in three_forms(&dir, "paper_sim_n10", &[]) {
        let r = analyze(&log, &dir.join("report.json"));
        let what = log.display().to_string();
        let robots = &r["robots"];
        for attacked in ["robot4", "robot8"] {
            assert_eq!(
                robots[attacked]["verdict"], "compromised",
                "{what}: {attacked}"
            );
        }
        for (name, robot) in robots.as_object().expect("robots") {
            if name != "robot4" && name != "robot8" {
                assert_ne!(
                    robot["verdict"], "compromised",
                    "{what}: honest {name} compromised"
                );
            }
        }
        let score = &r["score"];
        assert_eq!(
            names(&score["detected"]),
            set(&["robot4", "robot8"]),
            "{what}"
        );
        for attacked in ["robot4", "robot8"] {
            let delay = score["first_detection_delay_s"][attacked]
                .as_f64()
                .expect("a delay");
            assert!(
                delay <= 10.0,
                "{what}: {attacked} detected {delay} s after onset"
            );
        }
        assert_eq!(score["false_isolations"], 0, "{what}");

        // Observer 7 (the paper's Fig. 5): CUSIGN leaves its bounds for
        // {1, 2, 4, 8, 10} and the signature is recognised for {1, 2, 10}.
        let (isolated, signature) = view_of(&r, "robot7");
        assert_eq!(
            isolated,
            set(&["1", "2", "4", "8", "10"]),
            "{what}: robot7 isolated"
        );
        assert_eq!(
            signature,
            set(&["1", "2", "10"]),
            "{what}: robot7 recognised"
        );

        // The object estimates land within 0.5 m of the object.
        let estimates = r["object_estimates"].as_array().expect("estimates");
        assert!(!estimates.is_empty(), "{what}");
        for e in estimates {
            let err = e["error_m"].as_f64().expect("the log knows the object");
            assert!(err < 0.5, "{what}: estimate {e} is {err} m off");
        }

        // The replay reproduces every on-board decision.
        assert!(
            r["fidelity"]["compared"].as_u64().unwrap() > 10_000,
            "{what}"
        );
        assert_eq!(
            r["fidelity"]["disagreements"], 0,
            "{what}: {}",
            r["fidelity"]["first"]
        );

        // Every message read is accounted for.
        let m = &r["messages"];
        assert_eq!(m["read"], m["used"], "{what}: {m}");
        stories.push(story(&r));
    }
    assert_eq!(
        stories[0], stories[1],
        "MCAP and rosbag2-sqlite3 tell different stories"
    );
    assert_eq!(
        stories[0], stories[2],
        "MCAP and rosbag2-MCAP tell different stories"
    );
}

#[test]
fn turtlebot_experiment_observer_1_finds_4_compromised_and_2_hidden_in_every_form() {
    let dir = scratch("analyze_turtlebot");
    for log in three_forms(&dir, "turtlebot_exp_n5", &[]) {
        let r = analyze(&log, &dir.join("report.json"));
        let what = log.display().to_string();
        assert_eq!(
            r["robots"]["robot4"]["observers"]["robot1"], "compromised",
            "{what}"
        );
        assert!(
            names(&r["robots"]["robot2"]["signature_seen_by"]).contains("robot1"),
            "{what}"
        );
        assert_eq!(r["robots"]["robot4"]["verdict"], "compromised", "{what}");
        assert_eq!(r["score"]["false_isolations"], 0, "{what}");
        assert_eq!(r["fidelity"]["disagreements"], 0, "{what}");
    }
}

#[test]
fn nominal_run_over_30_minutes_isolates_nobody() {
    let dir = scratch("analyze_nominal_30min");
    let log = dir.join("nominal_1800.mcap");
    run_ok(
        meshwatch()
            .args([
                "simulate",
                "nominal_n10",
                "--seed",
                "1",
                "--quiet",
                "--duration",
                "1800",
                "--out",
            ])
            .arg(&log),
    );
    let r = analyze(&log, &dir.join("report.json"));
    for (name, robot) in r["robots"].as_object().expect("robots") {
        assert_eq!(robot["verdict"], "trusted", "{name}");
        assert!(
            robot["compromised_by"].as_array().unwrap().is_empty(),
            "{name}"
        );
    }
    let score = &r["score"];
    assert_eq!(score["false_isolations"], 0, "{score}");
    let hours = score["honest_pair_hours"].as_f64().unwrap();
    assert!(hours > 20.0, "{hours} pair-hours monitored");
    // What the settings promise per pair-hour, and what the run shows.
    let promised = r["parameters"]["computed"]["false_isolations_per_pair_hour"]
        .as_f64()
        .unwrap();
    assert!(promised <= 0.01, "{promised}");
    for (rate, fraction) in score["honest_time_outside_bounds"].as_object().unwrap() {
        assert!(
            fraction.as_f64().unwrap() < 1e-3,
            "{rate} outside its bounds {fraction} of the time"
        );
    }
    eprintln!(
        "nominal_n10, 1800 s: {hours:.1} honest pair-hours, false isolations {} (promised at most {promised:.4}/pair-hour), time outside bounds {}",
        score["false_isolations"], score["honest_time_outside_bounds"]
    );
}

#[test]
fn analyze_with_no_log_runs_on_the_bundled_sample() {
    let dir = scratch("analyze_bundled");
    let report = dir.join("r.json");
    let out = run_ok(meshwatch().arg("analyze").arg("--report").arg(&report));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("robot4") && text.contains("compromised"),
        "{text}"
    );
    let r: Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert!(r["logs"][0]
        .as_str()
        .unwrap()
        .ends_with("sample_logs/paper_sim_n10.mcap"));
}

#[test]
fn a_bad_override_names_the_key_and_fails() {
    let out = meshwatch()
        .args(["analyze", "--set", "detector.ell=zero"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("detector.ell"), "{err}");
}

#[test]
fn sample_logs_regenerate_byte_for_byte() {
    let dir = scratch("regenerate");
    for scenario in [
        "paper_sim_n10",
        "turtlebot_exp_n5",
        "nominal_n10",
        "link_attack_n6",
    ] {
        let out = dir.join(format!("{scenario}.mcap"));
        run_ok(
            meshwatch()
                .args(["simulate", scenario, "--seed", "1", "--quiet", "--out"])
                .arg(&out),
        );
        let committed = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("sample_logs")
            .join(format!("{scenario}.mcap"));
        let same = std::fs::read(&out).unwrap() == std::fs::read(&committed).unwrap();
        assert!(
            same,
            "{} is not what the code writes now: run sample_logs/regenerate.sh",
            committed.display()
        );
    }
}

#[test]
fn a_lossy_radio_is_handled_and_counted_and_changes_no_decision() {
    // paper_sim_n10 with 5% of broadcasts lost per receiver: residuals that
    // would span a missed broadcast, or lack a neighbour's, are not formed
    // and are counted; the story stays the same and the replay still
    // reproduces every on-board decision.
    let dir = scratch("analyze_lossy");
    let base = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/sample_logs/paper_sim_n10.toml"
    ))
    .unwrap();
    let scenario = dir.join("lossy.toml");
    std::fs::write(
        &scenario,
        base.replace("seed = 1\n", "seed = 1\npacket_loss = 0.05\n"),
    )
    .unwrap();
    let log = dir.join("lossy.mcap");
    run_ok(
        meshwatch()
            .arg("simulate")
            .arg(&scenario)
            .args(["--quiet", "--out"])
            .arg(&log),
    );
    let r = analyze(&log, &dir.join("report.json"));
    assert_eq!(names(&r["score"]["detected"]), set(&["robot4", "robot8"]));
    assert_eq!(r["score"]["false_isolations"], 0);
    assert_eq!(
        r["fidelity"]["disagreements"], 0,
        "{}",
        r["fidelity"]["first"]
    );
    let no_residual = &r["messages"]["no_residual"];
    assert!(
        no_residual["missed_broadcast"].as_u64().unwrap() > 1000,
        "{no_residual}"
    );
    assert!(
        no_residual["neighbors_unheard"].as_u64().unwrap() > 1000,
        "{no_residual}"
    );
}

/// `analyze` of `log` with `--set` overrides: the report and the exit code.
fn analyze_with(log: &Path, report: &Path, sets: &[&str]) -> (Value, Option<i32>) {
    let mut cmd = meshwatch();
    cmd.arg("analyze")
        .arg(log)
        .arg("--report")
        .arg(report)
        .arg("--quiet");
    for s in sets {
        cmd.args(["--set", s]);
    }
    let out = cmd.output().expect("runs");
    let r = serde_json::from_slice(&std::fs::read(report).expect("report written"))
        .expect("report is JSON");
    (r, out.status.code())
}

#[test]
fn an_attack_on_a_settled_mesh_ends_compromised_not_hidden() {
    // The bundled scenario: six vehicles at rest at the goal, then a
    // 1.5 cm/s drift on robot3's broadcasts from 90 s. A vehicle at rest
    // has a speed residual of noise; with every switch rate inside its
    // bounds (a huge variance) the switch rate alone would read a
    // signature, and the motion check alone must still refuse it.
    let dir = scratch("analyze_settled_attack");
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_logs/settled_attack_n6.mcap");
    for sets in [&[][..], &["signature.switch_variance=1"][..]] {
        let (r, code) = analyze_with(&log, &dir.join("report.json"), sets);
        assert_eq!(code, Some(0), "{sets:?}");
        assert_eq!(r["robots"]["robot3"]["verdict"], "compromised", "{sets:?}");
        assert!(
            names(&r["robots"]["robot3"]["signature_seen_by"]).is_empty(),
            "{sets:?}: a signature read from a drifting robot at rest"
        );
        assert_eq!(r["score"]["false_isolations"], 0, "{sets:?}");
        for e in r["events"].as_array().expect("events") {
            // robot3 itself sees its teammates through its own falsified
            // broadcasts: its accusations are its own view's.
            if e["observer"] != "robot3" {
                assert_eq!(e["subject"], "robot3", "{sets:?}: {e}");
            }
            if e["kind"] == "compromised" && !sets.is_empty() {
                let ev = &e["evidence"];
                let rate = ev["rate"].as_f64().unwrap();
                assert!(
                    ev["lower"].as_f64().unwrap() <= rate && rate <= ev["upper"].as_f64().unwrap()
                );
                let m = &ev["motion"];
                let unexplained = m["mean_speed"].as_f64() < m["speed_floor"].as_f64()
                    || m["decay_excess"].as_f64() > m["decay_margin"].as_f64()
                    || m["travel_excess"].as_f64() > m["travel_margin"].as_f64();
                assert!(unexplained, "{e}");
            }
        }
    }
}
