//! Calibration of the sign-switch detector by simulation (docs/model.md,
//! *Sign switching and the hidden signature*, on the caution of Lemma
//! lem:RoR_expected_AR): the paper's `E[H] = 1/2` assumes
//! independent residual signs, but the hidden velocity residual
//! (eq:velocity_residual) is made from Kalman estimates, which are
//! correlated. So `E[H]` and `Var[H_hat]` are measured on simulated vehicles
//! that follow the hidden model under the mission's own noise and filter.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::detect::sign_switch::SignSwitch;
use crate::mission::Mission;
use crate::model::dynamics::DoubleIntegrator;
use crate::model::hidden::HiddenProfile;
use crate::model::kalman::SteadyKalman;
use crate::model::springs::hidden_control;
use crate::model::{State, Vec2};

/// What the calibration measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwitchCalibration {
    /// Empirical `E[H]`: switches per sample.
    pub rate: f64,
    /// Empirical variance of `H_hat` after the decision window, around `rate`.
    pub variance: f64,
    /// Hidden velocity residuals used.
    pub samples: u64,
    /// Simulated hidden-model vehicles.
    pub runs: u32,
    /// The seed of the simulation (`signature.calibration_seed`).
    pub seed: u64,
}

/// Runs of the calibration, and the period each skips at its start: the
/// hidden model's fast transient, during which an observer has not yet
/// flagged the vehicle (CUSIGN needs a few samples).
const RUNS: u32 = 120;
const SKIP_S: f64 = 1.5;

/// The hidden velocity residual `r_breve(k) = |v_hat(k)| - h(|v_hat(k-1)|)`
/// of eq:velocity_residual, with `h` from the hidden profile.
pub(crate) fn hidden_velocity_residual(
    profile: &HiddenProfile,
    speed: f64,
    previous_speed: f64,
) -> f64 {
    speed - profile.next_speed(previous_speed)
}

/// Speeds `|v_hat|` that observers receive from vehicles following the
/// hidden model: `runs` vehicles that switch at a random distance (between
/// `delta_r` and `follow_range`) and heading from an object, with a random
/// initial velocity, under the mission's noise and Kalman filter. The first
/// `SKIP_S` of each run (the fast transient, before any observer has flagged
/// the vehicle) is left out.
pub(crate) fn hidden_model_speeds(
    mission: &Mission,
    kalman: &SteadyKalman,
    seed: u64,
    runs: u32,
) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dt = mission.model.dt;
    let model = DoubleIntegrator::new(dt);
    let process = Normal::new(0.0, mission.noise.process_std.max(0.0))
        .expect("process_std is validated finite and non-negative");
    let measure = Normal::new(0.0, mission.noise.measurement_std)
        .expect("measurement_std is validated positive");
    let steps = (mission.hidden.task_duration / dt).round().max(1.0) as usize;
    let skip = (SKIP_S / dt).round() as usize;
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
            let mut speeds = Vec::with_capacity(steps.saturating_sub(skip));
            for k in 0..steps {
                let u = hidden_control(
                    &mission.hidden,
                    Vec2::new(est[0], est[1]),
                    Vec2::new(est[2], est[3]),
                    object,
                );
                let w = Vec2::new(process.sample(&mut rng), process.sample(&mut rng));
                x = model.step(&x, &(u + w));
                let y = Vec2::new(
                    x[0] + measure.sample(&mut rng),
                    x[1] + measure.sample(&mut rng),
                );
                est = kalman.correct(&model.step(&est, &u), &y);
                if k >= skip {
                    speeds.push(Vec2::new(est[2], est[3]).norm());
                }
            }
            speeds
        })
        .collect()
}

/// The sign-switch alarms `psi` (eq:Sign_Switch) of one speed sequence.
pub(crate) fn switch_alarms(profile: &HiddenProfile, speeds: &[f64], ell: f64) -> Vec<bool> {
    let mut detector = SignSwitch::new(ell, 0.5);
    let mut out = Vec::with_capacity(speeds.len());
    for w in speeds.windows(2) {
        let psi = detector.update(hidden_velocity_residual(profile, w[1], w[0]));
        if detector.samples() > 1 {
            out.push(psi);
        }
    }
    out
}

/// Simulates `RUNS` hidden-model vehicles ([`hidden_model_speeds`]) and
/// measures the sign-switch rate of their hidden velocity residuals, as an
/// observer would compute them, and the spread of `H_hat` where the
/// decision reads it.
pub(crate) fn calibrate_switch_rate(
    mission: &Mission,
    kalman: &SteadyKalman,
    profile: &HiddenProfile,
) -> SwitchCalibration {
    let seed = mission.signature.calibration_seed;
    let ell = mission.signature.ell;
    let window = mission.signature.window as usize;
    let psi_runs: Vec<Vec<bool>> = hidden_model_speeds(mission, kalman, seed, RUNS)
        .iter()
        .map(|speeds| switch_alarms(profile, speeds, ell))
        .collect();
    let samples: u64 = psi_runs.iter().map(|p| p.len() as u64).sum();
    let switches: u64 = psi_runs.iter().flatten().map(|&p| p as u64).sum();
    let rate = if samples > 0 {
        switches as f64 / samples as f64
    } else {
        0.5
    };
    // The decision reads H_hat after `window` samples of an MRE started at
    // E[H] (eq:MRE_algorithm); its spread there is what the bounds must hold.
    let (mut sum_sq, mut n) = (0.0, 0u64);
    for psis in &psi_runs {
        let mut h = rate;
        for (i, &psi) in psis.iter().enumerate() {
            h += (psi as u8 as f64 - h) / ell;
            if i + 1 >= window {
                sum_sq += (h - rate) * (h - rate);
                n += 1;
            }
        }
    }
    let variance = if n > 1 {
        sum_sq / (n - 1) as f64
    } else {
        crate::detect::sign_switch::paper_switch_variance(ell)
    };
    SwitchCalibration {
        rate,
        variance,
        samples,
        runs: RUNS,
        seed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::DetectorSetup;

    #[test]
    fn calibration_is_deterministic_for_a_seed() {
        let m = Mission::default();
        let a = DetectorSetup::new(&m);
        let b = DetectorSetup::new(&m);
        assert_eq!(a.calibration, b.calibration);
        let c = a.calibration.expect("the default mission calibrates");
        assert!(c.samples > 10_000, "{c:?}");
        assert!(c.rate > 0.2 && c.rate < 0.8, "{c:?}");
    }

    #[test]
    fn a_nominal_hidden_model_follower_stays_inside_its_switch_bounds() {
        // Fresh vehicles (another seed than the calibration's), watched the
        // way an observer watches a suspect: H_hat starts at E[H] and is read
        // after the window. It must sit inside [Psi-, Psi+] at least
        // 1 - 2 alpha of the time.
        let m = Mission::default();
        let setup = DetectorSetup::new(&m);
        let ell = m.signature.ell;
        let window = m.signature.window as usize;
        let (mut inside, mut total) = (0u64, 0u64);
        for speeds in hidden_model_speeds(&m, &setup.kalman, 12345, 60) {
            let mut detector = SignSwitch::new(ell, setup.switch_rate);
            for (i, w) in speeds.windows(2).enumerate() {
                detector.update(hidden_velocity_residual(&setup.profile, w[1], w[0]));
                if i >= window {
                    total += 1;
                    inside += setup.switch_bounds.contains(detector.rate()) as u64;
                }
            }
        }
        let fraction = inside as f64 / total as f64;
        let floor = 1.0 - 2.0 * m.signature.alpha;
        assert!(total > 5_000, "{total}");
        assert!(
            fraction >= floor,
            "inside {fraction:.4} of {total} samples, need {floor}"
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
        for _ in 0..m.signature.window {
            let speed = 0.4 + noise.sample(&mut rng);
            detector.update(hidden_velocity_residual(&setup.profile, speed, prev));
            prev = speed;
        }
        assert!(
            !setup.switch_bounds.contains(detector.rate()),
            "H_hat = {}",
            detector.rate()
        );
    }
}
