//! `meshwatch verify`: a report reproduced from its own provenance. The
//! same files are read again (their hashes checked as they are read), the
//! analysis re-run with the mission exactly as it was applied, and the new
//! report compared with the old, field by field.

use std::path::Path;

use anyhow::{Context, Result};
use meshwatch_analyze::{InputDigest, Provenance};
use meshwatch_ingest::LogSource;
use serde_json::Value;

use crate::mission::{MissionFile, MissionOptions};
use crate::pipeline::{analyze, AnalyzeOptions};

/// What `verify` found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The same inputs gave the same report.
    Reproduced {
        /// The inputs checked.
        inputs: usize,
        /// What differs without changing the analysis (another build).
        notes: Vec<String>,
    },
    /// Something differs: the first difference found, inputs first.
    Differs {
        /// What differs, named by its place in the report.
        first: String,
        /// As for `Reproduced`.
        notes: Vec<String>,
    },
}

/// Re-reads the inputs a report names, re-runs its analysis and compares.
/// An error is a report that cannot be verified at all (not a report, no
/// provenance, an input that cannot be opened).
pub fn verify(report_path: &Path) -> Result<Verdict> {
    let name = report_path.display();
    let text = std::fs::read_to_string(report_path).with_context(|| format!("reading {name}"))?;
    let old: Value = serde_json::from_str(&text)
        .with_context(|| format!("{name} is not a JSON report of meshwatch analyze"))?;
    let provenance: Provenance = serde_json::from_value(
        old.get("provenance")
            .cloned()
            .with_context(|| format!("{name} has no field provenance (an older meshwatch wrote it, or it is not a report of meshwatch analyze): it cannot be reproduced"))?,
    )
    .with_context(|| format!("{name}: field provenance"))?;
    let logs = old
        .get("logs")
        .and_then(Value::as_array)
        .with_context(|| format!("{name}: field logs is not a list"))?
        .iter()
        .map(|l| {
            let l = l
                .as_str()
                .with_context(|| format!("{name}: field logs holds a non-string"))?;
            LogSource::parse(l).with_context(|| format!("{name}: field logs"))
        })
        .collect::<Result<Vec<_>>>()?;

    let mut notes = Vec::new();
    if provenance.version != crate::VERSION || provenance.commit.as_deref() != crate::COMMIT {
        notes.push(format!(
            "the report was written by meshwatch {} ({}), this is {} ({})",
            provenance.version,
            provenance.commit.as_deref().unwrap_or("commit unknown"),
            crate::VERSION,
            crate::COMMIT.unwrap_or("commit unknown"),
        ));
    }
    // Sizes first: a changed file is found without a replay.
    for input in &provenance.inputs {
        match std::fs::metadata(&input.path) {
            Err(e) => {
                return Ok(Verdict::Differs {
                    first: format!("input {}: cannot be read now ({e})", input.path),
                    notes,
                })
            }
            Ok(m) if m.len() != input.bytes => {
                return Ok(Verdict::Differs {
                    first: format!(
                        "input {}: {} bytes now, {} in the report",
                        input.path,
                        m.len(),
                        input.bytes
                    ),
                    notes,
                })
            }
            Ok(_) => {}
        }
    }

    let options = AnalyzeOptions {
        logs,
        msg_paths: provenance.msg_paths.iter().map(Into::into).collect(),
        mission: MissionOptions {
            file: Some(MissionFile::Text {
                name: format!("{name}'s provenance.mission"),
                text: provenance.mission.clone(),
            }),
            sets: Vec::new(),
            profile: provenance.profile_asked.clone(),
        },
        keep_series: false,
        jobs: 0,
    };
    let outcome = analyze(&options, None, &mut ())?;
    let new_provenance = outcome
        .report
        .provenance
        .clone()
        .expect("analyze sets the provenance");
    if let Some(first) = inputs_differ(&provenance.inputs, &new_provenance.inputs) {
        return Ok(Verdict::Differs { first, notes });
    }
    // Both sides parsed from text, so that a float reads back the same way
    // on both (serde_json's parse is not exact to the last bit).
    let new_text = serde_json::to_string(&outcome.report).expect("a report serialises");
    let mut new: Value = serde_json::from_str(&new_text).expect("a report reads back");
    // The build is compared above, as a note; everything else must agree.
    let mut old = old;
    for v in [&mut old, &mut new] {
        if let Some(o) = v.as_object_mut() {
            o.remove("meshwatch");
            if let Some(p) = o.get_mut("provenance").and_then(Value::as_object_mut) {
                p.remove("version");
                p.remove("commit");
            }
        }
    }
    Ok(match first_difference("", &old, &new) {
        Some(first) => Verdict::Differs { first, notes },
        None => Verdict::Reproduced {
            inputs: provenance.inputs.len(),
            notes,
        },
    })
}

/// The first input whose hash (or presence) differs.
fn inputs_differ(old: &[InputDigest], new: &[InputDigest]) -> Option<String> {
    for o in old {
        let Some(n) = new.iter().find(|n| n.path == o.path) else {
            return Some(format!("input {}: not read this time", o.path));
        };
        if n.sha256 != o.sha256 {
            return Some(format!(
                "input {}: SHA-256 {} now, {} in the report",
                o.path,
                n.sha256.as_deref().unwrap_or("(none)"),
                o.sha256.as_deref().unwrap_or("(none)")
            ));
        }
    }
    new.iter()
        .find(|n| !old.iter().any(|o| o.path == n.path))
        .map(|n| format!("input {}: read this time, not named in the report", n.path))
}

/// The first place where `old` and `new` differ, as a dotted path with both
/// values; None when they are equal.
fn first_difference(at: &str, old: &Value, new: &Value) -> Option<String> {
    let place = |key: &str| {
        if at.is_empty() {
            key.to_string()
        } else {
            format!("{at}.{key}")
        }
    };
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            for (k, va) in a {
                match b.get(k) {
                    Some(vb) => {
                        if let Some(d) = first_difference(&place(k), va, vb) {
                            return Some(d);
                        }
                    }
                    None => return Some(format!("{}: in the report, absent now", place(k))),
                }
            }
            b.keys()
                .find(|k| !a.contains_key(*k))
                .map(|k| format!("{}: absent from the report, {} now", place(k), b[k]))
        }
        (Value::Array(a), Value::Array(b)) => {
            for (i, (va, vb)) in a.iter().zip(b).enumerate() {
                if let Some(d) = first_difference(&format!("{at}[{i}]"), va, vb) {
                    return Some(d);
                }
            }
            (a.len() != b.len())
                .then(|| format!("{at}: {} entries in the report, {} now", a.len(), b.len()))
        }
        (a, b) if a == b => None,
        (a, b) => Some(format!("{at}: {a} in the report, {b} now")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_first_difference_is_named_by_its_place_with_both_values() {
        let old = json!({"robots": {"robot4": {"first_isolation_s": 9.6, "verdict": "compromised"}}, "events": [1, 2]});
        let same = old.clone();
        assert_eq!(first_difference("", &old, &same), None);
        let new = json!({"robots": {"robot4": {"first_isolation_s": 9.7, "verdict": "compromised"}}, "events": [1, 2]});
        assert_eq!(
            first_difference("", &old, &new).as_deref(),
            Some("robots.robot4.first_isolation_s: 9.6 in the report, 9.7 now")
        );
        let longer = json!({"robots": {"robot4": {"first_isolation_s": 9.6, "verdict": "compromised"}}, "events": [1, 2, 3]});
        assert_eq!(
            first_difference("", &old, &longer).as_deref(),
            Some("events: 2 entries in the report, 3 now")
        );
    }

    #[test]
    fn a_changed_or_missing_input_is_the_first_difference() {
        let digest = |path: &str, sha: &str| InputDigest {
            path: path.into(),
            role: "mcap".into(),
            bytes: 10,
            sha256: Some(sha.into()),
            error: None,
        };
        let old = [digest("a.mcap", "aa"), digest("b.mcap", "bb")];
        assert_eq!(inputs_differ(&old, &old), None);
        assert_eq!(
            inputs_differ(&old, &[digest("a.mcap", "aa"), digest("b.mcap", "cc")]).as_deref(),
            Some("input b.mcap: SHA-256 cc now, bb in the report")
        );
        assert_eq!(
            inputs_differ(&old, &[digest("a.mcap", "aa")]).as_deref(),
            Some("input b.mcap: not read this time")
        );
    }
}
