//! Argument parsing and the wiring of each subcommand.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use meshwatch_ingest::Format;
use meshwatch_sim::record::write_log;
use meshwatch_sim::scenario::Scenario;
use meshwatch_sim::sim::SimOptions;

/// Everything was read and used.
pub const EXIT_OK: u8 = 0;
/// A failure: bad arguments, an unreadable file, a failed write.
pub const EXIT_FAILURE: u8 = 1;
/// The analysis ran, but some input could not be used (see the report's
/// `messages.skipped`).
pub const EXIT_INCOMPLETE: u8 = 2;

#[derive(Parser, Debug)]
#[command(
    name = "meshwatch",
    version,
    about = "Forensic replay of multi-robot spring-mesh runs through the CUSIGN and hidden-signature detectors"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Replay a recording through the detectors and report who was found
    /// inconsistent, by whom, when; signatures; object estimates.
    Analyze(crate::analyze::AnalyzeArgs),
    /// Simulate a scenario and record it as a log.
    Simulate(SimulateArgs),
    /// `analyze --spawn`: replay a recording and show it in the Rerun viewer.
    View(crate::analyze::AnalyzeArgs),
}

#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// A bundled scenario (paper_sim_n10, turtlebot_exp_n5, nominal_n10) or a scenario file.
    pub scenario: String,
    /// Where to write: a file for mcap, a new directory for the rosbag2 formats.
    #[arg(long)]
    pub out: PathBuf,
    /// mcap, rosbag2-sqlite3 or rosbag2-mcap.
    #[arg(long, default_value = "mcap")]
    pub format: Format,
    /// Noise seed (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated duration, s (default: the scenario's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Number of robots: the scenario's first N, or more on a grid.
    #[arg(long)]
    pub robots: Option<usize>,
    /// Broadcast and control rate, Hz (default: 1 / model.dt).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Override a mission key, e.g. --set detector.tau=4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Print nothing on success.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Analyze(args) => analyze(args),
        Command::Simulate(args) => simulate(args),
        Command::View(mut args) => {
            if args.viz.rrd.is_none() && args.viz.connect.is_none() {
                args.viz.spawn = true;
            }
            analyze(args)
        }
    }
}

fn analyze(args: crate::analyze::AnalyzeArgs) -> Result<ExitCode> {
    let drawing = args.viz.wanted();
    let options = meshwatch_analyze::replay::ReplayOptions {
        series: drawing,
        trails: drawing,
    };
    let outcome = crate::analyze::run(&args, options)?;
    if drawing {
        crate::view::draw(&outcome, &args.viz)?;
    }
    if !args.quiet {
        print!("{}", outcome.report.summary());
        if let Some(p) = &args.report {
            println!("report: {}", p.display());
        }
    }
    Ok(ExitCode::from(if outcome.incomplete {
        EXIT_INCOMPLETE
    } else {
        EXIT_OK
    }))
}

fn simulate(args: SimulateArgs) -> Result<ExitCode> {
    let mut scenario = Scenario::load(&args.scenario)?;
    for s in &args.sets {
        scenario.mission.set(s)?;
    }
    if let Some(rate) = args.rate {
        anyhow::ensure!(
            rate.is_finite() && rate > 0.0,
            "--rate must be a positive number of Hz, got {rate}"
        );
    }
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds, got {d}"
        );
    }
    if args.robots == Some(0) {
        anyhow::bail!("--robots must be at least 1");
    }
    let options = SimOptions {
        seed: args.seed,
        duration: args.duration,
        robots: args.robots,
        rate: args.rate,
    };
    let started = std::time::Instant::now();
    let (run, summary) = write_log(&scenario, &options, &args.out, args.format)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if !args.quiet {
        println!(
            "{}: {} robots, {:.1} s simulated, {} messages on {} topics, seed {}, {} ({:.2} s)",
            args.out.display(),
            run.names.len(),
            run.steps as f64 * run.mission.model.dt,
            summary.message_count(),
            summary.topics.len(),
            run.seed,
            args.format.name(),
            started.elapsed().as_secs_f64()
        );
        for d in &run.truth.discoveries {
            println!("  {} discovered {} at {:.1} s", d.robot, d.object, d.t_s);
        }
    }
    Ok(ExitCode::from(EXIT_OK))
}
