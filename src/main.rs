//! `meshwatch`: forensic replay of multi-robot spring-mesh runs.
//!
//! The binary only parses arguments, shows progress, prints and maps
//! outcomes to exit codes; the crates are wired together in the `meshwatch`
//! library (`src/lib.rs`), which the Python package uses too. `cli` holds
//! the command line, `cmd` one module per subcommand, `mission_args` and
//! `viz_args` the flags several commands share, `exit` the exit codes,
//! `out` standard output that a closed pipe does not make panic.

mod cli;
mod cmd;
mod exit;
mod mission_args;
mod out;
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
