//! `meshwatch view`: `analyze --spawn`.

use std::process::ExitCode;

use anyhow::Result;

use crate::cmd::analyze::AnalyzeArgs;

/// `analyze` with `--spawn` unless another sink was asked for.
pub(crate) fn run(mut args: AnalyzeArgs) -> Result<ExitCode> {
    if args.viz.rrd.is_none() && args.viz.connect.is_none() {
        args.viz.spawn = true;
    }
    crate::cmd::analyze::run(args)
}
