//! A man-in-the-middle on some links only (issue 23), in logs meshwatch did
//! not write: `tests/python/fleetgen.py --attack-receivers` falsifies
//! robot3's broadcasts (the usual drift, from 30 s) only on the way to
//! robot1 and robot2; every robot controls on what it received, and every
//! robot's `/<r>/received` holds its own copies.
//!
//! On board, robot1 could not know better, and the robots' own view keeps
//! the paper's semantics (it accuses the honest robots whose controls used
//! the copies robot1 never saw). The forensic view must name the tampered
//! links alone, from within 1 s of the attack's start, accuse no honest
//! robot, and say of robot3 that its broadcasts to robot1 and robot2 were
//! tampered with. An attack on every link stays the detectors' finding.

use serde_json::Value;

use crate::common::python;
use crate::independent::{analyze_with, generate, Generated};

const BASE: &[&str] = &[
    "--robots",
    "6",
    "--duration",
    "60",
    "--profile",
    "received",
    "--attack-robot",
    "robot3",
    "--attack-start",
    "30",
];

/// The run's attack onset, s from the log's first message.
fn onset(g: &Generated) -> f64 {
    g.truth["attack"]["start_s_after_first_message"]
        .as_f64()
        .expect("the attack's onset")
}

fn analyzed(case: &str, extra: &[&str]) -> Option<(Generated, Value, String)> {
    let python = python()?;
    let args: Vec<&str> = BASE.iter().chain(extra).copied().collect();
    let g = generate(&python, case, &args);
    let (code, printed, report) = analyze_with(&g, &[]);
    assert_eq!(code, Some(0), "{printed}");
    Some((g, report, printed))
}

/// The tampered links of a report, `sender->receiver`, with their first
/// stamps.
fn links(report: &Value) -> Vec<(String, f64)> {
    report["forensic"]["tampered_links"]
        .as_array()
        .expect("tampered_links")
        .iter()
        .map(|l| {
            (
                format!(
                    "{}->{}",
                    l["sender"].as_str().unwrap(),
                    l["receiver"].as_str().unwrap()
                ),
                l["first_s"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn forensic_verdict(report: &Value, robot: &str) -> String {
    report["forensic"]["robots"][robot]["verdict"]
        .as_str()
        .unwrap_or_else(|| panic!("no forensic verdict of {robot}"))
        .to_string()
}

/// The tampered links are `expected`, each from within 1 s of `onset`;
/// every robot but the senders is trusted in the forensic view, and each
/// sender's finding names its links.
fn assert_links_alone(report: &Value, expected: &[(&str, &[&str], f64)], printed: &str) {
    let mut want: Vec<String> = expected
        .iter()
        .flat_map(|(s, rs, _)| rs.iter().map(move |r| format!("{s}->{r}")))
        .collect();
    want.sort();
    let found = links(report);
    let names: Vec<&str> = found.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, want, "{printed}");
    for (name, first) in &found {
        let (_, _, start) = expected
            .iter()
            .find(|(s, _, _)| name.starts_with(&format!("{s}->")))
            .expect("a sender attacked");
        assert!(
            *first >= start - 1e-6 && *first <= start + 1.0,
            "{name} first tampered at {first} s, the attack began at {start} s"
        );
    }
    for robot in ["robot1", "robot2", "robot3", "robot4", "robot5", "robot6"] {
        let verdict = forensic_verdict(report, robot);
        match expected.iter().find(|(s, _, _)| *s == robot) {
            Some((_, receivers, _)) => {
                assert_eq!(verdict, "links_tampered", "{robot}:\n{printed}");
                let finding = report["forensic"]["robots"][robot]["finding"]
                    .as_str()
                    .unwrap();
                assert_eq!(
                    finding,
                    format!("broadcasts to {} tampered", receivers.join(", ")),
                    "{printed}"
                );
            }
            None => assert_eq!(verdict, "trusted", "{robot}:\n{printed}"),
        }
    }
    // The summary leads with the links, before either view's verdicts.
    let links_at = printed.find("tampered links:").expect("the links printed");
    let robots_at = printed.find("\nrobots").expect("the robots printed");
    assert!(links_at < robots_at, "{printed}");
}

#[test]
fn the_links_to_robot1_and_robot2_alone_are_named_and_nobody_is_accused() {
    let Some((g, report, printed)) =
        analyzed("link-attack", &["--attack-receivers", "robot1,robot2"])
    else {
        return;
    };
    let start = onset(&g);
    assert_links_alone(
        &report,
        &[("robot3", &["robot1", "robot2"], start)],
        &printed,
    );
    // As the robots saw it: robot1 and robot2 accuse robot3 (they could
    // not know better), and some honest robots end accused too, which is
    // what the forensic view corrects.
    let on_board = &report["robots"];
    let accusers: Vec<&str> = on_board["robot3"]["isolated_by"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(accusers, ["robot1", "robot2"], "{printed}");
    let differs = report["forensic"]["differs_from_on_board"]
        .as_array()
        .unwrap();
    assert!(!differs.is_empty(), "{printed}");
    // Without odometry, the majority of the copies is the reference.
    for l in report["forensic"]["tampered_links"].as_array().unwrap() {
        assert_eq!(l["by_odometry"], 0, "{l}");
        assert!(l["max_position_m"].as_f64().unwrap() > 1.0, "{l}");
    }
}

#[test]
fn with_the_senders_odometry_it_is_the_reference() {
    let Some((g, report, printed)) = analyzed(
        "link-attack-odom",
        &["--with-odom", "--attack-receivers", "robot1,robot2"],
    ) else {
        return;
    };
    assert_links_alone(
        &report,
        &[("robot3", &["robot1", "robot2"], onset(&g))],
        &printed,
    );
    for l in report["forensic"]["tampered_links"].as_array().unwrap() {
        assert_eq!(l["by_odometry"], l["broadcasts"], "{l}");
    }
}

#[test]
fn two_attackers_on_different_links_are_told_apart() {
    let Some((g, report, printed)) = analyzed(
        "link-attack-two",
        &[
            "--attack-receivers",
            "robot1,robot2",
            "--link-attack",
            "robot5:robot1,robot6@20",
        ],
    ) else {
        return;
    };
    let second = g.truth["attacks"]
        .as_array()
        .expect("attacks")
        .iter()
        .find(|a| a["robot"] == "robot5")
        .expect("the second attack")["start_s_after_first_message"]
        .as_f64()
        .unwrap();
    assert_links_alone(
        &report,
        &[
            ("robot3", &["robot1", "robot2"], onset(&g)),
            ("robot5", &["robot1", "robot6"], second),
        ],
        &printed,
    );
}

#[test]
fn an_attack_on_every_link_is_the_detectors_finding_not_a_links() {
    let Some((g, report, printed)) = analyzed("link-attack-every", &["--with-odom"]) else {
        return;
    };
    assert!(links(&report).is_empty(), "{printed}");
    assert_eq!(report["forensic"]["broadcasts_disputed"], 0);
    assert_eq!(
        forensic_verdict(&report, "robot3"),
        "compromised",
        "{printed}"
    );
    assert_eq!(report["robots"]["robot3"]["verdict"], "compromised");
    for robot in ["robot1", "robot2", "robot4", "robot5", "robot6"] {
        assert_eq!(forensic_verdict(&report, robot), "trusted", "{printed}");
    }
    let first = report["forensic"]["robots"]["robot3"]["first_isolation_s"]
        .as_f64()
        .unwrap();
    let start = onset(&g);
    assert!(first > start && first < start + 10.0, "{first} vs {start}");
    assert!(!printed.contains("tampered links"), "{printed}");
}

#[test]
fn check_holds_the_forensic_view_and_names_a_link_missed_or_extra() {
    let Some(python) = python() else { return };
    let args: Vec<&str> = BASE
        .iter()
        .copied()
        .chain(["--attack-receivers", "robot1,robot2"])
        .collect();
    let g = generate(&python, "link-attack-check", &args);
    let dir = g.bag.parent().expect("the run's directory").to_path_buf();
    let check = |expect: &str| {
        let file = dir.join("expect.toml");
        std::fs::write(&file, expect).unwrap();
        let out = crate::common::meshwatch()
            .arg("check")
            .arg(&g.bag)
            .arg("--mission")
            .arg(&g.mission)
            .arg("--expect")
            .arg(&file)
            .output()
            .expect("meshwatch starts");
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).to_string(),
        )
    };
    // On board robot1 ends compromised (its teammates predicted it from
    // copies of robot3 it never saw); what happened accuses nobody.
    let (code, printed) = check(
        "[all]\ncompromised = []\nno_false_isolation = true\n\
         tampered_links = [\"robot3->robot1\", \"robot3->robot2\"]\n",
    );
    assert_eq!(code, Some(0), "{printed}");
    let (code, printed) =
        check("[all]\ntampered_links = [\"robot3->robot1\", \"robot3->robot4\"]\n");
    assert_eq!(code, Some(1), "{printed}");
    assert!(
        printed.contains("robot3->robot4 not found tampered"),
        "{printed}"
    );
    assert!(
        printed.contains("robot3->robot2 found tampered from 29.998 s, and not expected"),
        "{printed}"
    );
}
