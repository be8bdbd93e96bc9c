//! How right a replay was, against the ground truth a log embeds: attacks
//! detected and missed, false isolations, detection delays, the time honest
//! pairs' alarm rates spent outside their bounds, the signature delay and
//! the object-estimate error.

use std::collections::{BTreeMap, BTreeSet};

use super::{ObjectReport, Score, ScoreDefinitions};
use crate::observer::{RobotId, Verdict};
use crate::replay::Analysis;
use crate::setup::DetectorSetup;
use crate::truth::GroundTruth;

/// The one definition of detection and false isolation (the report states
/// it, `tune`'s rows count it, the bounds promise it).
const DEFINITIONS: ScoreDefinitions = ScoreDefinitions {
    detection: "an observer that is not itself attacked moves an attacked robot out of trusted, at or after the attack's onset",
    false_isolation: "an observer that is not itself attacked moves a robot that is neither attacked nor on a hidden task out of trusted (any move: to suspect, hidden or compromised), or holds a robot on a hidden task compromised",
    honest_pair_hours: "the time pairs of robots that are both not attacked were monitored (residuals times model.dt)",
};

pub(super) fn score(
    a: &Analysis,
    setup: &DetectorSetup,
    g: &GroundTruth,
    objects: &[ObjectReport],
    truth: &'static str,
) -> Score {
    let attacked: BTreeSet<String> = g.attacks.iter().map(|w| w.robot.clone()).collect();
    let is_attacked = |id: RobotId| attacked.contains(a.robots.name(id));
    let onset = |robot: &str| {
        g.attacks
            .iter()
            .filter(|w| w.robot == robot)
            .map(|w| w.start_s)
            .fold(f64::INFINITY, f64::min)
    };
    let tasks = g.task_windows(setup.mission.hidden.task_duration);
    let on_task = |id: RobotId, t: f64| {
        let robot = a.robots.name(id);
        tasks
            .iter()
            .any(|(r, from, to)| r == robot && t >= from - 1e-9 && t <= to + 1e-9)
    };
    let mut delays: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
    let mut false_isolations = 0u64;
    for t in &a.transitions {
        if is_attacked(t.observer) {
            continue; // a victim's own view of the others is corrupted
        }
        let subject = a.robots.name(t.subject);
        let leaves = t.from == Verdict::Trusted && t.to != Verdict::Trusted;
        if is_attacked(t.subject) {
            let start = onset(subject);
            if leaves && t.stamp >= start {
                delays
                    .entry(subject.to_string())
                    .or_default()
                    .entry(a.robots.name(t.observer).to_string())
                    .or_insert(t.stamp - start);
            }
        } else if on_task(t.subject, t.stamp) {
            // Leaving trusted is how its signature is read; missing the
            // signature is the false isolation.
            false_isolations += (t.to == Verdict::Compromised) as u64;
        } else if leaves {
            false_isolations += 1;
        }
    }
    let samples: u64 = a
        .monitored
        .iter()
        .filter(|((i, j), _)| !is_attacked(*i) && !is_attacked(*j))
        .map(|(_, n)| *n)
        .sum();
    let honest_pair_hours = samples as f64 * setup.mission.model.dt / 3600.0;
    let mut outside = [0u64; 8];
    for ((i, j), counts) in &a.outside_bounds {
        if !is_attacked(*i) && !is_attacked(*j) {
            for (o, c) in outside.iter_mut().zip(counts) {
                *o += c;
            }
        }
    }
    let mut honest_time_outside_bounds = BTreeMap::new();
    if samples > 0 {
        for (q, element) in crate::observer::ELEMENTS.iter().enumerate() {
            for (k, sign) in ["+", "-"].iter().enumerate() {
                honest_time_outside_bounds.insert(
                    format!("{element}{sign}"),
                    outside[2 * q + k] as f64 / samples as f64,
                );
            }
        }
    }
    let first_detection_delay_s = delays
        .iter()
        .map(|(r, d)| (r.clone(), d.values().cloned().fold(f64::INFINITY, f64::min)))
        .collect();
    let detected: Vec<String> = attacked
        .iter()
        .filter(|r| delays.contains_key(*r))
        .cloned()
        .collect();
    let missed = attacked
        .iter()
        .filter(|r| !delays.contains_key(*r))
        .cloned()
        .collect();
    let errors: Vec<f64> = objects.iter().filter_map(|o| o.error_m).collect();
    let mut signature_delay_s = BTreeMap::new();
    for d in &g.discoveries {
        let Some(id) = a.robots.get(&d.robot) else {
            continue;
        };
        let first = a
            .transitions
            .iter()
            .filter(|t| t.subject == id && t.to == Verdict::Hidden && t.stamp >= d.t_s)
            .map(|t| t.stamp)
            .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.min(s))));
        if let Some(first) = first {
            signature_delay_s
                .entry(d.robot.clone())
                .or_insert(first - d.t_s);
        }
    }
    Score {
        definitions: DEFINITIONS,
        truth,
        signature_delay_s,
        attacked: attacked.into_iter().collect(),
        detected,
        missed,
        false_isolations,
        false_isolations_per_pair_hour: if honest_pair_hours > 0.0 {
            false_isolations as f64 / honest_pair_hours
        } else {
            0.0
        },
        honest_pair_hours,
        detection_delay_s: delays,
        first_detection_delay_s,
        honest_time_outside_bounds,
        object_estimate_error_m: (!errors.is_empty())
            .then(|| errors.iter().sum::<f64>() / errors.len() as f64),
        object_estimate_max_error_m: errors
            .iter()
            .cloned()
            .fold(None, |m: Option<f64>, e| Some(m.map_or(e, |m| m.max(e)))),
    }
}
