//! Verdicts over time, from the analysis' transitions: per pair, and per
//! robot across its observers (the colour of a robot on the map).
//!
//! A robot's overall verdict at time `t` is the report's rule
//! ([`overall_verdicts`]: a majority of its observers for `compromised` and
//! `suspect`, any one for `hidden`, leaving out observers that are
//! themselves found compromised) applied to the pair verdicts at `t`, over
//! the observers that had monitored it by `t`. At the end of the log it is
//! therefore the report's `robots.<r>.verdict`.

use std::collections::BTreeMap;
use std::sync::Arc;

use meshwatch_analyze::observer::{RobotId, Verdict};
use meshwatch_analyze::replay::{Analysis, Replay, ReplayOptions, RobotTable};
use meshwatch_analyze::report::overall_verdicts;
use meshwatch_analyze::setup::DetectorSetup;

/// A verdict from each stamp on; the first entry holds from the beginning.
type Timeline = Vec<(f64, Verdict)>;

pub struct Verdicts {
    pairs: BTreeMap<(RobotId, RobotId), Timeline>,
    overall: Vec<Timeline>,
}

fn at(timeline: &Timeline, t: f64) -> Verdict {
    let n = timeline.partition_point(|(s, _)| *s <= t);
    if n == 0 {
        Verdict::Trusted
    } else {
        timeline[n - 1].1
    }
}

impl Verdicts {
    pub fn new(a: &Analysis, setup: &DetectorSetup) -> Self {
        let mut pairs: BTreeMap<(RobotId, RobotId), Timeline> = BTreeMap::new();
        for t in &a.transitions {
            pairs
                .entry((t.observer, t.subject))
                .or_default()
                .push((t.stamp, t.to));
        }
        for timeline in pairs.values_mut() {
            // Stable: transitions at one stamp keep their order.
            timeline.sort_by(|x, y| x.0.total_cmp(&y.0));
        }

        // When each pair joins the vote: its first residual (or transition).
        let mut joins: BTreeMap<(RobotId, RobotId), f64> = BTreeMap::new();
        for s in &a.series {
            if let Some(&t0) = s.t_s.first() {
                joins.insert((s.observer, s.subject), t0);
            }
        }
        for &pair in a.monitored.keys() {
            joins.entry(pair).or_insert(f64::NEG_INFINITY);
        }
        for t in &a.transitions {
            let j = joins.entry((t.observer, t.subject)).or_insert(t.stamp);
            *j = j.min(t.stamp);
        }

        let mut changes: Vec<f64> = joins
            .values()
            .copied()
            .chain(a.transitions.iter().map(|t| t.stamp))
            .collect();
        changes.sort_by(f64::total_cmp);
        changes.dedup();

        // overall_verdicts reads an Analysis; an empty replay makes one
        // whatever fields Analysis grows.
        let mut probe = Replay::new(
            Arc::new(setup.clone()),
            a.profile,
            RobotTable::default(),
            a.start_ns,
            ReplayOptions::default(),
        )
        .finish();
        probe.robots = a.robots.clone();
        let mut overall: Vec<Timeline> = vec![Vec::new(); a.robots.len()];
        for &c in &changes {
            probe.final_verdicts = joins
                .iter()
                .filter(|(_, &t0)| t0 <= c)
                .map(|(&pair, _)| {
                    (
                        pair,
                        pairs.get(&pair).map_or(Verdict::Trusted, |tl| at(tl, c)),
                    )
                })
                .collect();
            for (j, v) in overall_verdicts(&probe).into_iter().enumerate() {
                let tl = &mut overall[j];
                if tl
                    .last()
                    .map_or(v != Verdict::Trusted, |(_, last)| *last != v)
                {
                    tl.push((c, v));
                }
            }
        }
        Verdicts { pairs, overall }
    }

    /// What `observer` holds of `subject` at `t` (after any transition at `t`).
    pub fn pair_at(&self, observer: RobotId, subject: RobotId, t: f64) -> Verdict {
        self.pairs
            .get(&(observer, subject))
            .map_or(Verdict::Trusted, |tl| at(tl, t))
    }

    /// Pairs whose verdict ever changed.
    pub fn pairs_with_transitions(&self) -> impl Iterator<Item = (RobotId, RobotId)> + '_ {
        self.pairs.keys().copied()
    }

    /// `robot`'s overall verdict at `t`.
    pub fn overall_at(&self, robot: RobotId, t: f64) -> Verdict {
        self.overall
            .get(robot as usize)
            .map_or(Verdict::Trusted, |tl| at(tl, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use meshwatch_analyze::observer::{Evidence, Transition};
    use meshwatch_analyze::replay::Profile;

    fn transition(stamp: f64, observer: RobotId, subject: RobotId, to: Verdict) -> Transition {
        Transition {
            stamp,
            observer,
            subject,
            from: Verdict::Trusted,
            to,
            evidence: Evidence::NonFinite,
        }
    }

    #[test]
    fn a_robot_turns_red_when_most_of_its_observers_hold_it_compromised() {
        let setup = DetectorSetup::new(&Default::default());
        let names = ["robot1", "robot2", "robot3", "robot4"];
        let mut a = Replay::new(
            Arc::new(setup.clone()),
            Profile::Received,
            RobotTable::new(&names),
            0,
            ReplayOptions::default(),
        )
        .finish();
        for i in 0..3 {
            a.monitored.insert((i, 3), 10);
        }
        a.transitions = vec![
            transition(5.0, 0, 3, Verdict::Compromised),
            transition(6.0, 1, 3, Verdict::Compromised),
            transition(7.0, 2, 3, Verdict::Hidden),
        ];
        let v = Verdicts::new(&a, &setup);
        assert_eq!(v.overall_at(3, 4.0), Verdict::Trusted);
        // One of three: not a majority, and nobody holds it hidden yet.
        assert_eq!(v.overall_at(3, 5.5), Verdict::Trusted);
        assert_eq!(v.overall_at(3, 6.0), Verdict::Compromised);
        assert_eq!(v.overall_at(3, 100.0), Verdict::Compromised);
        assert_eq!(v.pair_at(2, 3, 7.0), Verdict::Hidden);
        assert_eq!(v.pair_at(2, 3, 6.9), Verdict::Trusted);
    }
}
