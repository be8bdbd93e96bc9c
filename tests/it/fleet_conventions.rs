//! Real fleets' conventions (issue 19), on logs of the independent
//! generator `tests/python/fleetgen.py`: process noise stated as the
//! fleet's filter has it (`Q = q^2 I` on every state component, written
//! `noise.process_std = q`), each robot's odometry in its own frame tied to
//! the world by `/tf_static` (or by a moving `map -> robotN/odom` on `/tf`,
//! or by namespaced `/robotN/tf_static`), and records the recorder lost
//! (5 % and 20 %: the robots themselves lost nothing), alone and together
//! with issue 12's timing conventions and profiles.
//!
//! Analysed with default settings and the mission file the fleet wrote:
//! the attacked robot alone ends compromised, first isolated within 15 s of
//! its attack; no honest robot ever leaves trusted; no robot is a model
//! misfit; a robot on the hidden model ends trusted or hidden, with an
//! object estimate within 1 m.

use serde_json::Value;

use crate::common::python;
use crate::independent::{
    analyze, analyze_with, check_attack_within, check_victims_own_accusations, generate, others,
};

/// How long after its attack the attacked robot must be isolated, s.
const WITHIN_S: f64 = 15.0;

/// The fleet's filter and noise: `q = 0.01` on every state component.
const STATE_NOISE: [&str; 4] = ["--noise-convention", "state", "--process-std", "0.01"];

/// `check_attack_within` over the fleet's noise convention and `args`.
fn with_state_noise(args: &[&str], rules: &[&str]) -> Option<Value> {
    let all: Vec<&str> = STATE_NOISE.iter().chain(args).copied().collect();
    check_attack_within(&all, rules, WITHIN_S)
}

/// The report's noise section: the stated level did not fit, the measured
/// ones were used.
fn assert_measured_noise_used(report: &Value) {
    let noise = &report["noise"];
    assert_eq!(noise["source"], "measured", "{noise}");
    assert_eq!(noise["stated_fit"], false, "{noise}");
    let ratio = noise["stated_spread_ratio"].as_array().expect("a ratio");
    assert!(
        ratio.iter().all(|r| r.as_f64().unwrap() > 1.5),
        "the stated level predicts less spread than the log shows: {noise}"
    );
}

#[test]
fn noise_per_state_component_in_synchronous_odometry() {
    if let Some(r) = with_state_noise(
        &["--timing", "sync", "--profile", "odometry"],
        &["same_step"],
    ) {
        assert_measured_noise_used(&r);
    }
}

#[test]
fn noise_per_state_component_in_asynchronous_received_broadcasts() {
    if let Some(r) = with_state_noise(
        &[
            "--timing",
            "async",
            "--profile",
            "received",
            "--format",
            "mcap",
        ],
        &["latest_before", "same_step"],
    ) {
        assert_measured_noise_used(&r);
    }
}

#[test]
fn noise_per_state_component_with_a_step_of_latency() {
    with_state_noise(
        &[
            "--timing",
            "latency",
            "--profile",
            "odometry",
            "--format",
            "mcap",
        ],
        &["one_step_late", "latest_before"],
    );
}

#[test]
fn noise_per_state_component_with_jittered_ticks() {
    with_state_noise(
        &["--timing", "jitter", "--profile", "odometry"],
        &["latest_before", "same_step"],
    );
}

#[test]
fn noise_per_state_component_with_lost_packets_on_the_radio() {
    with_state_noise(
        &[
            "--timing",
            "sync",
            "--profile",
            "received",
            "--drop",
            "0.05",
        ],
        &["same_step"],
    );
}

#[test]
fn noise_per_state_component_in_simulation_time() {
    with_state_noise(
        &[
            "--timing",
            "sync",
            "--profile",
            "odometry",
            "--sim-time",
            "1000",
            "--clock",
        ],
        &["same_step"],
    );
}

#[test]
fn noise_per_state_component_one_bag_per_robot() {
    with_state_noise(
        &["--per-robot", "--timing", "async", "--profile", "received"],
        &["latest_before", "same_step"],
    );
}

#[test]
fn noise_stated_per_state_component_and_said_so_is_used_as_stated() {
    // The same fleet, its mission saying how it states the noise: the stated
    // level fits, and is used.
    let Some(python) = python() else { return };
    let g = generate(
        &python,
        "state_noise_stated",
        &[STATE_NOISE.as_slice(), &["--timing", "sync"]].concat(),
    );
    let mut text = std::fs::read_to_string(&g.mission).unwrap();
    text = text.replace("[noise]\n", "[noise]\nprocess_model = \"state\"\n");
    std::fs::write(&g.mission, text).unwrap();
    let report = analyze(&g);
    assert_eq!(report["noise"]["source"], "stated", "{}", report["noise"]);
    assert_eq!(report["noise"]["stated_fit"], true, "{}", report["noise"]);
    let attacked = g.truth["attacked"].as_str().unwrap();
    assert_eq!(report["robots"][attacked]["verdict"], "compromised");
    assert!(others(&report, attacked).is_empty());
}

#[test]
fn odometry_in_per_robot_frames_tied_by_tf_static() {
    let Some(r) = check_attack_within(
        &["--odom-frames", "--timing", "sync", "--profile", "odometry"],
        &["same_step"],
        WITHIN_S,
    ) else {
        return;
    };
    let frames = &r["frames"];
    assert_eq!(frames["world"], "world", "{frames}");
    for (name, p) in frames["robots"].as_object().expect("robots") {
        assert_eq!(p["by"], "tf", "{name}: {p}");
        let chain: Vec<&str> = p["chain"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_str().unwrap())
            .collect();
        assert_eq!(chain, [format!("{name}/odom").as_str(), "world"], "{name}");
    }
}

#[test]
fn odometry_in_per_robot_frames_one_bag_per_robot_each_with_its_tf_static() {
    check_attack_within(
        &[
            "--odom-frames",
            "--per-robot",
            "--timing",
            "async",
            "--profile",
            "odometry",
        ],
        &["latest_before", "same_step"],
        WITHIN_S,
    );
}

#[test]
fn odometry_in_per_robot_frames_tied_by_namespaced_tf_static() {
    check_attack_within(
        &[
            "--odom-frames",
            "--tf-namespaced",
            "--timing",
            "sync",
            "--profile",
            "odometry",
            "--format",
            "mcap",
        ],
        &["same_step"],
        WITHIN_S,
    );
}

#[test]
fn odometry_in_frames_that_move_on_tf_under_a_map_frame() {
    let Some(r) = check_attack_within(
        &[
            "--odom-frames",
            "--tf-moving",
            "--world-frame",
            "map",
            "--timing",
            "sync",
            "--profile",
            "odometry",
        ],
        &["same_step"],
        WITHIN_S,
    ) else {
        return;
    };
    assert_eq!(r["frames"]["world"], "map", "{}", r["frames"]);
}

#[test]
fn received_broadcasts_with_odometry_in_per_robot_frames() {
    // The observers' own odometry is in their frames, their broadcasts in
    // the world's: the tree puts them together. The attacked robot's own
    // accusations (it predicts from its true estimate, its teammates used
    // the falsified one) are marked as a compromised observer's.
    check_victims_own_accusations(
        "frames_received_with_odom",
        &[
            "--odom-frames",
            "--timing",
            "sync",
            "--profile",
            "received",
            "--with-odom",
        ],
    );
}

#[test]
fn a_robot_whose_frame_the_tree_does_not_reach_is_named_with_the_missing_link() {
    // robot3's `world -> robot3/odom` left out of the log: its odometry is
    // placed nowhere, and each of its messages is counted with the link the
    // log lacks; exit 2 (not everything could be used).
    let Some(python) = python() else { return };
    let g = generate(
        &python,
        "frames_missing_link",
        &[
            "--odom-frames",
            "--timing",
            "sync",
            "--profile",
            "odometry",
            "--format",
            "mcap",
            "--tf-omit",
            "robot3",
        ],
    );
    let (code, stdout, r) = analyze_with(&g, &[]);
    assert_eq!(code, Some(2), "{stdout}");
    let skipped = r["messages"]["skipped"].as_object().expect("skipped");
    let (reason, n) = skipped
        .iter()
        .find(|(k, _)| k.contains("robot3/odom"))
        .expect("robot3's odometry counted as unplaced");
    assert!(reason.contains("world -> robot3/odom"), "{reason}");
    assert_eq!(
        n.as_u64(),
        g.truth["counts"]["bag"]["/robot3/odom"].as_u64(),
        "{reason}"
    );
    // Where robot3 was is unknown, so its teammates' controls, which may
    // have felt its spring, cannot be predicted: no residual, and no one
    // accused for it.
    assert!(r["events"].as_array().unwrap().is_empty(), "{stdout}");
    assert!(
        r["messages"]["no_residual"]["teammate_unplaced"]
            .as_u64()
            .unwrap()
            > 0
    );
}

/// The attacked robot alone, with `share` of the records lost by the
/// recorder, over `seeds`.
fn records_lost(share: &str, profile: &str, seeds: &[&str]) {
    for seed in seeds {
        check_attack_within(
            &[
                "--record-loss",
                share,
                "--timing",
                "sync",
                "--profile",
                profile,
                "--seed",
                seed,
            ],
            &["same_step"],
            WITHIN_S,
        );
    }
}

#[test]
fn five_percent_of_the_records_lost_by_the_recorder() {
    records_lost("0.05", "odometry", &["1", "2"]);
    records_lost("0.05", "received", &["1", "2"]);
}

#[test]
fn a_fifth_of_the_odometry_records_lost_by_the_recorder() {
    records_lost("0.2", "odometry", &["1", "2", "3"]);
}

#[test]
fn a_fifth_of_the_received_records_lost_by_the_recorder() {
    let Some(r) = check_attack_within(
        &[
            "--record-loss",
            "0.2",
            "--timing",
            "async",
            "--profile",
            "received",
            "--seed",
            "4",
        ],
        &["latest_before", "same_step"],
        WITHIN_S,
    ) else {
        return;
    };
    let missing = r["messages"]["no_residual"]["neighbor_record_missing"]
        .as_u64()
        .unwrap_or(0);
    assert!(missing > 0, "{}", r["messages"]);
    records_lost("0.2", "received", &["1", "2"]);
}

#[test]
fn a_real_fleets_log_with_every_convention_at_once() {
    // The fleet's noise, per-robot frames on /tf_static, a tenth of the
    // records lost, asynchronous ticks, simulation time.
    with_state_noise(
        &[
            "--odom-frames",
            "--record-loss",
            "0.1",
            "--timing",
            "async",
            "--profile",
            "odometry",
            "--sim-time",
            "500",
            "--format",
            "mcap",
        ],
        &["latest_before", "same_step"],
    );
}

#[test]
fn the_wrong_damping_is_still_a_misfit_for_every_robot_under_the_fleets_noise() {
    let Some(python) = python() else { return };
    let g = generate(&python, "state_noise_wrong_damping", &STATE_NOISE);
    let (code, stdout, r) = analyze_with(&g, &["--set", "model.gamma_v=0.5"]);
    assert_eq!(code, Some(3), "{stdout}");
    assert_eq!(
        r["model_fit"]["misfit_robots"].as_array().unwrap().len(),
        6,
        "{stdout}"
    );
    for (name, robot) in r["robots"].as_object().unwrap() {
        assert_ne!(robot["verdict"], "compromised", "{name}");
    }
}

/// A hidden-model robot (robot5, from 20 s) beside the attacked one, under
/// the fleet's noise per state component, in `profile`, analysed with the
/// mission as the fleet wrote it and then with its convention stated: the
/// hidden robot ends trusted or hidden and never compromised, its signature
/// recognised, every object estimate within 1 m; the attacked robot alone
/// compromised. `q = 0.004`: at the `0.01` of the other tests the robot's
/// speed falls under the at-rest floor of that noise before CUSIGN can
/// flag its switch (the closing note of issue 19 has the numbers), in
/// either convention.
fn hidden_signature_under_the_fleets_noise(profile: &str) {
    let Some(python) = python() else { return };
    let g = generate(
        &python,
        &format!("hidden_state_noise_{profile}"),
        &[
            "--noise-convention",
            "state",
            "--process-std",
            "0.004",
            "--profile",
            profile,
            "--hidden-robot",
            "robot5",
            "--hidden-start",
            "20",
        ],
    );
    let object = &g.truth["hidden"]["object"];
    let (ox, oy) = (object[0].as_f64().unwrap(), object[1].as_f64().unwrap());
    let attacked = g.truth["attacked"].as_str().unwrap();
    let stated = std::fs::read_to_string(&g.mission).unwrap();
    for (convention, source) in [("as the fleet wrote it", "measured"), ("stated", "stated")] {
        if source == "stated" {
            let text = stated.replace("[noise]\n", "[noise]\nprocess_model = \"state\"\n");
            std::fs::write(&g.mission, text).unwrap();
        }
        let report = analyze(&g);
        let case = format!("{profile}, noise {convention}");
        assert_eq!(
            report["noise"]["source"], source,
            "{case}: {}",
            report["noise"]
        );
        let hidden = &report["robots"]["robot5"];
        assert!(
            hidden["verdict"] == "trusted" || hidden["verdict"] == "hidden",
            "{case}: robot5 {hidden}"
        );
        assert!(
            !hidden["signature_seen_by"].as_array().unwrap().is_empty(),
            "{case}: signature not recognised: {hidden}"
        );
        let estimates = report["object_estimates"].as_array().unwrap();
        assert!(!estimates.is_empty(), "{case}");
        for e in estimates {
            let off = (e["x"].as_f64().unwrap() - ox).hypot(e["y"].as_f64().unwrap() - oy);
            assert!(off < 1.0, "{case}: estimate {off} m off: {e}");
        }
        for (name, robot) in report["robots"].as_object().unwrap() {
            if name != attacked && name != "robot5" {
                assert_eq!(robot["verdict"], "trusted", "{case}: {name}");
                assert!(
                    robot["accusations"].as_array().unwrap().is_empty(),
                    "{case}: {name}"
                );
            }
        }
        assert_eq!(
            report["robots"][attacked]["verdict"], "compromised",
            "{case}"
        );
    }
}

#[test]
fn the_hidden_signature_under_the_fleets_noise_in_odometry() {
    hidden_signature_under_the_fleets_noise("odometry");
}

#[test]
fn the_hidden_signature_under_the_fleets_noise_in_received_broadcasts() {
    hidden_signature_under_the_fleets_noise("received");
}
