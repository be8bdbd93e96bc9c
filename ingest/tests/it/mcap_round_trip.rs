//! MCAP written by `LogWriter` reads back through `open`, field for field.

use crate::common::*;
use crate::fixtures::*;
use meshwatch_ingest::{open, Format, Message};

#[test]
fn mcap_round_trip_yields_every_message_in_log_time_order() {
    let path = scratch_path("round_trip.mcap");
    let summary = write_sample_log(&path, Format::Mcap);
    assert_eq!(summary.message_count(), 4 * STEPS as u64);

    let mut reader = open(&path).unwrap();
    assert!(reader.is_time_ordered());
    assert_eq!(reader.metadata()["mission"], mission_metadata());
    assert_eq!(reader.metadata()["ground_truth"]["attacks"], "[]");
    let topics: Vec<_> = reader
        .topics()
        .iter()
        .map(|t| (t.topic.as_str(), t.type_name.as_str(), t.message_count))
        .collect();
    assert_eq!(
        topics,
        [
            (
                "/ground_truth/robot7/pose",
                "geometry_msgs/msg/PoseStamped",
                Some(20)
            ),
            ("/robot7/odom", "nav_msgs/msg/Odometry", Some(20)),
            ("/robot7/received", "meshwatch_msgs/msg/Broadcast", Some(20)),
            ("/robot7/status", "meshwatch_msgs/msg/Status", Some(20)),
        ]
    );

    let records: Vec<_> = (&mut reader).map(|r| r.unwrap()).collect();
    assert_eq!(records.len(), 4 * STEPS as usize);
    assert!(records
        .windows(2)
        .all(|w| w[0].log_time_ns <= w[1].log_time_ns));
    let (mut b, mut o, mut p, mut s) = (0, 0, 0, 0);
    for r in &records {
        match &r.message {
            Message::Broadcast(m) => {
                assert_eq!(&*r.topic, "/robot7/received");
                assert_eq!(*m, broadcast(b));
                b += 1;
            }
            Message::Odometry(m) => {
                assert_eq!(**m, odometry(o));
                o += 1;
            }
            Message::Pose(m) => {
                assert_eq!(*m, pose(p));
                p += 1;
            }
            Message::Status(m) => {
                assert_eq!(*m, status(s));
                s += 1;
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!((b, o, p, s), (STEPS, STEPS, STEPS, STEPS));
    assert!(reader.skipped().is_empty());
}

#[test]
fn identical_inputs_write_byte_identical_mcap() {
    let a = scratch_path("deterministic_a.mcap");
    let b = scratch_path("deterministic_b.mcap");
    write_sample_log(&a, Format::Mcap);
    write_sample_log(&b, Format::Mcap);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn a_cut_off_mcap_reads_linearly_and_reports_the_cut() {
    let path = scratch_path("cut_source.mcap");
    write_sample_log(&path, Format::Mcap);
    let bytes = std::fs::read(&path).unwrap();
    let cut = scratch_path("cut.mcap");
    // Cutting off the summary and footer leaves the data section whole.
    std::fs::write(&cut, &bytes[..bytes.len() * 9 / 10]).unwrap();
    let mut reader = open(&cut).unwrap();
    assert!(!reader.is_time_ordered());
    assert_eq!(reader.metadata()["mission"], mission_metadata());
    let ok = (&mut reader).filter(|r| r.as_ref().is_ok()).count();
    assert_eq!(ok, 4 * STEPS as usize, "the one chunk is whole");
    // The data end record survived: nothing is reported lost.
    assert!(reader.losses().is_empty(), "{:?}", reader.losses());
    assert_eq!(reader.accounting().declared, None);
}

#[test]
fn undecodable_messages_are_counted_with_topic_time_and_reason() {
    use meshwatch_ingest::RosMessage;
    use std::collections::BTreeMap;

    let path = scratch_path("undecodable.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let none = BTreeMap::new();
    let schema = w
        .add_schema("meshwatch_msgs/msg/Broadcast", "ros2msg", b"")
        .unwrap();
    let received = w
        .add_channel(schema, "/robot1/received", "cdr", &none)
        .unwrap();
    let markers_schema = w
        .add_schema("visualization_msgs/msg/MarkerArray", "ros2msg", b"")
        .unwrap();
    let markers = w
        .add_channel(markers_schema, "/markers", "cdr", &none)
        .unwrap();
    let json = w
        .add_channel(schema, "/robot2/received", "json", &none)
        .unwrap();
    let mut good = Vec::new();
    broadcast(1).encode(&mut good);
    let mut send = |channel_id, log_time, data: &[u8]| {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: 0,
            log_time,
            publish_time: log_time,
        };
        w.write_to_known_channel(&header, data).unwrap();
    };
    send(received, 10, &good);
    send(received, 20, &good[..good.len() - 3]);
    send(received, 30, &good[..good.len() - 3]);
    send(received, 40, &[0, 9, 0, 0]);
    send(markers, 50, &[1, 2, 3]);
    send(json, 60, b"{}");
    w.finish().unwrap();
    drop(w);

    let mut reader = open(&path).unwrap();
    let records: Vec<_> = (&mut reader).map(|r| r.unwrap()).collect();
    assert_eq!(records.len(), 2);
    assert_eq!(records[0].message, Message::Broadcast(broadcast(1)));
    assert_eq!(
        records[1].message,
        Message::Other {
            type_name: "visualization_msgs/msg/MarkerArray".into()
        }
    );
    let skipped: Vec<_> = reader
        .skipped()
        .into_iter()
        .map(|s| (s.topic, s.reason, s.first_log_time_ns, s.count))
        .collect();
    assert_eq!(
        skipped,
        [
            (
                "/robot1/received".to_owned(),
                "neighbors: length past the end".to_owned(),
                20,
                2
            ),
            (
                "/robot1/received".to_owned(),
                "unsupported encapsulation [00, 09]".to_owned(),
                40,
                1
            ),
            (
                "/robot2/received".to_owned(),
                "message encoding \"json\" is neither CDR nor ROS 1".to_owned(),
                60,
                1
            ),
        ]
    );
}

#[test]
fn a_topic_keeps_the_type_it_was_first_written_with() {
    use meshwatch_ingest::{LogWriter, WriteError};
    for (format, name) in [
        (Format::Mcap, "conflict.mcap"),
        (Format::Rosbag2Sqlite3, "conflict_sqlite"),
        (Format::Rosbag2Mcap, "conflict_mcap"),
    ] {
        let mut log = LogWriter::create(scratch_path(name), format).unwrap();
        log.write("/robot1/odom", 1, &odometry(0)).unwrap();
        let err = log.write("/robot1/odom", 2, &pose(0)).unwrap_err();
        assert!(
            matches!(
                err,
                WriteError::TopicTypeConflict {
                    first: "nav_msgs/msg/Odometry",
                    now: "geometry_msgs/msg/PoseStamped",
                    ..
                }
            ),
            "{format:?}: {err}"
        );
        log.finish().unwrap();
    }
}
