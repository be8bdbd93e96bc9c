//! `meshwatch diff`: what changed between two reports of the same logs
//! (another mission, another version of meshwatch): robots' verdicts, as
//! a whole and per observer; who recognised whose signature; accusations
//! added, removed or moved; detection delays; the score; the model fit;
//! the accounting of messages; the on-board decisions the replay disagrees
//! with; the mission's parameters; and the inputs, by their SHA-256.
//!
//! The reports are read as JSON values, not as this version's `Report`:
//! either may come from another version, and a field one of them lacks is
//! compared as absent. What always differs between two runs of the same
//! input is left out: the paths the inputs were given as, and which build
//! wrote each report (told as a note, not a change).

mod render;

use std::collections::{BTreeMap, BTreeSet};

use anyhow::{bail, Result};
use serde_json::Value;

use crate::markdown::natural_order;

/// Two times within this are the same time, s (the reports' times are
/// multiples of the control period, give or take rounding).
const SAME_TIME_S: f64 = 1e-6;

/// What changed between two reports.
#[derive(Clone, Debug, Default)]
pub struct ReportDiff {
    /// What is worth knowing but is no change (the builds that wrote them).
    pub notes: Vec<String>,
    /// Every change, in the order printed.
    pub changes: Vec<Change>,
}

/// One change from the old report to the new one. `None` is absent: a
/// robot, an accusation or a delay only one report has.
#[derive(Clone, Debug, PartialEq)]
pub enum Change {
    /// An input file's content (its SHA-256), by position.
    Input {
        /// Its file name (the new report's, when both have it).
        name: String,
        /// The old SHA-256.
        old: Option<String>,
        /// The new SHA-256.
        new: Option<String>,
    },
    /// A robot's verdict: the report's across observers (`observer` None),
    /// or one observer's final verdict of it.
    Verdict {
        /// The robot judged.
        robot: String,
        /// The observer, or None for the robot's verdict across observers.
        observer: Option<String>,
        /// The old verdict.
        old: Option<String>,
        /// The new verdict.
        new: Option<String>,
    },
    /// Who recognised a robot's hidden signature.
    SignatureSeen {
        /// The robot whose signature it is.
        robot: String,
        /// The observers that recognised it, in natural order.
        old: Vec<String>,
        /// The observers that recognise it now.
        new: Vec<String>,
    },
    /// An observer's `nth` accusation of a robot (in order of time).
    Accusation {
        /// The robot accused.
        robot: String,
        /// The accusing observer.
        observer: String,
        /// Which of its accusations of the robot, from 0.
        nth: usize,
        /// The old stretch.
        old: Option<Stretch>,
        /// The new stretch.
        new: Option<Stretch>,
    },
    /// A detection delay of an attacked robot: its first (`observer` None)
    /// or one observer's. None: not detected.
    DetectionDelay {
        /// The attacked robot.
        robot: String,
        /// The observer, or None for the first detection by anyone.
        observer: Option<String>,
        /// The old delay, s.
        old: Option<f64>,
        /// The new delay, s.
        new: Option<f64>,
    },
    /// Any other value of the report, by its dotted key.
    Value {
        /// The part of the report.
        section: Section,
        /// The key within it (`detector.tau`, `false_isolations`).
        key: String,
        /// The old value.
        old: Option<Value>,
        /// The new value.
        new: Option<Value>,
    },
}

/// The parts of a report whose values [`Change::Value`] compares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Section {
    /// `score`: attacked, detected, missed, false isolations, signature
    /// delays, object-estimate errors.
    Score,
    /// `model_fit`: the timing rule, the robots the model does not fit.
    ModelFit,
    /// `messages`: read, used, skipped and unused by reason.
    Messages,
    /// `fidelity`: the on-board decisions compared with the replay.
    Fidelity,
    /// `forensic`: what happened (each robot's forensic verdict, the
    /// tampered links and when they were first found).
    Forensic,
    /// `parameters.mission`: the mission in force.
    Parameters,
}

/// One accusation: an observer holding a robot outside trusted.
#[derive(Clone, Debug, PartialEq)]
pub struct Stretch {
    /// From when, s.
    pub from_s: f64,
    /// Until it was trusted again, s; None while it never was.
    pub to_s: Option<f64>,
    /// The verdicts it went through.
    pub verdicts: Vec<String>,
    /// How it ended (`cleared`, or the verdict it was left in).
    pub outcome: String,
}

impl ReportDiff {
    /// The changes from `old` to `new`, two reports `meshwatch analyze
    /// --report` wrote. An error when either is not such a report.
    pub fn between(old: &Value, new: &Value) -> Result<ReportDiff> {
        for (which, r) in [("the old report", old), ("the new report", new)] {
            if !r.get("robots").is_some_and(Value::is_object) {
                bail!("{which} is not a meshwatch report: it has no \"robots\" object");
            }
        }
        let mut d = ReportDiff::default();
        d.provenance(old, new);
        d.verdicts(old, new);
        d.signatures(old, new);
        d.accusations(old, new);
        d.delays(old, new);
        let score = |r: &Value| {
            let mut s = r.get("score").cloned().unwrap_or(Value::Null);
            if let Some(o) = s.as_object_mut() {
                // Told per robot above, or measures of tuning, not outcomes.
                for k in [
                    "definitions",
                    "detection_delay_s",
                    "first_detection_delay_s",
                    "honest_pair_hours",
                    "honest_time_outside_bounds",
                ] {
                    o.remove(k);
                }
            }
            s
        };
        d.values(Section::Score, &score(old), &score(new));
        let fit = |r: &Value| {
            let f = &r["model_fit"];
            serde_json::json!({
                "timing": f["timing"]["rule"],
                "misfit_robots": f["misfit_robots"],
            })
        };
        d.values(Section::ModelFit, &fit(old), &fit(new));
        d.values(Section::Messages, &old["messages"], &new["messages"]);
        let fidelity = |r: &Value| {
            let f = &r["fidelity"];
            serde_json::json!({"compared": f["compared"], "disagreements": f["disagreements"]})
        };
        d.values(Section::Fidelity, &fidelity(old), &fidelity(new));
        d.values(Section::Forensic, &forensic(old), &forensic(new));
        d.values(
            Section::Parameters,
            &old["parameters"]["mission"],
            &new["parameters"]["mission"],
        );
        Ok(d)
    }

    /// Nothing changed.
    pub fn is_empty(&self) -> bool {
        self.changes.is_empty()
    }

    /// The inputs' contents, by SHA-256; the builds as a note.
    fn provenance(&mut self, old: &Value, new: &Value) {
        let inputs = |r: &Value| -> Option<Vec<(String, Option<String>)>> {
            let list = r.get("provenance")?.get("inputs")?.as_array()?;
            Some(
                list.iter()
                    .map(|i| {
                        let path = i["path"].as_str().unwrap_or("");
                        let name = std::path::Path::new(path)
                            .file_name()
                            .map_or(path.to_string(), |n| n.to_string_lossy().into_owned());
                        (name, i["sha256"].as_str().map(str::to_string))
                    })
                    .collect(),
            )
        };
        match (inputs(old), inputs(new)) {
            (Some(o), Some(n)) => {
                for k in 0..o.len().max(n.len()) {
                    let (oi, ni) = (o.get(k), n.get(k));
                    let (os, ns) = (oi.and_then(|i| i.1.clone()), ni.and_then(|i| i.1.clone()));
                    if os != ns || oi.is_none() != ni.is_none() {
                        let name = ni.or(oi).map_or(String::new(), |i| i.0.clone());
                        self.changes.push(Change::Input {
                            name,
                            old: os,
                            new: ns,
                        });
                    }
                }
            }
            (o, n) => {
                for (which, has) in [("old", o.is_some()), ("new", n.is_some())] {
                    if !has {
                        self.notes.push(format!(
                            "the {which} report names no inputs (no provenance): the inputs are not compared"
                        ));
                    }
                }
            }
        }
        let build = |r: &Value| {
            let p = &r["provenance"];
            let version = p["version"]
                .as_str()
                .or(r["meshwatch"].as_str())
                .unwrap_or("?");
            match p["commit"].as_str() {
                Some(c) => format!("{version} ({})", c.chars().take(12).collect::<String>()),
                None => version.to_string(),
            }
        };
        let (ob, nb) = (build(old), build(new));
        if ob != nb {
            self.notes.push(format!(
                "the old report is meshwatch {ob}'s, the new {nb}'s"
            ));
        }
    }

    /// Every robot's verdict, and every observer's of it.
    fn verdicts(&mut self, old: &Value, new: &Value) {
        for robot in robots(old, new) {
            let (o, n) = (&old["robots"][&robot], &new["robots"][&robot]);
            let text = |v: &Value| v.as_str().map(str::to_string);
            let (ov, nv) = (text(&o["verdict"]), text(&n["verdict"]));
            if ov != nv {
                self.changes.push(Change::Verdict {
                    robot: robot.clone(),
                    observer: None,
                    old: ov,
                    new: nv,
                });
            }
            for observer in natural_order(&union_keys(&o["observers"], &n["observers"])) {
                let (ov, nv) = (
                    text(&o["observers"][&observer]),
                    text(&n["observers"][&observer]),
                );
                if ov != nv {
                    self.changes.push(Change::Verdict {
                        robot: robot.clone(),
                        observer: Some(observer),
                        old: ov,
                        new: nv,
                    });
                }
            }
        }
    }

    /// Who recognised each robot's signature.
    fn signatures(&mut self, old: &Value, new: &Value) {
        for robot in robots(old, new) {
            let seen = |r: &Value| -> BTreeSet<String> {
                r["robots"][&robot]["signature_seen_by"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|v| v.as_str().map(str::to_string))
                    .collect()
            };
            let (o, n) = (seen(old), seen(new));
            if o != n {
                let (o, n): (Vec<String>, Vec<String>) =
                    (o.into_iter().collect(), n.into_iter().collect());
                self.changes.push(Change::SignatureSeen {
                    robot,
                    old: natural_order(&o),
                    new: natural_order(&n),
                });
            }
        }
    }

    /// Every accusation, matched by robot, observer and order.
    fn accusations(&mut self, old: &Value, new: &Value) {
        for robot in robots(old, new) {
            let (o, n) = (
                stretches(&old["robots"][&robot]),
                stretches(&new["robots"][&robot]),
            );
            let observers: Vec<&String> = o.keys().chain(n.keys()).collect();
            for observer in natural_order(&observers) {
                let none = Vec::new();
                let (os, ns) = (
                    o.get(&observer).unwrap_or(&none),
                    n.get(&observer).unwrap_or(&none),
                );
                for nth in 0..os.len().max(ns.len()) {
                    let (a, b) = (os.get(nth), ns.get(nth));
                    let same = match (a, b) {
                        (Some(a), Some(b)) => a.same_as(b),
                        _ => false,
                    };
                    if !same {
                        self.changes.push(Change::Accusation {
                            robot: robot.clone(),
                            observer: observer.clone(),
                            nth,
                            old: a.cloned(),
                            new: b.cloned(),
                        });
                    }
                }
            }
        }
    }

    /// Detection delays: each attacked robot's first, then each observer's.
    fn delays(&mut self, old: &Value, new: &Value) {
        let first = |r: &Value| numbers(&r["score"]["first_detection_delay_s"]);
        let (of, nf) = (first(old), first(new));
        let by = |r: &Value| -> BTreeMap<String, BTreeMap<String, f64>> {
            r["score"]["detection_delay_s"]
                .as_object()
                .into_iter()
                .flatten()
                .map(|(robot, d)| (robot.clone(), numbers(d)))
                .collect()
        };
        let (ob, nb) = (by(old), by(new));
        let attacked: Vec<&String> = of
            .keys()
            .chain(nf.keys())
            .chain(ob.keys())
            .chain(nb.keys())
            .collect();
        let empty = BTreeMap::new();
        for robot in natural_order(&attacked) {
            let mut push = |observer: Option<String>, o: Option<f64>, n: Option<f64>| {
                if !same_time(o, n) {
                    self.changes.push(Change::DetectionDelay {
                        robot: robot.clone(),
                        observer,
                        old: o,
                        new: n,
                    });
                }
            };
            push(None, of.get(&robot).copied(), nf.get(&robot).copied());
            let (o, n) = (
                ob.get(&robot).unwrap_or(&empty),
                nb.get(&robot).unwrap_or(&empty),
            );
            let observers: Vec<&String> = o.keys().chain(n.keys()).collect();
            for observer in natural_order(&observers) {
                let (a, b) = (o.get(&observer).copied(), n.get(&observer).copied());
                push(Some(observer), a, b);
            }
        }
    }

    /// Every leaf of `old` and `new` (by dotted key) that differs.
    fn values(&mut self, section: Section, old: &Value, new: &Value) {
        let (mut o, mut n) = (BTreeMap::new(), BTreeMap::new());
        flatten("", old, &mut o);
        flatten("", new, &mut n);
        let keys: BTreeSet<&String> = o.keys().chain(n.keys()).collect();
        for key in keys {
            let (a, b) = (o.get(key), n.get(key));
            let same = match (a, b) {
                (Some(a), Some(b)) => same_value(a, b),
                (None, None) => true,
                _ => false,
            };
            if !same {
                self.changes.push(Change::Value {
                    section,
                    key: key.clone(),
                    old: a.cloned(),
                    new: b.cloned(),
                });
            }
        }
    }
}

impl Stretch {
    fn same_as(&self, other: &Stretch) -> bool {
        same_time(Some(self.from_s), Some(other.from_s))
            && same_time(self.to_s, other.to_s)
            && self.verdicts == other.verdicts
            && self.outcome == other.outcome
    }
}

/// Every robot either report names, in natural order.
/// What `forensic` says, keyed for comparison: each robot's verdict and
/// each tampered link (`sender->receiver`) with its first and last stamps
/// and its count. Null when the report has no forensic view.
fn forensic(r: &Value) -> Value {
    let f = &r["forensic"];
    if f.is_null() {
        return Value::Null;
    }
    let verdicts: serde_json::Map<String, Value> = f["robots"]
        .as_object()
        .into_iter()
        .flatten()
        .map(|(robot, v)| (robot.clone(), v["verdict"].clone()))
        .collect();
    let links: serde_json::Map<String, Value> = f["tampered_links"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|l| {
            let name = format!(
                "{}->{}",
                l["sender"].as_str().unwrap_or("?"),
                l["receiver"].as_str().unwrap_or("?")
            );
            let what = serde_json::json!({
                "first_s": l["first_s"],
                "last_s": l["last_s"],
                "broadcasts": l["broadcasts"],
            });
            (name, what)
        })
        .collect();
    serde_json::json!({"verdict": verdicts, "tampered_links": links})
}

fn robots(old: &Value, new: &Value) -> Vec<String> {
    natural_order(&union_keys(&old["robots"], &new["robots"]))
}

/// The keys of two JSON objects (either may be absent).
fn union_keys(a: &Value, b: &Value) -> Vec<String> {
    let keys: BTreeSet<&String> = [a, b]
        .into_iter()
        .filter_map(Value::as_object)
        .flat_map(|o| o.keys())
        .collect();
    keys.into_iter().cloned().collect()
}

/// A robot's accusations by observer, each observer's in order of time.
fn stretches(robot: &Value) -> BTreeMap<String, Vec<Stretch>> {
    let mut out: BTreeMap<String, Vec<Stretch>> = BTreeMap::new();
    for a in robot["accusations"].as_array().into_iter().flatten() {
        let Some(observer) = a["observer"].as_str() else {
            continue;
        };
        out.entry(observer.to_string()).or_default().push(Stretch {
            from_s: a["from_s"].as_f64().unwrap_or(f64::NAN),
            to_s: a["to_s"].as_f64(),
            verdicts: a["verdicts"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|v| v.as_str().map(str::to_string))
                .collect(),
            outcome: a["outcome"].as_str().unwrap_or("").to_string(),
        });
    }
    for list in out.values_mut() {
        list.sort_by(|a, b| a.from_s.total_cmp(&b.from_s));
    }
    out
}

/// A JSON object of numbers (absent: empty).
fn numbers(v: &Value) -> BTreeMap<String, f64> {
    v.as_object()
        .into_iter()
        .flatten()
        .filter_map(|(k, v)| Some((k.clone(), v.as_f64()?)))
        .collect()
}

fn same_time(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => (a - b).abs() <= SAME_TIME_S || a == b,
        (None, None) => true,
        _ => false,
    }
}

/// Equal, numbers to within rounding (a report of another version may
/// print the same number differently).
fn same_value(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) => (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0),
            _ => x == y,
        },
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same_value(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_value(v, w)))
        }
        _ => a == b,
    }
}

/// `v`'s leaves by dotted key: objects are descended into, anything else
/// (arrays too) is a leaf. Null is absent.
fn flatten(prefix: &str, v: &Value, out: &mut BTreeMap<String, Value>) {
    match v {
        Value::Object(o) => {
            for (k, v) in o {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        Value::Null => {}
        leaf => {
            out.insert(prefix.to_string(), leaf.clone());
        }
    }
}

#[cfg(test)]
mod tests;
