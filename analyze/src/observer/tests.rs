//! The verdict state machine, scripted (see `crate::script`): each case is
//! a few lines of broadcasts and the transitions the observer must make,
//! checked both on [`super::Observer`] and through the replay.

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
