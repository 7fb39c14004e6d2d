//! ROS 2 message definitions (`ros2msg` schema text, as stored in MCAP schemas and
//! `message_definitions` tables): parsing into a compiled [`Schema`] that drives CDR decoding.
//!
//! The text format is the concatenated `.msg` form that `ros2 bag` and `rosbags` write: the root
//! type's fields first, then one section per dependency, each introduced by a line of `=` and a
//! `MSG: pkg/Type` line. Constants (`uint8 FOO=1`) are skipped, default values are ignored,
//! arrays may be unbounded (`T[]`), bounded (`T[<=N]`) or fixed (`T[N]`), strings may be bounded
//! (`string<=N`).

use std::collections::HashMap;
use std::sync::Arc;

use crate::error::SchemaError;

/// A primitive (built-in) ROS 2 field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prim {
    /// `bool`, one byte.
    Bool,
    /// `byte` (octet), one byte.
    Byte,
    /// `char`, one byte.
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
    /// `string` (UTF-8, bounded or not).
    String,
    /// `wstring` (UTF-16 code units in CDR).
    WString,
}

impl Prim {
    /// Parses a primitive type name (`float64`, `string<=10`, …); `None` for message types.
    pub fn parse(name: &str) -> Option<Prim> {
        let base = name.split("<=").next().unwrap_or(name);
        Some(match base {
            "bool" => Prim::Bool,
            "byte" | "octet" => Prim::Byte,
            "char" => Prim::Char,
            "int8" => Prim::I8,
            "uint8" => Prim::U8,
            "int16" => Prim::I16,
            "uint16" => Prim::U16,
            "int32" => Prim::I32,
            "uint32" => Prim::U32,
            "int64" => Prim::I64,
            "uint64" => Prim::U64,
            "float32" => Prim::F32,
            "float64" => Prim::F64,
            "string" => Prim::String,
            "wstring" => Prim::WString,
            _ => return None,
        })
    }

    /// Size in bytes (and CDR alignment) of a fixed-size primitive; 4 for the string length.
    pub fn size(self) -> usize {
        match self {
            Prim::Bool | Prim::Byte | Prim::Char | Prim::I8 | Prim::U8 => 1,
            Prim::I16 | Prim::U16 => 2,
            Prim::I32 | Prim::U32 | Prim::F32 | Prim::String | Prim::WString => 4,
            Prim::I64 | Prim::U64 | Prim::F64 => 8,
        }
    }

    /// The name as written in a `.msg` file.
    pub fn name(self) -> &'static str {
        match self {
            Prim::Bool => "bool",
            Prim::Byte => "byte",
            Prim::Char => "char",
            Prim::I8 => "int8",
            Prim::U8 => "uint8",
            Prim::I16 => "int16",
            Prim::U16 => "uint16",
            Prim::I32 => "int32",
            Prim::U32 => "uint32",
            Prim::I64 => "int64",
            Prim::U64 => "uint64",
            Prim::F32 => "float32",
            Prim::F64 => "float64",
            Prim::String => "string",
            Prim::WString => "wstring",
        }
    }
}

/// The element type of a field: a primitive or a message (index into [`Schema::defs`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    /// A built-in type.
    Prim(Prim),
    /// A nested message, by index into [`Schema::defs`].
    Msg(usize),
}

/// How many elements a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArrayKind {
    /// One value.
    Single,
    /// `T[N]`: exactly N values, no length prefix.
    Fixed(usize),
    /// `T[]`: a `uint32` count, then the values.
    Unbounded,
    /// `T[<=N]`: like unbounded, with at most N values.
    Bounded(usize),
}

/// One field of a message definition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldDef {
    /// The field name.
    pub name: String,
    /// The element type.
    pub ty: FieldType,
    /// Scalar or array.
    pub array: ArrayKind,
}

/// One message definition (`pkg/Type`) with its fields in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MsgDef {
    /// Canonical name, `pkg/msg/Type`.
    pub name: String,
    /// Fields in declaration order (constants excluded).
    pub fields: Vec<FieldDef>,
}

impl MsgDef {
    /// The index of field `name`, if any.
    pub fn field_index(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|f| f.name == name)
    }
}

/// A compiled message schema: the root definition plus every nested one it uses.
#[derive(Debug, Clone)]
pub struct Schema {
    /// All definitions; nested fields refer to them by index.
    pub defs: Vec<Arc<MsgDef>>,
    /// Index of the root type in `defs`.
    pub root: usize,
}

/// Canonical `pkg/msg/Type` for `pkg/Type`, `pkg/msg/Type`, or a bare `Type` inside `pkg`.
pub fn canonical_type(name: &str, context_pkg: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [t] if *t == "Header" => "std_msgs/msg/Header".to_string(),
        [t] => format!("{context_pkg}/msg/{t}"),
        [p, t] => format!("{p}/msg/{t}"),
        [p, kind, t] => format!("{p}/{kind}/{t}"),
        _ => name.to_string(),
    }
}

fn package_of(canonical: &str) -> &str {
    canonical.split('/').next().unwrap_or("")
}

struct RawField {
    type_name: String,
    array: ArrayKind,
    name: String,
    line: usize,
}

fn parse_section(body: &str, first_line: usize) -> Result<Vec<RawField>, SchemaError> {
    let mut fields = Vec::new();
    for (i, raw_line) in body.lines().enumerate() {
        let line_no = first_line + i;
        let line = match raw_line.find('#') {
            Some(p) => &raw_line[..p],
            None => raw_line,
        }
        .trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.splitn(2, char::is_whitespace);
        let ty = parts.next().unwrap_or("");
        let rest = parts.next().unwrap_or("").trim();
        if rest.is_empty() {
            return Err(SchemaError::Syntax {
                line: line_no,
                text: raw_line.to_string(),
                problem: "a field needs a type and a name".into(),
            });
        }
        let name_token = rest.split_whitespace().next().unwrap_or("");
        if name_token.contains('=')
            || rest.starts_with('=')
            || rest
                .split_whitespace()
                .nth(1)
                .is_some_and(|t| t.starts_with('='))
        {
            continue; // a constant
        }
        let (type_name, array) = match ty.find('[') {
            Some(open) => {
                let close =
                    ty.rfind(']')
                        .filter(|&c| c > open)
                        .ok_or_else(|| SchemaError::Syntax {
                            line: line_no,
                            text: raw_line.to_string(),
                            problem: "unclosed array bracket".into(),
                        })?;
                let inner = &ty[open + 1..close];
                let array = if inner.is_empty() {
                    ArrayKind::Unbounded
                } else if let Some(n) = inner.strip_prefix("<=") {
                    ArrayKind::Bounded(n.trim().parse().map_err(|_| SchemaError::Syntax {
                        line: line_no,
                        text: raw_line.to_string(),
                        problem: format!("bad array bound {inner:?}"),
                    })?)
                } else {
                    ArrayKind::Fixed(inner.trim().parse().map_err(|_| SchemaError::Syntax {
                        line: line_no,
                        text: raw_line.to_string(),
                        problem: format!("bad array size {inner:?}"),
                    })?)
                };
                (ty[..open].to_string(), array)
            }
            None => (ty.to_string(), ArrayKind::Single),
        };
        fields.push(RawField {
            type_name,
            array,
            name: name_token.to_string(),
            line: line_no,
        });
    }
    Ok(fields)
}

impl Schema {
    /// Parses `ros2msg` schema text for root type `type_name` (`pkg/msg/Type` or `pkg/Type`).
    pub fn parse(type_name: &str, text: &str) -> Result<Schema, SchemaError> {
        let root_name = canonical_type(type_name, "");
        // Split into sections.
        let mut sections: Vec<(String, String, usize)> = Vec::new();
        let mut current_name = root_name.clone();
        let mut current_body = String::new();
        let mut current_start = 1;
        for (i, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.len() >= 3 && t.chars().all(|c| c == '=') {
                sections.push((
                    std::mem::take(&mut current_name),
                    std::mem::take(&mut current_body),
                    current_start,
                ));
                current_start = i + 2;
                continue;
            }
            if let Some(n) = t.strip_prefix("MSG:") {
                current_name = canonical_type(n.trim(), "");
                current_start = i + 2;
                continue;
            }
            current_body.push_str(line);
            current_body.push('\n');
        }
        sections.push((current_name, current_body, current_start));
        let mut raw: HashMap<String, (Vec<RawField>, usize)> = HashMap::new();
        for (name, body, start) in sections {
            if name.is_empty() {
                if body.trim().is_empty() {
                    continue;
                }
                return Err(SchemaError::Syntax {
                    line: start,
                    text: body.lines().next().unwrap_or("").to_string(),
                    problem: "a section after a separator line has no `MSG: pkg/Type` line".into(),
                });
            }
            let fields = parse_section(&body, start)?;
            raw.entry(name).or_insert((fields, start));
        }
        let mut defs: Vec<Arc<MsgDef>> = Vec::new();
        let mut index: HashMap<String, usize> = HashMap::new();
        let mut resolving: Vec<String> = Vec::new();
        let root = resolve(&root_name, &raw, &mut defs, &mut index, &mut resolving)?;
        Ok(Schema { defs, root })
    }

    /// The root definition.
    pub fn root_def(&self) -> &Arc<MsgDef> {
        &self.defs[self.root]
    }
}

fn resolve(
    name: &str,
    raw: &HashMap<String, (Vec<RawField>, usize)>,
    defs: &mut Vec<Arc<MsgDef>>,
    index: &mut HashMap<String, usize>,
    resolving: &mut Vec<String>,
) -> Result<usize, SchemaError> {
    if let Some(&i) = index.get(name) {
        return Ok(i);
    }
    if resolving.iter().any(|r| r == name) {
        return Err(SchemaError::Recursive {
            type_name: name.to_string(),
        });
    }
    let (raw_fields, _) = raw
        .get(name)
        .ok_or_else(|| SchemaError::MissingDefinition {
            type_name: name.to_string(),
            needed_by: resolving.last().cloned().unwrap_or_default(),
        })?;
    resolving.push(name.to_string());
    let pkg = package_of(name).to_string();
    let mut fields = Vec::with_capacity(raw_fields.len());
    for f in raw_fields {
        let ty = match Prim::parse(&f.type_name) {
            Some(p) => FieldType::Prim(p),
            None => {
                let nested = canonical_type(&f.type_name, &pkg);
                if !nested.contains('/') || nested.starts_with("/msg/") {
                    return Err(SchemaError::Syntax {
                        line: f.line,
                        text: f.type_name.clone(),
                        problem: "unknown field type".into(),
                    });
                }
                FieldType::Msg(resolve(&nested, raw, defs, index, resolving)?)
            }
        };
        fields.push(FieldDef {
            name: f.name.clone(),
            ty,
            array: f.array,
        });
    }
    resolving.pop();
    let i = defs.len();
    defs.push(Arc::new(MsgDef {
        name: name.to_string(),
        fields,
    }));
    index.insert(name.to_string(), i);
    Ok(i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_nested_arrays_constants_and_bounds() {
        let text = "std_msgs/Header header\nuint8 A=1\nstring B = \"x\"\nfloat32[] ranges\nfloat64[9] k\nint8[<=3] small\nstring<=5 name\nint32 with_default 7\n================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
        let s = Schema::parse("pkg/msg/T", text).unwrap();
        let root = s.root_def();
        let names: Vec<&str> = root.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(
            names,
            ["header", "ranges", "k", "small", "name", "with_default"]
        );
        assert_eq!(root.fields[2].array, ArrayKind::Fixed(9));
        assert_eq!(root.fields[3].array, ArrayKind::Bounded(3));
        assert_eq!(root.fields[4].ty, FieldType::Prim(Prim::String));
        let FieldType::Msg(h) = root.fields[0].ty else {
            panic!()
        };
        assert_eq!(s.defs[h].name, "std_msgs/msg/Header");
    }

    #[test]
    fn missing_definition_is_named() {
        let err = Schema::parse("a/msg/B", "c/D d\n").unwrap_err();
        assert!(err.to_string().contains("c/msg/D"), "{err}");
    }
}
