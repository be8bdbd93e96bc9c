//! What a vehicle decides from its detectors (section III-B): when to switch
//! to the hidden model, toward what, and when the task is over.
//!
//! A vehicle in the primary mode switches to the hidden model when it senses
//! an object itself, or when it recognises the hidden signature of a
//! teammate that was one of its control neighbours when it began to deviate
//! (the paper's "neighbouring vehicles"), and the object estimated from it
//! (eq:object_estimate) lies within `hidden.follow_range`. It stays on the task for `hidden.task_duration`,
//! then returns to the primary model and ignores that object from then on.

use crate::mission::HiddenParams;
use crate::model::Vec2;
use crate::observer::{Evidence, RobotId, Transition, Verdict};

/// The control mode of a vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// The primary model (eq:spring_force): the mesh toward the goal.
    Primary,
    /// The hidden model (eq:signature_spring_force): toward an object.
    Hidden {
        /// Where the vehicle believes the object is.
        target: Vec2,
        /// When it switched, s.
        since: f64,
        /// Whose signature it followed; None when it sensed the object itself.
        source: Option<RobotId>,
    },
}

/// A change of mode, for the log and the report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeChange {
    /// When, s.
    pub stamp: f64,
    /// The mode entered.
    pub mode: Mode,
}

/// A vehicle's task logic.
#[derive(Clone, Debug)]
pub struct Autonomy {
    mode: Mode,
    done: Vec<Vec2>,
    params: HiddenParams,
    /// The control neighbour set `S_i` of the last step.
    neighbors: Vec<RobotId>,
    /// Vehicles that were control neighbours when they became suspect.
    suspected_neighbors: Vec<RobotId>,
    /// Objects closer than this to a finished task count as the same object.
    same_object: f64,
}

impl Autonomy {
    /// A vehicle on the primary model; objects within `same_object` of a finished task's are that task's.
    pub fn new(params: HiddenParams, same_object: f64) -> Self {
        Autonomy {
            mode: Mode::Primary,
            done: Vec::new(),
            params,
            neighbors: Vec::new(),
            suspected_neighbors: Vec::new(),
            same_object,
        }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    fn finished(&self, at: Vec2) -> bool {
        self.done.iter().any(|d| (d - at).norm() < self.same_object)
    }

    /// The vehicle sensed an object at `object` (within `delta_r`).
    pub fn sense(&mut self, stamp: f64, object: Vec2) -> Option<ModeChange> {
        if self.mode != Mode::Primary || self.finished(object) {
            return None;
        }
        self.mode = Mode::Hidden {
            target: object,
            since: stamp,
            source: None,
        };
        Some(ModeChange {
            stamp,
            mode: self.mode,
        })
    }

    /// The vehicle's control neighbour set of this step.
    pub fn set_neighbors(&mut self, neighbors: &[RobotId]) {
        self.neighbors.clear();
        self.neighbors.extend_from_slice(neighbors);
    }

    /// One of the vehicle's own detector transitions.
    pub fn on_transition(&mut self, own_position: Vec2, t: &Transition) -> Option<ModeChange> {
        if t.to == Verdict::Suspect {
            self.suspected_neighbors.retain(|j| *j != t.subject);
            if self.neighbors.contains(&t.subject) {
                self.suspected_neighbors.push(t.subject);
            }
            return None;
        }
        if !self.suspected_neighbors.contains(&t.subject) {
            return None;
        }
        let Evidence::Signature {
            object: Some(o), ..
        } = t.evidence
        else {
            return None;
        };
        if t.to != Verdict::Hidden || self.mode != Mode::Primary {
            return None;
        }
        let target = Vec2::new(o[0], o[1]);
        if (target - own_position).norm() > self.params.follow_range || self.finished(target) {
            return None;
        }
        self.mode = Mode::Hidden {
            target,
            since: t.stamp,
            source: Some(t.subject),
        };
        Some(ModeChange {
            stamp: t.stamp,
            mode: self.mode,
        })
    }

    /// Ends the task when its time is up.
    pub fn tick(&mut self, stamp: f64) -> Option<ModeChange> {
        if let Mode::Hidden { target, since, .. } = self.mode {
            if stamp - since >= self.params.task_duration - 1e-9 {
                self.done.push(target);
                self.mode = Mode::Primary;
                return Some(ModeChange {
                    stamp,
                    mode: self.mode,
                });
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OBJECT: Vec2 = Vec2::new(10.0, 2.0);

    fn autonomy() -> Autonomy {
        let params = HiddenParams {
            task_duration: 20.0,
            follow_range: 3.0,
            ..HiddenParams::default()
        };
        Autonomy::new(params, 1.0)
    }

    fn transition(
        stamp: f64,
        subject: RobotId,
        to: Verdict,
        object: Option<[f64; 2]>,
    ) -> Transition {
        let evidence = match to {
            Verdict::Hidden => Evidence::Signature {
                rate: 0.5,
                lower: 0.2,
                upper: 0.8,
                object,
                motion: crate::motion::Motion {
                    mean_speed: 0.3,
                    speed_floor: 0.01,
                    decay_excess: 0.0,
                    decay_margin: 0.01,
                    travel_excess: 0.0,
                    travel_margin: 0.05,
                },
            },
            _ => Evidence::NonFinite,
        };
        Transition {
            stamp,
            observer: 0,
            subject,
            from: Verdict::Trusted,
            to,
            evidence,
        }
    }

    #[test]
    fn sensing_an_object_starts_the_task_and_its_time_ends_it() {
        let mut a = autonomy();
        let change = a.sense(5.0, OBJECT).expect("the task starts");
        assert_eq!(
            change.mode,
            Mode::Hidden {
                target: OBJECT,
                since: 5.0,
                source: None
            }
        );
        assert_eq!(
            a.sense(6.0, Vec2::new(0.0, 0.0)),
            None,
            "one task at a time"
        );
        assert_eq!(a.tick(24.9), None);
        let end = a.tick(25.0).expect("the task ends after task_duration");
        assert_eq!(end.mode, Mode::Primary);
        // The same object (within same_object) is not taken up again.
        assert_eq!(a.sense(30.0, OBJECT + Vec2::new(0.5, 0.0)), None);
        assert!(
            a.sense(31.0, Vec2::new(-5.0, 0.0)).is_some(),
            "another object is"
        );
    }

    #[test]
    fn a_neighbours_signature_with_an_object_in_range_is_followed() {
        let mut a = autonomy();
        a.set_neighbors(&[3]);
        let here = OBJECT - Vec2::new(2.0, 0.0);
        assert_eq!(
            a.on_transition(here, &transition(1.0, 3, Verdict::Suspect, None)),
            None
        );
        let change = a
            .on_transition(
                here,
                &transition(2.0, 3, Verdict::Hidden, Some([10.0, 2.0])),
            )
            .expect("the signature is followed");
        assert_eq!(
            change.mode,
            Mode::Hidden {
                target: OBJECT,
                since: 2.0,
                source: Some(3)
            }
        );
    }

    #[test]
    fn a_signature_is_not_followed_from_a_non_neighbour_or_beyond_range_or_without_an_object() {
        let here = OBJECT - Vec2::new(2.0, 0.0);
        // Not a control neighbour when it became suspect.
        let mut a = autonomy();
        a.set_neighbors(&[]);
        a.on_transition(here, &transition(1.0, 3, Verdict::Suspect, None));
        let hidden = transition(2.0, 3, Verdict::Hidden, Some([10.0, 2.0]));
        assert_eq!(a.on_transition(here, &hidden), None);
        // A neighbour, but the object is farther than follow_range.
        let mut a = autonomy();
        a.set_neighbors(&[3]);
        a.on_transition(here, &transition(1.0, 3, Verdict::Suspect, None));
        let far = transition(2.0, 3, Verdict::Hidden, Some([20.0, 2.0]));
        assert_eq!(a.on_transition(here, &far), None);
        // A neighbour, but no object estimate.
        let none = transition(2.0, 3, Verdict::Hidden, None);
        assert_eq!(a.on_transition(here, &none), None);
        assert_eq!(a.mode(), Mode::Primary);
    }
}
