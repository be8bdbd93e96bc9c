//! `meshwatch`: forensic replay of multi-robot spring-mesh runs.
//!
//! The binary only parses arguments, wires the crates together, shows
//! progress and maps errors to exit codes; the work is in
//! `meshwatch-ingest`, `meshwatch-analyze`, `meshwatch-viz` and
//! `meshwatch-sim`.

mod analyze;
mod cli;
mod load;
mod output;
mod tune;
mod view;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("meshwatch: error: {e:#}");
            ExitCode::from(cli::EXIT_FAILURE)
        }
    }
}
