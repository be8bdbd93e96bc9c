//! meshwatch-sim: the simulator that records meshwatch's sample logs.
//!
//! It stages the paper's runs (Bonczek & Bezzo, section IV): vehicles on the
//! spring-damper mesh with Kalman filters, man-in-the-middle attacks on their
//! broadcasts, an object one of them discovers, and on every vehicle the same
//! detector core (`meshwatch_analyze::Observer`) that meshwatch replays
//! offline. Scenarios are TOML files ([`Scenario`]); five are bundled.
//!
//! ```no_run
//! use meshwatch_sim::{write_log, Scenario, SimOptions};
//! use meshwatch_ingest::Format;
//! let scenario = Scenario::load("paper_sim_n10").unwrap();
//! write_log(&scenario, &SimOptions::default(), "x.mcap".as_ref(), Format::Mcap).unwrap();
//! ```

#![warn(missing_docs)]

mod record;
mod run;
mod scenario;

pub use record::{write_log, METADATA_NAME, RUN_METADATA_NAME};
pub use run::{prepare, simulate, Recorder, Run, SimOptions, Timings, VehicleStep};
pub use scenario::{
    AttackSpec, Convention, FleetSpec, ObjectSpec, Phases, RobotSpec, Scenario, ScenarioError,
    ScenarioMeta, BUNDLED,
};
