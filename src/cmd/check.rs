//! `meshwatch check`: each log analysed and held to an expectation file;
//! the failures printed with their numbers, JUnit XML and a Markdown
//! summary written for CI.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use meshwatch::{CheckOptions, ExpectationFile};
use meshwatch_ingest::{write_atomically, LogSource};

use crate::exit;
use crate::mission_args::MissionArgs;
use crate::out::sayln;

#[derive(clap::Args, Debug)]
pub(crate) struct CheckArgs {
    /// Recordings, each analysed on its own (NAME=PATH as for analyze).
    #[arg(required = true, value_parser = LogSource::parse)]
    pub(crate) logs: Vec<LogSource>,
    /// The expectation file (TOML): [all] for every log, [log."NAME"] for
    /// the logs whose file name matches NAME (* and ? as in a shell).
    #[arg(long, value_name = "FILE.toml")]
    pub(crate) expect: PathBuf,
    /// Write the cases as JUnit XML here (a testsuite per log, a testcase
    /// per expectation).
    #[arg(long, value_name = "FILE.xml")]
    pub(crate) junit: Option<PathBuf>,
    /// Write the cases and each log's summary as Markdown here (e.g.
    /// "$GITHUB_STEP_SUMMARY").
    #[arg(long = "summary-md", value_name = "FILE")]
    pub(crate) summary_md: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) mission: MissionArgs,
    /// A directory of .msg files for types the recordings carry no
    /// definition of (repeatable).
    #[arg(long = "msg-path", value_name = "DIR")]
    pub(crate) msg_paths: Vec<PathBuf>,
    /// Print the failures only.
    #[arg(long, short)]
    pub(crate) quiet: bool,
}

/// Exit 0 when every expectation of every log holds, 1 when one does not
/// (and, as always, when an input cannot be read).
pub(crate) fn run(args: &CheckArgs) -> Result<ExitCode> {
    let expectations = ExpectationFile::read(&args.expect)?;
    for pattern in expectations.unmatched(&args.logs) {
        eprintln!(
            "note: {}: [log.{pattern:?}] matches none of the logs given",
            args.expect.display()
        );
    }
    let options = CheckOptions {
        msg_paths: args.msg_paths.clone(),
        mission: args.mission.options(),
    };
    let run = meshwatch::check(&args.logs, &expectations, &options, &mut |log| {
        let failures = log.failure_lines();
        if failures.is_empty() {
            if !args.quiet {
                match log.cases.len() {
                    1 => sayln!("{}: its expectation holds", log.log)?,
                    n => sayln!("{}: all {n} expectations hold", log.log)?,
                }
            }
        } else {
            for f in failures {
                sayln!("{f}")?;
            }
        }
        Ok(())
    })?;
    if let Some(path) = &args.junit {
        write_atomically(path, run.junit_xml().as_bytes())?;
    }
    if let Some(path) = &args.summary_md {
        write_atomically(path, run.summary_markdown().as_bytes())?;
    }
    let failed = run.counts().1;
    if failed == 0 {
        if !args.quiet {
            sayln!("check: {}: every one holds", run.tally())?;
        }
        Ok(ExitCode::from(exit::OK))
    } else {
        sayln!("check: {failed} failed of {}", run.tally())?;
        Ok(ExitCode::from(exit::UNMET))
    }
}
