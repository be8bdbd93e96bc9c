//! `meshwatch analyze`: read the logs, replay them, report.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use meshwatch::{finish_drawing, AnalyzeOptions, Outcome, Progress};
use meshwatch_ingest::{write_atomically, LogSource};
use meshwatch_viz::PageSeries;

use crate::exit;
use crate::mission_args::MissionArgs;
use crate::out::{say, sayln};

/// What `analyze` was asked to do.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct AnalyzeArgs {
    /// Recordings: .mcap files, rosbag2 directories or .db3 files, merged
    /// by log time when several (one file per robot, say). NAME=PATH reads
    /// PATH's /odom, /received and /status (no robot namespace: a robot
    /// that recorded itself) as robot NAME's. Default: the bundled
    /// paper_sim_n10 sample.
    #[arg(value_parser = LogSource::parse)]
    pub logs: Vec<LogSource>,
    #[command(flatten)]
    pub mission: MissionArgs,
    /// Write the JSON report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write the summary as Markdown tables here (e.g. "$GITHUB_STEP_SUMMARY").
    #[arg(long = "summary-md", value_name = "FILE")]
    pub summary_md: Option<PathBuf>,
    /// Write one self-contained HTML page here (summary, verdict timeline,
    /// map, alarm and switch rates, model fit, clocks, messages; inline
    /// SVG, nothing fetched), e.g. as a CI artifact.
    #[arg(long, value_name = "FILE")]
    pub html: Option<PathBuf>,
    /// Write the page's pictures alone as PNG files into this directory
    /// (made if missing): map.png, timeline.png, alarm_OBSERVER_SUBJECT.png
    /// per accusation, switch_OBSERVER_SUBJECT.png per recognised signature.
    #[arg(long, value_name = "DIR")]
    pub png: Option<PathBuf>,
    /// A directory of .msg files for types the recording carries no
    /// definition of (repeatable).
    #[arg(long = "msg-path", value_name = "DIR")]
    pub msg_paths: Vec<PathBuf>,
    /// No summary, no progress.
    #[arg(long, short)]
    pub quiet: bool,
    /// Threads: 1 keeps the analysis on one; 2 runs the reader and the
    /// forensic view's observers on one thread beside the replay, 3 gives
    /// them one each. By default, as many as the machine has cores, up to
    /// 3 (the same result either way).
    #[arg(
        long,
        short,
        value_name = "N",
        default_value_t = 0,
        hide_default_value = true
    )]
    pub jobs: usize,
    #[command(flatten)]
    pub viz: crate::viz_args::VizArgs,
}

/// The exit code of an analysis: 4 when no pair was judged, else 3 when the
/// model did not fit some robot (analysed, with doubts), else 2 when some
/// input could not be used, else 0.
fn code(outcome: &Outcome) -> u8 {
    if outcome.report.nothing_judged().is_some() {
        exit::NOTHING_JUDGED
    } else if outcome.report.has_doubts() {
        exit::DOUBTS
    } else if outcome.incomplete {
        exit::INCOMPLETE
    } else {
        exit::OK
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
    pub(crate) fn resolved_logs(&self) -> Result<Vec<LogSource>> {
        if self.logs.is_empty() {
            Ok(vec![LogSource::path(bundled_sample()?)])
        } else {
            Ok(self.logs.clone())
        }
    }
}

/// `meshwatch analyze`: replays, reports, draws what the viewer flags ask
/// for, prints the summary; exit 2 when some input could not be used, 3
/// with doubts, 4 when no pair was judged.
pub(crate) fn run(args: AnalyzeArgs) -> Result<ExitCode> {
    let logs = args.resolved_logs()?;
    let mut drawing = args.viz.drawing(&logs);
    let options = AnalyzeOptions {
        logs,
        msg_paths: args.msg_paths.clone(),
        mission: args.mission.options(),
        keep_series: false,
        jobs: args.jobs,
    };
    let mut progress = Bar {
        quiet: args.quiet,
        bar: None,
    };
    // What the page and its pictures draw, kept as the replay streams it.
    let mut page = (args.html.is_some() || args.png.is_some()).then(PageSeries::default);
    let outcome = match page.as_mut() {
        Some(page) => {
            meshwatch::analyze_with_page(&options, drawing.as_mut(), page, &mut progress)?
        }
        None => meshwatch::analyze(&options, drawing.as_mut(), &mut progress)?,
    };
    if let Some(out) = &args.report {
        let json = serde_json::to_vec_pretty(&outcome.report).expect("a report serialises");
        write_atomically(out, &json)?;
    }
    if let Some(out) = &args.summary_md {
        let title = meshwatch::recording_name(&options.logs);
        let markdown = meshwatch::summary_markdown(&outcome.report, &title);
        write_atomically(out, markdown.as_bytes())?;
    }
    let drawn = match drawing {
        Some(drawing) => finish_drawing(&outcome, drawing)?,
        None => Vec::new(),
    };
    let name = meshwatch::recording_name(&options.logs);
    let page_input = page.as_ref().map(|kept| meshwatch_viz::HtmlInput {
        report: &outcome.report,
        setup: &outcome.setup,
        robots: &outcome.analysis.robots,
        truth: outcome.truth.as_ref(),
        kept,
        name: &name,
    });
    let html = page_output(args.html.as_deref(), &page_input, meshwatch_viz::write_html)?;
    let pngs = page_output(args.png.as_deref(), &page_input, meshwatch_viz::write_pngs)?;
    if !args.quiet {
        say!("{}", outcome.report.summary())?;
        if let Some(p) = &args.report {
            sayln!("report: {}", p.display())?;
        }
        for d in &drawn {
            let view = if d.observer.is_empty() {
                "no robot: the first view is the report".to_string()
            } else {
                format!("first view: {}'s (--observer to choose)", d.observer)
            };
            let size = d.bytes.map_or(String::new(), |b| format!(", {b} bytes"));
            sayln!("drawing: {}, {view}{size}", d.sink)?;
        }
        if let Some((out, h)) = &html {
            sayln!(
                "html: {}, {} pictures, {} bytes",
                out.display(),
                h.pictures,
                h.bytes
            )?;
        }
        if let Some((dir, files)) = &pngs {
            sayln!("png: {}, {} pictures", dir.display(), files.len())?;
        }
    }
    Ok(ExitCode::from(code(&outcome)))
}

/// Writes one output of the page (`--html`, `--png`) to `to` when it was
/// asked for, with what `write` says of it; an error names `to`.
fn page_output<'p, T>(
    to: Option<&'p Path>,
    input: &Option<meshwatch_viz::HtmlInput<'_>>,
    write: impl Fn(&meshwatch_viz::HtmlInput<'_>, &Path) -> Result<T, meshwatch_viz::VizError>,
) -> Result<Option<(&'p Path, T)>> {
    let (Some(to), Some(input)) = (to, input) else {
        return Ok(None);
    };
    let done = write(input, to).map_err(|e| anyhow::anyhow!("writing {}: {e}", to.display()))?;
    Ok(Some((to, done)))
}

/// The replay's progress bar on a terminal (none with `--quiet`).
struct Bar {
    quiet: bool,
    bar: Option<indicatif::ProgressBar>,
}

impl Progress for Bar {
    fn start(&mut self, total: Option<u64>) {
        self.bar = Some(progress_bar(self.quiet, total));
    }

    fn read(&mut self, read: u64) {
        if let Some(b) = &self.bar {
            b.set_position(read);
        }
    }

    fn finish(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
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
