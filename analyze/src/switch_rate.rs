//! Calibration of the sign-switch detector by simulation (docs/model.md,
//! *Sign switching and the hidden signature*, on the caution of Lemma
//! lem:RoR_expected_AR): the paper's `E[H] = 1/2` assumes
//! independent residual signs, but the hidden velocity residual
//! (eq:velocity_residual) is made from Kalman estimates, which are
//! correlated. So `E[H]` and `Var[H_hat]` are measured on simulated vehicles
//! that follow the hidden model under the mission's own noise and filter,
//! where an observer's decision reads them; so are the margins of the
//! motion checks ([`crate::motion`]).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::detect::sign_switch::SignSwitch;
use crate::mission::Mission;
use crate::model::dynamics::DoubleIntegrator;
use crate::model::hidden::HiddenProfile;
use crate::model::kalman::SteadyKalman;
use crate::model::noise::NoiseSampler;
use crate::model::springs::hidden_control;
use crate::model::{State, Vec2};
use crate::motion::{decay_excess, motion_record, travel_excess, MotionSample};

/// What the calibration measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwitchCalibration {
    /// Empirical `E[H]`: the switch rate over the decision window.
    pub rate: f64,
    /// Empirical variance of `H_hat` where the decision reads it.
    pub variance: f64,
    /// How much slower than `h` predicts a hidden-model vehicle's speed may
    /// decay over its motion record, m/s: the 99.9th percentile over the
    /// simulated vehicles (`motion::decay_excess`).
    pub decay_margin: f64,
    /// How much farther than `f` allows it may travel, m: the same
    /// percentile of `motion::travel_excess`.
    pub travel_margin: f64,
    /// Decision windows simulated.
    pub windows: u64,
    /// Simulated hidden-model vehicles.
    pub runs: u32,
    /// The seed of the simulation (`signature.calibration_seed`).
    pub seed: u64,
}

/// Runs of the calibration.
const RUNS: u32 = 240;
/// When, after a vehicle switches to the hidden model, its observers find it
/// suspect and start watching its switch rate (s): a vehicle whose alarm
/// rates were already high (a follower that was turning) can be found at
/// once, most a few seconds later.
const SUSPECT_AFTER_S: [f64; 8] = [0.3, 0.7, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0];
/// One period of a simulated vehicle under the mission's noise: its true
/// state moves with the control `u` and the process noise, and its steady
/// Kalman filter corrects the estimate with a noisy position measurement.
fn noisy_step(
    model: &DoubleIntegrator,
    kalman: &SteadyKalman,
    (x, est): (&mut State, &mut State),
    u: Vec2,
    noise: &NoiseSampler,
    rng: &mut ChaCha8Rng,
) {
    *x = noise.step(model, x, &u, rng);
    let y = noise.measure(x, rng);
    *est = kalman.correct(&model.step(est, &u), &y);
}

/// The mission's noise, drawn ([`NoiseSampler`]).
fn sampler(mission: &Mission) -> NoiseSampler {
    NoiseSampler::new(
        mission.noise.process_model,
        mission.noise.levels_or_default(),
    )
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
    let noise = sampler(mission);
    let window = mission.signature.window.max(1) as usize;
    let settle = (20.0 / dt).round() as usize;
    let mut means = Vec::new();
    for _ in 0..200 {
        let mut x = State::zeros();
        let mut est = x;
        let mut speeds = Vec::with_capacity(settle + 10 * window);
        for _ in 0..settle + 10 * window {
            let u = -mission.model.gamma_v * Vec2::new(est[2], est[3]);
            noisy_step(&model, kalman, (&mut x, &mut est), u, &noise, &mut rng);
            speeds.push(Vec2::new(est[2], est[3]).norm());
        }
        for w in speeds[settle..].chunks_exact(window) {
            means.push(w.iter().sum::<f64>() / window as f64);
        }
    }
    means.sort_by(|a, b| a.total_cmp(b));
    means[((means.len() as f64) * 0.999) as usize]
}

/// The hidden velocity residual `r_breve(k) = |v_hat(k)| - h(|v_hat(k-1)|)`
/// of eq:velocity_residual, with `h` from the hidden profile.
pub(crate) fn hidden_velocity_residual(
    profile: &HiddenProfile,
    speed: f64,
    previous_speed: f64,
) -> f64 {
    speed - profile.next_speed(previous_speed)
}

/// Broadcast positions and speeds `|v_hat|` that observers receive from
/// vehicles following the hidden model, from the moment they switch: `runs` vehicles that switch at
/// a random distance (between `delta_r` and `follow_range`) and heading from
/// an object, with a random initial velocity, under the mission's noise and
/// Kalman filter.
pub(crate) fn hidden_model_tracks(
    mission: &Mission,
    kalman: &SteadyKalman,
    seed: u64,
    runs: u32,
) -> Vec<Vec<(Vec2, f64)>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dt = mission.model.dt;
    let model = DoubleIntegrator::new(dt);
    let noise = sampler(mission);
    let steps = (mission.hidden.task_duration / dt).round().max(1.0) as usize;
    let near = mission.model.delta_r;
    let far = mission.hidden.follow_range.max(near);
    (0..runs)
        .map(|_| {
            let start = rng.gen_range(near..=far);
            let heading: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            let object = Vec2::new(start * heading.cos(), start * heading.sin());
            let v0 = rng.gen_range(0.0..0.5);
            let vh: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            let mut x = State::new(0.0, 0.0, v0 * vh.cos(), v0 * vh.sin());
            let mut est = x;
            let mut speeds = Vec::with_capacity(steps);
            for _ in 0..steps {
                let u = hidden_control(
                    &mission.hidden,
                    Vec2::new(est[0], est[1]),
                    Vec2::new(est[2], est[3]),
                    object,
                );
                noisy_step(&model, kalman, (&mut x, &mut est), u, &noise, &mut rng);
                speeds.push((Vec2::new(est[0], est[1]), Vec2::new(est[2], est[3]).norm()));
            }
            speeds
        })
        .collect()
}

/// Simulates `RUNS` hidden-model vehicles ([`hidden_model_tracks`]) and
/// reads their sign-switch detector where an observer's decision reads it:
/// watched from when an observer may find them suspect
/// ([`SUSPECT_AFTER_S`]), `H_hat` started at `E[H]` and read `signature.window` samples
/// later. `E[H]` is the switch rate over those windows (the MRE's fixed
/// point), the variance that of the `H_hat` read; the motion margins the
/// 99.9th percentiles of [`decay_excess`] and [`travel_excess`] over the
/// same records.
pub(crate) fn calibrate_switch_rate(
    mission: &Mission,
    kalman: &SteadyKalman,
    profile: &HiddenProfile,
) -> SwitchCalibration {
    let seed = mission.signature.calibration_seed;
    let ell = mission.signature.ell;
    let window = mission.signature.window as usize;
    let dt = mission.model.dt;
    let runs = hidden_model_tracks(mission, kalman, seed, RUNS);
    // The decision windows: the residuals `r_breve` from the first suspect
    // sample (the previous speed is known) to the read, and the motion
    // record the checks read (the lookback and the window).
    let mut windows: Vec<(Vec<bool>, Vec<MotionSample>)> = Vec::new();
    for track in &runs {
        for delay in SUSPECT_AFTER_S {
            let from = (delay / dt).round().max(1.0) as usize;
            if from == 0 || from + window > track.len() {
                continue;
            }
            let mut detector = SignSwitch::new(ell, 0.5);
            let psi: Vec<bool> = (from..from + window)
                .map(|k| {
                    detector.update(hidden_velocity_residual(
                        profile,
                        track[k].1,
                        track[k - 1].1,
                    ))
                })
                .collect();
            windows.push((psi, motion_record(&track[from..from + window]).to_vec()));
        }
    }
    let samples: u64 = windows.iter().map(|(p, _)| p.len() as u64).sum();
    let switches: u64 = windows.iter().flat_map(|(p, _)| p).map(|&p| p as u64).sum();
    let rate = if samples > 0 {
        switches as f64 / samples as f64
    } else {
        0.5
    };
    let read = |psis: &[bool]| {
        let mut h = rate;
        for &psi in psis {
            h += (psi as u8 as f64 - h) / ell;
        }
        h
    };
    let n = windows.len();
    let variance = if n > 1 {
        windows
            .iter()
            .map(|(p, _)| (read(p) - rate).powi(2))
            .sum::<f64>()
            / (n - 1) as f64
    } else {
        crate::detect::sign_switch::paper_switch_variance(ell)
    };
    let quantile = |stat: &dyn Fn(&[MotionSample]) -> f64| {
        let mut v: Vec<f64> = windows.iter().map(|(_, s)| stat(s)).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        v.get(((v.len() as f64) * 0.999) as usize)
            .or(v.last())
            .copied()
            .unwrap_or(f64::INFINITY)
    };
    let decay_margin = quantile(&|s| decay_excess(profile, s));
    let travel_margin = quantile(&|s| travel_excess(profile, s));
    SwitchCalibration {
        rate,
        variance,
        decay_margin,
        travel_margin,
        windows: n as u64,
        runs: RUNS,
        seed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::DetectorSetup;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn calibration_is_deterministic_for_a_seed() {
        let m = Mission::default();
        let a = DetectorSetup::new(&m);
        let b = DetectorSetup::new(&m);
        assert_eq!(a.calibration, b.calibration);
        let c = a.calibration.expect("the default mission calibrates");
        assert!(c.windows > 1000, "{c:?}");
        assert!(c.rate > 0.2 && c.rate < 0.8, "{c:?}");
        assert!(c.decay_margin > 0.0 && c.travel_margin > 0.0, "{c:?}");
    }

    /// Fresh vehicles (another seed than the calibration's), watched the way
    /// an observer watches a suspect: from a delay after the switch, `H_hat`
    /// started at `E[H]` and read after the window.
    fn decisions(m: &Mission, setup: &DetectorSetup) -> Vec<(f64, crate::motion::Motion)> {
        let window = m.signature.window as usize;
        let mut out = Vec::new();
        for track in hidden_model_tracks(m, &setup.kalman, 12345, 120) {
            for delay in [0.4, 1.2, 2.6, 4.3] {
                let from = (delay / m.model.dt).round() as usize;
                if from + window > track.len() {
                    continue;
                }
                let mut detector = SignSwitch::new(m.signature.ell, setup.switch_rate);
                for k in from..from + window {
                    detector.update(hidden_velocity_residual(
                        &setup.profile,
                        track[k].1,
                        track[k - 1].1,
                    ));
                }
                let motion = crate::motion::Motion::of(
                    &setup.profile,
                    setup.motion_limits(),
                    &track[from..from + window],
                );
                out.push((detector.rate(), motion));
            }
        }
        out
    }

    #[test]
    fn a_hidden_model_follower_read_at_decision_time_sits_inside_its_switch_bounds() {
        let m = Mission::default();
        let setup = DetectorSetup::new(&m);
        let reads = decisions(&m, &setup);
        let inside = reads
            .iter()
            .filter(|(h, _)| setup.switch_bounds.contains(*h))
            .count();
        let fraction = inside as f64 / reads.len() as f64;
        assert!(reads.len() > 300, "{}", reads.len());
        assert!(
            fraction >= 0.97,
            "inside {fraction:.4} of {} reads",
            reads.len()
        );
    }

    #[test]
    fn a_hidden_model_follower_moves_as_h_and_f_predict() {
        let m = Mission::default();
        let setup = DetectorSetup::new(&m);
        // A vehicle that has all but reached the object is at rest: its
        // signature is gone (the paper's too). Of those still moving, the
        // motion checks must pass all but a few.
        let reads = decisions(&m, &setup);
        let moving: Vec<_> = reads
            .iter()
            .filter(|(_, m)| m.mean_speed >= m.speed_floor)
            .collect();
        let within = moving
            .iter()
            .filter(|(_, motion)| motion.explained())
            .count();
        assert!(
            moving.len() as f64 >= 0.9 * reads.len() as f64,
            "{} of {} moving",
            moving.len(),
            reads.len()
        );
        assert!(
            within as f64 >= 0.99 * moving.len() as f64,
            "{within} of {} explained",
            moving.len()
        );
    }

    #[test]
    fn a_vehicle_at_cruise_on_the_primary_model_leaves_the_switch_bounds() {
        // The signature must not be mistaken: a vehicle moving at a steady
        // 0.4 m/s (the primary model toward a far goal) has a hidden velocity
        // residual biased by the hidden model's expected deceleration.
        let m = Mission::default();
        let setup = DetectorSetup::new(&m);
        let mut detector = SignSwitch::new(m.signature.ell, setup.switch_rate);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let noise = Normal::new(0.0, setup.kalman.residual_std()[2]).unwrap();
        let mut prev = 0.4;
        let mut record = Vec::new();
        for k in 0..m.signature.window {
            let speed = 0.4 + noise.sample(&mut rng);
            detector.update(hidden_velocity_residual(&setup.profile, speed, prev));
            record.push((Vec2::new(0.4 * k as f64 * m.model.dt, 0.0), speed));
            prev = speed;
        }
        assert!(
            !setup.switch_bounds.contains(detector.rate()),
            "H_hat = {}",
            detector.rate()
        );
        assert!(
            !crate::motion::Motion::of(&setup.profile, setup.motion_limits(), &record).explained()
        );
    }
}
