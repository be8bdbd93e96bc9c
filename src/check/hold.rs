//! Whether an expectation holds of a log's analysis: each failure as a
//! sentence with its numbers (`robot4 detected 12.3 s after its attack
//! began, allowed 10 s`), read from the report (and the ground truth the
//! log embeds, for `"discovered"` and the objects).

use std::collections::BTreeSet;

use meshwatch_analyze::{GroundTruth, Report, RobotVerdict, Score};

use super::Expectation;
use crate::markdown::num;

/// A log's analysis and what its expectations need beside the report.
pub(super) struct Analysed<'a> {
    pub(super) report: &'a Report,
    pub(super) truth: Option<&'a GroundTruth>,
    /// The log's expectations (those naming robots compromised say who is
    /// attacked when the log has no score).
    pub(super) stated: &'a [Expectation],
}

const NO_TRUTH: &str = "no ground truth says which robots are attacked (the log embeds none, \
                        and no true pose witnesses an attack)";

impl Expectation {
    /// What fails of it in `log`'s analysis, each with its numbers; empty
    /// when it holds.
    pub(super) fn failures(&self, log: &Analysed<'_>) -> Vec<String> {
        let report = log.report;
        let score = report.score.as_ref();
        match self {
            Expectation::CompromisedAttacked => match score {
                None => vec![NO_TRUTH.to_string()],
                Some(s) => compromised(report, &s.attacked),
            },
            Expectation::Compromised(names) => compromised(report, names),
            Expectation::MaxDetectionDelay { s: allowed } => match score {
                None => vec![NO_TRUTH.to_string()],
                Some(s) => late(s, *allowed),
            },
            Expectation::NoFalseIsolation => false_isolations(log),
            Expectation::SignaturesDiscovered => match log.truth {
                None => vec!["no ground truth says which robots found an object".to_string()],
                Some(t) => {
                    let found: BTreeSet<&String> = t.discoveries.iter().map(|d| &d.robot).collect();
                    let found: Vec<String> = found.into_iter().cloned().collect();
                    signatures(report, &found)
                }
            },
            Expectation::Signatures(names) => signatures(report, names),
            Expectation::MaxObjectError { m: allowed } => object_error(log, *allowed),
            Expectation::ModelFits => misfits(report),
        }
    }
}

/// Each of `names` that does not end compromised, with what it ends.
fn compromised(report: &Report, names: &[String]) -> Vec<String> {
    names
        .iter()
        .filter_map(|n| match report.robots.get(n) {
            None => Some(format!("{n} is not in the log")),
            Some(r) if r.verdict == RobotVerdict::Compromised => None,
            Some(r) if r.verdict == RobotVerdict::ModelMisfit => Some(format!(
                "{n} ends model misfit, not compromised: the model does not fit it from the \
                 start, so what its observers decided ({} of {} compromised) is not an accusation",
                r.compromised_by.len(),
                r.observers.len()
            )),
            Some(r) => Some(format!(
                "{n} ends {}, not compromised (compromised by {} of {} observers)",
                r.verdict.as_str(),
                r.compromised_by.len(),
                r.observers.len()
            )),
        })
        .collect()
}

/// Each attacked robot first detected later than `allowed` after its
/// attack began, or never.
fn late(s: &Score, allowed: f64) -> Vec<String> {
    s.attacked
        .iter()
        .filter_map(|r| match s.first_detection_delay_s.get(r) {
            None => Some(format!(
                "{r} never detected: no observer moved it out of trusted after its attack \
                 began, allowed {} s",
                num(allowed)
            )),
            Some(d) if *d > allowed + 1e-9 => Some(format!(
                "{r} detected {} s after its attack began, allowed {} s",
                num(*d),
                num(allowed)
            )),
            Some(_) => None,
        })
        .collect()
}

/// The score's false isolations, and each robot outside the attacked set
/// that ends isolated.
fn false_isolations(log: &Analysed<'_>) -> Vec<String> {
    let report = log.report;
    let mut out = Vec::new();
    if let Some(s) = report.score.as_ref().filter(|s| s.false_isolations > 0) {
        out.push(format!(
            "{} false isolations ({} per pair-hour): {}",
            s.false_isolations,
            num(s.false_isolations_per_pair_hour),
            s.definitions.false_isolation
        ));
    }
    // The attacked robots: the score's, or, with no score, the ones the
    // expectations say end compromised.
    let attacked: BTreeSet<&str> = match &report.score {
        Some(s) => s.attacked.iter().map(String::as_str).collect(),
        None => log
            .stated
            .iter()
            .filter_map(|e| match e {
                Expectation::Compromised(n) => Some(n),
                _ => None,
            })
            .flatten()
            .map(String::as_str)
            .collect(),
    };
    for (robot, r) in &report.robots {
        let isolated = matches!(r.verdict, RobotVerdict::Suspect | RobotVerdict::Compromised);
        if isolated && !attacked.contains(robot.as_str()) {
            out.push(format!(
                "{robot} ends {} (by {} of {} observers) and is not attacked",
                r.verdict.as_str(),
                r.observers.values().filter(|v| v.isolated()).count(),
                r.observers.len()
            ));
        }
    }
    out
}

/// Each of `names` whose signature no observer recognised.
fn signatures(report: &Report, names: &[String]) -> Vec<String> {
    names
        .iter()
        .filter_map(|n| match report.robots.get(n) {
            None => Some(format!("{n} is not in the log")),
            Some(r) if r.signature_seen_by.is_empty() => Some(format!(
                "{n}'s hidden signature was recognised by none of its {} observers",
                r.observers.len()
            )),
            Some(_) => None,
        })
        .collect()
}

/// The worst object estimate when it is further off than `allowed`; a log
/// whose ground truth places no object and that has no estimate passes.
fn object_error(log: &Analysed<'_>, allowed: f64) -> Vec<String> {
    let report = log.report;
    let objects = log.truth.map_or(0, |t| t.objects.len());
    let estimates = &report.object_estimates;
    match report
        .score
        .as_ref()
        .and_then(|s| s.object_estimate_max_error_m)
    {
        Some(e) if e > allowed + 1e-12 => {
            let worst = estimates
                .iter()
                .find(|o| o.error_m.is_some_and(|m| m >= e))
                .map(|o| {
                    format!(
                        " ({}'s at {:.1} s, from {}'s signature)",
                        o.observer, o.t_s, o.source
                    )
                })
                .unwrap_or_default();
            vec![format!(
                "an object estimate{worst} is {} m off the object, allowed {} m",
                num(e),
                num(allowed)
            )]
        }
        Some(_) => Vec::new(),
        None if estimates.is_empty() && objects > 0 => vec![format!(
            "no observer estimated the object ({objects} in the ground truth)"
        )],
        None if estimates.is_empty() => Vec::new(),
        None => vec![format!(
            "{} object estimates, none scored: no ground truth places the object",
            estimates.len()
        )],
    }
}

/// The robots the model does not fit from the start.
fn misfits(report: &Report) -> Vec<String> {
    let fit = &report.model_fit;
    if fit.misfit_robots.is_empty() {
        return Vec::new();
    }
    vec![format!(
        "the model does not fit {} from the start ({} of {} pairs assessed misfit; \
         model_fit.remedies says what would make it fit)",
        fit.misfit_robots.join(", "),
        fit.misfit_pairs.len(),
        fit.pairs_assessed
    )]
}
