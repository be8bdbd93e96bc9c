//! meshwatch's end-to-end tests, in one binary (one link of the Rerun-linked
//! test crate, not eight): each module runs the `meshwatch` binary on real
//! and damaged recordings and checks its reports, files and exit codes,
//! several against the Python peers (Foxglove's mcap, rosbags, Rerun's
//! reader).

#[path = "../common/mod.rs"]
mod common;
mod cut;
mod edges;
mod evidence;
mod fleet_conventions;
mod mcap;

mod analyze;
mod check;
mod diff;
mod foxglove;
mod hostile;
mod html;
mod independent;
mod link_attacks;
mod odometry_profile;
mod realdata;
mod rrd;
mod simulate;
mod stamps;
mod team_logs;
mod truncated;
mod tune;
mod verify;
