//! A boundary test with a real peer: what `meshwatch simulate` writes opens
//! and decodes in Foxglove's Python `mcap` reader with `mcap-ros2-support`,
//! every topic, schema and message, and agrees with what meshwatch reads.

use std::collections::BTreeMap;

use meshwatch_ingest::Message;
use serde_json::Value;

use crate::common::{meshwatch, python, run_ok, scratch};

#[test]
fn foxglove_reads_every_topic_schema_and_message_of_a_simulated_log() {
    let Some(python) = python() else { return };
    let dir = scratch("foxglove");
    let log = dir.join("x.mcap");
    run_ok(
        meshwatch()
            .args([
                "simulate",
                "paper_sim_n10",
                "--seed",
                "1",
                "--quiet",
                "--out",
            ])
            .arg(&log),
    );
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/check_mcap.py");
    let out = run_ok(std::process::Command::new(&python).arg(script).arg(&log));
    let peer: Value = serde_json::from_slice(&out.stdout).expect("check_mcap prints JSON");

    // What meshwatch itself reads from the same file.
    let reader = meshwatch_ingest::open(&log).expect("opens");
    let mut ours: BTreeMap<String, (String, u64)> = BTreeMap::new();
    for t in reader.topics() {
        ours.insert(t.topic.clone(), (t.type_name.clone(), 0));
    }
    let mut first_broadcast = None;
    let mut total = 0u64;
    for rec in reader {
        let rec = rec.expect("reads");
        total += 1;
        ours.get_mut(&*rec.topic).expect("declared topic").1 += 1;
        if let (None, Message::Broadcast(b)) = (&first_broadcast, &rec.message) {
            first_broadcast = Some((rec.topic.to_string(), b.clone()));
        }
    }
    assert_eq!(peer["message_count"].as_u64(), Some(total));
    let topics = peer["topics"].as_object().expect("topics");
    assert_eq!(topics.len(), ours.len(), "topic sets differ");
    assert_eq!(topics.len(), 40, "10 robots x 4 topics");
    for (topic, (type_name, count)) in &ours {
        let t = &topics[topic];
        assert_eq!(t["schema"].as_str(), Some(type_name.as_str()), "{topic}");
        assert_eq!(t["count"].as_u64(), Some(*count), "{topic}");
        assert_eq!(t["schema_encoding"], "ros2msg");
        assert_eq!(t["message_encoding"], "cdr");
    }
    // The mission and ground truth travel as a metadata record.
    assert!(peer["metadata"]["meshwatch"]["mission"]
        .as_str()
        .unwrap()
        .contains("[detector]"));
    assert!(peer["metadata"]["meshwatch"]["ground_truth"]
        .as_str()
        .unwrap()
        .contains("robot4"));

    // A Broadcast decoded by the peer equals ours, field for field.
    let (topic, b) = first_broadcast.expect("the log has broadcasts");
    let p = &peer["first"][&topic];
    assert_eq!(p["sender"], b.sender.as_str());
    assert_eq!(p["receiver"], b.receiver.as_str());
    assert_eq!(p["header"]["stamp"]["sec"], b.header.stamp.sec);
    assert_eq!(p["header"]["stamp"]["nanosec"], b.header.stamp.nanosec);
    assert_eq!(p["header"]["frame_id"], b.header.frame_id.as_str());
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        assert_eq!(p["position"][axis].as_f64(), Some(b.position[k]));
        assert_eq!(p["velocity"][axis].as_f64(), Some(b.velocity[k]));
    }
    let neighbors: Vec<&str> = p["neighbors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(neighbors, b.neighbors);
    assert_eq!(p["obstacles"].as_array().unwrap().len(), b.obstacles.len());
}
