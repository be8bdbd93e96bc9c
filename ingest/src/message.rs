//! The log schema's messages on the wire: [`RosMessage`], CDR encode and
//! decode for `Broadcast`, `Odometry`, `PoseStamped`, `Status` and
//! `tf2_msgs/msg/TFMessage`.
//!
//! Field order and layout follow the definitions in [`crate::bundled`].
//! `decode_into` reuses the strings and vectors already in the target, so a
//! warm decode loop does not allocate per field.

use meshwatch_analyze::{
    Broadcast, Header, Odometry, Pose, PoseStamped, ResolvedBroadcast, RobotTable, Status,
    TfMessage, Time, TransformStamped,
};

use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// A ROS 2 message meshwatch reads and writes as CDR.
pub trait RosMessage {
    /// Full type name, `pkg/msg/Type`, as schemas and topic metadata give it.
    const TYPE_NAME: &'static str;

    /// Appends the CDR payload (little-endian XCDR1, header included) to `out`.
    fn encode(&self, out: &mut Vec<u8>);

    /// Decodes a payload into `self`, reusing its allocations. On error `self`
    /// holds a partly decoded message.
    fn decode_into(&mut self, bytes: &[u8]) -> Result<(), CdrError>;

    /// Decodes a payload into a new message.
    fn decode(bytes: &[u8]) -> Result<Self, CdrError>
    where
        Self: Default,
    {
        let mut msg = Self::default();
        msg.decode_into(bytes)?;
        Ok(msg)
    }
}

/// Size of a `geometry_msgs/Point` on the wire, the least a sequence element takes.
const POINT_SIZE: usize = 24;

fn write_header(w: &mut CdrWriter<'_>, h: &Header) {
    w.i32(h.stamp.sec);
    w.u32(h.stamp.nanosec);
    w.string(&h.frame_id);
}

fn read_header(r: &mut CdrReader<'_>, h: &mut Header) -> Result<(), CdrError> {
    h.stamp = Time {
        sec: r.i32("header.stamp.sec")?,
        nanosec: r.u32("header.stamp.nanosec")?,
    };
    r.string_into(&mut h.frame_id, "header.frame_id")
}

fn write_strings(w: &mut CdrWriter<'_>, v: &[String]) {
    w.seq_len(v.len());
    for s in v {
        w.string(s);
    }
}

fn write_pose(w: &mut CdrWriter<'_>, p: &Pose) {
    w.f64s(&p.position);
    w.f64s(&p.orientation);
}

fn read_pose(
    r: &mut CdrReader<'_>,
    p: &mut Pose,
    position: &'static str,
    orientation: &'static str,
) -> Result<(), CdrError> {
    r.f64s(&mut p.position, position)?;
    r.f64s(&mut p.orientation, orientation)
}

impl RosMessage for Broadcast {
    const TYPE_NAME: &'static str = "meshwatch_msgs/msg/Broadcast";

    fn encode(&self, out: &mut Vec<u8>) {
        let mut w = CdrWriter::new(out);
        write_header(&mut w, &self.header);
        w.string(&self.sender);
        w.string(&self.receiver);
        w.f64s(&self.position);
        w.f64s(&self.velocity);
        w.seq_len(self.obstacles.len());
        for o in &self.obstacles {
            w.f64s(o);
        }
        write_strings(&mut w, &self.neighbors);
    }

    fn decode_into(&mut self, bytes: &[u8]) -> Result<(), CdrError> {
        let mut r = CdrReader::new(bytes)?;
        read_header(&mut r, &mut self.header)?;
        r.string_into(&mut self.sender, "sender")?;
        r.string_into(&mut self.receiver, "receiver")?;
        read_motion(&mut r, self)?;
        r.strings_into(&mut self.neighbors, "neighbors")?;
        r.finish()
    }
}

/// A broadcast's estimate and obstacles, between its names.
fn read_motion(r: &mut CdrReader<'_>, msg: &mut Broadcast) -> Result<(), CdrError> {
    r.f64s(&mut msg.position, "position")?;
    r.f64s(&mut msg.velocity, "velocity")?;
    let n = r.seq_len(POINT_SIZE, "obstacles")?;
    msg.obstacles.clear();
    msg.obstacles.reserve(n);
    for _ in 0..n {
        let mut p = [0.0; 3];
        r.f64s(&mut p, "obstacles[]")?;
        msg.obstacles.push(p);
    }
    Ok(())
}

/// Decodes `robot`'s received copy of a broadcast with its robots' names
/// as ids in `table` (into `ids`), where copying them as strings would be
/// all that was done with them: `msg` gets the rest, its names empty.
/// False (or an error) when a name is not in `table`, the copy would be
/// set aside, or the payload is bad: then `msg` and `ids` hold a part of
/// it, and [`RosMessage::decode_into`] decodes it the usual way, with the
/// usual error. Names are looked up as bytes; bytes that are not UTF-8 are
/// no robot's, and so go that way too.
pub(crate) fn decode_broadcast_resolved(
    bytes: &[u8],
    msg: &mut Broadcast,
    table: &RobotTable,
    robot: &str,
    ids: &mut ResolvedBroadcast,
) -> bool {
    let mut read = || -> Result<bool, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        read_header(&mut r, &mut msg.header)?;
        let sender = r.string_bytes("sender")?;
        let receiver = r.string_bytes("receiver")?;
        if !ids.start(table, robot, sender, receiver) {
            return Ok(false);
        }
        read_motion(&mut r, msg)?;
        for _ in 0..r.seq_len(4, "neighbors")? {
            if !ids.add_neighbor(table, r.string_bytes("neighbors")?) {
                return Ok(false);
            }
        }
        r.finish()?;
        Ok(true)
    };
    if !matches!(read(), Ok(true)) {
        return false;
    }
    msg.sender.clear();
    msg.receiver.clear();
    msg.neighbors.clear();
    true
}

impl RosMessage for Odometry {
    const TYPE_NAME: &'static str = "nav_msgs/msg/Odometry";

    fn encode(&self, out: &mut Vec<u8>) {
        let mut w = CdrWriter::new(out);
        write_header(&mut w, &self.header);
        w.string(&self.child_frame_id);
        write_pose(&mut w, &self.pose);
        w.f64s(&self.pose_covariance);
        w.f64s(&self.twist_linear);
        w.f64s(&self.twist_angular);
        w.f64s(&self.twist_covariance);
    }

    fn decode_into(&mut self, bytes: &[u8]) -> Result<(), CdrError> {
        let mut r = CdrReader::new(bytes)?;
        read_header(&mut r, &mut self.header)?;
        r.string_into(&mut self.child_frame_id, "child_frame_id")?;
        read_pose(
            &mut r,
            &mut self.pose,
            "pose.pose.position",
            "pose.pose.orientation",
        )?;
        r.f64s(&mut self.pose_covariance, "pose.covariance")?;
        r.f64s(&mut self.twist_linear, "twist.twist.linear")?;
        r.f64s(&mut self.twist_angular, "twist.twist.angular")?;
        r.f64s(&mut self.twist_covariance, "twist.covariance")?;
        r.finish()
    }
}

impl RosMessage for PoseStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseStamped";

    fn encode(&self, out: &mut Vec<u8>) {
        let mut w = CdrWriter::new(out);
        write_header(&mut w, &self.header);
        write_pose(&mut w, &self.pose);
    }

    fn decode_into(&mut self, bytes: &[u8]) -> Result<(), CdrError> {
        let mut r = CdrReader::new(bytes)?;
        read_header(&mut r, &mut self.header)?;
        read_pose(&mut r, &mut self.pose, "pose.position", "pose.orientation")?;
        r.finish()
    }
}

impl RosMessage for Status {
    const TYPE_NAME: &'static str = "meshwatch_msgs/msg/Status";

    fn encode(&self, out: &mut Vec<u8>) {
        let mut w = CdrWriter::new(out);
        write_header(&mut w, &self.header);
        w.string(&self.robot);
        w.string(&self.mode);
        write_strings(&mut w, &self.compromised);
        w.f64s(&self.object_estimate);
    }

    fn decode_into(&mut self, bytes: &[u8]) -> Result<(), CdrError> {
        let mut r = CdrReader::new(bytes)?;
        read_header(&mut r, &mut self.header)?;
        r.string_into(&mut self.robot, "robot")?;
        r.string_into(&mut self.mode, "mode")?;
        r.strings_into(&mut self.compromised, "compromised")?;
        r.f64s(&mut self.object_estimate, "object_estimate")?;
        r.finish()
    }
}

/// The least a `geometry_msgs/TransformStamped` takes on the wire: a
/// header with empty frame, an empty child frame, seven doubles.
const TRANSFORM_STAMPED_MIN: usize = 8 + 4 + 4 + 7 * 8;

impl RosMessage for TfMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";

    fn encode(&self, out: &mut Vec<u8>) {
        let mut w = CdrWriter::new(out);
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            write_header(&mut w, &t.header);
            w.string(&t.child_frame_id);
            w.f64s(&t.translation);
            w.f64s(&t.rotation);
        }
    }

    fn decode_into(&mut self, bytes: &[u8]) -> Result<(), CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let n = r.seq_len(TRANSFORM_STAMPED_MIN, "transforms")?;
        self.transforms.resize_with(n, TransformStamped::default);
        for t in &mut self.transforms {
            t.header.stamp = Time {
                sec: r.i32("transforms[].header.stamp.sec")?,
                nanosec: r.u32("transforms[].header.stamp.nanosec")?,
            };
            r.string_into(&mut t.header.frame_id, "transforms[].header.frame_id")?;
            r.string_into(&mut t.child_frame_id, "transforms[].child_frame_id")?;
            r.f64s(&mut t.translation, "transforms[].transform.translation")?;
            r.f64s(&mut t.rotation, "transforms[].transform.rotation")?;
        }
        r.finish()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn header(sec: i32, frame: &str) -> Header {
        Header {
            stamp: Time {
                sec,
                nanosec: 250_000_000,
            },
            frame_id: frame.into(),
        }
    }

    pub(crate) fn sample_broadcast() -> Broadcast {
        Broadcast {
            header: header(12, "world"),
            sender: "robot4".into(),
            receiver: "robot7".into(),
            position: [1.5, -2.25, 0.0],
            velocity: [0.125, 0.5, 0.0],
            obstacles: vec![[3.0, 4.0, 0.0], [-1.0, 2.5, 0.0]],
            neighbors: vec!["robot1".into(), "robot10".into()],
        }
    }

    pub(crate) fn sample_odometry() -> Odometry {
        let mut odom = Odometry {
            header: header(3, "odom"),
            child_frame_id: "base_footprint".into(),
            pose: Pose::planar(0.5, 1.0, 0.3),
            twist_linear: [0.2, 0.0, 0.0],
            twist_angular: [0.0, 0.0, 0.1],
            ..Odometry::default()
        };
        for i in 0..36 {
            odom.pose_covariance[i] = i as f64 * 0.01;
            odom.twist_covariance[i] = -(i as f64) * 0.001;
        }
        odom
    }

    pub(crate) fn sample_pose() -> PoseStamped {
        PoseStamped {
            header: header(5, "world"),
            pose: Pose::planar(-3.0, 2.0, -1.2),
        }
    }

    pub(crate) fn sample_status() -> Status {
        Status {
            header: header(7, "world"),
            robot: "robot7".into(),
            mode: "hidden".into(),
            compromised: vec!["robot4".into(), "robot8".into()],
            object_estimate: [10.0, 11.5, 0.0],
        }
    }

    fn round_trip<M: RosMessage + Default + PartialEq + std::fmt::Debug>(msg: &M) -> Vec<u8> {
        let mut buf = Vec::new();
        msg.encode(&mut buf);
        assert_eq!(M::decode(&buf).unwrap(), *msg);
        buf
    }

    #[test]
    fn every_schema_type_round_trips() {
        round_trip(&sample_broadcast());
        round_trip(&sample_odometry());
        round_trip(&sample_pose());
        round_trip(&sample_status());
        round_trip(&Broadcast::default());
        round_trip(&Status::default());
    }

    #[test]
    fn pose_stamped_layout_matches_hand_computed_bytes() {
        let msg = PoseStamped {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "w".into(),
            },
            pose: Pose::default(),
        };
        let buf = round_trip(&msg);
        // header 4 | sec 4 | nanosec 4 | len 4 | "w\0" 2 | pad 2 | 7 f64 56
        assert_eq!(buf.len(), 4 + 4 + 4 + 4 + 2 + 2 + 56);
        assert_eq!(&buf[12..18], &[2, 0, 0, 0, b'w', 0]);
        assert_eq!(&buf[buf.len() - 8..], &1.0f64.to_le_bytes());
    }

    #[test]
    fn decode_into_reuses_string_and_vector_capacity() {
        let mut buf = Vec::new();
        sample_broadcast().encode(&mut buf);
        let mut msg = Broadcast::default();
        msg.decode_into(&buf).unwrap();
        let sender_ptr = msg.sender.as_ptr();
        let neighbor_ptr = msg.neighbors[0].as_ptr();
        let obstacles_ptr = msg.obstacles.as_ptr();
        msg.decode_into(&buf).unwrap();
        assert_eq!(msg.sender.as_ptr(), sender_ptr);
        assert_eq!(msg.neighbors[0].as_ptr(), neighbor_ptr);
        assert_eq!(msg.obstacles.as_ptr(), obstacles_ptr);
        assert_eq!(msg, sample_broadcast());
    }

    #[test]
    fn decoding_a_shorter_message_shrinks_sequences() {
        let mut msg = sample_status();
        let small = Status {
            compromised: vec![],
            ..sample_status()
        };
        let mut buf = Vec::new();
        small.encode(&mut buf);
        msg.decode_into(&buf).unwrap();
        assert_eq!(msg, small);
    }

    #[test]
    fn every_truncation_of_a_broadcast_is_an_error_not_a_panic() {
        let mut buf = Vec::new();
        sample_broadcast().encode(&mut buf);
        for cut in 0..buf.len() {
            assert!(Broadcast::decode(&buf[..cut]).is_err(), "cut at {cut}");
        }
        let mut buf = Vec::new();
        sample_odometry().encode(&mut buf);
        for cut in 0..buf.len() {
            assert!(Odometry::decode(&buf[..cut]).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn a_payload_longer_than_its_definition_is_an_error() {
        let mut buf = Vec::new();
        sample_pose().encode(&mut buf);
        buf.extend_from_slice(&[0; 3]);
        assert!(
            PoseStamped::decode(&buf).is_ok(),
            "up to 3 bytes of padding"
        );
        buf.push(0);
        assert!(matches!(
            PoseStamped::decode(&buf),
            Err(CdrError::TrailingBytes { remaining: 4, .. })
        ));
    }

    #[test]
    fn truncated_odometry_error_names_the_field() {
        let mut buf = Vec::new();
        sample_odometry().encode(&mut buf);
        let err = Odometry::decode(&buf[..buf.len() - 4]).unwrap_err();
        assert!(matches!(err, CdrError::UnexpectedEnd { .. }));
        assert_eq!(err.field(), "twist.covariance");
    }

    #[test]
    fn big_endian_broadcast_decodes_like_little_endian() {
        // Hand-built BE payload of a small Broadcast.
        let mut be = vec![0x00, 0x00, 0x00, 0x00];
        let push_str = |b: &mut Vec<u8>, s: &str| {
            while !(b.len() - 4).is_multiple_of(4) {
                b.push(0);
            }
            b.extend_from_slice(&(s.len() as u32 + 1).to_be_bytes());
            b.extend_from_slice(s.as_bytes());
            b.push(0);
        };
        be.extend_from_slice(&9i32.to_be_bytes());
        be.extend_from_slice(&5u32.to_be_bytes());
        push_str(&mut be, "w");
        push_str(&mut be, "robot2");
        push_str(&mut be, "");
        while !(be.len() - 4).is_multiple_of(8) {
            be.push(0);
        }
        for v in [1.0f64, 2.0, 0.0, -0.5, 0.25, 0.0] {
            be.extend_from_slice(&v.to_be_bytes());
        }
        be.extend_from_slice(&1u32.to_be_bytes());
        be.extend_from_slice(&[0; 4]);
        for v in [7.0f64, 8.0, 0.0] {
            be.extend_from_slice(&v.to_be_bytes());
        }
        be.extend_from_slice(&1u32.to_be_bytes());
        push_str(&mut be, "robot3");
        let msg = Broadcast::decode(&be).unwrap();
        assert_eq!(
            msg,
            Broadcast {
                header: Header {
                    stamp: Time { sec: 9, nanosec: 5 },
                    frame_id: "w".into()
                },
                sender: "robot2".into(),
                receiver: String::new(),
                position: [1.0, 2.0, 0.0],
                velocity: [-0.5, 0.25, 0.0],
                obstacles: vec![[7.0, 8.0, 0.0]],
                neighbors: vec!["robot3".into()],
            }
        );
    }
}
