//! Writing a run as a log of the log schema through `meshwatch-ingest`:
//! `/<r>/received`, `/<r>/odom`, `/<r>/status`, `/ground_truth/<r>/pose`,
//! and a `meshwatch` metadata record with the mission and the ground truth.

use std::collections::BTreeMap;
use std::path::Path;

use meshwatch_analyze::Mode;
use meshwatch_analyze::State;
use meshwatch_analyze::{Broadcast, Header, Odometry, Pose, PoseStamped, Status, Time};
use meshwatch_analyze::{Packet, RobotId};
use meshwatch_ingest::{Format, LogWriter, WriteError, WriteSummary};

use crate::run::{simulate, Recorder, Run, SimOptions, VehicleStep};
use crate::scenario::Scenario;

/// Name of the metadata record a simulated log carries: the mission, the
/// scenario and the ground truth known before the run (attacks, objects).
/// It is written before the first message, so that a log cut off by a dead
/// battery still carries its mission.
pub const METADATA_NAME: &str = "meshwatch";
/// Name of the record written at the end: the complete ground truth, with
/// the discoveries made during the run.
pub const RUN_METADATA_NAME: &str = "meshwatch_run";

/// Simulates `scenario` and writes the log to `out` in `format`.
pub fn write_log(
    scenario: &Scenario,
    options: &SimOptions,
    out: &Path,
    format: Format,
) -> Result<(Run, WriteSummary), WriteError> {
    let mut writer = LogRecorder {
        log: LogWriter::create(out, format)?,
        pending: Vec::new(),
        seq: 0,
        headings: Vec::new(),
    };
    let run = simulate(scenario, options, &mut writer)?;
    writer.flush(u64::MAX)?;
    // The discoveries are known only now; the rest went out first.
    let mut meta = BTreeMap::new();
    meta.insert("ground_truth".to_string(), run.truth.to_json());
    writer.log.write_metadata(RUN_METADATA_NAME, &meta)?;
    let summary = writer.log.finish()?;
    Ok((run, summary))
}

struct LogRecorder {
    log: LogWriter,
    /// Records not yet written, with their log time and the order they were
    /// made in: they go out in log-time order once the simulator has moved
    /// past their time, so that the file is in log-time order (a reader
    /// without the index, e.g. of a cut-off file, sees what an indexed
    /// reader sees).
    pending: Vec<(u64, u64, String, Record)>,
    seq: u64,
    /// Last heading of each robot's estimate and truth, for when it stands still.
    headings: Vec<(f64, f64)>,
}

// Odometry's covariances make that variant large; a record waits a step at
// most, and a box per message would cost more than the space.
#[allow(clippy::large_enum_variant)]
enum Record {
    Odometry(Odometry),
    Pose(PoseStamped),
    Broadcast(Broadcast),
    Status(Status),
}

impl LogRecorder {
    fn hold(&mut self, topic: String, log_ns: u64, record: Record) {
        self.seq += 1;
        self.pending.push((log_ns, self.seq, topic, record));
    }

    /// Writes every record logged before `before_ns` (absolute), in order.
    fn flush(&mut self, before_ns: u64) -> Result<(), WriteError> {
        self.pending
            .sort_unstable_by_key(|(t, seq, _, _)| (*t, *seq));
        let n = self.pending.partition_point(|(t, _, _, _)| *t < before_ns);
        for (t, _, topic, record) in self.pending.drain(..n) {
            match &record {
                Record::Odometry(m) => self.log.write(&topic, t, m)?,
                Record::Pose(m) => self.log.write(&topic, t, m)?,
                Record::Broadcast(m) => self.log.write(&topic, t, m)?,
                Record::Status(m) => self.log.write(&topic, t, m)?,
            }
        }
        Ok(())
    }
}

/// A header stamped `stamp_ns` from the run's start.
fn header(run: &Run, stamp_ns: u64, frame: &str) -> Header {
    Header {
        stamp: Time::from_nanos((run.start_ns + stamp_ns) as i64),
        frame_id: frame.to_string(),
    }
}

/// A packet's stamp, ns from the run's start (the simulator makes stamps
/// from whole ns).
fn stamp_ns(p: &Packet) -> u64 {
    (p.stamp * 1e9).round() as u64
}

fn heading(x: &State, last: f64) -> f64 {
    if x[2].hypot(x[3]) > 1e-6 {
        x[3].atan2(x[2])
    } else {
        last
    }
}

impl Recorder for LogRecorder {
    type Error = WriteError;

    fn begin(&mut self, run: &Run) -> Result<(), WriteError> {
        self.headings = run.scenario.robots.iter().map(|r| (r.yaw, r.yaw)).collect();
        let mut meta = BTreeMap::new();
        meta.insert("mission".to_string(), run.mission.to_toml_string());
        meta.insert("ground_truth".to_string(), run.truth.to_json());
        meta.insert("scenario".to_string(), run.scenario.meta.name.clone());
        meta.insert("seed".to_string(), run.seed.to_string());
        meta.insert("fleet".to_string(), run.scenario.fleet.describe());
        meta.insert(
            "packet_loss".to_string(),
            run.scenario.meta.packet_loss.to_string(),
        );
        meta.insert(
            "generator".to_string(),
            format!("meshwatch simulate {}", env!("CARGO_PKG_VERSION")),
        );
        self.log.write_metadata(METADATA_NAME, &meta)
    }

    fn received(
        &mut self,
        run: &Run,
        _step: u64,
        receiver: RobotId,
        p: &Packet,
    ) -> Result<(), WriteError> {
        if !run.scenario.meta.received {
            return Ok(());
        }
        let stamp = stamp_ns(p);
        let b = Broadcast {
            header: header(run, stamp, "world"),
            sender: run.names[p.sender as usize].clone(),
            receiver: run.names[receiver as usize].clone(),
            position: [p.state[0], p.state[1], 0.0],
            velocity: [p.state[2], p.state[3], 0.0],
            obstacles: p.obstacles.iter().map(|o| [o[0], o[1], 0.0]).collect(),
            neighbors: p
                .neighbors
                .iter()
                .map(|j| run.names[*j as usize].clone())
                .collect(),
        };
        let topic = format!("/{}/received", run.names[receiver as usize]);
        let t = run.start_ns + stamp + run.timings.receive_ns;
        self.hold(topic, t, Record::Broadcast(b));
        Ok(())
    }

    fn advance(&mut self, run: &Run, now_ns: u64) -> Result<(), WriteError> {
        self.flush(run.start_ns + now_ns)
    }

    fn vehicles(
        &mut self,
        run: &Run,
        _step: u64,
        vehicles: &[VehicleStep<'_>],
    ) -> Result<(), WriteError> {
        let turtlebot = run.scenario.meta.odometry == "turtlebot";
        for v in vehicles {
            let k = v.stamp_ns;
            let t = run.start_ns + k;
            let name = &run.names[v.id as usize];
            let (last_est, last_true) = self.headings[v.id as usize];
            let yaw = heading(v.estimate, last_est);
            let yaw_true = heading(v.truth, last_true);
            self.headings[v.id as usize] = (yaw, yaw_true);
            let speed = v.estimate[2].hypot(v.estimate[3]);
            // REP 105: the twist is in the body frame; a point mass heads
            // along its velocity, so the body twist is all forward speed.
            let (frame, child, pose) = if turtlebot {
                let [ox, oy, oyaw] = run.mission.robots[name]
                    .odom_origin
                    .expect("prepare fills turtlebot odom origins");
                let (dx, dy) = (v.estimate[0] - ox, v.estimate[1] - oy);
                let (s, c) = oyaw.sin_cos();
                (
                    format!("{name}/odom"),
                    format!("{name}/base_footprint"),
                    Pose::planar(c * dx + s * dy, -s * dx + c * dy, yaw - oyaw),
                )
            } else {
                (
                    "world".to_string(),
                    format!("{name}/base_link"),
                    Pose::planar(v.estimate[0], v.estimate[1], yaw),
                )
            };
            let odom = Odometry {
                header: header(run, k, &frame),
                child_frame_id: child,
                pose,
                twist_linear: [speed, 0.0, 0.0],
                ..Odometry::default()
            };
            self.hold(format!("/{name}/odom"), t, Record::Odometry(odom));
            let truth = PoseStamped {
                header: header(run, k, "world"),
                pose: Pose::planar(v.truth[0], v.truth[1], yaw_true),
            };
            self.hold(format!("/ground_truth/{name}/pose"), t, Record::Pose(truth));
        }
        for v in vehicles {
            let k = v.stamp_ns;
            let t = run.start_ns + k + run.timings.status_ns;
            let name = &run.names[v.id as usize];
            let (mode, object) = match v.mode {
                Mode::Primary => ("primary", [0.0; 3]),
                Mode::Hidden { target, .. } => ("hidden", [target[0], target[1], 0.0]),
            };
            let status = Status {
                header: header(run, k, "world"),
                robot: name.clone(),
                mode: mode.to_string(),
                compromised: v
                    .compromised
                    .iter()
                    .map(|j| run.names[*j as usize].clone())
                    .collect(),
                object_estimate: object,
            };
            self.hold(format!("/{name}/status"), t, Record::Status(status));
        }
        Ok(())
    }
}
