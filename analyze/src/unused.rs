//! Why a message read from a recording was not used ([`Unused`]): the keys
//! of the report's `messages.skipped`. Whether a run is complete is decided
//! from the kind ([`Unused::is_expected`]); the text is made only where the
//! report is written ([`std::fmt::Display`]).

use std::fmt;
use std::sync::Arc;

/// What became of messages that were read but not used, by kind; the
/// reader-side kinds carry what the reader said (file, topic, reason) as
/// text.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Unused {
    /// A message of a type outside the log schema (e.g. `/tf`): counted, and
    /// not a problem.
    OutsideSchema {
        /// Its type, `pkg/msg/Type`.
        type_name: Arc<str>,
        /// Its topic.
        topic: Arc<str>,
    },
    /// A reader's warning about a topic outside the log schema: it lost
    /// nothing, and it is not a problem.
    OutsideSchemaWarning {
        /// The topic.
        topic: String,
        /// The file the reader read.
        file: String,
        /// What the reader said.
        message: String,
    },
    /// A message on a topic of the log schema, but of another type than the
    /// schema gives that topic.
    WrongType {
        /// Its type.
        type_name: Arc<str>,
        /// Its topic.
        topic: Arc<str>,
        /// The type the schema gives the topic.
        expected: &'static str,
    },
    /// Messages the reader could not decode, of one topic, for one reason.
    Undecodable {
        /// Their type; empty when the recording names none.
        type_name: String,
        /// Their topic.
        topic: String,
        /// The file the first of them was read from.
        file: String,
        /// What went wrong, without offsets, so that equal failures group.
        reason: String,
        /// Log time of the first of them, ns since the epoch.
        first_log_time_ns: u64,
        /// The first failure in full (it names the field).
        first_error: String,
    },
    /// A reader's warning about a topic of the log schema or about the
    /// whole file: it lost nothing, but the run is incomplete.
    Warning {
        /// The topic, when the warning concerns one.
        topic: Option<String>,
        /// The file the reader read.
        file: String,
        /// What the reader said.
        message: String,
    },
    /// Messages lost to damage: a cut, a bad chunk, a missing bag piece.
    Lost {
        /// The damaged file.
        file: String,
        /// What the damage was.
        reason: String,
        /// How well the count of lost messages is known.
        count: LostCount,
    },
    /// A broadcast on `/<r>/received` in the odometry profile, which
    /// replays odometry only.
    ReceivedInOdometryProfile,
    /// A broadcast whose receiver is not the robot of its topic.
    ReceiverMismatch,
    /// A broadcast without a sender, or one from its own receiver.
    NoSender,
    /// Odometry with NaN or infinite values (in the received profile, where
    /// it is the observer's own broadcast).
    NonFiniteOdometry,
    /// Odometry (or a true pose) whose frame the log's transform tree does
    /// not tie to the world frame (`frames`): placed nowhere, so not used.
    FrameUnreachable {
        /// The robot.
        robot: Arc<str>,
        /// Its message's `header.frame_id`.
        frame: String,
        /// The transform the log lacks, `parent -> child`.
        missing: String,
    },
    /// Messages of `/tf` or `/tf_static` with a transform of NaN or
    /// infinite values, an empty frame, or a frame its own parent: that
    /// transform is left out of the tree, the message's others kept.
    BadTransform,
    /// Messages whose header stamp left their robot's clock: more than 10 s
    /// from what the log times allow since its previous stamp (a stamp at
    /// 0, at the largest `int32` second, or minutes back).
    StampOffClock {
        /// The robot whose clock the stamps are on (a broadcast's sender).
        robot: Arc<str>,
        /// Log time of the first of them, ns since the epoch.
        first_log_time_ns: u64,
        /// Its `header.stamp`, ns.
        first_stamp_ns: i64,
    },
}

/// How well the count of a [`Unused::Lost`] entry is known.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum LostCount {
    /// Exactly the messages lost (from a message index or a declared count).
    Exact,
    /// At least this many (the whole records of a cut-off chunk).
    AtLeast,
    /// Not known: this many bytes could not be used.
    Unknown {
        /// Bytes of the file that could not be used.
        bytes: u64,
    },
}

impl Unused {
    /// Whether a run with messages of this kind is still complete: only
    /// what lies outside the log schema is expected to go unused.
    pub fn is_expected(&self) -> bool {
        matches!(
            self,
            Unused::OutsideSchema { .. } | Unused::OutsideSchemaWarning { .. }
        )
    }
}

/// The report's text of each kind.
impl fmt::Display for Unused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Unused::OutsideSchema { type_name, topic } => {
                write!(f, "ignored: {type_name} on {topic}, outside the log schema")
            }
            Unused::OutsideSchemaWarning {
                topic,
                file,
                message,
            } => write!(f, "ignored: {topic} in {file}: {message}"),
            Unused::WrongType {
                type_name,
                topic,
                expected,
            } => write!(f, "a {type_name} on {topic}, a schema topic of {expected}"),
            Unused::Undecodable {
                type_name,
                topic,
                file,
                reason,
                first_log_time_ns,
                first_error,
            } => {
                if type_name.is_empty() {
                    write!(f, "undecodable message on {topic}")?;
                } else {
                    write!(f, "undecodable {type_name} on {topic}")?;
                }
                let (s, ns) = (
                    first_log_time_ns / 1_000_000_000,
                    first_log_time_ns % 1_000_000_000,
                );
                write!(
                    f,
                    " in {file}: {reason} (the first at log time {s}.{ns:09} s: {first_error})"
                )
            }
            Unused::Warning {
                topic: Some(topic),
                file,
                message,
            } => write!(f, "warning: {topic} in {file}: {message}"),
            Unused::Warning {
                topic: None,
                file,
                message,
            } => write!(f, "warning: {file}: {message}"),
            Unused::Lost {
                file,
                reason,
                count,
            } => match count {
                LostCount::Exact => write!(f, "lost: {file}: {reason}"),
                LostCount::AtLeast => write!(f, "lost (at least): {file}: {reason}"),
                LostCount::Unknown { bytes } => {
                    write!(f, "lost (count unknown, {bytes} bytes): {file}: {reason}")
                }
            },
            Unused::ReceivedInOdometryProfile => {
                f.write_str("received topic ignored in the odometry profile")
            }
            Unused::ReceiverMismatch => {
                f.write_str("broadcast receiver differs from its topic's robot")
            }
            Unused::NoSender => f.write_str("broadcast without a sender, or from its own receiver"),
            Unused::NonFiniteOdometry => f.write_str("odometry with NaN or infinite values"),
            Unused::FrameUnreachable {
                robot,
                frame,
                missing,
            } => write!(
                f,
                "{robot}'s frame {frame} is not tied to the world frame: the log has no {missing} on /tf or /tf_static (or set [robots.{robot}] odom_origin)"
            ),
            Unused::BadTransform => f.write_str(
                "transform message with a transform of NaN or infinite values, an empty frame, or a frame its own parent (left out of the tree)",
            ),
            Unused::StampOffClock {
                robot,
                first_log_time_ns,
                first_stamp_ns,
            } => {
                let (s, ns) = (
                    first_log_time_ns / 1_000_000_000,
                    first_log_time_ns % 1_000_000_000,
                );
                let (ss, sns) = (
                    first_stamp_ns.div_euclid(1_000_000_000),
                    first_stamp_ns.rem_euclid(1_000_000_000),
                );
                write!(
                    f,
                    "header.stamp off {robot}'s clock, more than 10 s from what the log times \
                     allow (the first at log time {s}.{ns:09} s, stamped {ss}.{sns:09} s)"
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_what_lies_outside_the_log_schema_is_expected() {
        let outside = Unused::OutsideSchema {
            type_name: "tf2_msgs/msg/TFMessage".into(),
            topic: "/tf".into(),
        };
        assert!(outside.is_expected());
        assert_eq!(
            outside.to_string(),
            "ignored: tf2_msgs/msg/TFMessage on /tf, outside the log schema"
        );
        // Its text starts with "received ... ignored", but it is a message of
        // the schema the profile left out: the run is incomplete.
        assert!(!Unused::ReceivedInOdometryProfile.is_expected());
        let lost = Unused::Lost {
            file: "a.mcap".into(),
            reason: "chunk CRC mismatch".into(),
            count: LostCount::Unknown { bytes: 12 },
        };
        assert!(!lost.is_expected());
        assert_eq!(
            lost.to_string(),
            "lost (count unknown, 12 bytes): a.mcap: chunk CRC mismatch"
        );
    }

    #[test]
    fn an_undecodable_entry_gives_the_first_log_time_to_the_nanosecond() {
        let u = Unused::Undecodable {
            type_name: String::new(),
            topic: "/robot1/odom".into(),
            file: "b.db3".into(),
            reason: "payload ends in header".into(),
            first_log_time_ns: 1_000_000_007,
            first_error: "payload ends in header.stamp.sec".into(),
        };
        assert_eq!(
            u.to_string(),
            "undecodable message on /robot1/odom in b.db3: payload ends in header \
             (the first at log time 1.000000007 s: payload ends in header.stamp.sec)"
        );
    }
}
