//! Logs a team recorded in its own message types, and in ROS 1: one run of
//! `meshwatch simulate` (the paper's ten vehicles for 60 s: robot4 and
//! robot8 attacked, robot1 finding an object) rewritten by
//! `tests/python/teamgen.py` the ways real teams record, and checked there
//! by reading every output back:
//!
//! - team types (`teamnav_msgs/msg/PeerStates` on `/<r>/swarm/peers`, every
//!   broadcast a robot got at one log time in one message; the motion
//!   capture on `/vrpn_client_node/<r>/pose`; no `/status`, no metadata) in
//!   a rosbag2 bag of MCAP storage, read through the mapping
//!   `tests/data/team_mapping.toml` appended to the run's mission;
//! - the same team types in ROS 1 bags, bz2 and lz4 chunks;
//! - the schema's own types in ROS 1 bags and in an MCAP of `ros1`
//!   encoding (what `mcap convert` makes of a bag, with the run's metadata
//!   kept);
//! - the packed run in the schema's own types (`control.mcap`): what the
//!   team logs hold, readable without a mapping.
//!
//! Each must be judged as the simulator's own MCAP is: the same verdicts
//! per robot and pair, the same events (those of one instant in any order:
//! the report lists them as the records were read, and packing changes
//! that order), the same object estimates, nothing skipped or ignored.
//!
//! `meshwatch info` on the team log prints a starter `[[topics]]` block
//! for `/…/swarm/peers`; pasted into the mission, it reads the log alike.
//!
//! A team log carries no metadata: no ground truth, so no score. Whether
//! its motion capture alone should score it is left to an ignored test.

use std::cmp::Ordering;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::{json, Value};

use crate::common::{meshwatch, python, repo_root, run_ok, scratch};
use crate::independent::{analyze_with, Generated};

/// The mapping of the team types, a mission fragment.
const MAPPING: &str = "tests/data/team_mapping.toml";

/// The run and what teamgen made of it, made once per test run.
struct TeamRun {
    dir: PathBuf,
    /// The simulator's MCAP.
    schema: PathBuf,
    /// The mission it embeds.
    mission: PathBuf,
    /// That mission with the mapping after it.
    team_mission: PathBuf,
    /// teamgen's summary (its outputs, counts and what `--check` compared).
    summary: Value,
    /// The report on `schema`.
    reference: Value,
}

impl TeamRun {
    /// An output of teamgen, by its label (`team_ros2`, `team_bz2_bag`, ...).
    fn output(&self, label: &str) -> PathBuf {
        let path = self.summary["outputs"][label]
            .as_str()
            .unwrap_or_else(|| panic!("teamgen wrote no {label}: {}", self.summary["outputs"]));
        PathBuf::from(path)
    }
}

/// The run, or `None` when the Python peers are skipped.
fn team_run() -> Option<&'static TeamRun> {
    let python = python()?;
    static RUN: OnceLock<TeamRun> = OnceLock::new();
    Some(RUN.get_or_init(|| make(&python)))
}

fn make(python: &Path) -> TeamRun {
    let dir = scratch("team-logs");
    let schema = dir.join("schema.mcap");
    run_ok(
        meshwatch()
            .args(["simulate", "paper_sim_n10", "--duration", "60", "--quiet"])
            .arg("--out")
            .arg(&schema),
    );
    let out = run_ok(
        Command::new(python)
            .arg(repo_root().join("tests/python/teamgen.py"))
            .arg(&schema)
            .arg("--out-dir")
            .arg(dir.join("out"))
            .args(["--compression", "bz2", "--compression", "lz4", "--check"]),
    );
    let summary: Value = serde_json::from_slice(&out.stdout).expect("teamgen prints JSON");
    let mission = PathBuf::from(summary["outputs"]["mission"].as_str().expect("a mission"));
    let team_mission = dir.join("team_mission.toml");
    let mission_text = std::fs::read_to_string(&mission).expect("teamgen wrote the mission");
    let mapping = std::fs::read_to_string(repo_root().join(MAPPING)).expect("the mapping");
    std::fs::write(&team_mission, format!("{mission_text}\n{mapping}")).expect("scratch");
    let mut run = TeamRun {
        dir,
        schema: schema.clone(),
        mission,
        team_mission,
        summary,
        reference: Value::Null,
    };
    run.reference = judged(&run, "schema", &[&schema], &run.mission);
    assert!(
        run.reference["score"].is_object(),
        "the simulator's log embeds its ground truth"
    );
    run
}

/// `meshwatch analyze logs --mission mission --report`, in a directory of
/// its own (`case`): the report, after checking that everything read was
/// used (exit 0, nothing skipped nor ignored, the motion capture included).
fn judged(run: &TeamRun, case: &str, logs: &[&Path], mission: &Path) -> Value {
    let at = run.dir.join("reports").join(case);
    std::fs::create_dir_all(&at).expect("scratch");
    let g = Generated {
        bag: at.join("log"),
        logs: logs.iter().map(|p| p.display().to_string()).collect(),
        mission: mission.to_path_buf(),
        truth: Value::Null,
    };
    let (code, printed, report) = analyze_with(&g, &[]);
    assert_eq!(code, Some(0), "{case}: analyze {:?}:\n{printed}", g.logs);
    assert_eq!(
        report["messages"]["skipped"],
        json!({}),
        "{case}: every record used:\n{printed}"
    );
    report
}

/// The items of a report's array in a fixed order: by time, then by their
/// text (the report's order of one instant is the order records were read).
fn by_time(items: &Value) -> Vec<Value> {
    let mut items = items.as_array().expect("an array").clone();
    items.sort_by(|a, b| {
        let (ta, tb) = (a["t_s"].as_f64(), b["t_s"].as_f64());
        ta.partial_cmp(&tb)
            .unwrap_or(Ordering::Equal)
            .then_with(|| a.to_string().cmp(&b.to_string()))
    });
    items
}

/// What a report judged: the verdicts per robot and pair, the events, the
/// object estimates without their error (which needs the log's truth), the
/// duration.
fn judgement(report: &Value) -> Value {
    let estimates: Vec<Value> = by_time(&report["object_estimates"])
        .into_iter()
        .map(|mut e| {
            e.as_object_mut().expect("an estimate").remove("error_m");
            e
        })
        .collect();
    json!({
        "duration_s": report["duration_s"],
        "robots": report["robots"],
        "events": by_time(&report["events"]),
        "object_estimates": estimates,
    })
}

/// The first place two JSON values differ, as a path and both values.
fn first_difference(path: &str, want: &Value, got: &Value) -> Option<String> {
    match (want, got) {
        (Value::Object(w), Value::Object(g)) => {
            for key in w.keys().chain(g.keys().filter(|k| !w.contains_key(*k))) {
                let (a, b) = (
                    &w.get(key).cloned().unwrap_or(Value::Null),
                    &g.get(key).cloned().unwrap_or(Value::Null),
                );
                if let Some(d) = first_difference(&format!("{path}.{key}"), a, b) {
                    return Some(d);
                }
            }
            None
        }
        (Value::Array(w), Value::Array(g)) => {
            for (i, (a, b)) in w.iter().zip(g).enumerate() {
                if let Some(d) = first_difference(&format!("{path}[{i}]"), a, b) {
                    return Some(d);
                }
            }
            (w.len() != g.len()).then(|| format!("{path}: {} items, expected {}", g.len(), w.len()))
        }
        _ => (want != got).then(|| format!("{path}: {got}, expected {want}")),
    }
}

/// `report` judged as the simulator's own log was.
fn assert_judged_as_the_schema_log(run: &TeamRun, case: &str, report: &Value) {
    if let Some(d) = first_difference("", &judgement(&run.reference), &judgement(report)) {
        panic!("{case}: not judged as the schema log: {d}");
    }
}

/// The team's own types, read through the mapping with the run's mission.
fn check_team_log(label: &str, log: &Path) {
    let Some(run) = team_run() else { return };
    let report = judged(run, label, &[log], &run.team_mission);
    assert_judged_as_the_schema_log(run, label, &report);
    assert_eq!(
        report["fidelity"]["compared"], 0,
        "{label}: a team log has no /status"
    );
}

#[test]
fn teamgen_packs_every_broadcast_of_a_step_and_reads_each_output_back_as_the_run() {
    let Some(run) = team_run() else { return };
    let s = &run.summary;
    // Synchronous timing: a receiver gets every broadcast of a step at one
    // log time, 2 ms after the step; one message per receiver and step.
    let g = &s["grouping"];
    assert_eq!(g["grouped_fraction"], 1.0, "{g}");
    assert_eq!(g["peer_messages"], 10 * 600, "{g}");
    let broadcasts = g["broadcasts"].as_u64().expect("a count");
    // --check compared every record of each output with the run's.
    let labels = [
        "team_ros2",
        "team_bz2_bag",
        "team_lz4_bag",
        "schema_bz2_bag",
        "schema_lz4_bag",
        "schema_ros1_mcap",
        "control",
    ];
    for label in labels {
        let checked = &s["checked"][label];
        assert_eq!(checked["received"], broadcasts, "{label}: {checked}");
        assert_eq!(checked["odometry"], 6000, "{label}: {checked}");
        assert_eq!(checked["ground_truth"], 6000, "{label}: {checked}");
        let status = if label.starts_with("schema") { 6000 } else { 0 };
        assert_eq!(checked["status"], status, "{label}: {checked}");
    }
    assert!(run.schema.exists());
}

#[test]
fn the_packed_run_in_the_schemas_own_types_is_judged_as_the_schema_log() {
    // What the team logs hold (no status, one receiver's broadcasts of a
    // step together), readable today: a difference here is the packing's,
    // not the mapping's.
    let Some(run) = team_run() else { return };
    let report = judged(run, "control", &[&run.output("control")], &run.mission);
    assert_judged_as_the_schema_log(run, "control", &report);
}

#[test]
fn team_types_in_a_ros2_bag_read_through_the_mapping_are_judged_as_the_schema_log() {
    let Some(run) = team_run() else { return };
    check_team_log("team_ros2", &run.output("team_ros2"));
}

#[test]
fn team_types_in_the_bags_mcap_file_alone_are_judged_as_the_schema_log() {
    let Some(run) = team_run() else { return };
    check_team_log(
        "team_ros2_mcap",
        &run.output("team_ros2").join("team_ros2.mcap"),
    );
}

#[test]
fn team_types_in_a_ros1_bag_of_bz2_chunks_are_judged_as_the_schema_log() {
    let Some(run) = team_run() else { return };
    check_team_log("team_bz2_bag", &run.output("team_bz2_bag"));
}

#[test]
fn team_types_in_a_ros1_bag_of_lz4_chunks_are_judged_as_the_schema_log() {
    let Some(run) = team_run() else { return };
    check_team_log("team_lz4_bag", &run.output("team_lz4_bag"));
}

#[test]
fn the_schemas_types_in_ros1_bags_are_judged_as_the_schema_log() {
    let Some(run) = team_run() else { return };
    for label in ["schema_bz2_bag", "schema_lz4_bag"] {
        // A bag carries no metadata: the mission comes from the file.
        let report = judged(run, label, &[&run.output(label)], &run.mission);
        assert_judged_as_the_schema_log(run, label, &report);
        assert_eq!(report["fidelity"], run.reference["fidelity"], "{label}");
    }
}

#[test]
fn the_schemas_types_in_a_ros1_mcap_give_the_schema_logs_report_and_score() {
    let Some(run) = team_run() else { return };
    let label = "schema_ros1_mcap";
    let report = judged(run, label, &[&run.output(label)], &run.mission);
    assert_judged_as_the_schema_log(run, label, &report);
    // The records in the simulator's order, its metadata kept: the same
    // report, events in the same order, scored against the same truth.
    for key in ["events", "object_estimates", "fidelity", "score"] {
        assert_eq!(report[key], run.reference[key], "{label}: {key}");
    }
}

#[test]
fn team_logs_are_scored_from_their_motion_capture() {
    // A team log embeds no ground truth: the motion capture witnesses the
    // attacks (both of paper_sim_n10's drift the position), and the score
    // is computed against what it witnessed.
    let Some(run) = team_run() else { return };
    let want = &run.reference["score"];
    let onsets: Vec<(String, f64)> = run.reference["witnessed"]["attacks"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|w| {
                    (
                        w["robot"].as_str().unwrap().to_owned(),
                        w["start_s"].as_f64().unwrap(),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    // paper_sim_n10: robot4's drift from 15 s, robot8's from 20 s, at 0.02 m/s.
    let truth = [("robot4", 15.0), ("robot8", 20.0)];
    assert_eq!(onsets.len(), truth.len(), "witnessed: {onsets:?}");
    for ((robot, onset), (r, start)) in onsets.iter().zip(truth) {
        assert_eq!(robot, r);
        assert!(
            *onset >= start && *onset < start + 3.0,
            "{robot}: witnessed from {onset} s, attacked from {start} s"
        );
    }
    for label in ["team_ros2", "team_bz2_bag"] {
        let report = judged(run, label, &[&run.output(label)], &run.team_mission);
        let score = &report["score"];
        assert_eq!(score["truth"], "witnessed", "{label}: {score}");
        assert_eq!(report["witnessed"], run.reference["witnessed"], "{label}");
        for key in ["attacked", "detected", "missed"] {
            assert_eq!(score[key], want[key], "{label}: score.{key}");
        }
        // The witnessed onset is later than the true one: the delays are
        // shorter by as much, never longer.
        for (robot, onset) in &onsets {
            let true_start = truth.iter().find(|t| t.0 == robot).unwrap().1;
            let got = score["first_detection_delay_s"][robot].as_f64().unwrap();
            let full = want["first_detection_delay_s"][robot].as_f64().unwrap();
            assert!(
                (got - (full - (onset - true_start))).abs() < 1e-6,
                "{label}: {robot} first isolated {got} s after the witnessed onset, {full} s after the true one"
            );
        }
    }
}

#[test]
fn info_on_a_team_log_without_a_mapping_prints_a_starter_mapping_that_reads_it() {
    let Some(run) = team_run() else { return };
    let log = run.output("team_ros2");
    let out = run_ok(meshwatch().arg("info").arg(&log));
    let printed = String::from_utf8_lossy(&out.stdout);
    let block = starter_block(&printed, "/swarm/peers")
        .unwrap_or_else(|| panic!("no [[topics]] block for /…/swarm/peers:\n{printed}"));
    let mission_text = std::fs::read_to_string(&run.mission).expect("the mission");
    let mission = run.dir.join("starter_mission.toml");
    let filled = with_robot_ids(&block, "robot{id}");
    std::fs::write(&mission, format!("{mission_text}\n{filled}\n")).expect("scratch");
    let report = judged(run, "starter", &[&log], &mission);
    assert_judged_as_the_schema_log(run, "starter", &report);
}

/// The `[[topics]]` block of `printed` whose lines mention `topic`: from
/// its `[[topics]]` line to the next one or the first line that is not
/// TOML (a comment, a table header, `key = value`, blank), unindented.
fn starter_block(printed: &str, topic: &str) -> Option<String> {
    let lines: Vec<&str> = printed.lines().collect();
    let is_toml = |l: &str| {
        let t = l.trim();
        t.is_empty()
            || t.starts_with('#')
            || t.starts_with('[')
            || t.split_once('=').is_some_and(|(k, _)| {
                let k = k.trim();
                !k.is_empty()
                    && k.chars()
                        .all(|c| c.is_ascii_alphanumeric() || "_-.\"".contains(c))
            })
    };
    for (i, first) in lines.iter().enumerate() {
        if first.trim() != "[[topics]]" {
            continue;
        }
        let indent = first.len() - first.trim_start().len();
        let mut block = vec![first.trim()];
        for l in &lines[i + 1..] {
            if l.trim() == "[[topics]]" || !is_toml(l) {
                break;
            }
            block.push(l.get(indent..).unwrap_or(l.trim()));
        }
        let text = block.join("\n");
        if text.contains(topic) {
            return Some(text.trim_end().to_string());
        }
    }
    None
}

/// `block` with `robot_ids = "<pattern>"` when it gives none or a
/// placeholder (a value with `<`, `>`, `…` or `?`, or without `{id}`): the
/// team's ids are integers, which a starter cannot name.
fn with_robot_ids(block: &str, pattern: &str) -> String {
    let given = block.lines().find_map(|l| {
        let (k, v) = l.split_once('=')?;
        let v = v.split_once('#').map_or(v, |(v, _comment)| v);
        (k.trim() == "robot_ids").then(|| v.trim().to_string())
    });
    let usable = given
        .as_deref()
        .is_some_and(|v| v.contains("{id}") && !v.contains(['<', '>', '…', '?']));
    if usable {
        return block.to_string();
    }
    let mut out = Vec::new();
    for l in block.lines() {
        if l.split_once('=')
            .is_some_and(|(k, _)| k.trim() == "robot_ids")
        {
            continue;
        }
        out.push(l.to_string());
        if l.trim() == "[[topics]]" {
            out.push(format!("robot_ids = \"{pattern}\""));
        }
    }
    out.join("\n")
}

#[test]
fn a_starter_block_is_found_and_given_robot_ids_when_it_leaves_them_open() {
    let printed = "topic  type\n/r1/swarm/peers  teamnav_msgs/msg/PeerStates\n\nstarter mapping:\n  [[topics]]\n  topic = \"/{robot}/swarm/peers\"\n  role = \"received\"\n  robot_ids = \"<name>{id}\"   # fill in\n\n  [topics.fields]\n  sender = \"states[:].id\"\nend of info\n";
    let block = starter_block(printed, "/swarm/peers").expect("a block");
    assert!(
        block.starts_with("[[topics]]\ntopic = ") && block.ends_with("sender = \"states[:].id\""),
        "{block}"
    );
    let filled = with_robot_ids(&block, "robot{id}");
    assert_eq!(
        filled.lines().nth(1),
        Some("robot_ids = \"robot{id}\""),
        "{filled}"
    );
    assert_eq!(filled.matches("robot_ids").count(), 1, "{filled}");
    // As `info` prints it: a comment above, the fields' table right after.
    let printed = "Nothing reads the topics below:\n\n# /r1/swarm/peers (teamnav_msgs/PeerStates): a starter\n[[topics]]\ntopic = \"/{robot}/swarm/peers\"\nrobot_ids = \"tb{id}\"   # how is an id named?\n[topics.fields]\nsender = \"states[:].id\"\n";
    let block = starter_block(printed, "/swarm/peers").expect("a block");
    assert_eq!(with_robot_ids(&block, "robot{id}"), block);
    assert!(block.ends_with("sender = \"states[:].id\""), "{block}");
}
