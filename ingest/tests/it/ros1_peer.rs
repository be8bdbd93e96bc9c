//! ROS 1 bags against a real peer: rosbags (`rosbags.rosbag1`, typestore
//! ROS1_NOETIC) writes bags uncompressed and with bz2 and lz4 chunks
//! (`rosbag1_peer.py` beside this file); meshwatch reads them and agrees
//! with what rosbags reads, count for count and field for field.
//!
//! Needs the venv of scripts/pyenv.sh (or MESHWATCH_PYTHON); fails without
//! it unless MESHWATCH_SKIP_PYTHON=1.

use std::path::{Path, PathBuf};

use crate::common::*;
use crate::fixtures::*;
use meshwatch_ingest::{
    decode_ros1_value, open, open_with, DefinitionSource, Format, Message, MsgRegistry, OpenOptions,
};
use serde_json::{json, Value};

pub(crate) const PEER: &str = "ingest/tests/it/rosbag1_peer.py";

/// Messages the peer writes with its defaults (12 steps): six topics of
/// 12, /chatter's two connections of 6 each, and one /empty.
pub(crate) const PEER_MESSAGES: u64 = 6 * 12 + 1;

/// A bag the peer writes; `None` when Python is skipped.
pub(crate) fn peer_bag(name: &str, compression: &str, chunk_bytes: u32) -> Option<PathBuf> {
    let python = python()?;
    let path = scratch_path(name);
    run_python_json(
        &python,
        PEER,
        &[
            "write".as_ref(),
            path.as_os_str(),
            compression.as_ref(),
            chunk_bytes.to_string().as_ref(),
        ],
    );
    Some(path)
}

/// What rosbags reads of `bag`.
pub(crate) fn peer_read(bag: &Path) -> Value {
    let python = python().expect("a peer bag was written");
    run_python_json(&python, PEER, &["read".as_ref(), bag.as_os_str()])
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

#[test]
fn ros1_payloads_decode_as_rosbags_reads_them() {
    let Some(bag) = peer_bag("ros1_payloads.bag", "none", 2048) else {
        return;
    };
    let peer = peer_read(&bag);
    let registry = MsgRegistry::bundled();
    let mut decoded = 0;
    for c in peer["connections"].as_array().unwrap() {
        let ty = c["type"].as_str().unwrap();
        let (layout, source) = registry
            .resolve_schema(ty, "ros1msg", c["definition"].as_str().unwrap().as_bytes())
            .unwrap_or_else(|e| panic!("{ty}: {e}"));
        if ty != "std_msgs/msg/Empty" {
            assert_eq!(source, DefinitionSource::Embedded, "{ty}");
        }
        let topic = c["topic"].as_str().unwrap();
        for m in peer["messages"][topic].as_array().unwrap() {
            if m["type"] != ty {
                continue;
            }
            let v = decode_ros1_value(&layout, &unhex(m["raw"].as_str().unwrap()))
                .unwrap_or_else(|e| panic!("{topic}: {e}"));
            let got = serde_json::to_value(&v).unwrap();
            if ty == "std_msgs/msg/Empty" {
                // rosbags gives its Empty the member ROS 2 pads it with; on
                // the ROS 1 wire it has no byte, and no field.
                assert_eq!(m["raw"], "");
                assert_eq!(got, json!({}));
            } else {
                assert_eq!(got, m["msg"], "{topic} at {}", m["t"]);
            }
            decoded += 1;
        }
    }
    // /chatter's two connections share a type: each message decoded twice.
    assert_eq!(decoded, PEER_MESSAGES + 12);
    let odom = &peer["messages"]["/robot3/odom"][3]["msg"];
    assert_eq!(odom["header"]["seq"], 3, "ROS 1's Header keeps seq");
}

#[test]
fn we_read_a_rosbags_ros1_bag_in_every_compression_as_rosbags_does() {
    for compression in ["none", "bz2", "lz4"] {
        let name = format!("ros1_read_{compression}.bag");
        let Some(bag) = peer_bag(&name, compression, 2048) else {
            return;
        };
        let peer = peer_read(&bag);
        let mut reader = open(&bag).unwrap();
        assert_eq!(reader.format(), Format::Ros1Bag);
        assert_eq!(reader.format().name(), "ros1-bag");
        let want = (compression != "none").then(|| format!("{compression} chunks"));
        assert_eq!(reader.compression(), want);
        assert_eq!(reader.distro(), None);
        assert!(reader.metadata().is_empty());
        assert!(reader.is_time_ordered());
        let topics: Vec<(&str, &str, Option<u64>)> = reader
            .topics()
            .iter()
            .map(|t| (t.topic.as_str(), t.type_name.as_str(), t.message_count))
            .collect();
        assert_eq!(
            topics,
            [
                ("/chatter", "std_msgs/String", Some(12)),
                ("/empty", "std_msgs/Empty", Some(1)),
                (
                    "/ground_truth/robot3/pose",
                    "geometry_msgs/PoseStamped",
                    Some(12)
                ),
                ("/probe", "meshwatch_test/Probe", Some(12)),
                ("/robot3/odom", "nav_msgs/Odometry", Some(12)),
                ("/robot3/received", "meshwatch_msgs/Broadcast", Some(12)),
                ("/tf", "tf2_msgs/TFMessage", Some(12)),
            ]
        );
        for t in reader.topics() {
            assert_eq!(t.message_encoding, "ros1");
            assert_eq!(t.schema_encoding, "ros1msg");
            if t.topic != "/empty" {
                assert_eq!(t.definition, DefinitionSource::Embedded, "{}", t.topic);
            }
        }
        assert_eq!(peer["message_count"], PEER_MESSAGES);
        for r in reader.by_ref() {
            r.unwrap();
        }
        // Every message read, decoded or skipped: none is lost.
        let acc = reader.accounting();
        assert_eq!(acc.declared, Some(PEER_MESSAGES), "{compression}");
        assert_eq!(acc.yielded + acc.skipped, PEER_MESSAGES, "{compression}");
        assert!(acc.balances(), "{acc:?}");
        assert!(reader.losses().is_empty(), "{:?}", reader.losses());
        let start = peer["start_time"].as_u64().unwrap();
        let end = peer["end_time"].as_u64().unwrap();
        // rosbags' end time is one nanosecond past the last message.
        assert_eq!(reader.seen_time_bounds(), Some((start, end - 1)));
        // Provenance: the bag's own bytes hashed, as read.
        let inputs = reader.inputs();
        assert_eq!(inputs.len(), 1);
        assert_eq!(inputs[0].role, "ros1-bag");
        let bytes = std::fs::read(&bag).unwrap();
        assert_eq!(inputs[0].bytes, bytes.len() as u64);
        assert_eq!(
            inputs[0].sha256.as_deref(),
            Some(sha256_hex(&bytes).as_str())
        );
    }
}

fn sha256_hex(data: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// `v` without any `seq` field: the log schema's Header has none.
fn without_seq(mut v: Value) -> Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("seq");
        for x in o.values_mut() {
            *x = without_seq(x.take());
        }
    } else if let Some(a) = v.as_array_mut() {
        for x in a {
            *x = without_seq(x.take());
        }
    }
    v
}

/// Needs ChannelDecoder to read the `ros1` encoding (it calls
/// `decode_ros1_value`, and makes the log schema's types of Odometry,
/// PoseStamped, Broadcast, TFMessage).
#[test]
fn we_decode_a_rosbags_ros1_bag_field_for_field_in_log_time_order() {
    for compression in ["bz2", "lz4"] {
        let name = format!("ros1_decode_{compression}.bag");
        let Some(bag) = peer_bag(&name, compression, 2048) else {
            return;
        };
        let peer = peer_read(&bag);
        let options = OpenOptions {
            decode_other: true,
            ..OpenOptions::default()
        };
        let mut reader = open_with(&bag, &options).unwrap();
        let mut got: Vec<(String, u64, Message)> = Vec::new();
        for r in &mut reader {
            let r = r.unwrap();
            got.push((r.topic.to_string(), r.log_time_ns, r.message));
        }
        assert!(reader.skipped().is_empty(), "{:?}", reader.skipped());
        assert!(reader.accounting().balances());
        assert_eq!(got.len() as u64, PEER_MESSAGES);
        // The pose topic runs 0.7 s ahead of the others: chunks overlap,
        // and are merged.
        assert!(got.windows(2).all(|w| w[0].1 <= w[1].1), "log-time order");
        // The log schema's types come typed, ROS 1's Header and all.
        for (topic, kind) in [
            ("/robot3/odom", "nav_msgs/msg/Odometry"),
            ("/ground_truth/robot3/pose", "geometry_msgs/msg/PoseStamped"),
            ("/robot3/received", "meshwatch_msgs/msg/Broadcast"),
            ("/tf", "tf2_msgs/msg/TFMessage"),
        ] {
            assert!(
                got.iter()
                    .filter(|g| g.0 == topic)
                    .all(|g| !matches!(g.2, Message::Value { .. }) && g.2.type_name() == kind),
                "{topic} as {kind}"
            );
        }
        for (topic, messages) in peer["messages"].as_object().unwrap() {
            let mine: Vec<&(String, u64, Message)> = got.iter().filter(|g| &g.0 == topic).collect();
            let theirs = messages.as_array().unwrap();
            assert_eq!(mine.len(), theirs.len(), "{topic}");
            for (k, (m, want)) in mine.iter().zip(theirs).enumerate() {
                assert_eq!(Some(m.1), want["t"].as_u64(), "{topic} {k}");
                let json = match &m.2 {
                    Message::Value { value, .. } => serde_json::to_value(value).unwrap(),
                    Message::Transforms(_) => continue,
                    typed => message_json(typed).expect("a log-schema type"),
                };
                let want = match &m.2 {
                    Message::Value { .. } if topic == "/empty" => json!({}),
                    Message::Value { .. } => want["msg"].clone(),
                    _ => without_seq(want["msg"].clone()),
                };
                assert_eq!(json, want, "{topic} {k}");
            }
        }
    }
}
