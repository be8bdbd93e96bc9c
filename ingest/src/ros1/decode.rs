//! ROS 1 serialization, decoded into [`Value`] trees from a [`MsgLayout`]
//! (resolved from a `ros1msg` definition by the registry). Sans-io: bytes
//! in, a value or a [`CdrError`] naming the field path out.
//!
//! The wire form: little-endian, nothing aligned, no header; a string is a
//! `u32` byte count and the bytes (no NUL); a variable-length array a `u32`
//! element count and the elements; a fixed-length array its elements
//! alone; `time` and `duration` two 32-bit words (seconds, nanoseconds),
//! unsigned and signed, named `sec` and `nanosec` as ROS 2 names them (see
//! [`crate::definition`]'s ros1msg). A `bool` is one byte, any non-zero
//! value true. The message fills its payload exactly: a byte left over means
//! the definition does not match.
//!
//! The same bounds as the CDR decoder ([`crate::dynamic`]): every count is
//! checked against what remains (times the element's least size) before
//! anything is allocated, and the tree may take at most [`decoded_budget`](crate::decoded_budget)
//! bytes. Offsets in errors count from the start of the payload.

use std::sync::Arc;

use crate::cdr::CdrError;
use crate::definition::{ArrayKind, Primitive};
use crate::dynamic::{Budget, Value};
use crate::registry::{FieldKind, LayoutField, MsgLayout};

/// Decodes one ROS 1 serialized message of `layout`.
pub fn decode_ros1_value(layout: &MsgLayout, data: &[u8]) -> Result<Value, CdrError> {
    let mut r = Wire { buf: data, pos: 0 };
    let mut budget = Budget::for_payload(data.len());
    let value = read_struct(&mut r, layout, &mut budget)?;
    if r.remaining() > 0 {
        return Err(CdrError::TrailingBytes {
            offset: r.pos,
            remaining: r.remaining(),
        });
    }
    Ok(value)
}

/// Little-endian reads with no alignment.
struct Wire<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Wire<'a> {
    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CdrError> {
        if n > self.remaining() {
            return Err(CdrError::UnexpectedEnd {
                field: "".into(),
                offset: self.pos,
                needed: n,
                remaining: self.remaining(),
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        Ok(self.take(N)?.try_into().expect("take gave N bytes"))
    }

    fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    /// A `u32` count of items of at least `min_size` bytes each, checked
    /// against what remains.
    fn count(&mut self, min_size: usize) -> Result<usize, CdrError> {
        let at = self.pos;
        let n = self.u32()?;
        let needed = u64::from(n).saturating_mul(min_size as u64);
        if needed > self.remaining() as u64 {
            return Err(CdrError::LengthTooLarge {
                field: "".into(),
                offset: at,
                len: u64::from(n),
                remaining: self.remaining(),
            });
        }
        Ok(n as usize)
    }
}

fn read_struct(
    r: &mut Wire<'_>,
    layout: &MsgLayout,
    budget: &mut Budget,
) -> Result<Value, CdrError> {
    budget.take::<(Arc<str>, Value)>(r.pos, layout.fields.len())?;
    let mut fields = Vec::with_capacity(layout.fields.len());
    for field in &layout.fields {
        let v = read_field(r, field, budget).map_err(|e| e.within(&field.name))?;
        fields.push((field.name.clone(), v));
    }
    Ok(Value::Struct(fields))
}

fn read_field(
    r: &mut Wire<'_>,
    field: &LayoutField,
    budget: &mut Budget,
) -> Result<Value, CdrError> {
    let n = match field.array {
        ArrayKind::Single => return read_element(r, &field.kind, budget),
        ArrayKind::Fixed(n) => {
            let needed = (n as u64).saturating_mul(field.element_min_size() as u64);
            if needed > r.remaining() as u64 {
                return Err(CdrError::UnexpectedEnd {
                    field: "".into(),
                    offset: r.pos,
                    needed: usize::try_from(needed).unwrap_or(usize::MAX),
                    remaining: r.remaining(),
                });
            }
            n
        }
        // ROS 1 has no bounded arrays; a ros2msg-style bound is read as a
        // variable-length array, not enforced.
        ArrayKind::Bounded(_) | ArrayKind::Unbounded => r.count(field.element_min_size())?,
    };
    if let FieldKind::Primitive(Primitive::U8 | Primitive::Byte | Primitive::Char) = field.kind {
        budget.take::<u8>(r.pos, n)?;
        return Ok(Value::Bytes(r.take(n)?.to_vec()));
    }
    budget.take::<Value>(r.pos, n)?;
    let mut items = Vec::with_capacity(n);
    for i in 0..n {
        items.push(read_element(r, &field.kind, budget).map_err(|e| e.within(&format!("[{i}]")))?);
    }
    Ok(Value::Array(items))
}

fn read_element(
    r: &mut Wire<'_>,
    kind: &FieldKind,
    budget: &mut Budget,
) -> Result<Value, CdrError> {
    Ok(match kind {
        FieldKind::Primitive(p) => read_primitive(r, *p)?,
        FieldKind::String { .. } => {
            let at = r.pos;
            let n = r.count(1)?;
            budget.take::<u8>(r.pos, n)?;
            let bytes = r.take(n)?;
            let s = std::str::from_utf8(bytes).map_err(|_| CdrError::InvalidUtf8 {
                field: "".into(),
                offset: at,
            })?;
            Value::String(s.to_owned())
        }
        FieldKind::WString { .. } => {
            return Err(CdrError::Unsupported {
                field: "".into(),
                offset: r.pos,
                what: "wstring (no ROS 1 type)",
            })
        }
        FieldKind::Message(m) => read_struct(r, m, budget)?,
    })
}

fn read_primitive(r: &mut Wire<'_>, p: Primitive) -> Result<Value, CdrError> {
    Ok(match p {
        Primitive::Bool => Value::Bool(r.array::<1>()?[0] != 0),
        Primitive::Byte | Primitive::Char | Primitive::U8 => Value::U8(r.array::<1>()?[0]),
        Primitive::I8 => Value::I8(i8::from_le_bytes(r.array()?)),
        Primitive::I16 => Value::I16(i16::from_le_bytes(r.array()?)),
        Primitive::U16 => Value::U16(u16::from_le_bytes(r.array()?)),
        Primitive::I32 => Value::I32(i32::from_le_bytes(r.array()?)),
        Primitive::U32 => Value::U32(u32::from_le_bytes(r.array()?)),
        Primitive::I64 => Value::I64(i64::from_le_bytes(r.array()?)),
        Primitive::U64 => Value::U64(u64::from_le_bytes(r.array()?)),
        Primitive::F32 => Value::F32(f32::from_le_bytes(r.array()?)),
        Primitive::F64 => Value::F64(f64::from_le_bytes(r.array()?)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry::MsgRegistry;

    fn layout(name: &str, text: &str) -> Arc<MsgLayout> {
        MsgRegistry::bundled()
            .resolve_schema(name, "ros1msg", text.as_bytes())
            .unwrap()
            .0
    }

    /// A section defining ROS 1's `std_msgs/Empty` (no fields).
    const EMPTY: &str =
        "================================================================================\n\
                         MSG: std_msgs/Empty\n";

    /// Serializes in ROS 1's form, for the tests.
    #[derive(Default)]
    struct W(Vec<u8>);

    impl W {
        fn u32(&mut self, v: u32) -> &mut Self {
            self.0.extend_from_slice(&v.to_le_bytes());
            self
        }
        fn f64(&mut self, v: f64) -> &mut Self {
            self.0.extend_from_slice(&v.to_le_bytes());
            self
        }
        fn str(&mut self, s: &str) -> &mut Self {
            self.u32(s.len() as u32);
            self.0.extend_from_slice(s.as_bytes());
            self
        }
        fn bytes(&mut self, b: &[u8]) -> &mut Self {
            self.0.extend_from_slice(b);
            self
        }
    }

    /// ROS 1's nav_msgs/Odometry definition, as `gendeps --cat` lays it
    /// out (comments left out).
    fn odometry_definition() -> String {
        let sep = "=".repeat(80);
        format!(
            "Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
             geometry_msgs/TwistWithCovariance twist\n\
             {sep}\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n\
             {sep}\nMSG: geometry_msgs/PoseWithCovariance\nPose pose\nfloat64[36] covariance\n\
             {sep}\nMSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n\
             {sep}\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n\
             {sep}\nMSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n\
             {sep}\nMSG: geometry_msgs/TwistWithCovariance\nTwist twist\nfloat64[36] covariance\n\
             {sep}\nMSG: geometry_msgs/Twist\nVector3  linear\nVector3  angular\n\
             {sep}\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
        )
    }

    fn odometry_payload() -> Vec<u8> {
        let mut w = W::default();
        w.u32(7)
            .u32(1_700_000_000)
            .u32(250)
            .str("odom")
            .str("base_link");
        for i in 0..7 {
            w.f64(f64::from(i) * 0.5);
        }
        for i in 0..36 {
            w.f64(f64::from(i));
        }
        for i in 0..6 {
            w.f64(-f64::from(i));
        }
        for i in 0..36 {
            w.f64(f64::from(i) / 2.0);
        }
        w.0
    }

    #[test]
    fn a_ros1_odometry_decodes_with_seq_and_ros2_named_stamps() {
        let l = layout("nav_msgs/Odometry", &odometry_definition());
        let v = decode_ros1_value(&l, &odometry_payload()).unwrap();
        assert_eq!(v.path("header.seq"), Some(&Value::U32(7)));
        assert_eq!(v.path("header.stamp.sec"), Some(&Value::U32(1_700_000_000)));
        assert_eq!(v.path("header.stamp.nanosec"), Some(&Value::U32(250)));
        assert_eq!(
            v.path("header.frame_id").and_then(Value::as_str),
            Some("odom")
        );
        assert_eq!(v.path("pose.pose.orientation.w"), Some(&Value::F64(3.0)));
        let Some(Value::Array(cov)) = v.path("twist.covariance") else {
            panic!("covariance is an array")
        };
        assert_eq!(cov[35], Value::F64(17.5));
    }

    #[test]
    fn a_definition_that_leaves_header_out_still_gets_the_ros1_header() {
        // No `MSG: std_msgs/Header` section: ROS 1's Header, not the ROS 2
        // one bundled, and `time` is the ROS 1 builtin.
        let l = layout("p/T", "Header h\ntime t\nduration d\n");
        let mut w = W::default();
        w.u32(1).u32(2).u32(3).str("f").u32(u32::MAX).u32(5);
        w.bytes(&(-2i32).to_le_bytes()).u32(6);
        let v = decode_ros1_value(&l, &w.0).unwrap();
        assert_eq!(v.path("h.seq"), Some(&Value::U32(1)));
        assert_eq!(v.path("h.stamp.sec"), Some(&Value::U32(2)));
        // Unsigned, as ROS 1 has it: past 2038 too.
        assert_eq!(v.path("t.sec"), Some(&Value::U32(u32::MAX)));
        assert_eq!(v.path("d.sec"), Some(&Value::I32(-2)));
        assert_eq!(v.path("d.nanosec"), Some(&Value::I32(6)));
        // Bundled ROS 2 types stand in only for types a definition leaves
        // out, over ROS 1's Header: a ROS 1 Odometry with no definition.
        let l = layout("nav_msgs/Odometry", "");
        let v = decode_ros1_value(&l, &odometry_payload()).unwrap();
        assert_eq!(v.path("header.seq"), Some(&Value::U32(7)));
    }

    #[test]
    fn strings_have_no_nul_arrays_counts_and_byte_char_bool_their_ros1_meaning() {
        let l = layout(
            "p/A",
            &format!(
                "string s\nuint8[] raw\nchar[2] cc\nbyte b\nbool t\nint16[] xs\n\
                 string[2] pair\nstd_msgs/Empty e\nint64 last\n{EMPTY}"
            ),
        );
        let mut w = W::default();
        w.str("héllo").u32(3).bytes(&[1, 2, 3]).bytes(b"ok");
        w.bytes(&[0xff, 2]).u32(2).bytes(&[1, 0, 0xfe, 0xff]);
        w.str("a").str("");
        w.bytes(&(-9i64).to_le_bytes());
        let v = decode_ros1_value(&l, &w.0).unwrap();
        assert_eq!(v.field("s").and_then(Value::as_str), Some("héllo"));
        assert_eq!(v.field("raw"), Some(&Value::Bytes(vec![1, 2, 3])));
        assert_eq!(v.field("cc"), Some(&Value::Bytes(b"ok".to_vec())));
        assert_eq!(v.field("b"), Some(&Value::I8(-1)));
        assert_eq!(v.field("t"), Some(&Value::Bool(true)));
        assert_eq!(
            v.field("xs"),
            Some(&Value::Array(vec![Value::I16(1), Value::I16(-2)]))
        );
        assert_eq!(
            serde_json::to_value(v.field("pair").unwrap()).unwrap(),
            serde_json::json!(["a", ""])
        );
        // An empty message takes no byte.
        assert_eq!(v.field("e"), Some(&Value::Struct(vec![])));
        assert_eq!(v.field("last"), Some(&Value::I64(-9)));
    }

    #[test]
    fn an_empty_definition_is_an_empty_message_of_no_bytes() {
        let l = layout("std_msgs/Empty", "");
        assert_eq!(decode_ros1_value(&l, &[]), Ok(Value::Struct(vec![])));
        assert!(matches!(
            decode_ros1_value(&l, &[0]),
            Err(CdrError::TrailingBytes { remaining: 1, .. })
        ));
    }

    #[test]
    fn every_truncation_and_any_trailing_byte_is_an_error() {
        let l = layout("nav_msgs/Odometry", &odometry_definition());
        let mut buf = odometry_payload();
        for cut in 0..buf.len() {
            assert!(decode_ros1_value(&l, &buf[..cut]).is_err(), "cut at {cut}");
        }
        let err = decode_ros1_value(&l, &buf[..buf.len() - 4]).unwrap_err();
        assert_eq!(err.field(), "twist.covariance", "{err}");
        let err = decode_ros1_value(&l, &buf[..14]).unwrap_err();
        assert_eq!(err.field(), "header.frame_id", "{err}");
        buf.push(0);
        assert!(matches!(
            decode_ros1_value(&l, &buf),
            Err(CdrError::TrailingBytes { remaining: 1, .. })
        ));
    }

    #[test]
    fn huge_counts_and_lengths_are_refused_before_allocating() {
        let l = layout("p/Q", "geometry_msgs/Point[] pts\nstring s\n");
        let mut w = W::default();
        w.u32(u32::MAX).bytes(&[0; 48]);
        let err = decode_ros1_value(&l, &w.0).unwrap_err();
        assert!(matches!(err, CdrError::LengthTooLarge { .. }), "{err}");
        assert_eq!(err.field(), "pts");
        let mut w = W::default();
        w.u32(0).u32(0xFFFF_FFF0);
        let err = decode_ros1_value(&l, &w.0).unwrap_err();
        assert!(matches!(err, CdrError::LengthTooLarge { .. }), "{err}");
        assert_eq!(err.field(), "s");
        let mut w = W::default();
        w.u32(0).u32(2).bytes(&[0xff, 0xfe]);
        let err = decode_ros1_value(&l, &w.0).unwrap_err();
        assert!(matches!(err, CdrError::InvalidUtf8 { .. }), "{err}");
    }

    #[test]
    fn a_tree_much_larger_than_its_payload_is_an_error() {
        // Empty messages take no byte: a count alone would make a tree of
        // any size if the budget did not bound it.
        let l = layout("p/E", &format!("std_msgs/Empty[] many\n{EMPTY}"));
        let mut w = W::default();
        w.u32(50_000_000);
        let err = decode_ros1_value(&l, &w.0).unwrap_err();
        assert!(matches!(err, CdrError::TooLarge { .. }), "{err}");
        assert_eq!(err.field(), "many");
        let mut w = W::default();
        w.u32(3);
        let v = decode_ros1_value(&l, &w.0).unwrap();
        assert_eq!(
            v.field("many"),
            Some(&Value::Array(vec![Value::Struct(vec![]); 3]))
        );
    }
}
