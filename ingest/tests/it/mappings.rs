//! The mission's `[[topics]]` applied by the reader: a topic of a schema
//! type under another name, read through a mapping that gives no fields;
//! and a mapping that names a type the topic does not carry.

use crate::common::*;
use meshwatch_analyze::{Broadcast, MappedRole, Odometry, Pose, Time, TopicMapping};
use meshwatch_ingest::{open_with, Format, LogWriter, Message, OpenOptions};

fn renamed(topic: &str, role: MappedRole) -> TopicMapping {
    TopicMapping {
        topic: topic.into(),
        role,
        ..TopicMapping::default()
    }
}

#[test]
fn a_schema_type_under_another_name_is_read_as_its_roles_topic() {
    let path = scratch_path("mapping_renamed.mcap");
    let mut log = LogWriter::create(&path, Format::Mcap).unwrap();
    for k in 0..5 {
        let mut odom = Odometry {
            pose: Pose::planar(k as f64, 0.0, 0.0),
            ..Odometry::default()
        };
        odom.header.stamp = Time::from_nanos(k * 100_000_000);
        log.write("/tb3_1/odometry/filtered", k as u64 * 100_000_000, &odom)
            .unwrap();
        let b = Broadcast {
            sender: "tb3_2".into(),
            receiver: "tb3_1".into(),
            ..Broadcast::default()
        };
        log.write("/tb3_1/radio/in", k as u64 * 100_000_000 + 1, &b)
            .unwrap();
    }
    log.finish().unwrap();
    let options = OpenOptions {
        mappings: vec![
            renamed("/{robot}/odometry/filtered", MappedRole::Odometry),
            // A broadcast topic mapped as odometry: the type does not fit.
            renamed("/{robot}/radio/in", MappedRole::Odometry),
        ],
        ..OpenOptions::default()
    };
    let mut reader = open_with(&path, &options).unwrap();
    let filtered = reader
        .topics()
        .iter()
        .find(|t| t.topic == "/tb3_1/odometry/filtered")
        .unwrap();
    assert_eq!(filtered.mapped, Some((0, "/tb3_1/odom".to_owned())));
    let radio = reader
        .topics()
        .iter()
        .find(|t| t.topic == "/tb3_1/radio/in")
        .unwrap();
    let why = radio.undecodable.as_deref().unwrap();
    assert!(
        why.contains("mapping topics[1]") && why.contains("is not nav_msgs/msg/Odometry"),
        "{why}"
    );
    let records: Vec<_> = (&mut reader).map(|r| r.unwrap()).collect();
    assert_eq!(records.len(), 5, "the radio topic's messages are skipped");
    for (k, r) in records.iter().enumerate() {
        assert_eq!(&*r.topic, "/tb3_1/odom");
        let Message::Odometry(o) = &r.message else {
            panic!("{:?}", r.message);
        };
        assert_eq!(o.pose.position[0], k as f64);
    }
    assert_eq!(reader.skipped().iter().map(|s| s.count).sum::<u64>(), 5);
    assert!(reader.accounting().balances(), "{:?}", reader.accounting());
}
