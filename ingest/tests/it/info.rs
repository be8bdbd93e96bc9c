//! `describe`: the same robots, profile and counts for one log in each of
//! its three forms; the JSON shape `meshwatch info --json` prints; the
//! odometry profile; dynamic decoding of a type outside the log schema.

use std::path::PathBuf;

use crate::common::*;
use crate::fixtures::*;
use meshwatch_ingest::{describe, open_with, render, Format, LogWriter, Message, OpenOptions};

#[test]
fn each_form_of_a_log_describes_the_same_robots_and_counts() {
    let mut infos = Vec::new();
    for (format, name) in [
        (Format::Mcap, "info.mcap"),
        (Format::Rosbag2Sqlite3, "info_sqlite"),
        (Format::Rosbag2Mcap, "info_mcap_bag"),
    ] {
        let path = scratch_path(name);
        write_sample_log(&path, format);
        let info = describe(&[path]).unwrap();
        assert_eq!(info.files[0].format, format.name());
        infos.push(info);
    }
    for info in &infos {
        assert_eq!(info.robots, ["robot7"]);
        assert_eq!(info.profile, Some("received"));
        assert_eq!(info.message_count, 4 * STEPS as u64);
        assert!(
            (info.duration_s - 1.9 - 2e-6).abs() < 1e-9,
            "{}",
            info.duration_s
        );
        let topics: Vec<_> = info
            .topics
            .iter()
            .map(|t| (&t.name, &t.type_name, t.count))
            .collect();
        let first: Vec<_> = infos[0]
            .topics
            .iter()
            .map(|t| (&t.name, &t.type_name, t.count))
            .collect();
        assert_eq!(topics, first);
        assert!(info.accounting.balances(), "{:?}", info.accounting);
    }
    assert_eq!(infos[1].files[0].storage, "sqlite3");
    assert_eq!(infos[1].files[0].distro.as_deref(), Some("meshwatch"));

    let json = serde_json::to_value(&infos[0]).unwrap();
    assert_eq!(json["robots"], serde_json::json!(["robot7"]));
    assert_eq!(json["profile"], "received");
    assert!(json["duration_s"].is_f64());
    assert_eq!(
        json["topics"][0],
        serde_json::json!({
            "name": "/ground_truth/robot7/pose",
            "type": "geometry_msgs/msg/PoseStamped",
            "count": STEPS,
            "declared": STEPS,
            "definition": "embedded",
            "message_encoding": "cdr",
            "schema_encoding": "ros2msg",
            "undecodable": null,
            "read_by": "schema",
        })
    );
    let text = render(&infos[1]);
    assert!(text.contains("robots    robot7"), "{text}");
    assert!(text.contains("/robot7/received"), "{text}");
    assert!(text.contains("profile   received"), "{text}");
}

#[test]
fn odometry_only_logs_of_several_files_have_the_odometry_profile() {
    let mut paths: Vec<PathBuf> = Vec::new();
    for r in ["tb3_10", "tb3_2"] {
        let path = scratch_path(&format!("info_{r}.mcap"));
        let mut w = LogWriter::create(&path, Format::Mcap).unwrap();
        for k in 0..5 {
            w.write(&format!("/{r}/odom"), 1_000 + k, &odometry(k as u32))
                .unwrap();
        }
        w.finish().unwrap();
        paths.push(path);
    }
    let info = describe(&paths).unwrap();
    assert_eq!(info.robots, ["tb3_2", "tb3_10"]);
    assert_eq!(info.profile, Some("odometry"));
    assert_eq!(info.files.len(), 2);
    assert_eq!(info.message_count, 10);
}

#[test]
fn types_outside_the_log_schema_decode_to_values_on_request() {
    // A Status written under a topic whose schema we give another name:
    // the dynamic decoder reads it from the embedded definition.
    let path = scratch_path("info_other.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let schema = w
        .add_schema(
            "fleet_msgs/msg/Beacon",
            "ros2msg",
            b"string robot\nfloat64 volts\nuint8[] blob\n",
        )
        .unwrap();
    let ch = w
        .add_channel(schema, "/robot3/beacon", "cdr", &Default::default())
        .unwrap();
    let payload = [
        0, 1, 0, 0, // header
        3, 0, 0, 0, b'r', b'3', 0, 0, // "r3", pad to 8
        0, 0, 0, 0, 0, 0, 0x28, 0x40, // 12.0
        2, 0, 0, 0, 7, 9, // blob
    ];
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 5,
            publish_time: 5,
        },
        &payload,
    )
    .unwrap();
    w.finish().unwrap();
    drop(w);
    let mut cheap = meshwatch_ingest::open(&path).unwrap();
    assert!(matches!(
        cheap.next().unwrap().unwrap().message,
        Message::Other { .. }
    ));
    let options = OpenOptions {
        decode_other: true,
        ..OpenOptions::default()
    };
    let mut reader = open_with(&path, &options).unwrap();
    let Message::Value { type_name, value } = reader.next().unwrap().unwrap().message else {
        panic!("a value")
    };
    assert_eq!(&*type_name, "fleet_msgs/msg/Beacon");
    assert_eq!(
        serde_json::to_value(&value).unwrap(),
        serde_json::json!({"robot": "r3", "volts": 12.0, "blob": [7, 9]})
    );
    let info = describe(&[path]).unwrap();
    assert_eq!(
        info.topics[0].definition,
        meshwatch_ingest::DefinitionSource::Embedded
    );
    assert_eq!(info.robots, Vec::<String>::new());
}

#[test]
fn a_user_msg_path_supplies_definitions_a_recording_lacks() {
    let dir = scratch_path("info_msgs");
    std::fs::create_dir_all(dir.join("fleet_msgs/msg")).unwrap();
    std::fs::write(
        dir.join("fleet_msgs/msg/Beacon.msg"),
        "string robot\nfloat64 volts\n",
    )
    .unwrap();
    let path = scratch_path("info_nodef.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let schema = w
        .add_schema("fleet_msgs/msg/Beacon", "ros2msg", b"")
        .unwrap();
    let ch = w
        .add_channel(schema, "/b", "cdr", &Default::default())
        .unwrap();
    let payload = [
        0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xf0, 0x3f,
    ];
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 5,
            publish_time: 5,
        },
        &payload,
    )
    .unwrap();
    w.finish().unwrap();
    drop(w);
    let options = OpenOptions {
        decode_other: true,
        msg_paths: vec![dir],
        ..OpenOptions::default()
    };
    let mut reader = open_with(&path, &options).unwrap();
    assert_eq!(
        reader.topics()[0].definition,
        meshwatch_ingest::DefinitionSource::User
    );
    let Message::Value { value, .. } = reader.next().unwrap().unwrap().message else {
        panic!("a value")
    };
    assert_eq!(
        value.field("volts"),
        Some(&meshwatch_ingest::Value::F64(1.0))
    );
    // Without the path there is no definition: skipped, with the reason.
    let mut reader = open_with(
        &path,
        &OpenOptions {
            decode_other: true,
            ..OpenOptions::default()
        },
    )
    .unwrap();
    assert!(reader.next().is_none());
    assert!(
        reader.skipped()[0].reason.contains("no usable definition"),
        "{:?}",
        reader.skipped()
    );
}
