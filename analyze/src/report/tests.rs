//! The report of scripted replays (`crate::script`): verdicts across
//! observers, events, the score against ground truth, message accounting
//! and the summary.

use std::collections::BTreeMap;

use super::*;
use crate::script::{replayed, MISSION, NO_SIGNATURE};
use crate::truth::AttackWindow;
use crate::unused::Unused;

fn report(script: &str, unread: &MessageUse, truth: Option<&GroundTruth>) -> Report {
    let (analysis, setup) = replayed(&format!("{MISSION}\n{script}"));
    Report::build(
        &analysis,
        &setup,
        ReportInput {
            logs: vec!["scripted.mcap".into()],
            read: analysis.messages.used + 3,
            unread,
            truth,
            timing_fit: None,
            noise_fit: None,
        },
    )
}

#[test]
fn a_robot_its_observer_isolated_is_reported_with_when_by_whom_and_its_signature() {
    let r = report("j>i ++++ x30", &MessageUse::default(), None);
    let j = &r.robots["j"];
    assert_eq!(j.verdict, RobotVerdict::Hidden);
    assert_eq!(j.isolated_by, ["i"]);
    assert_eq!(j.first_isolation_s, Some(0.7));
    assert_eq!(j.signature_seen_by, ["i"]);
    assert!(j.compromised_by.is_empty());
    assert_eq!(
        j.observers,
        BTreeMap::from([("i".to_string(), Verdict::Hidden)])
    );
    let events: Vec<(Verdict, Verdict)> = r.events.iter().map(|e| (e.from, e.kind)).collect();
    assert_eq!(
        events,
        [
            (Verdict::Trusted, Verdict::Suspect),
            (Verdict::Suspect, Verdict::Hidden)
        ]
    );
    assert!(r.score.is_none(), "no ground truth, no score");
}

#[test]
fn an_isolation_after_the_attack_began_is_a_detection_timed_from_the_onset() {
    let truth = GroundTruth {
        robots: vec!["i".into(), "j".into()],
        attacks: vec![AttackWindow {
            robot: "j".into(),
            kind: "drift".into(),
            start_s: 0.5,
            end_s: None,
            receivers: Vec::new(),
        }],
        ..GroundTruth::default()
    };
    let r = report("j>i ++++ x30", &MessageUse::default(), Some(&truth));
    let s = r.score.expect("the log has ground truth");
    assert_eq!(
        (s.attacked, s.detected),
        (vec!["j".to_string()], vec!["j".to_string()])
    );
    assert!(s.missed.is_empty());
    let delay = s.first_detection_delay_s["j"];
    assert!((delay - 0.2).abs() < 1e-9, "{delay}");
    assert_eq!(s.detection_delay_s["j"]["i"], delay);
    assert_eq!(s.false_isolations, 0);
    assert_eq!(
        s.honest_pair_hours, 0.0,
        "the only pair has the attacked robot in it"
    );
}

#[test]
fn an_honest_robot_found_compromised_is_a_false_isolation_per_pair_hour() {
    let (analysis, setup) = replayed(&format!("{MISSION}\n{NO_SIGNATURE}\nj>i ++++ x30"));
    let truth = GroundTruth::default();
    let r = Report::build(
        &analysis,
        &setup,
        ReportInput {
            logs: Vec::new(),
            read: 0,
            unread: &MessageUse::default(),
            truth: Some(&truth),
            timing_fit: None,
            noise_fit: None,
        },
    );
    let s = r.score.expect("ground truth");
    assert_eq!(s.false_isolations, 1);
    // Robots in natural order: i is 0, j is 1.
    let hours = analysis.monitored[&(0, 1)] as f64 * 0.1 / 3600.0;
    assert!((s.honest_pair_hours - hours).abs() < 1e-12);
    assert!((s.false_isolations_per_pair_hour - 1.0 / hours).abs() < 1e-6);
    assert_eq!(r.robots["j"].compromised_by, ["i"]);
}

#[test]
fn messages_not_used_are_listed_by_their_text_from_the_reader_and_the_replay_together() {
    let mut unread = MessageUse::default();
    let tf = Unused::OutsideSchema {
        type_name: "tf2_msgs/msg/TFMessage".into(),
        topic: "/tf".into(),
    };
    unread.skip(tf.clone());
    unread.skip(tf);
    unread.count(
        Unused::Warning {
            topic: None,
            file: "a.db3".into(),
            message: "odd".into(),
        },
        0,
    );
    let r = report("j>i +-+-,-+-+ x5", &unread, None);
    assert_eq!(
        r.messages.skipped,
        BTreeMap::from([
            (
                "ignored: tf2_msgs/msg/TFMessage on /tf, outside the log schema".to_string(),
                2
            ),
            ("warning: a.db3: odd".to_string(), 0),
        ])
    );
    assert_eq!(r.messages.used, 5);
    // The first broadcast of a sender has nothing to be predicted from.
    assert_eq!(r.messages.no_residual.get("neighbors_unheard"), None);
    let summary = r.summary();
    assert!(
        summary.contains("messages: 8 read, 5 used, 2 skipped"),
        "{summary}"
    );
    assert!(
        summary.contains("       2  ignored: tf2_msgs/msg/TFMessage on /tf"),
        "{summary}"
    );
}

#[test]
fn the_overall_verdict_is_the_majority_of_observers_not_themselves_compromised() {
    use Verdict::*;
    // Robots 0 and 3 are found compromised by 1 and 2; their own views do
    // not count: robot 1 is trusted by 2 alone (0 and 3 said compromised
    // and hidden), and 3 is compromised by the majority of {1, 2}.
    let verdicts = BTreeMap::from([
        ((1, 0), Compromised),
        ((2, 0), Compromised),
        ((0, 3), Trusted),
        ((1, 3), Compromised),
        ((2, 3), Compromised),
        ((0, 1), Compromised),
        ((2, 1), Trusted),
        ((3, 1), Hidden),
    ]);
    assert_eq!(
        overall_verdicts_of(4, &verdicts),
        [Compromised, Trusted, Trusted, Compromised]
    );
}

#[test]
fn the_summary_says_who_was_isolated_when_and_who_saw_the_signature() {
    let r = report("j>i ++++ x30", &MessageUse::default(), None);
    let summary = r.summary();
    assert!(
        summary.contains(
            "  j          hidden       accused by i from 0.7 s, hidden; signature seen by i"
        ),
        "{summary}"
    );
    assert!(
        summary.starts_with("2 robots, 3.0 s, received profile, timing same_step (the default: the log had nothing to find it from); tau 3, ell 10"),
        "{summary}"
    );
}
