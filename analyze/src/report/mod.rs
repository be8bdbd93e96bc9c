//! The forensic report of a replay: per robot a verdict across observers,
//! every transition as an event, object estimates, message accounting, the
//! parameters used, and a score against ground truth when the log has it.
//!
//! The report's types and how it is built are here; its score against
//! ground truth is `score`'s, the text `meshwatch analyze` prints is
//! `summary`'s.

mod score;
mod summary;
#[cfg(test)]
mod tests;

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use crate::observer::{Evidence, RobotId, Verdict};
use crate::replay::{Analysis, MessageUse};
use crate::setup::{DetectorSetup, SetupSummary};
use crate::truth::GroundTruth;

/// The JSON report of `meshwatch analyze`.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// meshwatch's version.
    pub meshwatch: &'static str,
    /// The recordings read.
    pub logs: Vec<String>,
    /// The input profile replayed (`received` or `odometry`).
    pub profile: &'static str,
    /// The stamp of the last message, s.
    pub duration_s: f64,
    /// Per robot, across its observers.
    pub robots: BTreeMap<String, RobotReport>,
    /// Every verdict transition.
    pub events: Vec<EventReport>,
    /// The object estimates of recognised signatures.
    pub object_estimates: Vec<ObjectReport>,
    /// What became of the messages read.
    pub messages: MessageReport,
    /// The mission in force and what was computed from it.
    pub parameters: Parameters,
    /// On-board decisions compared with the replay's.
    pub fidelity: Fidelity,
    #[serde(skip_serializing_if = "Option::is_none")]
    /// The score against ground truth, when the log has it.
    pub score: Option<Score>,
}

/// One robot across its observers.
#[derive(Clone, Debug, Serialize)]
pub struct RobotReport {
    /// `trusted`, `suspect`, `hidden` or `compromised`: what most of the
    /// observers that monitored it (leaving out robots themselves found
    /// compromised) hold at the end.
    pub verdict: Verdict,
    /// Observers that ever placed it in their `R_i`.
    pub isolated_by: Vec<String>,
    /// When it was first placed in some `R_i`, s.
    pub first_isolation_s: Option<f64>,
    /// Observers whose final verdict is `compromised`.
    pub compromised_by: Vec<String>,
    /// Observers that recognised its hidden signature.
    pub signature_seen_by: Vec<String>,
    /// Final verdict of every observer that monitored it.
    pub observers: BTreeMap<String, Verdict>,
}

/// One verdict transition of the report.
#[derive(Clone, Debug, Serialize)]
pub struct EventReport {
    /// The stamp of the broadcast that caused it, s.
    pub t_s: f64,
    /// The observing robot.
    pub observer: String,
    /// The robot observed.
    pub subject: String,
    /// The verdict entered: `suspect`, `hidden`, `compromised` or `trusted`.
    pub kind: Verdict,
    /// The verdict left.
    pub from: Verdict,
    /// Why: the alarm rate that left its bounds, the switch rate, ...
    pub evidence: Evidence,
}

/// One object estimate of the report.
#[derive(Clone, Debug, Serialize)]
pub struct ObjectReport {
    /// When the signature was recognised, s.
    pub t_s: f64,
    /// The robot that made the estimate.
    pub observer: String,
    /// The robot whose signature it read.
    pub source: String,
    /// The estimated position x, m.
    pub x: f64,
    /// The estimated position y, m.
    pub y: f64,
    /// Distance to the nearest true object, when the log knows them, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_m: Option<f64>,
}

/// The report's message accounting.
#[derive(Clone, Debug, Serialize)]
pub struct MessageReport {
    /// Messages read from the files.
    pub read: u64,
    /// Used by the replay.
    pub used: u64,
    /// Not used, by reason; `read = used + sum(skipped)`.
    pub skipped: BTreeMap<String, u64>,
    /// Broadcasts that were used but gave no residual, by reason.
    pub no_residual: BTreeMap<String, u64>,
}

/// The mission in force and what was computed from it.
#[derive(Clone, Debug, Serialize)]
pub struct Parameters {
    /// The mission, every key.
    pub mission: crate::mission::Mission,
    /// `E[A]`, `theta`, the bounds and what they promise.
    pub computed: SetupSummary,
}

/// On-board decisions (`/<r>/status`) compared with the replay's.
#[derive(Clone, Debug, Serialize)]
pub struct Fidelity {
    /// On-board status messages compared with the replay.
    pub compared: u64,
    /// Status messages whose `R_i` the replay did not reproduce.
    pub disagreements: u64,
    /// The first disagreements, in full.
    pub first: Vec<DisagreementReport>,
}

/// One on-board decision the replay did not reproduce.
#[derive(Clone, Debug, Serialize)]
pub struct DisagreementReport {
    /// The stamp of the status message, s.
    pub t_s: f64,
    /// The robot that logged it.
    pub robot: String,
    /// `R_i` as the robot logged it.
    pub on_board: Vec<String>,
    /// `R_i` as the replay has it at that time.
    pub replay: Vec<String>,
}

/// How right the replay was, against the log's ground truth.
#[derive(Clone, Debug, Serialize)]
pub struct Score {
    /// The robots the ground truth says were attacked.
    pub attacked: Vec<String>,
    /// Attacked robots an honest observer isolated after the attack began.
    pub detected: Vec<String>,
    /// Attacked robots no honest observer isolated.
    pub missed: Vec<String>,
    /// Honest robots moved to `compromised` by honest observers.
    pub false_isolations: u64,
    /// The same per pair-hour of honest monitoring.
    pub false_isolations_per_pair_hour: f64,
    /// Hours of honest pairs monitored.
    pub honest_pair_hours: f64,
    /// Per attacked robot, per honest observer: seconds from the attack's
    /// onset to its isolation.
    pub detection_delay_s: BTreeMap<String, BTreeMap<String, f64>>,
    /// Per attacked robot: the first isolation by anyone.
    pub first_detection_delay_s: BTreeMap<String, f64>,
    /// On honest pairs: the fraction of samples each alarm rate spent outside
    /// its bounds, by element and sign (`px+`, `px-`, ...), and for any of them.
    pub honest_time_outside_bounds: BTreeMap<String, f64>,
    /// Per discoverer: from its discovery to the first recognition of its
    /// signature by anyone, s.
    pub signature_delay_s: BTreeMap<String, f64>,
    /// Mean distance of the object estimates to the object, m.
    pub object_estimate_error_m: Option<f64>,
    /// Largest distance of an object estimate to the object, m.
    pub object_estimate_max_error_m: Option<f64>,
}

/// The inputs of a report beyond the analysis.
pub struct ReportInput<'a> {
    /// The recordings read, as the report names them.
    pub logs: Vec<String>,
    /// Messages read from them.
    pub read: u64,
    /// Messages the reader could not decode or that are outside the schema.
    pub unread: &'a MessageUse,
    /// The log's ground truth, when it has one.
    pub truth: Option<&'a GroundTruth>,
}

/// Per robot, the verdict across observers (see [`RobotReport::verdict`]).
pub fn overall_verdicts(a: &Analysis) -> Vec<Verdict> {
    overall_verdicts_of(a.robots.len(), &a.final_verdicts)
}

/// The same rule over any pair verdicts (observer, subject) of `n` robots,
/// e.g. those in force at one instant of a log.
pub fn overall_verdicts_of(
    n: usize,
    verdicts: &BTreeMap<(RobotId, RobotId), Verdict>,
) -> Vec<Verdict> {
    let mut excluded = vec![false; n];
    let mut result = vec![Verdict::Trusted; n];
    for _ in 0..=n {
        let mut next = vec![Verdict::Trusted; n];
        for (j, v) in next.iter_mut().enumerate() {
            let votes: Vec<Verdict> = verdicts
                .iter()
                .filter(|((i, s), _)| *s as usize == j && !excluded[*i as usize])
                .map(|(_, v)| *v)
                .collect();
            let half = votes.len() as f64 / 2.0;
            let count =
                |f: &dyn Fn(Verdict) -> bool| votes.iter().filter(|v| f(**v)).count() as f64;
            *v = if count(&|v| v == Verdict::Compromised) > half {
                Verdict::Compromised
            } else if count(&|v| v.isolated()) > half {
                Verdict::Suspect
            } else if count(&|v| v == Verdict::Hidden) > 0.0 {
                Verdict::Hidden
            } else {
                Verdict::Trusted
            };
        }
        let next_excluded: Vec<bool> = next.iter().map(|v| *v == Verdict::Compromised).collect();
        let stable = next_excluded == excluded;
        result = next;
        excluded = next_excluded;
        if stable {
            break;
        }
    }
    result
}

impl Report {
    /// The report of analysis `a`, replayed under `setup`.
    pub fn build(a: &Analysis, setup: &DetectorSetup, input: ReportInput<'_>) -> Report {
        let name = |id: RobotId| a.robots.name(id).to_string();
        let overall = overall_verdicts(a);
        let mut robots = BTreeMap::new();
        for (j, verdict) in overall.iter().enumerate() {
            let j = j as RobotId;
            let mut isolated_by = BTreeSet::new();
            let mut signature_seen_by = BTreeSet::new();
            let mut first_isolation_s: Option<f64> = None;
            for t in a.transitions.iter().filter(|t| t.subject == j) {
                if t.to.isolated() && t.from == Verdict::Trusted {
                    isolated_by.insert(t.observer);
                    first_isolation_s = Some(first_isolation_s.map_or(t.stamp, |f| f.min(t.stamp)));
                }
                if t.to == Verdict::Hidden {
                    signature_seen_by.insert(t.observer);
                }
            }
            let observers: BTreeMap<String, Verdict> = a
                .final_verdicts
                .iter()
                .filter(|((_, s), _)| *s == j)
                .map(|((i, _), v)| (name(*i), *v))
                .collect();
            let compromised_by = observers
                .iter()
                .filter(|(_, v)| **v == Verdict::Compromised)
                .map(|(o, _)| o.clone())
                .collect();
            robots.insert(
                name(j),
                RobotReport {
                    verdict: *verdict,
                    isolated_by: isolated_by.into_iter().map(name).collect(),
                    first_isolation_s,
                    compromised_by,
                    signature_seen_by: signature_seen_by.into_iter().map(name).collect(),
                    observers,
                },
            );
        }
        let events = a
            .transitions
            .iter()
            .map(|t| EventReport {
                t_s: t.stamp,
                observer: name(t.observer),
                subject: name(t.subject),
                kind: t.to,
                from: t.from,
                evidence: t.evidence.clone(),
            })
            .collect();
        let objects: Vec<[f64; 2]> = input
            .truth
            .map(|g| g.objects.iter().map(|o| o.position).collect())
            .unwrap_or_default();
        let nearest = |x: f64, y: f64| {
            objects
                .iter()
                .map(|o| ((o[0] - x).powi(2) + (o[1] - y).powi(2)).sqrt())
                .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))))
        };
        let object_estimates: Vec<ObjectReport> = a
            .object_estimates
            .iter()
            .map(|o| ObjectReport {
                t_s: o.t_s,
                observer: name(o.observer),
                source: name(o.source),
                x: o.x,
                y: o.y,
                error_m: nearest(o.x, o.y),
            })
            .collect();
        // The text of each reason is made here, where the report is written;
        // two reasons with the same text are one entry.
        let mut skipped = BTreeMap::new();
        for (k, v) in input.unread.skipped.iter().chain(&a.messages.skipped) {
            *skipped.entry(k.to_string()).or_default() += v;
        }
        let messages = MessageReport {
            read: input.read,
            used: a.messages.used,
            skipped,
            no_residual: a
                .no_residual
                .iter()
                .map(|(k, v)| (serde_name(k), *v))
                .collect(),
        };
        let fidelity = Fidelity {
            compared: a.status_compared,
            disagreements: a.disagreements.len() as u64,
            first: a
                .disagreements
                .iter()
                .take(20)
                .map(|d| DisagreementReport {
                    t_s: d.t_s,
                    robot: name(d.robot),
                    on_board: d.on_board.iter().map(|r| name(*r)).collect(),
                    replay: d.replay.iter().map(|r| name(*r)).collect(),
                })
                .collect(),
        };
        let score = input
            .truth
            .map(|g| score::score(a, setup, g, &object_estimates));
        Report {
            meshwatch: env!("CARGO_PKG_VERSION"),
            logs: input.logs,
            profile: a.profile.as_str(),
            duration_s: a.end_s,
            robots,
            events,
            object_estimates,
            messages,
            parameters: Parameters {
                mission: setup.mission.clone(),
                computed: setup.summary(),
            },
            fidelity,
            score,
        }
    }
}

fn serde_name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}
