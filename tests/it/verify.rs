//! `meshwatch verify` and the report's provenance: every input's size and
//! SHA-256 (checked against coreutils' `sha256sum`), the build, the mission
//! as applied; a report reproduced from it, and the first difference named
//! when a file or the report changed.

use std::path::Path;
use std::process::Output;

use serde_json::Value;

use crate::common::{meshwatch, run_ok, scratch, sha256sum};

fn verify(report: &Path) -> Output {
    meshwatch()
        .arg("verify")
        .arg(report)
        .output()
        .expect("runs")
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A rosbag2 bag (sqlite3) simulated into `dir` and analysed with an
/// override, its report written.
fn analysed_bag(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf, Value) {
    let bag = dir.join("bag");
    run_ok(
        meshwatch()
            .args(["simulate", "turtlebot_exp_n5", "--seed", "3", "--quiet"])
            .args(["--duration", "30", "--format", "rosbag2-sqlite3", "--out"])
            .arg(&bag),
    );
    let report = dir.join("report.json");
    let out = meshwatch()
        .arg("analyze")
        .arg(&bag)
        .args(["--set", "detector.tau=4", "--quiet", "--report"])
        .arg(&report)
        .output()
        .expect("runs");
    assert!(out.status.code().is_some_and(|c| c != 1 && c != 101));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    (bag, report, v)
}

#[test]
fn a_report_names_every_input_with_its_sha256_and_the_mission_as_applied() {
    let dir = scratch("verify_provenance");
    let (bag, _, report) = analysed_bag(&dir);
    let p = &report["provenance"];
    assert_eq!(p["version"], env!("CARGO_PKG_VERSION"));
    let inputs = p["inputs"].as_array().expect("inputs");
    let roles: Vec<&str> = inputs.iter().map(|i| i["role"].as_str().unwrap()).collect();
    assert!(roles.contains(&"metadata.yaml"), "{roles:?}");
    assert!(roles.contains(&"sqlite3"), "{roles:?}");
    for i in inputs {
        let path = Path::new(i["path"].as_str().unwrap());
        assert!(path.starts_with(&bag), "{path:?} under {bag:?}");
        assert_eq!(
            i["bytes"],
            std::fs::metadata(path).unwrap().len(),
            "{path:?}"
        );
        assert_eq!(
            i["sha256"].as_str().unwrap(),
            sha256sum(path),
            "{path:?}: the report's hash is sha256sum's"
        );
    }
    // The mission as applied: the override is in it, and it reads back as
    // the mission the report's parameters show.
    let mission = p["mission"].as_str().unwrap();
    assert!(mission.contains("tau = 4"), "{mission}");
    assert_eq!(report["parameters"]["mission"]["detector"]["tau"], 4);
}

#[test]
fn a_report_is_reproduced_and_a_changed_file_or_report_is_named() {
    let dir = scratch("verify_reproduce");
    let (bag, report_path, report) = analysed_bag(&dir);
    let out = verify(&report_path);
    assert_eq!(out.status.code(), Some(0), "{}", stdout(&out));
    assert!(stdout(&out).starts_with("reproduced: "), "{}", stdout(&out));

    // A number of the report changed: its place is named.
    let mut edited = report.clone();
    edited["duration_s"] = Value::from(report["duration_s"].as_f64().unwrap() + 1.0);
    let edited_path = dir.join("edited.json");
    std::fs::write(&edited_path, serde_json::to_string(&edited).unwrap()).unwrap();
    let out = verify(&edited_path);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stdout(&out).contains("first difference: duration_s: "),
        "{}",
        stdout(&out)
    );

    // One byte of the storage file changed, its size kept: the hash says so.
    let db3 = std::fs::read_dir(&bag)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "db3"))
        .expect("a .db3");
    let mut bytes = std::fs::read(&db3).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x01;
    std::fs::write(&db3, &bytes).unwrap();
    let out = verify(&report_path);
    assert_eq!(out.status.code(), Some(2), "{}", stdout(&out));
    let text = stdout(&out);
    assert!(
        text.contains(&format!("input {}: SHA-256 ", db3.display())),
        "{text}"
    );
}

#[test]
fn a_file_that_is_no_report_is_an_error_naming_it() {
    let dir = scratch("verify_not_a_report");
    let path = dir.join("not.json");
    std::fs::write(&path, "{\"robots\": {}}").unwrap();
    let out = verify(&path);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&path.display().to_string()), "{err}");
    assert!(err.contains("provenance"), "{err}");
}
