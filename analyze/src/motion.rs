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
//! ([`at_rest_speed_floor`], [`crate::switch_rate`]).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::Normal;
use serde::Serialize;

use crate::mission::Mission;
use crate::model::dynamics::DoubleIntegrator;
use crate::model::hidden::HiddenProfile;
use crate::model::kalman::SteadyKalman;
use crate::model::{State, Vec2};
use crate::setup::DetectorSetup;
use crate::switch_rate::noisy_step;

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

/// The speed below which a suspect is at rest: the 99.9th percentile of
/// the mean broadcast speed over a signature window of vehicles that hold
/// still (the primary model at equilibrium: damping only) under the
/// mission's noise and Kalman filter. Their speeds are the estimate's error
/// and the process noise's jitter; a switch rate read from them is noise,
/// not a signature (docs/model.md, *Sign switching and the hidden
/// signature*).
pub(crate) fn at_rest_speed_floor(mission: &Mission, kalman: &SteadyKalman) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(mission.signature.calibration_seed ^ 0x5eed_0fa7_0e57);
    let dt = mission.model.dt;
    let model = DoubleIntegrator::new(dt);
    let process = Normal::new(0.0, mission.noise.process_std.max(0.0))
        .expect("process_std is validated finite and non-negative");
    let measure = Normal::new(0.0, mission.noise.measurement_std)
        .expect("measurement_std is validated positive");
    let window = mission.signature.window.max(1) as usize;
    let settle = (20.0 / dt).round() as usize;
    let mut means = Vec::new();
    for _ in 0..200 {
        let mut x = State::zeros();
        let mut est = x;
        let mut speeds = Vec::with_capacity(settle + 10 * window);
        for _ in 0..settle + 10 * window {
            let u = -mission.model.gamma_v * Vec2::new(est[2], est[3]);
            noisy_step(
                &model,
                kalman,
                (&mut x, &mut est),
                u,
                (&process, &measure),
                &mut rng,
            );
            speeds.push(Vec2::new(est[2], est[3]).norm());
        }
        for w in speeds[settle..].chunks_exact(window) {
            means.push(w.iter().sum::<f64>() / window as f64);
        }
    }
    means.sort_by(|a, b| a.total_cmp(b));
    means[((means.len() as f64) * 0.999) as usize]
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
    /// [`DetectorSetup::signature_speed_floor`], m/s.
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
    pub(crate) fn of(setup: &DetectorSetup, window: &[MotionSample]) -> Motion {
        let mean_speed = window.iter().map(|s| s.1).sum::<f64>() / (window.len() as f64).max(1.0);
        let record = motion_record(window);
        Motion {
            mean_speed,
            speed_floor: setup.signature_speed_floor,
            decay_excess: decay_excess(&setup.profile, record),
            decay_margin: setup.decay_margin,
            travel_excess: travel_excess(&setup.profile, record),
            travel_margin: setup.travel_margin,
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
