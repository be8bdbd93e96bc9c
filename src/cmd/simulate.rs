//! `meshwatch simulate`: a scenario staged by `meshwatch-sim` and recorded.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use meshwatch::Simulation;
use meshwatch_ingest::Format;
use meshwatch_sim::SimOptions;
use meshwatch_sim::{Convention, Phases};

use crate::exit;
use crate::out::sayln;

#[derive(clap::Args, Debug)]
pub(crate) struct SimulateArgs {
    /// A bundled scenario (paper_sim_n10, turtlebot_exp_n5, nominal_n10,
    /// settled_attack_n6, link_attack_n6) or a scenario file.
    pub(crate) scenario: String,
    /// Where to write: a file for mcap, a new directory for the rosbag2 formats.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// mcap, rosbag2-sqlite3 or rosbag2-mcap.
    #[arg(long, default_value = "mcap")]
    pub(crate) format: Format,
    /// Noise seed (default: the scenario's).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Simulated duration, s (default: the scenario's).
    #[arg(long)]
    pub(crate) duration: Option<f64>,
    /// Number of robots: the scenario's first N, or more on a grid.
    #[arg(long)]
    pub(crate) robots: Option<usize>,
    /// Broadcast and control rate, Hz (default: 1 / model.dt).
    #[arg(long)]
    pub(crate) rate: Option<f64>,
    /// The robots' timing convention: sync (the paper: every control uses
    /// the broadcasts of its own step), async (each robot ticks at a phase of
    /// its own and uses its teammates' latest broadcasts) or latency
    /// (the broadcasts of `--latency-steps` steps before). Default: the
    /// scenario's `[fleet] timing`, else sync.
    #[arg(long, value_parser = parse_convention)]
    pub(crate) timing: Option<Convention>,
    /// Steps of latency with `--timing latency` (1 to 3).
    #[arg(long)]
    pub(crate) latency_steps: Option<u32>,
    /// Async phases: spread (robot i at i dt / N) or random (seeded).
    #[arg(long, value_parser = parse_phases)]
    pub(crate) phases: Option<Phases>,
    /// Async: each tick jittered uniformly by up to this many ms.
    #[arg(long)]
    pub(crate) jitter_ms: Option<f64>,
    /// Each broadcast lost for each receiver with this probability; a
    /// receiver keeps using the latest it got (up to `[fleet] max_age`).
    #[arg(long)]
    pub(crate) packet_loss: Option<f64>,
    /// Override a mission key, e.g. --set detector.tau=4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) sets: Vec<String>,
    /// Print nothing on success.
    #[arg(long, short)]
    pub(crate) quiet: bool,
}

/// Simulates and writes the log; prints what was written.
pub(crate) fn run(args: &SimulateArgs) -> Result<ExitCode> {
    let options = SimOptions {
        seed: args.seed,
        duration: args.duration,
        robots: args.robots,
        rate: args.rate,
        timing: args.timing,
        latency_steps: args.latency_steps,
        phases: args.phases,
        jitter_ms: args.jitter_ms,
        packet_loss: args.packet_loss,
    };
    let simulation = Simulation::new(&args.scenario, &args.sets, options)?;
    let started = std::time::Instant::now();
    let (run, summary) = simulation.write(&args.out, args.format)?;
    if !args.quiet {
        sayln!(
            "{}: {} robots, {:.1} s simulated, {} messages on {} topics, seed {}, {} ({:.2} s)",
            args.out.display(),
            run.names.len(),
            run.steps as f64 * run.mission.model.dt,
            summary.message_count(),
            summary.topics.len(),
            run.seed,
            args.format.name(),
            started.elapsed().as_secs_f64()
        )?;
        for d in &run.truth.discoveries {
            sayln!("  {} discovered {} at {:.1} s", d.robot, d.object, d.t_s)?;
        }
    }
    Ok(ExitCode::from(exit::OK))
}

fn parse_convention(text: &str) -> Result<Convention, String> {
    Convention::parse(text).ok_or_else(|| format!("`{text}`: expected sync, async or latency"))
}

fn parse_phases(text: &str) -> Result<Phases, String> {
    match text {
        "spread" => Ok(Phases::Spread),
        "random" => Ok(Phases::Random),
        _ => Err(format!("`{text}`: expected spread or random")),
    }
}
