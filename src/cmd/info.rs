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
    /// A mission file whose [[topics]] map a team's own types onto the
    /// log schema; `info` shows what each topic is read as.
    #[arg(long)]
    pub(crate) mission: Option<PathBuf>,
    /// Override a mission key (repeatable), as for `analyze`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) sets: Vec<String>,
}

/// Prints the description; exit 2 when something was lost or undecodable.
pub(crate) fn run(args: &InfoArgs) -> Result<ExitCode> {
    let mission = meshwatch::MissionOptions {
        file: args.mission.clone().map(meshwatch::MissionFile::Path),
        sets: args.sets.clone(),
        profile: None,
    };
    let decoding = meshwatch::Decoding {
        msg_paths: args.msg_paths.clone(),
        mappings: mission.mappings()?,
    };
    let info = meshwatch::describe(&args.logs, &decoding, args.scan)?;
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
