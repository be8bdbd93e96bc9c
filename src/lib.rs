//! meshwatch, the application layer: the crates wired together, once, for
//! the `meshwatch` CLI and the Python package (`python/`) alike.
//!
//! The crates below do the work: `meshwatch-ingest` reads recordings,
//! `meshwatch-analyze` replays them through the detectors and reports,
//! `meshwatch-viz` draws, `meshwatch-sim` simulates. This crate opens
//! recordings and turns their records into replay events ([`open_log`],
//! [`load`]), reads what a replay must know first ([`Opening`]), layers the
//! mission ([`MissionOptions`]), and runs the commands' pipelines:
//!
//! - [`analyze`]: the streaming replay of recordings into a report
//!   ([`Outcome`]), drawing as it goes ([`finish_drawing`]);
//! - [`sweep`]: `tune`'s grid of settings replayed over decoded logs
//!   ([`decode`], [`replay_one`]), the rows ranked;
//! - [`describe`]: what recordings hold;
//! - [`check`]: logs held to an expectation file ([`ExpectationFile`]),
//!   for CI ([`CheckRun`]: JUnit XML, Markdown);
//! - [`ReportDiff`]: what changed between two reports;
//! - [`summary_markdown`]: a report's summary as Markdown tables;
//! - [`Simulation`]: a scenario recorded as a log.
//!
//! It prints nothing and shows no progress (its callers do, through
//! [`Progress`] and `sweep`'s callback); errors are `anyhow` errors whose
//! messages name the file, topic, time and field.
//!
//! ```no_run
//! use meshwatch::{analyze, AnalyzeOptions};
//! use meshwatch_ingest::LogSource;
//! let options = AnalyzeOptions {
//!     logs: vec![LogSource::path("sample_logs/paper_sim_n10.mcap")],
//!     ..AnalyzeOptions::default()
//! };
//! let outcome = analyze(&options, None, &mut ())?;
//! print!("{}", outcome.report.summary());
//! # Ok::<(), anyhow::Error>(())
//! ```

#![warn(missing_docs)]

mod check;
mod describe;
mod diff;
mod load;
mod markdown;
mod mission;
mod pipeline;
mod simulate;
mod summary_md;
mod sweep;
mod verify;

pub use check::{check, Case, CheckOptions, CheckRun, CheckedLog, Expectation, ExpectationFile};
pub use describe::{damaged, describe};
pub use diff::{Change, ReportDiff, Section as DiffSection, Stretch};
pub use summary_md::summary_markdown;
pub use verify::{verify, Verdict as VerifyVerdict};

/// meshwatch's version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
/// The git commit meshwatch was built from (`build.rs`), when it was built
/// from a git checkout.
pub const COMMIT: Option<&str> = option_env!("MESHWATCH_GIT_COMMIT");
pub use load::{
    classify, load, open_log, opening_in_memory, opening_of_files, reader_losses, Classified,
    Decoding, Loaded, LogInfo, Opening,
};
pub use mission::{MissionFile, MissionOptions};
pub use pipeline::{
    analyze, analyze_with_page, finish_drawing, recording_name, AnalyzeOptions, Outcome, Progress,
};
pub use simulate::Simulation;
pub use sweep::{
    check_settings, decode, parse_grids, replay_one, rows_file, sweep, sweep_plots, write_rows,
    Setting, SweepOptions, SweepPlots, Swept,
};
