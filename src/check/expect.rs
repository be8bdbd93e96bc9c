//! The expectation file of `meshwatch check` (TOML): an `[all]` table for
//! every log and `[log."PATTERN"]` tables for the logs whose file name (or,
//! for a pattern with a `/`, whose path as given) matches `PATTERN` (`*`
//! and `?` as in a shell). A log's expectations are `[all]`'s, each key a
//! matching `[log]` table sets replacing `[all]`'s; two `[log]` tables that
//! match one log may not set the same key. Unknown keys are errors.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use anyhow::{bail, Context, Result};
use meshwatch_ingest::LogSource;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;

use super::Expectation;

/// The file as written.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Written {
    #[serde(default)]
    all: Table,
    #[serde(default)]
    log: BTreeMap<String, Table>,
}

/// One table of expectations; every key optional.
#[derive(Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
struct Table {
    compromised: Option<Robots>,
    max_detection_delay_s: Option<f64>,
    no_false_isolation: Option<bool>,
    signatures: Option<Robots>,
    max_object_error_m: Option<f64>,
    model_fits: Option<bool>,
    tampered_links: Option<Robots>,
}

/// A list of robot names, or the word that takes them from the ground truth.
#[derive(Clone, Debug)]
enum Robots {
    Word(String),
    Named(Vec<String>),
}

impl<'de> Deserialize<'de> for Robots {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Robots;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a list of robot names, or \"attacked\" / \"discovered\"")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Robots, E> {
                Ok(Robots::Word(v.to_string()))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Robots, A::Error> {
                let mut names = Vec::new();
                while let Some(n) = seq.next_element::<String>()? {
                    names.push(n);
                }
                Ok(Robots::Named(names))
            }
        }
        d.deserialize_any(V)
    }
}

/// The keys of a table, in the order its expectations are checked.
const KEYS: [&str; 7] = [
    "compromised",
    "max_detection_delay_s",
    "no_false_isolation",
    "signatures",
    "max_object_error_m",
    "model_fits",
    "tampered_links",
];

impl Table {
    /// Whether the table sets `key`.
    fn sets(&self, key: &str) -> bool {
        match key {
            "compromised" => self.compromised.is_some(),
            "max_detection_delay_s" => self.max_detection_delay_s.is_some(),
            "no_false_isolation" => self.no_false_isolation.is_some(),
            "signatures" => self.signatures.is_some(),
            "max_object_error_m" => self.max_object_error_m.is_some(),
            "model_fits" => self.model_fits.is_some(),
            "tampered_links" => self.tampered_links.is_some(),
            _ => unreachable!("KEYS names every field"),
        }
    }

    /// `self` with every key `over` sets replaced by `over`'s.
    fn overridden_by(self, over: &Table) -> Table {
        Table {
            compromised: over.compromised.clone().or(self.compromised),
            max_detection_delay_s: over.max_detection_delay_s.or(self.max_detection_delay_s),
            no_false_isolation: over.no_false_isolation.or(self.no_false_isolation),
            signatures: over.signatures.clone().or(self.signatures),
            max_object_error_m: over.max_object_error_m.or(self.max_object_error_m),
            model_fits: over.model_fits.or(self.model_fits),
            tampered_links: over.tampered_links.clone().or(self.tampered_links),
        }
    }

    /// The expectations the table states (`false` states none).
    fn expectations(&self) -> Vec<Expectation> {
        let mut out = Vec::new();
        if let Some(r) = &self.compromised {
            out.push(match r {
                Robots::Word(_) => Expectation::CompromisedAttacked,
                Robots::Named(n) => Expectation::Compromised(n.clone()),
            });
        }
        if let Some(s) = self.max_detection_delay_s {
            out.push(Expectation::MaxDetectionDelay { s });
        }
        if self.no_false_isolation == Some(true) {
            out.push(Expectation::NoFalseIsolation);
        }
        if let Some(r) = &self.signatures {
            out.push(match r {
                Robots::Word(_) => Expectation::SignaturesDiscovered,
                Robots::Named(n) => Expectation::Signatures(n.clone()),
            });
        }
        if let Some(m) = self.max_object_error_m {
            out.push(Expectation::MaxObjectError { m });
        }
        if self.model_fits == Some(true) {
            out.push(Expectation::ModelFits);
        }
        if let Some(r) = &self.tampered_links {
            out.push(match r {
                Robots::Word(_) => Expectation::LinksAttacked,
                Robots::Named(n) => Expectation::Links(n.clone()),
            });
        }
        out
    }

    /// The values a key may not take, named with the key.
    fn validate(&self, table: &str) -> Result<()> {
        let word = |key: &str, r: &Option<Robots>, allowed: &str| -> Result<()> {
            if let Some(Robots::Word(w)) = r {
                if w != allowed {
                    bail!("{table}: {key} = {w:?}: give \"{allowed}\" or a list of robot names");
                }
            }
            Ok(())
        };
        word("compromised", &self.compromised, "attacked")?;
        word("signatures", &self.signatures, "discovered")?;
        word("tampered_links", &self.tampered_links, "attacked")?;
        if let Some(Robots::Named(links)) = &self.tampered_links {
            if let Some(bad) = links.iter().find(|l| !l.contains("->")) {
                bail!(
                    "{table}: tampered_links names {bad:?}: give each link as \"sender->receiver\""
                );
            }
        }
        for (key, v) in [
            ("max_detection_delay_s", self.max_detection_delay_s),
            ("max_object_error_m", self.max_object_error_m),
        ] {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
                bail!("{table}: {key} = {v}: give a number of 0 or more");
            }
        }
        Ok(())
    }
}

/// An expectation file, read and checked.
pub struct ExpectationFile {
    name: String,
    all: Table,
    logs: Vec<(String, Table)>,
}

impl ExpectationFile {
    /// Reads and checks the file at `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses an expectation file's `text`; `name` is what errors call it.
    pub fn parse(text: &str, name: &str) -> Result<Self> {
        let written: Written =
            toml::from_str(text).with_context(|| format!("expectation file {name}"))?;
        let context = |table: &str| format!("expectation file {name}: {table}");
        written.all.validate(&context("[all]"))?;
        for (pattern, table) in &written.log {
            table.validate(&context(&format!("[log.{pattern:?}]")))?;
        }
        Ok(ExpectationFile {
            name: name.to_string(),
            all: written.all,
            logs: written.log.into_iter().collect(),
        })
    }

    /// What `log` is expected to show: `[all]`'s expectations, each key a
    /// matching `[log]` table sets replacing `[all]`'s. An error when two
    /// matching `[log]` tables set the same key, or when nothing applies.
    pub fn for_log(&self, log: &LogSource) -> Result<Vec<Expectation>> {
        let matching: Vec<&(String, Table)> = self
            .logs
            .iter()
            .filter(|(pattern, _)| matches_log(pattern, log))
            .collect();
        for key in KEYS {
            let setting: Vec<&str> = matching
                .iter()
                .filter(|(_, t)| t.sets(key))
                .map(|(p, _)| p.as_str())
                .collect();
            if setting.len() > 1 {
                bail!(
                    "expectation file {}: {log} matches [log.{:?}] and [log.{:?}], which both set {key}",
                    self.name,
                    setting[0],
                    setting[1]
                );
            }
        }
        let table = matching
            .iter()
            .fold(self.all.clone(), |t, (_, over)| t.overridden_by(over));
        let expectations = table.expectations();
        if expectations.is_empty() {
            bail!(
                "expectation file {}: no expectation applies to {log} (add an [all] table, or a \
                 [log.\"NAME\"] table whose name or pattern matches its file name)",
                self.name
            );
        }
        Ok(expectations)
    }

    /// The `[log]` patterns that match none of `logs`: most likely a typo.
    pub fn unmatched(&self, logs: &[LogSource]) -> Vec<String> {
        self.logs
            .iter()
            .filter(|(pattern, _)| !logs.iter().any(|l| matches_log(pattern, l)))
            .map(|(pattern, _)| pattern.clone())
            .collect()
    }
}

/// Whether `pattern` matches `log`: its file name, or, for a pattern with
/// a `/`, its path as given.
fn matches_log(pattern: &str, log: &LogSource) -> bool {
    if pattern.contains('/') {
        return glob(pattern, &log.path.display().to_string());
    }
    log.path
        .file_name()
        .is_some_and(|n| glob(pattern, &n.to_string_lossy()))
}

/// A shell glob of `*` (any run of characters) and `?` (one character).
fn glob(pattern: &str, text: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let t: Vec<char> = text.chars().collect();
    // The classic greedy match with one backtrack point: the last `*`.
    let (mut i, mut j) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while j < t.len() {
        if i < p.len() && (p[i] == '?' || p[i] == t[j]) {
            i += 1;
            j += 1;
        } else if i < p.len() && p[i] == '*' {
            star = Some((i, j));
            i += 1;
        } else if let Some((si, sj)) = star {
            i = si + 1;
            j = sj + 1;
            star = Some((si, sj + 1));
        } else {
            return false;
        }
    }
    p[i..].iter().all(|&c| c == '*')
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(path: &str) -> LogSource {
        LogSource::path(path)
    }

    #[test]
    fn globs_match_as_a_shell_does() {
        assert!(glob("paper_*.mcap", "paper_sim_n10.mcap"));
        assert!(glob("*", "x"));
        assert!(glob("?aper*n10*", "paper_sim_n10.mcap"));
        assert!(!glob("paper_*.mcap", "paper_sim_n10.db3"));
        assert!(!glob("a*b", "a"));
        assert!(glob("a*b*c", "a-b-b-c"));
    }

    #[test]
    fn a_log_table_replaces_the_keys_it_sets_and_keeps_the_others() {
        let f = ExpectationFile::parse(
            r#"
            [all]
            compromised = "attacked"
            max_detection_delay_s = 10.0
            model_fits = true

            [log."paper_*"]
            max_detection_delay_s = 5.0
            model_fits = false
            signatures = ["robot1"]
            "#,
            "x.toml",
        )
        .unwrap();
        let e = f.for_log(&log("logs/paper_sim_n10.mcap")).unwrap();
        assert_eq!(
            e,
            [
                Expectation::CompromisedAttacked,
                Expectation::MaxDetectionDelay { s: 5.0 },
                Expectation::Signatures(vec!["robot1".into()]),
            ]
        );
        let e = f.for_log(&log("nominal_n10.mcap")).unwrap();
        assert_eq!(e.len(), 3);
        assert_eq!(f.unmatched(&[log("nominal_n10.mcap")]), ["paper_*"]);
    }

    #[test]
    fn an_unknown_key_is_an_error_that_names_it() {
        let e = ExpectationFile::parse("[all]\nmax_delay_s = 3\n", "x.toml")
            .err()
            .expect("an unknown key");
        let text = format!("{e:#}");
        assert!(text.contains("max_delay_s"), "{text}");
        assert!(text.contains("x.toml"), "{text}");
        let e = ExpectationFile::parse("[al]\n", "x.toml")
            .err()
            .expect("unknown");
        assert!(format!("{e:#}").contains("al"));
    }

    #[test]
    fn a_bad_value_is_an_error_that_names_its_key() {
        let e = ExpectationFile::parse("[all]\ncompromised = \"everyone\"\n", "x.toml")
            .err()
            .expect("a bad word");
        assert!(
            format!("{e:#}").contains("compromised = \"everyone\""),
            "{e:#}"
        );
        let e = ExpectationFile::parse("[log.\"a\"]\nmax_object_error_m = -1.0\n", "x.toml")
            .err()
            .expect("a negative bound");
        assert!(format!("{e:#}").contains("max_object_error_m"), "{e:#}");
    }

    #[test]
    fn two_log_tables_may_not_set_one_key_of_the_same_log() {
        let f = ExpectationFile::parse(
            "[log.\"paper*\"]\nmodel_fits = true\n[log.\"*n10*\"]\nmodel_fits = false\n",
            "x.toml",
        )
        .unwrap();
        let e = f
            .for_log(&log("paper_sim_n10.mcap"))
            .expect_err("a conflict");
        assert!(format!("{e:#}").contains("both set model_fits"), "{e:#}");
    }

    #[test]
    fn a_log_nothing_applies_to_is_an_error() {
        let f = ExpectationFile::parse("[log.\"paper*\"]\nmodel_fits = true\n", "x.toml").unwrap();
        let e = f
            .for_log(&log("nominal_n10.mcap"))
            .expect_err("nothing applies");
        assert!(format!("{e:#}").contains("no expectation applies"), "{e:#}");
    }
}
