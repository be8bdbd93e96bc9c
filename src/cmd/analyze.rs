//! `meshwatch analyze`: read the logs, replay them, report.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result};
use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::GroundTruth;
use meshwatch_analyze::TopicRole;
use meshwatch_analyze::{Analysis, MessageUse, Profile, Replay, ReplayOptions, RobotTable};
use meshwatch_analyze::{Report, ReportInput};
use meshwatch_ingest::{write_atomically, LogReader};
use meshwatch_viz::{DrawInput, Drawing};

use crate::exit;
use crate::load::{classify, open_log, opening_of_files, reader_losses, Classified};
use crate::mission_args::MissionArgs;

/// What `analyze` was asked to do.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct AnalyzeArgs {
    /// Recordings: .mcap files, rosbag2 directories or .db3 files. Default:
    /// the bundled paper_sim_n10 sample.
    pub logs: Vec<PathBuf>,
    #[command(flatten)]
    pub mission: MissionArgs,
    /// Write the JSON report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// A directory of .msg files for types the recording carries no
    /// definition of (repeatable).
    #[arg(long = "msg-path", value_name = "DIR")]
    pub msg_paths: Vec<PathBuf>,
    /// No summary, no progress.
    #[arg(long, short)]
    pub quiet: bool,
    #[command(flatten)]
    pub viz: crate::viz_args::VizArgs,
}

/// A finished analysis with everything around it.
pub(crate) struct Outcome {
    pub analysis: Analysis,
    pub report: Report,
    pub setup: Arc<DetectorSetup>,
    pub truth: Option<GroundTruth>,
    /// Some input could not be used.
    pub incomplete: bool,
}

impl Outcome {
    /// The exit code: 3 when the model did not fit some robot (analysed,
    /// with doubts), else 2 when some input could not be used, else 0.
    pub(crate) fn code(&self) -> u8 {
        if self.report.has_doubts() {
            exit::DOUBTS
        } else if self.incomplete {
            exit::INCOMPLETE
        } else {
            exit::OK
        }
    }
}

/// The bundled sample the README's first command analyses.
pub(crate) fn bundled_sample() -> Result<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_logs/paper_sim_n10.mcap");
    anyhow::ensure!(
        path.exists(),
        "no log given and the bundled sample {} is missing (regenerate it: meshwatch simulate paper_sim_n10 --seed 1 --out {})",
        path.display(),
        path.display()
    );
    Ok(path)
}

impl AnalyzeArgs {
    /// The recordings to read: as given, or the bundled sample.
    pub(crate) fn resolved_logs(&self) -> Result<Vec<PathBuf>> {
        if self.logs.is_empty() {
            Ok(vec![bundled_sample()?])
        } else {
            Ok(self.logs.clone())
        }
    }
}

/// Detector samples a streamed drawing takes from the replay at a time
/// (about 150 bytes each while held). `MESHWATCH_DRAW_PIECE` sets another
/// (the tests draw a short log in many pieces).
const DRAW_PIECE: usize = 1 << 17;

fn draw_piece() -> usize {
    std::env::var("MESHWATCH_DRAW_PIECE")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or(DRAW_PIECE)
}

/// `meshwatch analyze`: replays, reports, draws what the viewer flags ask
/// for, prints the summary; exit 2 when some input could not be used.
pub(crate) fn run(args: AnalyzeArgs) -> Result<ExitCode> {
    let mut drawing = args.viz.drawing(&args.resolved_logs()?);
    let options = ReplayOptions {
        series: drawing.is_some(),
        trails: drawing.is_some(),
        ..Default::default()
    };
    let outcome = analyze(&args, options, drawing.as_mut())?;
    if let Some(drawing) = drawing {
        finish(&outcome, drawing)?;
    }
    if !args.quiet {
        print!("{}", outcome.report.summary());
        if let Some(p) = &args.report {
            println!("report: {}", p.display());
        }
    }
    Ok(ExitCode::from(outcome.code()))
}

/// Reads, replays and reports; with a `drawing`, the detector series are
/// sent to it as the replay makes them (`Drawing::finish` is the caller's).
fn analyze(
    args: &AnalyzeArgs,
    options: ReplayOptions,
    drawing: Option<&mut meshwatch_viz::Drawing>,
) -> Result<Outcome> {
    let logs = args.resolved_logs()?;
    let (reader, info) = open_log(&logs, &args.msg_paths)?;
    if let Some(d) = drawing.as_deref() {
        d.check_observer(&info.robots)?;
    }
    let mut setup = args.mission.setup(&info, &[])?;
    let profile = args.mission.profile(&info)?;
    // What the replay must know first: the robots' clocks, and the timing
    // rule when the mission leaves it to the log.
    let opening = opening_of_files(&logs, &args.msg_paths, &setup, profile, &info)?;
    opening.apply(&mut setup);
    let setup = Arc::new(setup);
    let progress = progress_bar(args.quiet, info.declared);
    let options = ReplayOptions {
        clocks: opening.clocks,
        ..options
    };
    let (analysis, read, mut unread, reader) = replay(
        reader,
        setup.clone(),
        profile,
        RobotTable::new(&info.robots),
        options,
        &progress,
        drawing,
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
            timing_fit: opening.timing.as_ref(),
        },
    );
    let incomplete = !(unread.is_complete() && analysis.messages.is_complete());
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

/// The role of each topic, found once per topic. A reader hands out one
/// `Arc` per channel, so its address finds the role without a string
/// compare; the `Arc`s are kept so that no address is reused.
#[derive(Default)]
struct Roles {
    index: std::collections::HashMap<usize, usize>,
    roles: Vec<(Arc<str>, Option<TopicRole>)>,
}

impl Roles {
    fn of(&mut self, topic: &Arc<str>) -> &Option<TopicRole> {
        let key = Arc::as_ptr(topic) as *const u8 as usize;
        let i = *self.index.entry(key).or_insert_with(|| {
            self.roles.push((topic.clone(), TopicRole::classify(topic)));
            self.roles.len() - 1
        });
        &self.roles[i].1
    }
}

/// Calls `f` on every record of `reader`, in order, reading into one
/// [`Record`](meshwatch_ingest::Record) so that its buffers are reused.
///
/// Reading ahead on a second thread (decoding overlapping the replay) was
/// measured and does not pay on this workload: the consumer's cache misses
/// on records another core wrote cost more than the overlap saves
/// (BENCHMARKS.md).
fn for_each_record(
    mut reader: LogReader,
    mut f: impl FnMut(&meshwatch_ingest::Record) -> Result<()>,
) -> Result<LogReader> {
    let mut record = meshwatch_ingest::Record::default();
    while let Some(item) = reader.next_into(&mut record) {
        item?;
        f(&record)?;
    }
    Ok(reader)
}

fn replay(
    reader: LogReader,
    setup: Arc<DetectorSetup>,
    profile: Profile,
    robots: RobotTable,
    options: ReplayOptions,
    progress: &indicatif::ProgressBar,
    mut drawing: Option<&mut meshwatch_viz::Drawing>,
) -> Result<Replayed> {
    let piece = draw_piece();
    // A map piece is drawn at least every this many seconds of log, even
    // when few detector samples come in (the tracks are held until then).
    const MAP_PIECE_S: f64 = 300.0;
    // The map is drawn up to this far behind the latest stamp, so that
    // every broadcast, true pose and transition before the cut is in.
    let margin = setup.mission.detector.restart_gap.max(2.0);
    let mut map_cut = 0.0f64;
    let mut replay: Option<Replay> = None;
    let mut unread = MessageUse::default();
    let mut read = 0u64;
    let mut roles = Roles::default();
    let reader = for_each_record(reader, |record| {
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
        let role = roles.of(&record.topic);
        let event = match classify(role, &record.topic, &record.message) {
            Classified::Event(e) => e,
            Classified::Ignored(reason) => {
                unread.skip(reason);
                return Ok(());
            }
            Classified::Unusable(reason) => {
                replay.skip(reason);
                return Ok(());
            }
        };
        replay.push(event);
        if let Some(d) = drawing.as_deref_mut() {
            let map_due = options.trails && replay.latest_s() - margin - map_cut >= MAP_PIECE_S;
            if replay.buffered_samples() >= piece || map_due {
                let pieces = replay.take_series();
                d.series(&setup, replay.robots(), replay.start_ns(), &pieces)
                    .with_context(|| format!("drawing to {}", d.describe()))?;
                // The map up to the margin behind, after the series (a pair
                // counts in the robots' colours from its first sample).
                let cut = replay.latest_s() - margin;
                if options.trails && cut > map_cut {
                    map_cut = cut;
                    let tracks = replay.take_tracks(cut);
                    d.map(
                        &setup,
                        replay.robots(),
                        replay.start_ns(),
                        replay.transitions(),
                        &tracks,
                        cut,
                    )
                    .with_context(|| format!("drawing to {}", d.describe()))?;
                }
            }
        }
        Ok(())
    })?;
    let replay = replay.unwrap_or_else(|| Replay::new(setup, profile, robots, 0, options));
    Ok((replay.finish(), read, unread, reader))
}

/// Finishes a drawing the replay streamed its series into.
fn finish(outcome: &Outcome, drawing: Drawing) -> Result<()> {
    let name = drawing.name().to_string();
    let what = drawing.describe();
    let input = DrawInput {
        analysis: &outcome.analysis,
        report: &outcome.report,
        setup: &outcome.setup,
        truth: outcome.truth.as_ref(),
        name: &name,
    };
    drawing
        .finish(&input)
        .with_context(|| format!("drawing to {what}"))?;
    Ok(())
}
