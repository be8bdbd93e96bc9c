//! The forensic report of a replay: per robot a verdict across observers,
//! every transition as an event, object estimates, message accounting, the
//! parameters used, and a score against ground truth when the log has it.
//!
//! The report's types and how it is built are here; its score against
//! ground truth is `score`'s, the text `meshwatch analyze` prints is
//! `summary`'s.

mod forensic;
mod score;
mod summary;
#[cfg(test)]
mod tests;

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use crate::clock::ClockMap;
use crate::fit::{assess, PairFit};
use crate::model::timing::Timing;
use crate::noise::{levels_for_spread, spreads_agree, NoiseFit, NoiseLevels};
use crate::observer::{Evidence, RobotId, Verdict};
use crate::probe::TimingFit;
use crate::replay::{Analysis, MessageUse, Placement};
use crate::setup::{DetectorSetup, SetupSummary};
use crate::truth::GroundTruth;
pub use forensic::{ForensicReport, ForensicRobot, LinkReport};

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
    /// The second view, *what happened* (received profile): every robot
    /// judged on what it received, the tampered links named. `robots` is
    /// the first, *as the robots saw it*.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub forensic: Option<ForensicReport>,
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
    /// Whether the model fits the log: the timing rule, the neighbour sets
    /// inferred, and every pair's opening against the Kalman theory.
    pub model_fit: ModelFitReport,
    /// Each robot's clock on the log's time base.
    pub clocks: ClockMap,
    /// The noise levels: stated, measured from the opening, and used
    /// (absent when no opening was probed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseFit>,
    /// How each robot's odometry was placed in the world frame, when it was
    /// not simply taken as logged (docs/model.md, *Frames*).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<FramesReport>,
    /// What the true poses (motion capture) witnessed of the broadcasts,
    /// when the log has true poses: the attacks they show, scored against
    /// when the log embeds no ground truth.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub witnessed: Option<crate::witness::Witnessed>,
    #[serde(skip_serializing_if = "Option::is_none")]
    /// The score against ground truth: the log's, or else the attacks the
    /// true poses witnessed (`score.truth` says which).
    pub score: Option<Score>,
    /// What the caller found the user could do to get more out of the logs
    /// (for example the `NAME=PATH` form for a robot's own recording).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hints: Vec<String>,
    /// What a reviewer needs to trust the report and reproduce it: every
    /// input's size and SHA-256, the build, the mission as applied. Set by
    /// the caller that read the files (`meshwatch verify` re-runs from it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
}

/// Where a report came from, enough to reproduce it.
#[derive(Clone, Debug, Serialize, serde::Deserialize, PartialEq, Eq)]
pub struct Provenance {
    /// meshwatch's version.
    pub version: String,
    /// The git commit meshwatch was built from, when it was built from a
    /// git checkout.
    pub commit: Option<String>,
    /// Every file read, in the order the readers opened them.
    pub inputs: Vec<InputDigest>,
    /// The mission in force, exactly as applied (the log's embedded
    /// mission, the mission file and every `--set`, layered), as TOML.
    pub mission: String,
    /// The profile asked for (`None`: chosen from the log).
    pub profile_asked: Option<String>,
    /// The directories of .msg files given.
    pub msg_paths: Vec<String>,
}

/// One input file: its size and SHA-256, hashed while it was read.
#[derive(Clone, Debug, Serialize, serde::Deserialize, PartialEq, Eq)]
pub struct InputDigest {
    /// The file, as the reader opened it.
    pub path: String,
    /// What it is to the reader (`mcap`, `sqlite3`, `metadata.yaml`, ...).
    pub role: String,
    /// Its size in bytes.
    pub bytes: u64,
    /// Lower-case hex SHA-256 of its bytes; `None` when it could not be
    /// hashed (`error` says why).
    pub sha256: Option<String>,
    /// Why it has no hash, when it has none.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub error: Option<String>,
}

/// What the report says of one robot at the end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotVerdict {
    /// Most of its observers trust it.
    Trusted,
    /// Most hold it in their `R_i`, undecided.
    Suspect,
    /// Some hold it on the hidden model (a signature).
    Hidden,
    /// Most found it compromised.
    Compromised,
    /// Its residuals did not follow the mission's model from the start:
    /// what its observers decided is not an accusation.
    ModelMisfit,
    /// No observer formed a single residual of it.
    Unobserved,
    /// The forensic view only: its broadcasts were changed on the way to
    /// some receivers ([`ForensicRobot::tampered_to`]); the observers over
    /// the other links trust it.
    LinksTampered,
}

impl RobotVerdict {
    /// The verdict's name in the summary.
    pub fn as_str(self) -> &'static str {
        match self {
            RobotVerdict::Trusted => "trusted",
            RobotVerdict::Suspect => "suspect",
            RobotVerdict::Hidden => "hidden",
            RobotVerdict::Compromised => "compromised",
            RobotVerdict::ModelMisfit => "model misfit",
            RobotVerdict::Unobserved => "unobserved",
            RobotVerdict::LinksTampered => "links tampered",
        }
    }
}

impl From<Verdict> for RobotVerdict {
    fn from(v: Verdict) -> Self {
        match v {
            Verdict::Trusted => RobotVerdict::Trusted,
            Verdict::Suspect => RobotVerdict::Suspect,
            Verdict::Hidden => RobotVerdict::Hidden,
            Verdict::Compromised => RobotVerdict::Compromised,
        }
    }
}

/// One robot across its observers.
#[derive(Clone, Debug, Serialize)]
pub struct RobotReport {
    /// What most of the observers that monitored it (leaving out robots
    /// themselves found compromised) hold at the end; `model_misfit` when
    /// the model did not fit it from the start (see `model_fit`), whatever
    /// its observers decided; `unobserved` when no observer could judge it.
    pub verdict: RobotVerdict,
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
    /// Every time an observer moved it out of trusted, and how that ended.
    pub accusations: Vec<Accusation>,
}

/// One observer holding one robot outside trusted, from when to when.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Accusation {
    /// The accusing observer.
    pub observer: String,
    /// When it moved the robot out of trusted, s.
    pub from_s: f64,
    /// When it was trusted again; None while it never was.
    pub to_s: Option<f64>,
    /// The verdicts it went through, in order (`suspect`, then `hidden` or
    /// `compromised`, ...).
    pub verdicts: Vec<Verdict>,
    /// `cleared` (trusted again), `hidden`, `compromised` or `suspect` (as it
    /// stood at the end).
    pub outcome: &'static str,
    /// The observer was itself found compromised: it saw its teammates
    /// through falsified broadcasts of its own.
    pub by_compromised_observer: bool,
}

/// The model against the log.
#[derive(Clone, Debug, Serialize)]
pub struct ModelFitReport {
    /// The timing rule used, and how it was chosen.
    pub timing: TimingReport,
    /// Odometry profile: per robot, the teammates its control was found to
    /// leave out, from when (absent: every teammate in range throughout).
    pub neighbor_sets: BTreeMap<String, Vec<NeighborSetReport>>,
    /// Robots the model does not fit from the start.
    pub misfit_robots: Vec<String>,
    /// Pairs whose opening was long enough to judge.
    pub pairs_assessed: usize,
    /// Per pair that does not fit: its numbers and what is wrong.
    pub misfit_pairs: Vec<PairFitReport>,
    /// What would make the model fit, for the misfits found.
    pub remedies: Vec<String>,
    /// Robots whose residual spread is unlike the Kalman theory's of the
    /// noise in force (by more than `NOISE_TOLERANCE`): a finding, not a
    /// misfit, since CUSIGN judges signs only.
    pub spread: Vec<SpreadFinding>,
}

/// The world frame and how each robot's odometry was placed in it.
#[derive(Clone, Debug, Serialize)]
pub struct FramesReport {
    /// The world frame of the log's transform tree, when it placed any
    /// robot.
    pub world: Option<String>,
    /// Per robot: by the tree (with the chain), by its `odom_origin`, or as
    /// logged.
    pub robots: BTreeMap<String, Placement>,
}

/// A robot's residual spread against the Kalman theory's.
#[derive(Clone, Debug, Serialize)]
pub struct SpreadFinding {
    /// The robot.
    pub robot: String,
    /// Its robust spread over the theory's, `[position, velocity]`: the
    /// median over the pairs that judged it.
    pub spread_ratio: [f64; 2],
    /// The noise levels that would give that spread
    /// (`noise.process_model` in force).
    pub noise_levels: Option<NoiseLevels>,
}

/// The timing rule of a replay.
#[derive(Clone, Debug, Serialize)]
pub struct TimingReport {
    /// The rule in force.
    pub rule: Timing,
    /// `mission` (set there), `auto` (found in the log's opening) or
    /// `default` (left to the log, which had nothing to find it from).
    pub chosen_by: &'static str,
    /// With `auto`: the probe's numbers for every rule.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit: Option<TimingFit>,
}

/// From when a robot's control was found to leave out some teammates.
#[derive(Clone, Debug, Serialize)]
pub struct NeighborSetReport {
    /// Stamp of the first broadcast of the span, s.
    pub from_s: f64,
    /// The teammates in range its control left out.
    pub excluded: Vec<String>,
}

/// A pair the model does not fit from the start.
#[derive(Clone, Debug, Serialize)]
pub struct PairFitReport {
    /// The observer.
    pub observer: String,
    /// The vehicle observed.
    pub subject: String,
    /// Its numbers, and what is wrong.
    #[serde(flatten)]
    pub fit: PairFit,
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
    /// What the counts below count.
    pub definitions: ScoreDefinitions,
    /// The ground truth scored against: `embedded` (the log's), or
    /// `witnessed` (the attacks the true poses show, [`Report::witnessed`]).
    pub truth: &'static str,
    /// The view counted: `forensic` (the report's `forensic`, in the
    /// received profile) or `on_board` (its `robots`).
    pub view: &'static str,
    /// The robots the ground truth says were attacked, their broadcasts
    /// falsified for every receiver (in the forensic view; in the robots'
    /// own view, every attacked robot).
    pub attacked: Vec<String>,
    /// Forensic view: the robots whose broadcasts were falsified on some
    /// links only. They are honest senders: `links` scores them.
    pub link_attacked: Vec<String>,
    /// Forensic view: the per-link attacks against the links found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub links: Option<LinkScore>,
    /// Attacked robots detected ([`ScoreDefinitions::detection`]; a
    /// per-link attack in the forensic view: one of its links found).
    pub detected: Vec<String>,
    /// Attacked robots no honest observer isolated.
    pub missed: Vec<String>,
    /// False isolations ([`ScoreDefinitions::false_isolation`]).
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

/// The ground truth's per-link attacks against the links found tampered.
#[derive(Clone, Debug, Serialize)]
pub struct LinkScore {
    /// The attacked links, `sender->receiver`.
    pub expected: Vec<String>,
    /// The links found tampered.
    pub found: Vec<String>,
    /// Attacked links not found.
    pub missed: Vec<String>,
    /// Links found that the ground truth does not attack.
    pub extra: Vec<String>,
    /// Per attacked link found: from the attack's onset to its first
    /// tampered broadcast, s.
    pub delay_s: BTreeMap<String, f64>,
}

/// The one definition of detection and of false isolation, used by the
/// score, by `tune`'s rows and by the promise of the bounds.
#[derive(Clone, Debug, Serialize)]
pub struct ScoreDefinitions {
    /// What a detection is.
    pub detection: &'static str,
    /// What a false isolation is.
    pub false_isolation: &'static str,
    /// What the honest pair-hours count.
    pub honest_pair_hours: &'static str,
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
    /// The timing probe's result, when the rule was found in the log.
    pub timing_fit: Option<&'a TimingFit>,
    /// The noise levels the opening measured and the ones used.
    pub noise_fit: Option<&'a NoiseFit>,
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
        let (model_fit, misfit) = model_fit(a, setup, input.timing_fit);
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
            let observed = a.monitored.iter().any(|((_, s), n)| *s == j && *n > 0);
            let verdict = if misfit[j as usize] {
                RobotVerdict::ModelMisfit
            } else if !observed && verdict == &Verdict::Trusted {
                RobotVerdict::Unobserved
            } else {
                RobotVerdict::from(*verdict)
            };
            robots.insert(
                name(j),
                RobotReport {
                    verdict,
                    isolated_by: isolated_by.into_iter().map(name).collect(),
                    first_isolation_s,
                    compromised_by,
                    signature_seen_by: signature_seen_by.into_iter().map(name).collect(),
                    observers,
                    accusations: accusations(a, j, &overall),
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
        let witnessed_truth = a
            .witnessed
            .as_ref()
            .filter(|w| w.note.is_none())
            .map(|w| w.ground_truth(a.robots.names().to_vec()));
        // The score counts what happened: the forensic view where there is
        // one.
        let decisions = match &a.forensic {
            Some(f) => score::Decisions {
                transitions: &f.transitions,
                monitored: &f.monitored,
                outside_bounds: &f.outside_bounds,
                links: Some(&f.links.links),
            },
            None => score::Decisions::on_board(a),
        };
        let score = match (input.truth, &witnessed_truth) {
            (Some(g), _) => Some(score::score(
                a,
                setup,
                g,
                &object_estimates,
                "embedded",
                &decisions,
            )),
            (None, Some(g)) => Some(score::score(
                a,
                setup,
                g,
                &object_estimates,
                "witnessed",
                &decisions,
            )),
            (None, None) => None,
        };
        let on_board: BTreeMap<String, RobotVerdict> =
            robots.iter().map(|(r, v)| (r.clone(), v.verdict)).collect();
        let forensic = a
            .forensic
            .as_ref()
            .map(|f| forensic::build(a, f, &misfit, &on_board));
        Report {
            meshwatch: env!("CARGO_PKG_VERSION"),
            logs: input.logs,
            profile: a.profile.as_str(),
            duration_s: a.end_s,
            robots,
            forensic,
            events,
            object_estimates,
            messages,
            parameters: Parameters {
                mission: setup.mission.clone(),
                computed: setup.summary(),
            },
            fidelity,
            model_fit,
            clocks: a.clocks.clone(),
            noise: input.noise_fit.cloned(),
            frames: frames_report(a),
            witnessed: a.witnessed.clone(),
            score,
            hints: Vec::new(),
            provenance: None,
        }
    }

    /// The model did not fit some robot from the start: the analysis ran,
    /// but its verdicts about those robots are not accusations.
    pub fn has_doubts(&self) -> bool {
        !self.model_fit.misfit_robots.is_empty()
    }

    /// Why no observer judged any teammate, when none did: the log had
    /// nothing the detectors could work on.
    pub fn nothing_judged(&self) -> Option<String> {
        if self
            .robots
            .values()
            .any(|r| r.verdict != RobotVerdict::Unobserved)
        {
            return None;
        }
        let no_residual: u64 = self.messages.no_residual.values().sum();
        Some(match (self.robots.len(), self.profile) {
            (0, _) => "the log names no robot".to_string(),
            (1, _) => format!(
                "{} is the only robot: an observer judges the teammates it hears, and it has none",
                self.robots.keys().next().map_or("", String::as_str)
            ),
            (_, "received") => format!(
                "no observer received a broadcast it could predict ({no_residual} messages gave \
                 no residual: see messages.no_residual)"
            ),
            _ => format!(
                "no robot's odometry overlapped a teammate's in time and range ({no_residual} \
                 messages gave no residual: see messages.no_residual)"
            ),
        })
    }
}

/// Every stretch during which an observer held `j` outside trusted.
fn accusations(a: &Analysis, j: RobotId, overall: &[Verdict]) -> Vec<Accusation> {
    let mut open: BTreeMap<RobotId, Accusation> = BTreeMap::new();
    let mut done = Vec::new();
    for t in a.transitions.iter().filter(|t| t.subject == j) {
        let observer = a.robots.name(t.observer).to_string();
        if t.from == Verdict::Trusted {
            open.insert(
                t.observer,
                Accusation {
                    observer,
                    from_s: t.stamp,
                    to_s: None,
                    verdicts: vec![t.to],
                    outcome: "",
                    by_compromised_observer: overall
                        .get(t.observer as usize)
                        .is_some_and(|v| *v == Verdict::Compromised),
                },
            );
        } else if let Some(acc) = open.get_mut(&t.observer) {
            if t.to == Verdict::Trusted {
                let mut acc = open.remove(&t.observer).expect("looked up above");
                acc.to_s = Some(t.stamp);
                acc.outcome = "cleared";
                done.push(acc);
            } else {
                acc.verdicts.push(t.to);
            }
        }
    }
    for (_, mut acc) in open {
        acc.outcome = acc.verdicts.last().map_or("suspect", |v| v.as_str());
        done.push(acc);
    }
    done.sort_by(|x, y| {
        x.from_s
            .total_cmp(&y.from_s)
            .then_with(|| x.observer.cmp(&y.observer))
    });
    done
}

/// Each pair's opening against the model (crate::fit), the timing rule and
/// the neighbour sets; and, per robot, whether the model fits it: it does
/// not when most of the pairs that judged it do not fit from the start, or
/// when it does not fit half the robots judged or more (then it fits none).
fn model_fit(
    a: &Analysis,
    setup: &DetectorSetup,
    timing_fit: Option<&TimingFit>,
) -> (ModelFitReport, Vec<bool>) {
    let name = |id: RobotId| a.robots.name(id).to_string();
    let sd = setup.kalman.residual_std();
    let expected = setup.expected_plus + setup.expected_minus;
    let n = a.robots.len();
    let mut judged = vec![(0usize, 0usize); n];
    let mut misfit_pairs = Vec::new();
    let mut kinds = BTreeSet::new();
    let mut pairs_assessed = 0;
    let mut spreads: Vec<Vec<[f64; 2]>> = vec![Vec::new(); n];
    for (&(i, j), stats) in &a.openings {
        let Some(fit) = assess(stats, sd, expected) else {
            continue;
        };
        pairs_assessed += 1;
        let ratio =
            |q: usize| 0.5 * (fit.elements[q].spread_ratio + fit.elements[q + 1].spread_ratio);
        spreads[j as usize].push([ratio(0), ratio(2)]);
        let slot = &mut judged[j as usize];
        slot.0 += 1;
        if !fit.misfits.is_empty() {
            slot.1 += 1;
            for m in &fit.misfits {
                kinds.insert(m.kind());
            }
            misfit_pairs.push(PairFitReport {
                observer: name(i),
                subject: name(j),
                fit,
            });
        }
    }
    let mut misfit: Vec<bool> = judged
        .iter()
        .map(|&(assessed, bad)| bad > 0 && 2 * bad >= assessed)
        .collect();
    // A model that fails half the fleet or more is the mission's fault (its
    // gains, period or timing rule are not the fleet's), and what it judged
    // of the others is no more an accusation than of those.
    let judged_robots = judged.iter().filter(|(assessed, _)| *assessed > 0).count();
    let misfit_robots = misfit.iter().filter(|m| **m).count();
    let fleet_wide = misfit_robots > 0 && 2 * misfit_robots >= judged_robots;
    if fleet_wide {
        for (m, (assessed, _)) in misfit.iter_mut().zip(&judged) {
            *m = *assessed > 0;
        }
    }
    let mut remedies = Vec::new();
    let has = |kind: &str| kinds.contains(kind);
    let undecided = timing_fit.is_some_and(|f| !f.decided);
    if has("biased_signs") {
        remedies.push(format!(
            "residual signs lean one way from the start: the prediction does not match the control the robots computed. Check the timing rule (model.timing, in force: {}{}), the gains and period (model.kappa_v, l0_v, kappa_g, gamma_v, dt) and the obstacles (map.obstacles, model.delta_r, kappa_o, l0_o)",
            setup.timing.as_str(),
            if undecided { ", which the log's opening did not settle" } else { "" }
        ));
    }
    if fleet_wide && misfit_robots < judged_robots {
        remedies.push(format!(
            "the model does not fit {misfit_robots} of the {judged_robots} robots judged: a setting of the whole fleet is not the fleet's, so no robot is judged"
        ));
    }
    if has("dependent_signs") {
        remedies.push("consecutive residual signs are not independent: the robots' estimator is not a steady-state Kalman filter of the model (eq:update_residual_distribution), or its period is not model.dt. Check model.dt against the broadcasts' period; `meshwatch calibrate LOG --from S --to S` on a nominal segment measures the switch rate and the noise levels".to_string());
    }
    if has("alarm_rate") {
        remedies.push("CUSIGN's alarm rate is far from E[A] (lem:CUSIGN_exp_AR) while the signs look fair: check detector.tau and that the broadcasts are the robots' filter estimates".to_string());
    }
    let model = setup.mission.noise.process_model;
    let spread = spreads
        .iter_mut()
        .enumerate()
        .filter(|(_, v)| !v.is_empty())
        .filter_map(|(r, v)| {
            let median = |q: usize, v: &mut Vec<[f64; 2]>| {
                v.sort_by(|a, b| a[q].total_cmp(&b[q]));
                v[v.len() / 2][q]
            };
            let ratio = [median(0, v), median(1, v)];
            (!spreads_agree(ratio)).then(|| SpreadFinding {
                robot: name(r as RobotId),
                spread_ratio: ratio,
                noise_levels: levels_for_spread(
                    setup.dynamics.dt,
                    model,
                    [ratio[0] * sd[0], ratio[1] * sd[2]],
                )
                .map(|(l, _)| l),
            })
        })
        .collect();
    let neighbor_sets = a
        .neighbor_spans
        .iter()
        .enumerate()
        .filter(|(_, spans)| !spans.is_empty())
        .map(|(r, spans)| {
            (
                name(r as RobotId),
                spans
                    .iter()
                    .map(|s| NeighborSetReport {
                        from_s: s.from_s,
                        excluded: s.excluded.iter().map(|&x| name(x)).collect(),
                    })
                    .collect(),
            )
        })
        .collect();
    let report = ModelFitReport {
        timing: TimingReport {
            rule: setup.timing,
            chosen_by: if timing_fit.is_some() {
                "auto"
            } else if setup.mission.model.timing.rule().is_none() {
                // Left to the log, which had nothing to find it from.
                "default"
            } else {
                "mission"
            },
            fit: timing_fit.cloned(),
        },
        neighbor_sets,
        misfit_robots: (0..n)
            .filter(|&r| misfit[r])
            .map(|r| name(r as RobotId))
            .collect(),
        pairs_assessed,
        misfit_pairs,
        remedies,
        spread,
    };
    (report, misfit)
}

/// The frames section, when some robot was placed other than as logged.
fn frames_report(a: &Analysis) -> Option<FramesReport> {
    let robots: BTreeMap<String, Placement> = a
        .placements
        .iter()
        .enumerate()
        .filter_map(|(r, p)| Some((a.robots.name(r as RobotId).to_string(), p.clone()?)))
        .collect();
    robots
        .values()
        .any(|p| p.by != "as_logged")
        .then(|| FramesReport {
            world: a.world_frame.clone(),
            robots,
        })
}

fn serde_name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}
