//! `meshwatch tune`: every setting of a parameter grid replayed over every
//! log. Logs are decoded once; settings run in parallel over the cores.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use meshwatch_analyze::{measure, rank, settings, to_csv, Grid, RateDistribution, Row};
use meshwatch_analyze::{Replay, ReplayOptions, RobotTable};
use meshwatch_analyze::{Report, ReportInput};
use meshwatch_ingest::write_atomically;
use rayon::prelude::*;

use crate::load::{load, opening_in_memory, Loaded};
use crate::mission_args::MissionArgs;

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct TuneArgs {
    /// Recordings to replay under every setting.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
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

/// Replays one decoded log under one setting; with plots, also the alarm
/// rates of its nominal pairs.
fn replay_one(
    log: &Loaded,
    args: &TuneArgs,
    setting: &[(String, String)],
) -> Result<(Report, Option<RateDistribution>)> {
    let mut setup = args.mission.setup(&log.info, setting)?;
    let profile = args.mission.profile(&log.info)?;
    let opening = opening_in_memory(log, &setup, profile);
    opening.apply(&mut setup);
    let setup = Arc::new(setup);
    let mut replay = Replay::new(
        setup.clone(),
        profile,
        RobotTable::new(&log.info.robots),
        log.start_ns,
        ReplayOptions {
            series: args.plots(),
            clocks: opening.clocks,
            ..ReplayOptions::default()
        },
    );
    for e in &log.events {
        e.replay_into(&mut replay);
    }
    let analysis = replay.finish();
    let rates = args.plots().then(|| {
        let mut d = RateDistribution::new(setting);
        d.add(&log.info.path, &analysis, &setup, log.info.truth.as_ref());
        d
    });
    let report = Report::build(
        &analysis,
        &setup,
        ReportInput {
            logs: vec![log.info.path.clone()],
            read: log.read,
            unread: &log.unread,
            truth: log.info.truth.as_ref(),
            timing_fit: opening.timing.as_ref(),
        },
    );
    Ok((report, rates))
}

/// Runs the sweep; writes and prints the table and the plots asked for.
pub(crate) fn run(args: &TuneArgs) -> Result<Vec<Row>> {
    let grids: Vec<Grid> = args
        .grids
        .iter()
        .map(|g| Grid::parse(g).map_err(anyhow::Error::msg))
        .collect::<Result<_>>()?;
    let all = settings(&grids);
    let started = Instant::now();
    let logs: Vec<Loaded> = args
        .logs
        .iter()
        .map(|p| load(p).with_context(|| format!("decoding {}", p.display())))
        .collect::<Result<_>>()?;
    let decoded = started.elapsed();
    // Check every setting against the first log's mission before the sweep,
    // so that a bad grid value fails at once, naming its key.
    for s in &all {
        meshwatch_analyze::Mission::layered(
            logs[0].info.embedded_mission.as_deref(),
            None,
            &args.mission.sets_with(s),
        )?;
    }
    let total = all.len() * logs.len();
    let done = AtomicUsize::new(0);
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
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.unwrap_or(0))
        .build()
        .context("starting the worker threads")?;
    let results: Vec<Result<(Row, Option<RateDistribution>)>> = pool.install(|| {
        all.par_iter()
            .map(|setting| {
                let reports = logs
                    .iter()
                    .map(|log| {
                        let r = replay_one(log, args, setting);
                        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                        bar.set_position(n as u64);
                        if !terminal && !args.quiet && (n.is_multiple_of(10) || n == total) {
                            eprintln!(
                                "tune: {n}/{total} replays, {:.1} s",
                                started.elapsed().as_secs_f64()
                            );
                        }
                        r
                    })
                    .collect::<Result<Vec<_>>>()?;
                let (reports, parts): (Vec<Report>, Vec<_>) = reports.into_iter().unzip();
                let rates = parts.into_iter().flatten().reduce(|mut a, b| {
                    a.merge(b);
                    a
                });
                Ok((measure(setting, &reports), rates))
            })
            .collect()
    });
    bar.finish_and_clear();
    let (mut rows, rates): (Vec<Row>, Vec<Option<RateDistribution>>) = results
        .into_iter()
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .unzip();
    let rates: Vec<RateDistribution> = rates.into_iter().flatten().collect();
    rank(&mut rows);
    if let Some(out) = &args.out {
        let bytes = match out.extension().and_then(|e| e.to_str()) {
            Some("json") => serde_json::to_vec_pretty(&rows).expect("rows serialise"),
            Some("csv") => to_csv(&rows).into_bytes(),
            _ => anyhow::bail!("--out {}: expected a .csv or .json file", out.display()),
        };
        write_atomically(out, &bytes)?;
    }
    if args.plots() {
        let defaults = default_settings(&logs[0], args, &all)?;
        let name = sweep_name(&args.logs, &grids);
        let sweep = meshwatch_viz::Sweep {
            rows: &rows,
            rates: &rates,
            defaults: &defaults,
            name: &name,
        };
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
        print!("{}", to_csv(&rows).replace(',', "\t"));
        println!(
            "{} settings x {} logs: decoded once in {:.2} s, replayed in {:.2} s",
            all.len(),
            logs.len(),
            decoded.as_secs_f64(),
            (started.elapsed() - decoded).as_secs_f64()
        );
    }
    Ok(rows)
}

/// The settings of the grid that leave the mission as it is (`--set` and
/// the mission file applied, the grid not): the defaults the plots mark.
fn default_settings(
    log: &Loaded,
    args: &TuneArgs,
    all: &[Vec<(String, String)>],
) -> Result<Vec<std::collections::BTreeMap<String, String>>> {
    let file = args.mission.file_text()?;
    let layered = |sets: &[String]| {
        meshwatch_analyze::Mission::layered(
            log.info.embedded_mission.as_deref(),
            file.as_deref(),
            sets,
        )
    };
    let base = layered(&args.mission.sets)?;
    let mut defaults = Vec::new();
    for s in all {
        if layered(&args.mission.sets_with(s))? == base {
            defaults.push(s.iter().cloned().collect());
        }
    }
    Ok(defaults)
}

/// The recording's name: the logs' file names and the grid's keys.
fn sweep_name(logs: &[PathBuf], grids: &[Grid]) -> String {
    let names: Vec<String> = logs
        .iter()
        .map(|p| {
            p.file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into())
        })
        .collect();
    let keys: Vec<&str> = grids.iter().map(|g| g.key.as_str()).collect();
    format!("tune {} over {}", keys.join(" x "), names.join(", "))
}
