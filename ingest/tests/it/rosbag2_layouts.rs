//! rosbag2 bags as every distro from Foxy to Jazzy lays them out, written by
//! hand from rosbag2's formats: sqlite3 schemas with and without the
//! `schema`, `metadata` and `message_definitions` tables (and Foxy's early
//! `topics` without `offered_qos_profiles`), `metadata.yaml` versions 4 to 7
//! (8 and 9 come from rosbags in python_peer.rs), bags split over several
//! files, a missing piece, a storage that holds less than its metadata
//! declares; and several recordings merged by `open_many`.

use std::path::Path;

use crate::common::*;
use crate::fixtures::*;
use meshwatch_ingest::{
    open, open_many, DefinitionSource, Format, LogWriter, Message, OpenOptions, RosMessage,
};
use rusqlite::{params, Connection};

const FOXY_EARLY: &str = "
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);";

const FOXY: &str = "
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);";

const HUMBLE: &str = "
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
INSERT INTO schema VALUES (3, 'humble');
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);";

const IRON: &str = "
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
INSERT INTO schema VALUES (4, 'iron');
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL,
  metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
  encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);";

/// Writes broadcasts `ks` on /robot7/received and odometry on /robot7/odom
/// into a new `.db3` of layout `ddl`.
fn write_db3(path: &Path, ddl: &str, ks: std::ops::Range<u32>) {
    let conn = Connection::open(path).unwrap();
    conn.execute_batch(ddl).unwrap();
    conn.execute_batch("BEGIN").unwrap();
    let cols = |table: &str| -> Vec<String> {
        let mut stmt = conn
            .prepare(&format!("PRAGMA table_info({table})"))
            .unwrap();
        let names = stmt.query_map([], |r| r.get::<_, String>(1)).unwrap();
        names.map(|n| n.unwrap()).collect()
    };
    let topic_cols = cols("topics");
    for (id, name, ty) in [
        (1, "/robot7/received", "meshwatch_msgs/msg/Broadcast"),
        (2, "/robot7/odom", "nav_msgs/msg/Odometry"),
    ] {
        let mut names = vec!["id", "name", "type", "serialization_format"];
        let mut values: Vec<String> = vec![
            id.to_string(),
            format!("'{name}'"),
            format!("'{ty}'"),
            "'cdr'".into(),
        ];
        for extra in ["offered_qos_profiles", "type_description_hash"] {
            if topic_cols.iter().any(|c| c == extra) {
                names.push(extra);
                values.push("''".into());
            }
        }
        conn.execute(
            &format!(
                "INSERT INTO topics({}) VALUES ({})",
                names.join(", "),
                values.join(", ")
            ),
            [],
        )
        .unwrap();
        if !cols("message_definitions").is_empty() {
            let text = meshwatch_ingest::schema_text(ty).unwrap();
            conn.execute(
                "INSERT INTO message_definitions(topic_type, encoding, \
                 encoded_message_definition, type_description_hash) VALUES (?1, 'ros2msg', ?2, '')",
                params![ty, text],
            )
            .unwrap();
        }
    }
    for k in ks {
        let t = time(k) as i64;
        let mut b = Vec::new();
        broadcast(k).encode(&mut b);
        let mut o = Vec::new();
        odometry(k).encode(&mut o);
        conn.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            params![t + 1, b],
        )
        .unwrap();
        conn.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (2, ?1, ?2)",
            params![t, o],
        )
        .unwrap();
    }
    conn.execute_batch("COMMIT").unwrap();
}

fn time(k: u32) -> u64 {
    1_000_000_000 + k as u64 * 100_000_000
}

/// `metadata.yaml` of `version` (4 to 7) for files holding `per_file` steps each.
fn metadata_yaml(version: u32, files: &[(&str, u32)], declared_extra: u64) -> String {
    let total: u64 = files.iter().map(|f| 2 * f.1 as u64).sum::<u64>() + declared_extra;
    let steps: u64 = files.iter().map(|f| f.1 as u64).sum();
    let qos = "\"- history: 3\\n  depth: 0\\n  reliability: 1\"";
    let mut y = format!(
        "rosbag2_bagfile_information:\n  version: {version}\n  storage_identifier: sqlite3\n  \
         relative_file_paths:\n"
    );
    for (f, _) in files {
        y += &format!("    - {f}\n");
    }
    y += &format!(
        "  duration:\n    nanoseconds: 2000000000\n  starting_time:\n    \
         nanoseconds_since_epoch: 1000000000\n  message_count: {total}\n  topics_with_message_count:\n"
    );
    for (name, ty) in [
        ("/robot7/received", "meshwatch_msgs/msg/Broadcast"),
        ("/robot7/odom", "nav_msgs/msg/Odometry"),
    ] {
        y += &format!(
            "    - topic_metadata:\n        name: {name}\n        type: {ty}\n        \
             serialization_format: cdr\n        offered_qos_profiles: {qos}\n"
        );
        if version >= 7 {
            y += "        type_description_hash: \"\"\n";
        }
        y += &format!("      message_count: {steps}\n");
    }
    y += "  compression_format: \"\"\n  compression_mode: \"\"\n";
    if version >= 5 {
        y += "  files:\n";
        for (f, n) in files {
            y += &format!(
                "    - path: {f}\n      starting_time:\n        nanoseconds_since_epoch: 1000000000\n      \
                 duration:\n        nanoseconds: 1000000000\n      message_count: {}\n",
                2 * n
            );
        }
    }
    if version >= 6 {
        y += "  custom_data:\n    mission/mission.toml: \"[model]\\ndt = 0.1\\n\"\n";
    }
    y
}

fn check_bag(dir: &Path, steps: std::ops::Range<u32>, definition: DefinitionSource) {
    let mut reader = open(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    assert_eq!(reader.format(), Format::Rosbag2Sqlite3);
    let mut got_b = Vec::new();
    let mut got_o = Vec::new();
    let mut last = 0;
    for r in &mut reader {
        let r = r.unwrap();
        assert!(r.log_time_ns >= last, "time-ordered");
        last = r.log_time_ns;
        match r.message {
            Message::Broadcast(b) => got_b.push(b),
            Message::Odometry(o) => got_o.push(*o),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(
        got_b,
        steps.clone().map(broadcast).collect::<Vec<_>>(),
        "{}",
        dir.display()
    );
    assert_eq!(got_o, steps.clone().map(odometry).collect::<Vec<_>>());
    assert!(
        reader.topics().iter().all(|t| t.definition == definition),
        "{:?}",
        reader.topics()
    );
}

#[test]
fn every_sqlite_layout_from_foxy_to_jazzy_reads_with_every_metadata_version() {
    for (layout, ddl, def) in [
        ("foxy_early", FOXY_EARLY, DefinitionSource::Bundled),
        ("foxy", FOXY, DefinitionSource::Bundled),
        ("humble", HUMBLE, DefinitionSource::Bundled),
        ("iron", IRON, DefinitionSource::Embedded),
    ] {
        for version in 4..=7 {
            let dir = scratch_path(&format!("layout_{layout}_v{version}"));
            std::fs::create_dir_all(&dir).unwrap();
            write_db3(&dir.join("bag_0.db3"), ddl, 0..12);
            std::fs::write(
                dir.join("metadata.yaml"),
                metadata_yaml(version, &[("bag_0.db3", 12)], 0),
            )
            .unwrap();
            check_bag(&dir, 0..12, def);
            let reader = open(&dir).unwrap();
            if version >= 6 {
                assert_eq!(
                    reader.metadata()["mission"]["mission.toml"],
                    "[model]\ndt = 0.1\n"
                );
            }
            // The .db3 alone reads too.
            let alone = open(dir.join("bag_0.db3")).unwrap();
            assert_eq!(alone.topics().len(), 2);
            let expect_distro = match layout {
                "humble" => Some("humble"),
                "iron" => Some("iron"),
                _ => None,
            };
            assert_eq!(alone.distro(), expect_distro, "{layout}");
            assert_eq!(alone.filter(|r| r.is_ok()).count(), 24);
        }
    }
}

#[test]
fn a_bag_split_over_several_files_reads_in_order_and_a_missing_piece_is_a_loss() {
    let dir = scratch_path("split_bag");
    std::fs::create_dir_all(&dir).unwrap();
    write_db3(&dir.join("split_bag_0.db3"), IRON, 0..5);
    write_db3(&dir.join("split_bag_1.db3"), IRON, 5..9);
    write_db3(&dir.join("split_bag_2.db3"), IRON, 9..15);
    let files = [
        ("split_bag_0.db3", 5),
        ("split_bag_1.db3", 4),
        ("split_bag_2.db3", 6),
    ];
    std::fs::write(dir.join("metadata.yaml"), metadata_yaml(5, &files, 0)).unwrap();
    check_bag(&dir, 0..15, DefinitionSource::Embedded);
    let mut reader = open(&dir).unwrap();
    assert_eq!((&mut reader).count(), 30);
    assert!(reader.accounting().balances(), "{:?}", reader.accounting());

    std::fs::remove_file(dir.join("split_bag_1.db3")).unwrap();
    let mut reader = open(&dir).unwrap();
    let n = (&mut reader).inspect(|r| assert!(r.is_ok())).count();
    assert_eq!(n, 22);
    let losses = reader.losses();
    assert_eq!(losses.len(), 1, "{losses:?}");
    assert_eq!(losses[0].messages, Some(8));
    assert!(losses[0].reason.contains("missing"));
    assert!(reader.accounting().balances(), "{:?}", reader.accounting());
}

#[test]
fn storage_holding_less_than_metadata_declares_is_a_counted_loss() {
    let dir = scratch_path("short_bag");
    std::fs::create_dir_all(&dir).unwrap();
    write_db3(&dir.join("bag_0.db3"), HUMBLE, 0..10);
    std::fs::write(
        dir.join("metadata.yaml"),
        metadata_yaml(5, &[("bag_0.db3", 10)], 7),
    )
    .unwrap();
    let mut reader = open(&dir).unwrap();
    assert_eq!((&mut reader).count(), 20);
    let acc = reader.accounting();
    assert_eq!((acc.declared, acc.lost), (Some(27), 7));
    assert!(acc.balances());
}

#[test]
fn recordings_opened_together_merge_into_one_time_ordered_stream() {
    // One file per robot, in two formats, with interleaved log times.
    let a = scratch_path("merge_robot1.mcap");
    let b = scratch_path("merge_robot2_bag");
    let mut wa = LogWriter::create(&a, Format::Mcap).unwrap();
    let mut wb = LogWriter::create(&b, Format::Rosbag2Sqlite3).unwrap();
    for k in 0..50u32 {
        wa.write("/robot1/received", time(k) + 7, &broadcast(k))
            .unwrap();
        wb.write(
            "/robot2/received",
            time(k) + (k as u64 % 3) * 30_000_000,
            &broadcast(k + 100),
        )
        .unwrap();
    }
    wa.write_metadata("mission", &mission_metadata()).unwrap();
    wa.finish().unwrap();
    wb.finish().unwrap();
    let mut reader = open_many(&[&a, &b], &OpenOptions::default()).unwrap();
    assert_eq!(reader.parts().len(), 2);
    assert_eq!(reader.metadata()["mission"], mission_metadata());
    let topics: Vec<_> = reader.topics().iter().map(|t| t.topic.as_str()).collect();
    assert_eq!(topics, ["/robot1/received", "/robot2/received"]);
    let mut record = meshwatch_ingest::Record::default();
    let mut times = Vec::new();
    let mut per_topic = [0, 0];
    while let Some(r) = reader.next_into(&mut record) {
        r.unwrap();
        times.push(record.log_time_ns);
        per_topic[usize::from(&*record.topic == "/robot2/received")] += 1;
    }
    assert_eq!(per_topic, [50, 50]);
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "merged by log time");
    let acc = reader.accounting();
    assert_eq!((acc.declared, acc.yielded), (Some(100), 100));
    assert!(acc.balances());
    assert!(open_many::<&Path>(&[], &OpenOptions::default()).is_err());
}

/// Every file of `dir` with its bytes, to check that reading wrote nothing.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let bytes = std::fs::read(&p).unwrap();
            (p.file_name().unwrap().to_string_lossy().into_owned(), bytes)
        })
        .collect();
    files.sort();
    files
}

#[test]
fn a_wal_mode_bag_is_read_where_it_lies_writing_nothing_beside_it() {
    // Galactic and later record in WAL journal mode; sqlite opens such a
    // file, even read-only, by creating -shm and -wal files beside it. A
    // recording is evidence: nothing may be written there.
    let dir = scratch_path("wal_mode");
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("bag_0.db3");
    write_db3(&db, HUMBLE, 0..12);
    Connection::open(&db)
        .unwrap()
        .execute_batch("PRAGMA journal_mode = WAL")
        .unwrap();
    std::fs::write(
        dir.join("metadata.yaml"),
        metadata_yaml(5, &[("bag_0.db3", 12)], 0),
    )
    .unwrap();
    let before = snapshot(&dir);
    assert!(before
        .iter()
        .all(|(n, _)| !n.ends_with("-wal") && !n.ends_with("-shm")));
    check_bag(&dir, 0..12, DefinitionSource::Bundled);
    assert_eq!(open(&db).unwrap().filter(|r| r.is_ok()).count(), 24);
    assert_eq!(snapshot(&dir), before, "reading wrote beside the recording");
}

#[test]
fn messages_still_in_a_bags_write_ahead_log_are_read_and_the_log_is_left_as_it_was() {
    // A recorder that stopped before a checkpoint leaves committed messages
    // in `-wal` only: they are read (from a temporary copy), and the
    // recording's files stay byte for byte as they were.
    let dir = scratch_path("pending_wal");
    let live = scratch_path("pending_wal_live");
    for d in [&dir, &live] {
        let _ = std::fs::remove_dir_all(d);
        std::fs::create_dir_all(d).unwrap();
    }
    let db = live.join("bag_0.db3");
    write_db3(&db, HUMBLE, 0..6);
    let conn = Connection::open(&db).unwrap();
    conn.execute_batch("PRAGMA journal_mode = WAL; PRAGMA wal_autocheckpoint = 0")
        .unwrap();
    for k in 6..12 {
        let t = time(k) as i64;
        let (mut b, mut o) = (Vec::new(), Vec::new());
        broadcast(k).encode(&mut b);
        odometry(k).encode(&mut o);
        conn.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (1, ?1, ?2), (2, ?3, ?4)",
            params![t + 1, b, t, o],
        )
        .unwrap();
    }
    // Copied while the recorder's connection is open: the last six steps are
    // in the write-ahead log only.
    for name in ["bag_0.db3", "bag_0.db3-wal"] {
        std::fs::copy(live.join(name), dir.join(name)).unwrap();
    }
    drop(conn);
    assert!(std::fs::metadata(dir.join("bag_0.db3-wal")).unwrap().len() > 0);
    std::fs::write(
        dir.join("metadata.yaml"),
        metadata_yaml(5, &[("bag_0.db3", 12)], 0),
    )
    .unwrap();
    let before = snapshot(&dir);
    check_bag(&dir, 0..12, DefinitionSource::Bundled);
    assert_eq!(snapshot(&dir), before, "reading changed the recording");
}
