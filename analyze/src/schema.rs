//! The log schema as plain Rust data: what a recording holds,
//! independent of the format it was stored in.
//!
//! `ingest` decodes CDR straight into these types (and encodes them); the rest
//! of `analyze` reads them. They mirror the ROS messages field for field so
//! that nothing is lost between a log and the analysis.

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Time {
    /// Whole seconds since the epoch.
    pub sec: i32,
    /// Nanoseconds past `sec`, below 1e9.
    pub nanosec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch (before it, when negative).
    pub fn from_nanos(ns: i64) -> Self {
        Time {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch.
    pub fn as_nanos(self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// Seconds since the epoch.
    pub fn as_secs_f64(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    /// When the data is valid.
    pub stamp: Time,
    /// The frame the data is in (`world`, `odom`, ...).
    pub frame_id: String,
}

/// `meshwatch_msgs/msg/Broadcast`: one vehicle's broadcast as one vehicle
/// received it (eq:spoofed_information). The log time of the record is when it
/// was received; `header.stamp` is when the estimate is valid.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Broadcast {
    /// When the estimate is valid, and its frame.
    pub header: Header,
    /// Broadcasting robot, e.g. `robot4`.
    pub sender: String,
    /// Receiving robot; empty when recorded off the air by a ground station.
    pub receiver: String,
    /// Broadcast position estimate `p_hat` (z unused).
    pub position: [f64; 3],
    /// Broadcast velocity estimate `v_hat`, world frame.
    pub velocity: [f64; 3],
    /// Obstacle positions the sender observed (`O_j`).
    pub obstacles: Vec<[f64; 3]>,
    /// The sender's control neighbour set `S_j`.
    pub neighbors: Vec<String>,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position, m.
    pub position: [f64; 3],
    /// Quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Pose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl Pose {
    /// Rotation about z of the orientation quaternion, in radians.
    pub fn yaw(&self) -> f64 {
        let [x, y, z, w] = self.orientation;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }

    /// A planar pose at `(x, y)` facing `yaw`.
    pub fn planar(x: f64, y: f64, yaw: f64) -> Self {
        Pose {
            position: [x, y, 0.0],
            orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
        }
    }
}

/// `nav_msgs/msg/Odometry` (REP 105: the twist is in `child_frame_id`).
#[derive(Clone, Debug, PartialEq)]
pub struct Odometry {
    /// When the estimate is valid, and its frame (`header.frame_id`: the pose's).
    pub header: Header,
    /// The body frame the twist is in.
    pub child_frame_id: String,
    /// The robot's pose in `header.frame_id`.
    pub pose: Pose,
    /// Row-major 6x6 covariance of the pose (x, y, z, rotations about x, y, z).
    pub pose_covariance: [f64; 36],
    /// Linear velocity in the body frame.
    pub twist_linear: [f64; 3],
    /// Angular velocity in the body frame, rad/s.
    pub twist_angular: [f64; 3],
    /// Row-major 6x6 covariance of the twist.
    pub twist_covariance: [f64; 36],
}

impl Default for Odometry {
    fn default() -> Self {
        Odometry {
            header: Header::default(),
            child_frame_id: String::new(),
            pose: Pose::default(),
            pose_covariance: [0.0; 36],
            twist_linear: [0.0; 3],
            twist_angular: [0.0; 3],
            twist_covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseStamped {
    /// When the pose is valid, and its frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

/// `meshwatch_msgs/msg/Status`: what one robot decided on board.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Status {
    /// When the decision was made.
    pub header: Header,
    /// The deciding robot.
    pub robot: String,
    /// `"primary"` or `"hidden"`.
    pub mode: String,
    /// Its compromised set `R_i`.
    pub compromised: Vec<String>,
    /// Meaningful when `mode == "hidden"`.
    pub object_estimate: [f64; 3],
}

/// `geometry_msgs/msg/TransformStamped`: where frame `child_frame_id` is in
/// `header.frame_id` at `header.stamp`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TransformStamped {
    /// When it holds, and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's origin in the parent frame, m.
    pub translation: [f64; 3],
    /// The child's orientation in the parent frame, quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

/// `tf2_msgs/msg/TFMessage`: the transforms of `/tf` and `/tf_static`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// The motion-capture bridges whose `/<bridge>/<r>/pose`
/// (`geometry_msgs/msg/PoseStamped`) is read as robot `r`'s true pose.
pub const MOCAP_BRIDGES: &[&str] = &["vrpn_client_node", "mocap_node", "natnet_ros"];

/// What a topic of the log schema carries, and for which robot.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TopicRole {
    /// `/<r>/received`: broadcasts robot `r` received.
    Received(String),
    /// `/<r>/odom`: the robot's own estimate as it broadcast it.
    Odometry(String),
    /// `/<r>/status`: what the robot decided on board.
    Status(String),
    /// `/ground_truth/<r>/pose`, or a motion-capture bridge's
    /// `/vrpn_client_node/<r>/pose` ([`MOCAP_BRIDGES`]): its true pose.
    GroundTruth(String),
    /// `/tf` and `/tf_static` (REP 105's transform tree), or a namespace's
    /// own (`/<ns>/tf`, `/<ns>/tf_static`): the frames odometry is placed
    /// through. The namespace is empty for the global topics.
    Transforms {
        /// The namespace (`robot1` for `/robot1/tf`), empty for `/tf`.
        namespace: String,
        /// `/tf_static`: transforms that hold at every time.
        is_static: bool,
    },
}

impl TopicRole {
    /// Reads a topic name of the log schema. Namespaces may be nested
    /// (`/fleet/robot4/odom` names robot `fleet/robot4`).
    pub fn classify(topic: &str) -> Option<TopicRole> {
        let t = topic.strip_prefix('/').unwrap_or(topic);
        let (namespace, leaf) = t.rsplit_once('/').unwrap_or(("", t));
        if leaf == "tf" || leaf == "tf_static" {
            return Some(TopicRole::Transforms {
                namespace: namespace.to_string(),
                is_static: leaf == "tf_static",
            });
        }
        if let Some(rest) = t.strip_prefix("ground_truth/") {
            let robot = rest.strip_suffix("/pose")?;
            return (!robot.is_empty()).then(|| TopicRole::GroundTruth(robot.to_string()));
        }
        // Motion capture bridges publish each rigid body's pose under their
        // node: vrpn_client_ros, mocap_optitrack, natnet_ros.
        for bridge in MOCAP_BRIDGES {
            if let Some(rest) = t.strip_prefix(bridge).and_then(|r| r.strip_prefix('/')) {
                let robot = rest.strip_suffix("/pose")?;
                return (!robot.is_empty() && !robot.contains('/'))
                    .then(|| TopicRole::GroundTruth(robot.to_string()));
            }
        }
        let (robot, leaf) = t.rsplit_once('/')?;
        if robot.is_empty() {
            return None;
        }
        let robot = robot.to_string();
        match leaf {
            "received" => Some(TopicRole::Received(robot)),
            "odom" => Some(TopicRole::Odometry(robot)),
            "status" => Some(TopicRole::Status(robot)),
            _ => None,
        }
    }

    /// The robot the topic belongs to (a transform topic's namespace,
    /// empty for the global ones).
    pub fn robot(&self) -> &str {
        match self {
            TopicRole::Received(r)
            | TopicRole::Odometry(r)
            | TopicRole::Status(r)
            | TopicRole::GroundTruth(r) => r,
            TopicRole::Transforms { namespace, .. } => namespace,
        }
    }

    /// Whether the topic names a robot: every role but the transforms.
    pub fn names_a_robot(&self) -> bool {
        !matches!(self, TopicRole::Transforms { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_of_the_schema_name_their_robot() {
        assert_eq!(
            TopicRole::classify("/robot4/received"),
            Some(TopicRole::Received("robot4".into()))
        );
        assert_eq!(
            TopicRole::classify("/tb3_4/odom"),
            Some(TopicRole::Odometry("tb3_4".into()))
        );
        assert_eq!(
            TopicRole::classify("/ground_truth/robot2/pose"),
            Some(TopicRole::GroundTruth("robot2".into()))
        );
        assert_eq!(
            TopicRole::classify("/fleet/robot1/status"),
            Some(TopicRole::Status("fleet/robot1".into()))
        );
        assert_eq!(TopicRole::classify("/odom"), None);
        assert_eq!(
            TopicRole::classify("/vrpn_client_node/tb3_2/pose"),
            Some(TopicRole::GroundTruth("tb3_2".into()))
        );
        assert_eq!(TopicRole::classify("/vrpn_client_node/pose"), None);
        assert_eq!(TopicRole::classify("/mocap_node/a/b/pose"), None);
        let tf = |namespace: &str, is_static| {
            Some(TopicRole::Transforms {
                namespace: namespace.into(),
                is_static,
            })
        };
        assert_eq!(TopicRole::classify("/tf_static"), tf("", true));
        assert_eq!(TopicRole::classify("/tf"), tf("", false));
        assert_eq!(TopicRole::classify("/robot2/tf"), tf("robot2", false));
        assert_eq!(TopicRole::classify("/tf_x"), None);
    }

    #[test]
    fn yaw_of_a_planar_pose_round_trips() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.0] {
            assert!((Pose::planar(1.0, 2.0, yaw).yaw() - yaw).abs() < 1e-12);
        }
    }
}
