//! Received broadcasts' names read as ids (`LogReader::resolve_names_in`):
//! every record is the plain read's record, a resolved broadcast's names
//! given by its ids instead of its strings; a copy a replay sets aside, a
//! name the table does not have and a name that is not UTF-8 are read as
//! strings (or skipped) exactly as without a table. On the bundled sample
//! logs, the fixture in every format ingest writes, and several files
//! merged.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use meshwatch_analyze::{Broadcast, RobotTable, TopicRole};
use meshwatch_ingest::{open_many, Format, LogReader, Message, OpenOptions, Record, RosMessage};

use crate::common::scratch;
use crate::fixtures::{broadcast, write_sample_log};

fn read_all(mut reader: LogReader) -> Vec<Record> {
    let mut out = Vec::new();
    let mut record = Record::default();
    while let Some(item) = reader.next_into(&mut record) {
        item.expect("the log reads");
        out.push(record.clone());
    }
    out
}

/// The records of `paths`, read plainly and with their names as ids in
/// `table`, checked against each other; how many were resolved.
fn read_both(paths: &[PathBuf], table: &RobotTable) -> (usize, usize) {
    let open = || open_many(paths, &OpenOptions::default()).expect("the log opens");
    let plain = read_all(open());
    let mut reader = open();
    reader.resolve_names_in(Some(Arc::new(table.clone())));
    let resolved = read_all(reader);
    assert_eq!(plain.len(), resolved.len(), "{paths:?}: the same records");
    let mut n = 0;
    for (k, (p, r)) in plain.iter().zip(&resolved).enumerate() {
        let Some(ids) = r.resolved_names() else {
            assert_eq!(
                p, r,
                "{paths:?}: record {k}, not resolved, is the plain one"
            );
            continue;
        };
        n += 1;
        assert_eq!((&p.topic, p.log_time_ns), (&r.topic, r.log_time_ns));
        let (Message::Broadcast(pm), Message::Broadcast(rm)) = (&p.message, &r.message) else {
            panic!("{paths:?}: record {k} resolved, but not a broadcast: {r:?}");
        };
        let Some(TopicRole::Received(robot)) = TopicRole::classify(&r.topic) else {
            panic!("{paths:?}: record {k} resolved on {}", r.topic);
        };
        assert!(rm.sender.is_empty() && rm.receiver.is_empty() && rm.neighbors.is_empty());
        assert_eq!(table.name(ids.receiver()), robot);
        assert!(pm.receiver.is_empty() || pm.receiver == robot);
        assert_eq!(table.name(ids.sender()), pm.sender);
        let neighbors: Vec<&str> = ids.neighbors().iter().map(|&i| table.name(i)).collect();
        assert_eq!(
            neighbors, pm.neighbors,
            "{paths:?}: record {k}'s neighbours"
        );
        let named = Broadcast {
            sender: pm.sender.clone(),
            receiver: pm.receiver.clone(),
            neighbors: pm.neighbors.clone(),
            ..rm.clone()
        };
        assert_eq!(&named, pm, "{paths:?}: record {k}, but for its names");
    }
    (n, plain.len())
}

fn sample_logs() -> Vec<PathBuf> {
    let dir = crate::common::repo_root().join("sample_logs");
    let mut logs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    logs.sort();
    logs
}

/// Every robot a log's received broadcasts name.
fn robots_of(paths: &[PathBuf]) -> RobotTable {
    let records = read_all(open_many(paths, &OpenOptions::default()).unwrap());
    let mut table = RobotTable::default();
    for r in &records {
        if let Message::Broadcast(m) = &r.message {
            for name in [&m.sender, &m.receiver].into_iter().chain(&m.neighbors) {
                table.id(name);
            }
        }
        if let Some(TopicRole::Received(robot)) = TopicRole::classify(&r.topic) {
            table.id(&robot);
        }
    }
    table
}

#[test]
fn the_sample_logs_read_with_names_as_ids_are_the_plain_reads() {
    let logs = sample_logs();
    assert!(logs.len() >= 4, "the bundled sample logs: {logs:?}");
    for log in logs {
        let paths = [log];
        let (resolved, all) = read_both(&paths, &robots_of(&paths));
        // Most of a sample log is received broadcasts, every one resolvable.
        assert!(
            2 * resolved > all,
            "{paths:?}: {resolved} of {all} resolved"
        );
    }
}

#[test]
fn every_written_format_and_a_merge_read_with_names_as_ids() {
    let dir = scratch("names_as_ids_formats");
    let mut paths = Vec::new();
    for (format, name) in [
        (Format::Mcap, "log.mcap"),
        (Format::Rosbag2Sqlite3, "bag_db3"),
        (Format::Rosbag2Mcap, "bag_mcap"),
    ] {
        let path = dir.join(name);
        write_sample_log(&path, format);
        paths.push(path);
    }
    let table = robots_of(&paths);
    for path in &paths {
        let (resolved, _) = read_both(std::slice::from_ref(path), &table);
        assert_eq!(resolved, crate::fixtures::STEPS as usize, "{path:?}");
    }
    let (resolved, _) = read_both(&paths, &table);
    assert_eq!(resolved, 3 * crate::fixtures::STEPS as usize, "merged");
    // A table without robot9: the broadcasts that name it as a neighbour
    // are read as strings.
    let names: Vec<&str> = (table.names().iter())
        .map(String::as_str)
        .filter(|&n| n != "robot9")
        .collect();
    let (resolved, _) = read_both(&paths[..1], &RobotTable::new(&names));
    let naming_robot9 = (0..crate::fixtures::STEPS)
        .filter(|&k| broadcast(k).neighbors.iter().any(|n| n == "robot9"))
        .count();
    assert!(naming_robot9 > 0);
    assert_eq!(resolved, crate::fixtures::STEPS as usize - naming_robot9);
}

/// Writes `payloads` as `/robot7/received` broadcasts, one per 100 ms.
fn write_payloads(path: &Path, payloads: &[Vec<u8>]) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(file)
        .unwrap();
    let name = "meshwatch_msgs/msg/Broadcast";
    let text = meshwatch_ingest::schema_text(name).unwrap();
    let schema = w.add_schema(name, "ros2msg", text.as_bytes()).unwrap();
    let ch = (w.add_channel(schema, "/robot7/received", "cdr", &BTreeMap::new())).unwrap();
    for (k, payload) in payloads.iter().enumerate() {
        let t = 1_000_000_000 + k as u64 * 100_000_000;
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: k as u32,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, payload).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn copies_a_replay_sets_aside_and_names_it_cannot_resolve_read_as_strings() {
    let with = |sender: &str, receiver: &str, neighbors: &[&str]| {
        let mut payload = Vec::new();
        Broadcast {
            sender: sender.into(),
            receiver: receiver.into(),
            neighbors: neighbors.iter().map(|n| n.to_string()).collect(),
            ..broadcast(1)
        }
        .encode(&mut payload);
        payload
    };
    let good = with("robot1", "robot7", &["robot2"]);
    // robot1's name with a byte that is not UTF-8 (it is skipped, not read).
    let mut not_utf8 = good.clone();
    let at = (not_utf8.windows(6)).position(|w| w == b"robot1").unwrap();
    not_utf8[at + 5] = 0xff;
    let payloads = [
        good.clone(),
        with("robot1", "", &["robot2"]), // off the air: resolved
        with("robot1", "robot8", &["robot2"]), // another robot's copy
        with("robot7", "robot7", &["robot2"]), // the receiver's own
        with("", "robot7", &["robot2"]), // no sender
        with("ghost", "robot7", &["robot2"]), // a sender it lacks
        with("robot1", "robot7", &["robot2", "ghost"]), // a neighbour it lacks
        not_utf8,
        good[..good.len() - 8].to_vec(), // cut short: skipped
        good,
    ];
    let path = scratch("names_as_ids_aside").join("aside.mcap");
    write_payloads(&path, &payloads);
    let table = RobotTable::new(&["robot1", "robot2", "robot7", "robot8"]);
    let (resolved, all) = read_both(std::slice::from_ref(&path), &table);
    assert_eq!((resolved, all), (3, 8), "two skipped, three resolved");
    // The skips are the plain read's: the same topics, times and reasons.
    let skips = |table: Option<Arc<RobotTable>>| {
        let mut reader = open_many(std::slice::from_ref(&path), &OpenOptions::default()).unwrap();
        reader.resolve_names_in(table);
        let mut record = Record::default();
        while let Some(item) = reader.next_into(&mut record) {
            item.unwrap();
        }
        reader.skipped()
    };
    let plain = skips(None);
    assert_eq!(plain.iter().map(|s| s.count).sum::<u64>(), 2, "{plain:?}");
    assert_eq!(skips(Some(Arc::new(table))), plain);
}
