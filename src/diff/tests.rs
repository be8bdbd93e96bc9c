use serde_json::{json, Value};

use super::*;

/// A small report of two robots, robot2 accused by robot1 from `from_s`,
/// first detected `delay_s` after its attack, under `tau`.
fn report(from_s: f64, delay_s: f64, tau: u64, verdict: &str) -> Value {
    json!({
        "meshwatch": "0.1.0",
        "robots": {
            "robot1": {"verdict": "trusted", "observers": {"robot2": "trusted"},
                       "signature_seen_by": [], "accusations": []},
            "robot2": {"verdict": verdict, "observers": {"robot1": verdict},
                       "signature_seen_by": [],
                       "accusations": [{"observer": "robot1", "from_s": from_s, "to_s": null,
                                        "verdicts": ["suspect", "compromised"],
                                        "outcome": "compromised"}]}
        },
        "messages": {"read": 10, "used": 10, "skipped": {}},
        "parameters": {"mission": {"detector": {"tau": tau, "alpha": 0.0001}}},
        "model_fit": {"timing": {"rule": "same_step"}, "misfit_robots": []},
        "score": {"attacked": ["robot2"], "detected": ["robot2"], "missed": [],
                  "false_isolations": 0,
                  "first_detection_delay_s": {"robot2": delay_s},
                  "detection_delay_s": {"robot2": {"robot1": delay_s}},
                  "honest_time_outside_bounds": {"px+": 0.1}},
        "provenance": {"version": "0.1.0", "commit": "abc",
                       "inputs": [{"path": "/a/run.mcap", "sha256": "00ff"}]}
    })
}

#[test]
fn the_same_report_twice_has_no_change() {
    let a = report(18.6, 3.6, 3, "compromised");
    let d = ReportDiff::between(&a, &a).unwrap();
    assert!(d.is_empty(), "{:?}", d.changes);
    assert!(d.notes.is_empty());
    assert!(d
        .text("a", "b")
        .ends_with("nothing changed between a and b\n"));
}

#[test]
fn input_paths_and_the_build_are_no_change() {
    let a = report(18.6, 3.6, 3, "compromised");
    let mut b = a.clone();
    b["provenance"]["inputs"][0]["path"] = json!("/elsewhere/run.mcap");
    b["provenance"]["commit"] = json!("def");
    b["logs"] = json!(["/elsewhere/run.mcap"]);
    let d = ReportDiff::between(&a, &b).unwrap();
    assert!(d.is_empty(), "{:?}", d.changes);
    assert_eq!(
        d.notes,
        ["the old report is meshwatch 0.1.0 (abc)'s, the new 0.1.0 (def)'s"]
    );
}

#[test]
fn verdicts_accusations_delays_and_parameters_that_moved_are_named() {
    let a = report(18.6, 3.6, 3, "compromised");
    let b = report(18.3000000000001, 3.3, 4, "suspect");
    let d = ReportDiff::between(&a, &b).unwrap();
    let text = d.text("old.json", "new.json");
    for expected in [
        "verdicts:\n  robot2: compromised -> suspect\n",
        "  robot2 (held by robot1): compromised -> suspect\n",
        "accusations:\n  robot2 by robot1: from 18.6 s, compromised -> from 18.3 s, compromised (moved -0.3 s)\n",
        "detection delays:\n  robot2 first detected: 3.6 s -> 3.3 s (-0.3 s)\n",
        "  robot2 detected by robot1: 3.6 s -> 3.3 s (-0.3 s)\n",
        "parameters:\n  detector.tau: 3 -> 4 (+1)\n",
        "6 changes between old.json and new.json\n",
    ] {
        assert!(text.contains(expected), "{expected:?} not in\n{text}");
    }
    let md = d.markdown("old.json", "new.json");
    assert!(md.contains("## meshwatch diff: 6 changes"), "{md}");
    assert!(md.contains("| detector.tau | 3 | 4 | +1 |"), "{md}");
}

#[test]
fn an_accusation_only_one_report_has_is_added_or_removed() {
    let a = report(18.6, 3.6, 3, "compromised");
    let mut b = a.clone();
    b["robots"]["robot2"]["accusations"] = json!([]);
    let d = ReportDiff::between(&a, &b).unwrap();
    assert_eq!(d.changes.len(), 1, "{:?}", d.changes);
    assert!(d
        .text("a", "b")
        .contains("from 18.6 s, compromised -> none (removed)"));
    let d = ReportDiff::between(&b, &a).unwrap();
    assert!(d
        .text("a", "b")
        .contains("none -> from 18.6 s, compromised (added)"));
}

#[test]
fn an_input_whose_content_changed_is_a_change() {
    let a = report(18.6, 3.6, 3, "compromised");
    let mut b = a.clone();
    b["provenance"]["inputs"][0]["sha256"] = json!("11ee");
    let d = ReportDiff::between(&a, &b).unwrap();
    assert!(d
        .text("a", "b")
        .contains("inputs:\n  run.mcap (sha256): 00ff -> 11ee\n"));
}

#[test]
fn what_is_not_a_report_is_an_error() {
    let e = ReportDiff::between(&json!({"rows": []}), &json!({})).unwrap_err();
    assert!(e.to_string().contains("not a meshwatch report"), "{e}");
}
