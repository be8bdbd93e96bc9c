//! What one setting measured over every log: a [`Row`] of the sweep's
//! table, from the reports of its replays.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::report::Report;

/// What one setting measured over every log.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Row {
    /// `key=value` per grid.
    pub setting: BTreeMap<String, String>,
    /// Logs replayed.
    pub logs: usize,
    /// Logs with ground truth: only these are scored. The columns from
    /// `attacked` to `object_error_m` count nothing else, so a row whose
    /// `scored_logs` is 0 says nothing about detection or false isolations.
    pub scored_logs: usize,
    /// Robots isolated (found compromised by at least one teammate), over
    /// every log, scored or not: what the setting did where nothing says
    /// whether it was right.
    pub isolated: usize,
    /// Attacked robots, over the logs.
    pub attacked: usize,
    /// Attacked robots detected.
    pub detected: usize,
    /// Attacked robots missed.
    pub missed: usize,
    /// False isolations over the scored logs, by the score's definition
    /// (`ScoreDefinitions::false_isolation`): an observer that is not
    /// attacked moves an honest robot that is on no hidden task out of
    /// trusted, or finds one on a hidden task compromised.
    pub false_isolations: u64,
    /// Hours of honest pairs monitored.
    pub honest_pair_hours: f64,
    /// False isolations per pair-hour of honest monitoring.
    pub false_isolations_per_pair_hour: f64,
    /// Over attacked robots and logs: first isolation after onset, s.
    pub median_detection_delay_s: Option<f64>,
    /// The latest first isolation after onset, s (infinite when one was missed).
    pub worst_detection_delay_s: Option<f64>,
    /// On honest pairs: fraction of samples with any alarm rate outside its bounds.
    pub time_outside_bounds: f64,
    /// From a discovery to the first recognition of the discoverer's signature, s (median).
    pub signature_delay_s: Option<f64>,
    /// Mean distance of object estimates to the object, m.
    pub object_error_m: Option<f64>,
    /// Promised false isolations per pair-hour of the bounds in force.
    pub promised_per_pair_hour: f64,
    /// On the Pareto front of (median delay, false isolations per
    /// pair-hour); never for a row with no scored log.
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

/// Combines the reports of one setting over every log. Only logs with
/// ground truth are scored; the others count in `logs` and `isolated` and
/// nowhere else.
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
        row.isolated += r
            .robots
            .values()
            .filter(|v| !v.isolated_by.is_empty())
            .count();
        let Some(s) = &r.score else { continue };
        row.scored_logs += 1;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_even_and_odd_counts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(vec![]), None);
    }
}
