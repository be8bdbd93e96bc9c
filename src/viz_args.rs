//! The viewer flags of `analyze` and `view`: where the drawing goes. The
//! drawing itself lives in meshwatch-viz.

use std::path::PathBuf;

use meshwatch_ingest::LogSource;

use meshwatch_viz::{DrawOptions, Drawing, Sink};

/// `--rrd`, `--spawn`, `--connect`, `--observer`.
#[derive(clap::Args, Debug, Clone, Default)]
pub(crate) struct VizArgs {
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
    /// Also draw every pair's residuals r_ij (a larger file).
    #[arg(long)]
    pub residuals: bool,
    /// Write the .rrd without its footer (the manifest of its chunks, which
    /// is held in memory until the end): memory flat in the log's length,
    /// for very long logs; `rerun rrd optimize` adds the manifest afterwards,
    /// which the viewer needs to read the file at random.
    #[arg(long, requires = "rrd")]
    pub rrd_without_footer: bool,
}

impl VizArgs {
    /// Whether anything is to be drawn.
    pub(crate) fn wanted(&self) -> bool {
        self.rrd.is_some() || self.spawn || self.connect.is_some()
    }

    /// Every sink asked for, in the order rrd, spawn, connect.
    fn sinks(&self) -> Vec<Sink> {
        let mut sinks = Vec::new();
        if let Some(p) = &self.rrd {
            sinks.push(Sink::Rrd(p.clone()));
        }
        if self.spawn {
            sinks.push(Sink::Spawn);
        }
        if let Some(url) = &self.connect {
            sinks.push(Sink::Connect(Some(url.clone()).filter(|u| !u.is_empty())));
        }
        sinks
    }
}

impl VizArgs {
    /// A drawing into every sink the flags ask for (none: `None`), for the
    /// recordings `logs`.
    pub(crate) fn drawing(&self, logs: &[LogSource]) -> Option<Drawing> {
        if !self.wanted() {
            return None;
        }
        let options = DrawOptions {
            observer: self.observer.clone(),
            residuals: self.residuals,
            without_footer: self.rrd_without_footer,
        };
        Some(Drawing::new(
            self.sinks(),
            &meshwatch::recording_name(logs),
            options,
        ))
    }
}
