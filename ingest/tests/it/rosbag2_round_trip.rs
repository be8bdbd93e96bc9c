//! rosbag2 bags written by `LogWriter` read back through `open`, field for
//! field, in both storages.

use crate::common::*;
use crate::fixtures::*;
use meshwatch_ingest::{open, Format, Message};

fn check_reads_back(format: Format, name: &str) {
    let dir = scratch_path(name);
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
            Message::Odometry(o) => Some((**o).clone()),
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
    let dir = scratch_path("bag_alone");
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
    let dir = scratch_path("bag_exists");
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
        let (da, db) = (scratch_path("det_a"), scratch_path("det_b"));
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

/// Reads to the end, insisting on no error.
fn count_records(reader: &mut meshwatch_ingest::LogReader) -> u64 {
    let mut n = 0;
    for r in reader {
        r.expect("a damaged file is a loss, not an error");
        n += 1;
    }
    n
}

/// A bag whose `.db3` is cut at `fraction` of its bytes: the rows before the
/// cut are read, the rest counted as lost from `metadata.yaml`, and the
/// accounting balances (issue 8).
fn cut_db3(name: &str, fraction: f64) {
    let dir = scratch_path(name);
    write_sample_log(&dir, Format::Rosbag2Sqlite3);
    let db = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "db3"))
        .expect("the bag has a .db3");
    let bytes = std::fs::read(&db).unwrap();
    std::fs::write(&db, &bytes[..(bytes.len() as f64 * fraction) as usize]).unwrap();
    let mut reader = open(&dir).expect("a bag with a cut .db3 opens");
    let read = count_records(&mut reader);
    let a = reader.accounting();
    assert_eq!(a.declared, Some(4 * STEPS as u64));
    assert!(read < 4 * STEPS as u64, "{a:?}");
    assert!(
        a.balances(),
        "read + lost is what metadata.yaml declares: {a:?}"
    );
    let losses = reader.losses();
    assert_eq!(losses.len(), 1, "{losses:?}");
    assert_eq!(losses[0].file, db);
    assert!(losses[0].reason.contains("cut off"), "{losses:?}");

    // The .db3 alone: the same rows, the loss's count unknown.
    let mut alone = open(&db).expect("a cut .db3 opens alone");
    let n = count_records(&mut alone);
    assert_eq!(n, read);
    let losses = alone.losses();
    assert_eq!(losses.len(), 1, "{losses:?}");
    assert_eq!(losses[0].messages, None, "{losses:?}");
}

#[test]
fn a_bag_with_a_cut_db3_reads_up_to_the_cut_and_counts_the_rest() {
    cut_db3("bag_cut_half", 0.5);
    cut_db3("bag_cut_most", 0.9);
}

#[test]
fn a_metadata_yaml_declaring_fewer_messages_than_stored_is_a_warning() {
    let dir = scratch_path("bag_surplus");
    write_sample_log(&dir, Format::Rosbag2Sqlite3);
    let yaml = dir.join("metadata.yaml");
    let text = std::fs::read_to_string(&yaml).unwrap();
    let held = 4 * STEPS as u64;
    let declared = format!("  message_count: {held}\n");
    assert!(text.contains(&declared), "{text}");
    std::fs::write(&yaml, text.replacen(&declared, "  message_count: 7\n", 1)).unwrap();
    let mut reader = open(&dir).unwrap();
    assert_eq!((&mut reader).count() as u64, held);
    assert!(reader.losses().is_empty(), "{:?}", reader.losses());
    let warnings = reader.warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(warnings[0].file, yaml);
    assert!(
        warnings[0].message.contains(&format!(
            "declares 7 messages, the storage files hold {held}"
        )),
        "{warnings:?}"
    );
}
