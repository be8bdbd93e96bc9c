//! `meshwatch tune`: every setting of a parameter grid replayed over every
//! log. Logs are decoded once; settings run in parallel over the cores.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use meshwatch::{
    check_settings, decode, parse_grids, sweep, sweep_plots, write_rows, SweepOptions,
};
use meshwatch_analyze::{settings, to_csv, Row};
use meshwatch_ingest::LogSource;

use crate::mission_args::MissionArgs;
use crate::out::{say, sayln};

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct TuneArgs {
    /// Recordings to replay under every setting, each on its own (NAME=PATH
    /// as for analyze).
    #[arg(required = true, value_parser = LogSource::parse)]
    pub logs: Vec<LogSource>,
    /// KEY=V1,V2,... or KEY=A..B:STEP over detector.*, signature.* or model
    /// keys (repeatable: the settings are the Cartesian product).
    #[arg(long = "grid", value_name = "KEY=VALUES", required = true)]
    pub grids: Vec<String>,
    /// Write the table here: .csv or .json.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Draw the sweep into this .rrd file (Rerun): the trade-off of detection
    /// delay against false isolations, and the alarm rates of nominal pairs
    /// against their bounds.
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Write the same plots as PNG files into this directory (made if
    /// missing): tradeoff.png and alarm_rates.png.
    #[arg(long, value_name = "DIR")]
    pub png: Option<PathBuf>,
    /// The mission of every setting, before the grid's keys.
    #[command(flatten)]
    pub mission: MissionArgs,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// No table, no progress.
    #[arg(long, short)]
    pub quiet: bool,
}

impl TuneArgs {
    /// Whether the sweep is drawn: then every replay keeps its series, for
    /// the alarm-rate distributions.
    fn plots(&self) -> bool {
        self.rrd.is_some() || self.png.is_some()
    }
}

/// Runs the sweep; writes and prints the table and the plots asked for.
pub(crate) fn run(args: &TuneArgs) -> Result<Vec<Row>> {
    let grids = parse_grids(&args.grids)?;
    let all = settings(&grids);
    let started = Instant::now();
    let mission = args.mission.options();
    let logs = decode(&args.logs, &mission)?;
    let decoded = started.elapsed();
    // Check every setting against the first log's mission before the sweep,
    // so that a bad grid value fails at once, naming its key.
    check_settings(&logs[0], &mission, &all)?;
    let total = all.len() * logs.len();
    let terminal = !args.quiet && std::io::stderr().is_terminal();
    let bar = if terminal {
        let b = indicatif::ProgressBar::new(total as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} tuning {wide_bar} {pos}/{len} replays, {eta} left",
            )
            .expect("the template is valid"),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let options = SweepOptions {
        mission,
        plots: args.plots(),
        jobs: args.jobs,
    };
    let progress = |n: usize, total: usize| {
        bar.set_position(n as u64);
        if !terminal && !args.quiet && (n.is_multiple_of(10) || n == total) {
            eprintln!(
                "tune: {n}/{total} replays, {:.1} s",
                started.elapsed().as_secs_f64()
            );
        }
    };
    let swept = sweep(&logs, &all, &options, &progress);
    bar.finish_and_clear();
    let swept = swept?;
    if let Some(out) = &args.out {
        write_rows(&swept.rows, out)?;
    }
    if args.plots() {
        let plots = sweep_plots(&logs[0], &args.logs, &grids, &options.mission, &all)?;
        let sweep = plots.of(&swept);
        if let Some(rrd) = &args.rrd {
            let stats = meshwatch_viz::draw_sweep(&sweep, rrd)?;
            if !args.quiet {
                eprintln!(
                    "wrote {} ({} settings, {} distributions, {} bytes)",
                    rrd.display(),
                    stats.settings,
                    stats.distributions,
                    stats.bytes
                );
            }
        }
        if let Some(dir) = &args.png {
            for path in meshwatch_viz::sweep_pngs(&sweep, dir)? {
                if !args.quiet {
                    eprintln!("wrote {}", path.display());
                }
            }
        }
    }
    if !args.quiet {
        say!("{}", to_csv(&swept.rows).replace(',', "\t"))?;
        sayln!(
            "{} settings x {} logs: decoded once in {:.2} s, replayed in {:.2} s",
            all.len(),
            logs.len(),
            decoded.as_secs_f64(),
            (started.elapsed() - decoded).as_secs_f64()
        )?;
        let unscored: Vec<&str> = logs
            .iter()
            .filter(|l| l.info.truth.is_none())
            .map(|l| l.info.path.as_str())
            .collect();
        if !unscored.is_empty() {
            sayln!(
                "note: {} of {} logs carry no ground truth ({}): their isolations are counted \
                 (column isolated) but cannot be scored, so detected, missed, false isolations \
                 and delays come from the {} scored logs only{}",
                unscored.len(),
                logs.len(),
                unscored.join(", "),
                logs.len() - unscored.len(),
                if unscored.len() == logs.len() {
                    "; with none, no setting is on the Pareto front"
                } else {
                    ""
                }
            )?;
        }
    }
    Ok(swept.rows)
}
