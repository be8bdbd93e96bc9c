//! The sweep of `meshwatch tune`: every setting of a parameter grid
//! replayed over every log, each log decoded once, the settings in parallel
//! over the cores; the table's rows measured and ranked by
//! meshwatch-analyze, and the plots' inputs.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use anyhow::{Context, Result};
use meshwatch_analyze::{
    measure, rank, to_csv, Grid, Mission, RateDistribution, ReplayOptions, Report, ReportInput, Row,
};
use meshwatch_ingest::{write_atomically, LogSource};
use rayon::prelude::*;

use crate::load::{load, opening_in_memory, Decoding, Loaded};
use crate::mission::MissionOptions;

/// One setting of a grid: `(key, value)` per grid, in grid order.
pub type Setting = Vec<(String, String)>;

/// `KEY=V1,V2,...` or `KEY=A..B:STEP` specs as grids.
pub fn parse_grids(specs: &[String]) -> Result<Vec<Grid>> {
    specs
        .iter()
        .map(|g| Grid::parse(g).map_err(anyhow::Error::msg))
        .collect()
}

/// Decodes every recording into memory (the reader's errors name the file),
/// with the mappings of `mission`'s file and overrides.
pub fn decode(sources: &[LogSource], mission: &MissionOptions) -> Result<Vec<Loaded>> {
    let decoding = Decoding {
        mappings: mission.mappings()?,
        ..Decoding::default()
    };
    sources.iter().map(|s| load(s, &decoding)).collect()
}

/// Checks every setting against `log`'s mission and the overrides (not the
/// mission file), so that a bad grid value fails before the sweep, naming
/// its key.
pub fn check_settings(log: &Loaded, mission: &MissionOptions, all: &[Setting]) -> Result<()> {
    for s in all {
        Mission::layered(
            log.info.embedded_mission.as_deref(),
            None,
            &mission.sets_with(s),
        )?;
    }
    Ok(())
}

/// How every replay of a sweep is run.
#[derive(Clone, Debug, Default)]
pub struct SweepOptions {
    /// The mission of every setting, before the grid's keys.
    pub mission: MissionOptions,
    /// Keep every replay's series, for the alarm-rate distributions the
    /// plots draw ([`Swept::rates`]).
    pub plots: bool,
    /// Worker threads (default: one per core).
    pub jobs: Option<usize>,
}

/// Replays one decoded log under one setting; with `plots`, also the alarm
/// rates of its nominal pairs.
pub fn replay_one(
    log: &Loaded,
    mission: &MissionOptions,
    setting: &[(String, String)],
    plots: bool,
) -> Result<(Report, Option<RateDistribution>)> {
    let mut setup = mission.setup(&log.info, setting)?;
    let profile = mission.profile(&log.info)?;
    let opening = opening_in_memory(log, &setup, profile);
    opening.apply(&mut setup);
    let setup = Arc::new(setup);
    let analysis = log.replay(
        setup.clone(),
        profile,
        ReplayOptions {
            series: plots,
            clocks: opening.clocks,
            ..ReplayOptions::default()
        },
    );
    let rates = plots.then(|| {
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
            noise_fit: opening.noise.as_ref(),
        },
    );
    Ok((report, rates))
}

/// A thread pool of `jobs` threads (default: one per core).
pub(crate) fn pool(jobs: Option<usize>) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .context("starting the worker threads")
}

/// What a sweep measured.
pub struct Swept {
    /// One row per setting, ranked (the Pareto front first).
    pub rows: Vec<Row>,
    /// With [`SweepOptions::plots`]: per setting, the alarm rates of the
    /// nominal pairs over every log.
    pub rates: Vec<RateDistribution>,
}

/// Replays every log under every setting (the settings in parallel) and
/// ranks the rows. `progress(done, total)` is called after each replay.
pub fn sweep(
    logs: &[Loaded],
    all: &[Setting],
    options: &SweepOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Swept> {
    let total = all.len() * logs.len();
    let done = AtomicUsize::new(0);
    let results: Vec<Result<(Row, Option<RateDistribution>)>> = pool(options.jobs)?.install(|| {
        all.par_iter()
            .map(|setting| {
                let reports = logs
                    .iter()
                    .map(|log| {
                        let r = replay_one(log, &options.mission, setting, options.plots);
                        progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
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
    let (mut rows, rates): (Vec<Row>, Vec<Option<RateDistribution>>) = results
        .into_iter()
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .unzip();
    rank(&mut rows);
    Ok(Swept {
        rows,
        rates: rates.into_iter().flatten().collect(),
    })
}

/// The rows as `out`'s extension asks: `.csv` or `.json`.
pub fn rows_file(rows: &[Row], out: &Path) -> Result<Vec<u8>> {
    Ok(match out.extension().and_then(|e| e.to_str()) {
        Some("json") => serde_json::to_vec_pretty(rows).expect("rows serialise"),
        Some("csv") => to_csv(rows).into_bytes(),
        _ => anyhow::bail!("--out {}: expected a .csv or .json file", out.display()),
    })
}

/// Writes the rows to `out` ([`rows_file`]), atomically.
pub fn write_rows(rows: &[Row], out: &Path) -> Result<()> {
    write_atomically(out, &rows_file(rows, out)?)?;
    Ok(())
}

/// What the plots of a sweep need besides its rows and rates.
pub struct SweepPlots {
    /// The settings of the grid that leave the mission as it is (the
    /// overrides and the mission file applied, the grid not): the defaults
    /// the plots mark.
    pub defaults: Vec<BTreeMap<String, String>>,
    /// The recording's name: the grid's keys and the logs' file names.
    pub name: String,
}

impl SweepPlots {
    /// The plots' input (meshwatch-viz's `draw_sweep` and `sweep_pngs`).
    pub fn of<'a>(&'a self, swept: &'a Swept) -> meshwatch_viz::Sweep<'a> {
        meshwatch_viz::Sweep {
            rows: &swept.rows,
            rates: &swept.rates,
            defaults: &self.defaults,
            name: &self.name,
        }
    }
}

/// The plots' defaults (against `log`'s mission) and name.
pub fn sweep_plots(
    log: &Loaded,
    sources: &[LogSource],
    grids: &[Grid],
    mission: &MissionOptions,
    all: &[Setting],
) -> Result<SweepPlots> {
    Ok(SweepPlots {
        defaults: default_settings(log, mission, all)?,
        name: sweep_name(sources, grids),
    })
}

fn default_settings(
    log: &Loaded,
    mission: &MissionOptions,
    all: &[Setting],
) -> Result<Vec<BTreeMap<String, String>>> {
    let file = mission.file_text()?;
    let layered = |sets: &[String]| {
        Mission::layered(log.info.embedded_mission.as_deref(), file.as_deref(), sets)
    };
    let base = layered(&mission.sets)?;
    let mut defaults = Vec::new();
    for s in all {
        if layered(&mission.sets_with(s))? == base {
            defaults.push(s.iter().cloned().collect());
        }
    }
    Ok(defaults)
}

fn sweep_name(logs: &[LogSource], grids: &[Grid]) -> String {
    let names: Vec<String> = logs
        .iter()
        .map(|l| {
            l.path.file_name().map_or_else(
                || l.path.display().to_string(),
                |n| n.to_string_lossy().into(),
            )
        })
        .collect();
    let keys: Vec<&str> = grids.iter().map(|g| g.key.as_str()).collect();
    format!("tune {} over {}", keys.join(" x "), names.join(", "))
}
