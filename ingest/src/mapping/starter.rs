//! A starter mapping for a type meshwatch does not read but could: one
//! that holds a position and a velocity (or a pose and a twist), found by
//! the names teams give them. `meshwatch info` prints it to paste into the
//! mission; the user checks each path.

use std::fmt::Write;

use crate::definition::{ArrayKind, Primitive};
use crate::registry::{FieldKind, MsgLayout};

/// How deep a field is looked for (`twist.twist.linear` is three down).
const DEPTH: usize = 4;

/// The names a field of each schema role goes by, best first.
const POSITION: &[&str] = &["position", "pos", "point", "location", "p"];
const VELOCITY: &[&str] = &["velocity", "vel", "linear_velocity", "v"];
const TWIST: &[&str] = &["linear"];
const SENDER: &[&str] = &[
    "sender",
    "sender_id",
    "robot_id",
    "id",
    "robot",
    "source",
    "from",
    "name",
];
const STAMP: &[&str] = &["stamp", "time", "timestamp"];
const NEIGHBORS: &[&str] = &["neighbors", "neighbours", "neighbor_ids", "neighbour_ids"];
const OBSTACLES: &[&str] = &["obstacles"];
const ORIENTATION: &[&str] = &["orientation"];

/// A field found: its path and what it is.
struct Found<'a> {
    path: String,
    kind: &'a FieldKind,
}

/// The first field (breadth first, names in preference order) whose name
/// is in `names` and that `fits`, under `layout`.
fn find<'a>(
    layout: &'a MsgLayout,
    prefix: &str,
    names: &[&str],
    fits: &dyn Fn(&FieldKind, ArrayKind) -> bool,
) -> Option<Found<'a>> {
    let mut level: Vec<(String, &MsgLayout)> = vec![(prefix.to_owned(), layout)];
    for _ in 0..DEPTH {
        for name in names {
            for (at, m) in &level {
                if let Some(f) = m
                    .fields
                    .iter()
                    .find(|f| &*f.name == *name && fits(&f.kind, f.array))
                {
                    return Some(Found {
                        path: join(at, &f.name),
                        kind: &f.kind,
                    });
                }
            }
        }
        level = level
            .iter()
            .flat_map(|(at, m)| {
                m.fields
                    .iter()
                    .filter_map(move |f| match (&f.kind, f.array) {
                        (FieldKind::Message(inner), ArrayKind::Single) => {
                            Some((join(at, &f.name), &**inner))
                        }
                        _ => None,
                    })
            })
            .collect();
    }
    None
}

fn join(at: &str, name: &str) -> String {
    if at.is_empty() || at.ends_with('.') {
        format!("{at}{name}")
    } else {
        format!("{at}.{name}")
    }
}

fn is_vector(kind: &FieldKind, array: ArrayKind) -> bool {
    match (kind, array) {
        (FieldKind::Message(m), ArrayKind::Single) => ["x", "y"]
            .iter()
            .all(|n| m.fields.iter().any(|f| &*f.name == *n)),
        (FieldKind::Primitive(p), ArrayKind::Fixed(2 | 3)) => *p != Primitive::Bool,
        _ => false,
    }
}

fn is_robot(kind: &FieldKind, array: ArrayKind) -> bool {
    array == ArrayKind::Single && is_name_or_id(kind)
}

fn is_name_or_id(kind: &FieldKind) -> bool {
    matches!(kind, FieldKind::String { .. })
        || matches!(kind, FieldKind::Primitive(p) if !matches!(p, Primitive::Bool | Primitive::F32 | Primitive::F64))
}

fn is_time(kind: &FieldKind, array: ArrayKind) -> bool {
    array == ArrayKind::Single
        && matches!(kind, FieldKind::Message(m)
            if m.fields.iter().any(|f| &*f.name == "sec" || &*f.name == "secs"))
}

/// The message whose fields are a robot's state: the message itself, or
/// the elements of an array of messages in it (`states[:]`).
fn state_message(layout: &MsgLayout) -> Option<(String, &MsgLayout)> {
    let holds_state = |m: &MsgLayout| {
        find(m, "", POSITION, &is_vector).is_some()
            && (find(m, "", VELOCITY, &is_vector).is_some()
                || find(m, "", TWIST, &is_vector).is_some())
    };
    if holds_state(layout) {
        return Some((String::new(), layout));
    }
    layout.fields.iter().find_map(|f| match (&f.kind, f.array) {
        (
            FieldKind::Message(m),
            ArrayKind::Unbounded | ArrayKind::Bounded(_) | ArrayKind::Fixed(_),
        ) if holds_state(m) => Some((format!("{}[:].", f.name), &**m)),
        _ => None,
    })
}

/// A `[[topics]]` block that reads `topic` (of `type_name`, `layout`) as
/// received broadcasts (when its state names a sender) or as the robot's
/// own odometry; `None` when the type holds no position and velocity.
pub(crate) fn starter_mapping(topic: &str, type_name: &str, layout: &MsgLayout) -> Option<String> {
    let (prefix, state) = state_message(layout)?;
    let position = find(state, &prefix, POSITION, &is_vector)?;
    let velocity = find(state, &prefix, VELOCITY, &is_vector);
    let twist = velocity
        .is_none()
        .then(|| find(state, &prefix, TWIST, &is_vector))
        .flatten();
    let sender = find(state, &prefix, SENDER, &is_robot);
    let stamp = find(state, &prefix, STAMP, &is_time).or_else(|| find(layout, "", STAMP, &is_time));
    let neighbors = find(state, &prefix, NEIGHBORS, &|k, a| {
        a != ArrayKind::Single && is_name_or_id(k)
    });
    let obstacles = find(state, &prefix, OBSTACLES, &|k, a| {
        a != ArrayKind::Single && is_vector(k, ArrayKind::Single)
    });
    let orientation = twist.as_ref().and_then(|_| {
        find(state, &prefix, ORIENTATION, &|k, a| {
            a == ArrayKind::Single && matches!(k, FieldKind::Message(_))
        })
    });
    let role = if sender.is_some() || !prefix.is_empty() {
        "received"
    } else {
        "odometry"
    };
    let (pattern, robot) = topic_pattern(topic);
    let integer_ids = [&sender, &neighbors]
        .iter()
        .filter_map(|f| f.as_ref())
        .any(|f| matches!(f.kind, FieldKind::Primitive(_)));
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# {topic} ({type_name}): a starter mapping meshwatch guessed from the field names; check each path"
    );
    out.push_str("[[topics]]\n");
    let _ = writeln!(out, "topic = \"{pattern}\"");
    if robot.is_none() {
        out.push_str("# the topic names no robot: write {robot} where a robot's name stands\n");
    }
    let _ = writeln!(out, "role = \"{role}\"");
    let _ = writeln!(out, "type = \"{type_name}\"");
    if integer_ids {
        let ids = robot.map_or("robot{id}".to_owned(), |r| {
            format!("{}{{id}}", r.trim_end_matches(|c: char| c.is_ascii_digit()))
        });
        let _ = writeln!(out, "robot_ids = \"{ids}\"   # how an integer id is named");
    }
    out.push_str("[topics.fields]\n");
    let line = |out: &mut String, key: &str, f: &Option<Found<'_>>| {
        if let Some(f) = f {
            let _ = writeln!(out, "{key} = \"{}\"", f.path);
        }
    };
    if role == "received" {
        line(&mut out, "sender", &sender);
        if sender.is_none() {
            out.push_str("# sender = \"...\"   # required: the broadcasting robot's name or id\n");
        }
    }
    line(&mut out, "position", &Some(position));
    line(&mut out, "velocity", &velocity);
    line(&mut out, "twist", &twist);
    line(&mut out, "orientation", &orientation);
    line(&mut out, "stamp", &stamp);
    if role == "received" {
        line(&mut out, "neighbors", &neighbors);
        line(&mut out, "obstacles", &obstacles);
    }
    Some(out)
}

/// The topic with its first segment as `{robot}`, and that segment, when
/// it is namespaced (`/tb3_1/swarm/peers` -> `/{robot}/swarm/peers`).
fn topic_pattern(topic: &str) -> (String, Option<&str>) {
    let t = topic.strip_prefix('/').unwrap_or(topic);
    match t.split_once('/') {
        Some((robot, rest)) if !robot.is_empty() => (format!("/{{robot}}/{rest}"), Some(robot)),
        _ => (topic.to_owned(), None),
    }
}
