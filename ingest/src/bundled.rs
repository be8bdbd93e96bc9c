//! Bundled ros2msg definitions of every type meshwatch writes, and the full
//! schema text a recording embeds for one of them.
//!
//! A ros2msg schema, as rosbag2 and Foxglove embed it in MCAP and rosbag2
//! `message_definitions`, is the top-level type's own text followed by one
//! section per dependency (depth first, each type once), every section
//! introduced by a line of 80 `=` and a line `MSG: pkg/Type`.
//!
//! This module only holds the texts and walks their field types to find the
//! dependencies; [`crate::definition`] parses them, [`crate::registry`]
//! resolves them.

/// One bundled message definition.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct BundledDef {
    /// Full name, `pkg/msg/Type`.
    pub name: &'static str,
    /// The `.msg` text: one field per line, comments allowed.
    pub text: &'static str,
}

/// The separator line that opens each dependency section of a schema.
pub(crate) const SECTION_SEPARATOR: &str =
    "================================================================================";

const TIME: &str = "\
int32 sec
uint32 nanosec
";

const DURATION: &str = "\
int32 sec
uint32 nanosec
";

const HEADER: &str = "\
# Standard metadata for higher-level stamped data types.
builtin_interfaces/Time stamp
string frame_id
";

const POINT: &str = "\
float64 x
float64 y
float64 z
";

const VECTOR3: &str = "\
float64 x
float64 y
float64 z
";

const QUATERNION: &str = "\
float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

const POSE: &str = "\
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
";

const POSE_WITH_COVARIANCE: &str = "\
geometry_msgs/Pose pose
# Row-major 6x6 covariance of (x, y, z, rotation about X, Y, Z).
float64[36] covariance
";

const TWIST: &str = "\
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
";

const TWIST_WITH_COVARIANCE: &str = "\
geometry_msgs/Twist twist
# Row-major 6x6 covariance of (x, y, z, rotation about X, Y, Z).
float64[36] covariance
";

const TRANSFORM: &str = "\
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
";

const TRANSFORM_STAMPED: &str = "\
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
";

// `/tf` and `/tf_static`: how a log another tool wrote gives a robot's
// odom-to-world transform.
const TF_MESSAGE: &str = "\
geometry_msgs/TransformStamped[] transforms
";

const POSE_STAMPED: &str = "\
std_msgs/Header header
geometry_msgs/Pose pose
";

const ODOMETRY: &str = "\
# Pose in header.frame_id, twist in child_frame_id (REP 105).
std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
";

// The log schema's own type: this text is its definition.
const BROADCAST: &str = "\
# meshwatch_msgs/msg/Broadcast: one vehicle's broadcast as one vehicle received it (eq:spoofed_information)
std_msgs/Header header           # stamp: when the estimate is valid (sender's clock); frame_id: world frame
                                 # (the log time of the record is when it was received)
string sender                    # broadcasting robot, e.g. \"robot4\"
string receiver                  # receiving robot; \"\" when recorded off the air by a ground station
geometry_msgs/Point position     # broadcast position estimate p_hat (z unused)
geometry_msgs/Vector3 velocity   # broadcast velocity estimate v_hat, world frame
geometry_msgs/Point[] obstacles  # obstacle positions the sender observed
string[] neighbors               # the sender's control neighbour set S_j
";

// The log schema's own type: this text is its definition.
const STATUS: &str = "\
# meshwatch_msgs/msg/Status: what one robot decided on board
std_msgs/Header header
string robot
string mode                      # \"primary\" or \"hidden\"
string[] compromised             # its set R_i
geometry_msgs/Point object_estimate   # meaningful when mode == \"hidden\"
";

/// Every bundled definition.
pub(crate) const BUNDLED: &[BundledDef] = &[
    BundledDef {
        name: "builtin_interfaces/msg/Time",
        text: TIME,
    },
    BundledDef {
        name: "builtin_interfaces/msg/Duration",
        text: DURATION,
    },
    BundledDef {
        name: "std_msgs/msg/Header",
        text: HEADER,
    },
    BundledDef {
        name: "geometry_msgs/msg/Point",
        text: POINT,
    },
    BundledDef {
        name: "geometry_msgs/msg/Vector3",
        text: VECTOR3,
    },
    BundledDef {
        name: "geometry_msgs/msg/Quaternion",
        text: QUATERNION,
    },
    BundledDef {
        name: "geometry_msgs/msg/Pose",
        text: POSE,
    },
    BundledDef {
        name: "geometry_msgs/msg/PoseWithCovariance",
        text: POSE_WITH_COVARIANCE,
    },
    BundledDef {
        name: "geometry_msgs/msg/Twist",
        text: TWIST,
    },
    BundledDef {
        name: "geometry_msgs/msg/TwistWithCovariance",
        text: TWIST_WITH_COVARIANCE,
    },
    BundledDef {
        name: "geometry_msgs/msg/Transform",
        text: TRANSFORM,
    },
    BundledDef {
        name: "geometry_msgs/msg/TransformStamped",
        text: TRANSFORM_STAMPED,
    },
    BundledDef {
        name: "tf2_msgs/msg/TFMessage",
        text: TF_MESSAGE,
    },
    BundledDef {
        name: "geometry_msgs/msg/PoseStamped",
        text: POSE_STAMPED,
    },
    BundledDef {
        name: "nav_msgs/msg/Odometry",
        text: ODOMETRY,
    },
    BundledDef {
        name: "meshwatch_msgs/msg/Broadcast",
        text: BROADCAST,
    },
    BundledDef {
        name: "meshwatch_msgs/msg/Status",
        text: STATUS,
    },
];

/// `pkg/Type` or `pkg/msg/Type` as `pkg/msg/Type`; `None` for anything else.
pub(crate) fn normalize_type_name(name: &str) -> Option<String> {
    let mut parts = name.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(pkg), Some(ty), None, None) if !pkg.is_empty() && !ty.is_empty() => {
            Some(format!("{pkg}/msg/{ty}"))
        }
        (Some(pkg), Some("msg"), Some(ty), None) if !pkg.is_empty() && !ty.is_empty() => {
            Some(name.to_owned())
        }
        _ => None,
    }
}

/// `pkg/msg/Type` as `pkg/Type`, the form of a schema's `MSG:` lines.
fn short_name(full: &str) -> String {
    full.replacen("/msg/", "/", 1)
}

/// The bundled definition of `name` (`pkg/Type` or `pkg/msg/Type`).
pub(crate) fn find(name: &str) -> Option<&'static BundledDef> {
    let full = normalize_type_name(name)?;
    BUNDLED.iter().find(|def| def.name == full)
}

/// The message types a definition's fields refer to, in field order, as
/// written (`pkg/Type`); primitive types are left out.
pub(crate) fn field_types(text: &str) -> impl Iterator<Item = &str> {
    text.lines().filter_map(|line| {
        let line = line.split('#').next().unwrap_or("").trim();
        let ty = line.split_whitespace().next()?;
        // A constant (`int32 X=1`) has a primitive type; array suffixes go.
        let ty = ty.split('[').next().unwrap_or(ty);
        ty.contains('/').then_some(ty)
    })
}

/// Why a schema text could not be produced.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SchemaTextError {
    /// No bundled definition of the type or of one it uses.
    #[error("no bundled definition for message type {name:?}")]
    Unknown {
        /// The type.
        name: String,
    },
}

/// The full ros2msg schema of `name`: its text, then every dependency (depth
/// first, each once) as a section opened by `SECTION_SEPARATOR` and
/// `MSG: pkg/Type`.
pub fn schema_text(name: &str) -> Result<String, SchemaTextError> {
    let unknown = |n: &str| SchemaTextError::Unknown { name: n.to_owned() };
    let top = find(name).ok_or_else(|| unknown(name))?;
    let mut out = String::from(top.text);
    let mut seen = vec![top.name];
    let mut stack: Vec<&'static BundledDef> = Vec::new();
    push_deps(top, &mut stack, &seen)?;
    while let Some(def) = stack.pop() {
        if seen.contains(&def.name) {
            continue;
        }
        seen.push(def.name);
        if !out.ends_with('\n') {
            out.push('\n');
        }
        out.push_str(SECTION_SEPARATOR);
        out.push('\n');
        out.push_str("MSG: ");
        out.push_str(&short_name(def.name));
        out.push('\n');
        out.push_str(def.text);
        push_deps(def, &mut stack, &seen)?;
    }
    Ok(out)
}

/// Pushes `def`'s unseen dependencies so that the first field's type pops first.
fn push_deps(
    def: &BundledDef,
    stack: &mut Vec<&'static BundledDef>,
    seen: &[&'static str],
) -> Result<(), SchemaTextError> {
    let mut deps = Vec::new();
    for ty in field_types(def.text) {
        let dep = find(ty).ok_or_else(|| SchemaTextError::Unknown {
            name: ty.to_owned(),
        })?;
        if !seen.contains(&dep.name) {
            deps.push(dep);
        }
    }
    stack.extend(deps.into_iter().rev());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sections(schema: &str) -> Vec<String> {
        schema
            .lines()
            .filter_map(|l| l.strip_prefix("MSG: ").map(str::to_owned))
            .collect()
    }

    #[test]
    fn every_bundled_type_has_a_complete_schema() {
        for def in BUNDLED {
            let text = schema_text(def.name).expect("bundled dependencies are bundled");
            assert!(text.starts_with(def.text), "{}", def.name);
        }
    }

    #[test]
    fn odometry_schema_lists_each_dependency_once_depth_first() {
        let text = schema_text("nav_msgs/msg/Odometry").unwrap();
        assert_eq!(
            sections(&text),
            [
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/PoseWithCovariance",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
                "geometry_msgs/TwistWithCovariance",
                "geometry_msgs/Twist",
                "geometry_msgs/Vector3",
            ]
        );
        let separators = text.lines().filter(|l| *l == SECTION_SEPARATOR).count();
        assert_eq!(separators, 9);
        assert_eq!(SECTION_SEPARATOR.len(), 80);
    }

    #[test]
    fn broadcast_schema_starts_with_design_text_and_holds_point_vector3() {
        let text = schema_text("meshwatch_msgs/Broadcast").unwrap();
        assert!(text.starts_with("# meshwatch_msgs/msg/Broadcast: one vehicle's broadcast"));
        assert!(text.contains("geometry_msgs/Point[] obstacles  # obstacle positions"));
        assert_eq!(
            sections(&text),
            [
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/Point",
                "geometry_msgs/Vector3",
            ]
        );
    }

    #[test]
    fn field_types_skip_primitives_comments_and_array_suffixes() {
        let types: Vec<_> = field_types(BROADCAST).collect();
        assert_eq!(
            types,
            [
                "std_msgs/Header",
                "geometry_msgs/Point",
                "geometry_msgs/Vector3",
                "geometry_msgs/Point",
            ]
        );
    }

    #[test]
    fn type_names_normalize_to_the_msg_form() {
        assert_eq!(
            normalize_type_name("nav_msgs/Odometry").as_deref(),
            Some("nav_msgs/msg/Odometry")
        );
        assert_eq!(
            normalize_type_name("nav_msgs/msg/Odometry").as_deref(),
            Some("nav_msgs/msg/Odometry")
        );
        assert_eq!(normalize_type_name("Odometry"), None);
        assert_eq!(normalize_type_name("a/srv/b/c"), None);
    }

    #[test]
    fn unknown_type_is_an_error_naming_it() {
        assert_eq!(
            schema_text("sensor_msgs/msg/Image"),
            Err(SchemaTextError::Unknown {
                name: "sensor_msgs/msg/Image".into()
            })
        );
    }
}
