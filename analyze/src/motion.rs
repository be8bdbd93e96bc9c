//! Does a suspect's motion back its signature? (docs/model.md, *Sign
//! switching and the hidden signature*.)
//!
//! A switch rate inside `[Psi-, Psi+]` is the paper's whole test
//! (eq:Signature_detect), but a vehicle at rest has a speed residual of pure
//! noise whose switch rate lies inside the bounds too, and so can a vehicle
//! drifting slowly at a constant velocity (a man-in-the-middle on a parked
//! robot). So a signature is accepted only with motion the hidden model
//! explains: a mean speed above what a vehicle at rest broadcasts, a speed
//! that decays as `h` predicts (eq:velocity_prediction), and a way covered
//! that the decrease of `f` allows (eq:vel_to_dist_mapping). The floor and
//! the margins are calibrated by simulation under the mission's noise
//! (`switch_rate`), by the setup, which hands them to [`Motion::of`]: this
//! module imports neither.

use serde::Serialize;

use crate::model::hidden::HiddenProfile;
use crate::model::Vec2;

/// Samples averaged at each end of a motion record for the motion checks.
pub(crate) const DECAY_ENDS: usize = 3;

/// The part of a signature window the motion checks read: its last two
/// thirds. A vehicle that has just switched to the hidden model is in its
/// fast transient (it turns toward the object), which neither `h` nor `f`
/// describes; a third of the window later it is on the decaying part they
/// tabulate, even when its observers found it suspect at once.
pub(crate) fn motion_record<T>(window: &[T]) -> &[T] {
    &window[window.len() / 3..]
}

/// Motion samples `(broadcast position, speed)` of a suspect, oldest first.
pub(crate) type MotionSample = (Vec2, f64);

/// How much slower than the hidden model predicts a suspect's speed decayed
/// over `samples`, m/s: the mean of its last [`DECAY_ENDS`] speeds less what
/// `h` (eq:velocity_prediction) makes of the mean of its first ones over the
/// samples between. About 0 for a vehicle on the hidden model; the whole
/// speed for one that keeps it (a drift at a constant velocity).
pub(crate) fn decay_excess(profile: &HiddenProfile, samples: &[MotionSample]) -> f64 {
    let n = samples.len();
    if n < 2 * DECAY_ENDS + 1 {
        return 0.0;
    }
    let mean = |s: &[MotionSample]| s.iter().map(|x| x.1).sum::<f64>() / s.len() as f64;
    let start = mean(&samples[..DECAY_ENDS]);
    let end = mean(&samples[n - DECAY_ENDS..]);
    let mut expected = start;
    for _ in 0..n - DECAY_ENDS {
        expected = profile.next_speed(expected);
    }
    end - expected
}

/// How much farther a suspect travelled over `samples` than its speeds
/// allow on the hidden model, m: on it, the distance to the object is
/// `f(speed)` (eq:vel_to_dist_mapping), so the way covered is the decrease
/// of `f` from the first speeds to the last. A vehicle that drifts at a
/// constant velocity covers ground while `f` stays put.
pub(crate) fn travel_excess(profile: &HiddenProfile, samples: &[MotionSample]) -> f64 {
    let n = samples.len();
    if n < 2 * DECAY_ENDS + 1 {
        return 0.0;
    }
    let k = DECAY_ENDS as f64;
    let position = |s: &[MotionSample]| s.iter().fold(Vec2::zeros(), |a, x| a + x.0) / k;
    let speed = |s: &[MotionSample]| s.iter().map(|x| x.1).sum::<f64>() / k;
    let (first, last) = (&samples[..DECAY_ENDS], &samples[n - DECAY_ENDS..]);
    let covered = (position(last) - position(first)).norm();
    let allowed = profile.distance(speed(first)) - profile.distance(speed(last));
    covered - allowed.max(0.0)
}

/// What a signature's motion is held to: the at-rest speed floor and the
/// calibrated margins (`DetectorSetup::motion_limits`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct MotionLimits {
    /// Below this mean speed a suspect is at rest, m/s.
    pub speed_floor: f64,
    /// How much slower than `h` a speed may decay, m/s.
    pub decay_margin: f64,
    /// How much farther than `f` allows a suspect may travel, m.
    pub travel_margin: f64,
}

/// A suspect's motion over its signature window
/// (docs/model.md, *Sign switching and the hidden signature*): a switch rate
/// inside its bounds is a signature only when the hidden model explains the
/// motion. A vehicle at rest has a speed residual of pure noise, whose
/// switch rate lies inside the bounds too; a vehicle drifting at a constant
/// velocity neither slows down as `h` predicts nor stays where `f` puts it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Motion {
    /// Mean broadcast speed over the window, m/s.
    pub mean_speed: f64,
    /// The setup's `signature_speed_floor`, m/s.
    pub speed_floor: f64,
    /// How much slower than `h` its speed decayed, m/s
    /// (the mean of its last speeds less `h` iterated from its first ones).
    pub decay_excess: f64,
    /// The calibrated margin of `decay_excess`, m/s.
    pub decay_margin: f64,
    /// How much farther than `f` allows it travelled, m
    /// (the way covered less the decrease of `f`).
    pub travel_excess: f64,
    /// The calibrated margin of `travel_excess`, m.
    pub travel_margin: f64,
}

impl Motion {
    /// Measures a signature window's motion: its mean speed over the whole
    /// window, the decay and the travel over its later part
    /// ([`motion_record`]).
    /// `limits` are the setup's floor and margins.
    pub(crate) fn of(
        profile: &HiddenProfile,
        limits: MotionLimits,
        window: &[MotionSample],
    ) -> Motion {
        let mean_speed = window.iter().map(|s| s.1).sum::<f64>() / (window.len() as f64).max(1.0);
        let record = motion_record(window);
        Motion {
            mean_speed,
            speed_floor: limits.speed_floor,
            decay_excess: decay_excess(profile, record),
            decay_margin: limits.decay_margin,
            travel_excess: travel_excess(profile, record),
            travel_margin: limits.travel_margin,
        }
    }

    /// Moving, slowing down as the hidden model does, and covering the way
    /// it allows.
    pub fn explained(&self) -> bool {
        self.mean_speed >= self.speed_floor
            && self.decay_excess <= self.decay_margin
            && self.travel_excess <= self.travel_margin
    }
}
