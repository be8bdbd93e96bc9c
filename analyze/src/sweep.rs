//! Re-tuning on recorded logs: parameter grids, what each setting measures
//! against ground truth, and the Pareto front of detection delay against
//! false isolations.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::detect::bounds::AlarmBounds;
use crate::observer::RobotId;
use crate::replay::Analysis;
use crate::report::Report;
use crate::setup::DetectorSetup;
use crate::truth::GroundTruth;

/// One `--grid KEY=V1,V2,...` or `--grid KEY=A..B:STEP`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub key: String,
    /// Values as they go into `Mission::set`.
    pub values: Vec<String>,
}

impl Grid {
    /// Parses `KEY=V1,V2,...` or `KEY=A..B:STEP` (inclusive of B, within
    /// rounding).
    pub fn parse(text: &str) -> Result<Grid, String> {
        let (key, spec) = text
            .split_once('=')
            .ok_or_else(|| format!("--grid {text}: expected KEY=V1,V2,... or KEY=A..B:STEP"))?;
        let key = key.trim().to_string();
        if !key.contains('.') {
            return Err(format!(
                "--grid {text}: the key is section.key, e.g. detector.tau"
            ));
        }
        let spec = spec.trim();
        let values: Vec<String> =
            if let Some((range, step)) = spec.split_once(':').filter(|_| spec.contains("..")) {
                let (a, b) = range
                    .split_once("..")
                    .ok_or_else(|| format!("--grid {text}: a range is A..B:STEP"))?;
                let num = |s: &str| {
                    s.trim()
                        .parse::<f64>()
                        .map_err(|_| format!("--grid {text}: `{s}` is not a number"))
                };
                let (a, b, step) = (num(a)?, num(b)?, num(step)?);
                if step.is_nan() || step <= 0.0 || !a.is_finite() || !b.is_finite() || b < a {
                    return Err(format!("--grid {text}: need A <= B and STEP > 0"));
                }
                let n = ((b - a) / step + 1e-9).floor() as usize + 1;
                if n > 10_000 {
                    return Err(format!("--grid {text}: {n} values is too many"));
                }
                let integral = [a, step].iter().all(|v| v.fract() == 0.0);
                (0..n)
                    .map(|i| {
                        let v = a + step * i as f64;
                        if integral {
                            format!("{}", v as i64)
                        } else {
                            format!("{}", (v * 1e12).round() / 1e12)
                        }
                    })
                    .collect()
            } else {
                spec.split(',')
                    .map(|v| v.trim().to_string())
                    .filter(|v| !v.is_empty())
                    .collect()
            };
        if values.is_empty() {
            return Err(format!("--grid {text}: no values"));
        }
        Ok(Grid { key, values })
    }
}

/// The Cartesian product of grids: each setting a list of `key=value`.
pub fn settings(grids: &[Grid]) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for g in grids {
        let mut next = Vec::with_capacity(out.len() * g.values.len());
        for s in &out {
            for v in &g.values {
                let mut t = s.clone();
                t.push((g.key.clone(), v.clone()));
                next.push(t);
            }
        }
        out = next;
    }
    out
}

/// What one setting measured over every log.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Row {
    /// `key=value` per grid.
    pub setting: BTreeMap<String, String>,
    pub logs: usize,
    pub attacked: usize,
    pub detected: usize,
    pub missed: usize,
    pub false_isolations: u64,
    pub honest_pair_hours: f64,
    pub false_isolations_per_pair_hour: f64,
    /// Over attacked robots and logs: first isolation after onset, s.
    pub median_detection_delay_s: Option<f64>,
    pub worst_detection_delay_s: Option<f64>,
    /// On honest pairs: fraction of samples with any alarm rate outside its bounds.
    pub time_outside_bounds: f64,
    /// From a discovery to the first recognition of the discoverer's signature, s (median).
    pub signature_delay_s: Option<f64>,
    /// Mean distance of object estimates to the object, m.
    pub object_error_m: Option<f64>,
    /// Promised false isolations per pair-hour of the bounds in force.
    pub promised_per_pair_hour: f64,
    /// On the Pareto front of (median delay, false isolations per pair-hour).
    pub pareto: bool,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// Combines the reports of one setting over every log (each with ground
/// truth; logs without it count only for false alarms... they have no score
/// and add nothing).
pub fn measure(setting: &[(String, String)], reports: &[Report]) -> Row {
    let mut row = Row {
        setting: setting.iter().cloned().collect(),
        logs: reports.len(),
        ..Row::default()
    };
    let mut delays = Vec::new();
    let mut signature = Vec::new();
    let mut errors = Vec::new();
    let (mut outside_weighted, mut hours) = (0.0, 0.0);
    for r in reports {
        row.promised_per_pair_hour = r.parameters.computed.false_isolations_per_pair_hour;
        let Some(s) = &r.score else { continue };
        row.attacked += s.attacked.len();
        row.detected += s.detected.len();
        row.missed += s.missed.len();
        row.false_isolations += s.false_isolations;
        row.honest_pair_hours += s.honest_pair_hours;
        delays.extend(s.first_detection_delay_s.values().copied());
        // A missed attack is an infinitely late detection.
        delays.extend(std::iter::repeat_n(f64::INFINITY, s.missed.len()));
        let any_outside = s
            .honest_time_outside_bounds
            .values()
            .cloned()
            .fold(0.0, f64::max);
        outside_weighted += any_outside * s.honest_pair_hours;
        hours += s.honest_pair_hours;
        if let Some(e) = s.object_estimate_error_m {
            errors.push(e);
        }
        signature.extend(s.signature_delay_s.values().copied());
    }
    row.false_isolations_per_pair_hour = if row.honest_pair_hours > 0.0 {
        row.false_isolations as f64 / row.honest_pair_hours
    } else {
        0.0
    };
    row.time_outside_bounds = if hours > 0.0 {
        outside_weighted / hours
    } else {
        0.0
    };
    row.worst_detection_delay_s = delays
        .iter()
        .cloned()
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))));
    row.median_detection_delay_s = median(delays);
    row.signature_delay_s = median(signature);
    row.object_error_m =
        (!errors.is_empty()).then(|| errors.iter().sum::<f64>() / errors.len() as f64);
    row
}

/// Marks the rows on the Pareto front of (median detection delay, false
/// isolations per pair-hour), both to be small: a row is on the front when
/// no other row is at least as good in both and better in one. A row with
/// no attack to detect counts its delay as 0.
pub fn mark_pareto(rows: &mut [Row]) {
    let key = |r: &Row| {
        (
            r.median_detection_delay_s.unwrap_or(0.0),
            r.false_isolations_per_pair_hour,
        )
    };
    let keys: Vec<(f64, f64)> = rows.iter().map(key).collect();
    for (i, row) in rows.iter_mut().enumerate() {
        let (d, f) = keys[i];
        row.pareto = !keys
            .iter()
            .enumerate()
            .any(|(j, &(dj, fj))| j != i && dj <= d && fj <= f && (dj < d || fj < f));
    }
}

/// The rows as CSV, one per setting, columns in a fixed order.
pub fn to_csv(rows: &[Row]) -> String {
    let keys: Vec<String> = rows
        .first()
        .map(|r| r.setting.keys().cloned().collect())
        .unwrap_or_default();
    let mut out = String::new();
    let mut header: Vec<String> = keys.clone();
    header.extend(
        [
            "logs",
            "attacked",
            "detected",
            "missed",
            "false_isolations",
            "honest_pair_hours",
            "false_isolations_per_pair_hour",
            "promised_per_pair_hour",
            "median_detection_delay_s",
            "worst_detection_delay_s",
            "time_outside_bounds",
            "signature_delay_s",
            "object_error_m",
            "pareto",
        ]
        .map(String::from),
    );
    out.push_str(&header.join(","));
    out.push('\n');
    let opt = |v: Option<f64>| {
        v.map_or(String::new(), |v| {
            if v.is_finite() {
                format!("{v:.4}")
            } else {
                "inf".into()
            }
        })
    };
    for r in rows {
        let mut cells: Vec<String> = keys.iter().map(|k| r.setting[k].clone()).collect();
        cells.extend([
            r.logs.to_string(),
            r.attacked.to_string(),
            r.detected.to_string(),
            r.missed.to_string(),
            r.false_isolations.to_string(),
            format!("{:.4}", r.honest_pair_hours),
            format!("{:.6}", r.false_isolations_per_pair_hour),
            format!("{:.6}", r.promised_per_pair_hour),
            opt(r.median_detection_delay_s),
            opt(r.worst_detection_delay_s),
            format!("{:.6}", r.time_outside_bounds),
            opt(r.signature_delay_s),
            opt(r.object_error_m),
            r.pareto.to_string(),
        ]);
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

/// Bins of [`RateDistribution`] over `[0, 1]`: an alarm rate is a share of
/// samples, and a bin of 0.001 resolves bounds such as `[0.0145, 0.1742]`.
pub const RATE_BINS: usize = 1000;

/// The bounds one setting put on the alarm rates of one or more logs
/// (eq:bounds, Corollary 2; or the budget bounds, DESIGN.md): logs with the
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
    /// `key=value` per grid, as in [`Row::setting`].
    pub setting: BTreeMap<String, String>,
    /// Counts of `A_hat+` and of `A_hat-` per bin, over the four elements:
    /// bin `k` holds rates in `[k, k + 1) / RATE_BINS` (1 in the last).
    pub plus: Vec<u64>,
    pub minus: Vec<u64>,
    /// Pair samples counted (each gives four rates of each sign).
    pub samples: u64,
    /// Nominal pairs counted, over the logs.
    pub pairs: usize,
    pub bounds: Vec<RateBounds>,
}

impl RateDistribution {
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

    #[test]
    fn grids_parse_lists_and_ranges() {
        let g = Grid::parse("detector.tau=3,4,5").unwrap();
        assert_eq!(g.values, ["3", "4", "5"]);
        let g = Grid::parse("detector.ell=50..100:25").unwrap();
        assert_eq!(g.values, ["50", "75", "100"]);
        let g = Grid::parse("detector.alpha=0.1..0.3:0.1").unwrap();
        assert_eq!(g.values, ["0.1", "0.2", "0.3"]);
        assert!(Grid::parse("tau=3").is_err());
        assert!(Grid::parse("detector.ell=100..50:10").is_err());
    }

    #[test]
    fn settings_are_the_cartesian_product() {
        let grids = [
            Grid::parse("a.x=1,2").unwrap(),
            Grid::parse("b.y=3,4,5").unwrap(),
        ];
        let s = settings(&grids);
        assert_eq!(s.len(), 6);
        assert_eq!(
            s[0],
            [
                ("a.x".to_string(), "1".to_string()),
                ("b.y".to_string(), "3".to_string())
            ]
        );
        assert_eq!(
            s[5],
            [
                ("a.x".to_string(), "2".to_string()),
                ("b.y".to_string(), "5".to_string())
            ]
        );
    }

    #[test]
    fn pareto_front_of_a_hand_made_table() {
        // (median delay, false isolations per pair-hour):
        // A (2, 0.5) front; B (3, 0.1) front; C (3, 0.5) dominated by A and B;
        // D (1, 2.0) front; E (2, 0.5) ties A: neither dominates, both front;
        // F (5, 0.1) dominated by B; G (inf: missed, 0.0) front (nothing has
        // fewer false isolations).
        let table = [
            (Some(2.0), 0.5),
            (Some(3.0), 0.1),
            (Some(3.0), 0.5),
            (Some(1.0), 2.0),
            (Some(2.0), 0.5),
            (Some(5.0), 0.1),
            (Some(f64::INFINITY), 0.0),
        ];
        let mut rows: Vec<Row> = table
            .iter()
            .map(|&(d, f)| Row {
                median_detection_delay_s: d,
                false_isolations_per_pair_hour: f,
                ..Row::default()
            })
            .collect();
        mark_pareto(&mut rows);
        let front: Vec<bool> = rows.iter().map(|r| r.pareto).collect();
        assert_eq!(front, [true, true, false, true, true, false, true]);
    }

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

    #[test]
    fn median_of_even_and_odd_counts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(vec![]), None);
    }
}
