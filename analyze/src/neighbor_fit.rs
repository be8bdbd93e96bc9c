//! The odometry profile's neighbour sets, inferred from each robot's motion
//! (docs/model.md, *Prediction and residual*).
//!
//! An odometry-only log does not say whom a robot used in its control
//! (eq:neighbor_set leaves out its own `R_j`, which is not in the log), and
//! robots may or may not run detectors: a teammate one observer isolated may
//! still be in every other robot's control graph. So no assumption is made.
//! At each of a robot's broadcasts, the candidate sets are the Gabriel rule
//! over every teammate in range, with or without each teammate that some
//! observer has placed outside trusted; at its next broadcast, each
//! candidate's control is scored against the motion the robot actually made
//! (the normalised squared velocity residual, discounted), and the set in use
//! changes only when another fits better by a margin (hysteresis). The set in
//! use at a broadcast is chosen from the evidence before it, so that the
//! residual the detectors see is not selected by its own value.

use serde::Serialize;

use crate::mission::ModelParams;
use crate::model::dynamics::DoubleIntegrator;
use crate::model::gabriel::gabriel_neighbors;
use crate::model::springs::primary_control;
use crate::model::{position, velocity, State, Vec2};
use crate::observer::RobotId;

/// Discount of a candidate's score per broadcast: evidence older than about
/// 20 broadcasts fades.
const DISCOUNT: f64 = 0.95;
/// How much better (in normalised squared residual, twice a log-likelihood
/// ratio) another candidate must fit before the set in use changes.
const MARGIN: f64 = 10.0;
/// Teammates outside trusted beyond which not every combination is tried.
const MAX_COMBINED: usize = 4;

/// From when a robot's control was found to leave out `excluded`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NeighborSpan {
    /// Stamp of the first broadcast of the span, s.
    pub from_s: f64,
    /// The teammates in range its control left out (none: it used every
    /// teammate the Gabriel rule gives).
    pub excluded: Vec<RobotId>,
}

#[derive(Clone, Debug)]
struct Candidate {
    excluded: Vec<RobotId>,
    control: Vec2,
}

/// One robot's inferred neighbour sets.
#[derive(Clone, Debug, Default)]
pub(crate) struct NeighborFit {
    /// The candidates of the previous broadcast, with its stamp and state.
    pending: Option<(f64, State, Vec<Candidate>)>,
    /// Discounted score per excluded set.
    scores: Vec<(Vec<RobotId>, f64)>,
    /// The excluded set in use.
    current: Vec<RobotId>,
    spans: Vec<NeighborSpan>,
}

impl NeighborFit {
    /// Scores the previous broadcast's candidates against the robot's
    /// broadcast `state` at `stamp`, and changes the set in use when another
    /// fits better by the margin. `sigma_v` is the velocity residual's
    /// standard deviation under the model (eq:update_residual_distribution);
    /// `max_dt` the longest gap over which a prediction is made.
    pub(crate) fn observe(&mut self, stamp: f64, state: &State, sigma_v: f64, max_dt: f64) {
        let Some((t0, x0, candidates)) = self.pending.take() else {
            return;
        };
        let dt = stamp - t0;
        if !(dt > 0.0 && dt <= max_dt) {
            return;
        }
        let model = DoubleIntegrator::new(dt);
        let var = (sigma_v * sigma_v).max(1e-18);
        for c in &candidates {
            let r = state - model.step(&x0, &c.control);
            let e = (r[2] * r[2] + r[3] * r[3]) / var;
            if let Some(s) = self.scores.iter_mut().find(|(x, _)| *x == c.excluded) {
                s.1 = DISCOUNT * s.1 + e;
            }
        }
        let score = |set: &[RobotId]| self.scores.iter().find(|(x, _)| x == set).map(|(_, s)| *s);
        let Some(current) = score(&self.current) else {
            return;
        };
        let best = self
            .scores
            .iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("the current set is scored");
        if best.1 < current - MARGIN {
            self.current = best.0.clone();
            self.spans.push(NeighborSpan {
                from_s: stamp,
                excluded: self.current.clone(),
            });
        }
    }

    /// The neighbour set of the robot's broadcast at `stamp` from `state`:
    /// the Gabriel rule over `in_range` without the set in use, of the
    /// teammates `outside` trusted by some observer (a subset of
    /// `in_range`'s ids). Keeps every candidate's control for the next
    /// [`NeighborFit::observe`].
    pub(crate) fn propose(
        &mut self,
        stamp: f64,
        state: &State,
        in_range: &[(RobotId, Vec2)],
        outside: &[RobotId],
        model: &ModelParams,
        obstacles: &[Vec2],
    ) -> Vec<RobotId> {
        let me = position(state);
        let vel = velocity(state);
        let sets = excluded_sets(outside);
        // A set in use that is no longer a candidate (a teammate left range,
        // or is trusted again) gives way to what remains of it.
        if !sets.contains(&self.current) {
            let remains: Vec<RobotId> = self
                .current
                .iter()
                .copied()
                .filter(|r| outside.contains(r))
                .collect();
            let next = if sets.contains(&remains) {
                remains
            } else {
                Vec::new()
            };
            if next != self.current {
                self.current = next;
                self.spans.push(NeighborSpan {
                    from_s: stamp,
                    excluded: self.current.clone(),
                });
            }
        }
        let base = self
            .scores
            .iter()
            .find(|(x, _)| *x == self.current)
            .map_or(0.0, |(_, s)| *s);
        let mut scores = Vec::with_capacity(sets.len());
        let mut candidates = Vec::with_capacity(sets.len());
        let mut chosen = Vec::new();
        let mut members: Vec<(RobotId, Vec2)> = Vec::with_capacity(in_range.len());
        let mut positions: Vec<Vec2> = Vec::with_capacity(in_range.len());
        for set in sets {
            members.clear();
            members.extend(in_range.iter().copied().filter(|(h, _)| !set.contains(h)));
            let neighbors = gabriel_neighbors(me, &members, in_range);
            positions.clear();
            positions.extend(
                neighbors
                    .iter()
                    .filter_map(|n| in_range.iter().find(|(h, _)| h == n).map(|(_, p)| *p)),
            );
            let control = primary_control(
                model,
                me,
                vel,
                positions.iter().copied(),
                obstacles.iter().copied(),
            );
            let score = self
                .scores
                .iter()
                .find(|(x, _)| *x == set)
                .map_or(base + MARGIN / 2.0, |(_, s)| *s);
            if set == self.current {
                chosen = neighbors;
            }
            scores.push((set.clone(), score));
            candidates.push(Candidate {
                excluded: set,
                control,
            });
        }
        self.scores = scores;
        self.pending = Some((stamp, *state, candidates));
        chosen
    }

    /// When the set in use changed, from the start.
    pub(crate) fn spans(&self) -> &[NeighborSpan] {
        &self.spans
    }
}

/// The excluded sets to try: every subset of `outside` (at most
/// 2^MAX_COMBINED), else none, all, and each one alone.
fn excluded_sets(outside: &[RobotId]) -> Vec<Vec<RobotId>> {
    let mut outside = outside.to_vec();
    outside.sort_unstable();
    outside.dedup();
    if outside.len() <= MAX_COMBINED {
        (0..1usize << outside.len())
            .map(|mask| {
                outside
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| mask >> k & 1 == 1)
                    .map(|(_, r)| *r)
                    .collect()
            })
            .collect()
    } else {
        let mut sets = vec![Vec::new(), outside.clone()];
        sets.extend(outside.iter().map(|r| vec![*r]));
        sets
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Mission;

    /// A robot at the origin with teammate 1 to the east (a neighbour) and
    /// teammate 2 to the north; the robot really uses `used` (ids whose
    /// springs it applies). Returns the sets the fit proposes, broadcast
    /// after broadcast.
    fn run(used: &[RobotId], outside: &[RobotId], steps: usize) -> Vec<Vec<RobotId>> {
        let m = Mission::default();
        let dt = m.model.dt;
        let in_range = [(1, Vec2::new(2.5, 0.0)), (2, Vec2::new(0.0, 2.5))];
        let mut x = State::new(0.0, 0.0, 0.0, 0.0);
        let mut fit = NeighborFit::default();
        let mut proposed = Vec::new();
        for k in 0..steps {
            let t = k as f64 * dt;
            fit.observe(t, &x, 0.002, 1.5 * dt);
            proposed.push(fit.propose(t, &x, &in_range, outside, &m.model, &[]));
            let positions: Vec<Vec2> = in_range
                .iter()
                .filter(|(h, _)| used.contains(h))
                .map(|(_, p)| *p)
                .collect();
            let u = primary_control(&m.model, position(&x), velocity(&x), positions, []);
            x = DoubleIntegrator::new(dt).step(&x, &u);
            // Hold the robot in place so that the geometry stays put.
            x[0] = 0.0;
            x[1] = 0.0;
        }
        proposed
    }

    #[test]
    fn a_robot_that_keeps_an_isolated_teammate_is_fitted_with_it() {
        let sets = run(&[1, 2], &[2], 30);
        assert!(sets.iter().all(|s| s == &vec![1, 2]), "{sets:?}");
    }

    #[test]
    fn a_robot_that_dropped_an_isolated_teammate_is_fitted_without_it_after_a_few_steps() {
        let sets = run(&[1], &[2], 30);
        assert_eq!(sets[0], vec![1, 2], "no evidence yet: every teammate");
        assert!(sets[5..].iter().all(|s| s == &vec![1]), "{sets:?}");
    }

    #[test]
    fn every_combination_is_tried_up_to_four_and_fewer_past_that() {
        assert_eq!(excluded_sets(&[3, 1]).len(), 4);
        assert_eq!(excluded_sets(&[1, 2, 3, 4]).len(), 16);
        assert_eq!(excluded_sets(&[1, 2, 3, 4, 5]).len(), 7);
    }
}
