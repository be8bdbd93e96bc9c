//! The report's second view, *what happened*: the forensic observers'
//! verdicts (each robot's control predicted from its own received copies)
//! with the tampered links localised. The report's `robots` stay the first
//! view, *as the robots saw it*, which `fidelity` compares with the robots'
//! own `/<r>/status`.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use super::{overall_verdicts_of, RobotVerdict};
use crate::links::TamperedLink;
use crate::observer::{RobotId, Verdict};
use crate::replay::{Analysis, ForensicAnalysis};

/// What `forensic` in the report says the view is.
const VIEW: &str = "what happened: each robot's control predicted from the copies it received \
                    itself, and the copies of every broadcast compared across its receivers; an \
                    accusation over a link found tampered is the link's, not the sender's";

/// What happened, as the recording shows it.
#[derive(Clone, Debug, Serialize)]
pub struct ForensicReport {
    /// What this view is.
    pub view: &'static str,
    /// Every link whose copies differ from the reference, by sender then
    /// receiver.
    pub tampered_links: Vec<LinkReport>,
    /// Broadcasts that reached two receivers or more, compared.
    pub broadcasts_compared: u64,
    /// Broadcasts whose copies disagree where neither the sender's
    /// odometry nor a majority says which is right: no link is named.
    pub broadcasts_disputed: u64,
    /// Robots whose control was predicted from the observers' copies, as on
    /// board: the log has no `/<r>/received` of theirs.
    pub inputs_from_observer: Vec<String>,
    /// Every robot's forensic verdict.
    pub robots: BTreeMap<String, ForensicRobot>,
    /// Robots whose verdict here differs from the robots' own view.
    pub differs_from_on_board: Vec<String>,
}

/// A tampered link, named.
#[derive(Clone, Debug, Serialize)]
pub struct LinkReport {
    /// The robot whose broadcasts were changed on the way.
    pub sender: String,
    /// The robot that received them changed.
    pub receiver: String,
    /// What was found on it.
    #[serde(flatten)]
    pub found: TamperedLink,
}

/// One robot in the forensic view.
#[derive(Clone, Debug, Serialize)]
pub struct ForensicRobot {
    /// The verdict of the observers over links not tampered with;
    /// `links_tampered` when they trust it and some links were.
    pub verdict: RobotVerdict,
    /// The finding in words.
    pub finding: String,
    /// The receivers its broadcasts reached tampered with.
    pub tampered_to: Vec<String>,
    /// Observers over untampered links that moved it out of trusted.
    pub isolated_by: Vec<String>,
    /// The first such move, s.
    pub first_isolation_s: Option<f64>,
    /// Observers over untampered links holding it compromised at the end.
    pub compromised_by: Vec<String>,
}

/// The links found, as a set of (sender, receiver).
fn tampered_set(f: &ForensicAnalysis) -> BTreeSet<(RobotId, RobotId)> {
    f.links
        .links
        .iter()
        .map(|l| (l.sender, l.receiver))
        .collect()
}

/// The forensic view of `a`; `misfit` and `on_board` per robot id, as the
/// first view has them.
pub(super) fn build(
    a: &Analysis,
    f: &ForensicAnalysis,
    misfit: &[bool],
    on_board: &BTreeMap<String, RobotVerdict>,
) -> ForensicReport {
    let name = |id: RobotId| a.robots.name(id).to_string();
    let tampered = tampered_set(f);
    // An observer deceived on its link from the subject has no vote on it.
    let votes: BTreeMap<(RobotId, RobotId), Verdict> = f
        .final_verdicts
        .iter()
        .filter(|((i, j), _)| !tampered.contains(&(*j, *i)))
        .map(|(&k, &v)| (k, v))
        .collect();
    let n = a.robots.len();
    let overall = overall_verdicts_of(n, &votes);
    let mut robots = BTreeMap::new();
    for (j, verdict) in overall.iter().enumerate() {
        let j = j as RobotId;
        let tampered_to: Vec<String> = tampered
            .iter()
            .filter(|(s, _)| *s == j)
            .map(|(_, r)| name(*r))
            .collect();
        let mut isolated_by = BTreeSet::new();
        let mut first_isolation_s: Option<f64> = None;
        for t in f.transitions.iter().filter(|t| t.subject == j) {
            if tampered.contains(&(j, t.observer)) {
                continue;
            }
            if t.to.isolated() && t.from == Verdict::Trusted {
                isolated_by.insert(t.observer);
                first_isolation_s = Some(first_isolation_s.map_or(t.stamp, |s| s.min(t.stamp)));
            }
        }
        let compromised_by = votes
            .iter()
            .filter(|((_, s), v)| *s == j && **v == Verdict::Compromised)
            .map(|((i, _), _)| name(*i))
            .collect();
        let observed = f.monitored.iter().any(|((_, s), n)| *s == j && *n > 0);
        let verdict = if misfit.get(j as usize).copied().unwrap_or(false) {
            RobotVerdict::ModelMisfit
        } else if *verdict == Verdict::Trusted && !tampered_to.is_empty() {
            RobotVerdict::LinksTampered
        } else if !observed && *verdict == Verdict::Trusted {
            RobotVerdict::Unobserved
        } else {
            RobotVerdict::from(*verdict)
        };
        robots.insert(
            name(j),
            ForensicRobot {
                finding: finding(verdict, &tampered_to),
                verdict,
                tampered_to,
                isolated_by: isolated_by.into_iter().map(name).collect(),
                first_isolation_s,
                compromised_by,
            },
        );
    }
    let differs_from_on_board = robots
        .iter()
        .filter(|(r, v)| on_board.get(*r).is_some_and(|o| *o != v.verdict))
        .map(|(r, _)| r.clone())
        .collect();
    ForensicReport {
        view: VIEW,
        tampered_links: f
            .links
            .links
            .iter()
            .map(|l| LinkReport {
                sender: name(l.sender),
                receiver: name(l.receiver),
                found: l.clone(),
            })
            .collect(),
        broadcasts_compared: f.links.compared,
        broadcasts_disputed: f.links.disputed,
        inputs_from_observer: f.inputs_from_observer.iter().map(|&r| name(r)).collect(),
        robots,
        differs_from_on_board,
    }
}

/// A robot's forensic finding in words.
fn finding(verdict: RobotVerdict, tampered_to: &[String]) -> String {
    let links = (!tampered_to.is_empty())
        .then(|| format!("broadcasts to {} tampered", tampered_to.join(", ")));
    let what = match verdict {
        RobotVerdict::LinksTampered => None,
        RobotVerdict::Compromised => {
            Some("its broadcasts to everyone inconsistent with its motion")
        }
        RobotVerdict::Suspect => Some("suspect: inconsistent, undecided"),
        RobotVerdict::Hidden => Some("on the hidden model: a signature recognised"),
        RobotVerdict::ModelMisfit => Some("the model does not fit it from the start"),
        RobotVerdict::Unobserved => Some("no residual formed"),
        RobotVerdict::Trusted => Some("consistent"),
    };
    match (what, links) {
        (Some(w), Some(l)) => format!("{w}; {l}"),
        (Some(w), None) => w.to_string(),
        (None, Some(l)) => l,
        (None, None) => String::new(),
    }
}
