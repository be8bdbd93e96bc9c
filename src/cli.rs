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
    /// What a recording holds: format, robots, profile, topics and counts.
    Info(InfoArgs),
    /// Simulate a scenario and record it as a log.
    Simulate(SimulateArgs),
    /// `analyze --spawn`: replay a recording and show it in the Rerun viewer.
    View(crate::analyze::AnalyzeArgs),
    /// Replay logs under every setting of a parameter grid: detection delay,
    /// false isolations, missed attacks, the Pareto front.
    Tune(crate::tune::TuneArgs),
    /// The detectors' empirical alarm rates, MRE variances and theta on a
    /// segment known to be nominal, next to the theory, and a mission
    /// fragment with the calibrated values.
    Calibrate(crate::tune::CalibrateArgs),
}

#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    /// Recordings: .mcap files, rosbag2 directories or .db3 files.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// A directory of .msg files (repeatable).
    #[arg(long = "msg-path", value_name = "DIR")]
    pub msg_paths: Vec<PathBuf>,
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
        Command::Info(args) => info(args),
        Command::Calibrate(args) => crate::tune::calibrate(&args),
        Command::Tune(args) => {
            crate::tune::run(&args)?;
            Ok(ExitCode::from(EXIT_OK))
        }
        Command::View(mut args) => {
            if args.viz.rrd.is_none() && args.viz.connect.is_none() {
                args.viz.spawn = true;
            }
            analyze(args)
        }
    }
}

fn analyze(args: crate::analyze::AnalyzeArgs) -> Result<ExitCode> {
    let mut drawing = args.viz.drawing(&args.resolved_logs()?);
    let options = meshwatch_analyze::replay::ReplayOptions {
        series: drawing.is_some(),
        trails: drawing.is_some(),
        ..Default::default()
    };
    let outcome = crate::analyze::run(&args, options, drawing.as_mut())?;
    if let Some(drawing) = drawing {
        crate::view::finish(&outcome, drawing)?;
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

fn info(args: InfoArgs) -> Result<ExitCode> {
    let options = meshwatch_ingest::OpenOptions {
        msg_paths: args.msg_paths.clone(),
        ..Default::default()
    };
    let info = meshwatch_ingest::info::describe_with(&args.logs, &options)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&info).expect("info serialises")
        );
    } else {
        print!("{}", meshwatch_ingest::info::render(&info));
    }
    let damaged = !info.losses.is_empty() || info.accounting.skipped > 0;
    Ok(ExitCode::from(if damaged {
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
