//! The alarm rates of nominal pairs under one setting, binned, with the
//! bounds in force: what the sweep's distribution plots draw.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::detect::bounds::AlarmBounds;
use crate::observer::RobotId;
use crate::replay::Analysis;
use crate::setup::DetectorSetup;
use crate::truth::GroundTruth;

/// Bins of [`RateDistribution`] over `[0, 1]`: an alarm rate is a share of
/// samples, and a bin of 0.001 resolves bounds such as `[0.0145, 0.1742]`.
pub const RATE_BINS: usize = 1000;

/// The bounds one setting put on the alarm rates of one or more logs
/// (cor:CUSIGN_bounds, docs/model.md *Corollary 2 and theta*; or the budget
/// bounds, *Budget bounds*): logs with the
/// same mission share them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RateBounds {
    /// The logs these bounds are those of.
    pub logs: Vec<String>,
    /// `Omega-`, `E[A+]`, `Omega+` for `A_hat+`.
    pub plus: AlarmBounds,
    /// The same for `A_hat-`.
    pub minus: AlarmBounds,
}

/// The empirical distribution of the windowed alarm rates `A_hat` (the MRE,
/// eq:MRE_algorithm) of nominal pairs under one setting, over every log, as
/// counts in [`RATE_BINS`] bins of `[0, 1]`, next to the bounds in force.
///
/// A pair is nominal when neither robot is attacked (the log's ground
/// truth, as in the report's score), or, in a log without ground truth, when
/// no observer ever isolated either of them. A pair's first `3 ell` samples are left out, as in
/// [`crate::replay::WindowStats`]: the MRE starts at `E[A]` and needs that
/// long to forget it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RateDistribution {
    /// `key=value` per grid, as in [`crate::Row::setting`].
    pub setting: BTreeMap<String, String>,
    /// Counts of `A_hat+` and of `A_hat-` per bin, over the four elements:
    /// bin `k` holds rates in `[k, k + 1) / RATE_BINS` (1 in the last).
    pub plus: Vec<u64>,
    /// Counts of `A_hat-` per bin.
    pub minus: Vec<u64>,
    /// Pair samples counted (each gives four rates of each sign).
    pub samples: u64,
    /// Nominal pairs counted, over the logs.
    pub pairs: usize,
    /// The bounds in force, one entry per distinct set over the logs.
    pub bounds: Vec<RateBounds>,
}

impl RateDistribution {
    /// An empty distribution of `setting`.
    pub fn new(setting: &[(String, String)]) -> Self {
        RateDistribution {
            setting: setting.iter().cloned().collect(),
            plus: vec![0; RATE_BINS],
            minus: vec![0; RATE_BINS],
            samples: 0,
            pairs: 0,
            bounds: Vec::new(),
        }
    }

    /// The bin of rate `a`; `None` for NaN.
    pub fn bin(a: f64) -> Option<usize> {
        (!a.is_nan()).then(|| ((a.clamp(0.0, 1.0) * RATE_BINS as f64) as usize).min(RATE_BINS - 1))
    }

    /// Adds the nominal pairs of one log's replay. The replay must have kept
    /// its series (`ReplayOptions::series`); without them nothing is added
    /// but the bounds.
    pub fn add(
        &mut self,
        log: &str,
        analysis: &Analysis,
        setup: &DetectorSetup,
        truth: Option<&GroundTruth>,
    ) {
        let nominal = nominal_robots(analysis, truth);
        let settle = (3.0 * setup.mission.detector.ell) as usize;
        for p in &analysis.series {
            if !nominal[p.observer as usize] || !nominal[p.subject as usize] {
                continue;
            }
            let n = p.t_s.len();
            if n <= settle {
                continue;
            }
            self.pairs += 1;
            self.samples += (n - settle) as u64;
            for (rates, counts) in [(&p.a_plus, &mut self.plus), (&p.a_minus, &mut self.minus)] {
                for series in rates {
                    for &a in &series[settle.min(series.len())..] {
                        if let Some(k) = Self::bin(a) {
                            counts[k] += 1;
                        }
                    }
                }
            }
        }
        let (plus, minus) = (setup.bounds_plus, setup.bounds_minus);
        match self
            .bounds
            .iter_mut()
            .find(|b| b.plus == plus && b.minus == minus)
        {
            Some(b) => b.logs.push(log.to_string()),
            None => self.bounds.push(RateBounds {
                logs: vec![log.to_string()],
                plus,
                minus,
            }),
        }
    }

    /// Adds another part of the same setting (another log's).
    pub fn merge(&mut self, other: RateDistribution) {
        for (a, b) in self.plus.iter_mut().zip(&other.plus) {
            *a += b;
        }
        for (a, b) in self.minus.iter_mut().zip(&other.minus) {
            *a += b;
        }
        self.samples += other.samples;
        self.pairs += other.pairs;
        for b in other.bounds {
            match self
                .bounds
                .iter_mut()
                .find(|m| m.plus == b.plus && m.minus == b.minus)
            {
                Some(m) => m.logs.extend(b.logs),
                None => self.bounds.push(b),
            }
        }
    }

    /// The share of the counted rates (both signs) that lie outside the
    /// bounds of the first log, to the resolution of a bin: a bin counts as
    /// outside when its centre is.
    pub fn share_outside(&self) -> f64 {
        let Some(b) = self.bounds.first() else {
            return 0.0;
        };
        let total: u64 = self.plus.iter().chain(&self.minus).sum();
        if total == 0 {
            return 0.0;
        }
        let centre = |k: usize| (k as f64 + 0.5) / RATE_BINS as f64;
        let outside = |counts: &[u64], bounds: &AlarmBounds| -> u64 {
            counts
                .iter()
                .enumerate()
                .filter(|(k, _)| !bounds.contains(centre(*k)))
                .map(|(_, c)| *c)
                .sum()
        };
        (outside(&self.plus, &b.plus) + outside(&self.minus, &b.minus)) as f64 / total as f64
    }
}

/// Per robot id: whether the robot counts as nominal for
/// [`RateDistribution::add`].
fn nominal_robots(analysis: &Analysis, truth: Option<&GroundTruth>) -> Vec<bool> {
    let robots = &analysis.robots;
    match truth {
        Some(g) => (0..robots.len())
            .map(|id| {
                let name = robots.name(id as RobotId);
                !g.attacks.iter().any(|w| w.robot == name)
            })
            .collect(),
        None => {
            let mut nominal = vec![true; robots.len()];
            for t in analysis.transitions.iter().filter(|t| t.to.isolated()) {
                nominal[t.subject as usize] = false;
            }
            nominal
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A replay's analysis of `names` whose series are `pairs`: (observer,
    /// subject, every alarm rate of the pair at each of `n` samples).
    fn analysis_with_series(
        names: &[&str],
        pairs: &[(RobotId, RobotId, f64)],
        n: usize,
    ) -> Analysis {
        use crate::replay::{PairSeries, Profile, Replay, ReplayOptions, RobotTable};
        let setup = std::sync::Arc::new(DetectorSetup::new(&Default::default()));
        let mut a = Replay::new(
            setup,
            Profile::Received,
            RobotTable::new(names),
            0,
            ReplayOptions::default(),
        )
        .finish();
        a.series = pairs
            .iter()
            .map(|&(observer, subject, rate)| PairSeries {
                observer,
                subject,
                t_s: (0..n).map(|k| k as f64 * 0.1).collect(),
                a_plus: std::array::from_fn(|_| vec![rate; n]),
                a_minus: std::array::from_fn(|_| vec![rate / 2.0; n]),
                ..PairSeries::default()
            })
            .collect();
        a
    }

    #[test]
    fn rates_fall_in_thousandth_bins_clamped_to_the_unit_interval() {
        assert_eq!(RateDistribution::bin(0.0), Some(0));
        assert_eq!(RateDistribution::bin(0.0145), Some(14));
        assert_eq!(RateDistribution::bin(0.9999), Some(RATE_BINS - 1));
        assert_eq!(RateDistribution::bin(1.0), Some(RATE_BINS - 1));
        assert_eq!(RateDistribution::bin(-0.5), Some(0));
        assert_eq!(RateDistribution::bin(f64::NAN), None);
    }

    #[test]
    fn distribution_counts_nominal_pairs_after_the_settling_samples() {
        let setup = DetectorSetup::new(&Default::default());
        let settle = (3.0 * setup.mission.detector.ell) as usize;
        let n = settle + 50;
        // robot2 is attacked: only the pair robot1 -> robot3 is nominal.
        let a = analysis_with_series(
            &["robot1", "robot2", "robot3"],
            &[(0, 2, 0.0705), (0, 1, 0.5), (1, 0, 0.5), (2, 0, 0.2005)],
            n,
        );
        let truth = GroundTruth {
            attacks: vec![crate::truth::AttackWindow {
                robot: "robot2".into(),
                kind: "drift".into(),
                start_s: 0.0,
                end_s: None,
                receivers: Vec::new(),
            }],
            ..GroundTruth::default()
        };
        let mut d = RateDistribution::new(&[("detector.tau".into(), "3".into())]);
        d.add("a.mcap", &a, &setup, Some(&truth));
        assert_eq!(d.pairs, 2, "robot1 -> robot3 and robot3 -> robot1");
        assert_eq!(d.samples, 2 * 50);
        // Four elements per sample, each pair at its own rate.
        assert_eq!(d.plus[70], 4 * 50);
        assert_eq!(d.plus[200], 4 * 50);
        assert_eq!(d.minus[35], 4 * 50);
        assert_eq!(d.minus[100], 4 * 50);
        assert_eq!(d.plus[500], 0, "pairs with robot2 are left out");
        assert_eq!(d.plus.iter().sum::<u64>(), 8 * 50);
        assert_eq!(d.bounds.len(), 1);
        assert_eq!(d.bounds[0].plus, setup.bounds_plus);

        // Without ground truth the attacked robot is not known; a robot no
        // one isolated is nominal, so every pair counts.
        let mut all = RateDistribution::new(&[]);
        all.add("a.mcap", &a, &setup, None);
        assert_eq!(all.pairs, 4);

        // A second log with the same bounds merges into one set of bounds.
        d.merge(all);
        assert_eq!(d.pairs, 6);
        assert_eq!(d.bounds.len(), 1);
        assert_eq!(d.bounds[0].logs, ["a.mcap", "a.mcap"]);
    }

    #[test]
    fn share_outside_counts_the_bins_beyond_the_bounds() {
        let setup = DetectorSetup::new(&Default::default());
        let b = setup.bounds_plus;
        assert!(b.lower > 0.005 && b.upper < 0.5, "{b:?}");
        let mut d = RateDistribution::new(&[]);
        d.bounds.push(RateBounds {
            logs: vec!["a".into()],
            plus: b,
            minus: b,
        });
        d.plus[RateDistribution::bin(b.expected).unwrap()] = 3;
        d.plus[RateDistribution::bin(0.5).unwrap()] = 1;
        d.minus[0] = 0;
        assert!((d.share_outside() - 0.25).abs() < 1e-12);
    }
}
