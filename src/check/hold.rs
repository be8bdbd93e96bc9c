//! Whether an expectation holds of a log's analysis: each failure as a
//! sentence with its numbers (`robot4 detected 12.3 s after its attack
//! began, allowed 10 s`), read from the report (and the ground truth the
//! log embeds, for `"discovered"` and the objects).

use std::collections::BTreeSet;

use meshwatch_analyze::{GroundTruth, Misfit, Report, RobotVerdict, Score};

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

const NO_FORENSIC: &str = "no forensic view: the log holds no robot's received copies to \
                           compare (the odometry profile)";

/// The links found tampered, against `expected` (`sender->receiver`): each
/// one missed, and each one found beyond them with when it was first
/// tampered.
fn links(report: &Report, expected: &[String]) -> Vec<String> {
    let Some(f) = &report.forensic else {
        return vec![NO_FORENSIC.to_string()];
    };
    let found: Vec<(String, f64)> = f
        .tampered_links
        .iter()
        .map(|l| (format!("{}->{}", l.sender, l.receiver), l.found.first_s))
        .collect();
    let mut out: Vec<String> = expected
        .iter()
        .filter(|e| !found.iter().any(|(n, _)| n == *e))
        .map(|e| format!("{e} not found tampered"))
        .collect();
    out.extend(
        found
            .iter()
            .filter(|(n, _)| !expected.contains(n))
            .map(|(n, t)| format!("{n} found tampered from {} s, and not expected", num(*t))),
    );
    out
}

/// How a robot ends: in the forensic view (what happened) when the report
/// has one, else as the robots saw it; with the observers holding it
/// compromised and how many judged it.
fn ending(report: &Report, robot: &str) -> Option<(RobotVerdict, usize, usize)> {
    let on_board = report.robots.get(robot)?;
    let observers = on_board.observers.len();
    Some(
        match report.forensic.as_ref().and_then(|f| f.robots.get(robot)) {
            Some(f) => (f.verdict, f.compromised_by.len(), observers),
            None => (on_board.verdict, on_board.compromised_by.len(), observers),
        },
    )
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
                Some(s) => compromised(log, &s.attacked),
            },
            Expectation::Compromised(names) => compromised(log, names),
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
            Expectation::ModelFits => misfits(log),
            Expectation::LinksAttacked => match score.and_then(|s| s.links.as_ref()) {
                Some(l) => links(report, &l.expected),
                None if report.forensic.is_none() => vec![NO_FORENSIC.to_string()],
                None => vec![NO_TRUTH.to_string()],
            },
            Expectation::Links(names) => links(report, names),
        }
    }
}

/// Each of `names` that does not end compromised, with what it ends, and,
/// for an attacked robot, whether and when it was detected all the same.
fn compromised(log: &Analysed<'_>, names: &[String]) -> Vec<String> {
    let report = log.report;
    names
        .iter()
        .filter_map(|n| match ending(report, n) {
            None => Some(format!("{n} is not in the log")),
            Some((RobotVerdict::Compromised, ..)) => None,
            Some((RobotVerdict::ModelMisfit, by, of)) => Some(format!(
                "{n} ends model misfit, not compromised{}: the model does not fit it from the \
                 start ({}), so what its observers decided ({by} of {of} compromised) is not an \
                 accusation{}",
                detection(report, n).map_or(String::new(), |d| format!(", though {d}")),
                misfit_numbers(report, n),
                attack_in_opening(log, n)
            )),
            Some((verdict, by, of)) => Some(format!(
                "{n} ends {}, not compromised (compromised by {by} of {of} observers){}",
                verdict.as_str(),
                detection(report, n).map_or(String::new(), |d| format!("; {d}"))
            )),
        })
        .collect()
}

/// When an attacked robot was first detected (`detected 5.3 s after its
/// attack began`), or that it never was; none for a robot the score does
/// not say is attacked.
fn detection(report: &Report, robot: &str) -> Option<String> {
    let s = report.score.as_ref()?;
    if !s.attacked.iter().any(|a| a == robot) {
        return None;
    }
    Some(match s.first_detection_delay_s.get(robot) {
        Some(d) => format!("detected {} s after its attack began", num(*d)),
        None => "never detected after its attack began".to_string(),
    })
}

/// What does not fit of `robot`, as its pairs' openings show it: each kind
/// of misfit with its worst number (`vx alarm rate up to 2.25 × E[A]`), over how
/// many pairs and residuals.
fn misfit_numbers(report: &Report, robot: &str) -> String {
    let pairs: Vec<_> = report
        .model_fit
        .misfit_pairs
        .iter()
        .filter(|p| p.subject == robot)
        .collect();
    // (what, how it is measured, the worst value, whether higher is worse)
    let mut worst: Vec<(String, f64, bool)> = Vec::new();
    let mut note =
        |what: String, v: f64, higher: bool| match worst.iter_mut().find(|(w, _, _)| *w == what) {
            Some((_, x, h)) => *x = if *h { x.max(v) } else { x.min(v) },
            None => worst.push((what, v, higher)),
        };
    for p in &pairs {
        for m in &p.fit.misfits {
            match *m {
                Misfit::AlarmRate {
                    element,
                    alarm_ratio,
                } => note(
                    format!("{element} alarm rate"),
                    alarm_ratio,
                    alarm_ratio >= 1.0,
                ),
                Misfit::BiasedSigns {
                    element,
                    positive_share,
                } => note(
                    format!("{element} positive share"),
                    positive_share,
                    positive_share >= 0.5,
                ),
                Misfit::DependentSigns {
                    element,
                    switch_share,
                } => note(
                    format!("{element} switch share"),
                    switch_share,
                    switch_share >= 0.5,
                ),
            }
        }
    }
    if pairs.is_empty() {
        return "no pair of it is among model_fit.misfit_pairs".to_string();
    }
    let what: Vec<String> = worst
        .iter()
        .map(|(w, v, higher)| {
            let bound = if *higher { "up to" } else { "down to" };
            if w.ends_with("alarm rate") {
                format!("{w} {bound} {v:.2} × E[A]")
            } else {
                format!("{w} {bound} {v:.2}")
            }
        })
        .collect();
    let samples: Vec<u64> = pairs.iter().map(|p| p.fit.samples).collect();
    let (lo, hi) = (
        samples.iter().min().copied().unwrap_or(0),
        samples.iter().max().copied().unwrap_or(0),
    );
    let residuals = if lo == hi {
        format!("{lo}")
    } else {
        format!("{lo} to {hi}")
    };
    format!(
        "{} in the openings of {} of its pairs, {residuals} residuals each",
        what.join(", "),
        pairs.len()
    )
}

/// For a robot whose attack began before its first accusation: that its
/// pairs' openings, which the fit is judged on (their residuals before
/// their first verdict change), hold part of the attack, so the misfit may
/// be the attack's own; empty otherwise.
fn attack_in_opening(log: &Analysed<'_>, robot: &str) -> String {
    let Some(first) = log
        .report
        .robots
        .get(robot)
        .and_then(|r| r.first_isolation_s)
    else {
        return String::new();
    };
    let onset = log.truth.and_then(|t| {
        t.attacks
            .iter()
            .filter(|w| w.robot == robot)
            .map(|w| w.start_s)
            .reduce(f64::min)
    });
    match onset {
        Some(start) if start < first => format!(
            "; its attack began at {} s, before its first accusation at {} s, so the openings \
             the fit is judged on (each pair's residuals before its first verdict change) hold \
             {} s of the attack: the misfit may be the attack's own",
            num(start),
            num(first),
            num(first - start)
        ),
        _ => String::new(),
    }
}

/// Each attacked robot first detected later than `allowed` after its
/// attack began, or never.
fn late(s: &Score, allowed: f64) -> Vec<String> {
    s.attacked
        .iter()
        .chain(&s.link_attacked)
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
        let Some((verdict, _, of)) = ending(report, robot) else {
            continue;
        };
        let isolated = matches!(verdict, RobotVerdict::Suspect | RobotVerdict::Compromised);
        if isolated && !attacked.contains(robot.as_str()) {
            let by = match report.forensic.as_ref().and_then(|f| f.robots.get(robot)) {
                Some(f) => f.isolated_by.len(),
                None => r.observers.values().filter(|v| v.isolated()).count(),
            };
            out.push(format!(
                "{robot} ends {} (isolated by {by} of {of} observers) and is not attacked",
                verdict.as_str(),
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

/// The robots the model does not fit from the start, each with its numbers.
fn misfits(log: &Analysed<'_>) -> Vec<String> {
    let fit = &log.report.model_fit;
    if fit.misfit_robots.is_empty() {
        return Vec::new();
    }
    let each: Vec<String> = fit
        .misfit_robots
        .iter()
        .map(|r| {
            format!(
                "{r}: {}{}",
                misfit_numbers(log.report, r),
                attack_in_opening(log, r)
            )
        })
        .collect();
    vec![format!(
        "the model does not fit {} from the start ({} of {} pairs assessed misfit; \
         model_fit.remedies says what would make it fit): {}",
        fit.misfit_robots.join(", "),
        fit.misfit_pairs.len(),
        fit.pairs_assessed,
        each.join("; ")
    )]
}
