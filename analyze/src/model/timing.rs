//! Which of its teammates' broadcasts a vehicle's control used at its step
//! (docs/model.md, *Prediction and residual*).
//!
//! The paper's model is synchronous: eq:neighbor_set and eq:neighbor_predict
//! use the estimates `p_hat^(k)` of the same step `k` for every vehicle. Real
//! fleets differ: robots tick at phases of their own, and then a control
//! uses each teammate's latest broadcast stamped before its own tick; or a
//! broadcast reaches the control a step late. A replay under the wrong rule
//! predicts a control the vehicle never computed, and the residual is biased.
//! The rule is a property of the log; [`Timing`] names the candidates, and a
//! [`History`] per sender answers "which broadcast did a control at `t` use".

use serde::{Deserialize, Serialize};

use super::Vec2;

/// A rule for the teammate broadcasts a control at stamp `t` used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Timing {
    /// The broadcast of the same step: stamped at `t` (the paper's
    /// synchronous model), or the latest one before it when stamps do not
    /// coincide.
    SameStep,
    /// The latest broadcast stamped strictly before `t`: robots that tick at
    /// their own phases.
    LatestBefore,
    /// The latest broadcast stamped one period or more before `t`: a step of
    /// latency.
    OneStepLate,
    /// Two steps of latency.
    TwoStepsLate,
    /// Three steps of latency.
    ThreeStepsLate,
}

impl Timing {
    /// Every rule, in the order of preference when a log cannot tell them
    /// apart (the paper's first).
    pub const ALL: [Timing; 5] = [
        Timing::SameStep,
        Timing::LatestBefore,
        Timing::OneStepLate,
        Timing::TwoStepsLate,
        Timing::ThreeStepsLate,
    ];

    /// The rule's name in reports and mission files.
    pub fn as_str(self) -> &'static str {
        match self {
            Timing::SameStep => "same_step",
            Timing::LatestBefore => "latest_before",
            Timing::OneStepLate => "one_step_late",
            Timing::TwoStepsLate => "two_steps_late",
            Timing::ThreeStepsLate => "three_steps_late",
        }
    }

    /// Parses [`Timing::as_str`].
    pub fn parse(text: &str) -> Option<Timing> {
        Timing::ALL.into_iter().find(|t| t.as_str() == text)
    }

    /// The stamps a control at `t` may have used under this rule, with period
    /// `dt`: `[lo, hi]`, the newest in it being the one. Stamps within
    /// `dt / 1000` of each other coincide. The window reaches 1.5 periods
    /// below the rule's nominal stamp: an older broadcast means the one the
    /// vehicle used was missed.
    pub fn window(self, t: f64, dt: f64) -> (f64, f64) {
        let eps = dt * 1e-3;
        let (nominal, hi) = match self {
            Timing::SameStep => (t, t + eps),
            Timing::LatestBefore => (t, t - eps),
            Timing::OneStepLate => (t - dt, t - dt + eps),
            Timing::TwoStepsLate => (t - 2.0 * dt, t - 2.0 * dt + eps),
            Timing::ThreeStepsLate => (t - 3.0 * dt, t - 3.0 * dt + eps),
        };
        (nominal - 1.5 * dt, hi)
    }
}

/// What [`History::select_known`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lookup {
    /// The broadcast used: its stamp and position.
    Found(f64, Vec2),
    /// Nothing heard in the window (or nothing at all).
    Unheard,
    /// The broadcast used is not in the log: the sender's record of that
    /// step is missing.
    Missing,
}

/// How many broadcasts of one sender a [`History`] keeps: enough for three
/// steps of latency with a step's worth of later broadcasts already received.
const DEPTH: usize = 12;

/// The latest broadcast positions of one sender, by stamp.
#[derive(Clone, Debug)]
pub struct History {
    stamps: [f64; DEPTH],
    positions: [Vec2; DEPTH],
    len: usize,
    /// Index of the newest entry.
    head: usize,
}

impl Default for History {
    fn default() -> Self {
        History {
            stamps: [0.0; DEPTH],
            positions: [Vec2::zeros(); DEPTH],
            len: 0,
            head: 0,
        }
    }
}

impl Lookup {
    /// The stamp found, if any.
    pub fn found(self) -> Option<f64> {
        match self {
            Lookup::Found(s, _) => Some(s),
            _ => None,
        }
    }
}

impl History {
    /// Records a broadcast; one not newer than the newest is dropped (a
    /// repeat, or out of order).
    pub fn push(&mut self, stamp: f64, position: Vec2) {
        if self.len > 0 && stamp <= self.stamps[self.head] {
            return;
        }
        self.head = (self.head + 1) % DEPTH;
        self.stamps[self.head] = stamp;
        self.positions[self.head] = position;
        self.len = (self.len + 1).min(DEPTH);
    }

    /// The newest broadcast stamped in `[lo, hi]`, if the newest at or before
    /// `hi` is not older than `lo`.
    pub fn select(&self, (lo, hi): (f64, f64)) -> Option<(f64, Vec2)> {
        for k in 0..self.len {
            let i = (self.head + DEPTH - k) % DEPTH;
            let s = self.stamps[i];
            if s <= hi {
                return (s >= lo).then(|| (s, self.positions[i]));
            }
        }
        None
    }

    /// The broadcast a control used by `window` (with period `dt`), as of
    /// `now` (the stamp of the latest broadcast heard by the caller), unless
    /// the log does not hold it (docs/model.md, *Records the log does not
    /// hold*). The window reaches back 1.5 periods for stamp jitter; it must
    /// not stand in for a step that is missing: when the sender's stamps
    /// around the one selected leave a gap of more than 1.5 periods, and a
    /// broadcast the gap would have held falls within the window (within a
    /// sixth of a period, for jitter), the broadcast used is unknown. So is
    /// it when nothing newer than the one selected has been heard for more
    /// than 1.5 periods before `now`, and the sender's next tick would have
    /// fallen within the window.
    pub fn select_known(&self, (lo, hi): (f64, f64), dt: f64, now: f64) -> Lookup {
        let mut newer: Option<f64> = None;
        for k in 0..self.len {
            let i = (self.head + DEPTH - k) % DEPTH;
            let s = self.stamps[i];
            if s > hi {
                newer = Some(s);
                continue;
            }
            if s < lo {
                return Lookup::Unheard;
            }
            let tolerance = dt / 6.0;
            let first_missing = match newer {
                Some(next) if next - s > 1.5 * dt => {
                    let steps = ((next - s) / dt).round().max(2.0);
                    Some(s + (next - s) / steps)
                }
                Some(_) => None,
                None if now - s > 1.5 * dt => Some(s + dt),
                None => None,
            };
            if first_missing.is_some_and(|m| m <= hi + tolerance) {
                return Lookup::Missing;
            }
            return Lookup::Found(s, self.positions[i]);
        }
        Lookup::Unheard
    }

    /// The newest stamp.
    pub fn newest(&self) -> Option<f64> {
        (self.len > 0).then(|| self.stamps[self.head])
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.len = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn history(stamps: &[f64]) -> History {
        let mut h = History::default();
        for &s in stamps {
            h.push(s, Vec2::new(s, 0.0));
        }
        h
    }

    #[test]
    fn each_rule_picks_its_broadcast_when_stamps_coincide() {
        let h = history(&[0.0, 0.1, 0.2, 0.3]);
        let at = |rule: Timing| h.select(rule.window(0.2, 0.1)).map(|(s, _)| s);
        assert_eq!(at(Timing::SameStep), Some(0.2));
        assert_eq!(at(Timing::LatestBefore), Some(0.1));
        assert_eq!(at(Timing::OneStepLate), Some(0.1));
    }

    #[test]
    fn same_step_and_latest_before_agree_when_ticks_are_out_of_phase() {
        let h = history(&[0.05, 0.15, 0.25]);
        for rule in [Timing::SameStep, Timing::LatestBefore] {
            assert_eq!(h.select(rule.window(0.2, 0.1)).map(|(s, _)| s), Some(0.15));
        }
        assert_eq!(
            h.select(Timing::OneStepLate.window(0.2, 0.1))
                .map(|(s, _)| s),
            Some(0.05)
        );
    }

    #[test]
    fn a_missed_broadcast_gives_none_rather_than_an_older_one() {
        let h = history(&[0.0, 0.3]);
        assert_eq!(h.select(Timing::SameStep.window(0.2, 0.1)), None);
    }

    #[test]
    fn a_step_missing_from_the_log_is_unknown_not_the_one_before() {
        // Same step at 0.3: the record of 0.3 is missing, 0.4 arrived.
        let h = history(&[0.0, 0.1, 0.2, 0.4]);
        let w = Timing::SameStep.window(0.3, 0.1);
        assert_eq!(h.select_known(w, 0.1, 0.4), Lookup::Missing);
        // The same before 0.4 arrived, once the sender has been silent 1.5 periods.
        let h = history(&[0.0, 0.1, 0.2]);
        assert_eq!(h.select_known(w, 0.1, 0.41), Lookup::Missing);
        assert_eq!(
            h.select_known(w, 0.1, 0.3),
            Lookup::Found(0.2, Vec2::new(0.2, 0.0))
        );
        // A complete history gives the step itself; a step late, the one before.
        let h = history(&[0.0, 0.1, 0.2, 0.3, 0.4]);
        assert_eq!(h.select_known(w, 0.1, 0.4).found(), Some(0.3));
        let late = Timing::OneStepLate.window(0.3, 0.1);
        assert_eq!(h.select_known(late, 0.1, 0.4).found(), Some(0.2));
    }

    #[test]
    fn a_sender_out_of_phase_is_found_and_a_gap_after_the_window_does_not_matter() {
        // Ticks at 0.01 + k dt, control at 0.1: the latest before is 0.01.
        let h = history(&[0.01, 0.11, 0.21]);
        let w = Timing::LatestBefore.window(0.1, 0.1);
        assert_eq!(h.select_known(w, 0.1, 0.2).found(), Some(0.01));
        // 0.31 missing, after the window: 0.21 was the one, for a control at 0.3.
        let h = history(&[0.01, 0.11, 0.21, 0.41]);
        let w = Timing::LatestBefore.window(0.27, 0.1);
        assert_eq!(h.select_known(w, 0.1, 0.41).found(), Some(0.21));
    }

    #[test]
    fn the_history_keeps_the_newest_and_drops_repeats() {
        let mut h = history(&(0..20).map(|k| k as f64 * 0.1).collect::<Vec<_>>());
        h.push(0.5, Vec2::new(9.0, 9.0));
        assert_eq!(h.newest(), Some(1.9000000000000001));
        assert!(h.select((0.0, 0.5)).is_none(), "older than the depth kept");
    }
}
