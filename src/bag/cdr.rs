//! CDR (XCDR1, plain) encoding of ROS 2 messages: the 4-byte encapsulation
//! header, [`encode`] for the serde mirrors (through `cdr-encoding`) and a
//! dynamic decoder ([`decode`]) driven by a parsed [`Schema`], producing a
//! [`Value`] tree. Alignment is relative to the first byte after the header;
//! both little-endian (`00 01`) and big-endian (`00 00`) encapsulations are
//! read. No I/O.

use serde::Serialize;

use super::msgdef::{ArrayKind, BaseType, FieldType, MsgSpec, Primitive, Schema};

/// The encapsulation header of a little-endian plain CDR payload.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A payload that does not decode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("CDR payload byte {offset}: {message}")]
pub struct CdrError {
    /// Byte offset in the payload (header included).
    pub offset: usize,
    /// What is wrong.
    pub message: String,
}

/// Serializes `msg` as little-endian plain CDR with the header `00 01 00 00`.
pub fn encode<M: Serialize>(msg: &M) -> Result<Vec<u8>, CdrError> {
    let mut out = CDR_LE_HEADER.to_vec();
    cdr_encoding::to_writer::<M, byteorder::LittleEndian, _>(&mut out, msg)
        .map_err(|e| CdrError { offset: 0, message: format!("cannot serialize: {e}") })?;
    Ok(out)
}

/// A decoded value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `bool`.
    Bool(bool),
    /// Any signed integer.
    Int(i64),
    /// Any unsigned integer (`byte`, `char`, `uintN`).
    UInt(u64),
    /// `float32` (widened) or `float64`.
    Float(f64),
    /// `string` or `wstring`.
    String(String),
    /// An array of `uint8` / `byte` / `char`.
    Bytes(Vec<u8>),
    /// Any other array.
    Array(Vec<Value>),
    /// A message: fields in wire order (names shared with the schema).
    Struct(Vec<(std::sync::Arc<str>, Value)>),
}

impl Value {
    /// The field `name` of a struct value.
    pub fn get(&self, name: &str) -> Option<&Value> {
        match self {
            Value::Struct(fields) => fields.iter().find(|(n, _)| &**n == name).map(|(_, v)| v),
            _ => None,
        }
    }

    /// The value as a float (any number).
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Float(x) => Some(x),
            Value::Int(i) => Some(i as f64),
            Value::UInt(u) => Some(u as f64),
            _ => None,
        }
    }

    /// The value as an i64 (integers in range).
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Int(i) => Some(i),
            Value::UInt(u) => i64::try_from(u).ok(),
            _ => None,
        }
    }

    /// The value as a string.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }
}

const MAX_DEPTH: usize = 64;

struct Decoder<'a> {
    buf: &'a [u8],
    pos: usize,
    big_endian: bool,
    schema: &'a Schema,
    padding: Option<&'a mut Vec<usize>>,
}

impl<'a> Decoder<'a> {
    fn err(&self, message: impl Into<String>) -> CdrError {
        CdrError { offset: self.pos, message: message.into() }
    }

    fn align(&mut self, n: usize) -> Result<(), CdrError> {
        let rel = self.pos - 4;
        let pad = (n - rel % n) % n;
        if self.pos + pad > self.buf.len() {
            return Err(self.err("payload ends inside alignment padding"));
        }
        if let Some(p) = self.padding.as_deref_mut() {
            p.extend(self.pos..self.pos + pad);
        }
        self.pos += pad;
        Ok(())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CdrError> {
        if n > self.buf.len() - self.pos {
            return Err(
                self.err(format!("payload ends: {n} bytes needed, {} left", self.buf.len() - self.pos))
            );
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn uint(&mut self, n: usize) -> Result<u64, CdrError> {
        self.align(n)?;
        let b = self.take(n)?;
        let mut v = 0u64;
        if self.big_endian {
            for &x in b {
                v = (v << 8) | x as u64;
            }
        } else {
            for &x in b.iter().rev() {
                v = (v << 8) | x as u64;
            }
        }
        Ok(v)
    }

    fn len(&mut self) -> Result<usize, CdrError> {
        let n = self.uint(4)? as usize;
        if n > self.buf.len() - self.pos {
            return Err(self.err(format!("length {n} exceeds the {} bytes left", self.buf.len() - self.pos)));
        }
        Ok(n)
    }

    fn primitive(&mut self, p: Primitive) -> Result<Value, CdrError> {
        let n = p.size();
        let u = self.uint(n)?;
        Ok(match p {
            Primitive::Bool => Value::Bool(u != 0),
            Primitive::Byte
            | Primitive::Char
            | Primitive::UInt8
            | Primitive::UInt16
            | Primitive::UInt32
            | Primitive::UInt64 => Value::UInt(u),
            Primitive::Int8 => Value::Int(u as u8 as i8 as i64),
            Primitive::Int16 => Value::Int(u as u16 as i16 as i64),
            Primitive::Int32 => Value::Int(u as u32 as i32 as i64),
            Primitive::Int64 => Value::Int(u as i64),
            Primitive::Float32 => Value::Float(f32::from_bits(u as u32) as f64),
            Primitive::Float64 => Value::Float(f64::from_bits(u)),
        })
    }

    fn string(&mut self, bound: Option<usize>) -> Result<Value, CdrError> {
        let n = self.len()?;
        let bytes = self.take(n)?;
        // The length counts the terminating NUL; tolerate writers that omit it.
        let bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        if let Some(b) = bound {
            if bytes.len() > b {
                return Err(self.err(format!("string of {} bytes exceeds its bound {b}", bytes.len())));
            }
        }
        Ok(Value::String(String::from_utf8_lossy(bytes).into_owned()))
    }

    fn wstring(&mut self, bound: Option<usize>) -> Result<Value, CdrError> {
        // As rmw_fastrtps writes it (measured with rclpy 9.1.2, Fast DDS 3.2.3):
        // u32 count of UTF-16 code units, then each unit as a 4-byte wchar_t,
        // no terminator.
        let n = self.len()?;
        if let Some(b) = bound {
            if n > b {
                return Err(self.err(format!("wstring of {n} characters exceeds its bound {b}")));
            }
        }
        if n > (self.buf.len() - self.pos) / 4 {
            return Err(self.err(format!("wstring of {n} characters exceeds the bytes left")));
        }
        let mut units = Vec::with_capacity(n);
        for _ in 0..n {
            units.push(self.uint(4)? as u16);
        }
        Ok(Value::String(String::from_utf16_lossy(&units)))
    }

    fn element(&mut self, base: &BaseType, depth: usize) -> Result<Value, CdrError> {
        match base {
            BaseType::Primitive(p) => self.primitive(*p),
            BaseType::String(b) => self.string(*b),
            BaseType::WString(b) => self.wstring(*b),
            BaseType::Message(t) => {
                let spec = self
                    .schema
                    .types
                    .get(t)
                    .ok_or_else(|| self.err(format!("type {t} not in the schema")))?;
                self.message(spec, depth + 1)
            }
        }
    }

    fn field(&mut self, ty: &FieldType, depth: usize) -> Result<Value, CdrError> {
        let count = match ty.array {
            ArrayKind::Scalar => return self.element(&ty.base, depth),
            ArrayKind::Fixed(n) => n,
            ArrayKind::Bounded(b) => {
                let n = self.len()?;
                if n > b {
                    return Err(self.err(format!("array of {n} elements exceeds its bound {b}")));
                }
                n
            }
            ArrayKind::Unbounded => self.len()?,
        };
        if let BaseType::Primitive(Primitive::UInt8 | Primitive::Byte | Primitive::Char) = ty.base {
            return Ok(Value::Bytes(self.take(count)?.to_vec()));
        }
        if count > self.buf.len() - self.pos {
            return Err(self.err(format!("array of {count} elements exceeds the bytes left")));
        }
        let mut items = Vec::with_capacity(count.min(4096));
        for _ in 0..count {
            items.push(self.element(&ty.base, depth)?);
        }
        Ok(Value::Array(items))
    }

    fn message(&mut self, spec: &MsgSpec, depth: usize) -> Result<Value, CdrError> {
        if depth > MAX_DEPTH {
            return Err(self.err("messages nest too deep"));
        }
        if spec.fields.is_empty() {
            // rosidl gives an empty message one uint8 member on the wire.
            self.take(1)?;
            return Ok(Value::Struct(Vec::new()));
        }
        let mut fields = Vec::with_capacity(spec.fields.len());
        for f in &spec.fields {
            let v = self.field(&f.ty, depth)?;
            fields.push((f.name.clone(), v));
        }
        Ok(Value::Struct(fields))
    }
}

fn decode_inner(
    schema: &Schema,
    payload: &[u8],
    padding: Option<&mut Vec<usize>>,
) -> Result<Value, CdrError> {
    if payload.len() < 4 {
        return Err(CdrError {
            offset: 0,
            message: format!("{} bytes: shorter than the 4-byte encapsulation header", payload.len()),
        });
    }
    let big_endian = match (payload[0], payload[1]) {
        (0, 0) => true,
        (0, 1) => false,
        (a, b) => {
            return Err(CdrError {
                offset: 0,
                message: format!("encapsulation {a:02x} {b:02x} is not plain CDR (00 00 or 00 01)"),
            })
        }
    };
    let mut d = Decoder { buf: payload, pos: 4, big_endian, schema, padding };
    // Trailing bytes are ignored, as other readers do: rmw_fastrtps pads,
    // and for wstrings even leaves a dozen bytes of its size estimate.
    d.message(schema.root_spec(), 0)
}

/// Decodes a CDR payload (header included) of the schema's root type.
pub fn decode(schema: &Schema, payload: &[u8]) -> Result<Value, CdrError> {
    decode_inner(schema, payload, None)
}

/// Like [`decode`], also returning the byte offsets that are alignment
/// padding (their content is unspecified: Fast CDR leaves it uninitialised).
pub fn decode_with_padding(schema: &Schema, payload: &[u8]) -> Result<(Value, Vec<usize>), CdrError> {
    let mut pad = Vec::new();
    let v = decode_inner(schema, payload, Some(&mut pad))?;
    Ok((v, pad))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wstring_as_rclpy_writes_it() {
        // rclpy 9.1.2 (Fast DDS 3.2.3) serialize_message of a message
        // `uint8 a, wstring w, wstring[] ws, uint8 after` with a = 7,
        // w = "h\u{e9}\u{1F600}", ws = ["ab", ""], after = 9 (padding and
        // the 12 trailing bytes are Fast CDR's, left as they came).
        let hex = "00010000077f00000400000068000000e90000003dd8000000de00000200000002000000610000006200000000000000090c800c800c730c0000008806";
        let bytes: Vec<u8> =
            (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap()).collect();
        let schema =
            Schema::parse("wst_msgs/msg/W", "uint8 a\nwstring w\nwstring[] ws\nuint8 after\n").unwrap();
        let v = decode(&schema, &bytes).unwrap();
        assert_eq!(v.get("w").and_then(Value::as_str), Some("h\u{e9}\u{1F600}"));
        assert_eq!(
            v.get("ws"),
            Some(&Value::Array(vec![Value::String("ab".into()), Value::String(String::new())]))
        );
        assert_eq!(v.get("after"), Some(&Value::UInt(9)));
    }

    #[test]
    fn alignment_is_relative_to_the_header_and_big_endian_reads() {
        let schema = Schema::parse("p/msg/T", "uint8 a\nfloat64 b\nstring s\nint16[2] c\n").unwrap();
        let mut le = vec![0, 1, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
        le.extend_from_slice(&1.5f64.to_le_bytes());
        le.extend_from_slice(&3u32.to_le_bytes());
        le.extend_from_slice(b"hi\0");
        le.push(0);
        le.extend_from_slice(&(-2i16).to_le_bytes());
        le.extend_from_slice(&5i16.to_le_bytes());
        let (v, pad) = decode_with_padding(&schema, &le).unwrap();
        assert_eq!(v.get("a"), Some(&Value::UInt(7)));
        assert_eq!(v.get("b"), Some(&Value::Float(1.5)));
        assert_eq!(v.get("s"), Some(&Value::String("hi".into())));
        assert_eq!(v.get("c"), Some(&Value::Array(vec![Value::Int(-2), Value::Int(5)])));
        assert_eq!(pad, vec![5, 6, 7, 8, 9, 10, 11, 27]);
        let mut be = vec![0, 0, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
        be.extend_from_slice(&1.5f64.to_be_bytes());
        be.extend_from_slice(&3u32.to_be_bytes());
        be.extend_from_slice(b"hi\0");
        be.push(0);
        be.extend_from_slice(&(-2i16).to_be_bytes());
        be.extend_from_slice(&5i16.to_be_bytes());
        assert_eq!(decode(&schema, &be).unwrap(), v);
        // Truncated and absurd lengths are errors, not panics.
        for n in 0..le.len() {
            assert!(decode(&schema, &le[..n]).is_err());
        }
        // A foreign schema that asks for more than the payload holds is an error.
        let longer =
            Schema::parse("p/msg/T", "uint8 a\nfloat64 b\nstring s\nint16[2] c\nfloat64 d\n").unwrap();
        assert!(decode(&longer, &le).is_err());
        let mut bad = le.clone();
        bad[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode(&schema, &bad).is_err());
    }
}
