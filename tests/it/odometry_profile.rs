//! The odometry profile on a recording made by an independent writer:
//! rosbags writes standard `nav_msgs/Odometry` only (no broadcasts, no
//! mission, no meshwatch types), one robot's odometry carrying a stealthy
//! drift; meshwatch finds that robot and no other.

use serde_json::Value;

use crate::common::{meshwatch, python, run_ok, scratch};

#[test]
fn a_rosbags_odometry_bag_with_a_drift_on_one_robot_finds_that_robot_and_no_other() {
    let Some(python) = python() else { return };
    let dir = scratch("odometry_profile");

    // A nominal run in which a man-in-the-middle drifts robot3's broadcasts
    // (2 cm/s, matched by a velocity offset) from 30 s on.
    let base = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/sample_logs/nominal_n10.toml"
    ))
    .unwrap();
    let scenario = dir.join("drift_robot3.toml");
    let text = base.replace("name = \"nominal_n10\"", "name = \"drift_robot3\"")
        + "\n[[attack]]\nrobot = \"robot3\"\nkind = \"drift\"\nstart = 30.0\nrate = [0.02, 0.0]\nmax_offset = 1.0\n";
    std::fs::write(&scenario, text).unwrap();
    let sim = dir.join("sim.mcap");
    run_ok(
        meshwatch()
            .arg("simulate")
            .arg(&scenario)
            .args(["--seed", "4", "--duration", "90", "--quiet", "--out"])
            .arg(&sim),
    );

    // rosbags writes what the teammates heard as plain odometry.
    let bag = dir.join("odometry_bag");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/odometry_bag.py");
    let out = run_ok(
        std::process::Command::new(&python)
            .arg(script)
            .arg(&sim)
            .arg(&bag),
    );
    let wrote: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(wrote["robots"].as_array().unwrap().len(), 10);

    // The bag carries no mission: give the one the run used (map, gains).
    let reader = meshwatch_ingest::open(&sim).unwrap();
    let mission = dir.join("mission.toml");
    std::fs::write(&mission, &reader.metadata()["meshwatch"]["mission"]).unwrap();

    let report = dir.join("report.json");
    let out = meshwatch()
        .arg("analyze")
        .arg(&bag)
        .arg("--mission")
        .arg(&mission)
        .arg("--report")
        .arg(&report)
        .arg("--quiet")
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["profile"], "odometry");
    assert_eq!(r["messages"]["read"].as_u64(), wrote["messages"].as_u64());
    for (name, robot) in r["robots"].as_object().unwrap() {
        let expected = if name == "robot3" {
            "compromised"
        } else {
            "trusted"
        };
        assert_eq!(robot["verdict"], expected, "{name}: {robot}");
    }
    let first = r["robots"]["robot3"]["first_isolation_s"].as_f64().unwrap();
    assert!(
        (30.0..40.0).contains(&first),
        "robot3 first isolated at {first} s (drift from 30 s)"
    );
}
