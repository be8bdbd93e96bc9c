//! ros1msg: the `message_definition` a ROS 1 bag stores with each
//! connection. It is the type's `.msg` text, then each type it depends on
//! after a line of `=` and `MSG: pkg/Type`: the layout ros2msg schemas took
//! over, so the ros2msg parser reads it in its ROS 1 dialect.
//!
//! Where ROS 1 differs: `byte` is `int8` and `char` is `uint8`; `time` and
//! `duration` are built in (two 32-bit words each), and are named
//! `builtin_interfaces/msg/Time` and `Duration` here so that ROS 1 and ROS 2
//! stamps decode alike (`sec`, `nanosec`); a bare `Header` is ROS 1's
//! `std_msgs/Header`, which starts with `uint32 seq`. [`ros1_builtins`]
//! gives those three types, which the registry lays under every ROS 1
//! definition so that the ROS 2 ones it bundles never stand in for them.

use super::ros2msg::{parse_sections, Dialect};
use super::{parse_msg, DefError, MsgSpec};

/// Parses a ROS 1 `message_definition` of type `name` (`pkg/Type` or
/// `pkg/msg/Type`). Returns every type it defines, `name` first.
pub(crate) fn parse_ros1msg_schema(name: &str, text: &str) -> Result<Vec<MsgSpec>, DefError> {
    parse_sections(name, text, Dialect::Ros1)
}

/// ROS 1's `std_msgs/Header`, with the `seq` ROS 2 dropped.
const ROS1_HEADER: &str = "uint32 seq\nbuiltin_interfaces/Time stamp\nstring frame_id\n";

/// ROS 1 `time` is an unsigned `secs` and `nsecs`: decoded as such, under
/// ROS 2's names `sec` and `nanosec` so that one reading of a time serves
/// both (a stamp after January 2038 stays positive).
const ROS1_TIME: &str = "uint32 sec\nuint32 nanosec\n";

/// ROS 1 `duration` is a signed `secs` and `nsecs`, under ROS 2's names.
const ROS1_DURATION: &str = "int32 sec\nint32 nanosec\n";

/// The types a ROS 1 definition takes for granted: `std_msgs/msg/Header`
/// (with `seq`), and the `time` and `duration` builtins as
/// `builtin_interfaces/msg/Time` and `Duration`.
pub(crate) fn ros1_builtins() -> Vec<MsgSpec> {
    [
        ("std_msgs/msg/Header", ROS1_HEADER),
        ("builtin_interfaces/msg/Time", ROS1_TIME),
        ("builtin_interfaces/msg/Duration", ROS1_DURATION),
    ]
    .into_iter()
    .map(|(name, text)| parse_msg(name, text).expect("the ROS 1 builtins parse (tested)"))
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::definition::{prim, ty, ArrayKind, BaseType, Primitive};

    #[test]
    fn a_ros1_definition_with_its_dependencies_parses_in_the_ros1_dialect() {
        let sep = "=".repeat(80);
        let text = format!(
            "Header header\nbyte b\nchar c\ntime t\nduration[2] d\nuint8[] data\n\
             string NOTE=a # not a comment \"x\n\
             {sep}\nMSG: std_msgs/Header\n# Standard metadata\nuint32 seq\ntime stamp\n\
             string frame_id\n"
        );
        let specs = parse_ros1msg_schema("my_pkg/Thing", &text).unwrap();
        let names: Vec<_> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["my_pkg/msg/Thing", "std_msgs/msg/Header"]);
        let fields: Vec<_> = specs[0]
            .fields
            .iter()
            .map(|f| (f.name.as_str(), f.ty.clone()))
            .collect();
        let msg = |n: &str| BaseType::Message(n.into());
        assert_eq!(
            fields,
            [
                ("header", ty(msg("std_msgs/msg/Header"), ArrayKind::Single)),
                ("b", ty(prim(Primitive::I8), ArrayKind::Single)),
                ("c", ty(prim(Primitive::U8), ArrayKind::Single)),
                (
                    "t",
                    ty(msg("builtin_interfaces/msg/Time"), ArrayKind::Single)
                ),
                (
                    "d",
                    ty(msg("builtin_interfaces/msg/Duration"), ArrayKind::Fixed(2))
                ),
                ("data", ty(prim(Primitive::U8), ArrayKind::Unbounded)),
            ]
        );
        assert_eq!(specs[0].constants[0].name, "NOTE");
        assert_eq!(specs[0].constants[0].value, "a # not a comment \"x");
        assert_eq!(specs[1].fields[0].name, "seq");
    }

    #[test]
    fn the_ros1_builtins_parse() {
        let b = ros1_builtins();
        assert_eq!(b.len(), 3);
        let header: Vec<_> = b[0].fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(header, ["seq", "stamp", "frame_id"]);
        // time's seconds are unsigned, duration's signed, as ROS 1 has them.
        assert_eq!(
            b[1].fields[0].ty,
            ty(prim(Primitive::U32), ArrayKind::Single)
        );
        assert_eq!(
            b[2].fields[0].ty,
            ty(prim(Primitive::I32), ArrayKind::Single)
        );
    }

    #[test]
    fn ros2msg_keeps_byte_and_char_as_they_are() {
        let spec = parse_msg("p/T", "byte b\nchar c\n").unwrap();
        assert_eq!(spec.fields[0].ty.base, prim(Primitive::Byte));
        assert_eq!(spec.fields[1].ty.base, prim(Primitive::Char));
    }
}
