//! The verdict state machine, scripted (see `crate::script`): each case is
//! a few lines of broadcasts and the transitions the observer must make,
//! checked both on [`super::Observer`] and through the replay; and the
//! residuals a probe forms under several timing rules at once, against an
//! observer under each rule alone.

use crate::script::{check, MISSION, NO_SIGNATURE};

fn script(mission: &[&str], events: &str) -> String {
    format!("{}\n{events}", mission.join("\n"))
}

#[test]
fn alternating_residual_signs_keep_the_subject_trusted() {
    check(&script(&[MISSION], "j>i +-+-,-+-+ x60"), "");
}

#[test]
fn a_run_of_like_signs_makes_the_subject_suspect_and_the_window_ends_on_its_signature() {
    check(
        &script(&[MISSION], "j>i ++++ x30"),
        "
        0.7 i j trusted->suspect alarm_rate px+
        1.2 i j suspect->hidden signature
        ",
    );
}

#[test]
fn a_hidden_subject_consistent_again_for_recovery_samples_is_trusted() {
    check(
        &script(&[MISSION], "j>i ++++ x20\nj>i +-+-,-+-+ x40"),
        "
        0.7 i j trusted->suspect alarm_rate px+
        1.2 i j suspect->hidden signature
        2.9 i j hidden->trusted consistent
        ",
    );
}

#[test]
fn without_no_way_back_a_compromised_subject_consistent_again_is_cleared() {
    check(
        &script(
            &[MISSION, NO_SIGNATURE],
            "set detector.no_way_back=false\nj>i ++++ x20\nj>i +-+-,-+-+ x40",
        ),
        "
        0.7 i j trusted->suspect alarm_rate px+
        1.2 i j suspect->compromised no_signature
        2.9 i j compromised->trusted consistent
        ",
    );
}

#[test]
fn by_default_a_compromised_subject_stays_compromised() {
    check(
        &script(&[MISSION, NO_SIGNATURE], "j>i ++++ x20\nj>i +-+-,-+-+ x40"),
        "
        0.7 i j trusted->suspect alarm_rate px+
        1.2 i j suspect->compromised no_signature
        ",
    );
}

#[test]
fn without_no_way_back_a_suspect_silent_past_the_restart_gap_is_dropped_when_heard_again() {
    check(
        &script(
            &[MISSION],
            "set detector.no_way_back=false\nset signature.window=50\nj>i ++++ x15\nwait 1.5\nj>i ++++ x3",
        ),
        "
        0.7 i j trusted->suspect alarm_rate px+
        3.1 i j suspect->trusted lost_contact
        ",
    );
}

#[test]
fn without_no_way_back_a_suspect_silent_past_the_restart_gap_is_dropped_on_the_observers_own_clock()
{
    check(
        &script(
            &[MISSION],
            "set detector.no_way_back=false\nset signature.window=50\nj>i ++++ x15\ni tick x15",
        ),
        "
        0.7 i j trusted->suspect alarm_rate px+
        2.6 i j suspect->trusted lost_contact
        ",
    );
}

#[test]
fn by_default_a_silent_suspect_stays_suspect_on_the_observers_own_clock() {
    check(
        &script(
            &[MISSION],
            "set signature.window=50\nj>i ++++ x15\ni tick x15",
        ),
        "0.7 i j trusted->suspect alarm_rate px+",
    );
}

#[test]
fn by_default_a_suspect_heard_again_consistent_for_recovery_samples_is_cleared() {
    // Silent past the restart gap: the suspicion stands and the detectors
    // restart; consistent again for a pseudo-window (at least `recovery`
    // samples), it is cleared.
    check(
        &script(
            &[MISSION],
            "set signature.window=50\nj>i ++++ x15\nwait 1.5\nj>i +-+-,-+-+ x20",
        ),
        "
        0.7 i j trusted->suspect alarm_rate px+
        4.1 i j suspect->trusted consistent
        ",
    );
}

#[test]
fn by_default_a_suspect_heard_again_still_inconsistent_is_watched_for_its_signature_again() {
    check(
        &script(
            &[MISSION, NO_SIGNATURE],
            "j>i ++++ x8\nwait 1.5\nj>i ++++ x30",
        ),
        "
        0.7 i j trusted->suspect alarm_rate px+
        3.5 i j suspect->compromised no_signature
        ",
    );
}

#[test]
fn a_subject_hidden_and_still_inconsistent_long_after_a_task_is_watched_again() {
    // hidden.task_duration 1 s, ell 10: overdue after 1 + 3 + 0.5 s.
    check(
        &script(&[MISSION], "set hidden.task_duration=1\nj>i ++++ x80"),
        "
        0.7 i j trusted->suspect alarm_rate px+
        1.2 i j suspect->hidden signature
        5.8 i j hidden->suspect task_overdue
        6.3 i j suspect->hidden signature
        ",
    );
}

#[test]
fn a_broadcast_with_a_nan_makes_a_trusted_subject_suspect() {
    check(
        &script(&[MISSION], "j>i +-+-,-+-+ x5\nj>i nan"),
        "0.6 i j trusted->suspect non_finite",
    );
}

#[test]
fn two_observers_of_the_same_broadcasts_decide_alike_in_the_order_they_received_them() {
    check(
        &script(&[MISSION], "j>i,h ++++ x20"),
        "
        0.7 i j trusted->suspect alarm_rate px+
        0.7 h j trusted->suspect alarm_rate px+
        1.2 i j suspect->hidden signature
        1.2 h j suspect->hidden signature
        ",
    );
}

/// Every residual an observer forms, by rule: the setup's first, then each
/// one it also forms them under. Residuals as bits, to be compared exactly.
#[derive(Default)]
struct ByRule(Vec<Vec<([u64; 4], [bool; 4])>>);

impl ByRule {
    fn rule(&mut self, k: usize) -> &mut Vec<([u64; 4], [bool; 4])> {
        if self.0.len() <= k {
            self.0.resize_with(k + 1, Vec::new);
        }
        &mut self.0[k]
    }
}

impl super::ObserverSink for ByRule {
    fn sample(&mut self, s: &super::PairSample) {
        let alarms = std::array::from_fn(|q| s.alarm_plus[q] || s.alarm_minus[q]);
        self.rule(0).push((s.residual.map(f64::to_bits), alarms));
    }

    fn sample_beside(
        &mut self,
        k: usize,
        _pair: (super::RobotId, super::RobotId),
        residual: &[f64; 4],
        alarms: [bool; 4],
    ) {
        self.rule(k + 1).push((residual.map(f64::to_bits), alarms));
    }
}

#[test]
fn residuals_formed_beside_the_setups_rule_are_an_observer_under_each_rule_alone() {
    use super::{Observer, Packet};
    use crate::model::timing::Timing;
    use crate::{DetectorSetup, Mission};
    use std::sync::Arc;

    // Vehicle 0 observes 1, whose control used 2. Vehicle 2 ticks at a
    // phase of its own with some jitter, so that each rule picks another of
    // its broadcasts; one of them is lost (a missing record); 1 drifts off
    // the model, so CUSIGN's test variables build up, and then falls silent
    // past the restart gap, which restarts the pair.
    let mut packets = Vec::new();
    for k in 0..400u32 {
        let t = k as f64 * 0.1;
        let wobble = (k as f64 * 0.37).sin();
        if k != 120 {
            let t2 = t + 0.04 + 0.01 * wobble;
            let p2 = [1.0 + 0.3 * (t2 * 0.5).sin(), 2.0 + 0.2 * t2, 0.15, 0.2];
            packets.push((t2, 2, p2, vec![]));
        }
        if !(200..218).contains(&k) {
            let drift = if k < 150 { 0.02 * t } else { 0.01 * wobble };
            let p1 = [drift, 0.5 * (t * 0.3).cos(), 0.05 * wobble, -0.04];
            packets.push((t, 1, p1, vec![2]));
        }
    }
    packets.sort_by(|a, b| a.0.total_cmp(&b.0));
    let observe = |rule: Timing, also: &[Timing]| {
        let mut setup = DetectorSetup::new(&Mission::default());
        setup.timing = rule;
        let mut o = Observer::new(0, Arc::new(setup));
        o.decide = false;
        o.record_samples = true;
        o.also_under(also);
        let mut sink = ByRule::default();
        for (stamp, sender, state, neighbors) in &packets {
            let packet = Packet {
                sender: *sender,
                stamp: *stamp,
                state: (*state).into(),
                neighbors: neighbors.clone(),
                ..Packet::default()
            };
            o.receive(&packet, &mut sink);
        }
        let lookups = (0..=also.len())
            .map(|k| match k {
                0 => o.lookups(),
                k => o.lookups_beside(k - 1).expect("one per rule"),
            })
            .collect::<Vec<_>>();
        (sink.0, lookups)
    };
    let (together, lookups) = observe(Timing::ALL[0], &Timing::ALL[1..]);
    assert_eq!(
        together.len(),
        Timing::ALL.len(),
        "every rule formed residuals"
    );
    for (k, &rule) in Timing::ALL.iter().enumerate() {
        let (alone, alone_lookups) = observe(rule, &[]);
        assert_eq!(alone.len(), 1);
        assert!(
            alone[0].len() > 100,
            "{rule:?}: {} residuals",
            alone[0].len()
        );
        assert_eq!(together[k], alone[0], "{rule:?}: the residuals and alarms");
        assert_eq!(lookups[k], alone_lookups[0], "{rule:?}: the look-ups");
    }
    let distinct: std::collections::BTreeSet<_> = together.iter().collect();
    assert!(distinct.len() >= 4, "the rules picked different broadcasts");
    let alarms = together[0]
        .iter()
        .filter(|(_, a)| a.contains(&true))
        .count();
    assert!(alarms > 0, "CUSIGN alarmed before the silence");
}
