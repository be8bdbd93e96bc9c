//! `meshwatch calibrate`: the detectors' empirical behaviour on a segment
//! known to be nominal, next to the Markov chain's, and a mission fragment.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use meshwatch::{load, opening_in_memory};
use meshwatch_analyze::ReplayOptions;
use meshwatch_ingest::{write_atomically, LogSource};

use crate::mission_args::MissionArgs;
use crate::out::say;

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct CalibrateArgs {
    /// A recording with a segment known to be nominal (NAME=PATH as for
    /// analyze).
    #[arg(value_parser = LogSource::parse)]
    pub log: LogSource,
    /// Start of the nominal segment, s from the log's first message.
    #[arg(long, default_value_t = 0.0)]
    pub from: f64,
    /// End of the segment (default: the end of the log).
    #[arg(long)]
    pub to: Option<f64>,
    #[command(flatten)]
    pub mission: MissionArgs,
    /// Write the calibration as JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Replays the segment and prints (and writes) the calibration.
pub(crate) fn run(args: &CalibrateArgs) -> Result<std::process::ExitCode> {
    let mission = args.mission.options();
    let decoding = meshwatch::Decoding {
        mappings: mission.mappings()?,
        ..Default::default()
    };
    let log = load(&args.log, &decoding)?;
    let mut setup = mission.setup(&log.info, &[])?;
    let profile = mission.profile(&log.info)?;
    let opening = opening_in_memory(&log, &setup, profile);
    opening.apply(&mut setup);
    let setup = Arc::new(setup);
    let to = args.to.unwrap_or(f64::INFINITY);
    anyhow::ensure!(to > args.from, "--to must come after --from");
    let analysis = log.replay(
        setup.clone(),
        profile,
        ReplayOptions {
            window: Some((args.from, to)),
            clocks: opening.clocks,
            ..Default::default()
        },
    );
    let stats = analysis.window_stats.expect("a window was asked for");
    let end = to.min(analysis.end_s);
    if stats.samples.iter().all(|&n| n == 0) {
        let robots = &log.info.robots;
        let why = if robots.len() < 2 {
            format!(
                "the log has {} robot{} ({}), and an observer needs a teammate to judge",
                robots.len(),
                if robots.len() == 1 { "" } else { "s" },
                robots.join(", ")
            )
        } else if analysis.monitored.values().any(|&n| n > 0) {
            format!(
                "each pair's first {} samples (3 ell) are left out while its detectors settle, \
                 and no pair had more within the segment: end it later",
                (3.0 * setup.mission.detector.ell) as u64
            )
        } else {
            "no observer computed a teammate's residual there (`meshwatch analyze` counts \
             the messages that gave none under messages.no_residual)"
                .to_string()
        };
        anyhow::bail!(
            "{}: no alarm-rate sample from {:.1} s to {:.1} s, so nothing to calibrate: {why}",
            log.info.path,
            args.from,
            end.max(args.from)
        );
    }
    let c = meshwatch_analyze::Calibration::new(&stats, &setup, args.from, end);
    anyhow::ensure!(
        !c.fragment.contains("NaN") && !c.fragment.contains("inf"),
        "{}: the segment from {:.1} s to {:.1} s gives no usable calibration (its fragment \
         would read {:?}): widen the segment",
        log.info.path,
        args.from,
        end,
        c.fragment.trim()
    );
    say!("{}", c.render())?;
    if let Some(out) = &args.out {
        write_atomically(out, &serde_json::to_vec_pretty(&c).expect("serialises"))?;
    }
    Ok(std::process::ExitCode::SUCCESS)
}
