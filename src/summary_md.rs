//! The summary `meshwatch analyze` prints, as Markdown tables for a job
//! summary (`--summary-md`): the run, robots and verdicts, accusations, the
//! score, the messages. Made from the report alone, like the printed one.

use std::fmt::Write;

use meshwatch_analyze::Report;

use crate::markdown::{cell, details, natural_order, num, Table};

/// The report's summary as Markdown, under a `##` heading of `title` (the
/// recording's name).
pub fn summary_markdown(report: &Report, title: &str) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "## meshwatch: {}\n", cell(title));
    o.push_str(&run_table(report).render());
    if let Some(why) = report.nothing_judged() {
        let _ = writeln!(o, "**No pair judged:** {}\n", cell(&why));
    }
    let fit = &report.model_fit;
    if !fit.misfit_robots.is_empty() {
        let _ = writeln!(
            o,
            "**Model misfit:** {} (the model does not fit them from the start; what their \
             observers decided is not an accusation)\n",
            cell(&fit.misfit_robots.join(", "))
        );
        for r in &fit.remedies {
            let _ = writeln!(o, "- to make it fit: {}", cell(r));
        }
        if !fit.remedies.is_empty() {
            o.push('\n');
        }
    }
    for h in &report.hints {
        let _ = writeln!(o, "- hint: {}", cell(h));
    }
    if !report.hints.is_empty() {
        o.push('\n');
    }
    o.push_str("### Robots\n\n");
    o.push_str(&robots_table(report).render());
    let accusations = accusations_table(report);
    if !accusations.is_empty() {
        let n: usize = report.robots.values().map(|r| r.accusations.len()).sum();
        o.push_str(&details(
            &format!("Accusations ({n})"),
            &accusations.render(),
        ));
    }
    if let Some(score) = score_table(report) {
        o.push_str("### Score\n\n");
        o.push_str(&score.render());
    }
    o.push_str("### Messages\n\n");
    o.push_str(&messages_table(report).render());
    o
}

/// The run: robots, duration, profile, timing, the detector's numbers.
fn run_table(report: &Report) -> Table {
    let p = &report.parameters.computed;
    let mut t = Table::new(&["run", ""]);
    t.row(&["robots", &report.robots.len().to_string()]);
    t.row(&["duration", &format!("{} s", num(report.duration_s))]);
    t.row(&["profile", report.profile]);
    t.row(&[
        "timing",
        &format!(
            "{} ({})",
            report.model_fit.timing.rule.as_str(),
            report.model_fit.timing.chosen_by
        ),
    ]);
    t.row(&[
        "CUSIGN",
        &format!(
            "tau {}, ell {}, bounds [{:.4}, {:.4}] ({}), {:.3} false isolations per pair-hour expected",
            p.tau,
            num(p.ell),
            p.bounds_plus.lower,
            p.bounds_plus.upper,
            p.bounds_source,
            p.false_isolations_per_pair_hour
        ),
    ]);
    if report.fidelity.compared > 0 {
        t.row(&[
            "on-board decisions",
            &format!(
                "{} status messages compared, {} disagreements",
                report.fidelity.compared, report.fidelity.disagreements
            ),
        ]);
    }
    t
}

fn robots_table(report: &Report) -> Table {
    let names: Vec<&String> = report.robots.keys().collect();
    let mut t = Table::new(&[
        "robot",
        "verdict",
        "first isolated (s)",
        "accusations",
        "compromised by",
        "signature seen by",
    ]);
    for n in natural_order(&names) {
        let r = &report.robots[&n];
        let cleared = r.accusations.iter().filter(|a| a.to_s.is_some()).count();
        let accusations = match (r.accusations.len(), cleared) {
            (0, _) => String::new(),
            (n, 0) => n.to_string(),
            (n, c) => format!("{n} ({c} cleared)"),
        };
        t.row(&[
            n.as_str(),
            r.verdict.as_str(),
            &r.first_isolation_s.map_or(String::new(), time),
            &accusations,
            &natural_order(&r.compromised_by).join(", "),
            &natural_order(&r.signature_seen_by).join(", "),
        ]);
    }
    t
}

fn accusations_table(report: &Report) -> Table {
    let names: Vec<&String> = report.robots.keys().collect();
    let mut t = Table::new(&[
        "robot", "observer", "from (s)", "to (s)", "verdicts", "outcome",
    ]);
    for n in natural_order(&names) {
        for a in &report.robots[&n].accusations {
            let verdicts: Vec<&str> = a.verdicts.iter().map(|v| v.as_str()).collect();
            let observer = if a.by_compromised_observer {
                format!("{} (itself compromised)", a.observer)
            } else {
                a.observer.clone()
            };
            t.row(&[
                n.as_str(),
                &observer,
                &time(a.from_s),
                &a.to_s.map_or(String::new(), time),
                &verdicts.join(" → "),
                a.outcome,
            ]);
        }
    }
    t
}

fn score_table(report: &Report) -> Option<Table> {
    let s = report.score.as_ref()?;
    let list = |v: &[String]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join(", ")
        }
    };
    let mut t = Table::new(&["score", ""]);
    t.row(&["ground truth", s.truth]);
    t.row(&["attacked", &list(&s.attacked)]);
    t.row(&["detected", &list(&s.detected)]);
    t.row(&["missed", &list(&s.missed)]);
    t.row(&[
        "false isolations",
        &format!(
            "{} ({:.3} per pair-hour)",
            s.false_isolations, s.false_isolations_per_pair_hour
        ),
    ]);
    for (robot, d) in &s.first_detection_delay_s {
        t.row(&[
            format!("{robot} first isolated"),
            format!("{} s after its attack began", time(*d)),
        ]);
    }
    for (robot, d) in &s.signature_delay_s {
        t.row(&[
            format!("{robot}'s signature recognised"),
            format!("{} s after its discovery", time(*d)),
        ]);
    }
    if let (Some(mean), Some(max)) = (s.object_estimate_error_m, s.object_estimate_max_error_m) {
        t.row(&[
            "object estimate error",
            &format!("{} m on average, {} m at worst", num(mean), num(max)),
        ]);
    }
    Some(t)
}

/// A time as the printed summary gives it: to the tenth of a second (the
/// control period's resolution).
fn time(t_s: f64) -> String {
    format!("{t_s:.1}")
}

fn messages_table(report: &Report) -> Table {
    let m = &report.messages;
    let mut t = Table::new(&["messages", "count"]);
    t.row(&["read", &m.read.to_string()]);
    t.row(&["used", &m.used.to_string()]);
    let skipped: u64 = m.skipped.values().sum();
    t.row(&["skipped", &skipped.to_string()]);
    for (reason, n) in &m.skipped {
        // A warning loses no message: it has no count.
        let n = if *n == 0 {
            "-".to_string()
        } else {
            n.to_string()
        };
        t.row(&[format!("skipped: {reason}"), n]);
    }
    for (reason, n) in m.no_residual.iter().filter(|(_, n)| **n > 0) {
        t.row(&[format!("no residual: {reason}"), n.to_string()]);
    }
    t
}
