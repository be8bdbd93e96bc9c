//! rosbag2 bags written by `LogWriter` read back through `open`, field for
//! field, in both storages.

mod common;

use common::*;
use meshwatch_ingest::{open, Format, Message};

fn check_reads_back(format: Format, name: &str) {
    let dir = scratch(name);
    let summary = write_sample_log(&dir, format);
    assert_eq!(summary.message_count(), 4 * STEPS as u64);
    assert!(dir.join("metadata.yaml").is_file());

    let mut reader = open(&dir).unwrap();
    assert_eq!(reader.format(), format);
    assert_eq!(reader.distro(), Some("meshwatch"));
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
    let broadcasts: Vec<_> = records
        .iter()
        .filter_map(|r| match &r.message {
            Message::Broadcast(b) => Some(b.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(broadcasts, (0..STEPS).map(broadcast).collect::<Vec<_>>());
    let odoms: Vec<_> = records
        .iter()
        .filter_map(|r| match &r.message {
            Message::Odometry(o) => Some(o.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(odoms, (0..STEPS).map(odometry).collect::<Vec<_>>());
    let statuses: Vec<_> = records
        .iter()
        .filter_map(|r| match &r.message {
            Message::Status(s) => Some(s.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(statuses, (0..STEPS).map(status).collect::<Vec<_>>());
    let poses: Vec<_> = records
        .iter()
        .filter_map(|r| match &r.message {
            Message::Pose(p) => Some(p.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(poses, (0..STEPS).map(pose).collect::<Vec<_>>());
    assert!(reader.skipped().is_empty());
}

#[test]
fn rosbag2_sqlite3_bag_reads_back_field_for_field() {
    check_reads_back(Format::Rosbag2Sqlite3, "bag_sqlite");
}

#[test]
fn rosbag2_mcap_bag_reads_back_field_for_field() {
    check_reads_back(Format::Rosbag2Mcap, "bag_mcap");
}

#[test]
fn a_db3_given_alone_reads_with_its_topics_and_metadata() {
    let dir = scratch("bag_alone");
    write_sample_log(&dir, Format::Rosbag2Sqlite3);
    let mut reader = open(dir.join("bag_alone_0.db3")).unwrap();
    assert_eq!(reader.format(), Format::Rosbag2Sqlite3);
    assert_eq!(reader.topics().len(), 4);
    assert!(reader.topics().iter().all(|t| t.message_count == Some(20)));
    assert_eq!(reader.metadata()["mission"], mission_metadata());
    assert_eq!(
        (&mut reader).filter(|r| r.is_ok()).count(),
        4 * STEPS as usize
    );
}

#[test]
fn an_existing_bag_directory_is_not_overwritten() {
    let dir = scratch("bag_exists");
    std::fs::create_dir_all(&dir).unwrap();
    let err = meshwatch_ingest::LogWriter::create(&dir, Format::Rosbag2Sqlite3)
        .err()
        .expect("refuses an existing directory");
    assert!(err.to_string().contains("already exists"), "{err}");
}

#[test]
fn identical_inputs_write_byte_identical_bags() {
    for (format, storage_file) in [
        (Format::Rosbag2Sqlite3, "bag_0.db3"),
        (Format::Rosbag2Mcap, "bag_0.mcap"),
    ] {
        // Same bag name in two places: the name is part of the content.
        let (da, db) = (scratch("det_a"), scratch("det_b"));
        std::fs::create_dir_all(&da).unwrap();
        std::fs::create_dir_all(&db).unwrap();
        let (da, db) = (da.join("bag"), db.join("bag"));
        write_sample_log(&da, format);
        write_sample_log(&db, format);
        for file in [storage_file, "metadata.yaml"] {
            let same =
                std::fs::read(da.join(file)).unwrap() == std::fs::read(db.join(file)).unwrap();
            assert!(same, "{format:?}: {file} differs between identical runs");
        }
    }
}
