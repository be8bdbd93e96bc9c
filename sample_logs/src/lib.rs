//! meshwatch-sim: the simulator that records meshwatch's sample logs.
//!
//! It stages the paper's runs (Bonczek & Bezzo, section IV): vehicles on the
//! spring-damper mesh with Kalman filters, man-in-the-middle attacks on their
//! broadcasts, an object one of them discovers, and on every vehicle the same
//! detector core (`meshwatch_analyze::observer`) that meshwatch replays
//! offline. Scenarios are TOML files ([`scenario`]); three are bundled.
//!
//! ```no_run
//! use meshwatch_sim::{record::write_log, scenario::Scenario, sim::SimOptions};
//! use meshwatch_ingest::Format;
//! let scenario = Scenario::load("paper_sim_n10").unwrap();
//! write_log(&scenario, &SimOptions::default(), "x.mcap".as_ref(), Format::Mcap).unwrap();
//! ```

pub mod record;
pub mod scenario;
pub mod sim;
