//! The noise levels a log's robots really had, measured from the residuals
//! of its opening (docs/model.md, *Noise levels*).
//!
//! Under the model the residual of an honest vehicle is its filter's
//! correction `K nu` (eq:update_residual_distribution): normal, with standard
//! deviations `k_p sqrt(S)` in position and `k_v sqrt(S)` in velocity. The
//! two spreads fix the two noise levels: their ratio `k_v / k_p` depends only
//! on the ratio of the process to the measurement noise, and at a fixed
//! ratio every spread scales with the measurement noise. So the levels that
//! give the spreads a log shows are found by bisection on the ratio, then by
//! scale, under whichever process model the mission states
//! ([`ProcessModel`]). A fleet that states its noise another way (`Q = q^2
//! I` for `q^2 B B'`) has the same residual law as the levels found, and so
//! the same broadcasts' law: its estimate moves as `A x + B u + K nu`.

use serde::Serialize;

use crate::fit::{assess, OpeningStats};
use crate::mission::{Mission, ProcessModel, DEFAULT_NOISE};
use crate::model::kalman::SteadyKalman;

/// Stated noise fits a log when the spread it predicts is within this
/// factor of the spread measured, in position and in velocity.
pub const NOISE_TOLERANCE: f64 = 1.5;

/// Whether spread ratios `[position, velocity]` are both within
/// [`NOISE_TOLERANCE`] of 1: the two spreads agree.
pub fn spreads_agree(ratio: [f64; 2]) -> bool {
    ratio
        .iter()
        .all(|x| (1.0 / NOISE_TOLERANCE..=NOISE_TOLERANCE).contains(x))
}

/// Noise levels: process (as the process model states it) and measurement.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NoiseLevels {
    /// Process noise standard deviation.
    pub process_std: f64,
    /// Position measurement noise standard deviation, m.
    pub measurement_std: f64,
}

impl NoiseLevels {
    /// `[process, measurement]`.
    pub fn as_array(self) -> [f64; 2] {
        [self.process_std, self.measurement_std]
    }

    fn of([process_std, measurement_std]: [f64; 2]) -> Self {
        NoiseLevels {
            process_std,
            measurement_std,
        }
    }
}

/// The residual spread `[position, velocity]` the steady Kalman filter of
/// these levels predicts (eq:update_residual_distribution).
pub fn theory_spread(dt: f64, model: ProcessModel, [q, r]: [f64; 2]) -> [f64; 2] {
    let sd = SteadyKalman::solve_for(dt, model, q, r).residual_std();
    [sd[0], sd[2]]
}

/// The noise levels under `model` whose residual spread is `[position,
/// velocity]`, and whether they give it exactly: a ratio of the spreads
/// that no level reaches is met as nearly as the model allows. None for a
/// spread that is not positive and finite.
pub fn levels_for_spread(
    dt: f64,
    model: ProcessModel,
    spread: [f64; 2],
) -> Option<(NoiseLevels, bool)> {
    let [sp, sv] = spread;
    if !(sp.is_finite() && sv.is_finite() && sp > 0.0 && sv > 0.0 && dt > 0.0) {
        return None;
    }
    let target = sv / sp;
    // The ratio k_v / k_p grows with process over measurement noise.
    let ratio = |x: f64| {
        let [p, v] = theory_spread(dt, model, [x, 1.0]);
        v / p
    };
    let (mut lo, mut hi) = (-12.0f64, 8.0f64); // log10 of q / r
    let exact = (ratio(10f64.powf(lo))..=ratio(10f64.powf(hi))).contains(&target);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if ratio(10f64.powf(mid)) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let x = 10f64.powf(0.5 * (lo + hi));
    let [p, _] = theory_spread(dt, model, [x, 1.0]);
    let r = sp / p;
    Some((NoiseLevels::of([x * r, r]), exact))
}

/// The residual spread of a log's opening: per pair long enough to judge
/// and whose signs fit the model (fair, independent, alarms at `E[A]`, with
/// `expected_alarms` `E[A+] + E[A-]`; a biased prediction's spread is not
/// the noise's), the robust spread of its position and of its velocity
/// residuals (each axis averaged); the median over those pairs, which the
/// few pairs of an attacked or tasked robot do not move. With the number
/// of pairs; none when no pair fits.
pub fn measured_spread<'a>(
    openings: impl Iterator<Item = &'a OpeningStats>,
    expected_alarms: f64,
) -> Option<([f64; 2], usize)> {
    let (mut p, mut v) = (Vec::new(), Vec::new());
    let fits = |s: &OpeningStats| {
        assess(s, [1.0; 4], expected_alarms).is_some_and(|f| f.misfits.is_empty())
    };
    for s in openings.filter(|s| fits(s)) {
        let pair = [
            0.5 * (s.robust_sd(0) + s.robust_sd(1)),
            0.5 * (s.robust_sd(2) + s.robust_sd(3)),
        ];
        if pair.iter().all(|x| x.is_finite() && *x > 0.0) {
            p.push(pair[0]);
            v.push(pair[1]);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    (!p.is_empty()).then(|| ([median(&mut p), median(&mut v)], p.len()))
}

/// The noise levels of an analysis: stated, measured, and the ones used.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NoiseFit {
    /// How the process noise is stated (`noise.process_model`).
    pub process_model: ProcessModel,
    /// The mission's levels; none where it says `"auto"`.
    pub stated: [Option<f64>; 2],
    /// The residual spread of the opening, `[position m, velocity m/s]`.
    pub residual_std: Option<[f64; 2]>,
    /// Pairs the spread was measured over.
    pub pairs: usize,
    /// The levels that give that spread.
    pub measured: Option<NoiseLevels>,
    /// Whether the measured levels give the spread exactly (see
    /// [`levels_for_spread`]).
    pub measured_exact: bool,
    /// The measured spread over the one the stated levels predict,
    /// `[position, velocity]`, when a level is stated (one left `"auto"`
    /// taken as measured).
    pub stated_spread_ratio: Option<[f64; 2]>,
    /// Whether the stated levels fit the log (within [`NOISE_TOLERANCE`]).
    pub stated_fit: Option<bool>,
    /// The levels the magnitudes were computed with.
    pub used: NoiseLevels,
    /// `stated`, `measured`, or `default` (nothing stated, nothing to measure).
    pub source: &'static str,
}

impl NoiseFit {
    /// The levels to use for `mission`, given the spread measured in the
    /// log's opening: the stated ones when they fit the log (or the mission
    /// says `noise.when_misfit = "stated"`), the measured ones otherwise;
    /// for `"auto"`, the measured ones, or [`DEFAULT_NOISE`] when the log
    /// had nothing to measure.
    pub fn resolve(mission: &Mission, spread: Option<([f64; 2], usize)>) -> NoiseFit {
        let noise = &mission.noise;
        let dt = mission.model.dt;
        let model = noise.process_model;
        let stated = [noise.process_std.value(), noise.measurement_std.value()];
        let measured = spread.and_then(|(s, _)| levels_for_spread(dt, model, s));
        let (residual_std, pairs) = spread.map_or((None, 0), |(s, n)| (Some(s), n));
        // A level left to the log takes the measured one, else the default.
        let filled = |k: usize| {
            stated[k]
                .or(measured.map(|(m, _)| m.as_array()[k]))
                .unwrap_or(DEFAULT_NOISE[k])
        };
        let candidate = [filled(0), filled(1)];
        let any_stated = stated.iter().any(Option::is_some);
        let stated_spread_ratio = residual_std.filter(|_| any_stated).map(|s| {
            let theory = theory_spread(dt, model, candidate);
            [s[0] / theory[0], s[1] / theory[1]]
        });
        let stated_fit = stated_spread_ratio.map(spreads_agree);
        let keep_stated = noise.when_misfit == "stated" || stated_fit != Some(false);
        let (used, source) = match measured {
            Some((m, _)) if !any_stated || !keep_stated => (m, "measured"),
            _ if any_stated => (NoiseLevels::of(candidate), "stated"),
            _ => (NoiseLevels::of(DEFAULT_NOISE), "default"),
        };
        NoiseFit {
            process_model: model,
            stated,
            residual_std,
            pairs,
            measured: measured.map(|(m, _)| m),
            measured_exact: measured.is_some_and(|(_, e)| e),
            stated_spread_ratio,
            stated_fit,
            used,
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_levels_found_give_back_the_spread_in_either_process_model() {
        for model in [ProcessModel::Acceleration, ProcessModel::State] {
            for levels in [[0.02, 0.02], [0.01, 0.02], [0.2, 0.05], [0.003, 0.1]] {
                let spread = theory_spread(0.1, model, levels);
                let (found, exact) = levels_for_spread(0.1, model, spread).unwrap();
                assert!(exact, "{model:?} {levels:?}");
                let again = theory_spread(0.1, model, found.as_array());
                for k in 0..2 {
                    assert!(
                        (again[k] / spread[k] - 1.0).abs() < 1e-6,
                        "{model:?} {levels:?}: {again:?} vs {spread:?}"
                    );
                    assert!(
                        (found.as_array()[k] / levels[k] - 1.0).abs() < 1e-4,
                        "{model:?} {levels:?}: {found:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_fleet_stating_q_per_state_component_has_an_acceleration_equivalent() {
        // q = 0.01 on every state component, 10 Hz: the spread a fleet of
        // that filter shows, met exactly by acceleration-noise levels.
        let spread = theory_spread(0.1, ProcessModel::State, [0.01, 0.02]);
        let (found, exact) = levels_for_spread(0.1, ProcessModel::Acceleration, spread).unwrap();
        assert!(exact, "{found:?}");
        let again = theory_spread(0.1, ProcessModel::Acceleration, found.as_array());
        assert!(
            (again[0] / spread[0] - 1.0).abs() < 1e-6 && (again[1] / spread[1] - 1.0).abs() < 1e-6
        );
        // Read as an acceleration disturbance, the stated 0.01 predicts a
        // far smaller spread: it does not fit, and the measured levels are used.
        let mut m = Mission::default();
        m.set("noise.process_std=0.01").unwrap();
        m.set("noise.measurement_std=0.02").unwrap();
        let fit = NoiseFit::resolve(&m, Some((spread, 30)));
        assert_eq!(fit.stated_fit, Some(false), "{fit:?}");
        assert_eq!(fit.source, "measured");
        assert_eq!(fit.used, found);
        m.set("noise.when_misfit=stated").unwrap();
        let fit = NoiseFit::resolve(&m, Some((spread, 30)));
        assert_eq!((fit.source, fit.used.process_std), ("stated", 0.01));
    }

    #[test]
    fn auto_levels_are_measured_or_the_default_when_nothing_can_be() {
        let m = Mission::default();
        let spread = theory_spread(0.1, ProcessModel::Acceleration, [0.05, 0.03]);
        let fit = NoiseFit::resolve(&m, Some((spread, 12)));
        assert_eq!(fit.source, "measured");
        assert!((fit.used.process_std / 0.05 - 1.0).abs() < 1e-4, "{fit:?}");
        let fit = NoiseFit::resolve(&m, None);
        assert_eq!(
            (fit.source, fit.used.as_array()),
            ("default", DEFAULT_NOISE)
        );
        assert_eq!(fit.stated_fit, None);
    }

    #[test]
    fn stated_levels_that_fit_are_kept() {
        let mut m = Mission::default();
        m.set("noise.process_std=0.02").unwrap();
        m.set("noise.measurement_std=0.02").unwrap();
        let spread = theory_spread(0.1, ProcessModel::Acceleration, [0.022, 0.019]);
        let fit = NoiseFit::resolve(&m, Some((spread, 40)));
        assert_eq!((fit.source, fit.stated_fit), ("stated", Some(true)));
        assert_eq!(fit.used.as_array(), [0.02, 0.02]);
    }
}
