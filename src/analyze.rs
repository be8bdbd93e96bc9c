//! `meshwatch analyze`: read the logs, replay them, report.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use meshwatch_analyze::mission::Mission;
use meshwatch_analyze::replay::{Analysis, MessageUse, Profile, Replay, ReplayOptions, RobotTable};
use meshwatch_analyze::report::{Report, ReportInput};
use meshwatch_analyze::schema::TopicRole;
use meshwatch_analyze::setup::DetectorSetup;
use meshwatch_analyze::truth::GroundTruth;
use meshwatch_ingest::LogReader;

use crate::load::{classify, open_log, reader_losses, Classified, LogInfo};
use crate::output::write_atomically;

/// What `analyze` was asked to do.
#[derive(clap::Args, Debug, Clone)]
pub struct AnalyzeArgs {
    /// Recordings: .mcap files, rosbag2 directories or .db3 files. Default:
    /// the bundled paper_sim_n10 sample.
    pub logs: Vec<PathBuf>,
    /// A mission file (TOML) over the one the log embeds.
    #[arg(long)]
    pub mission: Option<PathBuf>,
    /// Override a mission key, e.g. --set detector.tau=4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Write the JSON report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Input profile: received or odometry (default: received when the log
    /// has /<r>/received topics).
    #[arg(long)]
    pub profile: Option<String>,
    /// A directory of .msg files for types the recording carries no
    /// definition of (repeatable).
    #[arg(long = "msg-path", value_name = "DIR")]
    pub msg_paths: Vec<PathBuf>,
    /// No summary, no progress.
    #[arg(long, short)]
    pub quiet: bool,
    #[command(flatten)]
    pub viz: crate::view::VizArgs,
}

/// A finished analysis with everything around it.
#[allow(dead_code)] // `view` and `--rrd` draw from the analysis (meshwatch-viz)
pub struct Outcome {
    pub analysis: Analysis,
    pub report: Report,
    pub setup: Arc<DetectorSetup>,
    pub truth: Option<GroundTruth>,
    /// Some input could not be used.
    pub incomplete: bool,
}

/// The bundled sample the README's first command analyses.
pub fn bundled_sample() -> Result<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_logs/paper_sim_n10.mcap");
    anyhow::ensure!(
        path.exists(),
        "no log given and the bundled sample {} is missing (regenerate it: meshwatch simulate paper_sim_n10 --seed 1 --out {})",
        path.display(),
        path.display()
    );
    Ok(path)
}

/// Reads, replays and reports.
pub fn run(args: &AnalyzeArgs, options: ReplayOptions) -> Result<Outcome> {
    let logs = if args.logs.is_empty() {
        vec![bundled_sample()?]
    } else {
        args.logs.clone()
    };
    let (reader, info) = open_log(&logs, &args.msg_paths)?;
    let setup = Arc::new(resolve_mission(&info, args.mission.as_deref(), &args.sets)?);
    let profile = info.profile(args.profile.as_deref())?;
    let progress = progress_bar(args.quiet, info.declared);
    let (analysis, read, mut unread, reader) = replay(
        reader,
        setup.clone(),
        profile,
        RobotTable::new(&info.robots),
        options,
        &progress,
    )?;
    progress.finish_and_clear();
    reader_losses(&reader, &mut unread);
    let report = Report::build(
        &analysis,
        &setup,
        ReportInput {
            logs: logs.iter().map(|p| p.display().to_string()).collect(),
            read,
            unread: &unread,
            truth: info.truth.as_ref(),
        },
    );
    let incomplete = report
        .messages
        .skipped
        .keys()
        .any(|reason| !reason.starts_with("ignored"));
    if let Some(out) = &args.report {
        let json = serde_json::to_vec_pretty(&report).expect("a report serialises");
        write_atomically(out, &json)?;
    }
    Ok(Outcome {
        analysis,
        report,
        setup,
        truth: info.truth,
        incomplete,
    })
}

/// The mission in force: the log's, then the file's, then `--set`.
pub fn resolve_mission(
    info: &LogInfo,
    file: Option<&Path>,
    sets: &[String],
) -> Result<DetectorSetup> {
    let text = match file {
        Some(p) => {
            Some(std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?)
        }
        None => None,
    };
    let mission = Mission::layered(info.embedded_mission.as_deref(), text.as_deref(), sets)
        .with_context(|| match file {
            Some(p) => format!(
                "mission (embedded in {}, then {}, then --set)",
                info.path,
                p.display()
            ),
            None => format!("mission (embedded in {}, then --set)", info.path),
        })?;
    Ok(DetectorSetup::new(&mission))
}

fn progress_bar(quiet: bool, total: Option<u64>) -> indicatif::ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = match total {
        Some(n) => indicatif::ProgressBar::new(n),
        None => indicatif::ProgressBar::new_spinner(),
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} {msg} {wide_bar} {pos}/{len} messages, {eta} left",
        )
        .expect("the template is valid"),
    );
    bar.set_message("replaying");
    bar
}

type Replayed = (Analysis, u64, MessageUse, LogReader);

fn replay(
    mut reader: LogReader,
    setup: Arc<DetectorSetup>,
    profile: Profile,
    robots: RobotTable,
    options: ReplayOptions,
    progress: &indicatif::ProgressBar,
) -> Result<Replayed> {
    let mut replay: Option<Replay> = None;
    let mut unread = MessageUse::default();
    let mut read = 0u64;
    let mut roles: BTreeMap<Arc<str>, Option<TopicRole>> = BTreeMap::new();
    for record in &mut reader {
        let record = record?;
        read += 1;
        if read.is_multiple_of(4096) {
            progress.set_position(read);
        }
        let replay = replay.get_or_insert_with(|| {
            Replay::new(
                setup.clone(),
                profile,
                robots.clone(),
                record.log_time_ns,
                options.clone(),
            )
        });
        let role = roles
            .entry(record.topic.clone())
            .or_insert_with(|| TopicRole::classify(&record.topic));
        let event = match classify(role, &record.topic, &record.message) {
            Classified::Event(e) => e,
            Classified::Ignored(reason) => {
                unread.skip(&reason);
                continue;
            }
            Classified::Unusable(reason) => {
                replay.skip(&reason);
                continue;
            }
        };
        replay.push(event);
    }
    let replay = replay.unwrap_or_else(|| Replay::new(setup, profile, robots, 0, options));
    Ok((replay.finish(), read, unread, reader))
}
