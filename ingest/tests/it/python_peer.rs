//! Boundary tests against real peers: Foxglove's Python `mcap` reader with
//! `mcap_ros2` decodes what `LogWriter` writes, field for field.
//!
//! Needs the venv of scripts/pyenv.sh (or MESHWATCH_PYTHON); fails without
//! it unless MESHWATCH_SKIP_PYTHON=1.

use crate::common::*;
use crate::fixtures::*;
use meshwatch_ingest::Format;
use serde_json::json;

#[test]
fn foxglove_mcap_reader_decodes_every_message_we_write() {
    let Some(python) = python() else { return };
    let path = scratch_path("python_peer.mcap");
    write_sample_log(&path, Format::Mcap);
    let report = run_python_json(
        &python,
        "tests/python/check_mcap.py",
        &["--all".as_ref(), path.as_os_str()],
    );

    assert_eq!(report["profile"], "ros2");
    assert_eq!(report["message_count"], 4 * STEPS);
    let topic = |schema: &str| json!({"schema": schema, "schema_encoding": "ros2msg", "message_encoding": "cdr", "count": STEPS});
    assert_eq!(
        report["topics"],
        json!({
            "/robot7/received": topic("meshwatch_msgs/msg/Broadcast"),
            "/robot7/odom": topic("nav_msgs/msg/Odometry"),
            "/ground_truth/robot7/pose": topic("geometry_msgs/msg/PoseStamped"),
            "/robot7/status": topic("meshwatch_msgs/msg/Status"),
        })
    );
    assert_eq!(
        report["metadata"],
        json!({"mission": mission_metadata(), "ground_truth": {"attacks": "[]"}})
    );
    let expected = sample_log_json();
    for (topic, messages) in expected.as_object().unwrap() {
        assert_eq!(
            report["first"][topic], messages[0],
            "first message on {topic}"
        );
        let got = report["messages"][topic].as_array().unwrap();
        assert_eq!(got.len(), STEPS as usize, "{topic}");
        for (k, (got, want)) in got.iter().zip(messages.as_array().unwrap()).enumerate() {
            assert_eq!(got, want, "message {k} on {topic}");
        }
    }
}

/// rosbags reads a bag we wrote, with only the definitions the bag embeds.
fn check_rosbags_reads(format: Format, name: &str, plugin: &str) {
    let Some(python) = python() else { return };
    let dir = scratch_path(name);
    write_sample_log(&dir, format);
    let report = run_python_json(
        &python,
        "tests/python/check_rosbag2.py",
        &["--all".as_ref(), dir.as_os_str()],
    );
    assert_eq!(report["storage"], plugin);
    assert_eq!(report["ros_distro"], "meshwatch");
    assert_eq!(report["message_count"], 4 * STEPS);
    let topic = |ty: &str| json!({"type": ty, "count": STEPS});
    assert_eq!(
        report["topics"],
        json!({
            "/robot7/received": topic("meshwatch_msgs/msg/Broadcast"),
            "/robot7/odom": topic("nav_msgs/msg/Odometry"),
            "/ground_truth/robot7/pose": topic("geometry_msgs/msg/PoseStamped"),
            "/robot7/status": topic("meshwatch_msgs/msg/Status"),
        })
    );
    let mut custom = serde_json::Map::new();
    for (k, v) in mission_metadata() {
        custom.insert(format!("mission/{k}"), v.into());
    }
    custom.insert("ground_truth/attacks".into(), "[]".into());
    assert_eq!(report["custom_data"], serde_json::Value::Object(custom));
    let expected = sample_log_json();
    for (topic, messages) in expected.as_object().unwrap() {
        let got = report["messages"][topic].as_array().unwrap();
        assert_eq!(got.len(), STEPS as usize, "{topic}");
        for (k, (got, want)) in got.iter().zip(messages.as_array().unwrap()).enumerate() {
            assert_eq!(got, want, "message {k} on {topic}");
        }
    }
}

#[test]
fn rosbags_reads_our_sqlite3_bag_field_for_field() {
    check_rosbags_reads(Format::Rosbag2Sqlite3, "peer_bag_sqlite", "Sqlite3Reader");
}

#[test]
fn rosbags_reads_our_mcap_bag_field_for_field() {
    check_rosbags_reads(Format::Rosbag2Mcap, "peer_bag_mcap", "McapReader");
}

#[test]
fn foxglove_mcap_reader_decodes_the_storage_file_of_our_mcap_bag() {
    let Some(python) = python() else { return };
    let dir = scratch_path("peer_bag_mcap_foxglove");
    write_sample_log(&dir, Format::Rosbag2Mcap);
    let file = dir.join("peer_bag_mcap_foxglove_0.mcap");
    let report = run_python_json(&python, "tests/python/check_mcap.py", &[file.as_os_str()]);
    assert_eq!(report["profile"], "ros2");
    assert_eq!(report["message_count"], 4 * STEPS);
    assert_eq!(report["metadata"]["mission"], json!(mission_metadata()));
    let rosbag2 = report["metadata"]["rosbag2"]["serialized_metadata"]
        .as_str()
        .expect("rosbag2's metadata record");
    assert!(rosbag2.contains("storage_identifier: mcap"), "{rosbag2}");
    let expected = sample_log_json();
    for (topic, messages) in expected.as_object().unwrap() {
        assert_eq!(
            report["first"][topic], messages[0],
            "first message on {topic}"
        );
    }
}

/// We read a bag rosbags wrote, field for field, with its timestamps.
fn check_we_read_rosbags(storage: &str, name: &str) {
    check_we_read_rosbags_version(storage, name, "9");
}

fn check_we_read_rosbags_version(storage: &str, name: &str, version: &str) {
    let Some(python) = python() else { return };
    let dir = scratch_path(name);
    let written = run_python_json(
        &python,
        "tests/python/write_rosbag2.py",
        &[dir.as_os_str(), storage.as_ref(), version.as_ref()],
    );
    let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    assert!(yaml.contains(&format!("version: {version}")), "{yaml}");
    let mut reader = meshwatch_ingest::open(&dir).unwrap();
    // rosbags embeds every definition (message_definitions, MCAP schemas).
    assert!(
        reader
            .topics()
            .iter()
            .all(|t| t.definition == meshwatch_ingest::DefinitionSource::Embedded),
        "{:?}",
        reader.topics()
    );
    assert_eq!(reader.distro(), Some("rosbags"));
    assert_eq!(
        reader.metadata()["mission"]["mission.toml"],
        written["custom_data"]["mission/mission.toml"]
    );
    let mut got = serde_json::Map::new();
    for record in &mut reader {
        let record = record.unwrap();
        let msg = message_json(&record.message).expect("a log-schema type");
        got.entry(record.topic.to_string())
            .or_insert_with(|| json!([]))
            .as_array_mut()
            .unwrap()
            .push(json!({"t": record.log_time_ns, "msg": msg}));
    }
    assert!(reader.skipped().is_empty(), "{:?}", reader.skipped());
    assert!(reader.losses().is_empty(), "{:?}", reader.losses());
    assert!(reader.accounting().balances(), "{:?}", reader.accounting());
    let want = written["messages"].as_object().unwrap();
    assert_eq!(got.len(), want.len());
    for (topic, messages) in want {
        let got = got[topic].as_array().unwrap();
        let messages = messages.as_array().unwrap();
        assert_eq!(got.len(), messages.len(), "{topic}");
        for (k, (got, want)) in got.iter().zip(messages).enumerate() {
            assert_eq!(got, want, "message {k} on {topic}");
        }
    }
}

#[test]
fn we_read_a_rosbags_sqlite3_bag_field_for_field() {
    check_we_read_rosbags("sqlite3", "rosbags_wrote_sqlite");
}

#[test]
fn we_read_a_rosbags_mcap_bag_field_for_field() {
    check_we_read_rosbags("mcap", "rosbags_wrote_mcap");
}

#[test]
fn we_read_rosbags_metadata_version_8_bags_in_both_storages() {
    check_we_read_rosbags_version("sqlite3", "rosbags_wrote_sqlite_v8", "8");
    check_we_read_rosbags_version("mcap", "rosbags_wrote_mcap_v8", "8");
}
