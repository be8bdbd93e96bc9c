//! `meshwatch diff`: what changed between two reports.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use meshwatch::ReportDiff;

use crate::exit;
use crate::out::say;

#[derive(clap::Args, Debug)]
pub(crate) struct DiffArgs {
    /// The earlier report (`meshwatch analyze --report`).
    pub(crate) old: PathBuf,
    /// The later report, of the same logs.
    pub(crate) new: PathBuf,
    /// Print Markdown tables (for "$GITHUB_STEP_SUMMARY" or a merge-request
    /// comment).
    #[arg(long)]
    pub(crate) markdown: bool,
}

/// Prints the changes; exit 0 when nothing changed, 2 when something did.
pub(crate) fn run(args: &DiffArgs) -> Result<ExitCode> {
    let (old, new) = (read(&args.old)?, read(&args.new)?);
    let diff = ReportDiff::between(&old, &new)
        .with_context(|| format!("diff {} {}", args.old.display(), args.new.display()))?;
    let (o, n) = (
        args.old.display().to_string(),
        args.new.display().to_string(),
    );
    if args.markdown {
        say!("{}", diff.markdown(&o, &n))?;
    } else {
        say!("{}", diff.text(&o, &n))?;
    }
    Ok(ExitCode::from(if diff.is_empty() {
        exit::OK
    } else {
        exit::CHANGED
    }))
}

fn read(path: &Path) -> Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))
}
