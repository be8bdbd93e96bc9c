//! `meshwatch check`: gates for CI. Each log is analysed on its own and
//! held to what an expectation file ([`ExpectationFile`]) says of it:
//! which robots end compromised, how late an attack may be detected, that
//! no honest robot is isolated, which signatures are recognised, how far
//! the object estimates may be off, that the model fits. Each expectation
//! of each log is one case ([`Case`]) that holds or fails with its
//! numbers; a run ([`CheckRun`]) is written as JUnit XML for CI's test
//! reports and as Markdown for a job summary.

mod expect;
mod hold;
mod junit;

use std::fmt::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context as _, Result};
use meshwatch_analyze::Report;
use meshwatch_ingest::LogSource;

use crate::markdown::{details, num, Table};
use crate::{analyze, AnalyzeOptions, MissionOptions};

pub use expect::ExpectationFile;

/// One expectation of a log.
#[derive(Clone, Debug, PartialEq)]
pub enum Expectation {
    /// `compromised = "attacked"`: the robots the score's ground truth
    /// (embedded, or witnessed by true poses) attacks end compromised.
    CompromisedAttacked,
    /// `compromised = [...]`: these robots end compromised.
    Compromised(Vec<String>),
    /// `max_detection_delay_s`: every attacked robot is first moved out of
    /// trusted at most this long after its attack began
    /// (`score.first_detection_delay_s`).
    MaxDetectionDelay {
        /// The longest delay allowed, s.
        s: f64,
    },
    /// `no_false_isolation = true`: the score counts no false isolation,
    /// and no robot outside the attacked set ends suspect or compromised.
    NoFalseIsolation,
    /// `signatures = "discovered"`: the hidden signature of every robot the
    /// ground truth says found an object is recognised by some observer.
    SignaturesDiscovered,
    /// `signatures = [...]`: these robots' signatures are recognised.
    Signatures(Vec<String>),
    /// `max_object_error_m`: no object estimate is further off the object.
    MaxObjectError {
        /// The largest error allowed, m.
        m: f64,
    },
    /// `model_fits = true`: the model fits every robot from the start
    /// (`model_fit.misfit_robots` is empty).
    ModelFits,
    /// `tampered_links = "attacked"`: the links found tampered (the
    /// report's forensic view) are exactly those the ground truth's
    /// per-link attacks falsified (`score.links`).
    LinksAttacked,
    /// `tampered_links = ["robot3->robot1", ...]`: exactly these links
    /// are found tampered.
    Links(Vec<String>),
}

impl Expectation {
    /// The key of the expectation file that states it.
    pub fn key(&self) -> &'static str {
        match self {
            Expectation::CompromisedAttacked | Expectation::Compromised(_) => "compromised",
            Expectation::MaxDetectionDelay { .. } => "max_detection_delay_s",
            Expectation::NoFalseIsolation => "no_false_isolation",
            Expectation::SignaturesDiscovered | Expectation::Signatures(_) => "signatures",
            Expectation::MaxObjectError { .. } => "max_object_error_m",
            Expectation::ModelFits => "model_fits",
            Expectation::LinksAttacked | Expectation::Links(_) => "tampered_links",
        }
    }

    /// The expectation as the file states it (`max_detection_delay_s = 10`):
    /// the name of its test case.
    pub fn stated(&self) -> String {
        let list = |names: &[String]| {
            let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
            format!("[{}]", quoted.join(", "))
        };
        let value = match self {
            Expectation::CompromisedAttacked | Expectation::LinksAttacked => {
                "\"attacked\"".to_string()
            }
            Expectation::SignaturesDiscovered => "\"discovered\"".to_string(),
            Expectation::Compromised(n) | Expectation::Signatures(n) | Expectation::Links(n) => {
                list(n)
            }
            Expectation::MaxDetectionDelay { s } => num(*s),
            Expectation::MaxObjectError { m } => num(*m),
            Expectation::NoFalseIsolation | Expectation::ModelFits => "true".to_string(),
        };
        format!("{} = {value}", self.key())
    }
}

/// One expectation of one log, and what failed of it.
#[derive(Clone, Debug)]
pub struct Case {
    /// The expectation.
    pub expectation: Expectation,
    /// Each way it failed, with its numbers; empty when it holds.
    pub failures: Vec<String>,
}

impl Case {
    /// The expectation holds.
    pub fn holds(&self) -> bool {
        self.failures.is_empty()
    }
}

/// One log checked.
pub struct CheckedLog {
    /// The log as given (`PATH` or `NAME=PATH`).
    pub log: LogSource,
    /// Its report.
    pub report: Report,
    /// Its expectations, in the file's order of keys.
    pub cases: Vec<Case>,
    /// How long its analysis took, s.
    pub seconds: f64,
}

impl CheckedLog {
    /// Every failure, as `LOG: EXPECTATION: failure` (the expectation as
    /// the file states it: `max_detection_delay_s = 10`).
    pub fn failure_lines(&self) -> Vec<String> {
        self.cases
            .iter()
            .flat_map(|c| {
                let stated = c.expectation.stated();
                c.failures
                    .iter()
                    .map(move |f| format!("{}: {stated}: {f}", self.log))
            })
            .collect()
    }
}

/// Every log checked.
pub struct CheckRun {
    /// The logs, in the order given.
    pub logs: Vec<CheckedLog>,
}

impl CheckRun {
    /// How many cases there are, and how many failed.
    pub fn counts(&self) -> (usize, usize) {
        let cases = self.logs.iter().map(|l| l.cases.len()).sum();
        let failed = self
            .logs
            .iter()
            .flat_map(|l| &l.cases)
            .filter(|c| !c.holds())
            .count();
        (cases, failed)
    }

    /// `20 expectations on 4 logs`.
    pub fn tally(&self) -> String {
        let plural = |n: usize, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
        format!(
            "{} on {}",
            plural(self.counts().0, "expectation"),
            plural(self.logs.len(), "log")
        )
    }

    /// Every expectation of every log holds.
    pub fn holds(&self) -> bool {
        self.counts().1 == 0
    }

    /// The run as JUnit XML: a `testsuite` per log, a `testcase` per
    /// expectation, a `failure` with its numbers for each that failed.
    pub fn junit_xml(&self) -> String {
        junit::xml(self)
    }

    /// The run as Markdown for a job summary: every case in a table (the
    /// failures first), then each log's summary ([`summary_markdown`](crate::summary_markdown)).
    pub fn summary_markdown(&self) -> String {
        let failed = self.counts().1;
        let mut o = String::new();
        let verdict = if failed == 0 {
            "every expectation holds".to_string()
        } else {
            format!("{failed} failed")
        };
        let _ = writeln!(o, "## meshwatch check: {}, {verdict}\n", self.tally());
        let mut t = Table::new(&["log", "expectation", "result"]);
        let all = self
            .logs
            .iter()
            .flat_map(|l| l.cases.iter().map(move |c| (l, c)));
        let (bad, good): (Vec<_>, Vec<_>) = all.partition(|(_, c)| !c.holds());
        for (l, c) in bad.into_iter().chain(good) {
            let result = if c.holds() {
                "✅ holds".to_string()
            } else {
                format!("❌ {}", c.failures.join("; "))
            };
            t.row(&[
                l.log.to_string(),
                format!("`{}`", c.expectation.stated()),
                result,
            ]);
        }
        o.push_str(&t.render());
        for l in &self.logs {
            let name = l.log.to_string();
            o.push_str(&details(
                &format!("{name}: the analysis"),
                &crate::summary_markdown(&l.report, &name),
            ));
        }
        o
    }
}

/// What the logs are analysed with.
#[derive(Clone, Debug, Default)]
pub struct CheckOptions {
    /// Directories of .msg files for types a recording carries no
    /// definition of.
    pub msg_paths: Vec<PathBuf>,
    /// The mission and profile, over each log's own.
    pub mission: MissionOptions,
}

/// Analyses each of `logs` on its own and holds it to `expectations`;
/// `checked` is told of each log as it is done. An error when a log
/// cannot be analysed or no expectation applies to it (before any
/// analysis).
pub fn check(
    logs: &[LogSource],
    expectations: &ExpectationFile,
    options: &CheckOptions,
    checked: &mut dyn FnMut(&CheckedLog) -> Result<()>,
) -> Result<CheckRun> {
    let stated = logs
        .iter()
        .map(|l| expectations.for_log(l))
        .collect::<Result<Vec<_>>>()?;
    let mut run = CheckRun { logs: Vec::new() };
    for (log, stated) in logs.iter().zip(stated) {
        let started = Instant::now();
        let options = AnalyzeOptions {
            logs: vec![log.clone()],
            msg_paths: options.msg_paths.clone(),
            mission: options.mission.clone(),
            keep_series: false,
            jobs: 0,
        };
        let outcome =
            analyze(&options, None, &mut ()).with_context(|| format!("checking {log}"))?;
        let analysed = hold::Analysed {
            report: &outcome.report,
            truth: outcome.truth.as_ref(),
            stated: &stated,
        };
        let cases = stated
            .iter()
            .map(|e| Case {
                expectation: e.clone(),
                failures: e.failures(&analysed),
            })
            .collect();
        let done = CheckedLog {
            log: log.clone(),
            report: outcome.report,
            cases,
            seconds: started.elapsed().as_secs_f64(),
        };
        checked(&done)?;
        run.logs.push(done);
    }
    Ok(run)
}
