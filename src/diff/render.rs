//! A diff as text (`meshwatch diff`) and as Markdown tables (`--markdown`):
//! both from one line per change, under the heading of its part.

use std::fmt::Write;

use serde_json::Value;

use super::{Change, ReportDiff, Section, Stretch};
use crate::markdown::{cell, decimals, details, num, Table};

/// One change as both renderings show it.
struct Line {
    heading: &'static str,
    /// The first column's heading in Markdown.
    column: &'static str,
    subject: String,
    old: String,
    new: String,
    /// By how much, or what happened (`added`, `+robot6`); may be empty.
    change: String,
}

/// A Markdown section longer than this is collapsed.
const OPEN_ROWS: usize = 12;

impl ReportDiff {
    /// The diff as `meshwatch diff` prints it: each change on a line under
    /// its part's heading, then how many changes (or that nothing changed).
    pub fn text(&self, old: &str, new: &str) -> String {
        let mut o = String::new();
        for n in &self.notes {
            let _ = writeln!(o, "note: {n}");
        }
        let mut heading = "";
        for l in self.lines() {
            if l.heading != heading {
                heading = l.heading;
                let _ = writeln!(o, "{}:", heading.to_lowercase());
            }
            let _ = write!(o, "  {}: {} -> {}", l.subject, l.old, l.new);
            if !l.change.is_empty() {
                let _ = write!(o, " ({})", l.change);
            }
            o.push('\n');
        }
        let _ = writeln!(o, "{} between {old} and {new}", self.count());
        o
    }

    /// The diff as Markdown for a job summary or a merge-request comment:
    /// a table per part (old, new, change), long ones collapsed.
    pub fn markdown(&self, old: &str, new: &str) -> String {
        let mut o = String::new();
        let _ = writeln!(
            o,
            "## meshwatch diff: {}\n\n`{}` → `{}`\n",
            self.count(),
            cell(old),
            cell(new)
        );
        for n in &self.notes {
            let _ = writeln!(o, "- note: {}", cell(n));
        }
        if !self.notes.is_empty() {
            o.push('\n');
        }
        let lines = self.lines();
        let mut rest = lines.as_slice();
        while let Some(first) = rest.first() {
            let n = rest
                .iter()
                .take_while(|l| l.heading == first.heading)
                .count();
            let (part, after) = rest.split_at(n);
            let mut t = Table::new(&[first.column, "old", "new", "change"]);
            for l in part {
                t.row(&[&l.subject, &l.old, &l.new, &l.change]);
            }
            if n > OPEN_ROWS {
                o.push_str(&details(&format!("{} ({n})", first.heading), &t.render()));
            } else {
                let _ = writeln!(o, "### {}\n", first.heading);
                o.push_str(&t.render());
            }
            rest = after;
        }
        o
    }

    /// `N changes`, or `nothing changed`.
    fn count(&self) -> String {
        match self.changes.len() {
            0 => "nothing changed".to_string(),
            1 => "1 change".to_string(),
            n => format!("{n} changes"),
        }
    }

    fn lines(&self) -> Vec<Line> {
        self.changes.iter().map(line).collect()
    }
}

fn line(c: &Change) -> Line {
    let absent = || "absent".to_string();
    match c {
        Change::Input { name, old, new } => {
            let short = |s: &Option<String>| {
                s.as_ref()
                    .map_or_else(|| "none".to_string(), |s| s.chars().take(12).collect())
            };
            Line {
                heading: "Inputs",
                column: "input",
                subject: format!("{name} (sha256)"),
                old: short(old),
                new: short(new),
                change: String::new(),
            }
        }
        Change::Verdict {
            robot,
            observer,
            old,
            new,
        } => Line {
            heading: "Verdicts",
            column: "robot",
            subject: match observer {
                None => robot.clone(),
                Some(o) => format!("{robot} (held by {o})"),
            },
            old: old.clone().unwrap_or_else(absent),
            new: new.clone().unwrap_or_else(absent),
            change: String::new(),
        },
        Change::SignatureSeen { robot, old, new } => {
            let mut change: Vec<String> = new
                .iter()
                .filter(|n| !old.contains(n))
                .map(|n| format!("+{n}"))
                .collect();
            change.extend(
                old.iter()
                    .filter(|o| !new.contains(o))
                    .map(|o| format!("-{o}")),
            );
            let list = |v: &[String]| {
                if v.is_empty() {
                    "nobody".to_string()
                } else {
                    v.join(", ")
                }
            };
            Line {
                heading: "Signatures seen",
                column: "robot",
                subject: format!("{robot}'s seen by"),
                old: list(old),
                new: list(new),
                change: change.join(" "),
            }
        }
        Change::Accusation {
            robot,
            observer,
            nth,
            old,
            new,
        } => {
            let which = if *nth == 0 {
                String::new()
            } else {
                format!(" (accusation {})", nth + 1)
            };
            let change = match (old, new) {
                (Some(a), Some(b)) => moved(a, b),
                (None, _) => "added".to_string(),
                (_, None) => "removed".to_string(),
            };
            Line {
                heading: "Accusations",
                column: "accusation",
                subject: format!("{robot} by {observer}{which}"),
                old: old.as_ref().map_or_else(|| "none".to_string(), stretch),
                new: new.as_ref().map_or_else(|| "none".to_string(), stretch),
                change,
            }
        }
        Change::DetectionDelay {
            robot,
            observer,
            old,
            new,
        } => {
            let delay = |d: &Option<f64>| d.map_or_else(|| "not detected".to_string(), seconds);
            Line {
                heading: "Detection delays",
                column: "attacked robot",
                subject: match observer {
                    None => format!("{robot} first detected"),
                    Some(o) => format!("{robot} detected by {o}"),
                },
                old: delay(old),
                new: delay(new),
                change: match (old, new) {
                    (Some(a), Some(b)) => format!("{} s", signed(b - a)),
                    _ => String::new(),
                },
            }
        }
        Change::Value {
            section,
            key,
            old,
            new,
        } => {
            let (heading, column) = match section {
                Section::Score => ("Score", "score"),
                Section::ModelFit => ("Model fit", "model_fit"),
                Section::Messages => ("Messages", "messages"),
                Section::Fidelity => ("On-board decisions", "fidelity"),
                Section::Forensic => ("What happened", "forensic"),
                Section::Parameters => ("Parameters", "mission key"),
            };
            let change = match (
                old.as_ref().and_then(Value::as_f64),
                new.as_ref().and_then(Value::as_f64),
            ) {
                (Some(a), Some(b)) => signed(b - a),
                _ => String::new(),
            };
            Line {
                heading,
                column,
                subject: key.clone(),
                old: old.as_ref().map_or_else(absent, value),
                new: new.as_ref().map_or_else(absent, value),
                change,
            }
        }
    }
}

/// How an accusation moved: its start, its end, how it ended.
fn moved(a: &Stretch, b: &Stretch) -> String {
    let mut parts = Vec::new();
    if !super::same_time(Some(a.from_s), Some(b.from_s)) {
        parts.push(format!("moved {} s", signed(b.from_s - a.from_s)));
    }
    match (a.to_s, b.to_s) {
        (Some(x), Some(y)) if !super::same_time(Some(x), Some(y)) => {
            let (by, when) = if y > x {
                (y - x, "later")
            } else {
                (x - y, "earlier")
            };
            parts.push(format!("cleared {} s {when}", significant(by)));
        }
        (Some(_), None) => parts.push("no longer cleared".to_string()),
        (None, Some(_)) => parts.push("now cleared".to_string()),
        _ => {}
    }
    if a.outcome != b.outcome {
        parts.push(format!("ends {}, not {}", b.outcome, a.outcome));
    } else if a.verdicts != b.verdicts {
        parts.push(format!("through {}", b.verdicts.join(" → ")));
    }
    parts.join(", ")
}

/// An accusation as `18.6 s to 65.9 s, cleared` or `from 18.6 s, compromised`.
fn stretch(s: &Stretch) -> String {
    match s.to_s {
        Some(to) => format!("{} to {}, {}", seconds(s.from_s), seconds(to), s.outcome),
        None => format!("from {}, {}", seconds(s.from_s), s.outcome),
    }
}

fn seconds(x: f64) -> String {
    format!("{} s", num(x))
}

/// A difference with its sign: `+0.3`, `-1`.
fn signed(x: f64) -> String {
    let n = significant(x);
    if x > 0.0 && n != "0" {
        format!("+{n}")
    } else {
        n
    }
}

/// `x` to six significant digits, without trailing zeros (`1e-4` stays
/// `0.0001`, `0.30000000000000071` is `0.3`).
fn significant(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return decimals(x, 0);
    }
    let places = 5 - x.abs().log10().floor() as i32;
    if !(0..=15).contains(&places) {
        return format!("{x:e}");
    }
    decimals(x, places as usize)
}

/// A report's value: a string as it is, a number to six significant
/// digits, anything else as compact JSON.
fn value(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Number(n) if n.is_f64() => n.as_f64().map_or_else(|| n.to_string(), significant),
        v => v.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_their_significant_digits() {
        assert_eq!(significant(0.0001), "0.0001");
        assert_eq!(significant(0.300_000_000_000_000_7), "0.3");
        assert_eq!(significant(-1.0), "-1");
        assert_eq!(significant(0.7008026755852843), "0.700803");
        assert_eq!(significant(123456789.0), "1.23456789e8");
        assert_eq!(signed(0.3000000000000007), "+0.3");
    }
}
