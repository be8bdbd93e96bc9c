//! meshwatch-ingest's integration tests, in one binary (one link, not
//! nine): round trips through every format, the Python peers in both
//! directions, losses and their accounting, ROS 1 bags (rosbags as the
//! peer, cuts, damage, hostile bags), rosbag2 layouts, `info`;
//! compressed bags, folders without `metadata.yaml`, `NAME=PATH` and input
//! hashes on synthetic recordings; and the public recordings of
//! `../shared/realdata/` where they exist.

#[path = "../../../tests/common/mod.rs"]
mod common;
mod fixtures;

mod cdr_peer;
mod compressed_and_reindexed;
mod info;
mod mappings;
mod mcap_losses;
mod mcap_round_trip;
mod names_as_ids;
mod python_peer;
mod realdata;
mod ros1_losses;
mod ros1_peer;
mod rosbag2_layouts;
mod rosbag2_round_trip;
