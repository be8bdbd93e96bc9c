//! Message definitions, parsed: ros2msg text ([`ros2msg`]) and ros2idl
//! ([`ros2idl`]) as rosbag2 and MCAP embed them, and ros1msg ([`ros1msg`],
//! a ROS 1 bag's `message_definition`, read by the ros2msg parser in its ROS
//! 1 dialect), into [`MsgSpec`]s (one per message type, fields in wire
//! order). This module holds what the parsers produce and share.
//!
//! Sans-io: the parsers take `&str` and return specs or a [`DefError`] naming
//! the line. They do not resolve the types a field refers to; that is
//! [`crate::registry`]'s job.

mod ros1msg;
mod ros2idl;
mod ros2msg;

pub(crate) use ros1msg::ros1_builtins;

pub use ros2idl::parse_idl;
pub(crate) use ros2msg::service_event_schema;
pub use ros2msg::{parse_msg, parse_msg_schema};

use std::fmt;

/// Fixed arrays larger than this are refused at parse time: no message of a
/// robot has one, and a hostile definition must not make the decoder loop.
pub(crate) const MAX_FIXED_ARRAY: usize = 1 << 24;

/// A primitive type of the wire format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Primitive {
    /// `bool`.
    Bool,
    /// `byte` (IDL `octet`).
    Byte,
    /// `char`: one byte, decoded as `u8` (as rosbags does).
    Char,
    /// `int8`.
    I8,
    /// `uint8`.
    U8,
    /// `int16`.
    I16,
    /// `uint16`.
    U16,
    /// `int32`.
    I32,
    /// `uint32`.
    U32,
    /// `int64`.
    I64,
    /// `uint64`.
    U64,
    /// `float32`.
    F32,
    /// `float64`.
    F64,
}

impl Primitive {
    /// Size (and CDR alignment) in bytes.
    pub fn size(self) -> usize {
        match self {
            Primitive::Bool | Primitive::Byte | Primitive::Char | Primitive::I8 | Primitive::U8 => {
                1
            }
            Primitive::I16 | Primitive::U16 => 2,
            Primitive::I32 | Primitive::U32 | Primitive::F32 => 4,
            Primitive::I64 | Primitive::U64 | Primitive::F64 => 8,
        }
    }

    /// The ros2msg name.
    pub fn msg_name(self) -> &'static str {
        match self {
            Primitive::Bool => "bool",
            Primitive::Byte => "byte",
            Primitive::Char => "char",
            Primitive::I8 => "int8",
            Primitive::U8 => "uint8",
            Primitive::I16 => "int16",
            Primitive::U16 => "uint16",
            Primitive::I32 => "int32",
            Primitive::U32 => "uint32",
            Primitive::I64 => "int64",
            Primitive::U64 => "uint64",
            Primitive::F32 => "float32",
            Primitive::F64 => "float64",
        }
    }

    fn from_msg_name(name: &str) -> Option<Self> {
        Some(match name {
            "bool" => Primitive::Bool,
            "byte" => Primitive::Byte,
            "char" => Primitive::Char,
            "int8" => Primitive::I8,
            "uint8" => Primitive::U8,
            "int16" => Primitive::I16,
            "uint16" => Primitive::U16,
            "int32" => Primitive::I32,
            "uint32" => Primitive::U32,
            "int64" => Primitive::I64,
            "uint64" => Primitive::U64,
            "float32" => Primitive::F32,
            "float64" => Primitive::F64,
            _ => return None,
        })
    }
}

/// What one element of a field is.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum BaseType {
    /// A primitive type.
    Primitive(Primitive),
    /// `string` or `string<=N`.
    String {
        /// The bound `N`, when there is one.
        bound: Option<usize>,
    },
    /// `wstring` or `wstring<=N`.
    WString {
        /// The bound `N`, when there is one.
        bound: Option<usize>,
    },
    /// A nested message, by full name `pkg/msg/Type`.
    Message(String),
}

/// Whether a field is one element or an array of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ArrayKind {
    /// One element.
    Single,
    /// `T[N]`: exactly `N`, no length on the wire.
    Fixed(usize),
    /// `T[<=N]`: a sequence of at most `N`.
    Bounded(usize),
    /// `T[]`: a sequence.
    Unbounded,
}

/// A field's type.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct FieldType {
    /// One element's type.
    pub base: BaseType,
    /// One element, or an array of them.
    pub array: ArrayKind,
}

/// One field, in wire order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    /// The field's name.
    pub name: String,
    /// Its type.
    pub ty: FieldType,
    /// The default value as written (ros2msg `float64 w 1`, IDL `@default`).
    pub default: Option<String>,
}

/// A constant of a message (`int32 X=3`); not on the wire.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Constant {
    /// The constant's name.
    pub name: String,
    /// Its type.
    pub ty: BaseType,
    /// Its value as written.
    pub value: String,
}

/// One message type, parsed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MsgSpec {
    /// Full name, `pkg/msg/Type`.
    pub name: String,
    /// The fields, in wire order.
    pub fields: Vec<Field>,
    /// The constants (not on the wire).
    pub constants: Vec<Constant>,
}

/// Why a definition could not be parsed or resolved.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DefError {
    /// A ros2msg line that does not parse.
    #[error("{type_name}, line {line}: {why}: {text:?}")]
    BadLine {
        /// The type being parsed.
        type_name: String,
        /// The line, from 1.
        line: usize,
        /// The line as written.
        text: String,
        /// What is wrong.
        why: &'static str,
    },
    /// ros2idl text that does not parse.
    #[error("ros2idl, line {line}: {why} (at {near:?})")]
    BadIdl {
        /// The line, from 1.
        line: usize,
        /// The text where it failed.
        near: String,
        /// What is wrong.
        why: String,
    },
    /// Not a message type name.
    #[error("{name:?} is not a message type name (expected pkg/Type or pkg/msg/Type)")]
    BadTypeName {
        /// The name as written.
        name: String,
    },
    /// A type no definition is known for.
    #[error("no definition for message type {name} (needed by {needed_by})")]
    Unknown {
        /// The type.
        name: String,
        /// The type whose field refers to it.
        needed_by: String,
    },
    /// A type that contains itself.
    #[error("message type {chain} refers to itself")]
    Recursive {
        /// The chain of types back to itself.
        chain: String,
    },
    /// Nesting past `MAX_DEPTH`.
    #[error("message type {name} nests deeper than {max} levels")]
    TooDeep {
        /// The type.
        name: String,
        /// The bound on nesting.
        max: usize,
    },
    /// A schema encoding other than ros2msg, ros2idl and ros1msg.
    #[error("message definition encoding {encoding:?} is not supported (ros2msg, ros2idl and ros1msg are)")]
    UnsupportedEncoding {
        /// The encoding the recording names.
        encoding: String,
    },
    /// A `.msg` file or directory could not be read.
    #[error("{path}: {why}")]
    Io {
        /// The file or directory.
        path: String,
        /// What the file system said.
        why: String,
    },
}

/// `pkg/Type` as `pkg/msg/Type`; `pkg/msg/Type`, `pkg/srv/Type`,
/// `pkg/action/Type` as they are. `None` for anything else.
pub(crate) fn full_type_name(name: &str) -> Option<String> {
    let name = name.trim();
    let parts: Vec<&str> = name.split('/').collect();
    let ok = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    match parts.as_slice() {
        [pkg, ty] if ok(pkg) && ok(ty) => Some(format!("{pkg}/msg/{ty}")),
        [pkg, kind, ty] if ok(pkg) && ok(kind) && ok(ty) => Some(name.to_owned()),
        _ => None,
    }
}

fn package_of(full: &str) -> &str {
    full.split('/').next().unwrap_or("")
}

/// How deep message types may nest, one inside another: the registry's
/// bound when it resolves a type, and the ros2idl parser's on nested
/// `module`s and `sequence<`s, so that no text can overflow a stack.
pub(crate) const MAX_DEPTH: usize = 32;

/// Whether `line` separates the sections of a concatenated schema.
fn is_separator(line: &str) -> bool {
    let t = line.trim();
    t.len() >= 3 && t.bytes().all(|b| b == b'=')
}

fn parse_bound(text: &str) -> Result<usize, &'static str> {
    let n: usize = text
        .trim()
        .parse()
        .map_err(|_| "bad array or string bound")?;
    if n > MAX_FIXED_ARRAY {
        return Err("array or string bound too large");
    }
    Ok(n)
}

/// Parses a schema in `encoding` (`ros2msg`, `ros2idl`, or `ros1msg`, a
/// ROS 1 bag's `message_definition`); `name` is the top-level type (a
/// ros2msg or ros1msg text does not name it).
pub fn parse_schema(name: &str, encoding: &str, text: &str) -> Result<Vec<MsgSpec>, DefError> {
    match encoding {
        "ros2msg" | "" => parse_msg_schema(name, text),
        "ros2idl" => parse_idl(text),
        "ros1msg" => ros1msg::parse_ros1msg_schema(name, text),
        other => Err(DefError::UnsupportedEncoding {
            encoding: other.to_owned(),
        }),
    }
}

impl fmt::Display for FieldType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.base {
            BaseType::Primitive(p) => f.write_str(p.msg_name())?,
            BaseType::String { bound: None } => f.write_str("string")?,
            BaseType::String { bound: Some(n) } => write!(f, "string<={n}")?,
            BaseType::WString { bound: None } => f.write_str("wstring")?,
            BaseType::WString { bound: Some(n) } => write!(f, "wstring<={n}")?,
            BaseType::Message(m) => f.write_str(m)?,
        }
        match self.array {
            ArrayKind::Single => Ok(()),
            ArrayKind::Fixed(n) => write!(f, "[{n}]"),
            ArrayKind::Bounded(n) => write!(f, "[<={n}]"),
            ArrayKind::Unbounded => f.write_str("[]"),
        }
    }
}

/// A field type, for the parsers' tests.
#[cfg(test)]
fn ty(base: BaseType, array: ArrayKind) -> FieldType {
    FieldType { base, array }
}

/// A primitive base type, for the parsers' tests.
#[cfg(test)]
fn prim(p: Primitive) -> BaseType {
    BaseType::Primitive(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_take_the_msg_form() {
        assert_eq!(full_type_name("a/B").as_deref(), Some("a/msg/B"));
        assert_eq!(full_type_name("a/msg/B").as_deref(), Some("a/msg/B"));
        assert_eq!(
            full_type_name("a/action/B_Goal").as_deref(),
            Some("a/action/B_Goal")
        );
        assert_eq!(full_type_name("B"), None);
        assert_eq!(full_type_name("a//B"), None);
        assert_eq!(full_type_name("a/b/c/d"), None);
    }
}
