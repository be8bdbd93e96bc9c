//! How right a replay was, against the ground truth a log embeds: attacks
//! detected and missed, false isolations, detection delays, the time honest
//! pairs' alarm rates spent outside their bounds, the signature delay and
//! the object-estimate error.

use std::collections::{BTreeMap, BTreeSet};

use super::{LinkScore, ObjectReport, Score, ScoreDefinitions};
use crate::links::TamperedLink;
use crate::observer::{RobotId, Transition, Verdict};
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

/// The decisions a score counts: the robots' own view, or the forensic
/// view's with the links it found tampered.
pub(super) struct Decisions<'a> {
    pub(super) transitions: &'a [Transition],
    pub(super) monitored: &'a BTreeMap<(RobotId, RobotId), u64>,
    pub(super) outside_bounds: &'a BTreeMap<(RobotId, RobotId), [u64; 8]>,
    /// The forensic view's tampered links; None: the robots' own view.
    pub(super) links: Option<&'a [TamperedLink]>,
}

impl<'a> Decisions<'a> {
    /// The robots' own decisions, as on board.
    pub(super) fn on_board(a: &'a Analysis) -> Self {
        Decisions {
            transitions: &a.transitions,
            monitored: &a.monitored,
            outside_bounds: &a.outside_bounds,
            links: None,
        }
    }
}

/// `sender -> receiver`, as the score names a link.
fn link_name(sender: &str, receiver: &str) -> String {
    format!("{sender}->{receiver}")
}

pub(super) fn score(
    a: &Analysis,
    setup: &DetectorSetup,
    g: &GroundTruth,
    objects: &[ObjectReport],
    truth: &'static str,
    d: &Decisions<'_>,
) -> Score {
    // In the forensic view, an attack on some links only is the links':
    // its sender is honest, and is scored by whether they were found.
    let forensic = d.links.is_some();
    let tampered: BTreeSet<(RobotId, RobotId)> = d
        .links
        .into_iter()
        .flatten()
        .map(|l| (l.sender, l.receiver))
        .collect();
    let per_link = |w: &&crate::truth::AttackWindow| forensic && !w.receivers.is_empty();
    let attacked: BTreeSet<String> = g
        .attacks
        .iter()
        .filter(|w| !per_link(w))
        .map(|w| w.robot.clone())
        .collect();
    let is_attacked = |id: RobotId| attacked.contains(a.robots.name(id));
    let deceived = |t: &Transition| tampered.contains(&(t.subject, t.observer));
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
    for t in d.transitions {
        if is_attacked(t.observer) || deceived(t) {
            // A victim's own view of the others is corrupted; an observer
            // deceived on its link judged what the link made up.
            continue;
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
    let samples: u64 = d
        .monitored
        .iter()
        .filter(|((i, j), _)| !is_attacked(*i) && !is_attacked(*j))
        .map(|(_, n)| *n)
        .sum();
    let honest_pair_hours = samples as f64 * setup.mission.model.dt / 3600.0;
    let mut outside = [0u64; 8];
    for ((i, j), counts) in d.outside_bounds {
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
    let mut first_detection_delay_s: BTreeMap<String, f64> = first_detection_delay_s;
    let links = d.links.map(|links| {
        let found: BTreeMap<(String, String), f64> = links
            .iter()
            .map(|l| {
                let key = (
                    a.robots.name(l.sender).to_string(),
                    a.robots.name(l.receiver).to_string(),
                );
                (key, l.first_s)
            })
            .collect();
        link_score(g, &found, &mut first_detection_delay_s)
    });
    let link_attacked: BTreeSet<String> = g
        .attacks
        .iter()
        .filter(per_link)
        .map(|w| w.robot.clone())
        .collect();
    let all_attacked: BTreeSet<String> = attacked.union(&link_attacked).cloned().collect();
    let detected: Vec<String> = all_attacked
        .iter()
        .filter(|r| first_detection_delay_s.contains_key(*r))
        .cloned()
        .collect();
    let missed = all_attacked
        .iter()
        .filter(|r| !first_detection_delay_s.contains_key(*r))
        .cloned()
        .collect();
    let errors: Vec<f64> = objects.iter().filter_map(|o| o.error_m).collect();
    let mut signature_delay_s = BTreeMap::new();
    for discovery in &g.discoveries {
        let Some(id) = a.robots.get(&discovery.robot) else {
            continue;
        };
        let first = d
            .transitions
            .iter()
            .filter(|t| t.subject == id && t.to == Verdict::Hidden && t.stamp >= discovery.t_s)
            .map(|t| t.stamp)
            .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.min(s))));
        if let Some(first) = first {
            signature_delay_s
                .entry(discovery.robot.clone())
                .or_insert(first - discovery.t_s);
        }
    }
    Score {
        definitions: DEFINITIONS,
        truth,
        view: if forensic { "forensic" } else { "on_board" },
        links,
        link_attacked: link_attacked.into_iter().collect(),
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

/// The ground truth's per-link attacks against the links `found` (with
/// each one's first tampered stamp): a link attack is detected when one of
/// its links is found at or after its onset, its delay the first such.
fn link_score(
    g: &GroundTruth,
    found: &BTreeMap<(String, String), f64>,
    first_detection_delay_s: &mut BTreeMap<String, f64>,
) -> LinkScore {
    let mut expected = BTreeSet::new();
    let mut delay_s = BTreeMap::new();
    for w in g.attacks.iter().filter(|w| !w.receivers.is_empty()) {
        for r in &w.receivers {
            let key = (w.robot.clone(), r.clone());
            if let Some(&first) = found.get(&key).filter(|&&f| f >= w.start_s - 1e-9) {
                let delay = first - w.start_s;
                delay_s.insert(link_name(&w.robot, r), delay);
                let best = first_detection_delay_s
                    .entry(w.robot.clone())
                    .or_insert(delay);
                *best = best.min(delay);
            }
            expected.insert(key);
        }
    }
    let name = |(s, r): &(String, String)| link_name(s, r);
    LinkScore {
        expected: expected.iter().map(name).collect(),
        found: found.keys().map(name).collect(),
        missed: expected
            .iter()
            .filter(|k| !found.contains_key(*k))
            .map(name)
            .collect(),
        extra: found
            .keys()
            .filter(|k| !expected.contains(*k))
            .map(name)
            .collect(),
        delay_s,
    }
}
