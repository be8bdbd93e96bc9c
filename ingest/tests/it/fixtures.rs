//! The ingest tests' fixtures: a small recording holding every message type
//! of the log schema, and its messages as the Python peers print them.

use std::collections::BTreeMap;
use std::path::Path;

use meshwatch_analyze::{Broadcast, Header, Odometry, Pose, PoseStamped, Status, Time};
use meshwatch_ingest::{Format, LogWriter, WriteSummary};

pub(crate) fn header(ns: i64, frame: &str) -> Header {
    Header {
        stamp: Time::from_nanos(ns),
        frame_id: frame.into(),
    }
}

pub(crate) fn broadcast(k: u32) -> Broadcast {
    let t = k as f64;
    Broadcast {
        header: header(1_000_000_000 + k as i64 * 100_000_000, "world"),
        sender: format!("robot{}", k % 3 + 1),
        receiver: "robot7".into(),
        position: [1.5 + t, -2.25 * t, 0.0],
        velocity: [0.125, 0.5 - t / 8.0, 0.0],
        obstacles: (0..k % 3).map(|i| [i as f64, 4.0 + t, 0.0]).collect(),
        neighbors: (0..(k + 1) % 3)
            .map(|i| format!("robot{}", 10 - i))
            .collect(),
    }
}

pub(crate) fn odometry(k: u32) -> Odometry {
    let mut odom = Odometry {
        header: header(1_000_000_000 + k as i64 * 100_000_000, "odom"),
        child_frame_id: "base_footprint".into(),
        pose: Pose::planar(0.5 * k as f64, 1.0, 0.3),
        twist_linear: [0.2, 0.0, 0.0],
        twist_angular: [0.0, 0.0, -0.1],
        ..Odometry::default()
    };
    for i in 0..36 {
        odom.pose_covariance[i] = i as f64 / 64.0;
        odom.twist_covariance[i] = -(i as f64) / 128.0;
    }
    odom
}

pub(crate) fn pose(k: u32) -> PoseStamped {
    PoseStamped {
        header: header(1_000_000_000 + k as i64 * 100_000_000, "world"),
        pose: Pose::planar(-3.0, 2.0 + k as f64, -1.25),
    }
}

pub(crate) fn status(k: u32) -> Status {
    Status {
        header: header(1_000_000_000 + k as i64 * 100_000_000, "world"),
        robot: "robot7".into(),
        mode: if k.is_multiple_of(2) {
            "primary"
        } else {
            "hidden"
        }
        .into(),
        compromised: (0..k % 3)
            .map(|i| format!("robot{}", 4 * (i + 1)))
            .collect(),
        object_estimate: [10.0, 11.5 + k as f64, 0.0],
    }
}

pub(crate) const STEPS: u32 = 20;

pub(crate) fn mission_metadata() -> BTreeMap<String, String> {
    BTreeMap::from([
        ("mission.toml".to_owned(), "[model]\ndt = 0.1\n".to_owned()),
        ("scenario".to_owned(), "test \"quoted\" ünïcode".to_owned()),
    ])
}

/// Writes `STEPS` messages of each type, interleaved, plus two metadata maps.
pub(crate) fn write_sample_log(path: &Path, format: Format) -> WriteSummary {
    let mut log = LogWriter::create(path, format).expect("create log");
    log.write_metadata("mission", &mission_metadata()).unwrap();
    for k in 0..STEPS {
        let t = 1_000_000_000 + k as u64 * 100_000_000;
        log.write("/robot7/received", t + 1_000, &broadcast(k))
            .unwrap();
        log.write("/robot7/odom", t, &odometry(k)).unwrap();
        log.write("/ground_truth/robot7/pose", t, &pose(k)).unwrap();
        log.write("/robot7/status", t + 2_000, &status(k)).unwrap();
    }
    log.write_metadata(
        "ground_truth",
        &BTreeMap::from([("attacks".to_owned(), "[]".to_owned())]),
    )
    .unwrap();
    log.finish().expect("finish log")
}

// The messages as the Python peers decode them: nested objects named after
// the ROS fields.

use serde_json::{json, Value};

fn point(p: &[f64; 3]) -> Value {
    json!({"x": p[0], "y": p[1], "z": p[2]})
}

fn header_json(h: &Header) -> Value {
    json!({"stamp": {"sec": h.stamp.sec, "nanosec": h.stamp.nanosec}, "frame_id": h.frame_id})
}

fn pose_json(p: &Pose) -> Value {
    let q = p.orientation;
    json!({"position": point(&p.position), "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}})
}

pub(crate) fn broadcast_json(m: &Broadcast) -> Value {
    json!({
        "header": header_json(&m.header),
        "sender": m.sender,
        "receiver": m.receiver,
        "position": point(&m.position),
        "velocity": point(&m.velocity),
        "obstacles": m.obstacles.iter().map(point).collect::<Vec<_>>(),
        "neighbors": m.neighbors,
    })
}

pub(crate) fn odometry_json(m: &Odometry) -> Value {
    json!({
        "header": header_json(&m.header),
        "child_frame_id": m.child_frame_id,
        "pose": {"pose": pose_json(&m.pose), "covariance": m.pose_covariance.to_vec()},
        "twist": {
            "twist": {"linear": point(&m.twist_linear), "angular": point(&m.twist_angular)},
            "covariance": m.twist_covariance.to_vec(),
        },
    })
}

pub(crate) fn pose_stamped_json(m: &PoseStamped) -> Value {
    json!({"header": header_json(&m.header), "pose": pose_json(&m.pose)})
}

pub(crate) fn status_json(m: &Status) -> Value {
    json!({
        "header": header_json(&m.header),
        "robot": m.robot,
        "mode": m.mode,
        "compromised": m.compromised,
        "object_estimate": point(&m.object_estimate),
    })
}

/// Every message `write_sample_log` wrote, by topic, as the peers decode them.
pub(crate) fn sample_log_json() -> Value {
    let all = |f: &dyn Fn(u32) -> Value| (0..STEPS).map(f).collect::<Vec<_>>();
    json!({
        "/robot7/received": all(&|k| broadcast_json(&broadcast(k))),
        "/robot7/odom": all(&|k| odometry_json(&odometry(k))),
        "/ground_truth/robot7/pose": all(&|k| pose_stamped_json(&pose(k))),
        "/robot7/status": all(&|k| status_json(&status(k))),
    })
}

/// A decoded message as the peers print it; `None` for types outside the schema.
pub(crate) fn message_json(m: &meshwatch_ingest::Message) -> Option<Value> {
    use meshwatch_ingest::Message;
    Some(match m {
        Message::Broadcast(b) => broadcast_json(b),
        Message::Odometry(o) => odometry_json(o),
        Message::Pose(p) => pose_stamped_json(p),
        Message::Status(s) => status_json(s),
        // The peers' fixtures write the four types above only.
        Message::Transforms(_) | Message::Other { .. } | Message::Value { .. } => return None,
    })
}

/// An error as the CLI prints it (`{:#}`: each source after a `: `),
/// asserting that no part of the chain repeats another: no text of the
/// chain holds another's, and no segment of 12 or more characters stands
/// twice.
pub(crate) fn assert_no_repeat(e: &dyn std::error::Error) -> String {
    let mut parts = vec![e.to_string()];
    let mut source = e.source();
    while let Some(s) = source {
        parts.push(s.to_string());
        source = s.source();
    }
    let text = parts.join(": ");
    for (i, a) in parts.iter().enumerate() {
        for b in &parts[i + 1..] {
            assert!(
                a.is_empty() || !b.contains(a.as_str()),
                "{text:?}: {a:?} repeats in {b:?}"
            );
            assert!(
                b.is_empty() || !a.contains(b.as_str()),
                "{text:?}: {b:?} repeats in {a:?}"
            );
        }
    }
    let mut segments: Vec<&str> = Vec::new();
    for seg in text.split(": ") {
        assert!(
            !segments.contains(&seg) || seg.len() < 12,
            "{text:?} repeats {seg:?}"
        );
        segments.push(seg);
    }
    text
}
