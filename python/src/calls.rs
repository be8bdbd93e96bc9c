//! What each Python function asks of the `meshwatch` library: Python's
//! arguments as the library's options, and the library's results kept for
//! the tables. The work itself (opening logs, the mission, the replay, the
//! report, the sweep) is the library's, the same code the CLI runs; this
//! module only chooses what to ask for. It knows nothing of Python.

use std::path::PathBuf;

use anyhow::{Context, Result};
use meshwatch::{
    check_settings, decode, finish_drawing, parse_grids, sweep, sweep_plots, write_rows,
    AnalyzeOptions, MissionFile, MissionOptions, Outcome, Simulation, SweepOptions,
};
use meshwatch_analyze::{settings, PairSeries, Row};
use meshwatch_ingest::{Format, LogSource};
use meshwatch_sim::{Convention, Phases, SimOptions};
use meshwatch_viz::{DrawOptions, Drawing, Sink};

/// The crate version every report carries.
pub(crate) const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Python's recording arguments as the library's, as the CLI reads its LOG
/// arguments: `PATH`, or `NAME=PATH` for a robot's own recording. The one
/// place where Python's strings become log sources.
pub(crate) fn log_arguments(paths: &[String]) -> Result<Vec<LogSource>> {
    paths
        .iter()
        .map(|p| LogSource::parse(p).map_err(anyhow::Error::from))
        .collect()
}

/// The mission options of `mission=`, `overrides=` and `profile=`. A
/// mission given as `(name, text)` (a campaign ships the file's text to its
/// workers) is used as read; a path is read when used, as `--mission` is.
pub(crate) fn mission_options(
    file: Option<MissionArg>,
    sets: Vec<String>,
    profile: Option<String>,
) -> MissionOptions {
    MissionOptions {
        file: file.map(|f| match f {
            MissionArg::Path(p) => MissionFile::Path(p),
            MissionArg::Text(name, text) => MissionFile::Text { name, text },
        }),
        sets,
        profile,
    }
}

/// A mission file as Python gives it.
pub(crate) enum MissionArg {
    /// A path, read when used.
    Path(PathBuf),
    /// Already read: (name, text).
    Text(String, String),
}

/// `meshwatch info --json [--scan]`: the JSON text.
pub(crate) fn info(
    paths: &[String],
    msg_paths: &[PathBuf],
    scan: bool,
    mission: &MissionOptions,
) -> Result<String> {
    anyhow::ensure!(!paths.is_empty(), "no log given");
    let decoding = meshwatch::Decoding {
        msg_paths: msg_paths.to_vec(),
        mappings: mission.mappings()?,
    };
    let info = meshwatch::describe(&log_arguments(paths)?, &decoding, scan)?;
    Ok(serde_json::to_string(&info).expect("info serialises"))
}

/// What `meshwatch.simulate` was asked for.
pub(crate) struct SimulateRequest {
    pub(crate) scenario: String,
    pub(crate) out: PathBuf,
    pub(crate) format: String,
    pub(crate) sets: Vec<String>,
    pub(crate) options: SimOptions,
    pub(crate) timing: Option<String>,
    pub(crate) phases: Option<String>,
}

/// What a simulation wrote (the CLI's summary line, as fields).
pub(crate) struct Simulated {
    pub(crate) format: &'static str,
    pub(crate) robots: Vec<String>,
    pub(crate) simulated_s: f64,
    pub(crate) messages: u64,
    pub(crate) topics: usize,
    pub(crate) seed: u64,
    /// (robot, object, t_s)
    pub(crate) discoveries: Vec<(String, String, f64)>,
}

/// `meshwatch simulate`.
pub(crate) fn simulate(req: SimulateRequest) -> Result<Simulated> {
    let format: Format = req.format.parse().map_err(anyhow::Error::msg)?;
    let mut options = req.options;
    if let Some(t) = &req.timing {
        options.timing = Some(
            Convention::parse(t)
                .with_context(|| format!("timing `{t}`: expected sync, async or latency"))?,
        );
    }
    if let Some(p) = &req.phases {
        options.phases = Some(
            Phases::parse(p).with_context(|| format!("phases `{p}`: expected spread or random"))?,
        );
    }
    let simulation = Simulation::new(&req.scenario, &req.sets, options)?;
    let (run, summary) = simulation.write(&req.out, format)?;
    Ok(Simulated {
        format: format.name(),
        robots: run.names.clone(),
        simulated_s: run.steps as f64 * run.mission.model.dt,
        messages: summary.message_count(),
        topics: summary.topics.len(),
        seed: run.seed,
        discoveries: run
            .truth
            .discoveries
            .iter()
            .map(|d| (d.robot.clone(), d.object.clone(), d.t_s))
            .collect(),
    })
}

/// What `meshwatch.analyze` was asked for.
pub(crate) struct AnalyzeRequest {
    pub(crate) paths: Vec<String>,
    pub(crate) msg_paths: Vec<PathBuf>,
    pub(crate) mission: MissionOptions,
    /// Draw into this `.rrd` file, as `meshwatch analyze --rrd`.
    pub(crate) rrd: Option<PathBuf>,
    pub(crate) observer: Option<String>,
    pub(crate) residuals: bool,
    /// Keep the detector series for `Report.samples`.
    pub(crate) series: bool,
}

/// An analysis and what the tables need besides.
pub(crate) struct Analyzed {
    pub(crate) outcome: Outcome,
    /// Every pair's whole series, by (observer, subject) id (empty unless
    /// asked for).
    pub(crate) series: Vec<PairSeries>,
    /// What the `.rrd` drawing wrote: (path, bytes, entities).
    pub(crate) drawn: Option<(PathBuf, Option<u64>, usize)>,
}

/// `meshwatch analyze [--rrd FILE]`, keeping the series when asked.
pub(crate) fn analyze(req: AnalyzeRequest) -> Result<Analyzed> {
    anyhow::ensure!(!req.paths.is_empty(), "no log given");
    let logs = log_arguments(&req.paths)?;
    let mut drawing = req.rrd.as_ref().map(|p| {
        Drawing::new(
            vec![Sink::Rrd(p.clone())],
            &meshwatch::recording_name(&logs),
            DrawOptions {
                observer: req.observer.clone(),
                residuals: req.residuals,
                ..DrawOptions::default()
            },
        )
    });
    let options = AnalyzeOptions {
        logs,
        msg_paths: req.msg_paths,
        mission: req.mission,
        keep_series: req.series,
        jobs: 0,
    };
    let mut outcome = meshwatch::analyze(&options, drawing.as_mut(), &mut ())?;
    let drawn = match (drawing, req.rrd) {
        (Some(d), Some(path)) => {
            let stats = finish_drawing(&outcome, d)?;
            let s = stats.first().expect("a drawing into one sink reports one");
            Some((path, s.bytes, s.entities))
        }
        _ => None,
    };
    let series = if req.series {
        outcome.take_series()
    } else {
        Vec::new()
    };
    Ok(Analyzed {
        outcome,
        series,
        drawn,
    })
}

/// What `meshwatch.tune` was asked for.
pub(crate) struct TuneRequest {
    pub(crate) logs: Vec<String>,
    pub(crate) grids: Vec<String>,
    pub(crate) mission: MissionOptions,
    pub(crate) jobs: Option<usize>,
    pub(crate) out: Option<PathBuf>,
    pub(crate) rrd: Option<PathBuf>,
    pub(crate) png: Option<PathBuf>,
}

/// `meshwatch tune`: the rows, ranked; `out`, `rrd` and `png` written as
/// the CLI writes them.
pub(crate) fn tune(req: TuneRequest) -> Result<Vec<Row>> {
    anyhow::ensure!(!req.logs.is_empty(), "no log given");
    anyhow::ensure!(!req.grids.is_empty(), "no grid given");
    let paths = log_arguments(&req.logs)?;
    let grids = parse_grids(&req.grids)?;
    let all = settings(&grids);
    let logs = decode(&paths, &req.mission)?;
    check_settings(&logs[0], &req.mission, &all)?;
    let plots = req.rrd.is_some() || req.png.is_some();
    let options = SweepOptions {
        mission: req.mission,
        plots,
        jobs: req.jobs,
    };
    let swept = sweep(&logs, &all, &options, &|_, _| {})?;
    if let Some(out) = &req.out {
        write_rows(&swept.rows, out)?;
    }
    if plots {
        let plots = sweep_plots(&logs[0], &paths, &grids, &options.mission, &all)?;
        let sweep = plots.of(&swept);
        if let Some(rrd) = &req.rrd {
            meshwatch_viz::draw_sweep(&sweep, rrd)?;
        }
        if let Some(dir) = &req.png {
            meshwatch_viz::sweep_pngs(&sweep, dir)?;
        }
    }
    Ok(swept.rows)
}
