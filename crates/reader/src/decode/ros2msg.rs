//! ROS 2 `.msg` schema text (MCAP schema encoding `ros2msg`) → a resolved message definition
//! that [`crate::decode::dyncdr`] decodes CDR payloads with.
//!
//! The text is the root type's definition, then each type it depends on after a line of `=`
//! characters and a `MSG: pkg/Name` header — the format rosbag2 and mcap-ros2-support write.
//! A line is a field `TYPE NAME [DEFAULT]`, a constant `TYPE NAME=VALUE` (skipped) or empty;
//! `#` starts a comment. `TYPE` is a primitive (`bool byte char int8 … uint64 float32 float64
//! string wstring`, strings optionally bounded `string<=N`), a message type (`pkg/Name`,
//! `pkg/msg/Name`, or `Name` in the same package), optionally followed by `[N]` (fixed array),
//! `[]` (sequence) or `[<=N]` (bounded sequence). `builtin_interfaces/Time` and `Duration`
//! are known without a definition.

use std::collections::BTreeMap;

/// Deepest nesting of message types accepted (guards the decoder's recursion).
pub const MAX_DEPTH: usize = 32;

/// Why a schema text could not be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SchemaError {
    /// The text is not UTF-8.
    #[error("schema text is not UTF-8")]
    NotUtf8,
    /// A line that is neither a field, a constant, a comment nor a section header.
    #[error("{message}: line {line}: {reason}: `{text}`")]
    BadLine {
        /// The message type the line belongs to.
        message: String,
        /// 1-based line number in the schema text.
        line: usize,
        /// The line.
        text: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A field whose message type has no definition in the text.
    #[error("{message}: field `{field}`: type `{ty}` has no definition (no `MSG: {ty}` section)")]
    UnknownType {
        /// The message type with the field.
        message: String,
        /// The field.
        field: String,
        /// The type as resolved.
        ty: String,
    },
    /// A schema in another encoding than `ros2msg`.
    #[error("{message}: schema encoding `{encoding}` (only ros2msg text is read)")]
    Encoding {
        /// The schema name.
        message: String,
        /// Its encoding.
        encoding: String,
    },
    /// A schema without definition text.
    #[error("{message}: the schema has no definition text (dgkf reads the field layout from it)")]
    Empty {
        /// The schema name.
        message: String,
    },
    /// Types that contain themselves, or nest deeper than [`MAX_DEPTH`].
    #[error("{message}: message types recursive or nested deeper than {MAX_DEPTH}")]
    TooDeep {
        /// The message type where it was found.
        message: String,
    },
    /// A field the caller needs is not in the definition (or has the wrong type).
    #[error("{message}: field `{field}` {reason}")]
    Field {
        /// The root message type.
        message: String,
        /// The field's path (`a.b`).
        field: String,
        /// What is wrong: missing, or the type it has.
        reason: String,
    },
}

/// A primitive field type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Primitive {
    /// `bool` (1 byte).
    Bool,
    /// `byte` (1 byte, unsigned).
    Byte,
    /// `char` (1 byte).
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
    /// `string` / `string<=N` (a u32 length with the NUL, then the bytes).
    String,
    /// `wstring` (not decodable: an error when a message reaches it).
    WString,
}

/// The primitive types by their `.msg` keyword.
const KEYWORDS: [(&str, Primitive); 15] = [
    ("bool", Primitive::Bool),
    ("byte", Primitive::Byte),
    ("char", Primitive::Char),
    ("int8", Primitive::I8),
    ("uint8", Primitive::U8),
    ("int16", Primitive::I16),
    ("uint16", Primitive::U16),
    ("int32", Primitive::I32),
    ("uint32", Primitive::U32),
    ("int64", Primitive::I64),
    ("uint64", Primitive::U64),
    ("float32", Primitive::F32),
    ("float64", Primitive::F64),
    ("string", Primitive::String),
    ("wstring", Primitive::WString),
];

impl Primitive {
    fn parse(s: &str) -> Option<Primitive> {
        KEYWORDS.iter().find(|(k, _)| *k == s).map(|(_, p)| *p)
    }

    /// The `.msg` keyword.
    pub fn keyword(self) -> &'static str {
        KEYWORDS
            .iter()
            .find(|(_, p)| *p == self)
            .map_or("?", |(k, _)| k)
    }

    /// Is it a number (integers, floats, bool, byte and char count)?
    pub fn is_numeric(self) -> bool {
        !matches!(self, Primitive::String | Primitive::WString)
    }
}

/// What one element of a field is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Base {
    /// A primitive.
    Primitive(Primitive),
    /// A message type: its index in [`Schema::messages`].
    Message(usize),
}

/// How many elements a field has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arity {
    /// One.
    Single,
    /// A fixed array `T[N]` (no length on the wire).
    Fixed(usize),
    /// A sequence `T[]` or `T[<=N]` (a u32 count on the wire, then the elements).
    Sequence {
        /// The bound N of `T[<=N]`.
        max: Option<usize>,
    },
}

/// A field's type.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldType {
    /// The element type.
    pub base: Base,
    /// Single, array or sequence.
    pub arity: Arity,
}

/// One field.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    /// Its name.
    pub name: String,
    /// Its type.
    pub ty: FieldType,
}

/// One message type: its full name (`pkg/Name`) and fields in wire order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    /// `pkg/Name`.
    pub name: String,
    /// The fields (constants are not fields).
    pub fields: Vec<Field>,
}

/// A resolved schema: the root message type (index 0) and every type it uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Schema {
    /// Message types; `messages[0]` is the root.
    pub messages: Vec<Message>,
}

/// A field reached by name from the root: the field index at each level and its type.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldPath {
    /// Field indices, outermost first.
    pub indices: Vec<usize>,
    /// The field's type.
    pub ty: FieldType,
}

/// A field type as written, before message names are resolved.
struct RawField {
    name: String,
    base: RawBase,
    arity: Arity,
    line: usize,
    text: String,
}

enum RawBase {
    Primitive(Primitive),
    Message(String),
}

/// `pkg/msg/Name` → `pkg/Name`; `Name` → `{package}/Name`.
fn normalise(name: &str, package: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [n] => format!("{package}/{n}"),
        [p, "msg", n] => format!("{p}/{n}"),
        _ => name.to_string(),
    }
}

fn package_of(name: &str) -> &str {
    name.split('/').next().unwrap_or("")
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next().is_some_and(|f| f.is_ascii_alphabetic())
        && c.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn is_type_name(s: &str) -> bool {
    !s.is_empty()
        && s.split('/').all(|p| {
            p.chars().next().is_some_and(|f| f.is_ascii_alphabetic())
                && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
}

/// Parses a type token: `T`, `T[N]`, `T[]`, `T[<=N]`, with `T` maybe `string<=N`.
fn parse_type(token: &str, package: &str) -> Result<(RawBase, Arity), &'static str> {
    let (base, arity) = match token.strip_suffix(']') {
        Some(head) => {
            let open = head.rfind('[').ok_or("unbalanced `]` in the type")?;
            let inside = &head[open + 1..];
            let arity = if inside.is_empty() {
                Arity::Sequence { max: None }
            } else if let Some(n) = inside.strip_prefix("<=") {
                Arity::Sequence {
                    max: Some(n.parse().map_err(|_| "bad sequence bound")?),
                }
            } else {
                Arity::Fixed(inside.parse().map_err(|_| "bad array length")?)
            };
            (&head[..open], arity)
        }
        None => (token, Arity::Single),
    };
    // Bounded strings: the bound is not checked on decode (the length is on the wire).
    let unbounded = match base.split_once("<=") {
        Some((s @ ("string" | "wstring"), n)) if n.parse::<usize>().is_ok() => s,
        Some(_) => return Err("bad string bound"),
        None => base,
    };
    if let Some(p) = Primitive::parse(unbounded) {
        return Ok((RawBase::Primitive(p), arity));
    }
    if !is_type_name(unbounded) {
        return Err("not a type name");
    }
    Ok((RawBase::Message(normalise(unbounded, package)), arity))
}

/// One line of a definition: a field, or None for a constant, comment or empty line.
fn parse_line(line: &str, package: &str) -> Result<Option<(String, RawBase, Arity)>, &'static str> {
    let code = line.split('#').next().unwrap_or("").trim();
    if code.is_empty() {
        return Ok(None);
    }
    let (ty, rest) = match code.split_once(char::is_whitespace) {
        Some((t, r)) => (t, r.trim()),
        None => return Err("a type without a name"),
    };
    // A constant: `TYPE NAME=VALUE` (the value may hold anything; it is not needed).
    if rest.contains('=') {
        return Ok(None);
    }
    let name = rest.split_whitespace().next().unwrap_or("");
    if !is_identifier(name) {
        return Err("not a field name");
    }
    let (base, arity) = parse_type(ty, package)?;
    Ok(Some((name.to_string(), base, arity)))
}

/// Is the line a section separator (`====…`)?
fn is_separator(line: &str) -> bool {
    let t = line.trim();
    t.len() >= 3 && t.bytes().all(|b| b == b'=')
}

/// Splits the text into (type name, fields as written) per section.
fn sections(text: &str, root: &str) -> Result<Vec<(String, Vec<RawField>)>, SchemaError> {
    let mut out: Vec<(String, Vec<RawField>)> = vec![(root.to_string(), Vec::new())];
    let mut expect_header = false;
    for (i, line) in text.lines().enumerate() {
        let bad = |reason, message: &str| SchemaError::BadLine {
            message: message.to_string(),
            line: i + 1,
            text: line.trim().to_string(),
            reason,
        };
        if is_separator(line) {
            expect_header = true;
            continue;
        }
        if expect_header {
            let code = line.split('#').next().unwrap_or("").trim();
            if code.is_empty() {
                continue;
            }
            let name = code
                .strip_prefix("MSG:")
                .map(str::trim)
                .filter(|n| is_type_name(n) && n.contains('/'))
                .ok_or_else(|| bad("expected `MSG: pkg/Name` after a separator", root))?;
            out.push((normalise(name, ""), Vec::new()));
            expect_header = false;
            continue;
        }
        let Some((message, fields)) = out.last_mut() else {
            continue;
        };
        let package = package_of(message).to_string();
        if let Some((name, base, arity)) =
            parse_line(line, &package).map_err(|r| bad(r, message))?
        {
            fields.push(RawField {
                name,
                base,
                arity,
                line: i + 1,
                text: line.trim().to_string(),
            });
        }
    }
    Ok(out)
}

/// The fields of `builtin_interfaces/Time` and `Duration`, for texts that leave them out.
fn builtin(name: &str) -> Option<Vec<RawField>> {
    let field = |n: &str, p| RawField {
        name: n.to_string(),
        base: RawBase::Primitive(p),
        arity: Arity::Single,
        line: 0,
        text: String::new(),
    };
    matches!(
        name,
        "builtin_interfaces/Time" | "builtin_interfaces/Duration"
    )
    .then(|| {
        vec![
            field("sec", Primitive::I32),
            field("nanosec", Primitive::U32),
        ]
    })
}

/// Turns the sections' type names into indices, depth first from the root.
struct Resolver {
    raw: BTreeMap<String, Vec<RawField>>,
    index: BTreeMap<String, usize>,
    messages: Vec<Message>,
    in_progress: std::collections::BTreeSet<String>,
}

impl Resolver {
    fn resolve(&mut self, name: &str, depth: usize) -> Result<usize, SchemaError> {
        if self.in_progress.contains(name) || depth > MAX_DEPTH {
            return Err(SchemaError::TooDeep {
                message: name.to_string(),
            });
        }
        if let Some(&i) = self.index.get(name) {
            return Ok(i);
        }
        let raw = self.raw.remove(name).unwrap_or_default();
        let i = self.messages.len();
        self.messages.push(Message {
            name: name.to_string(),
            fields: Vec::new(),
        });
        self.in_progress.insert(name.to_string());
        let mut fields: Vec<Field> = Vec::with_capacity(raw.len());
        for f in raw {
            if fields.iter().any(|g| g.name == f.name) {
                return Err(SchemaError::BadLine {
                    message: name.to_string(),
                    line: f.line,
                    text: f.text,
                    reason: "a second field of this name",
                });
            }
            let base = match f.base {
                RawBase::Primitive(p) => Base::Primitive(p),
                RawBase::Message(ty) => {
                    let known = self.raw.contains_key(&ty)
                        || self.index.contains_key(&ty)
                        || self.in_progress.contains(&ty);
                    if !known {
                        let Some(b) = builtin(&ty) else {
                            return Err(SchemaError::UnknownType {
                                message: name.to_string(),
                                field: f.name,
                                ty,
                            });
                        };
                        self.raw.insert(ty.clone(), b);
                    }
                    Base::Message(self.resolve(&ty, depth + 1)?)
                }
            };
            fields.push(Field {
                name: f.name,
                ty: FieldType {
                    base,
                    arity: f.arity,
                },
            });
        }
        if fields.is_empty() {
            // An empty message still takes one byte on the wire (rosidl adds this member).
            fields.push(Field {
                name: "structure_needs_at_least_one_member".into(),
                ty: FieldType {
                    base: Base::Primitive(Primitive::U8),
                    arity: Arity::Single,
                },
            });
        }
        self.messages[i].fields = fields;
        self.in_progress.remove(name);
        self.index.insert(name.to_string(), i);
        Ok(i)
    }
}

impl Schema {
    /// Parses the `ros2msg` text of the schema named `root` (`pkg/msg/Name` or `pkg/Name`).
    pub fn parse(root: &str, text: &[u8]) -> Result<Schema, SchemaError> {
        let text = std::str::from_utf8(text).map_err(|_| SchemaError::NotUtf8)?;
        let root = normalise(root, "");
        let mut raw = BTreeMap::new();
        for (name, fields) in sections(text, &root)? {
            // A type defined twice: the first definition is used.
            raw.entry(name).or_insert(fields);
        }
        let mut r = Resolver {
            raw,
            index: BTreeMap::new(),
            messages: Vec::new(),
            in_progress: Default::default(),
        };
        r.resolve(&root, 0)?;
        Ok(Schema {
            messages: r.messages,
        })
    }

    /// The root message type's name (`pkg/Name`).
    pub fn name(&self) -> &str {
        &self.messages[0].name
    }

    /// A field type as the text writes it (`float32[3]`, `pkg/Name[]`, `int8[<=4]`).
    pub fn type_name(&self, ty: &FieldType) -> String {
        let base = match &ty.base {
            Base::Primitive(p) => p.keyword().to_string(),
            Base::Message(m) => self.messages.get(*m).map_or("?", |m| &m.name).to_string(),
        };
        match ty.arity {
            Arity::Single => base,
            Arity::Fixed(n) => format!("{base}[{n}]"),
            Arity::Sequence { max: None } => format!("{base}[]"),
            Arity::Sequence { max: Some(n) } => format!("{base}[<={n}]"),
        }
    }

    /// The field at `path` (`name` or `outer.inner`), if the definition has it.
    pub fn field(&self, path: &str) -> Option<FieldPath> {
        let mut message = 0;
        let mut indices = Vec::new();
        let mut parts = path.split('.').peekable();
        while let Some(part) = parts.next() {
            let (i, f) = self.messages[message]
                .fields
                .iter()
                .enumerate()
                .find(|(_, f)| f.name == part)?;
            indices.push(i);
            if parts.peek().is_none() {
                return Some(FieldPath {
                    indices,
                    ty: f.ty.clone(),
                });
            }
            match (&f.ty.base, f.ty.arity) {
                (Base::Message(m), Arity::Single) => message = *m,
                _ => return None,
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const IMU: &str = "\
# A comment line
std_msgs/Header header   # trailing comment
float64[4] orientation
float64[9] orientation_covariance # Row major about x, y, z axes
int32 LIMIT=5
string NAME = \"x#y\"
uint8[] data
int16[<=3] few
string<=8 label
Point p 7
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: sensor_msgs/msg/Point
float64 x
";

    #[test]
    fn parses_fields_constants_comments_arrays_and_nested_types() {
        let s = Schema::parse("sensor_msgs/msg/Imu", IMU.as_bytes()).unwrap();
        assert_eq!(s.name(), "sensor_msgs/Imu");
        let names: Vec<&str> = s.messages[0]
            .fields
            .iter()
            .map(|f| f.name.as_str())
            .collect();
        assert_eq!(
            names,
            [
                "header",
                "orientation",
                "orientation_covariance",
                "data",
                "few",
                "label",
                "p"
            ]
        );
        let ty = |p: &str| s.field(p).unwrap().ty;
        assert_eq!(ty("orientation").arity, Arity::Fixed(4));
        assert_eq!(ty("data").arity, Arity::Sequence { max: None });
        assert_eq!(ty("few").arity, Arity::Sequence { max: Some(3) });
        assert_eq!(ty("label").base, Base::Primitive(Primitive::String));
        // Time has no section: the built-in definition is used.
        assert_eq!(
            ty("header.stamp.nanosec").base,
            Base::Primitive(Primitive::U32)
        );
        assert_eq!(s.field("header.frame_id").unwrap().indices, [0, 1]);
        // `Point` resolves in the root's package.
        assert_eq!(ty("p.x").base, Base::Primitive(Primitive::F64));
        assert!(s.field("header.nope").is_none());
        assert!(s.field("orientation.x").is_none());
    }

    #[test]
    fn bad_schemas_are_errors_naming_the_line_or_type() {
        let e = Schema::parse("a/B", b"flaot32 x\n").unwrap_err();
        assert!(
            matches!(&e, SchemaError::UnknownType { ty, field, .. } if ty == "a/flaot32" && field == "x"),
            "{e}"
        );
        let e = Schema::parse("a/B", b"uint8 ok\nfloat32[x] v\n").unwrap_err();
        assert!(
            matches!(
                e,
                SchemaError::BadLine {
                    line: 2,
                    reason: "bad array length",
                    ..
                }
            ),
            "{e}"
        );
        for text in [
            "int32\n",
            "int32 9x\n",
            "int32[ x\n",
            "a b c/ d\n",
            "x/ y\n",
        ] {
            assert!(Schema::parse("a/B", text.as_bytes()).is_err(), "{text}");
        }
        let e = Schema::parse("a/B", b"C c\n===\nMSG: a/C\nB b\n").unwrap_err();
        assert!(matches!(e, SchemaError::TooDeep { .. }), "{e}");
        let e = Schema::parse("a/B", b"int8 x\n====\nnot a header\n").unwrap_err();
        assert!(matches!(e, SchemaError::BadLine { line: 3, .. }), "{e}");
        let e = Schema::parse("a/B", b"int8 x\nint16 x\n").unwrap_err();
        assert!(matches!(e, SchemaError::BadLine { line: 2, .. }), "{e}");
        assert_eq!(
            Schema::parse("a/B", &[0xff, 0xfe]).unwrap_err(),
            SchemaError::NotUtf8
        );
    }

    #[test]
    fn a_deep_chain_of_types_is_refused() {
        let mut text = String::from("a/T0 t\n");
        for i in 0..=MAX_DEPTH {
            text += &format!("===\nMSG: a/T{i}\na/T{} t\n", i + 1);
        }
        text += &format!("===\nMSG: a/T{}\nint8 x\n", MAX_DEPTH + 1);
        let e = Schema::parse("a/R", text.as_bytes()).unwrap_err();
        assert!(matches!(e, SchemaError::TooDeep { .. }), "{e}");
    }

    #[test]
    fn an_empty_message_has_its_one_byte_member() {
        let s = Schema::parse("std_msgs/msg/Empty", b"# nothing\n").unwrap();
        assert_eq!(s.messages[0].fields.len(), 1);
    }
}
