//! `meshwatch verify`: is a report reproduced by the files it names?

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use meshwatch::VerifyVerdict;

use crate::exit;
use crate::out::sayln;

#[derive(clap::Args, Debug)]
pub(crate) struct VerifyArgs {
    /// A report written by `meshwatch analyze --report`.
    pub(crate) report: PathBuf,
}

/// Prints "reproduced" (exit 0) or the first difference (exit 2).
pub(crate) fn run(args: &VerifyArgs) -> Result<ExitCode> {
    let verdict = meshwatch::verify(&args.report)?;
    let name = args.report.display();
    let (code, notes) = match &verdict {
        VerifyVerdict::Reproduced { inputs, notes } => {
            sayln!(
                "reproduced: {name} ({inputs} input files, their SHA-256 as recorded; the same report)"
            )?;
            (exit::OK, notes)
        }
        VerifyVerdict::Differs { first, notes } => {
            sayln!("not reproduced: {name}: first difference: {first}")?;
            (exit::INCOMPLETE, notes)
        }
    };
    for n in notes {
        sayln!("note: {n}")?;
    }
    Ok(ExitCode::from(code))
}
