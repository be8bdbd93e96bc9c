//! `meshwatch`: forensic replay of multi-robot spring-mesh runs.
//!
//! The binary only parses arguments, wires the crates together, shows
//! progress and maps errors to exit codes; the work is in
//! `meshwatch-ingest`, `meshwatch-analyze`, `meshwatch-viz` and
//! `meshwatch-sim`. `cli` holds the command line, `cmd` one module per
//! subcommand, `load` the opening of recordings and their records as replay
//! events, `mission_args` and `viz_args` the flags several commands share, `exit` the
//! exit codes.

mod cli;
mod cmd;
mod exit;
mod load;
mod mission_args;
mod viz_args;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("meshwatch: error: {e:#}");
            ExitCode::from(exit::FAILURE)
        }
    }
}
