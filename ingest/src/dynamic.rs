//! Dynamic CDR decoding: any message, given its [`MsgLayout`], as a
//! [`Value`] tree. Sans-io: bytes in, a value or a [`CdrError`] naming the
//! field path (`pose.covariance[35]`) out.
//!
//! The log schema's four types take the typed fast path of
//! [`crate::message`]; this decoder is for the rest, on request.
//!
//! Every length is checked against what remains before anything is
//! allocated; a sequence of `n` elements needs `n` times the element's least
//! wire size. XCDR1 (LE and BE) aligns 8-byte primitives to 8, XCDR2 plain
//! to 4 (see [`crate::cdr`]). At most 3 bytes may follow the message.
//!
//! The tree a payload decodes to is bounded by the payload: a field of one
//! byte is a [`Value`] of 32, and nested one-field messages add a field
//! entry each, so a hostile definition could make a few kilobytes a tree
//! of gigabytes. Decoding stops with [`CdrError::TooLarge`] once the tree
//! would take more than [`decoded_budget`] bytes.

use std::sync::Arc;

use serde::ser::{SerializeMap, SerializeSeq};

use crate::cdr::{CdrError, CdrReader};
use crate::definition::{ArrayKind, Primitive};
use crate::registry::{FieldKind, LayoutField, MsgLayout};

/// A decoded message or field.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// `bool`.
    Bool(bool),
    /// `int8`.
    I8(i8),
    /// `uint8`, `byte` and `char`.
    U8(u8),
    /// `int16`.
    I16(i16),
    /// `uint16`.
    U16(u16),
    /// `int32`.
    I32(i32),
    /// `uint32`.
    U32(u32),
    /// `int64`.
    I64(i64),
    /// `uint64`.
    U64(u64),
    /// `float32`.
    F32(f32),
    /// `float64`.
    F64(f64),
    /// `string` and `wstring`.
    String(String),
    /// An array or sequence of `uint8`, `byte` or `char`, kept as bytes.
    Bytes(Vec<u8>),
    /// Any other array or sequence.
    Array(Vec<Value>),
    /// A message: its fields in definition order.
    Struct(Vec<(Arc<str>, Value)>),
}

impl Value {
    /// The field `name` of a struct.
    pub fn field(&self, name: &str) -> Option<&Value> {
        match self {
            Value::Struct(fields) => fields.iter().find(|(n, _)| &**n == name).map(|(_, v)| v),
            _ => None,
        }
    }

    /// Follows a dotted path of field names (`header.stamp.sec`).
    pub fn path(&self, path: &str) -> Option<&Value> {
        path.split('.').try_fold(self, |v, name| v.field(name))
    }

    /// The text of a string.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }
}

/// As JSON: structs as objects, arrays (and bytes) as lists, as rosbags'
/// messages print.
impl serde::Serialize for Value {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Value::Bool(v) => s.serialize_bool(*v),
            Value::I8(v) => s.serialize_i8(*v),
            Value::U8(v) => s.serialize_u8(*v),
            Value::I16(v) => s.serialize_i16(*v),
            Value::U16(v) => s.serialize_u16(*v),
            Value::I32(v) => s.serialize_i32(*v),
            Value::U32(v) => s.serialize_u32(*v),
            Value::I64(v) => s.serialize_i64(*v),
            Value::U64(v) => s.serialize_u64(*v),
            Value::F32(v) => s.serialize_f32(*v),
            Value::F64(v) => s.serialize_f64(*v),
            Value::String(v) => s.serialize_str(v),
            Value::Bytes(v) => {
                let mut seq = s.serialize_seq(Some(v.len()))?;
                for b in v {
                    seq.serialize_element(b)?;
                }
                seq.end()
            }
            Value::Array(v) => {
                let mut seq = s.serialize_seq(Some(v.len()))?;
                for x in v {
                    seq.serialize_element(x)?;
                }
                seq.end()
            }
            Value::Struct(fields) => {
                let mut map = s.serialize_map(Some(fields.len()))?;
                for (k, v) in fields {
                    map.serialize_entry(&**k, v)?;
                }
                map.end()
            }
        }
    }
}

/// How many times its payload's size a decoded tree may take.
pub(crate) const AMPLIFICATION: usize = 128;

/// The most heap bytes the [`Value`] tree of a payload of `len` bytes may
/// take: `AMPLIFICATION` times `len`, and 64 KiB more for small payloads.
/// (A `bool[]` takes 32 times its bytes, an array of one-`bool` messages
/// 80 times.)
pub fn decoded_budget(len: usize) -> usize {
    len.saturating_mul(AMPLIFICATION).saturating_add(64 << 10)
}

/// Decodes a whole payload (encapsulation header included) of `layout`.
pub fn decode_value(layout: &MsgLayout, payload: &[u8]) -> Result<Value, CdrError> {
    let mut r = CdrReader::new(payload)?;
    let mut budget = Budget::for_payload(payload.len());
    let value = read_struct(&mut r, layout, &mut budget)?;
    r.finish()?;
    Ok(value)
}

/// Heap bytes a decoded tree may still take: shared by the CDR decoder
/// and the ROS 1 one ([`crate::ros1`]).
pub(crate) struct Budget {
    len: usize,
    limit: usize,
    left: usize,
}

impl Budget {
    /// The budget of a payload of `len` bytes ([`decoded_budget`]).
    pub(crate) fn for_payload(len: usize) -> Self {
        Budget {
            len,
            limit: decoded_budget(len),
            left: decoded_budget(len),
        }
    }

    /// Takes `n` elements of `T` from the budget, before they are
    /// allocated; `offset` is where the reader is, for the error.
    pub(crate) fn take<T>(&mut self, offset: usize, n: usize) -> Result<(), CdrError> {
        let bytes = n.saturating_mul(std::mem::size_of::<T>());
        if bytes > self.left {
            return Err(CdrError::TooLarge {
                field: "".into(),
                offset,
                len: self.len,
                limit: self.limit,
            });
        }
        self.left -= bytes;
        Ok(())
    }
}

fn read_struct(
    r: &mut CdrReader<'_>,
    layout: &MsgLayout,
    budget: &mut Budget,
) -> Result<Value, CdrError> {
    budget.take::<(Arc<str>, Value)>(r.offset(), layout.fields.len())?;
    let mut fields = Vec::with_capacity(layout.fields.len());
    for field in &layout.fields {
        let v = read_field(r, field, budget).map_err(|e| e.within(&field.name))?;
        fields.push((field.name.clone(), v));
    }
    Ok(Value::Struct(fields))
}

fn read_field(
    r: &mut CdrReader<'_>,
    field: &LayoutField,
    budget: &mut Budget,
) -> Result<Value, CdrError> {
    let n = match field.array {
        ArrayKind::Single => return read_element(r, &field.kind, budget),
        ArrayKind::Fixed(n) => n,
        // Bounds are not enforced on reading, as rosbags does not.
        ArrayKind::Bounded(_) | ArrayKind::Unbounded => r.u32("")? as usize,
    };
    let needed = (n as u64).saturating_mul(field.element_min_size() as u64);
    if needed > r.remaining() as u64 {
        return Err(CdrError::LengthTooLarge {
            field: "".into(),
            offset: r.offset(),
            len: n as u64,
            remaining: r.remaining(),
        });
    }
    if let FieldKind::Primitive(Primitive::U8 | Primitive::Byte | Primitive::Char) = field.kind {
        budget.take::<u8>(r.offset(), n)?;
        return Ok(Value::Bytes(r.bytes(n, "")?.to_vec()));
    }
    budget.take::<Value>(r.offset(), n)?;
    let mut items = Vec::with_capacity(n);
    for i in 0..n {
        items.push(read_element(r, &field.kind, budget).map_err(|e| e.within(&format!("[{i}]")))?);
    }
    Ok(Value::Array(items))
}

fn read_element(
    r: &mut CdrReader<'_>,
    kind: &FieldKind,
    budget: &mut Budget,
) -> Result<Value, CdrError> {
    Ok(match kind {
        FieldKind::Primitive(p) => match p {
            Primitive::Bool => Value::Bool(r.bool("")?),
            Primitive::Byte | Primitive::Char | Primitive::U8 => Value::U8(r.u8("")?),
            Primitive::I8 => Value::I8(r.i8("")?),
            Primitive::I16 => Value::I16(r.i16("")?),
            Primitive::U16 => Value::U16(r.u16("")?),
            Primitive::I32 => Value::I32(r.i32("")?),
            Primitive::U32 => Value::U32(r.u32("")?),
            Primitive::I64 => Value::I64(r.i64("")?),
            Primitive::U64 => Value::U64(r.u64("")?),
            Primitive::F32 => Value::F32(r.f32("")?),
            Primitive::F64 => Value::F64(r.f64("")?),
        },
        FieldKind::String { .. } => {
            let mut s = String::new();
            r.string_into(&mut s, "")?;
            budget.take::<u8>(r.offset(), s.len())?;
            Value::String(s)
        }
        FieldKind::WString { .. } => {
            return Err(CdrError::Unsupported {
                field: "".into(),
                offset: r.offset(),
                what: "wstring",
            })
        }
        FieldKind::Message(m) => read_struct(r, m, budget)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cdr::CdrWriter;
    use crate::message::RosMessage;
    use crate::registry::{DefinitionSource, MsgRegistry};

    fn layout(defs: &[(&str, &str)], top: &str) -> Arc<MsgLayout> {
        let mut reg = MsgRegistry::bundled();
        for (name, text) in defs {
            reg.add_schema(name, "ros2msg", text, DefinitionSource::User)
                .unwrap();
        }
        reg.resolve(top).unwrap()
    }

    #[test]
    fn a_tree_much_larger_than_its_payload_is_an_error() {
        // 30 nested one-field messages around a bool, in a sequence: each
        // payload byte would be a Value and 30 field entries (~1500 bytes).
        let mut defs = vec![("t/L0".to_string(), "bool b\n".to_string())];
        for i in 1..30 {
            defs.push((format!("t/L{i}"), format!("t/L{} x\n", i - 1)));
        }
        defs.push(("t/Top".into(), "t/L29[] items\n".into()));
        let defs: Vec<(&str, &str)> = defs.iter().map(|(a, b)| (&a[..], &b[..])).collect();
        let l = layout(&defs, "t/Top");
        let n = 60_000u32;
        let mut payload = vec![0, 1, 0, 0];
        payload.extend_from_slice(&n.to_le_bytes());
        payload.extend(std::iter::repeat_n(1u8, n as usize));
        let e = decode_value(&l, &payload).unwrap_err();
        assert!(matches!(e, CdrError::TooLarge { .. }), "{e}");
        assert!(e.to_string().starts_with("items["), "{e}");
        // A short sequence of them is well within the bound.
        let mut small = vec![0, 1, 0, 0];
        small.extend_from_slice(&3u32.to_le_bytes());
        small.extend_from_slice(&[1, 0, 1]);
        let v = decode_value(&l, &small).unwrap();
        let Some(Value::Array(items)) = v.field("items") else {
            panic!("items is an array")
        };
        assert_eq!(items.len(), 3);
    }

    #[test]
    fn bundled_broadcast_decodes_like_the_typed_path() {
        let b = crate::message::tests::sample_broadcast();
        let mut buf = Vec::new();
        b.encode(&mut buf);
        let v = decode_value(
            &MsgRegistry::bundled()
                .resolve("meshwatch_msgs/Broadcast")
                .unwrap(),
            &buf,
        )
        .unwrap();
        assert_eq!(v.path("header.stamp.sec"), Some(&Value::I32(12)));
        assert_eq!(v.path("sender").and_then(Value::as_str), Some("robot4"));
        assert_eq!(v.path("position.y"), Some(&Value::F64(-2.25)));
        let Some(Value::Array(obstacles)) = v.field("obstacles") else {
            panic!("obstacles is an array")
        };
        assert_eq!(obstacles.len(), 2);
        assert_eq!(obstacles[1].path("y"), Some(&Value::F64(2.5)));
        assert_eq!(
            serde_json::to_value(v.field("neighbors").unwrap()).unwrap(),
            serde_json::json!(["robot1", "robot10"])
        );
    }

    #[test]
    fn float64_after_string_aligns_to_8_in_xcdr1_and_to_4_in_xcdr2() {
        let l = layout(&[("t/S", "string s\nfloat64 x\n")], "t/S");
        // The string takes body bytes 0..10 (length 6, "abcde\0").
        let string = |id: u8| {
            let mut b = vec![0, id, 0, 0, 6, 0, 0, 0];
            b.extend_from_slice(b"abcde\0");
            b
        };
        let mut xcdr1 = string(1);
        xcdr1.extend_from_slice(&[0; 6]); // 10 -> 16
        xcdr1.extend_from_slice(&2.5f64.to_le_bytes());
        let mut xcdr2 = string(7);
        xcdr2.extend_from_slice(&[0; 2]); // 10 -> 12
        xcdr2.extend_from_slice(&2.5f64.to_le_bytes());
        for buf in [&xcdr1, &xcdr2] {
            let v = decode_value(&l, buf).unwrap();
            assert_eq!(v.field("s").and_then(Value::as_str), Some("abcde"));
            assert_eq!(v.field("x"), Some(&Value::F64(2.5)));
        }
        // XCDR2 bytes under an XCDR1 header fall short.
        let mut wrong = xcdr2.clone();
        wrong[1] = 1;
        assert!(decode_value(&l, &wrong).is_err());
    }

    #[test]
    fn big_endian_primitives_decode() {
        let l = layout(
            &[(
                "t/P",
                "int16 a\nuint16 b\nint64 c\nfloat32 d\nuint64 e\nint8 f\n",
            )],
            "t/P",
        );
        let mut buf = vec![0, 0, 0, 0];
        buf.extend_from_slice(&(-2i16).to_be_bytes());
        buf.extend_from_slice(&7u16.to_be_bytes());
        buf.extend_from_slice(&[0; 4]);
        buf.extend_from_slice(&(-9i64).to_be_bytes());
        buf.extend_from_slice(&0.5f32.to_be_bytes());
        buf.extend_from_slice(&[0; 4]);
        buf.extend_from_slice(&u64::MAX.to_be_bytes());
        buf.push(0xff);
        let v = decode_value(&l, &buf).unwrap();
        assert_eq!(
            v,
            Value::Struct(vec![
                ("a".into(), Value::I16(-2)),
                ("b".into(), Value::U16(7)),
                ("c".into(), Value::I64(-9)),
                ("d".into(), Value::F32(0.5)),
                ("e".into(), Value::U64(u64::MAX)),
                ("f".into(), Value::I8(-1)),
            ])
        );
    }

    #[test]
    fn empty_sequences_fixed_arrays_and_bool_byte_char_decode() {
        let l = layout(
            &[(
                "t/A",
                "bool b\nbyte y\nchar c\nint32[] none\nfloat64[2] pair\nuint8[3] raw\n\
                 geometry_msgs/Point[] pts\n",
            )],
            "t/A",
        );
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.bool(true);
        w.u8(0xab);
        w.u8(b'z');
        w.seq_len(0);
        w.f64s(&[1.0, -1.0]);
        for b in [1, 2, 3] {
            w.u8(b);
        }
        w.seq_len(2);
        w.f64s(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let v = decode_value(&l, &buf).unwrap();
        assert_eq!(v.field("b"), Some(&Value::Bool(true)));
        assert_eq!(v.field("y"), Some(&Value::U8(0xab)));
        assert_eq!(v.field("c"), Some(&Value::U8(b'z')));
        assert_eq!(v.field("none"), Some(&Value::Array(vec![])));
        assert_eq!(
            v.field("pair"),
            Some(&Value::Array(vec![Value::F64(1.0), Value::F64(-1.0)]))
        );
        assert_eq!(v.field("raw"), Some(&Value::Bytes(vec![1, 2, 3])));
        let Some(Value::Array(pts)) = v.field("pts") else {
            panic!()
        };
        assert_eq!(pts[1].path("z"), Some(&Value::F64(6.0)));
    }

    #[test]
    fn errors_name_the_field_path() {
        let l = MsgRegistry::bundled()
            .resolve("meshwatch_msgs/Broadcast")
            .unwrap();
        let mut buf = Vec::new();
        crate::message::tests::sample_broadcast().encode(&mut buf);
        // Cut inside obstacles[1]: the count is checked against what remains.
        let cut = 4 + 12 + 8 + 8 + 8 + 48 + 4 + 24 + 12;
        let err = decode_value(&l, &buf[..cut]).unwrap_err();
        assert_eq!(err.field(), "obstacles", "{err}");
        let err = decode_value(&l, &buf[..14]).unwrap_err();
        assert_eq!(err.field(), "header.frame_id");
        let odom = MsgRegistry::bundled().resolve("nav_msgs/Odometry").unwrap();
        let mut buf = Vec::new();
        crate::message::tests::sample_odometry().encode(&mut buf);
        let err = decode_value(&odom, &buf[..buf.len() - 4]).unwrap_err();
        assert_eq!(err.field(), "twist.covariance");
        // Body bytes 88..96 hold pose.pose.orientation.w.
        let err = decode_value(&odom, &buf[..4 + 90]).unwrap_err();
        assert_eq!(err.field(), "pose.pose.orientation.w");
        assert!(err.to_string().contains("pose.pose.orientation.w"), "{err}");
    }

    #[test]
    fn a_huge_sequence_count_is_refused_before_allocating() {
        let l = layout(&[("t/Q", "geometry_msgs/Point[] pts\n")], "t/Q");
        let mut buf = vec![0, 1, 0, 0];
        buf.extend_from_slice(&u32::MAX.to_le_bytes());
        buf.extend_from_slice(&[0; 48]);
        let err = decode_value(&l, &buf).unwrap_err();
        assert!(matches!(err, CdrError::LengthTooLarge { .. }), "{err}");
        assert_eq!(err.field(), "pts");
    }

    #[test]
    fn every_truncation_is_an_error_and_padding_beyond_3_bytes_too() {
        let l = MsgRegistry::bundled().resolve("nav_msgs/Odometry").unwrap();
        let mut buf = Vec::new();
        crate::message::tests::sample_odometry().encode(&mut buf);
        assert!(decode_value(&l, &buf).is_ok());
        for cut in 0..buf.len() {
            assert!(decode_value(&l, &buf[..cut]).is_err(), "cut at {cut}");
        }
        buf.extend_from_slice(&[0; 4]);
        assert!(matches!(
            decode_value(&l, &buf),
            Err(CdrError::TrailingBytes { remaining: 4, .. })
        ));
    }
}
