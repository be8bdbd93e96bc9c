//! `meshwatch info`: what a recording holds, from `meshwatch-ingest`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use meshwatch_ingest::LogSource;

use crate::exit;
use crate::out::{say, sayln};

#[derive(clap::Args, Debug)]
pub(crate) struct InfoArgs {
    /// Recordings: .mcap files, rosbag2 directories or .db3 files, merged
    /// when several. NAME=PATH reads PATH's /odom, /received and /status
    /// (no robot namespace: a robot that recorded itself) as robot NAME's.
    #[arg(required = true, value_parser = LogSource::parse)]
    pub(crate) logs: Vec<LogSource>,
    /// Print JSON.
    #[arg(long)]
    pub(crate) json: bool,
    /// Read every message instead of answering from the recordings'
    /// summaries (an MCAP's summary, a bag's metadata.yaml): slower, and
    /// checks every message decodes.
    #[arg(long)]
    pub(crate) scan: bool,
    /// A directory of .msg files (repeatable).
    #[arg(long = "msg-path", value_name = "DIR")]
    pub(crate) msg_paths: Vec<PathBuf>,
}

/// Prints the description; exit 2 when something was lost or undecodable.
pub(crate) fn run(args: &InfoArgs) -> Result<ExitCode> {
    let info = meshwatch::describe(&args.logs, &args.msg_paths, args.scan)?;
    if args.json {
        sayln!(
            "{}",
            serde_json::to_string_pretty(&info).expect("info serialises")
        )?;
    } else {
        say!("{}", meshwatch_ingest::render(&info))?;
    }
    Ok(ExitCode::from(if meshwatch::damaged(&info) {
        exit::INCOMPLETE
    } else {
        exit::OK
    }))
}
