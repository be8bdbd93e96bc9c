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
    let options = meshwatch_ingest::OpenOptions {
        msg_paths: args.msg_paths.clone(),
        ..Default::default()
    };
    let info = meshwatch_ingest::describe_with(&args.logs, &options)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&info).expect("info serialises")
        );
    } else {
        print!("{}", meshwatch_ingest::render(&info));
    }
    let damaged = !info.losses.is_empty() || info.accounting.skipped > 0;
    Ok(ExitCode::from(if damaged {
        exit::INCOMPLETE
    } else {
        exit::OK
    }))
}
