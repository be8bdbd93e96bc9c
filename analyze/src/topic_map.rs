//! `[[topics]]`: how a team's own message types are read as the log
//! schema (README, *A team's own message types*).
//!
//! A mapping names a topic pattern with its robot placeholder
//! (`/{robot}/swarm/peers`), the role the topic plays, and for each field
//! of the schema a message path into the team's type, in Foxglove's
//! message-path syntax (`pose.pose.position`, `states[:].id`). This module
//! holds the mapping as the mission file states it and checks what can be
//! checked without the log: the role, the pattern, the field names, the
//! syntax of each path. Whether a path exists in the team's type is checked
//! by the reader, against the definition the recording embeds.
//!
//! ```
//! use meshwatch_analyze::{MappedRole, Mission};
//! let m = Mission::from_toml_str(r#"
//! [[topics]]
//! topic = "/{robot}/swarm/peers"
//! role = "received"
//! robot_ids = "tb3_{id}"
//! fields = { sender = "states[:].id", position = "states[:].pose.position", velocity = "states[:].vel" }
//! "#).unwrap();
//! assert_eq!(m.topics[0].role, MappedRole::Received);
//! assert_eq!(m.topics[0].match_topic("/tb3_1/swarm/peers"), Some("tb3_1"));
//! ```

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// One `[[topics]]` entry.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicMapping {
    /// The topic pattern. `{robot}` stands for one segment of the topic
    /// name and names the robot the topic belongs to (the receiver of what
    /// it carries, for `received`).
    pub topic: String,
    /// What the topic carries.
    pub role: MappedRole,
    /// Only channels of this type (`pkg/msg/Type` or `pkg/Type`); any type
    /// when absent.
    #[serde(rename = "type", default, skip_serializing_if = "Option::is_none")]
    pub type_name: Option<String>,
    /// How an integer robot id becomes a name: a pattern with `{id}`
    /// (`tb3_{id}`). Needed when a sender or neighbour is an integer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_ids: Option<String>,
    /// Schema field -> message path (see [`MappedRole::fields`]). None at
    /// all: the topic carries the role's own schema type under another
    /// name (`/{robot}/odometry/filtered`, `nav_msgs/msg/Odometry`).
    #[serde(default)]
    pub fields: BTreeMap<String, String>,
}

/// What a mapped topic carries: one of the log schema's roles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MappedRole {
    /// Broadcasts the robot received (`/<r>/received`).
    #[default]
    Received,
    /// The robot's own state estimate (`/<r>/odom`).
    Odometry,
    /// What the robot decided on board (`/<r>/status`).
    Status,
    /// Its true pose (`/ground_truth/<r>/pose`): motion capture,
    /// localisation.
    GroundTruth,
}

/// A schema field a mapping may give, and whether it must.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MappedField {
    /// Its key in `fields`.
    pub name: &'static str,
    /// What its path must lead to.
    pub shape: FieldShape,
    /// Given in every mapping of the role.
    pub required: bool,
}

/// What a mapped field's path must lead to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldShape {
    /// A robot: a string, or an integer id named through `robot_ids`.
    Robot,
    /// Robots: an array of strings or of integer ids.
    Robots,
    /// A time: a `Time` message (`sec`/`nanosec`, or ROS 1's), float
    /// seconds, or integer nanoseconds.
    Time,
    /// A string.
    Text,
    /// A number.
    Number,
    /// A vector: a message with `x`, `y` (and `z`), or an array of 2 or 3
    /// numbers.
    Vector,
    /// A quaternion: a message with `x`, `y`, `z`, `w`.
    Quaternion,
    /// An array of vectors.
    Vectors,
}

const fn field(name: &'static str, shape: FieldShape, required: bool) -> MappedField {
    MappedField {
        name,
        shape,
        required,
    }
}

use FieldShape as S;

const RECEIVED: &[MappedField] = &[
    field("sender", S::Robot, true),
    field("position", S::Vector, true),
    field("velocity", S::Vector, false),
    field("twist", S::Vector, false),
    field("yaw", S::Number, false),
    field("orientation", S::Quaternion, false),
    field("stamp", S::Time, false),
    field("frame_id", S::Text, false),
    field("neighbors", S::Robots, false),
    field("obstacles", S::Vectors, false),
];

const ODOMETRY: &[MappedField] = &[
    field("position", S::Vector, true),
    field("orientation", S::Quaternion, false),
    field("yaw", S::Number, false),
    field("velocity", S::Vector, false),
    field("twist", S::Vector, false),
    field("stamp", S::Time, false),
    field("frame_id", S::Text, false),
    field("child_frame_id", S::Text, false),
];

const STATUS: &[MappedField] = &[
    field("mode", S::Text, true),
    field("compromised", S::Robots, false),
    field("object_estimate", S::Vector, false),
    field("stamp", S::Time, false),
];

const GROUND_TRUTH: &[MappedField] = &[
    field("position", S::Vector, true),
    field("orientation", S::Quaternion, false),
    field("yaw", S::Number, false),
    field("stamp", S::Time, false),
    field("frame_id", S::Text, false),
];

impl MappedRole {
    /// The fields a mapping of this role may give.
    ///
    /// - `received`: `sender` and `position`; the velocity as `velocity`
    ///   (world frame), or as `twist` (body frame, REP 105) with `yaw` or
    ///   `orientation`; optional `stamp` (default: the log time),
    ///   `frame_id`, `neighbors`, `obstacles`.
    /// - `odometry`: `position`, the velocity as for `received`, optional
    ///   `orientation` or `yaw`, `stamp`, `frame_id`, `child_frame_id`.
    /// - `status`: `mode`, optional `compromised`, `object_estimate`,
    ///   `stamp`.
    /// - `ground_truth`: `position`, optional `orientation` or `yaw`,
    ///   `stamp`, `frame_id`.
    pub fn fields(self) -> &'static [MappedField] {
        match self {
            MappedRole::Received => RECEIVED,
            MappedRole::Odometry => ODOMETRY,
            MappedRole::Status => STATUS,
            MappedRole::GroundTruth => GROUND_TRUTH,
        }
    }

    /// The schema topic a record of this role is read as, for `robot`.
    pub fn schema_topic(self, robot: &str) -> String {
        match self {
            MappedRole::Received => format!("/{robot}/received"),
            MappedRole::Odometry => format!("/{robot}/odom"),
            MappedRole::Status => format!("/{robot}/status"),
            MappedRole::GroundTruth => format!("/ground_truth/{robot}/pose"),
        }
    }
}

impl fmt::Display for MappedRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MappedRole::Received => "received",
            MappedRole::Odometry => "odometry",
            MappedRole::Status => "status",
            MappedRole::GroundTruth => "ground_truth",
        })
    }
}

/// What is wrong with one mapping: the key (`fields.sendr`) and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MappingError {
    /// The key within the entry, e.g. `fields.sender` or `topic`.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

fn bad(key: impl Into<String>, message: impl Into<String>) -> MappingError {
    MappingError {
        key: key.into(),
        message: message.into(),
    }
}

impl TopicMapping {
    /// The robot a topic names, when the topic matches the pattern (a type
    /// given in the mapping is checked by [`TopicMapping::matches`]).
    pub fn match_topic<'t>(&self, topic: &'t str) -> Option<&'t str> {
        match_pattern(&self.topic, topic)
    }

    /// The topic patterns its paths read besides its own
    /// (`/{robot}/velocity` of `twist = "/{robot}/velocity.twist.linear"`).
    pub fn other_topics(&self) -> impl Iterator<Item = String> + '_ {
        self.fields
            .values()
            .filter_map(|p| MessagePath::parse(p).ok()?.topic)
    }

    /// The robot, when a channel of `type_name` on `topic` is read by this
    /// mapping. Type names compare with or without `/msg/`.
    pub fn matches<'t>(&self, topic: &'t str, type_name: &str) -> Option<&'t str> {
        let robot = self.match_topic(topic)?;
        match &self.type_name {
            Some(t) if short_type(t) != short_type(type_name) => None,
            _ => Some(robot),
        }
    }

    /// The name an integer robot id maps to.
    pub fn robot_name(&self, id: i128) -> Option<String> {
        self.robot_ids
            .as_deref()
            .map(|p| p.replace("{id}", &id.to_string()))
    }

    /// Checks what can be checked without the log.
    pub fn validate(&self) -> Result<(), MappingError> {
        match self.topic.matches("{robot}").count() {
            1 => {}
            0 => {
                return Err(bad(
                    "topic",
                    format!(
                        "`{}` does not name its robot: write {{robot}} where the robot's name is (`/{{robot}}/swarm/peers`)",
                        self.topic
                    ),
                ))
            }
            _ => return Err(bad("topic", "{robot} may appear once")),
        }
        if !self.topic.starts_with('/') {
            return Err(bad(
                "topic",
                format!("`{}` is not a topic: it starts with /", self.topic),
            ));
        }
        if let Some(p) = &self.robot_ids {
            if p.matches("{id}").count() != 1 {
                return Err(bad(
                    "robot_ids",
                    format!("`{p}` must hold {{id}} once, e.g. `tb3_{{id}}`"),
                ));
            }
        }
        let known = self.role.fields();
        for (name, path) in &self.fields {
            if !known.iter().any(|f| f.name == name) {
                let names: Vec<_> = known.iter().map(|f| f.name).collect();
                return Err(bad(
                    format!("fields.{name}"),
                    format!(
                        "not a field of a `{}` mapping (known: {})",
                        self.role,
                        names.join(", ")
                    ),
                ));
            }
            if let Err(e) = MessagePath::parse(path) {
                return Err(bad(format!("fields.{name}"), e));
            }
        }
        if self.fields.is_empty() {
            return Ok(()); // the role's own schema type, renamed
        }
        for f in known.iter().filter(|f| f.required) {
            if !self.fields.contains_key(f.name) {
                return Err(bad(
                    format!("fields.{}", f.name),
                    format!("a `{}` mapping must give it", self.role),
                ));
            }
        }
        let has = |k: &str| self.fields.contains_key(k);
        if has("velocity") && has("twist") {
            return Err(bad(
                "fields.twist",
                "give the velocity once: `velocity` (world frame) or `twist` (body frame)",
            ));
        }
        if matches!(self.role, MappedRole::Received | MappedRole::Odometry)
            && !has("velocity")
            && !has("twist")
        {
            return Err(bad(
                "fields.velocity",
                format!(
                    "a `{}` mapping gives the velocity: `velocity` (world frame) or `twist` (body frame) with `yaw` or `orientation`",
                    self.role
                ),
            ));
        }
        if has("yaw") && has("orientation") {
            return Err(bad(
                "fields.yaw",
                "give the heading once: `yaw` or `orientation`",
            ));
        }
        if has("twist") && !has("yaw") && !has("orientation") {
            return Err(bad(
                "fields.twist",
                "a body-frame twist needs the heading it is turned by: give `yaw` or `orientation`",
            ));
        }
        let each: Vec<Vec<Step>> = self
            .fields
            .values()
            .filter_map(|p| MessagePath::parse(p).ok())
            .filter_map(|p| p.each_prefix().map(<[Step]>::to_vec))
            .collect();
        if each.windows(2).any(|w| w[0] != w[1]) {
            return Err(bad(
                "fields",
                "the paths with [:] must slice the same array (`states[:].id`, `states[:].position`)",
            ));
        }
        Ok(())
    }
}

/// The robot `topic` names, when it matches `pattern` (one `{robot}`
/// standing for one segment).
pub fn match_pattern<'t>(pattern: &str, topic: &'t str) -> Option<&'t str> {
    let (before, after) = pattern.split_once("{robot}")?;
    let rest = topic.strip_prefix(before)?;
    let robot = rest.strip_suffix(after)?;
    (!robot.is_empty() && !robot.contains('/')).then_some(robot)
}

/// `pkg/Type` for `pkg/msg/Type` or `pkg/Type`.
fn short_type(name: &str) -> String {
    name.replacen("/msg/", "/", 1)
}

/// A parsed message path: `pose.pose.position`, `states[:].id`,
/// `transforms[0].child_frame_id`; or, starting with a topic, a path into
/// the latest message of another topic of the same robot
/// (`/{robot}/velocity.twist.linear`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MessagePath {
    /// The other topic (a pattern with `{robot}`), when the path starts
    /// with one.
    pub topic: Option<String>,
    /// The steps from the message down.
    pub steps: Vec<Step>,
}

/// One step of a [`MessagePath`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Step {
    /// A field of a message.
    Field(String),
    /// One element of an array.
    Index(usize),
    /// Every element of an array (`[:]`): one record each.
    Each,
}

impl MessagePath {
    /// Parses Foxglove's message-path syntax, without a topic and without
    /// filters: fields joined by `.`, each optionally followed by `[N]` or
    /// `[:]`; at most one `[:]`.
    pub fn parse(text: &str) -> Result<MessagePath, String> {
        let text = text.trim();
        if text.is_empty() {
            return Err("an empty message path".into());
        }
        let (topic, fields) = match text.strip_prefix('/') {
            Some(_) => {
                let (topic, fields) = text.split_once('.').ok_or_else(|| {
                    format!("`{text}` names a topic but no field of it (`/{{robot}}/velocity.twist.linear`)")
                })?;
                if topic.matches("{robot}").count() != 1 || topic.contains(['[', ']']) {
                    return Err(format!(
                        "`{text}`: the other topic names the same robot, with {{robot}} once (`/{{robot}}/velocity`)"
                    ));
                }
                (Some(topic.to_owned()), fields)
            }
            None => (None, text),
        };
        if fields.contains('{') {
            return Err(format!(
                "`{text}`: filters (`{{id==3}}`) are not supported in a mapping"
            ));
        }
        let mut steps = Vec::new();
        for part in fields.split('.') {
            let (name, mut rest) = match part.find('[') {
                Some(i) => (&part[..i], &part[i..]),
                None => (part, ""),
            };
            if !is_identifier(name) {
                return Err(format!("`{text}`: `{part}` is not a field name"));
            }
            steps.push(Step::Field(name.to_owned()));
            while let Some(r) = rest.strip_prefix('[') {
                let (inside, after) = r
                    .split_once(']')
                    .ok_or_else(|| format!("`{text}`: `[` without `]`"))?;
                steps.push(match inside.trim() {
                    ":" => Step::Each,
                    n => Step::Index(n.parse().map_err(|_| {
                        format!("`{text}`: `[{inside}]` is neither `[:]` nor an index")
                    })?),
                });
                rest = after;
            }
            if !rest.is_empty() {
                return Err(format!("`{text}`: `{rest}` after `]`"));
            }
        }
        let slices = steps.iter().filter(|s| **s == Step::Each).count();
        if slices > 1 {
            return Err(format!("`{text}`: at most one [:] in a path"));
        }
        if slices > 0 && topic.is_some() {
            return Err(format!(
                "`{text}`: a path into another topic reads its latest message, and cannot slice it with [:]"
            ));
        }
        Ok(MessagePath { topic, steps })
    }

    /// The steps before `[:]`, when the path has one.
    pub fn each_prefix(&self) -> Option<&[Step]> {
        let i = self.steps.iter().position(|s| *s == Step::Each)?;
        Some(&self.steps[..i])
    }
}

impl fmt::Display for MessagePath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(t) = &self.topic {
            write!(f, "{t}.")?;
        }
        for (i, s) in self.steps.iter().enumerate() {
            match s {
                Step::Field(n) if i == 0 => write!(f, "{n}")?,
                Step::Field(n) => write!(f, ".{n}")?,
                Step::Index(k) => write!(f, "[{k}]")?,
                Step::Each => write!(f, "[:]")?,
            }
        }
        Ok(())
    }
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mapping(fields: &[(&str, &str)]) -> TopicMapping {
        TopicMapping {
            topic: "/{robot}/swarm/peers".into(),
            role: MappedRole::Received,
            type_name: None,
            robot_ids: Some("tb3_{id}".into()),
            fields: fields
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
        }
    }

    #[test]
    fn paths_parse_as_foxglove_writes_them() {
        let p = MessagePath::parse("states[:].pose.position").unwrap();
        assert_eq!(
            p.steps,
            [
                Step::Field("states".into()),
                Step::Each,
                Step::Field("pose".into()),
                Step::Field("position".into())
            ]
        );
        assert_eq!(p.to_string(), "states[:].pose.position");
        assert_eq!(
            MessagePath::parse("transforms[2].child_frame_id")
                .unwrap()
                .steps[1],
            Step::Index(2)
        );
        let other = MessagePath::parse("/{robot}/velocity.twist.linear").unwrap();
        assert_eq!(other.topic.as_deref(), Some("/{robot}/velocity"));
        assert_eq!(other.to_string(), "/{robot}/velocity.twist.linear");
        for bad in [
            "",
            "/tb3_1/odom.pose",
            "/{robot}/odom",
            "/{robot}/states.s[:].x",
            "a..b",
            "a[",
            "a[x]",
            "a[:].b[:]",
            "states[:]{id==3}",
            "a]",
        ] {
            assert!(MessagePath::parse(bad).is_err(), "{bad:?} parsed");
        }
    }

    #[test]
    fn a_pattern_names_one_segment_as_the_robot() {
        let m = mapping(&[]);
        assert_eq!(m.match_topic("/tb3_1/swarm/peers"), Some("tb3_1"));
        assert_eq!(m.match_topic("/a/b/swarm/peers"), None);
        assert_eq!(m.match_topic("//swarm/peers"), None);
        assert_eq!(m.match_topic("/tb3_1/swarm/peer"), None);
        let typed = TopicMapping {
            type_name: Some("team_msgs/msg/Peers".into()),
            ..mapping(&[])
        };
        assert_eq!(
            typed.matches("/r1/swarm/peers", "team_msgs/Peers"),
            Some("r1")
        );
        assert_eq!(
            typed.matches("/r1/swarm/peers", "team_msgs/msg/Other"),
            None
        );
        assert_eq!(m.robot_name(4).as_deref(), Some("tb3_4"));
    }

    #[test]
    fn validation_names_the_key_at_fault() {
        let good = [
            ("sender", "states[:].id"),
            ("position", "states[:].position"),
            ("velocity", "states[:].velocity"),
        ];
        mapping(&good).validate().unwrap();
        let key = |fields: &[(&str, &str)]| mapping(fields).validate().unwrap_err().key;
        assert_eq!(key(&[("sendr", "id")]), "fields.sendr");
        assert_eq!(
            key(&[("position", "p"), ("velocity", "v")]),
            "fields.sender"
        );
        assert_eq!(
            key(&[("sender", "id"), ("position", "p")]),
            "fields.velocity"
        );
        assert_eq!(
            key(&[("sender", "id"), ("position", "p"), ("twist", "t")]),
            "fields.twist"
        );
        assert_eq!(
            key(&[
                ("sender", "a[:].id"),
                ("position", "b[:].p"),
                ("velocity", "v")
            ]),
            "fields"
        );
        let no_robot = TopicMapping {
            topic: "/swarm/peers".into(),
            ..mapping(&good)
        };
        assert_eq!(no_robot.validate().unwrap_err().key, "topic");
    }
}
