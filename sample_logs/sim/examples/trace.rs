//! Prints a run's story without writing a log: on-board transitions, mode
//! changes and positions every few seconds. For tuning scenarios.
//!
//! cargo run -p meshwatch-sim --example trace -- paper_sim_n10 [seconds-between-snapshots] [duration]

use meshwatch_analyze::Mode;
use meshwatch_analyze::{Packet, RobotId, Transition};
use meshwatch_sim::Scenario;
use meshwatch_sim::{simulate, Recorder, Run, SimOptions, VehicleStep};

struct Trace {
    every: u64,
    modes: Vec<&'static str>,
}

impl Recorder for Trace {
    type Error = std::convert::Infallible;
    fn begin(&mut self, run: &Run) -> Result<(), Self::Error> {
        self.modes = vec!["primary"; run.names.len()];
        Ok(())
    }
    fn received(&mut self, _: &Run, _: u64, _: RobotId, _: &Packet) -> Result<(), Self::Error> {
        Ok(())
    }
    fn vehicles(&mut self, run: &Run, k: u64, vs: &[VehicleStep<'_>]) -> Result<(), Self::Error> {
        for v in vs {
            let m = match v.mode {
                Mode::Primary => "primary",
                Mode::Hidden { .. } => "hidden",
            };
            if m != self.modes[v.id as usize] {
                let extra = match v.mode {
                    Mode::Hidden { target, source, .. } => format!(
                        " target ({:.2}, {:.2}) from {}",
                        target[0],
                        target[1],
                        source.map_or("sensing".to_string(), |s| run.names[s as usize].clone())
                    ),
                    Mode::Primary => String::new(),
                };
                println!(
                    "{:7.2}s {} -> {}{}",
                    run.stamp_s(k),
                    run.names[v.id as usize],
                    m,
                    extra
                );
                self.modes[v.id as usize] = m;
            }
        }
        if k.is_multiple_of(self.every) {
            let line: Vec<String> = vs
                .iter()
                .map(|v| format!("{}:({:.1},{:.1})", v.id + 1, v.truth[0], v.truth[1]))
                .collect();
            println!("{:7.2}s {}", run.stamp_s(k), line.join(" "));
        }
        Ok(())
    }
    fn transition(&mut self, run: &Run, t: &Transition) {
        println!(
            "{:7.2}s {} sees {}: {} -> {} {:?}",
            t.stamp,
            run.names[t.observer as usize],
            run.names[t.subject as usize],
            t.from.as_str(),
            t.to.as_str(),
            t.evidence
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenario =
        Scenario::load(args.get(1).map_or("paper_sim_n10", |s| s.as_str())).expect("scenario");
    let every_s: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let every = (every_s / scenario.mission.model.dt).round().max(1.0) as u64;
    let mut trace = Trace {
        every,
        modes: Vec::new(),
    };
    let options = SimOptions {
        duration: args.get(3).and_then(|s| s.parse().ok()),
        ..SimOptions::default()
    };
    let run = simulate(&scenario, &options, &mut trace).expect("infallible");
    println!("discoveries: {:?}", run.truth.discoveries);
}
