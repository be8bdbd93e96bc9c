//! A mission resolved into the numbers the detectors run on: the Kalman
//! gain, `E[A]`, `theta`, the bounds of Corollary 2, the hidden model's
//! tables and the calibrated switch rate. Computed once per analysis and
//! shared by every observer.

use std::sync::{Arc, Mutex};

use serde::Serialize;

use crate::detect::bounds::{corollary2_bounds, switch_bounds, AlarmBounds};
use crate::detect::chain;
use crate::detect::mre_distribution::MreDistribution;
use crate::detect::sign_switch::{paper_switch_rate, paper_switch_variance};
use crate::mission::{Computed, DetectorParams, Mission};
use crate::model::dynamics::DoubleIntegrator;
use crate::model::hidden::HiddenProfile;
use crate::model::kalman::SteadyKalman;
use crate::model::timing::Timing;
use crate::motion::MotionLimits;
use crate::switch_rate::{at_rest_speed_floor, calibrate_switch_rate, SwitchCalibration};

/// Everything the detectors need, computed from a [`Mission`].
#[derive(Clone, Debug)]
pub struct DetectorSetup {
    /// The mission it was resolved from.
    pub mission: Mission,
    /// The model at the nominal period.
    pub dynamics: DoubleIntegrator,
    /// The noise levels in force, `[process, measurement]`: the mission's,
    /// or the ones measured from the log (`crate::NoiseFit`).
    pub noise: [f64; 2],
    /// The steady-state Kalman filter of every vehicle.
    pub kalman: SteadyKalman,
    /// `E[A+]` (Lemma lem:CUSIGN_exp_AR) at `p+ = 1/2`.
    pub expected_plus: f64,
    /// `E[A-]`.
    pub expected_minus: f64,
    /// `theta` used in the bounds.
    pub theta: f64,
    /// Where `theta` came from: `"renewal"` or `"mission"`.
    pub theta_source: &'static str,
    /// `[Omega-, Omega+]` for `A_hat+` in force (`detector.bounds`).
    pub bounds_plus: AlarmBounds,
    /// `[Omega-, Omega+]` for `A_hat-` in force.
    pub bounds_minus: AlarmBounds,
    /// `"budget"` or `"paper"`.
    pub bounds_source: &'static str,
    /// The paper's bounds (Corollary cor:CUSIGN_bounds), whichever are in force.
    pub paper_bounds: AlarmBounds,
    /// Expected exits of one honest pair from the bounds in force, per
    /// pair-hour, from the exact MRE distribution: what the settings promise.
    pub false_isolations_per_hour: f64,
    /// The same for the paper's bounds.
    pub paper_false_isolations_per_hour: f64,
    /// The hidden model's expected behaviour `h` and `f`.
    pub profile: HiddenProfile,
    /// `E[H]` used.
    pub switch_rate: f64,
    /// `Var[H_hat]` used.
    pub switch_variance: f64,
    /// Where the switch rate came from: `"calibrated"`, `"paper"` or `"mission"`.
    pub switch_source: &'static str,
    /// The calibration run, when one was made.
    pub calibration: Option<SwitchCalibration>,
    /// `[Psi-, Psi+]` (Corollary cor:RoR_bounds).
    pub switch_bounds: AlarmBounds,
    /// Below this mean speed over its window a suspect is at rest, and its
    /// switch rate is noise, not a signature: the 99.9th percentile of what
    /// vehicles holding still broadcast, by simulation (docs/model.md,
    /// *Sign switching and the hidden signature*), m/s.
    pub signature_speed_floor: f64,
    /// How much slower than `h` a signature's speed may decay over its
    /// window, m/s (calibrated; unbounded when the switch rate is not).
    pub decay_margin: f64,
    /// How much farther than `f` allows a signature may travel over its
    /// window, m (calibrated; unbounded when the switch rate is not).
    pub travel_margin: f64,
    /// Which teammate broadcasts a vehicle's control used
    /// (docs/model.md, *Prediction and residual*): the mission's rule, or
    /// the one a replay found in the log when the mission says `auto`
    /// (then [`Timing::SameStep`] until it is found).
    pub timing: Timing,
}

/// The numbers of a [`DetectorSetup`] a report shows.
#[derive(Clone, Debug, Serialize)]
pub struct SetupSummary {
    /// CUSIGN's threshold `tau`.
    pub tau: u32,
    /// The MRE's pseudo-window `ell`.
    pub ell: f64,
    /// The paper's per-sample significance `alpha`.
    pub alpha: f64,
    /// `E[A+]`.
    pub expected_alarm_rate_plus: f64,
    /// `E[A-]`.
    pub expected_alarm_rate_minus: f64,
    /// `theta` used in the paper's bounds.
    pub theta: f64,
    /// `"renewal"` or `"mission"`.
    pub theta_source: &'static str,
    /// `[Omega-, Omega+]` for `A_hat+` in force.
    pub bounds_plus: AlarmBounds,
    /// `[Omega-, Omega+]` for `A_hat-` in force.
    pub bounds_minus: AlarmBounds,
    /// `"budget"` or `"paper"`.
    pub bounds_source: &'static str,
    /// The paper's bounds, whichever are in force.
    pub paper_bounds: AlarmBounds,
    /// Expected exits of an honest pair from the bounds in force, per pair-hour.
    pub false_isolations_per_pair_hour: f64,
    /// The same for the paper's bounds.
    pub paper_false_isolations_per_pair_hour: f64,
    /// Standard deviation of the residual per element, from the Kalman filter.
    pub residual_std: [f64; 4],
    /// The Kalman gain `[k_p, k_v]` of each axis.
    pub kalman_gain: [f64; 2],
    /// `E[H]` used.
    pub switch_rate: f64,
    /// `Var[H_hat]` used.
    pub switch_variance: f64,
    /// `"calibrated"`, `"paper"` or `"mission"`.
    pub switch_source: &'static str,
    /// `[Psi-, Psi+]`.
    pub switch_bounds: AlarmBounds,
    /// The switch rate MRE's pseudo-window.
    pub signature_ell: f64,
    /// Samples a suspect is watched before the signature decision.
    pub signature_window: u32,
    /// The mean speed over a signature window below which a suspect is at
    /// rest and its switch rate is noise, m/s (`motion`).
    pub signature_speed_floor: f64,
    /// How much slower than `h` a follower's speed may decay, m/s; none
    /// when the switch rate is not calibrated (no motion-check margins).
    pub decay_margin: Option<f64>,
    /// How much farther than `f` allows a follower may travel, m; none
    /// when not calibrated.
    pub travel_margin: Option<f64>,
}

impl DetectorSetup {
    /// Resolves a validated mission. Calibration of the switch rate simulates
    /// the hidden model (deterministic for the mission's seed).
    pub fn new(mission: &Mission) -> Self {
        Self::with_noise(mission, mission.noise.levels_or_default())
    }

    /// [`DetectorSetup::new`] with the noise levels `[process, measurement]`
    /// in place of the mission's (measured from the log, `crate::NoiseFit`):
    /// the Kalman theory, the calibrations and the speed floor use them; the
    /// mission is kept as it was stated.
    pub fn with_noise(stated: &Mission, noise: [f64; 2]) -> Self {
        let mut setup = Self::unbounded(stated, noise);
        setup.bound(&mre_distribution(&stated.detector));
        setup
    }

    /// [`DetectorSetup::with_noise`] but for the alarm-rate bounds, which
    /// come from the exact law of the MRE (tens of milliseconds;
    /// [`DetectorSetup::bound`] adds them): what a probe of a log's opening
    /// runs on, since it decides nothing, while that law is computed. Until
    /// then the bounds in force are the paper's, and the exit rates unknown
    /// (NaN).
    pub fn unbounded(stated: &Mission, noise: [f64; 2]) -> Self {
        let mut resolved = stated.clone();
        resolved.noise = stated.noise.with_levels(noise);
        let mission = &resolved;
        let m = mission.model.clone();
        let d = &mission.detector;
        let [process_std, measurement_std] = noise;
        let kalman = SteadyKalman::solve_for(
            m.dt,
            mission.noise.process_model,
            process_std,
            measurement_std,
        );
        let expected_plus = chain::expected_alarm_rate(d.tau, 0.5);
        // Nominal residual signs are fair (eq:binomial_probs).
        let expected_minus = expected_plus;
        let (theta, theta_source) = match d.theta {
            Computed::Value(v) => (v, "mission"),
            Computed::Method(_) => (chain::theta(d.tau, 0.5, d.ell), "renewal"),
        };
        let paper_bounds = corollary2_bounds(expected_plus, theta, d.ell, d.alpha);
        let start = mission.hidden.follow_range.max(m.delta_r) + m.delta_c;
        let profile = HiddenProfile::simulate(&mission.hidden, m.dt, start);
        let s = &mission.signature;
        let needs_calibration = matches!(s.switch_rate, Computed::Method(ref w) if w == "calibrated")
            || matches!(s.switch_variance, Computed::Method(ref w) if w == "calibrated");
        let calibration =
            needs_calibration.then(|| calibrate_switch_rate(mission, &kalman, &profile));
        let (switch_rate, rate_source) = match (&s.switch_rate, &calibration) {
            (Computed::Value(v), _) => (*v, "mission"),
            (Computed::Method(w), Some(c)) if w == "calibrated" => (c.rate, "calibrated"),
            _ => (paper_switch_rate(), "paper"),
        };
        let switch_variance = match (&s.switch_variance, &calibration) {
            (Computed::Value(v), _) => *v,
            (Computed::Method(w), Some(c)) if w == "calibrated" => c.variance,
            _ => paper_switch_variance(s.ell),
        };
        let switch_bounds = switch_bounds(switch_rate, switch_variance, s.alpha);
        let decay_margin = calibration
            .as_ref()
            .map_or(f64::INFINITY, |c| c.decay_margin);
        let travel_margin = calibration
            .as_ref()
            .map_or(f64::INFINITY, |c| c.travel_margin);
        DetectorSetup {
            mission: stated.clone(),
            dynamics: DoubleIntegrator::new(m.dt),
            noise,
            kalman,
            expected_plus,
            expected_minus,
            theta,
            theta_source,
            bounds_plus: paper_bounds,
            bounds_minus: paper_bounds,
            bounds_source: "paper",
            paper_bounds,
            false_isolations_per_hour: f64::NAN,
            paper_false_isolations_per_hour: f64::NAN,
            profile,
            switch_rate,
            switch_variance,
            switch_source: rate_source,
            calibration,
            switch_bounds,
            signature_speed_floor: at_rest_speed_floor(mission, &kalman),
            decay_margin,
            travel_margin,
            timing: mission.model.timing.rule().unwrap_or(Timing::SameStep),
        }
    }

    /// Resolves the alarm-rate bounds in force (`detector.bounds`) and the
    /// exit rates, from `distribution`: the exact law of the MRE under the
    /// mission's `tau` and `ell` ([`mre_distribution`]).
    pub fn bound(&mut self, distribution: &MreDistribution) {
        let d = &self.mission.detector;
        // Exits per sample of one MRE -> exits per pair-hour: every element
        // and sign of a pair is watched (8 MREs). Elements whose signs agree
        // (position and velocity of one axis under a Kalman filter) make this
        // an upper bound.
        let mres_per_pair = 8.0;
        let samples_per_hour = 3600.0 / self.mission.model.dt;
        let per_hour = |per_sample: f64| per_sample * mres_per_pair * samples_per_hour;
        let paper = self.paper_bounds;
        let paper_rate = per_hour(distribution.exit_rate(paper.lower, paper.upper));
        let (bounds_plus, bounds_source, rate) = if d.bounds == "paper" {
            (paper, "paper", paper_rate)
        } else {
            let budget = d.false_isolations_per_hour / (mres_per_pair * samples_per_hour);
            let b = distribution.bounds_for_exit_rate(budget);
            (b.bounds, "budget", per_hour(b.exit_rate))
        };
        self.bounds_plus = bounds_plus;
        // p+ = p- = 1/2: the chain of S- is the mirror of S+'s.
        self.bounds_minus = bounds_plus;
        self.bounds_source = bounds_source;
        self.false_isolations_per_hour = rate;
        self.paper_false_isolations_per_hour = paper_rate;
    }

    /// What a signature's motion is held to ([`crate::Motion`]).
    pub(crate) fn motion_limits(&self) -> MotionLimits {
        MotionLimits {
            speed_floor: self.signature_speed_floor,
            decay_margin: self.decay_margin,
            travel_margin: self.travel_margin,
        }
    }

    /// The numbers a report shows.
    pub fn summary(&self) -> SetupSummary {
        let d = &self.mission.detector;
        SetupSummary {
            tau: d.tau,
            ell: d.ell,
            alpha: d.alpha,
            expected_alarm_rate_plus: self.expected_plus,
            expected_alarm_rate_minus: self.expected_minus,
            theta: self.theta,
            theta_source: self.theta_source,
            bounds_plus: self.bounds_plus,
            bounds_minus: self.bounds_minus,
            bounds_source: self.bounds_source,
            paper_bounds: self.paper_bounds,
            false_isolations_per_pair_hour: self.false_isolations_per_hour,
            paper_false_isolations_per_pair_hour: self.paper_false_isolations_per_hour,
            residual_std: self.kalman.residual_std(),
            kalman_gain: [self.kalman.k_p, self.kalman.k_v],
            switch_rate: self.switch_rate,
            switch_variance: self.switch_variance,
            switch_source: self.switch_source,
            switch_bounds: self.switch_bounds,
            signature_ell: self.mission.signature.ell,
            signature_window: self.mission.signature.window,
            signature_speed_floor: self.signature_speed_floor,
            decay_margin: Some(self.decay_margin).filter(|m| m.is_finite()),
            travel_margin: Some(self.travel_margin).filter(|m| m.is_finite()),
        }
    }
}

/// The exact law of the MRE at `p+ = 1/2` under `detector`'s `tau` and
/// `ell` ([`MreDistribution::new`]), computed once per process for each:
/// it depends on nothing else, and a set-up resolved again (the noise
/// measured from a log, a sweep's settings, the Python package's analyses)
/// would compute it anew. Each is kept for the process's life, about
/// 160 KB at the default grid: a sweep over a hundred `(tau, ell)` holds
/// some 16 MB.
pub fn mre_distribution(detector: &DetectorParams) -> Arc<MreDistribution> {
    type Key = (u32, u64);
    static KNOWN: Mutex<Vec<(Key, Arc<MreDistribution>)>> = Mutex::new(Vec::new());
    let key = (detector.tau, detector.ell.to_bits());
    let known = |k: &Key| {
        let known = KNOWN.lock().unwrap_or_else(|e| e.into_inner());
        known.iter().find(|(x, _)| x == k).map(|(_, d)| d.clone())
    };
    if let Some(d) = known(&key) {
        return d;
    }
    // Computed unlocked: two threads asking at once compute it twice, and
    // the first one kept is the one both go on with.
    let d = Arc::new(MreDistribution::new(detector.tau, 0.5, detector.ell));
    let mut all = KNOWN.lock().unwrap_or_else(|e| e.into_inner());
    match all.iter().find(|(x, _)| *x == key) {
        Some((_, first)) => first.clone(),
        None => {
            all.push((key, d.clone()));
            d
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_bounds_keep_the_promised_false_isolation_budget() {
        let setup = DetectorSetup::new(&Mission::default());
        assert_eq!(setup.bounds_source, "budget");
        assert!(
            setup.false_isolations_per_hour <= 0.01,
            "{}",
            setup.false_isolations_per_hour
        );
        // Wider than the paper's bounds, whose exit rate is far above budget.
        assert!(setup.bounds_plus.lower < setup.paper_bounds.lower);
        assert!(setup.bounds_plus.upper > setup.paper_bounds.upper);
        assert!(
            setup.paper_false_isolations_per_hour > 1.0,
            "{}",
            setup.paper_false_isolations_per_hour
        );
    }

    #[test]
    fn a_set_up_bounded_after_is_the_set_up_resolved_at_once() {
        for bounds in ["budget", "paper"] {
            let mut m = Mission::default();
            m.set(&format!("detector.bounds={bounds}")).unwrap();
            let noise = [0.02, 0.05];
            let mut later = DetectorSetup::unbounded(&m, noise);
            assert!(later.false_isolations_per_hour.is_nan(), "{bounds}");
            later.bound(&mre_distribution(&m.detector));
            let at_once = DetectorSetup::with_noise(&m, noise);
            assert_eq!(format!("{later:?}"), format!("{at_once:?}"), "{bounds}");
        }
    }

    #[test]
    fn the_law_of_the_mre_is_computed_once_for_each_tau_and_ell() {
        let mut m = Mission::default();
        let first = mre_distribution(&m.detector);
        assert!(Arc::ptr_eq(&first, &mre_distribution(&m.detector)));
        m.detector.tau += 1;
        let other = mre_distribution(&m.detector);
        assert!(!Arc::ptr_eq(&first, &other));
        assert_ne!(first.mean(), other.mean());
    }

    #[test]
    fn paper_bounds_follow_corollary_2() {
        let mut m = Mission::default();
        m.set("detector.bounds=paper").unwrap();
        let setup = DetectorSetup::new(&m);
        let e = 1.0 / 12.0;
        let sd = (setup.theta * e * (1.0 - e) / 199.0).sqrt();
        let z = crate::detect::bounds::two_sided_z(1e-4);
        assert!((setup.bounds_plus.upper - (e + z * sd)).abs() < 1e-12);
        assert!((setup.bounds_plus.lower - (e - z * sd)).abs() < 1e-12);
    }
}
