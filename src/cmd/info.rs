//! `meshwatch info`: what a recording holds, from `meshwatch-ingest`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;

use crate::exit;

#[derive(clap::Args, Debug)]
pub(crate) struct InfoArgs {
    /// Recordings: .mcap files, rosbag2 directories or .db3 files.
    #[arg(required = true)]
    pub(crate) logs: Vec<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub(crate) json: bool,
    /// A directory of .msg files (repeatable).
    #[arg(long = "msg-path", value_name = "DIR")]
    pub(crate) msg_paths: Vec<PathBuf>,
}

/// Prints the description; exit 2 when something was lost or undecodable.
pub(crate) fn run(args: &InfoArgs) -> Result<ExitCode> {
    let info = meshwatch::describe(&args.logs, &args.msg_paths)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&info).expect("info serialises")
        );
    } else {
        print!("{}", meshwatch_ingest::render(&info));
    }
    Ok(ExitCode::from(if meshwatch::damaged(&info) {
        exit::INCOMPLETE
    } else {
        exit::OK
    }))
}
