//! Reading schema fields out of a decoded [`Value`]: numbers, vectors,
//! quaternions, times and robot names, whichever of the usual forms a
//! team's type gives them in; and the log schema's own types read from a
//! value tree (what a ROS 1 recording of them decodes to).

use meshwatch_analyze::{
    Broadcast, Header, Odometry, Pose, PoseStamped, Status, TfMessage, Time, TransformStamped,
};

use crate::dynamic::Value;
use crate::record::{KnownType, Message};

/// A number of any numeric type.
pub(crate) fn number(v: &Value) -> Option<f64> {
    Some(match v {
        Value::I8(x) => *x as f64,
        Value::U8(x) => *x as f64,
        Value::I16(x) => *x as f64,
        Value::U16(x) => *x as f64,
        Value::I32(x) => *x as f64,
        Value::U32(x) => *x as f64,
        Value::I64(x) => *x as f64,
        Value::U64(x) => *x as f64,
        Value::F32(x) => *x as f64,
        Value::F64(x) => *x,
        _ => return None,
    })
}

/// An integer of any integer type.
pub(crate) fn integer(v: &Value) -> Option<i128> {
    Some(match v {
        Value::I8(x) => *x as i128,
        Value::U8(x) => *x as i128,
        Value::I16(x) => *x as i128,
        Value::U16(x) => *x as i128,
        Value::I32(x) => *x as i128,
        Value::U32(x) => *x as i128,
        Value::I64(x) => *x as i128,
        Value::U64(x) => *x as i128,
        _ => return None,
    })
}

/// `x`, `y` and `z` (0 when absent) of a message, or an array of 2 or 3
/// numbers.
pub(crate) fn vector(v: &Value) -> Option<[f64; 3]> {
    match v {
        Value::Struct(_) => {
            let c = |n: &str| v.field(n).and_then(number);
            Some([c("x")?, c("y")?, c("z").unwrap_or(0.0)])
        }
        Value::Array(items) if (2..=3).contains(&items.len()) => {
            let mut out = [0.0; 3];
            for (o, x) in out.iter_mut().zip(items) {
                *o = number(x)?;
            }
            Some(out)
        }
        Value::Bytes(b) if (2..=3).contains(&b.len()) => {
            let mut out = [0.0; 3];
            for (o, x) in out.iter_mut().zip(b) {
                *o = *x as f64;
            }
            Some(out)
        }
        _ => None,
    }
}

/// `[x, y, z, w]` of a quaternion message.
pub(crate) fn quaternion(v: &Value) -> Option<[f64; 4]> {
    let c = |n: &str| v.field(n).and_then(number);
    Some([c("x")?, c("y")?, c("z")?, c("w")?])
}

/// Nanoseconds since the epoch: a `Time` message (`sec`/`nanosec`, or
/// ROS 1's `secs`/`nsecs`), float seconds, or integer nanoseconds.
pub(crate) fn time_ns(v: &Value) -> Option<i64> {
    match v {
        Value::Struct(_) => {
            let part = |a: &str, b: &str| v.field(a).or_else(|| v.field(b)).and_then(integer);
            let sec = part("sec", "secs")?;
            let nsec = part("nanosec", "nsecs")?;
            i64::try_from(sec * 1_000_000_000 + nsec).ok()
        }
        Value::F32(_) | Value::F64(_) => {
            let s = number(v)?;
            (s.is_finite() && s.abs() < 9.2e9).then(|| (s * 1e9).round() as i64)
        }
        _ => integer(v).and_then(|n| i64::try_from(n).ok()),
    }
}

/// A time as the schema's [`Time`].
pub(crate) fn time(v: &Value) -> Option<Time> {
    time_ns(v).map(Time::from_nanos)
}

/// The heading of a quaternion, radians.
pub(crate) fn yaw_of(q: [f64; 4]) -> f64 {
    Pose {
        position: [0.0; 3],
        orientation: q,
    }
    .yaw()
}

/// Reads a log-schema type from the value tree of its own definition (a
/// ROS 1 recording's `nav_msgs/Odometry`, with `header.seq`; field names
/// are ROS 2's and ROS 1's alike). `Err` names the field that is missing.
pub(crate) fn known_from_value(kind: KnownType, v: &Value) -> Result<Message, String> {
    Ok(match kind {
        KnownType::Broadcast => Message::Broadcast(Broadcast {
            header: header(v)?,
            sender: text(v, "sender")?,
            receiver: text(v, "receiver")?,
            position: get(v, "position", vector)?,
            velocity: get(v, "velocity", vector)?,
            obstacles: list(v, "obstacles", vector)?,
            neighbors: list(v, "neighbors", |x| x.as_str().map(str::to_owned))?,
        }),
        KnownType::Odometry => Message::Odometry(Box::new(Odometry {
            header: header(v)?,
            child_frame_id: text(v, "child_frame_id")?,
            pose: pose(v, "pose.pose")?,
            pose_covariance: covariance(v, "pose.covariance")?,
            twist_linear: get(v, "twist.twist.linear", vector)?,
            twist_angular: get(v, "twist.twist.angular", vector)?,
            twist_covariance: covariance(v, "twist.covariance")?,
        })),
        KnownType::Pose => Message::Pose(PoseStamped {
            header: header(v)?,
            pose: pose(v, "pose")?,
        }),
        KnownType::Status => Message::Status(Status {
            header: header(v)?,
            robot: text(v, "robot")?,
            mode: text(v, "mode")?,
            compromised: list(v, "compromised", |x| x.as_str().map(str::to_owned))?,
            object_estimate: get(v, "object_estimate", vector)?,
        }),
        KnownType::Transforms => {
            let items = match v.path("transforms") {
                Some(Value::Array(items)) => items,
                _ => return Err(missing("transforms")),
            };
            let transforms = items
                .iter()
                .map(|t| {
                    Ok(TransformStamped {
                        header: header(t)?,
                        child_frame_id: text(t, "child_frame_id")?,
                        translation: get(t, "transform.translation", vector)?,
                        rotation: get(t, "transform.rotation", quaternion)?,
                    })
                })
                .collect::<Result<Vec<_>, String>>()
                .map_err(|e| format!("transforms[]: {e}"))?;
            Message::Transforms(TfMessage { transforms })
        }
    })
}

fn missing(path: &str) -> String {
    format!("no usable field `{path}`")
}

fn get<T>(v: &Value, path: &str, read: impl Fn(&Value) -> Option<T>) -> Result<T, String> {
    v.path(path).and_then(read).ok_or_else(|| missing(path))
}

fn text(v: &Value, path: &str) -> Result<String, String> {
    get(v, path, |x| x.as_str().map(str::to_owned))
}

fn header(v: &Value) -> Result<Header, String> {
    Ok(Header {
        stamp: get(v, "header.stamp", time)?,
        frame_id: text(v, "header.frame_id")?,
    })
}

fn pose(v: &Value, path: &str) -> Result<Pose, String> {
    Ok(Pose {
        position: get(v, &format!("{path}.position"), vector)?,
        orientation: get(v, &format!("{path}.orientation"), quaternion)?,
    })
}

fn covariance(v: &Value, path: &str) -> Result<[f64; 36], String> {
    let Some(Value::Array(items)) = v.path(path) else {
        return Err(missing(path));
    };
    let mut out = [0.0; 36];
    if items.len() != 36 {
        return Err(format!("`{path}` has {} elements, not 36", items.len()));
    }
    for (o, x) in out.iter_mut().zip(items) {
        *o = number(x).ok_or_else(|| missing(path))?;
    }
    Ok(out)
}

fn list<T>(v: &Value, path: &str, read: impl Fn(&Value) -> Option<T>) -> Result<Vec<T>, String> {
    match v.path(path) {
        Some(Value::Array(items)) => items
            .iter()
            .map(|x| read(x).ok_or_else(|| missing(&format!("{path}[]"))))
            .collect(),
        _ => Err(missing(path)),
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;

    fn st(fields: &[(&str, Value)]) -> Value {
        Value::Struct(
            fields
                .iter()
                .map(|(k, v)| (Arc::from(*k), v.clone()))
                .collect(),
        )
    }

    #[test]
    fn times_read_in_each_form() {
        let ros2 = st(&[("sec", Value::I32(3)), ("nanosec", Value::U32(5))]);
        let ros1 = st(&[("secs", Value::U32(3)), ("nsecs", Value::U32(5))]);
        assert_eq!(time_ns(&ros2), Some(3_000_000_005));
        assert_eq!(time_ns(&ros1), Some(3_000_000_005));
        assert_eq!(time_ns(&Value::F64(1.5)), Some(1_500_000_000));
        assert_eq!(time_ns(&Value::U64(42)), Some(42));
        assert_eq!(time_ns(&Value::F64(f64::NAN)), None);
        assert_eq!(time_ns(&Value::String("1".into())), None);
    }

    #[test]
    fn vectors_read_from_messages_and_arrays() {
        let p = st(&[("x", Value::F64(1.0)), ("y", Value::F32(2.0))]);
        assert_eq!(vector(&p), Some([1.0, 2.0, 0.0]));
        let a = Value::Array(vec![Value::F64(1.0), Value::F64(2.0), Value::F64(3.0)]);
        assert_eq!(vector(&a), Some([1.0, 2.0, 3.0]));
        assert_eq!(vector(&Value::Array(vec![Value::F64(1.0)])), None);
        assert_eq!(vector(&st(&[("x", Value::F64(1.0))])), None);
    }
}
