//! `meshwatch simulate`: the sample scenarios behave as the paper says,
//! shown from what the log records (the robots' `/<r>/status` topics).

use std::collections::{BTreeMap, BTreeSet};

use meshwatch_analyze::GroundTruth;
use meshwatch_ingest::Message;

use crate::common::{meshwatch, run_ok, scratch};

/// (t_s, robot, mode, compromised, object estimate) of one status message.
type StatusRow = (f64, String, String, Vec<String>, [f64; 2]);

struct StatusLog {
    truth: GroundTruth,
    /// In log order.
    statuses: Vec<StatusRow>,
}

fn simulate_and_read(name: &str, scenario: &str, extra: &[&str]) -> StatusLog {
    let dir = scratch(name);
    let out = dir.join("run.mcap");
    run_ok(
        meshwatch()
            .args(["simulate", scenario, "--out"])
            .arg(&out)
            .args(["--seed", "1", "--quiet"])
            .args(extra),
    );
    let reader = meshwatch_ingest::open(&out).expect("the log opens");
    // The complete ground truth (with the discoveries) is written last.
    let meta = &reader.metadata()["meshwatch_run"];
    let truth = GroundTruth::from_json(&meta["ground_truth"]).expect("ground truth is JSON");
    let mut statuses = Vec::new();
    let mut first = None;
    for rec in reader {
        let rec = rec.expect("the log reads");
        let t0 = *first.get_or_insert(rec.log_time_ns);
        if let Message::Status(s) = rec.message {
            let t = (s.header.stamp.as_nanos() as u64 - t0) as f64 / 1e9;
            statuses.push((
                t,
                s.robot,
                s.mode,
                s.compromised,
                [s.object_estimate[0], s.object_estimate[1]],
            ));
        }
    }
    StatusLog { truth, statuses }
}

#[test]
fn paper_sim_isolates_the_attacked_robots_on_board_and_no_honest_robot_stays_isolated() {
    let log = simulate_and_read("paper_sim_status", "paper_sim_n10", &[]);
    let attacked: BTreeMap<String, f64> = log
        .truth
        .attacks
        .iter()
        .map(|a| (a.robot.clone(), a.start_s))
        .collect();
    assert_eq!(
        attacked.keys().cloned().collect::<Vec<_>>(),
        ["robot4", "robot8"]
    );

    // No honest robot isolates an attacked one before its attack; the first
    // does so within 10 s of the onset, and at least five honest robots do.
    for (victim, onset) in &attacked {
        let mut isolators = BTreeMap::new();
        for (t, robot, _, compromised, _) in &log.statuses {
            if !attacked.contains_key(robot)
                && compromised.contains(victim)
                && !isolators.contains_key(robot)
            {
                assert!(
                    *t >= *onset,
                    "{robot} isolated {victim} at {t} s, before the attack at {onset} s"
                );
                isolators.insert(robot.clone(), *t);
            }
        }
        let first = isolators.values().cloned().fold(f64::INFINITY, f64::min);
        assert!(
            first - onset <= 10.0,
            "{victim} first isolated {:.1} s after onset",
            first - onset
        );
        assert!(isolators.len() >= 5, "only {isolators:?} isolated {victim}");
    }

    // At the end, no honest robot is isolated by an honest robot.
    let last_t = log.statuses.last().expect("statuses were logged").0;
    for (t, robot, _, compromised, _) in log.statuses.iter().filter(|s| s.0 == last_t) {
        if attacked.contains_key(robot) {
            continue;
        }
        let honest: Vec<_> = compromised
            .iter()
            .filter(|c| !attacked.contains_key(*c))
            .collect();
        assert!(
            honest.is_empty(),
            "{robot} still isolates {honest:?} at {t} s"
        );
        for victim in attacked.keys() {
            assert!(
                compromised.contains(victim),
                "{robot} no longer isolates {victim} at the end"
            );
        }
    }
}

#[test]
fn paper_sim_vehicle_1_discovers_the_object_and_its_neighbours_follow_it_there() {
    let log = simulate_and_read("paper_sim_follow", "paper_sim_n10", &[]);
    let object = log.truth.objects[0].position;
    let first = &log.truth.discoveries[0];
    assert_eq!(first.robot, "robot1", "{:?}", log.truth.discoveries);
    let discoverers: BTreeSet<_> = log
        .truth
        .discoveries
        .iter()
        .map(|d| d.robot.clone())
        .collect();

    // Followers: robots that went hidden without sensing the object first,
    // with an estimate of it within 0.5 m.
    let mut followers = BTreeMap::new();
    for (t, robot, mode, _, estimate) in &log.statuses {
        let sensed_before = log
            .truth
            .discoveries
            .iter()
            .any(|d| &d.robot == robot && d.t_s <= *t);
        if mode == "hidden" && !sensed_before && !followers.contains_key(robot) {
            let error =
                ((estimate[0] - object[0]).powi(2) + (estimate[1] - object[1]).powi(2)).sqrt();
            assert!(
                error < 0.5,
                "{robot} followed an estimate {error:.2} m off the object"
            );
            assert!(
                *t > first.t_s,
                "{robot} followed before robot1 found anything"
            );
            followers.insert(robot.clone(), *t);
        }
    }
    assert!(
        followers.len() >= 2,
        "followers {followers:?} (discoverers {discoverers:?})"
    );
    assert!(followers.contains_key("robot10"), "{followers:?}");

    // Everyone returns to the primary model once the task is done.
    let task = 20.0;
    for (t, robot, mode, _, _) in &log.statuses {
        if mode == "hidden" {
            let since = followers.get(robot).copied().or_else(|| {
                log.truth
                    .discoveries
                    .iter()
                    .find(|d| &d.robot == robot)
                    .map(|d| d.t_s)
            });
            let since =
                since.unwrap_or_else(|| panic!("{robot} is hidden at {t} s with no reason"));
            assert!(
                *t - since <= task + 0.05,
                "{robot} still hidden {:.1} s after it switched",
                t - since
            );
        }
    }
}

#[test]
fn nominal_run_isolates_nobody() {
    let log = simulate_and_read("nominal_status", "nominal_n10", &[]);
    assert!(log.truth.attacks.is_empty() && log.truth.objects.is_empty());
    for (t, robot, mode, compromised, _) in &log.statuses {
        assert!(
            compromised.is_empty(),
            "{robot} isolated {compromised:?} at {t} s"
        );
        assert_eq!(mode, "primary");
    }
}

#[test]
fn simulate_is_deterministic_for_a_seed_and_differs_across_seeds() {
    let dir = scratch("determinism");
    let write = |name: &str, seed: &str| {
        let out = dir.join(name);
        run_ok(
            meshwatch()
                .args([
                    "simulate",
                    "turtlebot_exp_n5",
                    "--quiet",
                    "--duration",
                    "20",
                    "--seed",
                    seed,
                    "--out",
                ])
                .arg(&out),
        );
        std::fs::read(out).expect("written")
    };
    let a = write("a.mcap", "1");
    let b = write("b.mcap", "1");
    let c = write("c.mcap", "2");
    assert!(a == b, "two runs with seed 1 differ");
    assert!(a != c, "seeds 1 and 2 gave the same log");
}

#[test]
fn simulate_rejects_bad_arguments_with_a_message() {
    let dir = scratch("bad_args");
    let out = meshwatch()
        .args(["simulate", "no_such_scenario", "--out"])
        .arg(dir.join("x.mcap"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no_such_scenario") && err.contains("paper_sim_n10"),
        "{err}"
    );

    let out = meshwatch()
        .args([
            "simulate",
            "nominal_n10",
            "--set",
            "detector.tauu=3",
            "--out",
        ])
        .arg(dir.join("x.mcap"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("detector.tauu"), "{err}");
}
