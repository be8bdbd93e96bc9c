//! ros2msg (`.msg`): one field per line, `type name [default]`, constants
//! `type NAME=value`, `#` comments, bounded strings `string<=10`, arrays
//! `T[]`, `T[3]`, `T[<=5]`, nested types `pkg/Type`, `pkg/msg/Type`, `Type`
//! (same package) and bare `Header` (`std_msgs/msg/Header`). A schema holds
//! the top-level type's text, then one section per dependency opened by a line
//! of `=` and `MSG: pkg/Type`.

use super::{
    full_type_name, is_separator, package_of, parse_bound, ArrayKind, BaseType, Constant, DefError,
    Field, FieldType, MsgSpec, Primitive,
};

/// Which `.msg` language a text is in: where ROS 1 and ROS 2 differ.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Dialect {
    Ros2,
    /// `byte` is `int8` and `char` is `uint8`; a `string` constant's value
    /// is the rest of its line, `#` included.
    Ros1,
}

/// Parses a ros2msg schema: `name`'s own text, then `MSG: pkg/Type`
/// sections. Returns every type it defines, `name` first.
pub fn parse_msg_schema(name: &str, text: &str) -> Result<Vec<MsgSpec>, DefError> {
    parse_sections(name, text, Dialect::Ros2)
}

/// A schema of either dialect: the top-level type's lines, then sections.
pub(super) fn parse_sections(
    name: &str,
    text: &str,
    dialect: Dialect,
) -> Result<Vec<MsgSpec>, DefError> {
    let top = full_type_name(name).ok_or_else(|| DefError::BadTypeName { name: name.into() })?;
    let mut specs = Vec::new();
    let mut current = top;
    let mut body: Vec<(usize, &str)> = Vec::new();
    let mut expect_header = false;
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        if is_separator(line) {
            specs.push(parse_msg_lines(&current, &body, dialect)?);
            body.clear();
            expect_header = true;
            continue;
        }
        if expect_header {
            let t = line.trim();
            if t.is_empty() {
                continue;
            }
            let Some(n) = t.strip_prefix("MSG:") else {
                return Err(DefError::BadLine {
                    type_name: current,
                    line: lineno,
                    text: line.into(),
                    why: "a section separator must be followed by `MSG: pkg/Type`",
                });
            };
            current = full_type_name(n).ok_or_else(|| DefError::BadTypeName {
                name: n.trim().into(),
            })?;
            expect_header = false;
            continue;
        }
        body.push((lineno, line));
    }
    if !expect_header {
        specs.push(parse_msg_lines(&current, &body, dialect)?);
    }
    Ok(specs)
}

/// `service_msgs/msg/ServiceEventInfo` (Iron on), which every service event
/// message starts with. (`client_gid` was `char[16]` before Jazzy: the same
/// 16 bytes on the wire.)
const SERVICE_EVENT_INFO: &str = "\
uint8 REQUEST_SENT = 0
uint8 REQUEST_RECEIVED = 1
uint8 RESPONSE_SENT = 2
uint8 RESPONSE_RECEIVED = 3
uint8 event_type
builtin_interfaces/Time stamp
uint8[16] client_gid
int64 sequence_number
";

/// The ros2msg schema of a service event type `pkg/srv/X_Event` when
/// `text` is the `.srv` text of `X` (request, a `---` line, response), as
/// rosbag2 records service events: the event message rosidl generates,
/// `ServiceEventInfo info`, `X_Request[<=1] request`, `X_Response[<=1]
/// response`, with those types as sections. `None` when `name` is no
/// service event type or `text` has no `---` line (or two: an action).
pub(crate) fn service_event_schema(name: &str, text: &str) -> Option<String> {
    let full = full_type_name(name)?;
    let mut parts = full.split('/');
    let (pkg, kind, ty) = (parts.next()?, parts.next()?, parts.next()?);
    let base = ty.strip_suffix("_Event")?;
    if kind != "srv" || base.is_empty() {
        return None;
    }
    // The .srv text, then any `MSG:` sections a writer appended.
    let (own, rest) = match text.lines().position(is_separator) {
        Some(i) => {
            let lines: Vec<&str> = text.lines().collect();
            (lines[..i].join("\n"), lines[i..].join("\n"))
        }
        None => (text.to_owned(), String::new()),
    };
    let mut split = own.split_terminator('\n').collect::<Vec<_>>().into_iter();
    let request: Vec<&str> = split.by_ref().take_while(|l| l.trim() != "---").collect();
    let response: Vec<&str> = split.collect();
    if request.len() == own.split_terminator('\n').count()
        || response.iter().any(|l| l.trim() == "---")
    {
        return None;
    }
    let sep = "=".repeat(80);
    let mut out = format!(
        "service_msgs/msg/ServiceEventInfo info\n\
         {pkg}/srv/{base}_Request[<=1] request\n\
         {pkg}/srv/{base}_Response[<=1] response\n\
         {sep}\nMSG: service_msgs/msg/ServiceEventInfo\n{SERVICE_EVENT_INFO}\
         {sep}\nMSG: {pkg}/srv/{base}_Request\n{}\n\
         {sep}\nMSG: {pkg}/srv/{base}_Response\n{}\n",
        request.join("\n"),
        response.join("\n"),
    );
    if !rest.is_empty() {
        out.push_str(&rest);
        out.push('\n');
    }
    Some(out)
}

/// Parses one `.msg` text of type `name` (no sections).
pub fn parse_msg(name: &str, text: &str) -> Result<MsgSpec, DefError> {
    let full = full_type_name(name).ok_or_else(|| DefError::BadTypeName { name: name.into() })?;
    let lines: Vec<(usize, &str)> = text.lines().enumerate().map(|(i, l)| (i + 1, l)).collect();
    parse_msg_lines(&full, &lines, Dialect::Ros2)
}

/// The byte index of the `#` that starts a comment, outside quotes.
fn comment_start(line: &str) -> Option<usize> {
    let mut quote: Option<u8> = None;
    for (i, b) in line.bytes().enumerate() {
        match (quote, b) {
            (None, b'#') => return Some(i),
            (None, b'"' | b'\'') => quote = Some(b),
            (Some(q), _) if b == q => quote = None,
            _ => {}
        }
    }
    None
}

fn parse_msg_lines(
    name: &str,
    lines: &[(usize, &str)],
    dialect: Dialect,
) -> Result<MsgSpec, DefError> {
    let pkg = package_of(name).to_owned();
    let mut spec = MsgSpec {
        name: name.to_owned(),
        fields: Vec::new(),
        constants: Vec::new(),
    };
    for &(lineno, raw) in lines {
        let bad = |why: &'static str| DefError::BadLine {
            type_name: name.to_owned(),
            line: lineno,
            text: raw.to_owned(),
            why,
        };
        if dialect == Dialect::Ros1 {
            if let Some(c) = ros1_string_constant(raw) {
                spec.constants.push(c);
                continue;
            }
        }
        let code = match comment_start(raw) {
            Some(i) => &raw[..i],
            None => raw,
        };
        let code = code.trim();
        if code.is_empty() {
            continue;
        }
        let (ty_text, rest) = code
            .split_once(|c: char| c.is_whitespace())
            .ok_or_else(|| bad("expected `type name`"))?;
        let rest = rest.trim();
        let ty = parse_msg_type(ty_text, &pkg, dialect).map_err(bad)?;
        // A constant: `TYPE NAME=value` (a `#` inside quotes was kept above).
        if let Some((cname, value)) = rest.split_once('=') {
            let cname = cname.trim();
            if !is_identifier(cname) {
                return Err(bad("bad constant name"));
            }
            if ty.array != ArrayKind::Single {
                return Err(bad("a constant cannot be an array"));
            }
            if matches!(ty.base, BaseType::Message(_)) {
                return Err(bad("a constant must have a primitive type"));
            }
            spec.constants.push(Constant {
                name: cname.to_owned(),
                ty: ty.base,
                value: value.trim().to_owned(),
            });
            continue;
        }
        let (fname, default) = match rest.split_once(|c: char| c.is_whitespace()) {
            Some((n, d)) => (n, Some(d.trim().to_owned())),
            None => (rest, None),
        };
        if !is_identifier(fname) {
            return Err(bad("bad field name"));
        }
        spec.fields.push(Field {
            name: fname.to_owned(),
            ty,
            default,
        });
    }
    Ok(spec)
}

/// A ROS 1 `string NAME=value` line: its value is everything after the
/// `=`, trimmed, comment marks and quotes included (as genmsg reads it).
fn ros1_string_constant(raw: &str) -> Option<Constant> {
    let rest = raw.trim_start().strip_prefix("string")?;
    if !rest.starts_with(|c: char| c.is_whitespace()) {
        return None;
    }
    let (name, value) = rest.split_once('=')?;
    let name = name.trim();
    is_identifier(name).then(|| Constant {
        name: name.to_owned(),
        ty: BaseType::String { bound: None },
        value: value.trim().to_owned(),
    })
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// `float64[<=3]`, `string<=10[]`, `geometry_msgs/Point[2]`, `Header`, ...
fn parse_msg_type(text: &str, pkg: &str, dialect: Dialect) -> Result<FieldType, &'static str> {
    let (base_text, array) = match text.split_once('[') {
        None => (text, ArrayKind::Single),
        Some((base, rest)) => {
            let inner = rest.strip_suffix(']').ok_or("unclosed `[`")?;
            let array = if inner.is_empty() {
                ArrayKind::Unbounded
            } else if let Some(b) = inner.strip_prefix("<=") {
                ArrayKind::Bounded(parse_bound(b)?)
            } else {
                let n = parse_bound(inner)?;
                if n == 0 {
                    return Err("a fixed array must have at least one element");
                }
                ArrayKind::Fixed(n)
            };
            (base, array)
        }
    };
    let base = if let Some(p) = Primitive::from_msg_name(base_text) {
        BaseType::Primitive(match (dialect, p) {
            (Dialect::Ros1, Primitive::Byte) => Primitive::I8,
            (Dialect::Ros1, Primitive::Char) => Primitive::U8,
            _ => p,
        })
    } else if base_text == "string" {
        BaseType::String { bound: None }
    } else if base_text == "wstring" {
        BaseType::WString { bound: None }
    } else if let Some(b) = base_text.strip_prefix("string<=") {
        BaseType::String {
            bound: Some(parse_bound(b)?),
        }
    } else if let Some(b) = base_text.strip_prefix("wstring<=") {
        BaseType::WString {
            bound: Some(parse_bound(b)?),
        }
    } else {
        BaseType::Message(message_ref(base_text, pkg).ok_or("unknown field type")?)
    };
    Ok(FieldType { base, array })
}

/// The full name a field's type refers to, from within package `pkg`.
fn message_ref(text: &str, pkg: &str) -> Option<String> {
    match text {
        "Header" => Some("std_msgs/msg/Header".into()),
        // ROS 1 names rosbags accepts too.
        "time" => Some("builtin_interfaces/msg/Time".into()),
        "duration" => Some("builtin_interfaces/msg/Duration".into()),
        _ if text.contains('/') => full_type_name(text),
        _ if is_identifier(text) && !pkg.is_empty() => Some(format!("{pkg}/msg/{text}")),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::definition::{prim, ty};

    #[test]
    fn msg_fields_constants_defaults_bounds_and_arrays_parse() {
        let text = "\
# a comment line
int32 X=3            # constant
string NAME=\"a # b\"  # the value keeps the quoted hash
float64 w 1          # default
string<=10 label
int32[<=5] small
uint8[] data
float64[3] xyz
geometry_msgs/Point p
Header header
Other same_pkg
bool flag true
char c
byte b
string<=4[<=2] tags
";
        let spec = parse_msg("my_pkg/msg/Thing", text).unwrap();
        assert_eq!(spec.name, "my_pkg/msg/Thing");
        assert_eq!(
            spec.constants,
            [
                Constant {
                    name: "X".into(),
                    ty: prim(Primitive::I32),
                    value: "3".into()
                },
                Constant {
                    name: "NAME".into(),
                    ty: BaseType::String { bound: None },
                    value: "\"a # b\"".into()
                },
            ]
        );
        let fields: Vec<_> = spec
            .fields
            .iter()
            .map(|f| (f.name.as_str(), f.ty.clone(), f.default.as_deref()))
            .collect();
        use ArrayKind::*;
        assert_eq!(
            fields,
            [
                ("w", ty(prim(Primitive::F64), Single), Some("1")),
                (
                    "label",
                    ty(BaseType::String { bound: Some(10) }, Single),
                    None
                ),
                ("small", ty(prim(Primitive::I32), Bounded(5)), None),
                ("data", ty(prim(Primitive::U8), Unbounded), None),
                ("xyz", ty(prim(Primitive::F64), Fixed(3)), None),
                (
                    "p",
                    ty(BaseType::Message("geometry_msgs/msg/Point".into()), Single),
                    None
                ),
                (
                    "header",
                    ty(BaseType::Message("std_msgs/msg/Header".into()), Single),
                    None
                ),
                (
                    "same_pkg",
                    ty(BaseType::Message("my_pkg/msg/Other".into()), Single),
                    None
                ),
                ("flag", ty(prim(Primitive::Bool), Single), Some("true")),
                ("c", ty(prim(Primitive::Char), Single), None),
                ("b", ty(prim(Primitive::Byte), Single), None),
                (
                    "tags",
                    ty(BaseType::String { bound: Some(4) }, Bounded(2)),
                    None
                ),
            ]
        );
    }

    #[test]
    fn msg_schema_sections_each_become_a_type() {
        let text = format!(
            "std_msgs/Header header\nPoint p\n{sep}\nMSG: std_msgs/Header\n\
             builtin_interfaces/Time stamp\nstring frame_id\n{sep}\n\
             MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
            sep = "=".repeat(80)
        );
        let specs = parse_msg_schema("geometry_msgs/PointStamped", &text).unwrap();
        let names: Vec<_> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "geometry_msgs/msg/PointStamped",
                "std_msgs/msg/Header",
                "builtin_interfaces/msg/Time"
            ]
        );
        assert_eq!(
            specs[0].fields[1].ty.base,
            BaseType::Message("geometry_msgs/msg/Point".into())
        );
        assert_eq!(specs[2].fields.len(), 2);
    }

    #[test]
    fn malformed_msg_lines_are_errors_naming_the_line() {
        for (text, line) in [
            ("int32\n", 1),
            ("int32 a\nfloat64[ b\n", 2),
            ("int32 9bad\n", 1),
            ("uint8[0] none\n", 1),
            ("foo/bar/baz/qux x\n", 1),
            ("int32[] X=1\n", 1),
        ] {
            match parse_msg("p/T", text) {
                Err(DefError::BadLine { line: l, .. }) => assert_eq!(l, line, "{text:?}"),
                other => panic!("{text:?}: {other:?}"),
            }
        }
        assert!(matches!(
            parse_msg_schema("p/T", &format!("int32 a\n{}\nint32 b\n", "=".repeat(80))),
            Err(DefError::BadLine { line: 3, .. })
        ));
    }
}
