//! Verdicts over time, from the analysis' transitions: per pair, and per
//! robot across its observers (the colour of a robot on the map).
//!
//! A robot's overall verdict at time `t` is the report's rule
//! ([`overall_verdicts`]: a majority of its observers for `compromised` and
//! `suspect`, any one for `hidden`, leaving out observers that are
//! themselves found compromised) applied to the pair verdicts at `t`, over
//! the observers that had monitored it by `t` (from the pair's first
//! sample, or first transition if earlier). At the end of the log it is
//! therefore the report's `robots.<r>.verdict`.
//!
//! The timelines are built as the log is drawn: [`Verdicts::update`] takes
//! in the transitions and the pairs' first samples so far, and
//! [`Verdicts::settle`] works out the overall verdicts up to a time behind
//! which everything is known. Built in one go or in pieces, they are the
//! same.

use std::collections::btree_map::Entry;
use std::collections::BTreeMap;

use meshwatch_analyze::overall_verdicts_of;
use meshwatch_analyze::RobotTable;
use meshwatch_analyze::{RobotId, Transition, Verdict};

/// A verdict from each stamp on; the first entry holds from the beginning.
type Timeline = Vec<(f64, Verdict)>;

type Pair = (RobotId, RobotId);

/// Empty: no transitions, nobody monitored yet.
#[derive(Default)]
pub(crate) struct Verdicts {
    pairs: BTreeMap<Pair, Timeline>,
    overall: Vec<Timeline>,
    /// When each pair joins the vote: its first sample (or transition).
    joins: BTreeMap<Pair, f64>,
    /// Transitions taken in so far.
    seen: usize,
    /// Stamps where an overall verdict may change, not worked out yet.
    changes: Vec<f64>,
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
    /// Takes in the transitions so far (`transitions` begins with those
    /// given before) and pairs' first samples (`(pair, stamp)`, in any
    /// number of calls).
    pub(crate) fn update(
        &mut self,
        transitions: &[Transition],
        first_samples: impl IntoIterator<Item = (Pair, f64)>,
    ) {
        for t in transitions.get(self.seen..).unwrap_or_default() {
            let pair = (t.observer, t.subject);
            let timeline = self.pairs.entry(pair).or_default();
            timeline.push((t.stamp, t.to));
            if timeline.len() > 1 && timeline[timeline.len() - 2].0 > t.stamp {
                // Stable: transitions at one stamp keep their order.
                timeline.sort_by(|x, y| x.0.total_cmp(&y.0));
            }
            self.changes.push(t.stamp);
            self.join(pair, t.stamp);
        }
        self.seen = self.seen.max(transitions.len());
        for (pair, t0) in first_samples {
            self.join(pair, t0);
        }
    }

    fn join(&mut self, pair: Pair, t0: f64) {
        match self.joins.entry(pair) {
            Entry::Vacant(e) => {
                e.insert(t0);
            }
            Entry::Occupied(mut e) if t0 < *e.get() => {
                e.insert(t0);
            }
            Entry::Occupied(_) => return,
        }
        self.changes.push(t0);
    }

    /// Works out the robots' overall verdicts at every change before
    /// `up_to_s` (`f64::INFINITY`: all), once every transition and first
    /// sample before `up_to_s` has been taken in.
    pub(crate) fn settle(&mut self, robots: &RobotTable, up_to_s: f64) {
        self.changes.sort_by(f64::total_cmp);
        self.changes.dedup();
        let n = self.changes.partition_point(|&c| c < up_to_s);
        if n == 0 {
            return;
        }
        if self.overall.len() < robots.len() {
            self.overall.resize(robots.len(), Vec::new());
        }
        for c in self.changes.drain(..n) {
            let in_force: BTreeMap<Pair, Verdict> = self
                .joins
                .iter()
                .filter(|(_, &t0)| t0 <= c)
                .map(|(&pair, _)| {
                    (
                        pair,
                        self.pairs
                            .get(&pair)
                            .map_or(Verdict::Trusted, |tl| at(tl, c)),
                    )
                })
                .collect();
            for (j, v) in overall_verdicts_of(robots.len(), &in_force)
                .into_iter()
                .enumerate()
            {
                let tl = &mut self.overall[j];
                match tl.last().copied() {
                    None if v == Verdict::Trusted => {}
                    Some((_, last)) if last == v => {}
                    // A change learned late (after a later one was worked
                    // out) counts from then: the timeline stays in order.
                    last => tl.push((last.map_or(c, |(s, _)| s.max(c)), v)),
                }
            }
        }
    }

    /// What `observer` holds of `subject` at `t` (after any transition at `t`).
    pub(crate) fn pair_at(&self, observer: RobotId, subject: RobotId, t: f64) -> Verdict {
        self.pairs
            .get(&(observer, subject))
            .map_or(Verdict::Trusted, |tl| at(tl, t))
    }

    /// Pairs whose verdict ever changed (so far).
    pub(crate) fn pairs_with_transitions(&self) -> impl Iterator<Item = (RobotId, RobotId)> + '_ {
        self.pairs.keys().copied()
    }

    /// `robot`'s overall verdict at `t` (settled up to after `t`).
    pub(crate) fn overall_at(&self, robot: RobotId, t: f64) -> Verdict {
        self.overall
            .get(robot as usize)
            .map_or(Verdict::Trusted, |tl| at(tl, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use meshwatch_analyze::Evidence;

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
        let robots = RobotTable::new(&["robot1", "robot2", "robot3", "robot4"]);
        // Robots 1 to 3 monitor robot4 from the start.
        let monitored = (0..3).map(|i| ((i, 3), f64::NEG_INFINITY));
        let transitions = vec![
            transition(5.0, 0, 3, Verdict::Compromised),
            transition(6.0, 1, 3, Verdict::Compromised),
            transition(7.0, 2, 3, Verdict::Hidden),
        ];
        let mut v = Verdicts::default();
        v.update(&transitions, monitored);
        v.settle(&robots, f64::INFINITY);
        assert_eq!(v.overall_at(3, 4.0), Verdict::Trusted);
        // One of three: not a majority, and nobody holds it hidden yet.
        assert_eq!(v.overall_at(3, 5.5), Verdict::Trusted);
        assert_eq!(v.overall_at(3, 6.0), Verdict::Compromised);
        assert_eq!(v.overall_at(3, 100.0), Verdict::Compromised);
        assert_eq!(v.pair_at(2, 3, 7.0), Verdict::Hidden);
        assert_eq!(v.pair_at(2, 3, 6.9), Verdict::Trusted);
    }

    #[test]
    fn verdicts_settled_in_pieces_are_the_verdicts_settled_at_once() {
        let robots = RobotTable::new(&["robot1", "robot2", "robot3", "robot4"]);
        let transitions = vec![
            transition(5.0, 0, 3, Verdict::Suspect),
            transition(6.0, 1, 3, Verdict::Compromised),
            transition(8.0, 0, 3, Verdict::Compromised),
            transition(9.0, 2, 1, Verdict::Hidden),
            transition(12.0, 1, 3, Verdict::Trusted),
        ];
        // Pair first samples: (2, 3) joins late, so it is not counted before.
        let firsts = [((0, 3), 0.5), ((1, 3), 1.0), ((2, 3), 7.0), ((2, 1), 0.2)];
        let mut whole = Verdicts::default();
        whole.update(&transitions, firsts);
        whole.settle(&robots, f64::INFINITY);
        let mut pieces = Verdicts::default();
        for (cut, known) in [(3.0, 0), (5.5, 1), (7.5, 2), (10.0, 4), (f64::INFINITY, 5)] {
            let firsts = firsts.iter().copied().filter(|&(_, t0)| t0 < cut);
            pieces.update(&transitions[..known], firsts);
            pieces.settle(&robots, cut);
        }
        assert_eq!(whole.overall, pieces.overall);
        // Two observers by then, both holding it isolated, one compromised.
        assert_eq!(whole.overall_at(3, 6.5), Verdict::Suspect);
        assert_eq!(whole.overall_at(3, 8.5), Verdict::Compromised);
        // From 7 s robot3 has three observers; two of them hold it isolated.
        assert_eq!(whole.overall_at(3, 12.5), Verdict::Trusted);
        assert_eq!(whole.overall_at(1, 9.0), Verdict::Hidden);
    }
}
