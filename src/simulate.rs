//! A scenario staged by meshwatch-sim and recorded as a log.

use std::path::Path;

use anyhow::{Context, Result};
use meshwatch_ingest::{Format, WriteSummary};
use meshwatch_sim::{write_log, Run, Scenario, SimOptions};

/// A scenario with its overrides, checked, ready to be recorded.
pub struct Simulation {
    scenario: Scenario,
    options: SimOptions,
}

impl Simulation {
    /// `scenario` (a bundled one or a scenario file) with the mission keys
    /// `sets` (`KEY=VALUE`) and `options` over it.
    pub fn new(scenario: &str, sets: &[String], options: SimOptions) -> Result<Simulation> {
        let mut scenario = Scenario::load(scenario)?;
        for s in sets {
            scenario.mission.set(s)?;
        }
        if let Some(rate) = options.rate {
            anyhow::ensure!(
                rate.is_finite() && rate > 0.0,
                "--rate must be a positive number of Hz, got {rate}"
            );
        }
        if let Some(d) = options.duration {
            anyhow::ensure!(
                d.is_finite() && d > 0.0,
                "--duration must be a positive number of seconds, got {d}"
            );
        }
        if options.robots == Some(0) {
            anyhow::bail!("--robots must be at least 1");
        }
        Ok(Simulation { scenario, options })
    }

    /// Simulates and writes the log to `out` in `format`: the run and what
    /// was written.
    pub fn write(&self, out: &Path, format: Format) -> Result<(Run, WriteSummary)> {
        write_log(&self.scenario, &self.options, out, format)
            .with_context(|| format!("writing {}", out.display()))
    }
}
