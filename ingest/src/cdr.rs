//! CDR, the wire format of ROS 2 messages, sans-io: an encoder into a
//! `Vec<u8>` and a decoder over `&[u8]`.
//!
//! A payload opens with a 4-byte encapsulation header: `00 00` big-endian
//! XCDR1, `00 01` little-endian XCDR1, `00 06` / `00 07` XCDR2 plain (BE / LE),
//! then two option bytes. Primitives are aligned to their size, relative to the
//! end of that header; XCDR2 caps the alignment at 4. Strings are a `u32`
//! length that counts the terminating NUL, the bytes, and the NUL; sequences a
//! `u32` element count, then the elements.
//!
//! The encoder always writes little-endian XCDR1 (`00 01 00 00`), as rosbag2
//! and rosbags do. The decoder checks every length against what remains before
//! it allocates, and names the field where it failed.

use std::borrow::Cow;
use std::fmt;

/// Encapsulation header of the payloads the encoder writes.
pub(crate) const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The encapsulation kinds the decoder reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Encapsulation {
    /// XCDR1 big-endian (`00 00`).
    CdrBe,
    /// XCDR1 little-endian (`00 01`).
    CdrLe,
    /// XCDR2 plain big-endian (`00 06`).
    Cdr2Be,
    /// XCDR2 plain little-endian (`00 07`).
    Cdr2Le,
}

impl Encapsulation {
    fn from_id(id: [u8; 2]) -> Option<Self> {
        match id {
            [0, 0] => Some(Self::CdrBe),
            [0, 1] => Some(Self::CdrLe),
            [0, 6] => Some(Self::Cdr2Be),
            [0, 7] => Some(Self::Cdr2Le),
            _ => None,
        }
    }

    fn big_endian(self) -> bool {
        matches!(self, Self::CdrBe | Self::Cdr2Be)
    }

    /// The largest alignment a primitive gets: 8 in XCDR1, 4 in XCDR2.
    fn max_align(self) -> usize {
        match self {
            Self::CdrBe | Self::CdrLe => 8,
            Self::Cdr2Be | Self::Cdr2Le => 4,
        }
    }
}

/// Why a payload could not be decoded. Offsets count from the start of the
/// payload (encapsulation header included); `field` is the field path.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// Shorter than the encapsulation header.
    #[error("payload of {len} bytes is shorter than the 4-byte encapsulation header")]
    NoHeader {
        /// The payload's length.
        len: usize,
    },
    /// An encapsulation the decoder does not read.
    #[error("unsupported encapsulation {id:02x?} (expected 00 00, 00 01, 00 06 or 00 07)")]
    BadEncapsulation {
        /// The two bytes of the encapsulation identifier.
        id: [u8; 2],
    },
    /// The payload ended inside a field.
    #[error("payload ends in {field} at offset {offset}: {needed} bytes needed, {remaining} left")]
    UnexpectedEnd {
        /// The field path where it failed (`pose.pose.orientation.w`).
        field: Cow<'static, str>,
        /// Offset in the payload, header included.
        offset: usize,
        /// Bytes the field needs.
        needed: usize,
        /// Bytes left in the payload.
        remaining: usize,
    },
    /// A string or sequence claims more bytes than remain.
    #[error("{field} at offset {offset} claims length {len}, but only {remaining} bytes remain")]
    LengthTooLarge {
        /// The field path where it failed (`pose.pose.orientation.w`).
        field: Cow<'static, str>,
        /// Offset in the payload, header included.
        offset: usize,
        /// The length it claims.
        len: u64,
        /// Bytes left in the payload.
        remaining: usize,
    },
    /// A string without its NUL.
    #[error("string {field} at offset {offset} does not end with NUL")]
    StringNotTerminated {
        /// The field path where it failed (`pose.pose.orientation.w`).
        field: Cow<'static, str>,
        /// Offset in the payload, header included.
        offset: usize,
    },
    /// A string that is not UTF-8.
    #[error("string {field} at offset {offset} is not UTF-8")]
    InvalidUtf8 {
        /// The field path where it failed (`pose.pose.orientation.w`).
        field: Cow<'static, str>,
        /// Offset in the payload, header included.
        offset: usize,
    },
    /// Bytes left after the last field.
    #[error("{remaining} bytes left over after the message at offset {offset} (the definition does not match the payload)")]
    TrailingBytes {
        /// Offset in the payload, header included.
        offset: usize,
        /// Bytes left in the payload.
        remaining: usize,
    },
    /// Something the decoder does not read.
    #[error("{field} at offset {offset}: {what} is not supported")]
    Unsupported {
        /// The field path where it failed (`pose.pose.orientation.w`).
        field: Cow<'static, str>,
        /// Offset in the payload, header included.
        offset: usize,
        /// What is not supported.
        what: &'static str,
    },
    /// The decoded value would exceed its bound ([`decoded_budget`](crate::decoded_budget)).
    #[error("{field} at offset {offset}: the decoded value would take more than {limit} bytes, the bound for a payload of {len} bytes")]
    TooLarge {
        /// The field path where it failed (`pose.pose.orientation.w`).
        field: Cow<'static, str>,
        /// Offset in the payload, header included.
        offset: usize,
        /// The payload's length.
        len: usize,
        /// The bound on the decoded size.
        limit: usize,
    },
}

impl CdrError {
    /// What went wrong without the offset, so that equal failures of many
    /// messages group under one reason.
    pub fn reason(&self) -> String {
        match self {
            CdrError::NoHeader { .. } => "payload shorter than the encapsulation header".into(),
            CdrError::BadEncapsulation { id } => format!("unsupported encapsulation {id:02x?}"),
            CdrError::UnexpectedEnd { field, .. } => format!("payload ends in {field}"),
            CdrError::LengthTooLarge { field, .. } => format!("{field}: length past the end"),
            CdrError::StringNotTerminated { field, .. } => format!("{field}: string without NUL"),
            CdrError::InvalidUtf8 { field, .. } => format!("{field}: string not UTF-8"),
            CdrError::TrailingBytes { .. } => "bytes left over after the message".into(),
            CdrError::Unsupported { field, what, .. } => format!("{field}: {what} not supported"),
            CdrError::TooLarge { field, .. } => {
                format!("{field}: decoded value too large for its payload")
            }
        }
    }

    /// The field path where decoding failed ("" when none applies).
    pub fn field(&self) -> &str {
        match self {
            CdrError::UnexpectedEnd { field, .. }
            | CdrError::LengthTooLarge { field, .. }
            | CdrError::StringNotTerminated { field, .. }
            | CdrError::InvalidUtf8 { field, .. }
            | CdrError::Unsupported { field, .. }
            | CdrError::TooLarge { field, .. } => field,
            _ => "",
        }
    }

    /// Prefixes the field path with `outer` (a field name or `[i]`), as
    /// the error travels up through nested messages.
    pub fn within(mut self, outer: &str) -> Self {
        if let CdrError::UnexpectedEnd { field, .. }
        | CdrError::LengthTooLarge { field, .. }
        | CdrError::StringNotTerminated { field, .. }
        | CdrError::InvalidUtf8 { field, .. }
        | CdrError::Unsupported { field, .. }
        | CdrError::TooLarge { field, .. } = &mut self
        {
            *field = if field.is_empty() {
                Cow::Owned(outer.to_owned())
            } else if field.starts_with('[') {
                Cow::Owned(format!("{outer}{field}"))
            } else {
                Cow::Owned(format!("{outer}.{field}"))
            };
        }
        self
    }
}

/// Writes little-endian XCDR1. Create it on the output buffer, write the
/// fields in definition order.
pub(crate) struct CdrWriter<'a> {
    out: &'a mut Vec<u8>,
    /// Index in `out` of the first byte after the encapsulation header.
    origin: usize,
}

impl<'a> CdrWriter<'a> {
    /// Appends the encapsulation header to `out`; alignment counts from there.
    pub(crate) fn new(out: &'a mut Vec<u8>) -> Self {
        out.extend_from_slice(&CDR_LE_HEADER);
        let origin = out.len();
        CdrWriter { out, origin }
    }

    fn align(&mut self, n: usize) {
        let pos = self.out.len() - self.origin;
        let pad = (n - pos % n) % n;
        self.out.resize(self.out.len() + pad, 0);
    }

    // One-byte fields: no schema type meshwatch writes has one; the tests
    // write them to check the decoders.
    #[cfg(test)]
    pub(crate) fn u8(&mut self, v: u8) {
        self.out.push(v);
    }

    #[cfg(test)]
    pub(crate) fn bool(&mut self, v: bool) {
        self.out.push(v as u8);
    }

    pub(crate) fn i32(&mut self, v: i32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn u32(&mut self, v: u32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn f64(&mut self, v: f64) {
        self.align(8);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn f64s(&mut self, vs: &[f64]) {
        for &v in vs {
            self.f64(v);
        }
    }

    /// `u32` length including the NUL, the bytes, the NUL.
    ///
    /// # Panics
    /// If `s` is longer than `u32::MAX - 1` bytes (no ROS string is).
    pub(crate) fn string(&mut self, s: &str) {
        let len = u32::try_from(s.len() + 1).expect("a CDR string is shorter than 4 GiB");
        self.u32(len);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }

    /// A sequence's element count.
    ///
    /// # Panics
    /// If `n` exceeds `u32::MAX` (no ROS sequence does).
    pub(crate) fn seq_len(&mut self, n: usize) {
        self.u32(u32::try_from(n).expect("a CDR sequence has fewer than 2^32 elements"));
    }
}

/// Reads one payload. Fields are read in definition order; each read names
/// its field for the error.
pub(crate) struct CdrReader<'a> {
    /// The bytes after the encapsulation header.
    body: &'a [u8],
    pos: usize,
    encapsulation: Encapsulation,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header and starts after it.
    pub(crate) fn new(payload: &'a [u8]) -> Result<Self, CdrError> {
        let Some((header, body)) = payload.split_first_chunk::<4>() else {
            return Err(CdrError::NoHeader { len: payload.len() });
        };
        let id = [header[0], header[1]];
        let encapsulation = Encapsulation::from_id(id).ok_or(CdrError::BadEncapsulation { id })?;
        Ok(CdrReader {
            body,
            pos: 0,
            encapsulation,
        })
    }

    /// The encapsulation the header declared (the tests check it).
    #[cfg(test)]
    pub(crate) fn encapsulation(&self) -> Encapsulation {
        self.encapsulation
    }

    /// Offset in the whole payload, for error messages.
    pub(crate) fn offset(&self) -> usize {
        self.pos + 4
    }

    pub(crate) fn remaining(&self) -> usize {
        self.body.len() - self.pos
    }

    fn align(&mut self, n: usize, field: &'static str) -> Result<(), CdrError> {
        let n = n.clamp(1, self.encapsulation.max_align());
        // Every CDR alignment is a power of two: a mask, not two divisions
        // (they were a tenth of decoding an Odometry).
        let pad = if n.is_power_of_two() {
            self.pos.wrapping_neg() & (n - 1)
        } else {
            (n - self.pos % n) % n
        };
        if pad == 0 {
            return Ok(());
        }
        self.take(pad, field).map(|_| ())
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], CdrError> {
        if n > self.remaining() {
            return Err(CdrError::UnexpectedEnd {
                field: field.into(),
                offset: self.offset(),
                needed: n,
                remaining: self.remaining(),
            });
        }
        let bytes = &self.body[self.pos..self.pos + n];
        self.pos += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        self.align(N, field)?;
        let bytes = self.take(N, field)?;
        let mut out = [0; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    pub(crate) fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(1, field)?[0])
    }

    pub(crate) fn bool(&mut self, field: &'static str) -> Result<bool, CdrError> {
        Ok(self.u8(field)? != 0)
    }

    pub(crate) fn i8(&mut self, field: &'static str) -> Result<i8, CdrError> {
        Ok(self.u8(field)? as i8)
    }

    pub(crate) fn u16(&mut self, field: &'static str) -> Result<u16, CdrError> {
        let b = self.array::<2>(field)?;
        Ok(if self.encapsulation.big_endian() {
            u16::from_be_bytes(b)
        } else {
            u16::from_le_bytes(b)
        })
    }

    pub(crate) fn i16(&mut self, field: &'static str) -> Result<i16, CdrError> {
        Ok(self.u16(field)? as i16)
    }

    pub(crate) fn u64(&mut self, field: &'static str) -> Result<u64, CdrError> {
        let b = self.array::<8>(field)?;
        Ok(if self.encapsulation.big_endian() {
            u64::from_be_bytes(b)
        } else {
            u64::from_le_bytes(b)
        })
    }

    pub(crate) fn f32(&mut self, field: &'static str) -> Result<f32, CdrError> {
        Ok(f32::from_bits(self.u32(field)?))
    }

    /// `n` raw bytes (a `uint8[]`, `byte[N]`, ...).
    pub(crate) fn bytes(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], CdrError> {
        self.take(n, field)
    }

    /// Checks that at most 3 bytes of padding follow the message, as
    /// rosbags does: more means the definition does not match the payload.
    pub(crate) fn finish(&self) -> Result<(), CdrError> {
        if self.remaining() > 3 {
            return Err(CdrError::TrailingBytes {
                offset: self.offset(),
                remaining: self.remaining(),
            });
        }
        Ok(())
    }

    pub(crate) fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        let b = self.array::<4>(field)?;
        Ok(if self.encapsulation.big_endian() {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }

    pub(crate) fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        let b = self.array::<4>(field)?;
        Ok(if self.encapsulation.big_endian() {
            i32::from_be_bytes(b)
        } else {
            i32::from_le_bytes(b)
        })
    }

    pub(crate) fn i64(&mut self, field: &'static str) -> Result<i64, CdrError> {
        let b = self.array::<8>(field)?;
        Ok(if self.encapsulation.big_endian() {
            i64::from_be_bytes(b)
        } else {
            i64::from_le_bytes(b)
        })
    }

    pub(crate) fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        let b = self.array::<8>(field)?;
        Ok(if self.encapsulation.big_endian() {
            f64::from_be_bytes(b)
        } else {
            f64::from_le_bytes(b)
        })
    }

    /// Reads `out.len()` consecutive `float64`s (a fixed array). After the
    /// first one's alignment every element is aligned, so the array is one
    /// bounds check and one pass; a payload too short for it is read element
    /// by element, for the error at the element where it ends.
    pub(crate) fn f64s(&mut self, out: &mut [f64], field: &'static str) -> Result<(), CdrError> {
        if out.is_empty() {
            return Ok(());
        }
        self.align(8, field)?;
        if out.len().saturating_mul(8) > self.remaining() {
            for v in out {
                *v = self.f64(field)?;
            }
            return Ok(());
        }
        let bytes = self.take(out.len() * 8, field)?;
        let big_endian = self.encapsulation.big_endian();
        for (v, b) in out.iter_mut().zip(bytes.chunks_exact(8)) {
            let b: [u8; 8] = b.try_into().expect("chunks of 8 bytes");
            *v = if big_endian {
                f64::from_be_bytes(b)
            } else {
                f64::from_le_bytes(b)
            };
        }
        Ok(())
    }

    /// Reads a string into `out`, reusing its capacity. A length of 0 (no
    /// NUL) is accepted as the empty string, as some writers emit it.
    pub(crate) fn string_into(
        &mut self,
        out: &mut String,
        field: &'static str,
    ) -> Result<(), CdrError> {
        let text = match self.string_bytes(field) {
            Ok(text) => text,
            Err(e) => {
                if matches!(e, CdrError::StringNotTerminated { .. }) {
                    out.clear();
                }
                return Err(e);
            }
        };
        // A reused `out` often holds this very string already (a frame id,
        // a topic's receiver): then it is valid UTF-8 and already in place.
        if same_bytes(out.as_bytes(), text) {
            return Ok(());
        }
        out.clear();
        let text = std::str::from_utf8(text).map_err(|_| CdrError::InvalidUtf8 {
            field: field.into(),
            // Where the string's bytes began: before them and their NUL.
            offset: self.offset() - text.len() - 1,
        })?;
        out.push_str(text);
        Ok(())
    }

    /// Reads a string's bytes, without its NUL, as the payload holds them:
    /// its length and terminator checked as [`CdrReader::string_into`]
    /// checks them, but not its UTF-8, for a caller that only looks it up.
    pub(crate) fn string_bytes(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let len = self.u32(field)?;
        let offset = self.offset();
        if len as u64 > self.remaining() as u64 {
            return Err(CdrError::LengthTooLarge {
                field: field.into(),
                offset,
                len: len.into(),
                remaining: self.remaining(),
            });
        }
        if len == 0 {
            return Ok(&[]);
        }
        let bytes = self.take(len as usize, field)?;
        let (&nul, text) = bytes.split_last().expect("len >= 1 was checked");
        if nul != 0 {
            return Err(CdrError::StringNotTerminated {
                field: field.into(),
                offset,
            });
        }
        Ok(text)
    }

    /// Reads a sequence's element count and checks that `count` elements of
    /// at least `min_element_size` bytes each fit in what remains.
    pub(crate) fn seq_len(
        &mut self,
        min_element_size: usize,
        field: &'static str,
    ) -> Result<usize, CdrError> {
        let count = self.u32(field)?;
        let needed = count as u64 * min_element_size as u64;
        if needed > self.remaining() as u64 {
            return Err(CdrError::LengthTooLarge {
                field: field.into(),
                offset: self.offset(),
                len: count.into(),
                remaining: self.remaining(),
            });
        }
        Ok(count as usize)
    }

    /// Reads a sequence of strings into `out`, reusing its strings.
    pub(crate) fn strings_into(
        &mut self,
        out: &mut Vec<String>,
        field: &'static str,
    ) -> Result<(), CdrError> {
        let n = self.seq_len(4, field)?;
        out.truncate(n);
        for s in out.iter_mut() {
            self.string_into(s, field)?;
        }
        while out.len() < n {
            let mut s = String::new();
            self.string_into(&mut s, field)?;
            out.push(s);
        }
        Ok(())
    }
}

/// Whether `a` and `b` hold the same bytes. A short string (a robot's
/// name, a frame id: most strings of a log) is compared by two overlapping
/// words, where a call to `memcmp` cost a twentieth of reading a log.
#[inline]
fn same_bytes(a: &[u8], b: &[u8]) -> bool {
    let n = a.len();
    if n != b.len() {
        return false;
    }
    let u64_at = |s: &[u8], at: usize| u64::from_le_bytes(s[at..at + 8].try_into().expect("8"));
    let u32_at = |s: &[u8], at: usize| u32::from_le_bytes(s[at..at + 4].try_into().expect("4"));
    match n {
        0..=3 => a == b,
        4..=7 => u32_at(a, 0) == u32_at(b, 0) && u32_at(a, n - 4) == u32_at(b, n - 4),
        8..=16 => u64_at(a, 0) == u64_at(b, 0) && u64_at(a, n - 8) == u64_at(b, n - 8),
        _ => a == b,
    }
}

impl fmt::Debug for CdrReader<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CdrReader")
            .field("encapsulation", &self.encapsulation)
            .field("offset", &self.offset())
            .field("remaining", &self.remaining())
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_bytes_tells_every_short_string_apart() {
        let texts: Vec<Vec<u8>> = (0..=20)
            .flat_map(|n| {
                (0..n).map(move |at| {
                    let mut a: Vec<u8> = (0..n).map(|k| b'a' + k as u8).collect();
                    a[at] = b'Z';
                    a
                })
            })
            .chain((0..=20).map(|n| (0..n).map(|k| b'a' + k as u8).collect()))
            .collect();
        for a in &texts {
            for b in &texts {
                assert_eq!(super::same_bytes(a, b), a == b, "{a:?} against {b:?}");
            }
        }
    }

    #[test]
    fn float64_after_string_is_aligned_to_8_from_the_header_end() {
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.string("ab"); // 4 + 3 bytes -> position 7
        w.f64(1.5); // pad to 8
        assert_eq!(buf.len(), 4 + 8 + 8);
        assert_eq!(&buf[..4], &CDR_LE_HEADER);
        assert_eq!(&buf[4..8], &3u32.to_le_bytes());
        assert_eq!(&buf[8..12], b"ab\0\0");
        let mut r = CdrReader::new(&buf).unwrap();
        let mut s = String::new();
        r.string_into(&mut s, "s").unwrap();
        assert_eq!(s, "ab");
        assert_eq!(r.f64("x").unwrap(), 1.5);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn xcdr2_aligns_float64_to_4() {
        // 00 07 = XCDR2 LE: a u32 then an f64 right after it.
        let mut buf = vec![0x00, 0x07, 0x00, 0x00];
        buf.extend_from_slice(&7u32.to_le_bytes());
        buf.extend_from_slice(&2.25f64.to_le_bytes());
        let mut r = CdrReader::new(&buf).unwrap();
        assert_eq!(r.encapsulation(), Encapsulation::Cdr2Le);
        assert_eq!(r.u32("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 2.25);
    }

    #[test]
    fn big_endian_payload_decodes() {
        let mut buf = vec![0x00, 0x00, 0x00, 0x00];
        buf.extend_from_slice(&(-5i32).to_be_bytes());
        buf.extend_from_slice(&[0; 4]);
        buf.extend_from_slice(&3.0f64.to_be_bytes());
        buf.extend_from_slice(&2u32.to_be_bytes());
        buf.extend_from_slice(b"x\0");
        let mut r = CdrReader::new(&buf).unwrap();
        assert_eq!(r.encapsulation(), Encapsulation::CdrBe);
        assert_eq!(r.i32("a").unwrap(), -5);
        assert_eq!(r.f64("b").unwrap(), 3.0);
        let mut s = String::new();
        r.string_into(&mut s, "c").unwrap();
        assert_eq!(s, "x");
    }

    #[test]
    fn unknown_encapsulation_is_rejected() {
        assert_eq!(
            CdrReader::new(&[0x00, 0x03, 0, 0]).unwrap_err(),
            CdrError::BadEncapsulation { id: [0, 3] }
        );
        assert_eq!(
            CdrReader::new(&[0x00]).unwrap_err(),
            CdrError::NoHeader { len: 1 }
        );
    }

    #[test]
    fn string_length_past_the_end_is_reported_before_allocating() {
        let mut buf = CDR_LE_HEADER.to_vec();
        buf.extend_from_slice(&u32::MAX.to_le_bytes());
        let mut r = CdrReader::new(&buf).unwrap();
        let err = r.string_into(&mut String::new(), "sender").unwrap_err();
        assert_eq!(
            err,
            CdrError::LengthTooLarge {
                field: "sender".into(),
                offset: 8,
                len: u32::MAX as u64,
                remaining: 0
            }
        );
    }

    #[test]
    fn sequence_count_past_the_end_is_reported() {
        let mut buf = CDR_LE_HEADER.to_vec();
        buf.extend_from_slice(&1000u32.to_le_bytes());
        buf.extend_from_slice(&[0; 24]);
        let mut r = CdrReader::new(&buf).unwrap();
        let err = r.seq_len(24, "obstacles").unwrap_err();
        assert!(matches!(
            err,
            CdrError::LengthTooLarge {
                len: 1000,
                remaining: 24,
                ..
            }
        ));
        assert_eq!(err.field(), "obstacles");
    }

    #[test]
    fn truncated_primitive_names_field_and_offset() {
        let mut buf = CDR_LE_HEADER.to_vec();
        buf.extend_from_slice(&[1, 2]);
        let mut r = CdrReader::new(&buf).unwrap();
        assert_eq!(
            r.u32("header.stamp.sec").unwrap_err(),
            CdrError::UnexpectedEnd {
                field: "header.stamp.sec".into(),
                offset: 4,
                needed: 4,
                remaining: 2
            }
        );
    }

    #[test]
    fn unterminated_and_non_utf8_strings_are_errors() {
        let mut buf = CDR_LE_HEADER.to_vec();
        buf.extend_from_slice(&2u32.to_le_bytes());
        buf.extend_from_slice(b"ab");
        let mut r = CdrReader::new(&buf).unwrap();
        assert!(matches!(
            r.string_into(&mut String::new(), "s"),
            Err(CdrError::StringNotTerminated { .. })
        ));
        let mut buf = CDR_LE_HEADER.to_vec();
        buf.extend_from_slice(&2u32.to_le_bytes());
        buf.extend_from_slice(&[0xff, 0]);
        let mut r = CdrReader::new(&buf).unwrap();
        assert!(matches!(
            r.string_into(&mut String::new(), "s"),
            Err(CdrError::InvalidUtf8 { .. })
        ));
    }

    #[test]
    fn empty_string_and_empty_sequence_round_trip() {
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.string("");
        w.seq_len(0);
        w.bool(true);
        assert_eq!(&buf[4..], &[1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]);
        let mut r = CdrReader::new(&buf).unwrap();
        let mut s = String::from("old");
        r.string_into(&mut s, "s").unwrap();
        assert_eq!(s, "");
        let mut v = vec!["x".to_owned()];
        r.strings_into(&mut v, "v").unwrap();
        assert!(v.is_empty());
        assert!(r.bool("b").unwrap());
    }

    #[test]
    fn a_float64_array_reads_in_both_byte_orders_and_cut_names_its_element() {
        let values = [1.5, -2.0, 1e300, f64::MIN_POSITIVE];
        for big_endian in [false, true] {
            // A u32 first, so that the array needs 4 bytes of padding.
            let mut buf = vec![0x00, if big_endian { 0x00 } else { 0x01 }, 0, 0];
            buf.extend_from_slice(&[7, 0, 0, 0, 0, 0, 0, 0]);
            for v in values {
                let b = if big_endian {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                };
                buf.extend_from_slice(&b);
            }
            let mut r = CdrReader::new(&buf).unwrap();
            r.u32("n").unwrap();
            let mut out = [0.0; 4];
            r.f64s(&mut out, "covariance").unwrap();
            assert_eq!(out, values, "big endian: {big_endian}");
            assert_eq!(r.remaining(), 0);

            // Cut inside the third element: the error is where it ends.
            let cut = &buf[..4 + 8 + 8 * 2 + 3];
            let mut r = CdrReader::new(cut).unwrap();
            r.u32("n").unwrap();
            assert_eq!(
                r.f64s(&mut out, "covariance").unwrap_err(),
                CdrError::UnexpectedEnd {
                    field: "covariance".into(),
                    offset: 4 + 8 + 8 * 2,
                    needed: 8,
                    remaining: 3
                }
            );
        }
    }

    #[test]
    fn a_reused_string_is_replaced_or_kept_as_the_payload_says() {
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        for s in ["robot1", "robot1", "robot10", "robot1", "ünï"] {
            w.string(s);
        }
        let mut r = CdrReader::new(&buf).unwrap();
        let mut s = String::new();
        for want in ["robot1", "robot1", "robot10", "robot1", "ünï"] {
            r.string_into(&mut s, "s").unwrap();
            assert_eq!(s, want);
        }
    }

    #[test]
    fn zero_length_string_reads_as_empty() {
        let mut buf = CDR_LE_HEADER.to_vec();
        buf.extend_from_slice(&0u32.to_le_bytes());
        let mut r = CdrReader::new(&buf).unwrap();
        let mut s = String::from("x");
        r.string_into(&mut s, "s").unwrap();
        assert_eq!(s, "");
    }
}
