//! CDR (XCDR1, as ROS 2 writes it) reading and writing, and schema-driven decoding into
//! dynamic [`Value`]s.
//!
//! Every message starts with a 4-byte encapsulation header (`00 01 00 00` little endian,
//! `00 00 00 00` big endian). Each primitive is aligned to its own size (8 for 64-bit types),
//! measured from the end of that header. Strings are a `uint32` length including the NUL, the
//! bytes, and the NUL. Sequences are a `uint32` count and the elements; fixed arrays have no count.

use std::sync::Arc;

use crate::error::DecodeError;
use crate::schema::{ArrayKind, FieldType, MsgDef, Prim, Schema};

/// A decoded field value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `bool`.
    Bool(bool),
    /// `int8`.
    I8(i8),
    /// `uint8`, `byte`, `char`.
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
    /// `string` / `wstring`.
    String(String),
    /// An array of `uint8`/`byte`/`char`.
    Bytes(bytes::Bytes),
    /// An array of `float32`.
    F32s(Vec<f32>),
    /// An array of `float64`.
    F64s(Vec<f64>),
    /// Any other array.
    Array(Vec<Value>),
    /// A nested message.
    Struct(Struct),
}

/// A decoded message: its definition and one value per field.
#[derive(Debug, Clone, PartialEq)]
pub struct Struct {
    /// The definition (field names and types).
    pub def: Arc<MsgDef>,
    /// Values, in the order of `def.fields`.
    pub values: Vec<Value>,
}

impl Value {
    /// The value as `f64` when it is any numeric scalar or bool.
    pub fn as_f64(&self) -> Option<f64> {
        Some(match *self {
            Value::Bool(b) => b as u8 as f64,
            Value::I8(v) => v as f64,
            Value::U8(v) => v as f64,
            Value::I16(v) => v as f64,
            Value::U16(v) => v as f64,
            Value::I32(v) => v as f64,
            Value::U32(v) => v as f64,
            Value::I64(v) => v as f64,
            Value::U64(v) => v as f64,
            Value::F32(v) => v as f64,
            Value::F64(v) => v,
            _ => return None,
        })
    }

    /// The value as `i64` when it is an integer scalar or bool.
    pub fn as_i64(&self) -> Option<i64> {
        Some(match *self {
            Value::Bool(b) => b as i64,
            Value::I8(v) => v as i64,
            Value::U8(v) => v as i64,
            Value::I16(v) => v as i64,
            Value::U16(v) => v as i64,
            Value::I32(v) => v as i64,
            Value::U32(v) => v as i64,
            Value::I64(v) => v,
            Value::U64(v) => i64::try_from(v).ok()?,
            _ => return None,
        })
    }

    /// A short name of the variant, for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::Bool(_) => "bool",
            Value::I8(_) => "int8",
            Value::U8(_) => "uint8",
            Value::I16(_) => "int16",
            Value::U16(_) => "uint16",
            Value::I32(_) => "int32",
            Value::U32(_) => "uint32",
            Value::I64(_) => "int64",
            Value::U64(_) => "uint64",
            Value::F32(_) => "float32",
            Value::F64(_) => "float64",
            Value::String(_) => "string",
            Value::Bytes(_) => "uint8[]",
            Value::F32s(_) => "float32[]",
            Value::F64s(_) => "float64[]",
            Value::Array(_) => "array",
            Value::Struct(_) => "message",
        }
    }

    /// Converts to plain JSON (for printing and tests).
    pub fn to_json(&self) -> serde_json::Value {
        use serde_json::json;
        match self {
            Value::Bool(b) => json!(b),
            Value::String(s) => json!(s),
            Value::Bytes(b) => json!(b.as_ref()),
            Value::F32s(v) => json!(v),
            Value::F64s(v) => json!(v),
            Value::Array(v) => serde_json::Value::Array(v.iter().map(Value::to_json).collect()),
            Value::Struct(s) => {
                let mut m = serde_json::Map::new();
                for (f, v) in s.def.fields.iter().zip(&s.values) {
                    m.insert(f.name.clone(), v.to_json());
                }
                serde_json::Value::Object(m)
            }
            Value::U64(v) => json!(v),
            Value::I64(v) => json!(v),
            other => json!(other.as_f64()),
        }
    }
}

impl Struct {
    /// The value of field `name`, if the definition has it.
    pub fn get(&self, name: &str) -> Option<&Value> {
        self.def.field_index(name).map(|i| &self.values[i])
    }
}

/// A reader over one CDR message with alignment relative to the encapsulation header.
pub struct CdrReader<'a> {
    buf: &'a [u8],
    /// When set, byte arrays are zero-copy slices of this buffer (which `buf` views).
    owner: Option<&'a bytes::Bytes>,
    pos: usize,
    little: bool,
}

/// The CDR encapsulation header origin: alignment is measured from here.
const ORIGIN: usize = 4;

impl<'a> CdrReader<'a> {
    /// Starts reading `buf`, checking the encapsulation header.
    pub fn new(buf: &'a [u8]) -> Result<Self, DecodeError> {
        if buf.len() < 4 {
            return Err(DecodeError::Truncated {
                field: "(encapsulation header)".into(),
                offset: 0,
                need: 4,
                len: buf.len(),
            });
        }
        let head = [buf[0], buf[1], buf[2], buf[3]];
        let little = match (head[0], head[1]) {
            (0, 1) => true,
            (0, 0) => false,
            _ => return Err(DecodeError::Encapsulation(head)),
        };
        Ok(CdrReader {
            buf,
            owner: None,
            pos: ORIGIN,
            little,
        })
    }

    /// Starts reading `buf` so that byte arrays share its storage instead of copying.
    pub fn new_shared(buf: &'a bytes::Bytes) -> Result<Self, DecodeError> {
        let mut r = Self::new(buf)?;
        r.owner = Some(buf);
        Ok(r)
    }

    /// Whether the payload is little endian.
    pub fn little_endian(&self) -> bool {
        self.little
    }

    /// The current offset in the message.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    fn align(&mut self, n: usize) {
        let rel = self.pos - ORIGIN;
        self.pos += (n - rel % n) % n;
    }

    fn take(&mut self, n: usize, field: &dyn Fn() -> String) -> Result<&'a [u8], DecodeError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(end) => {
                let s = &self.buf[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(DecodeError::Truncated {
                field: field(),
                offset: self.pos,
                need: n,
                len: self.buf.len(),
            }),
        }
    }

    fn fixed<const N: usize>(
        &mut self,
        field: &dyn Fn() -> String,
    ) -> Result<[u8; N], DecodeError> {
        self.align(N);
        let s = self.take(N, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if !self.little {
            a.reverse();
        }
        Ok(a)
    }

    /// Reads an aligned `uint32`.
    pub fn u32(&mut self, field: &dyn Fn() -> String) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.fixed::<4>(field)?))
    }

    fn count(&mut self, field: &dyn Fn() -> String, elem: usize) -> Result<usize, DecodeError> {
        let at = self.pos;
        let n = self.u32(field)? as usize;
        // Each element takes at least `elem` bytes (1 for nested messages): reject absurd counts
        // before allocating.
        if n.saturating_mul(elem.max(1)) > self.remaining() {
            return Err(DecodeError::Invalid {
                field: field(),
                offset: at,
                problem: format!(
                    "sequence count {n} needs more than the {} bytes left",
                    self.remaining()
                ),
            });
        }
        Ok(n)
    }

    fn string(&mut self, field: &dyn Fn() -> String) -> Result<String, DecodeError> {
        let at = self.pos;
        let n = self.count(field, 1)?;
        let bytes = self.take(n, field)?;
        let bytes = match bytes.split_last() {
            Some((0, rest)) => rest,
            _ => bytes, // tolerate a missing terminator
        };
        String::from_utf8(bytes.to_vec()).map_err(|e| DecodeError::Invalid {
            field: field(),
            offset: at,
            problem: format!("string is not UTF-8: {e}"),
        })
    }

    fn wstring(&mut self, field: &dyn Fn() -> String) -> Result<String, DecodeError> {
        let n = self.count(field, 2)?;
        let mut units = Vec::with_capacity(n);
        for _ in 0..n {
            units.push(u16::from_le_bytes(self.fixed::<2>(field)?));
        }
        Ok(String::from_utf16_lossy(&units))
    }

    fn prim(&mut self, p: Prim, field: &dyn Fn() -> String) -> Result<Value, DecodeError> {
        Ok(match p {
            Prim::Bool => {
                let at = self.pos;
                match self.take(1, field)?[0] {
                    0 => Value::Bool(false),
                    1 => Value::Bool(true),
                    b => {
                        return Err(DecodeError::Invalid {
                            field: field(),
                            offset: at,
                            problem: format!("bool byte is {b}, not 0 or 1"),
                        });
                    }
                }
            }
            Prim::Byte | Prim::Char | Prim::U8 => Value::U8(self.take(1, field)?[0]),
            Prim::I8 => Value::I8(self.take(1, field)?[0] as i8),
            Prim::I16 => Value::I16(i16::from_le_bytes(self.fixed(field)?)),
            Prim::U16 => Value::U16(u16::from_le_bytes(self.fixed(field)?)),
            Prim::I32 => Value::I32(i32::from_le_bytes(self.fixed(field)?)),
            Prim::U32 => Value::U32(u32::from_le_bytes(self.fixed(field)?)),
            Prim::I64 => Value::I64(i64::from_le_bytes(self.fixed(field)?)),
            Prim::U64 => Value::U64(u64::from_le_bytes(self.fixed(field)?)),
            Prim::F32 => Value::F32(f32::from_le_bytes(self.fixed(field)?)),
            Prim::F64 => Value::F64(f64::from_le_bytes(self.fixed(field)?)),
            Prim::String => Value::String(self.string(field)?),
            Prim::WString => Value::String(self.wstring(field)?),
        })
    }

    fn prim_array(
        &mut self,
        p: Prim,
        n: usize,
        field: &dyn Fn() -> String,
    ) -> Result<Value, DecodeError> {
        match p {
            Prim::U8 | Prim::Byte | Prim::Char => {
                let start = self.pos;
                let raw = self.take(n, field)?;
                Ok(Value::Bytes(match self.owner {
                    Some(o) => o.slice(start..start + n),
                    None => bytes::Bytes::copy_from_slice(raw),
                }))
            }
            Prim::F32 => {
                if n > 0 {
                    self.align(4);
                }
                let raw = self.take(n * 4, field)?;
                let v = raw
                    .chunks_exact(4)
                    .map(|c| {
                        let a = [c[0], c[1], c[2], c[3]];
                        if self.little {
                            f32::from_le_bytes(a)
                        } else {
                            f32::from_be_bytes(a)
                        }
                    })
                    .collect();
                Ok(Value::F32s(v))
            }
            Prim::F64 => {
                if n > 0 {
                    self.align(8);
                }
                let raw = self.take(n * 8, field)?;
                let v = raw
                    .chunks_exact(8)
                    .map(|c| {
                        let mut a = [0u8; 8];
                        a.copy_from_slice(c);
                        if self.little {
                            f64::from_le_bytes(a)
                        } else {
                            f64::from_be_bytes(a)
                        }
                    })
                    .collect();
                Ok(Value::F64s(v))
            }
            _ => {
                let mut v = Vec::with_capacity(n.min(self.remaining()));
                for _ in 0..n {
                    v.push(self.prim(p, field)?);
                }
                Ok(Value::Array(v))
            }
        }
    }

    /// Decodes one message of definition `def_index` of `schema`.
    pub fn read_struct(
        &mut self,
        schema: &Schema,
        def_index: usize,
        path: &str,
    ) -> Result<Struct, DecodeError> {
        let root = FieldPath {
            parent: None,
            name: path,
            index: None,
        };
        self.read_struct_at(
            schema,
            def_index,
            if path.is_empty() { None } else { Some(&root) },
        )
    }

    fn read_struct_at(
        &mut self,
        schema: &Schema,
        def_index: usize,
        path: Option<&FieldPath<'_>>,
    ) -> Result<Struct, DecodeError> {
        let def = &schema.defs[def_index];
        let render = |p: Option<&FieldPath<'_>>| p.map(FieldPath::render).unwrap_or_default();
        if def.fields.is_empty() {
            // An empty message is serialised as one placeholder byte.
            self.take(1, &|| render(path))?;
            return Ok(Struct {
                def: def.clone(),
                values: Vec::new(),
            });
        }
        let mut values = Vec::with_capacity(def.fields.len());
        for f in &def.fields {
            let here = FieldPath {
                parent: path,
                name: &f.name,
                index: None,
            };
            let field_path = || here.render();
            let n = match f.array {
                ArrayKind::Single => None,
                ArrayKind::Fixed(n) => Some(n),
                ArrayKind::Unbounded | ArrayKind::Bounded(_) => {
                    let elem = match f.ty {
                        FieldType::Prim(p) => p.size(),
                        FieldType::Msg(_) => 1,
                    };
                    let at = self.pos;
                    let n = self.count(&field_path, elem)?;
                    if let ArrayKind::Bounded(b) = f.array
                        && n > b
                    {
                        return Err(DecodeError::Invalid {
                            field: field_path(),
                            offset: at,
                            problem: format!("{n} elements exceed the bound {b}"),
                        });
                    }
                    Some(n)
                }
            };
            let v = match (f.ty, n) {
                (FieldType::Prim(p), None) => self.prim(p, &field_path)?,
                (FieldType::Prim(p), Some(n)) => self.prim_array(p, n, &field_path)?,
                (FieldType::Msg(i), None) => {
                    Value::Struct(self.read_struct_at(schema, i, Some(&here))?)
                }
                (FieldType::Msg(i), Some(n)) => {
                    let mut v = Vec::with_capacity(n.min(self.remaining()));
                    for k in 0..n {
                        let elem = FieldPath {
                            parent: path,
                            name: &f.name,
                            index: Some(k),
                        };
                        v.push(Value::Struct(self.read_struct_at(
                            schema,
                            i,
                            Some(&elem),
                        )?));
                    }
                    Value::Array(v)
                }
            };
            values.push(v);
        }
        Ok(Struct {
            def: def.clone(),
            values,
        })
    }
}

/// A field's location (`transforms[2].header.stamp`), rendered only for error messages.
struct FieldPath<'a> {
    parent: Option<&'a FieldPath<'a>>,
    name: &'a str,
    index: Option<usize>,
}

impl FieldPath<'_> {
    fn render(&self) -> String {
        let mut s = self.parent.map(FieldPath::render).unwrap_or_default();
        if !s.is_empty() {
            s.push('.');
        }
        s.push_str(self.name);
        if let Some(k) = self.index {
            s.push_str(&format!("[{k}]"));
        }
        s
    }
}

/// Decodes a whole CDR message with `schema`.
pub fn decode(schema: &Schema, data: &[u8]) -> Result<Struct, DecodeError> {
    let mut r = CdrReader::new(data)?;
    r.read_struct(schema, schema.root, "")
}

/// Like [`decode`], with byte arrays (point cloud and image data) sharing `data`'s storage.
pub fn decode_shared(schema: &Schema, data: &bytes::Bytes) -> Result<Struct, DecodeError> {
    let mut r = CdrReader::new_shared(data)?;
    r.read_struct(schema, schema.root, "")
}

/// A CDR writer: appends aligned values after the encapsulation header.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
    little: bool,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new(true)
    }
}

impl CdrWriter {
    /// A writer in little (`true`) or big endian.
    pub fn new(little: bool) -> Self {
        let mut buf = Vec::with_capacity(256);
        buf.extend_from_slice(&[0, little as u8, 0, 0]);
        CdrWriter { buf, little }
    }

    /// The finished message bytes.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        let rel = self.buf.len() - ORIGIN;
        let pad = (n - rel % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    fn put<const N: usize>(&mut self, mut le: [u8; N]) {
        self.align(N);
        if !self.little {
            le.reverse();
        }
        self.buf.extend_from_slice(&le);
    }

    /// Writes a `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }
    /// Writes a `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// Writes an `int8`.
    pub fn i8(&mut self, v: i8) {
        self.buf.push(v as u8);
    }
    /// Writes a `uint16`.
    pub fn u16(&mut self, v: u16) {
        self.put(v.to_le_bytes());
    }
    /// Writes an `int16`.
    pub fn i16(&mut self, v: i16) {
        self.put(v.to_le_bytes());
    }
    /// Writes a `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.put(v.to_le_bytes());
    }
    /// Writes an `int32`.
    pub fn i32(&mut self, v: i32) {
        self.put(v.to_le_bytes());
    }
    /// Writes a `uint64`.
    pub fn u64(&mut self, v: u64) {
        self.put(v.to_le_bytes());
    }
    /// Writes an `int64`.
    pub fn i64(&mut self, v: i64) {
        self.put(v.to_le_bytes());
    }
    /// Writes a `float32`.
    pub fn f32(&mut self, v: f32) {
        self.put(v.to_le_bytes());
    }
    /// Writes a `float64`.
    pub fn f64(&mut self, v: f64) {
        self.put(v.to_le_bytes());
    }
    /// Writes a `string`.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// Writes a sequence count.
    pub fn count(&mut self, n: usize) {
        self.u32(n as u32);
    }
    /// Writes a `uint8[]` sequence.
    pub fn bytes(&mut self, b: &[u8]) {
        self.count(b.len());
        self.buf.extend_from_slice(b);
    }
    /// Writes a `float32[]` sequence.
    pub fn f32s(&mut self, v: &[f32]) {
        self.count(v.len());
        for &x in v {
            self.f32(x);
        }
    }
    /// Writes a `float64[]` sequence (`fixed` = false) or fixed array (`fixed` = true).
    pub fn f64s(&mut self, v: &[f64], fixed: bool) {
        if !fixed {
            self.count(v.len());
        }
        for &x in v {
            self.f64(x);
        }
    }

    /// Encodes a dynamic value of definition `def_index` (the inverse of [`decode`]).
    pub fn write_struct(
        &mut self,
        schema: &Schema,
        def_index: usize,
        s: &Struct,
        path: &str,
    ) -> Result<(), DecodeError> {
        let def = &schema.defs[def_index];
        if def.fields.is_empty() {
            self.u8(0);
            return Ok(());
        }
        if s.values.len() != def.fields.len() {
            return Err(DecodeError::Field {
                type_name: def.name.clone(),
                field: path.to_string(),
                problem: format!("{} values for {} fields", s.values.len(), def.fields.len()),
            });
        }
        for (f, v) in def.fields.iter().zip(&s.values) {
            let fp = if path.is_empty() {
                f.name.clone()
            } else {
                format!("{path}.{}", f.name)
            };
            let bad = |v: &Value| DecodeError::Field {
                type_name: def.name.clone(),
                field: fp.clone(),
                problem: format!("value of kind {} does not fit", v.kind()),
            };
            let elems: Option<Vec<Value>> = match (f.array, v) {
                (ArrayKind::Single, _) => None,
                (_, Value::Bytes(b)) => Some(b.iter().map(|&x| Value::U8(x)).collect()),
                (_, Value::F32s(b)) => Some(b.iter().map(|&x| Value::F32(x)).collect()),
                (_, Value::F64s(b)) => Some(b.iter().map(|&x| Value::F64(x)).collect()),
                (_, Value::Array(a)) => Some(a.clone()),
                (_, other) => return Err(bad(other)),
            };
            match elems {
                None => self.write_one(schema, f.ty, v, &fp).map_err(|_| bad(v))?,
                Some(elems) => {
                    match f.array {
                        ArrayKind::Fixed(n) if n != elems.len() => {
                            return Err(DecodeError::Field {
                                type_name: def.name.clone(),
                                field: fp,
                                problem: format!(
                                    "fixed array needs {n} elements, got {}",
                                    elems.len()
                                ),
                            });
                        }
                        ArrayKind::Fixed(_) => {}
                        _ => self.count(elems.len()),
                    }
                    for (k, e) in elems.iter().enumerate() {
                        self.write_one(schema, f.ty, e, &format!("{fp}[{k}]"))?;
                    }
                }
            }
        }
        Ok(())
    }

    fn write_one(
        &mut self,
        schema: &Schema,
        ty: FieldType,
        v: &Value,
        path: &str,
    ) -> Result<(), DecodeError> {
        let bad = || DecodeError::Field {
            type_name: String::new(),
            field: path.to_string(),
            problem: format!("value of kind {} does not fit {ty:?}", v.kind()),
        };
        match ty {
            FieldType::Msg(i) => match v {
                Value::Struct(s) => self.write_struct(schema, i, s, path),
                _ => Err(bad()),
            },
            FieldType::Prim(p) => {
                match (p, v) {
                    (Prim::String | Prim::WString, Value::String(s)) => self.string(s),
                    (Prim::Bool, Value::Bool(b)) => self.bool(*b),
                    (Prim::F32, _) => self.f32(v.as_f64().ok_or_else(bad)? as f32),
                    (Prim::F64, _) => self.f64(v.as_f64().ok_or_else(bad)?),
                    (Prim::U8 | Prim::Byte | Prim::Char, _) => {
                        self.u8(v.as_i64().ok_or_else(bad)? as u8)
                    }
                    (Prim::I8, _) => self.i8(v.as_i64().ok_or_else(bad)? as i8),
                    (Prim::I16, _) => self.i16(v.as_i64().ok_or_else(bad)? as i16),
                    (Prim::U16, _) => self.u16(v.as_i64().ok_or_else(bad)? as u16),
                    (Prim::I32, _) => self.i32(v.as_i64().ok_or_else(bad)? as i32),
                    (Prim::U32, _) => self.u32(v.as_i64().ok_or_else(bad)? as u32),
                    (Prim::I64, _) => self.i64(v.as_i64().ok_or_else(bad)?),
                    (Prim::U64, Value::U64(x)) => self.u64(*x),
                    (Prim::U64, _) => self.u64(v.as_i64().ok_or_else(bad)? as u64),
                    _ => return Err(bad()),
                }
                Ok(())
            }
        }
    }
}

/// Encodes a dynamic value with `schema` (little endian).
pub fn encode(schema: &Schema, s: &Struct) -> Result<Vec<u8>, DecodeError> {
    let mut w = CdrWriter::new(true);
    w.write_struct(schema, schema.root, s, "")?;
    Ok(w.into_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "uint8 a\nfloat64 b\nstring s\nint16[] v\nfloat32[2] f\n";

    #[test]
    fn alignment_both_endians() {
        let schema = Schema::parse("t/msg/T", TEXT).unwrap();
        for little in [true, false] {
            let mut w = CdrWriter::new(little);
            w.u8(7);
            w.f64(1.5);
            w.string("hi");
            w.count(2);
            w.i16(-3);
            w.i16(4);
            w.f32(0.25);
            w.f32(-2.0);
            let bytes = w.into_bytes();
            // u8 at 4, pad to 8-byte alignment relative to 4: f64 at 12.
            assert_eq!(bytes.len(), 4 + 1 + 7 + 8 + 4 + 3 + 1 + 4 + 4 + 8);
            let s = decode(&schema, &bytes).unwrap();
            assert_eq!(s.get("a"), Some(&Value::U8(7)));
            assert_eq!(s.get("b"), Some(&Value::F64(1.5)));
            assert_eq!(s.get("s"), Some(&Value::String("hi".into())));
            assert_eq!(
                s.get("v"),
                Some(&Value::Array(vec![Value::I16(-3), Value::I16(4)]))
            );
            assert_eq!(s.get("f"), Some(&Value::F32s(vec![0.25, -2.0])));
            let re = encode(&schema, &s).unwrap();
            if little {
                assert_eq!(re, bytes);
            }
        }
    }

    #[test]
    fn truncation_names_field() {
        let schema = Schema::parse("t/msg/T", TEXT).unwrap();
        let mut w = CdrWriter::new(true);
        w.u8(1);
        let bytes = w.into_bytes();
        let err = decode(&schema, &bytes).unwrap_err();
        assert!(err.to_string().contains("`b`"), "{err}");
    }
}
