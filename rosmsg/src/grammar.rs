//! The `.msg` grammar of ROS 1 and ROS 2, and the concatenated schema text MCAP and bags carry.
//!
//! ```
//! use rosmsg::grammar::{parse_schema, Dialect};
//! let text = "Header header\nfloat64[] position\n\
//!     ================================================================================\n\
//!     MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n";
//! let s = parse_schema("sensor_msgs/JointState", text, Dialect::Ros1).unwrap();
//! assert_eq!(s.root, "sensor_msgs/JointState");
//! assert_eq!(s.defs["sensor_msgs/JointState"].fields[0].ty.base, rosmsg::grammar::Base::Complex("std_msgs/Header".into()));
//! ```

use crate::SchemaError;
use std::collections::BTreeMap;

/// Which ROS generation wrote a definition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dialect {
    /// ROS 1 (`ros1msg`): `time`, `duration`, `Header` shorthand, `byte` = int8, `char` = uint8.
    Ros1,
    /// ROS 2 (`ros2msg`): bounded strings and sequences, defaults, `byte` = octet, `char` = uint8.
    Ros2,
}

/// A primitive type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Prim {
    /// `bool`, one byte.
    Bool,
    /// `int8` (and ROS 1 `byte`).
    I8,
    /// `uint8`, `char` (and ROS 2 `byte`).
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
    /// ROS 1 `time`: uint32 seconds, uint32 nanoseconds.
    Time,
    /// ROS 1 `duration`: int32 seconds, int32 nanoseconds.
    Duration,
}

impl Dialect {
    /// The dialect an MCAP schema encoding names (`ros1msg`, `ros2msg`).
    pub fn of_mcap(schema_encoding: &str) -> Option<Dialect> {
        match schema_encoding {
            Dialect::ROS1_SCHEMA_ENCODING => Some(Dialect::Ros1),
            "ros2msg" => Some(Dialect::Ros2),
            _ => None,
        }
    }

    /// The MCAP schema encoding of ROS 1 definitions (also what a bag's connections hold).
    pub const ROS1_SCHEMA_ENCODING: &'static str = "ros1msg";
}

impl Prim {
    /// Bytes on the wire (time and duration: two 4-byte fields).
    pub fn size(self) -> usize {
        match self {
            Prim::Bool | Prim::I8 | Prim::U8 => 1,
            Prim::I16 | Prim::U16 => 2,
            Prim::I32 | Prim::U32 | Prim::F32 => 4,
            Prim::I64 | Prim::U64 | Prim::F64 | Prim::Time | Prim::Duration => 8,
        }
    }

    /// The primitive a type word names in `dialect`, if it is one.
    fn of(word: &str, dialect: Dialect) -> Option<Prim> {
        Some(match word {
            "bool" => Prim::Bool,
            "int8" => Prim::I8,
            "uint8" | "char" => Prim::U8,
            "byte" if dialect == Dialect::Ros1 => Prim::I8,
            "byte" | "octet" => Prim::U8,
            "int16" => Prim::I16,
            "uint16" => Prim::U16,
            "int32" => Prim::I32,
            "uint32" => Prim::U32,
            "int64" => Prim::I64,
            "uint64" => Prim::U64,
            "float32" => Prim::F32,
            "float64" => Prim::F64,
            "time" if dialect == Dialect::Ros1 => Prim::Time,
            "duration" if dialect == Dialect::Ros1 => Prim::Duration,
            _ => return None,
        })
    }
}

/// The element type of a field.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Base {
    /// A primitive.
    Prim(Prim),
    /// `string` or `string<=N`.
    String {
        /// The bound, if any.
        bound: Option<usize>,
    },
    /// `wstring` (UTF-16/32 on the wire; not decoded).
    WString,
    /// Another message, by its full name `pkg/Name`.
    Complex(String),
}

/// Scalar or which kind of array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Array {
    /// One value.
    Scalar,
    /// `T[N]`: exactly N, no length on the wire.
    Fixed(usize),
    /// `T[<=N]`: at most N, length on the wire.
    Bounded(usize),
    /// `T[]`: length on the wire.
    Unbounded,
}

/// A field's type.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Type {
    /// Element type.
    pub base: Base,
    /// Array kind.
    pub array: Array,
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Field name.
    pub name: String,
    /// Field type.
    pub ty: Type,
    /// ROS 2 default value, as written.
    pub default: Option<String>,
}

/// A named constant (`int8 LEVEL_INFO=2`); not on the wire.
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    /// Constant name.
    pub name: String,
    /// Its type.
    pub ty: Type,
    /// Value as written (a string constant verbatim, comment characters included).
    pub value: String,
}

/// One message definition.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MsgDef {
    /// Fields in wire order.
    pub fields: Vec<Field>,
    /// Constants.
    pub constants: Vec<Constant>,
}

/// A schema: the root type and every definition it depends on, by full name.
#[derive(Debug, Clone, PartialEq)]
pub struct Schema {
    /// Full name of the root type (`pkg/Name`).
    pub root: String,
    /// Definitions by full name.
    pub defs: BTreeMap<String, MsgDef>,
    /// The dialect the text was read in.
    pub dialect: Dialect,
}

/// `pkg/msg/Name` → `pkg/Name`; other names unchanged.
pub fn normalize(name: &str) -> String {
    let name = name.trim();
    match name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, "msg", ty] => format!("{pkg}/{ty}"),
        _ => name.to_string(),
    }
}

/// Parses a schema's text: the root definition, then `===…` separated `MSG: pkg/Name` sections.
pub fn parse_schema(root: &str, text: &str, dialect: Dialect) -> Result<Schema, SchemaError> {
    let root = normalize(root);
    if text.lines().any(|l| l.trim_start().starts_with("IDL:")) {
        return Err(SchemaError::Unsupported { ty: root, what: "IDL schema sections".into() });
    }
    let mut sections: Vec<(String, Vec<&str>)> = vec![(root.clone(), vec![])];
    for line in text.lines() {
        let t = line.trim();
        if t.len() >= 3 && t.bytes().all(|b| b == b'=') {
            sections.push((String::new(), vec![]));
            continue;
        }
        let last = sections.last_mut().expect("at least the root section");
        if last.0.is_empty() && last.1.iter().all(|l| l.trim().is_empty()) {
            if let Some(name) = t.strip_prefix("MSG:") {
                last.0 = normalize(name);
                continue;
            }
        }
        last.1.push(line);
    }
    let mut defs = BTreeMap::new();
    for (name, lines) in sections {
        if name.is_empty() {
            if lines.iter().all(|l| strip_comment(l).trim().is_empty()) {
                continue;
            }
            return Err(SchemaError::Syntax { ty: root, line: 0, message: "section without a MSG: line".into() });
        }
        let def = parse_msg(&name, &lines, dialect)?;
        defs.entry(name).or_insert(def);
    }
    Ok(Schema { root, defs, dialect })
}

/// Parses one `.msg` definition of type `name` (full name, for resolving relative type names).
pub fn parse_msg(name: &str, lines: &[&str], dialect: Dialect) -> Result<MsgDef, SchemaError> {
    let pkg = name.split('/').next().unwrap_or("");
    let mut def = MsgDef::default();
    for (i, line) in lines.iter().enumerate() {
        let err = |message: String| SchemaError::Syntax { ty: name.to_string(), line: i + 1, message };
        let body = line.trim();
        if strip_comment(body).trim().is_empty() {
            continue;
        }
        let (word, rest) = split_word(body);
        let ty = parse_type(word, pkg, dialect).map_err(err)?;
        let rest = rest.trim_start();
        // `NAME=value` (also `NAME = value`): a constant
        let name_end = rest.find(|c: char| c.is_whitespace() || c == '=' || c == '#').unwrap_or(rest.len());
        let (fname, after) = rest.split_at(name_end);
        if fname.is_empty() {
            return Err(err(format!("`{body}` has a type but no field name")));
        }
        let after_t = after.trim_start();
        if let Some(v) = after_t.strip_prefix('=') {
            let value = if matches!(ty.base, Base::String { .. }) && dialect == Dialect::Ros1 {
                v.trim().to_string()
            } else {
                unquote(strip_comment(v).trim())
            };
            def.constants.push(Constant { name: fname.to_string(), ty, value });
            continue;
        }
        let default = strip_comment(after_t).trim();
        let default = (!default.is_empty()).then(|| unquote(default));
        if !fname.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(err(format!("field name `{fname}` is not an identifier")));
        }
        def.fields.push(Field { name: fname.to_string(), ty, default });
    }
    Ok(def)
}

/// `line` without a trailing `# comment` (a `#` inside quotes is kept).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '#') => return &line[..i],
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            _ => {}
        }
    }
    line
}

/// A value without its surrounding quotes.
fn unquote(v: &str) -> String {
    let b = v.as_bytes();
    if b.len() >= 2 && (b[0] == b'"' || b[0] == b'\'') && b[b.len() - 1] == b[0] {
        v[1..v.len() - 1].to_string()
    } else {
        v.to_string()
    }
}

/// The first whitespace-separated word (a type may hold `<=` but no spaces) and the rest.
fn split_word(s: &str) -> (&str, &str) {
    let end = s.find(char::is_whitespace).unwrap_or(s.len());
    s.split_at(end)
}

/// A type word: `float64`, `string<=10`, `pkg/Name[]`, `Header`, `int32[3]`, `Point[<=5]`.
fn parse_type(word: &str, pkg: &str, dialect: Dialect) -> Result<Type, String> {
    let (elem, array) = match word.find('[') {
        None => (word, Array::Scalar),
        Some(open) => {
            let inner =
                word[open + 1..].strip_suffix(']').ok_or_else(|| format!("type `{word}` has an unclosed `[`"))?;
            let array = if inner.is_empty() {
                Array::Unbounded
            } else if let Some(n) = inner.strip_prefix("<=") {
                Array::Bounded(number(n, word)?)
            } else {
                Array::Fixed(number(inner, word)?)
            };
            (&word[..open], array)
        }
    };
    let base = if let Some(p) = Prim::of(elem, dialect) {
        Base::Prim(p)
    } else if elem == "string" {
        Base::String { bound: None }
    } else if let Some(n) = elem.strip_prefix("string<=") {
        Base::String { bound: Some(number(n, word)?) }
    } else if elem == "wstring" || elem.starts_with("wstring<=") {
        Base::WString
    } else if elem == "Header" {
        Base::Complex("std_msgs/Header".into())
    } else if elem.is_empty() || !elem.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/') {
        return Err(format!("`{word}` is not a type"));
    } else if elem.contains('/') {
        Base::Complex(normalize(elem))
    } else {
        Base::Complex(format!("{pkg}/{elem}"))
    };
    Ok(Type { base, array })
}

fn number(s: &str, word: &str) -> Result<usize, String> {
    s.trim().parse().map_err(|_| format!("array or string bound `{s}` in `{word}` is not a number"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(line: &str, dialect: Dialect) -> MsgDef {
        parse_msg("pkg/T", &[line], dialect).unwrap()
    }

    #[test]
    fn arrays_fixed_bounded_and_unbounded() {
        let t = |l: &str| one(l, Dialect::Ros2).fields[0].ty.array;
        assert_eq!(t("float64[] a"), Array::Unbounded);
        assert_eq!(t("float64[3] a"), Array::Fixed(3));
        assert_eq!(t("float64[<=7] a"), Array::Bounded(7));
        assert_eq!(t("float64 a"), Array::Scalar);
    }

    #[test]
    fn bounded_strings_and_string_arrays() {
        let f = &one("string<=8[<=3] names", Dialect::Ros2).fields[0];
        assert_eq!(f.ty, Type { base: Base::String { bound: Some(8) }, array: Array::Bounded(3) });
        assert_eq!(one("wstring w", Dialect::Ros2).fields[0].ty.base, Base::WString);
    }

    #[test]
    fn byte_and_char_follow_the_dialect() {
        assert_eq!(one("byte b", Dialect::Ros1).fields[0].ty.base, Base::Prim(Prim::I8));
        assert_eq!(one("byte b", Dialect::Ros2).fields[0].ty.base, Base::Prim(Prim::U8));
        assert_eq!(one("char c", Dialect::Ros1).fields[0].ty.base, Base::Prim(Prim::U8));
        assert_eq!(one("char c", Dialect::Ros2).fields[0].ty.base, Base::Prim(Prim::U8));
    }

    #[test]
    fn time_and_duration_are_ros1_primitives_and_ros2_messages() {
        assert_eq!(one("time t", Dialect::Ros1).fields[0].ty.base, Base::Prim(Prim::Time));
        assert_eq!(one("duration d", Dialect::Ros1).fields[0].ty.base, Base::Prim(Prim::Duration));
        assert_eq!(
            one("builtin_interfaces/Time t", Dialect::Ros2).fields[0].ty.base,
            Base::Complex("builtin_interfaces/Time".into())
        );
    }

    #[test]
    fn constants_comments_and_defaults() {
        let d = parse_msg(
            "pkg/T",
            &[
                "# a comment line",
                "int8 DEBUG=1 # trailing comment",
                "int8 INFO = 2",
                "string GREETING=hello # not a comment in ROS 1",
                "",
                "int32 x 5  # default",
                "string s \"a # b\"",
                "float64[] v [1.0, 2.0]",
            ],
            Dialect::Ros1,
        )
        .unwrap();
        let c: Vec<_> = d.constants.iter().map(|c| (c.name.as_str(), c.value.as_str())).collect();
        assert_eq!(c, [("DEBUG", "1"), ("INFO", "2"), ("GREETING", "hello # not a comment in ROS 1")]);
        let f: Vec<_> = d.fields.iter().map(|f| (f.name.as_str(), f.default.as_deref())).collect();
        assert_eq!(f, [("x", Some("5")), ("s", Some("a # b")), ("v", Some("[1.0, 2.0]"))]);
        let r2 = parse_msg("pkg/T", &["string GREETING=\"hi\" # comment"], Dialect::Ros2).unwrap();
        assert_eq!(r2.constants[0].value, "hi");
    }

    #[test]
    fn names_with_and_without_msg_and_the_header_shorthand() {
        let d = parse_msg(
            "sensor_msgs/JointState",
            &["Header h", "geometry_msgs/msg/Point p", "Other o", "a/B b"],
            Dialect::Ros1,
        )
        .unwrap();
        let names: Vec<_> = d.fields.iter().map(|f| f.ty.base.clone()).collect();
        assert_eq!(
            names,
            [
                Base::Complex("std_msgs/Header".into()),
                Base::Complex("geometry_msgs/Point".into()),
                Base::Complex("sensor_msgs/Other".into()),
                Base::Complex("a/B".into())
            ]
        );
        assert_eq!(normalize("sensor_msgs/msg/JointState"), "sensor_msgs/JointState");
    }

    #[test]
    fn sections_split_on_separator_lines_with_msg_names() {
        let text = "std_msgs/Header header\nPoint p\n\n================================================================================\nMSG: std_msgs/msg/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n================================================================================\nMSG: geometry_msgs/Point\nfloat64 x\n";
        let s = parse_schema("geometry_msgs/msg/PointStamped", text, Dialect::Ros2).unwrap();
        assert_eq!(s.root, "geometry_msgs/PointStamped");
        assert_eq!(
            s.defs.keys().collect::<Vec<_>>(),
            ["geometry_msgs/Point", "geometry_msgs/PointStamped", "std_msgs/Header"]
        );
        assert_eq!(s.defs["std_msgs/Header"].fields.len(), 2);
    }

    #[test]
    fn bad_lines_are_errors_naming_type_and_line() {
        let e = parse_msg("pkg/T", &["float64 ok", "float64[ broken"], Dialect::Ros2).unwrap_err();
        assert!(e.to_string().contains("pkg/T") && e.to_string().contains("line 2"), "{e}");
        assert!(parse_msg("pkg/T", &["float64"], Dialect::Ros2).is_err());
        assert!(parse_schema("pkg/T", "IDL: pkg/T\nmodule pkg {};", Dialect::Ros2).is_err());
    }
}
