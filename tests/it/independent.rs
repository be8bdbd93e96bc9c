//! Logs meshwatch did not write (issue 12): an independent implementation
//! of the paper's model, `tests/python/fleetgen.py` (Python and rosbags,
//! written from the paper's equations by someone who did not read
//! meshwatch's simulator), records six robots at 10 Hz in each convention
//! real fleets use: synchronous ticks (the paper), asynchronous phases,
//! jitter, a step of latency, lost packets, simulation-time stamps, as
//! odometry only or as received broadcasts (with no odometry); its robots
//! run no detector. robot3's broadcasts drift by 5 cm/s from 30 s, with the
//! matching velocity offset.
//!
//! Analysed with default settings (the mission file says what the fleet
//! is, not how to read it): robot3 alone ends compromised, first isolated
//! within 10 s of its attack; no honest robot ever leaves trusted; the
//! timing rule found is the convention's; every time lies inside the log.
//! A nominal 10-minute run shows no verdict change at all.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::common::{meshwatch, python, repo_root, scratch};

/// What fleetgen wrote: the bag, its mission file and its truth; with
/// `--per-robot`, one bag per robot (`dir/<robot>`, topics without a
/// namespace), given to meshwatch as `robot=dir/robot` each.
pub(crate) struct Generated {
    pub(crate) bag: PathBuf,
    pub(crate) logs: Vec<String>,
    pub(crate) mission: PathBuf,
    pub(crate) truth: Value,
}

/// Runs fleetgen with `args` into a scratch directory of `case`.
pub(crate) fn generate(python: &Path, case: &str, args: &[&str]) -> Generated {
    let dir = scratch(&format!("independent-{case}"));
    let out = std::process::Command::new(python)
        .arg(repo_root().join("tests/python/fleetgen.py"))
        .args(args)
        .arg("--out")
        .arg(&dir)
        .output()
        .expect("fleetgen starts");
    assert!(
        out.status.success(),
        "fleetgen {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let truth = std::fs::read_to_string(dir.join("truth.json")).expect("fleetgen wrote its truth");
    let truth: Value = serde_json::from_str(&truth).expect("the truth is JSON");
    let bag = dir.join("bag");
    let logs = if args.contains(&"--per-robot") {
        truth["robots"]
            .as_array()
            .expect("robots")
            .iter()
            .map(|r| {
                let r = r.as_str().expect("a name");
                format!("{r}={}", dir.join(r).display())
            })
            .collect()
    } else {
        vec![bag.display().to_string()]
    };
    Generated {
        bag,
        logs,
        mission: dir.join("mission.toml"),
        truth,
    }
}

/// `meshwatch analyze` with the mission file and nothing else: the report,
/// after checking that the run exited 0 (everything used, the model fits).
pub(crate) fn analyze(g: &Generated) -> Value {
    let (code, stdout, report) = analyze_with(g, &[]);
    assert_eq!(code, Some(0), "analyze {:?}:\n{stdout}", g.logs);
    report
}

/// `meshwatch analyze` with the mission file and `extra` arguments: its
/// exit code, what it printed (standard output, then error), and the report.
pub(crate) fn analyze_with(g: &Generated, extra: &[&str]) -> (Option<i32>, String, Value) {
    let report = g.bag.with_file_name("report.json");
    let out = meshwatch()
        .arg("analyze")
        .args(&g.logs)
        .arg("--mission")
        .arg(&g.mission)
        .args(extra)
        .arg("--report")
        .arg(&report)
        .output()
        .expect("meshwatch starts");
    let printed = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text =
        std::fs::read_to_string(&report).unwrap_or_else(|e| panic!("no report ({e}):\n{printed}"));
    (
        out.status.code(),
        printed,
        serde_json::from_str(&text).expect("JSON"),
    )
}

/// Every event of the report whose subject is not `attacked`, as text.
pub(crate) fn others(report: &Value, attacked: &str) -> Vec<String> {
    report["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter(|e| e["subject"] != attacked)
        .map(|e| {
            format!(
                "{} {} -> {} {}",
                e["t_s"], e["observer"], e["subject"], e["kind"]
            )
        })
        .collect()
}

/// The attacked robot alone compromised, first isolated within 10 s of its
/// attack, no other robot ever accused, the timing rule one of `rules`,
/// every time inside the log.
fn check_attack(args: &[&str], rules: &[&str]) {
    check_attack_within(args, rules, 10.0);
}

/// [`check_attack`] with a delay of at most `within_s` to the first
/// isolation; the report, for more checks.
pub(crate) fn check_attack_within(args: &[&str], rules: &[&str], within_s: f64) -> Option<Value> {
    let python = python()?;
    let case = args.join("_").replace("--", "");
    let g = generate(&python, &case, args);
    let report = analyze(&g);
    let attacked = g.truth["attacked"].as_str().expect("an attacked robot");
    let onset = g.truth["attack"]["start_s_after_first_message"]
        .as_f64()
        .expect("the attack's onset");
    for (name, robot) in report["robots"].as_object().expect("robots") {
        let expected = if name == attacked {
            "compromised"
        } else {
            "trusted"
        };
        assert_eq!(robot["verdict"], expected, "{case}: {name}");
    }
    let accused = others(&report, attacked);
    assert!(
        accused.is_empty(),
        "{case}: honest robots accused: {accused:?}"
    );
    let first = report["robots"][attacked]["first_isolation_s"]
        .as_f64()
        .expect("the attacked robot was isolated");
    assert!(
        first >= onset && first <= onset + within_s,
        "{case}: {attacked} first isolated at {first} s, its attack began at {onset} s"
    );
    let rule = report["model_fit"]["timing"]["rule"]
        .as_str()
        .expect("a rule");
    assert!(
        rules.contains(&rule),
        "{case}: timing {rule}, expected one of {rules:?}"
    );
    assert!(
        report["model_fit"]["misfit_robots"]
            .as_array()
            .is_some_and(|m| m.is_empty()),
        "{case}: {}",
        report["model_fit"]
    );
    let duration = report["duration_s"].as_f64().expect("a duration");
    for e in report["events"].as_array().expect("events") {
        let t = e["t_s"].as_f64().expect("a time");
        assert!(
            (0.0..=duration).contains(&t),
            "{case}: event at {t} s of {duration}"
        );
    }
    Some(report)
}

#[test]
fn synchronous_odometry_finds_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "sync",
            "--profile",
            "odometry",
            "--format",
            "sqlite3",
        ],
        &["same_step"],
    );
}

#[test]
fn synchronous_received_broadcasts_without_odometry_find_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "sync",
            "--profile",
            "received",
            "--format",
            "mcap",
        ],
        &["same_step"],
    );
}

#[test]
fn asynchronous_odometry_finds_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "async",
            "--profile",
            "odometry",
            "--format",
            "mcap",
        ],
        &["latest_before", "same_step"],
    );
}

#[test]
fn asynchronous_received_broadcasts_find_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "async",
            "--profile",
            "received",
            "--format",
            "sqlite3",
        ],
        &["latest_before", "same_step"],
    );
}

#[test]
fn a_step_of_latency_in_odometry_finds_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "latency",
            "--profile",
            "odometry",
            "--format",
            "sqlite3",
        ],
        &["one_step_late", "latest_before"],
    );
}

#[test]
fn a_step_of_latency_in_received_broadcasts_finds_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "latency",
            "--profile",
            "received",
            "--format",
            "mcap",
        ],
        &["one_step_late", "latest_before"],
    );
}

#[test]
fn jittered_ticks_in_odometry_find_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "jitter",
            "--profile",
            "odometry",
            "--format",
            "mcap",
        ],
        &["latest_before", "same_step"],
    );
}

#[test]
fn lost_packets_in_received_broadcasts_find_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "sync",
            "--profile",
            "received",
            "--drop",
            "0.05",
            "--format",
            "sqlite3",
        ],
        &["same_step"],
    );
}

#[test]
fn one_bag_per_robot_with_topics_without_a_namespace_given_as_name_path_finds_the_attacked_robot_alone(
) {
    check_attack(
        &["--per-robot", "--timing", "async", "--profile", "odometry"],
        &["latest_before", "same_step"],
    );
}

#[test]
fn one_bag_per_robot_of_received_broadcasts_finds_the_attacked_robot_alone() {
    check_attack(
        &["--per-robot", "--timing", "async", "--profile", "received"],
        &["latest_before", "same_step"],
    );
}

#[test]
fn simulation_time_stamps_in_odometry_find_the_attacked_robot_alone_on_the_logs_clock() {
    check_attack(
        &[
            "--timing",
            "sync",
            "--profile",
            "odometry",
            "--sim-time",
            "1000",
            "--clock",
            "--format",
            "mcap",
        ],
        &["same_step"],
    );
}

#[test]
fn simulation_time_stamps_in_received_broadcasts_find_the_attacked_robot_alone() {
    check_attack(
        &[
            "--timing",
            "sync",
            "--profile",
            "received",
            "--sim-time",
            "1000",
            "--format",
            "sqlite3",
        ],
        &["same_step"],
    );
}

#[test]
fn a_received_log_with_odometry_shows_the_victims_own_accusations_as_such() {
    // With its own (true) odometry in the log, the attacked robot predicts its
    // teammates from a position they never used (they used the falsified
    // one): it accuses them, as it would have on board. Those accusations
    // are its alone, and marked as made by a compromised observer.
    check_victims_own_accusations(
        "sync_received_with_odom",
        &["--timing", "sync", "--profile", "received", "--with-odom"],
    );
}

/// A received-profile log with every robot's odometry (`args`): the attacked
/// robot alone compromised; every other robot trusted, accused only by the
/// attacked one, and marked as accused by a compromised observer.
pub(crate) fn check_victims_own_accusations(case: &str, args: &[&str]) {
    let Some(python) = python() else { return };
    let g = generate(&python, case, args);
    let report = analyze(&g);
    let attacked = g.truth["attacked"].as_str().expect("an attacked robot");
    assert_eq!(
        report["robots"][attacked]["verdict"], "compromised",
        "{case}"
    );
    for (name, robot) in report["robots"].as_object().expect("robots") {
        if name == attacked {
            continue;
        }
        assert_eq!(robot["verdict"], "trusted", "{case}: {name}");
        for a in robot["accusations"].as_array().expect("accusations") {
            assert_eq!(a["observer"], attacked, "{case}: {name}: {a}");
            assert_eq!(a["by_compromised_observer"], true, "{case}: {name}: {a}");
        }
    }
}

#[test]
fn a_nominal_ten_minute_run_shows_no_verdict_change_at_all() {
    let Some(python) = python() else { return };
    let g = generate(
        &python,
        "nominal_600",
        &[
            "--timing",
            "sync",
            "--profile",
            "odometry",
            "--no-attack",
            "--duration",
            "600",
            "--format",
            "mcap",
        ],
    );
    let report = analyze(&g);
    let events = report["events"].as_array().expect("events");
    assert!(
        events.is_empty(),
        "{} verdict changes: {:?}",
        events.len(),
        &events[..events.len().min(5)]
    );
    assert_eq!(report["model_fit"]["timing"]["rule"], "same_step");
}

#[test]
fn a_mission_whose_damping_is_not_the_fleets_is_a_model_misfit_never_an_accusation() {
    // The fleet's damping is 1.0; analysed as if it were 1.5, every
    // prediction of a moving robot is off from the start: the report says
    // the model does not fit, with the numbers, and exits 3 ("analysed,
    // with doubts"); no robot is reported compromised, the attacked one
    // included.
    let Some(python) = python() else { return };
    let g = generate(
        &python,
        "wrong_gains",
        &[
            "--timing",
            "sync",
            "--profile",
            "odometry",
            "--format",
            "mcap",
        ],
    );
    let (code, stdout, r) = analyze_with(&g, &["--set", "model.gamma_v=1.5"]);
    assert_eq!(code, Some(3), "{stdout}");
    let misfits = r["model_fit"]["misfit_robots"].as_array().expect("a list");
    assert_eq!(misfits.len(), 6, "{}", r["model_fit"]);
    assert!(!r["model_fit"]["remedies"].as_array().unwrap().is_empty());
    for (name, robot) in r["robots"].as_object().expect("robots") {
        assert_ne!(robot["verdict"], "compromised", "{name}");
    }
    let lead = stdout.lines().nth(2).unwrap_or_default();
    assert!(
        lead.starts_with("model misfit: "),
        "the summary leads with it:\n{stdout}"
    );
}

#[test]
fn a_sweep_over_a_log_without_ground_truth_says_what_it_cannot_score() {
    let Some(python) = python() else { return };
    // fleetgen keeps its truth beside the bag (truth.json), not in it.
    let g = generate(&python, "unscored", &["--duration", "40"]);
    let out = meshwatch()
        .arg("tune")
        .arg(&g.bag)
        .arg("--mission")
        .arg(&g.mission)
        .args(["--grid", "detector.tau=2,3"])
        .output()
        .expect("runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("1 of 1 logs carry no ground truth") && text.contains("Pareto front"),
        "{text}"
    );
    // Every row: no scored log, never on the front.
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("2\t") || l.starts_with("3\t"))
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    for row in rows {
        let cells: Vec<&str> = row.split('\t').collect();
        assert_eq!(cells[2], "0", "scored_logs: {row}");
        assert_eq!(cells.last(), Some(&"false"), "pareto: {row}");
    }
}
