//! `meshwatch tune`: every setting of a parameter grid replayed over every
//! log. Logs are decoded once; settings run in parallel over the cores.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use meshwatch_analyze::replay::{Replay, ReplayOptions, RobotTable};
use meshwatch_analyze::report::{Report, ReportInput};
use meshwatch_analyze::tune::{mark_pareto, measure, settings, to_csv, Grid, Row};
use rayon::prelude::*;

use crate::analyze::resolve_mission;
use crate::load::{load, Loaded};
use crate::output::write_atomically;

#[derive(clap::Args, Debug, Clone)]
pub struct TuneArgs {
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
    /// A mission file over the ones the logs embed.
    #[arg(long)]
    pub mission: Option<PathBuf>,
    /// Fixed overrides applied to every setting (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Input profile: received or odometry (default: per log).
    #[arg(long)]
    pub profile: Option<String>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// No table, no progress.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Replays one decoded log under one setting.
fn replay_one(log: &Loaded, args: &TuneArgs, setting: &[(String, String)]) -> Result<Report> {
    let mut sets = args.sets.clone();
    sets.extend(setting.iter().map(|(k, v)| format!("{k}={v}")));
    let setup = Arc::new(resolve_mission(&log.info, args.mission.as_deref(), &sets)?);
    let profile = log.info.profile(args.profile.as_deref())?;
    let mut replay = Replay::new(
        setup.clone(),
        profile,
        RobotTable::new(&log.info.robots),
        log.start_ns,
        ReplayOptions::default(),
    );
    for e in &log.events {
        e.replay_into(&mut replay);
    }
    let analysis = replay.finish();
    Ok(Report::build(
        &analysis,
        &setup,
        ReportInput {
            logs: vec![log.info.path.clone()],
            read: log.read,
            unread: &log.unread,
            truth: log.info.truth.as_ref(),
        },
    ))
}

pub fn run(args: &TuneArgs) -> Result<Vec<Row>> {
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
        let mut sets = args.sets.clone();
        sets.extend(s.iter().map(|(k, v)| format!("{k}={v}")));
        meshwatch_analyze::mission::Mission::layered(
            logs[0].info.embedded_mission.as_deref(),
            None,
            &sets,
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
    let results: Vec<Result<Row>> = pool.install(|| {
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
                    .collect::<Result<Vec<Report>>>()?;
                Ok(measure(setting, &reports))
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut rows: Vec<Row> = results.into_iter().collect::<Result<_>>()?;
    mark_pareto(&mut rows);
    rows.sort_by(|a, b| {
        b.pareto
            .cmp(&a.pareto)
            .then(a.missed.cmp(&b.missed))
            .then(
                a.false_isolations_per_pair_hour
                    .total_cmp(&b.false_isolations_per_pair_hour),
            )
            .then(
                a.median_detection_delay_s
                    .unwrap_or(0.0)
                    .total_cmp(&b.median_detection_delay_s.unwrap_or(0.0)),
            )
    });
    if let Some(out) = &args.out {
        let bytes = match out.extension().and_then(|e| e.to_str()) {
            Some("json") => serde_json::to_vec_pretty(&rows).expect("rows serialise"),
            Some("csv") => to_csv(&rows).into_bytes(),
            _ => anyhow::bail!("--out {}: expected a .csv or .json file", out.display()),
        };
        write_atomically(out, &bytes)?;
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

#[derive(clap::Args, Debug, Clone)]
pub struct CalibrateArgs {
    /// A recording with a segment known to be nominal.
    pub log: PathBuf,
    /// Start of the nominal segment, s from the log's first message.
    #[arg(long, default_value_t = 0.0)]
    pub from: f64,
    /// End of the segment (default: the end of the log).
    #[arg(long)]
    pub to: Option<f64>,
    /// A mission file over the one the log embeds.
    #[arg(long)]
    pub mission: Option<PathBuf>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Input profile: received or odometry.
    #[arg(long)]
    pub profile: Option<String>,
    /// Write the calibration as JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn calibrate(args: &CalibrateArgs) -> Result<std::process::ExitCode> {
    let log = load(&args.log).with_context(|| format!("decoding {}", args.log.display()))?;
    let setup = Arc::new(resolve_mission(
        &log.info,
        args.mission.as_deref(),
        &args.sets,
    )?);
    let to = args.to.unwrap_or(f64::INFINITY);
    anyhow::ensure!(to > args.from, "--to must come after --from");
    let mut replay = Replay::new(
        setup.clone(),
        log.info.profile(args.profile.as_deref())?,
        RobotTable::new(&log.info.robots),
        log.start_ns,
        ReplayOptions {
            window: Some((args.from, to)),
            ..Default::default()
        },
    );
    for e in &log.events {
        e.replay_into(&mut replay);
    }
    let analysis = replay.finish();
    let stats = analysis.window_stats.expect("a window was asked for");
    let c = meshwatch_analyze::tune::Calibration::new(
        &stats,
        &setup,
        args.from,
        to.min(analysis.end_s),
    );
    print!("{}", c.render());
    if let Some(out) = &args.out {
        write_atomically(out, &serde_json::to_vec_pretty(&c).expect("serialises"))?;
    }
    Ok(std::process::ExitCode::SUCCESS)
}
