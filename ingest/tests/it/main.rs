//! meshwatch-ingest's integration tests, in one binary (one link, not
//! seven): round trips through every format, the Python peers in both
//! directions, losses and their accounting, rosbag2 layouts, `info`.

#[path = "../../../tests/common/mod.rs"]
mod common;
mod fixtures;

mod cdr_peer;
mod info;
mod mcap_losses;
mod mcap_round_trip;
mod python_peer;
mod rosbag2_layouts;
mod rosbag2_round_trip;
