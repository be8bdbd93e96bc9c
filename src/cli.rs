//! The command line: the subcommands and the dispatch to `cmd::*`, one
//! module per command.

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

use crate::{cmd, exit};

#[derive(Parser, Debug)]
#[command(
    name = "meshwatch",
    version,
    about = "Forensic replay of multi-robot spring-mesh runs through the CUSIGN and hidden-signature detectors"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand, Debug)]
pub(crate) enum Command {
    /// Replay a recording through the detectors and report who was found
    /// inconsistent, by whom, when; signatures; object estimates.
    Analyze(cmd::analyze::AnalyzeArgs),
    /// What a recording holds: format, robots, profile, topics and counts.
    Info(cmd::info::InfoArgs),
    /// Simulate a scenario and record it as a log.
    Simulate(cmd::simulate::SimulateArgs),
    /// `analyze --spawn`: replay a recording and show it in the Rerun viewer.
    View(cmd::analyze::AnalyzeArgs),
    /// Replay logs under every setting of a parameter grid: detection delay,
    /// false isolations, missed attacks, the Pareto front.
    Tune(cmd::tune::TuneArgs),
    /// The detectors' empirical alarm rates, MRE variances and theta on a
    /// segment known to be nominal, next to the theory, and a mission
    /// fragment with the calibrated values.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Re-read the files a report names, check their SHA-256, re-run the
    /// analysis with the mission as it was applied, and say whether the
    /// report is reproduced or name its first difference.
    Verify(cmd::verify::VerifyArgs),
    /// Analyse each log and hold it to an expectation file (who ends
    /// compromised, how late, no false isolation, signatures, object error,
    /// model fit): exit 0 when every expectation holds, 1 otherwise;
    /// --junit for CI's test reports.
    Check(cmd::check::CheckArgs),
    /// What changed between two reports of the same logs: verdicts,
    /// accusations, detection delays, the score, the parameters; exit 0
    /// when nothing did, 2 when something did.
    Diff(cmd::diff::DiffArgs),
}

/// Runs one command; the exit code says whether everything read was used.
pub(crate) fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Analyze(args) => cmd::analyze::run(args),
        Command::Simulate(args) => cmd::simulate::run(&args),
        Command::Info(args) => cmd::info::run(&args),
        Command::Calibrate(args) => cmd::calibrate::run(&args),
        Command::Tune(args) => {
            cmd::tune::run(&args)?;
            Ok(ExitCode::from(exit::OK))
        }
        Command::View(args) => cmd::view::run(args),
        Command::Verify(args) => cmd::verify::run(&args),
        Command::Check(args) => cmd::check::run(&args),
        Command::Diff(args) => cmd::diff::run(&args),
    }
}
