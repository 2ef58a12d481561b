//! A CDR payload decoded by the [`Schema`] its MCAP channel carries, for message types whose
//! layout changes between versions (px4_msgs): every field in wire order, each aligned to its
//! own size relative to the end of the 4-byte encapsulation header (little- or big-endian as
//! the header says, [`crate::decode::cdr::Cdr`]); fields are then found by name ([`Schema::field`]).

use crate::decode::cdr::{Cdr, CdrError};
use crate::decode::ros2msg::{Arity, Base, FieldPath, FieldType, Primitive, Schema};

/// A decoded field.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// `bool`.
    Bool(bool),
    /// Signed integers.
    Int(i64),
    /// Unsigned integers, `byte` and `char`.
    UInt(u64),
    /// `float32` (widened exactly) and `float64`.
    Float(f64),
    /// `string`.
    Str(String),
    /// A fixed array or a sequence.
    Array(Vec<Value>),
    /// A nested message: its fields in definition order.
    Struct(Vec<Value>),
}

impl Value {
    /// The number, if it is one (a bool is 0 or 1; large integers lose precision).
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Bool(b) => Some(f64::from(u8::from(b))),
            Value::Int(i) => Some(i as f64),
            Value::UInt(u) => Some(u as f64),
            Value::Float(f) => Some(f),
            _ => None,
        }
    }

    /// The integer, if it is one that fits an i64.
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Bool(b) => Some(i64::from(b)),
            Value::Int(i) => Some(i),
            Value::UInt(u) => i64::try_from(u).ok(),
            _ => None,
        }
    }

    /// The elements, if it is an array or sequence.
    pub fn as_array(&self) -> Option<&[Value]> {
        match self {
            Value::Array(v) => Some(v),
            _ => None,
        }
    }

    /// The field at `path` of this (root) message.
    pub fn get(&self, path: &FieldPath) -> Option<&Value> {
        path.indices.iter().try_fold(self, |v, &i| match v {
            Value::Struct(fields) => fields.get(i),
            _ => None,
        })
    }
}

/// Why a payload does not decode by its schema: the field (`a.b[2]`) and the cause.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}{cause}", if field.is_empty() { String::new() } else { format!("field `{field}`: ") })]
pub struct DecodeError {
    /// The field being read (empty: the encapsulation header).
    pub field: String,
    /// What went wrong.
    #[source]
    pub cause: CdrError,
}

impl From<CdrError> for DecodeError {
    fn from(cause: CdrError) -> Self {
        DecodeError {
            field: String::new(),
            cause,
        }
    }
}

impl DecodeError {
    /// The error inside `outer` (a field name or an `[index]`).
    fn inside(mut self, outer: &str) -> Self {
        self.field = match (self.field.is_empty(), self.field.starts_with('[')) {
            (true, _) => outer.to_string(),
            (false, true) => format!("{outer}{}", self.field),
            (false, false) => format!("{outer}.{}", self.field),
        };
        self
    }
}

/// Decodes a whole CDR payload (with its encapsulation header) as the schema's root type.
pub fn decode(schema: &Schema, data: &[u8]) -> Result<Value, DecodeError> {
    let mut d = Decoder {
        schema,
        cdr: Cdr::new(data)?,
    };
    d.message(0)
}

struct Decoder<'s, 'a> {
    schema: &'s Schema,
    cdr: Cdr<'a>,
}

impl Decoder<'_, '_> {
    fn message(&mut self, m: usize) -> Result<Value, DecodeError> {
        let fields = &self.schema.messages[m].fields;
        let mut out = Vec::with_capacity(fields.len());
        for f in fields {
            out.push(self.field(&f.ty).map_err(|e| e.inside(&f.name))?);
        }
        Ok(Value::Struct(out))
    }

    fn field(&mut self, ty: &FieldType) -> Result<Value, DecodeError> {
        match ty.arity {
            Arity::Single => self.element(&ty.base),
            Arity::Fixed(n) => self.elements(&ty.base, n),
            Arity::Sequence { max } => {
                let n = self.cdr.u32()?;
                if max.is_some_and(|b| n as usize > b) {
                    return Err(CdrError::OverBound {
                        len: n,
                        bound: max.unwrap_or(0),
                    }
                    .into());
                }
                // Every element takes at least a byte: a larger count is corruption.
                if n as usize > self.cdr.remaining() {
                    return Err(CdrError::BadLength(n).into());
                }
                self.elements(&ty.base, n as usize)
            }
        }
    }

    fn elements(&mut self, base: &Base, n: usize) -> Result<Value, DecodeError> {
        let mut out = Vec::with_capacity(n.min(self.cdr.remaining()));
        for i in 0..n {
            out.push(
                self.element(base)
                    .map_err(|e| e.inside(&format!("[{i}]")))?,
            );
        }
        Ok(Value::Array(out))
    }

    fn element(&mut self, base: &Base) -> Result<Value, DecodeError> {
        let c = &mut self.cdr;
        Ok(match *base {
            Base::Message(m) => return self.message(m),
            Base::Primitive(p) => match p {
                Primitive::Bool => Value::Bool(c.u8()? != 0),
                Primitive::Byte | Primitive::Char | Primitive::U8 => Value::UInt(c.u8()?.into()),
                Primitive::I8 => Value::Int(c.i8()?.into()),
                Primitive::I16 => Value::Int(c.i16()?.into()),
                Primitive::U16 => Value::UInt(c.u16()?.into()),
                Primitive::I32 => Value::Int(c.i32()?.into()),
                Primitive::U32 => Value::UInt(c.u32()?.into()),
                Primitive::I64 => Value::Int(c.i64()?),
                Primitive::U64 => Value::UInt(c.u64()?),
                Primitive::F32 => Value::Float(c.f32()?.into()),
                Primitive::F64 => Value::Float(c.f64()?),
                Primitive::String => Value::Str(c.string()?),
                Primitive::WString => return Err(CdrError::Unsupported("wstring").into()),
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "\
uint8 a
float64 b
uint16 c
string s
int32[] seq
float32[2] f
Inner[<=2] inner
uint64 last
===
MSG: t/Inner
int8 k
float64 v
";

    /// The message above, byte by byte, with its padding (offsets from the header's end).
    fn bytes(little: bool) -> Vec<u8> {
        let mut b = vec![0x00, u8::from(little), 0, 0];
        let put = |b: &mut Vec<u8>, v: &[u8]| {
            let mut v = v.to_vec();
            if !little {
                v.reverse();
            }
            b.extend_from_slice(&v);
        };
        b.push(7); // a at 0
        b.extend_from_slice(&[0; 7]); // pad to 8
        put(&mut b, &2.5f64.to_le_bytes()); // b at 8
        put(&mut b, &513u16.to_le_bytes()); // c at 16
        b.extend_from_slice(&[0; 2]); // pad to 20
        put(&mut b, &3u32.to_le_bytes()); // s: length 3 with the NUL, at 20
        b.extend_from_slice(b"hi\0"); // 24..27
        b.push(0); // pad to 28
        put(&mut b, &2u32.to_le_bytes()); // seq count at 28
        put(&mut b, &(-1i32).to_le_bytes()); // 32
        put(&mut b, &5i32.to_le_bytes()); // 36
        put(&mut b, &1.5f32.to_le_bytes()); // f at 40
        put(&mut b, &(-2.0f32).to_le_bytes()); // 44
        put(&mut b, &1u32.to_le_bytes()); // inner count at 48
        b.push(0xfe); // k = -2 at 52
        b.extend_from_slice(&[0; 3]); // pad to 56
        put(&mut b, &0.25f64.to_le_bytes()); // v at 56
        put(&mut b, &(u64::MAX - 1).to_le_bytes()); // last at 64
        b
    }

    fn schema() -> Schema {
        Schema::parse("t/msg/Outer", TEXT.as_bytes()).unwrap()
    }

    #[test]
    fn decodes_every_kind_of_field_with_alignment_in_both_byte_orders() {
        let s = schema();
        for little in [true, false] {
            let v = decode(&s, &bytes(little)).unwrap();
            let get = |p: &str| v.get(&s.field(p).unwrap()).unwrap().clone();
            assert_eq!(get("a"), Value::UInt(7));
            assert_eq!(get("b"), Value::Float(2.5));
            assert_eq!(get("c"), Value::UInt(513));
            assert_eq!(get("s"), Value::Str("hi".into()));
            assert_eq!(
                get("seq"),
                Value::Array(vec![Value::Int(-1), Value::Int(5)])
            );
            assert_eq!(
                get("f"),
                Value::Array(vec![Value::Float(1.5), Value::Float(-2.0)])
            );
            assert_eq!(
                get("inner"),
                Value::Array(vec![Value::Struct(vec![
                    Value::Int(-2),
                    Value::Float(0.25)
                ])])
            );
            assert_eq!(get("last"), Value::UInt(u64::MAX - 1));
        }
    }

    #[test]
    fn every_truncation_is_an_error_naming_the_field() {
        let s = schema();
        let full = bytes(true);
        for n in 0..full.len() {
            let e = decode(&s, &full[..n]).unwrap_err();
            if n >= 4 {
                assert!(!e.field.is_empty(), "{n}: {e}");
            }
        }
        // Cut inside the nested element's v (header 4 + 56 + 3 bytes).
        let e = decode(&s, &full[..63]).unwrap_err();
        assert_eq!(e.field, "inner[0].v");
        assert!(matches!(e.cause, CdrError::Truncated { .. }));
        assert!(e.to_string().starts_with("field `inner[0].v`: "), "{e}");
    }

    #[test]
    fn implausible_counts_and_bounds_are_errors() {
        let s = schema();
        let mut b = bytes(true);
        b[4 + 28..4 + 32].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = decode(&s, &b).unwrap_err();
        assert_eq!(e.field, "seq");
        assert_eq!(e.cause, CdrError::BadLength(u32::MAX));
        let mut b = bytes(true);
        b[4 + 48..4 + 52].copy_from_slice(&3u32.to_le_bytes());
        let e = decode(&s, &b).unwrap_err();
        assert_eq!(e.cause, CdrError::OverBound { len: 3, bound: 2 });
        let w = Schema::parse("t/W", b"wstring w\n").unwrap();
        let e = decode(&w, &[0, 1, 0, 0, 1, 0, 0, 0]).unwrap_err();
        assert_eq!(
            (e.field.as_str(), e.cause),
            ("w", CdrError::Unsupported("wstring"))
        );
        let e = decode(&w, &[9, 9, 0, 0]).unwrap_err();
        assert_eq!(e.to_string(), "unsupported CDR encapsulation 0x09 0x09");
    }
}
