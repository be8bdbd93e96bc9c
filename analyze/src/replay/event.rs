//! What a replay consumes: one decoded record of the log schema
//! ([`LogEvent`], or [`OwnedEvent`] when a sweep keeps a log in memory), and
//! the input profile the records are read in ([`Profile`]).

use std::sync::Arc;

use serde::Serialize;

use super::Replay;
use crate::schema::{Broadcast, Odometry, PoseStamped, Status, TfMessage, Time};
use crate::unused::Unused;

/// One decoded record of the log schema, as the replay consumes it.
#[derive(Clone, Copy, Debug)]
pub enum LogEvent<'a> {
    /// A broadcast on `/<robot>/received`.
    Received {
        /// The receiving robot, from the topic.
        robot: &'a str,
        /// The broadcast as it was received.
        msg: &'a Broadcast,
    },
    /// `/<robot>/odom`.
    Odometry {
        /// The robot, from the topic.
        robot: &'a str,
        /// Its own estimate.
        msg: &'a Odometry,
    },
    /// `/ground_truth/<robot>/pose`.
    GroundTruth {
        /// The robot, from the topic.
        robot: &'a str,
        /// Its true pose.
        msg: &'a PoseStamped,
    },
    /// `/<robot>/status`.
    Status {
        /// The robot, from the topic.
        robot: &'a str,
        /// What it decided on board.
        msg: &'a Status,
    },
    /// `/tf`, `/tf_static`, or a namespace's own (`/<ns>/tf`).
    Transforms {
        /// The namespace, empty for the global topics.
        namespace: &'a str,
        /// From `/tf_static`: they hold at every time.
        is_static: bool,
        /// The transforms.
        msg: &'a TfMessage,
    },
}

impl LogEvent<'_> {
    /// Whose clock the record's header stamp is on, and the stamp: the
    /// sender's for a broadcast, the robot's own for its odometry and
    /// status. None for a true pose (a motion-capture or simulator clock).
    pub fn clock(&self) -> Option<(&str, Time)> {
        match *self {
            LogEvent::Received { msg, .. } => Some((&msg.sender, msg.header.stamp)),
            LogEvent::Odometry { robot, msg } => Some((robot, msg.header.stamp)),
            LogEvent::Status { robot, msg } => Some((robot, msg.header.stamp)),
            LogEvent::GroundTruth { .. } | LogEvent::Transforms { .. } => None,
        }
    }
}

/// A [`LogEvent`] that owns its message: what a sweep keeps in memory to
/// replay one decoded log under many settings.
// Odometry's covariances make that variant large; a box per message would
// cost more than the space.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum OwnedEvent {
    /// [`LogEvent::Received`].
    Received {
        /// The receiving robot.
        robot: Arc<str>,
        /// The broadcast.
        msg: Broadcast,
    },
    /// [`LogEvent::Odometry`].
    Odometry {
        /// The robot.
        robot: Arc<str>,
        /// Its own estimate.
        msg: Odometry,
    },
    /// [`LogEvent::GroundTruth`].
    GroundTruth {
        /// The robot.
        robot: Arc<str>,
        /// Its true pose.
        msg: PoseStamped,
    },
    /// [`LogEvent::Status`].
    Status {
        /// The robot.
        robot: Arc<str>,
        /// What it decided on board.
        msg: Status,
    },
    /// [`LogEvent::Transforms`].
    Transforms {
        /// The namespace.
        namespace: Arc<str>,
        /// From `/tf_static`.
        is_static: bool,
        /// The transforms.
        msg: TfMessage,
    },
    /// A message the replay counts as skipped ([`Replay::skip`]).
    Unusable {
        /// Why it is not used.
        reason: Unused,
    },
}

impl OwnedEvent {
    /// Copies a borrowed event.
    pub fn from_event(e: &LogEvent<'_>, robot: &Arc<str>) -> Self {
        match *e {
            LogEvent::Received { msg, .. } => OwnedEvent::Received {
                robot: robot.clone(),
                msg: msg.clone(),
            },
            LogEvent::Odometry { msg, .. } => OwnedEvent::Odometry {
                robot: robot.clone(),
                msg: msg.clone(),
            },
            LogEvent::GroundTruth { msg, .. } => OwnedEvent::GroundTruth {
                robot: robot.clone(),
                msg: msg.clone(),
            },
            LogEvent::Status { msg, .. } => OwnedEvent::Status {
                robot: robot.clone(),
                msg: msg.clone(),
            },
            LogEvent::Transforms { is_static, msg, .. } => OwnedEvent::Transforms {
                namespace: robot.clone(),
                is_static,
                msg: msg.clone(),
            },
        }
    }

    /// Feeds the event, logged at `log_time_ns`, to a replay
    /// ([`Replay::push_at`]).
    pub fn replay_into(&self, replay: &mut Replay, log_time_ns: u64) {
        match self.event() {
            Some(e) => replay.push_at(e, log_time_ns),
            None => {
                if let OwnedEvent::Unusable { reason } = self {
                    replay.skip(reason.clone());
                }
            }
        }
    }

    /// The event it owns, borrowed; None for an unusable message.
    pub fn event(&self) -> Option<LogEvent<'_>> {
        Some(match self {
            OwnedEvent::Received { robot, msg } => LogEvent::Received { robot, msg },
            OwnedEvent::Odometry { robot, msg } => LogEvent::Odometry { robot, msg },
            OwnedEvent::GroundTruth { robot, msg } => LogEvent::GroundTruth { robot, msg },
            OwnedEvent::Status { robot, msg } => LogEvent::Status { robot, msg },
            OwnedEvent::Transforms {
                namespace,
                is_static,
                msg,
            } => LogEvent::Transforms {
                namespace,
                is_static: *is_static,
                msg,
            },
            OwnedEvent::Unusable { .. } => return None,
        })
    }
}

/// Which input profile a replay runs (see [`crate::Replay`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// `/<r>/received` topics exist: each observer runs on exactly the
    /// broadcasts it received.
    Received,
    /// Only odometry: every robot within `delta_c` hears every odometry
    /// message as a broadcast.
    Odometry,
}

impl Profile {
    /// The profile's name, as `--profile` and the report give it.
    pub fn as_str(self) -> &'static str {
        match self {
            Profile::Received => "received",
            Profile::Odometry => "odometry",
        }
    }
}
