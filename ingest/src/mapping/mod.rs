//! A team's own message types read as the log schema (`[[topics]]` in the
//! mission, [`TopicMapping`]): each mapping compiled once per channel
//! against the type's definition, then applied to every decoded message.
//!
//! Compiling checks every path against the definition: a field that is not
//! there, an array sliced that is not one, a sender given as an integer
//! with no `robot_ids` pattern, a position that is no vector are errors
//! naming the topic, the type and the path, before a message is read.
//! A path with `[:]` gives one record per element of the array it slices;
//! the paths without one are read from the message and shared by every
//! element (`header.stamp`). A path that starts with a topic reads the
//! latest message of that topic of the same robot, at most [`MAX_AGE_NS`]
//! older (an AMCL pose with the velocity of a `TwistStamped`); its fields
//! are checked when its messages come.

mod read;
mod starter;

use std::borrow::Cow;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use meshwatch_analyze::{
    Broadcast, FieldShape, Header, MappedRole, MessagePath, Odometry, Pose, PoseStamped, Status,
    Step, TopicMapping,
};

use crate::definition::{ArrayKind, Primitive};
use crate::dynamic::Value;
use crate::record::Message;
use crate::registry::{FieldKind, MsgLayout};

pub(crate) use read::known_from_value;
pub(crate) use starter::starter_mapping;

/// How much older than the message it completes the latest message of
/// another topic may be: 1 s.
pub(crate) const MAX_AGE_NS: u64 = 1_000_000_000;

/// The latest message of each topic a mapping reads besides its own, by
/// topic, with its log time. Shared by every channel of one open.
#[derive(Debug, Default)]
pub(crate) struct Latest(Mutex<HashMap<Arc<str>, Stamped>>);

/// A message and its log time, ns.
type Stamped = (u64, Arc<Value>);

impl Latest {
    pub(crate) fn put(&self, topic: &Arc<str>, log_time_ns: u64, value: Value) {
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        map.insert(topic.clone(), (log_time_ns, Arc::new(value)));
    }

    fn get(&self, topic: &str) -> Option<Stamped> {
        let map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        map.get(topic).cloned()
    }
}

/// The log-schema type a topic of `role` carries.
pub(crate) fn schema_type_of(role: MappedRole) -> crate::record::KnownType {
    use crate::record::KnownType;
    match role {
        MappedRole::Received => KnownType::Broadcast,
        MappedRole::Odometry => KnownType::Odometry,
        MappedRole::Status => KnownType::Status,
        MappedRole::GroundTruth => KnownType::Pose,
    }
}

/// Whether a mapping of `mappings` reads `topic` as another topic of its
/// paths (`/{robot}/velocity`).
pub(crate) fn is_read_by_paths(mappings: &[TopicMapping], topic: &str) -> bool {
    mappings
        .iter()
        .flat_map(TopicMapping::other_topics)
        .any(|p| meshwatch_analyze::match_pattern(&p, topic).is_some())
}

/// A mapping compiled against one channel's type.
#[derive(Debug)]
pub(crate) struct ChannelMapping {
    /// `topics[i]`: which mapping of the mission.
    index: usize,
    role: MappedRole,
    /// The robot the topic names.
    robot: String,
    /// The schema topic its records are read as.
    out_topic: Arc<str>,
    robot_ids: Option<String>,
    /// The array sliced by `[:]`, when a path slices one.
    each: Option<Compiled>,
    fields: Vec<(&'static str, Compiled)>,
}

/// A path compiled against the layout: field positions, not names.
#[derive(Clone, Debug)]
struct Compiled {
    text: String,
    steps: Vec<Hop>,
    /// Read from the sliced element (after `[:]`), not from the message.
    in_element: bool,
    /// Read from the latest message of this topic, by field names.
    other: Option<Arc<str>>,
}

#[derive(Clone, Debug)]
enum Hop {
    /// A field: its position in the message (`usize::MAX`: unknown, found
    /// by name), and its name.
    Field(usize, Arc<str>),
    Index(usize),
}

/// The type a path has reached while it is compiled.
#[derive(Clone, Copy)]
struct Reached<'a> {
    kind: Option<&'a FieldKind>,
    /// The message itself, at the root.
    message: &'a MsgLayout,
    array: ArrayKind,
}

impl ChannelMapping {
    /// Compiles `mapping` (the mission's `topics[index]`) for a channel of
    /// `type_name` on `topic`, whose robot is `robot`.
    pub(crate) fn compile(
        index: usize,
        mapping: &TopicMapping,
        topic: &str,
        robot: &str,
        type_name: &str,
        layout: &MsgLayout,
    ) -> Result<ChannelMapping, String> {
        let fail = |key: &str, why: String| {
            format!(
                "mapping topics[{index}] ({}) of {topic} ({type_name}): {key}: {why}",
                mapping.topic
            )
        };
        mapping
            .validate()
            .map_err(|e| fail(&e.key, e.message.clone()))?;
        let mut each = None;
        let mut fields = Vec::new();
        for spec in mapping.role.fields() {
            let Some(text) = mapping.fields.get(spec.name) else {
                continue;
            };
            let key = format!("fields.{} = \"{text}\"", spec.name);
            let path = MessagePath::parse(text).map_err(|e| fail(&key, e))?;
            if let Some(other) = &path.topic {
                fields.push((spec.name, other_topic_path(&path, other, robot)));
                continue;
            }
            let (compiled, sliced, reached) =
                compile_path(&path, layout).map_err(|e| fail(&key, e))?;
            check_shape(spec.shape, reached, mapping.robot_ids.is_some())
                .map_err(|e| fail(&key, e))?;
            if let Some(s) = sliced {
                each.get_or_insert(s);
            }
            fields.push((spec.name, compiled));
        }
        Ok(ChannelMapping {
            index,
            role: mapping.role,
            robot: robot.to_owned(),
            out_topic: mapping.role.schema_topic(robot).into(),
            robot_ids: mapping.robot_ids.clone(),
            each,
            fields,
        })
    }

    /// The schema topic the channel's records are read as.
    pub(crate) fn out_topic(&self) -> &Arc<str> {
        &self.out_topic
    }

    /// Which mapping of the mission this is, `topics[i]`.
    pub(crate) fn index(&self) -> usize {
        self.index
    }

    /// The records one message gives: one, or one per element of the
    /// sliced array (none for an empty one). `Err` names the element and
    /// the path that could not be read.
    pub(crate) fn apply(
        &self,
        message: &Value,
        log_time_ns: u64,
        latest: &Latest,
        out: &mut Vec<Message>,
    ) -> Result<(), String> {
        let at = At {
            root: message,
            element: None,
            log_time_ns,
            latest,
        };
        let Some(each) = &self.each else {
            out.push(self.build(&at)?);
            return Ok(());
        };
        let prefix = each.text.split("[:]").next().unwrap_or_default();
        match each.get(message, None) {
            Some(Value::Array(items)) => {
                for (i, item) in items.iter().enumerate() {
                    let at = At {
                        element: Some(item),
                        ..at
                    };
                    let m = self.build(&at).map_err(|e| format!("{prefix}[{i}]: {e}"))?;
                    out.push(m);
                }
                Ok(())
            }
            _ => Err(format!("`{prefix}` is not an array")),
        }
    }

    fn path(&self, name: &str) -> Option<&Compiled> {
        self.fields.iter().find(|(n, _)| *n == name).map(|(_, c)| c)
    }

    /// The value of a field the mapping gives, or `None` when it does not
    /// give it; `Err` when it gives it and the message does not hold it.
    fn value<'v>(&self, name: &str, at: &At<'v>) -> Result<Option<Cow<'v, Value>>, String> {
        let Some(c) = self.path(name) else {
            return Ok(None);
        };
        let Some(topic) = &c.other else {
            return c
                .get(at.root, at.element)
                .map(|v| Some(Cow::Borrowed(v)))
                .ok_or_else(|| format!("`{}` is not in the message", c.text));
        };
        let Some((t, other)) = at.latest.get(topic) else {
            return Err(format!("no message on {topic} before it (`{}`)", c.text));
        };
        let age = at.log_time_ns.saturating_sub(t);
        if age > MAX_AGE_NS {
            return Err(format!(
                "the latest message on {topic} is {:.1} s older (`{}`; at most {:.1} s)",
                age as f64 * 1e-9,
                c.text,
                MAX_AGE_NS as f64 * 1e-9
            ));
        }
        c.get(&other, None)
            .map(|v| Some(Cow::Owned(v.clone())))
            .ok_or_else(|| format!("`{}` is not in {topic}'s message", c.text))
    }

    fn read<T>(
        &self,
        name: &str,
        at: &At<'_>,
        what: &str,
        f: impl Fn(&Value) -> Option<T>,
    ) -> Result<Option<T>, String> {
        match self.value(name, at)? {
            None => Ok(None),
            Some(v) => f(&v).map(Some).ok_or_else(|| {
                format!(
                    "`{}` is not {what}",
                    self.path(name).map_or("", |c| c.text.as_str())
                )
            }),
        }
    }

    fn text(&self, name: &str, at: &At<'_>) -> Result<Option<String>, String> {
        self.read(name, at, "a string", |v| v.as_str().map(str::to_owned))
    }

    fn robot_of(&self, v: &Value) -> Option<String> {
        match v {
            Value::String(s) => Some(s.clone()),
            _ => {
                let pattern = self.robot_ids.as_deref()?;
                Some(pattern.replace("{id}", &read::integer(v)?.to_string()))
            }
        }
    }

    fn robots_of(&self, v: &Value) -> Option<Vec<String>> {
        match v {
            Value::Array(items) => items.iter().map(|x| self.robot_of(x)).collect(),
            Value::Bytes(bytes) => bytes
                .iter()
                .map(|b| self.robot_of(&Value::U8(*b)))
                .collect(),
            _ => None,
        }
    }

    /// The heading the mapping gives (`yaw`, or `orientation`'s), radians.
    fn heading(&self, at: &At<'_>) -> Result<Option<f64>, String> {
        if let Some(y) = self.read("yaw", at, "a number", read::number)? {
            return Ok(Some(y));
        }
        let q = self.read("orientation", at, "a quaternion", read::quaternion)?;
        Ok(q.map(read::yaw_of))
    }

    fn orientation(&self, at: &At<'_>) -> Result<[f64; 4], String> {
        if let Some(q) = self.read("orientation", at, "a quaternion", read::quaternion)? {
            return Ok(q);
        }
        let yaw = self.heading(at)?.unwrap_or(0.0);
        Ok(Pose::planar(0.0, 0.0, yaw).orientation)
    }

    fn header(&self, at: &At<'_>) -> Result<Header, String> {
        let stamp = self
            .read("stamp", at, "a time", read::time)?
            .unwrap_or_else(|| meshwatch_analyze::Time::from_nanos(at.log_time_ns as i64));
        let frame_id = self.text("frame_id", at)?.unwrap_or_default();
        Ok(Header { stamp, frame_id })
    }

    fn vector(&self, name: &str, at: &At<'_>) -> Result<Option<[f64; 3]>, String> {
        self.read(name, at, "a vector (x, y)", read::vector)
    }

    /// The velocity in the world frame: `velocity`, or `twist` turned by
    /// the heading (REP 105: the twist is in the body frame).
    fn world_velocity(&self, at: &At<'_>) -> Result<[f64; 3], String> {
        if let Some(v) = self.vector("velocity", at)? {
            return Ok(v);
        }
        let t = self.vector("twist", at)?.unwrap_or_default();
        let yaw = self.heading(at)?.unwrap_or(0.0);
        Ok(rotate(t, yaw))
    }

    fn build(&self, at: &At<'_>) -> Result<Message, String> {
        let header = self.header(at)?;
        let position = self.vector("position", at)?.unwrap_or_default();
        Ok(match self.role {
            MappedRole::Received => Message::Broadcast(Broadcast {
                header,
                sender: self
                    .read("sender", at, "a robot (a name, or an integer id)", |v| {
                        self.robot_of(v)
                    })?
                    .unwrap_or_default(),
                receiver: self.robot.clone(),
                position,
                velocity: self.world_velocity(at)?,
                obstacles: self
                    .read("obstacles", at, "an array of points", |v| match v {
                        Value::Array(items) => items.iter().map(read::vector).collect(),
                        _ => None,
                    })?
                    .unwrap_or_default(),
                neighbors: self
                    .read("neighbors", at, "an array of robots", |v| self.robots_of(v))?
                    .unwrap_or_default(),
            }),
            MappedRole::Odometry => {
                let orientation = self.orientation(at)?;
                let twist = match self.vector("twist", at)? {
                    Some(t) => t,
                    None => rotate(self.world_velocity(at)?, -read::yaw_of(orientation)),
                };
                Message::Odometry(Box::new(Odometry {
                    header,
                    child_frame_id: self.text("child_frame_id", at)?.unwrap_or_default(),
                    pose: Pose {
                        position,
                        orientation,
                    },
                    twist_linear: twist,
                    ..Odometry::default()
                }))
            }
            MappedRole::GroundTruth => Message::Pose(PoseStamped {
                header,
                pose: Pose {
                    position,
                    orientation: self.orientation(at)?,
                },
            }),
            MappedRole::Status => Message::Status(Status {
                header,
                robot: self.robot.clone(),
                mode: self.text("mode", at)?.unwrap_or_default(),
                compromised: self
                    .read("compromised", at, "an array of robots", |v| {
                        self.robots_of(v)
                    })?
                    .unwrap_or_default(),
                object_estimate: self.vector("object_estimate", at)?.unwrap_or_default(),
            }),
        })
    }
}

/// Where a message's fields are read from.
#[derive(Clone, Copy)]
struct At<'v> {
    root: &'v Value,
    /// The element of the sliced array, when there is one.
    element: Option<&'v Value>,
    log_time_ns: u64,
    latest: &'v Latest,
}

/// `v` turned by `yaw` about z.
fn rotate(v: [f64; 3], yaw: f64) -> [f64; 3] {
    let (s, c) = yaw.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}

/// A path into the latest message of another topic (`other`, `{robot}`
/// standing for `robot`), read by field names.
fn other_topic_path(path: &MessagePath, other: &str, robot: &str) -> Compiled {
    Compiled {
        text: path.to_string(),
        steps: path
            .steps
            .iter()
            .map(|s| match s {
                Step::Field(name) => Hop::Field(usize::MAX, name.as_str().into()),
                Step::Index(k) => Hop::Index(*k),
                // (The parser refuses one: it would read nothing.)
                Step::Each => Hop::Index(usize::MAX),
            })
            .collect(),
        in_element: false,
        other: Some(other.replace("{robot}", robot).into()),
    }
}

impl Compiled {
    fn get<'v>(&self, root: &'v Value, element: Option<&'v Value>) -> Option<&'v Value> {
        let start = if self.in_element { element? } else { root };
        self.steps.iter().try_fold(start, |v, hop| match (hop, v) {
            (Hop::Field(i, name), Value::Struct(fields)) => match fields.get(*i) {
                Some((n, x)) if n == name => Some(x),
                _ => v.field(name),
            },
            (Hop::Index(i), Value::Array(items)) => items.get(*i),
            _ => None,
        })
    }
}

/// Compiles `path` against `layout`: the path itself (from the element
/// when it slices an array), the array it slices, and what it reaches.
fn compile_path<'a>(
    path: &MessagePath,
    layout: &'a MsgLayout,
) -> Result<(Compiled, Option<Compiled>, Reached<'a>), String> {
    let mut at = Reached {
        kind: None,
        message: layout,
        array: ArrayKind::Single,
    };
    let mut hops = Vec::new();
    let mut sliced = None;
    let mut walked = String::new();
    for step in &path.steps {
        match step {
            Step::Field(name) => {
                let message = match (at.kind, at.array) {
                    (None, _) => at.message,
                    (Some(FieldKind::Message(m)), ArrayKind::Single) => m,
                    (_, ArrayKind::Single) => {
                        return Err(format!("`{walked}` is not a message: it has no field `{name}`"))
                    }
                    _ => {
                        return Err(format!(
                            "`{walked}` is an array: write `{walked}[:].{name}` or `{walked}[0].{name}`"
                        ))
                    }
                };
                let Some(i) = message.fields.iter().position(|f| &*f.name == name) else {
                    let names: Vec<&str> = message.fields.iter().map(|f| &*f.name).collect();
                    return Err(format!(
                        "{} has no field `{name}` (its fields: {})",
                        message.name,
                        names.join(", ")
                    ));
                };
                let f = &message.fields[i];
                hops.push(Hop::Field(i, f.name.clone()));
                at = Reached {
                    kind: Some(&f.kind),
                    message,
                    array: f.array,
                };
                if !walked.is_empty() {
                    walked.push('.');
                }
                walked.push_str(name);
            }
            Step::Index(_) | Step::Each => {
                if at.kind.is_none() || at.array == ArrayKind::Single {
                    return Err(format!("`{walked}` is not an array"));
                }
                at.array = ArrayKind::Single;
                match step {
                    Step::Index(k) => {
                        hops.push(Hop::Index(*k));
                        walked.push_str(&format!("[{k}]"));
                    }
                    _ => {
                        sliced = Some(Compiled {
                            text: format!("{walked}[:]"),
                            steps: std::mem::take(&mut hops),
                            in_element: false,
                            other: None,
                        });
                        walked.push_str("[:]");
                    }
                }
            }
        }
    }
    let compiled = Compiled {
        text: path.to_string(),
        steps: hops,
        in_element: sliced.is_some(),
        other: None,
    };
    Ok((compiled, sliced, at))
}

fn is_numeric(p: Primitive) -> bool {
    !matches!(p, Primitive::Bool)
}

fn is_integer(p: Primitive) -> bool {
    !matches!(p, Primitive::Bool | Primitive::F32 | Primitive::F64)
}

/// Whether `m` has numeric fields of every name in `names`.
fn has_numbers(m: &MsgLayout, names: &[&[&str]]) -> bool {
    names.iter().all(|alts| {
        m.fields.iter().any(|f| {
            alts.contains(&&*f.name)
                && f.array == ArrayKind::Single
                && matches!(f.kind, FieldKind::Primitive(p) if is_numeric(p))
        })
    })
}

/// Whether what a path reached can be read as `shape`.
fn check_shape(shape: FieldShape, at: Reached<'_>, has_ids: bool) -> Result<(), String> {
    let single = at.array == ArrayKind::Single;
    let kind = match at.kind {
        Some(k) => k,
        None => return Err("the path names the whole message, not a field".into()),
    };
    let robot_ok = |k: &FieldKind| match k {
        FieldKind::String { .. } => Ok(()),
        FieldKind::Primitive(p) if is_integer(*p) && has_ids => Ok(()),
        FieldKind::Primitive(p) if is_integer(*p) => Err(
            "an integer id: give the mapping `robot_ids` (`tb3_{id}`) to name the robots"
                .to_string(),
        ),
        _ => Err("neither a string nor an integer id".to_string()),
    };
    let vector_msg = |m: &MsgLayout| has_numbers(m, &[&["x"], &["y"]]);
    match shape {
        FieldShape::Robot if single => robot_ok(kind),
        FieldShape::Robots if !single => robot_ok(kind),
        FieldShape::Text if single && matches!(kind, FieldKind::String { .. }) => Ok(()),
        FieldShape::Number
            if single && matches!(kind, FieldKind::Primitive(p) if is_numeric(*p)) =>
        {
            Ok(())
        }
        FieldShape::Time => match kind {
            FieldKind::Primitive(p) if single && is_numeric(*p) => Ok(()),
            FieldKind::Message(m)
                if single && has_numbers(m, &[&["sec", "secs"], &["nanosec", "nsecs"]]) =>
            {
                Ok(())
            }
            _ => Err("not a time (a Time message, float seconds or integer nanoseconds)".into()),
        },
        FieldShape::Vector => match (kind, at.array) {
            (FieldKind::Message(m), ArrayKind::Single) if vector_msg(m) => Ok(()),
            (FieldKind::Primitive(p), ArrayKind::Fixed(2 | 3)) if is_numeric(*p) => Ok(()),
            (FieldKind::Primitive(p), ArrayKind::Unbounded | ArrayKind::Bounded(_))
                if is_numeric(*p) =>
            {
                Ok(())
            }
            _ => Err("not a vector (a message with x and y, or an array of 2 or 3 numbers)".into()),
        },
        FieldShape::Quaternion => match kind {
            FieldKind::Message(m)
                if single && has_numbers(m, &[&["x"], &["y"], &["z"], &["w"]]) =>
            {
                Ok(())
            }
            _ => Err("not a quaternion (a message with x, y, z and w)".into()),
        },
        FieldShape::Vectors => match kind {
            FieldKind::Message(m) if !single && vector_msg(m) => Ok(()),
            _ => Err("not an array of points (messages with x and y)".into()),
        },
        FieldShape::Robot | FieldShape::Text | FieldShape::Number => {
            Err("an array: pick one element (`[0]`) or slice it (`[:]`)".into())
        }
        FieldShape::Robots => Err("not an array".into()),
    }
}

/// The first mapping of `mappings` that reads a channel of `type_name` on
/// `topic`, with the robot the topic names.
pub(crate) fn find<'m, 't>(
    mappings: &'m [TopicMapping],
    topic: &'t str,
    type_name: &str,
) -> Option<(usize, &'m TopicMapping, &'t str)> {
    mappings
        .iter()
        .enumerate()
        .find_map(|(i, m)| m.matches(topic, type_name).map(|r| (i, m, r)))
}

#[cfg(test)]
mod tests;
