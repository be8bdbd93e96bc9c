//! The viewer flags of `analyze` and `view`: where the drawing goes.
//! (Being written: the drawing itself lives in meshwatch-viz.)

use std::path::PathBuf;

use anyhow::Result;

use crate::analyze::Outcome;

/// `--rrd`, `--spawn`, `--connect`, `--observer`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct VizArgs {
    /// Write the drawing to this .rrd file (headless: no display, no viewer).
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Start a Rerun viewer and stream to it.
    #[arg(long)]
    pub spawn: bool,
    /// Stream to a running Rerun viewer (default URL: the viewer's default).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "")]
    pub connect: Option<String>,
    /// The observer whose alarm rates the first view shows (default: the one
    /// with the most events).
    #[arg(long, value_name = "ROBOT")]
    pub observer: Option<String>,
}

impl VizArgs {
    /// Whether anything is to be drawn.
    pub fn wanted(&self) -> bool {
        self.rrd.is_some() || self.spawn || self.connect.is_some()
    }
}

/// Draws an analysis where the flags say.
pub fn draw(_outcome: &Outcome, args: &VizArgs) -> Result<()> {
    anyhow::bail!(
        "drawing is not available yet (asked for {})",
        if args.rrd.is_some() {
            "--rrd"
        } else if args.spawn {
            "--spawn"
        } else {
            "--connect"
        }
    )
}
