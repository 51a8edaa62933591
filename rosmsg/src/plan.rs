//! A schema resolved once into a decode plan, and the decoder that follows it.

use crate::grammar::{self, Array, Base, Dialect, Prim, Schema};
use crate::wire::Reader;
use crate::{DecodeError, Encoding, SchemaError, Value};
use std::collections::HashMap;

/// What one field's elements are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elem {
    /// A primitive.
    Prim(Prim),
    /// A string, with its bound if any.
    Str(Option<usize>),
    /// A message: index into [`Plan::structs`].
    Struct(usize),
}

/// One field of a resolved message.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldPlan {
    /// Field name.
    pub name: String,
    /// Element type.
    pub elem: Elem,
    /// Scalar or array kind.
    pub array: Array,
}

/// One resolved message type.
#[derive(Debug, Clone, PartialEq)]
pub struct StructPlan {
    /// Full type name (`pkg/Name`).
    pub name: String,
    /// Fields in wire order.
    pub fields: Vec<FieldPlan>,
    /// Fewest bytes one value can take (bounds length prefixes against the payload).
    pub min_size: usize,
}

/// A message type ready to decode: every field type resolved, once per schema.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Resolved types; the root is `structs[0]`.
    pub structs: Vec<StructPlan>,
    /// The wire format.
    pub encoding: Encoding,
}

/// Definitions a schema text may leave out because every ROS installation has them.
fn builtin(name: &str, dialect: Dialect) -> Option<&'static str> {
    Some(match (name, dialect) {
        ("builtin_interfaces/Time" | "builtin_interfaces/Duration", _) => "int32 sec\nuint32 nanosec",
        ("std_msgs/Header", Dialect::Ros1) => "uint32 seq\ntime stamp\nstring frame_id",
        ("std_msgs/Header", Dialect::Ros2) => "builtin_interfaces/Time stamp\nstring frame_id",
        _ => return None,
    })
}

impl Plan {
    /// Parses `text` (a `.msg` with its `MSG:` dependency sections) and resolves type `root`.
    pub fn from_text(root: &str, text: &str, dialect: Dialect, encoding: Encoding) -> Result<Plan, SchemaError> {
        Plan::new(&grammar::parse_schema(root, text, dialect)?, encoding)
    }

    /// Resolves a parsed schema.
    pub fn new(schema: &Schema, encoding: Encoding) -> Result<Plan, SchemaError> {
        let mut b = Builder { schema, structs: vec![], index: HashMap::new(), builtins: HashMap::new() };
        b.resolve(&schema.root, &schema.root)?;
        Ok(Plan { structs: b.structs, encoding })
    }

    /// The root type's name.
    pub fn type_name(&self) -> &str {
        &self.structs[0].name
    }

    /// Field indices of a dotted path from the root (`["header", "stamp"]`), resolved once so
    /// that [`Value::at`] finds the field in every message without comparing names.
    pub fn path(&self, names: &[&str]) -> Option<Vec<usize>> {
        let mut s = 0;
        let mut out = Vec::with_capacity(names.len());
        for (k, n) in names.iter().enumerate() {
            let i = self.structs[s].fields.iter().position(|f| f.name == *n)?;
            out.push(i);
            let f = &self.structs[s].fields[i];
            match f.elem {
                Elem::Struct(next) if f.array == Array::Scalar => s = next,
                _ if k + 1 == names.len() => {}
                _ => return None,
            }
        }
        Some(out)
    }

    /// Decodes one message.
    pub fn decode(&self, data: &[u8]) -> Result<Value, DecodeError> {
        let mut r = Reader::new(data, self.encoding)?;
        let v = self.read_struct(0, &mut r, &mut Vec::new())?;
        if !r.is_cdr() && r.remaining() > 0 {
            return Err(DecodeError::Trailing { extra: r.remaining() });
        }
        Ok(v)
    }

    /// A decoded message as JSON: objects with field names, time as `{sec, nsec}`, byte arrays
    /// as arrays of numbers, non-finite floats as null.
    pub fn to_json(&self, v: &Value) -> serde_json::Value {
        self.json(0, v)
    }

    fn json(&self, s: usize, v: &Value) -> serde_json::Value {
        use serde_json::Value as J;
        let f64j = |x: f64| serde_json::Number::from_f64(x).map_or(J::Null, J::Number);
        match v {
            Value::Struct(vals) => J::Object(
                self.structs[s]
                    .fields
                    .iter()
                    .zip(vals)
                    .map(|(f, v)| {
                        let sub = if let Elem::Struct(i) = f.elem { i } else { 0 };
                        (f.name.clone(), self.json(sub, v))
                    })
                    .collect(),
            ),
            Value::List(vs) => J::Array(vs.iter().map(|v| self.json(s, v)).collect()),
            Value::Bool(b) => J::Bool(*b),
            Value::Int(i) => J::from(*i),
            Value::UInt(u) => J::from(*u),
            Value::F32(x) => f64j(f64::from(*x)),
            Value::F64(x) => f64j(*x),
            Value::Str(x) => J::String(x.clone()),
            Value::Time { sec, nsec } => serde_json::json!({ "sec": sec, "nsec": nsec }),
            Value::Bytes(b) => J::Array(b.iter().map(|&x| J::from(x)).collect()),
            Value::Bools(b) => J::Array(b.iter().map(|&x| J::Bool(x)).collect()),
            Value::Ints(b) => J::Array(b.iter().map(|&x| J::from(x)).collect()),
            Value::UInts(b) => J::Array(b.iter().map(|&x| J::from(x)).collect()),
            Value::F32s(b) => J::Array(b.iter().map(|&x| f64j(f64::from(x))).collect()),
            Value::F64s(b) => J::Array(b.iter().map(|&x| f64j(x)).collect()),
            Value::Strs(b) => J::Array(b.iter().map(|x| J::String(x.clone())).collect()),
        }
    }

    fn read_struct(&self, s: usize, r: &mut Reader, path: &mut Vec<usize>) -> Result<Value, DecodeError> {
        let sp = &self.structs[s];
        if r.delimited() {
            // appendable: the DHEADER's byte length lets a reader skip members it does not know;
            // every member of a ROS type is known, so the length is read and not needed
            r.u32(&|| format!("{}: DHEADER", sp.name))?;
        }
        let mut out = Vec::with_capacity(sp.fields.len());
        for (i, f) in sp.fields.iter().enumerate() {
            path.push(i);
            out.push(self.read_field(f, r, path)?);
            path.pop();
        }
        Ok(Value::Struct(out))
    }

    /// The dotted name of the field at `path`, for errors.
    fn field_name(&self, path: &[usize]) -> String {
        let mut s = 0;
        let mut names = vec![self.structs[0].name.clone()];
        for &i in path {
            let Some(f) = self.structs[s].fields.get(i) else { break };
            names.push(f.name.clone());
            if let Elem::Struct(n) = f.elem {
                s = n;
            }
        }
        names.join(".")
    }

    fn read_field(&self, f: &FieldPlan, r: &mut Reader, path: &mut Vec<usize>) -> Result<Value, DecodeError> {
        let name = || self.field_name(path);
        let count = match f.array {
            Array::Scalar => return self.read_one(f.elem, r, path),
            Array::Fixed(n) => {
                if r.xcdr2() && !matches!(f.elem, Elem::Prim(_)) {
                    r.u32(&name)?;
                }
                n
            }
            Array::Bounded(_) | Array::Unbounded => {
                if r.xcdr2() && !matches!(f.elem, Elem::Prim(_)) {
                    r.u32(&name)?;
                }
                let n = r.len(self.min_size(f.elem), &name)?;
                if let Array::Bounded(bound) = f.array {
                    if n > bound {
                        return Err(DecodeError::Bound { field: name(), count: n, bound });
                    }
                }
                n
            }
        };
        if count.saturating_mul(self.min_size(f.elem).max(1)) > r.remaining() {
            return Err(DecodeError::Length { field: name(), count: count as u64, at: r.pos() });
        }
        macro_rules! prims {
            ($variant:ident, $n:literal, $conv:expr) => {{
                let mut v = Vec::with_capacity(count);
                for _ in 0..count {
                    v.push($conv(r.prim::<$n>(&name)?));
                }
                Value::$variant(v)
            }};
        }
        Ok(match f.elem {
            Elem::Prim(Prim::U8) => {
                r.align(1, &name)?;
                Value::Bytes(r.take(count, &name)?.to_vec())
            }
            Elem::Prim(Prim::Bool) => prims!(Bools, 1, |b: [u8; 1]| b[0] != 0),
            Elem::Prim(Prim::I8) => prims!(Ints, 1, |b: [u8; 1]| i64::from(b[0] as i8)),
            Elem::Prim(Prim::I16) => prims!(Ints, 2, |b| i64::from(i16::from_le_bytes(b))),
            Elem::Prim(Prim::U16) => prims!(Ints, 2, |b| i64::from(u16::from_le_bytes(b))),
            Elem::Prim(Prim::I32) => prims!(Ints, 4, |b| i64::from(i32::from_le_bytes(b))),
            Elem::Prim(Prim::U32) => prims!(Ints, 4, |b| i64::from(u32::from_le_bytes(b))),
            Elem::Prim(Prim::I64) => prims!(Ints, 8, i64::from_le_bytes),
            Elem::Prim(Prim::U64) => prims!(UInts, 8, u64::from_le_bytes),
            Elem::Prim(Prim::F32) => prims!(F32s, 4, f32::from_le_bytes),
            Elem::Prim(Prim::F64) => prims!(F64s, 8, f64::from_le_bytes),
            Elem::Str(_) => {
                let mut v = Vec::with_capacity(count);
                for _ in 0..count {
                    let Value::Str(s) = self.read_one(f.elem, r, path)? else {
                        unreachable!("a string elem reads a string")
                    };
                    v.push(s);
                }
                Value::Strs(v)
            }
            Elem::Prim(Prim::Time | Prim::Duration) | Elem::Struct(_) => {
                let mut v = Vec::with_capacity(count);
                for _ in 0..count {
                    v.push(self.read_one(f.elem, r, path)?);
                }
                Value::List(v)
            }
        })
    }

    fn read_one(&self, elem: Elem, r: &mut Reader, path: &mut Vec<usize>) -> Result<Value, DecodeError> {
        let name = || self.field_name(path);
        Ok(match elem {
            Elem::Prim(p) => match p {
                Prim::Bool => Value::Bool(r.prim::<1>(&name)?[0] != 0),
                Prim::I8 => Value::Int(i64::from(r.prim::<1>(&name)?[0] as i8)),
                Prim::U8 => Value::Int(i64::from(r.prim::<1>(&name)?[0])),
                Prim::I16 => Value::Int(i64::from(i16::from_le_bytes(r.prim(&name)?))),
                Prim::U16 => Value::Int(i64::from(u16::from_le_bytes(r.prim(&name)?))),
                Prim::I32 => Value::Int(i64::from(i32::from_le_bytes(r.prim(&name)?))),
                Prim::U32 => Value::Int(i64::from(u32::from_le_bytes(r.prim(&name)?))),
                Prim::I64 => Value::Int(i64::from_le_bytes(r.prim(&name)?)),
                Prim::U64 => Value::UInt(u64::from_le_bytes(r.prim(&name)?)),
                Prim::F32 => Value::F32(f32::from_le_bytes(r.prim(&name)?)),
                Prim::F64 => Value::F64(f64::from_le_bytes(r.prim(&name)?)),
                Prim::Time => Value::Time {
                    sec: i64::from(u32::from_le_bytes(r.prim(&name)?)),
                    nsec: i64::from(u32::from_le_bytes(r.prim(&name)?)),
                },
                Prim::Duration => Value::Time {
                    sec: i64::from(i32::from_le_bytes(r.prim(&name)?)),
                    nsec: i64::from(i32::from_le_bytes(r.prim(&name)?)),
                },
            },
            Elem::Str(bound) => {
                let s = r.string(&name)?;
                if let Some(b) = bound.filter(|&b| s.len() > b) {
                    return Err(DecodeError::Bound { field: name(), count: s.len(), bound: b });
                }
                Value::Str(s)
            }
            Elem::Struct(i) => self.read_struct(i, r, path)?,
        })
    }

    /// Fewest wire bytes of one element (without alignment).
    fn min_size(&self, elem: Elem) -> usize {
        match elem {
            Elem::Prim(p) => p.size(),
            Elem::Str(_) => 4,
            Elem::Struct(i) => self.structs[i].min_size,
        }
    }
}

/// Resolves type names into [`StructPlan`]s, each once.
struct Builder<'s> {
    schema: &'s Schema,
    structs: Vec<StructPlan>,
    /// Index of each resolved type; `None` while it is being resolved (a cycle).
    index: HashMap<String, Option<usize>>,
    builtins: HashMap<String, grammar::MsgDef>,
}

impl Builder<'_> {
    fn def(&mut self, name: &str, user: &str) -> Result<grammar::MsgDef, SchemaError> {
        if let Some(d) = self.schema.defs.get(name) {
            return Ok(d.clone());
        }
        if let Some(d) = self.builtins.get(name) {
            return Ok(d.clone());
        }
        let text = builtin(name, self.schema.dialect)
            .ok_or_else(|| SchemaError::Missing { ty: user.to_string(), missing: name.to_string() })?;
        let lines: Vec<&str> = text.lines().collect();
        let d = grammar::parse_msg(name, &lines, self.schema.dialect)?;
        self.builtins.insert(name.to_string(), d.clone());
        Ok(d)
    }

    fn resolve(&mut self, name: &str, user: &str) -> Result<usize, SchemaError> {
        match self.index.get(name) {
            Some(Some(i)) => return Ok(*i),
            Some(None) => return Err(SchemaError::Recursive { ty: name.to_string() }),
            None => {}
        }
        self.index.insert(name.to_string(), None);
        let def = self.def(name, user)?;
        let me = self.structs.len();
        self.structs.push(StructPlan { name: name.to_string(), fields: vec![], min_size: 0 });
        let mut fields = Vec::with_capacity(def.fields.len());
        let mut min_size: usize = 0;
        for f in &def.fields {
            let elem = match &f.ty.base {
                Base::Prim(p) => Elem::Prim(*p),
                Base::String { bound } => Elem::Str(*bound),
                Base::WString => {
                    return Err(SchemaError::Unsupported { ty: name.to_string(), what: "wstring fields".into() })
                }
                Base::Complex(c) => Elem::Struct(self.resolve(c, name)?),
            };
            let one = match elem {
                Elem::Prim(p) => p.size(),
                Elem::Str(_) => 4,
                Elem::Struct(i) => self.structs[i].min_size,
            };
            min_size = min_size.saturating_add(match f.ty.array {
                Array::Scalar => one,
                Array::Fixed(n) => one.saturating_mul(n),
                Array::Bounded(_) | Array::Unbounded => 4,
            });
            fields.push(FieldPlan { name: f.name.clone(), elem, array: f.ty.array });
        }
        self.structs[me].fields = fields;
        self.structs[me].min_size = min_size;
        self.index.insert(name.to_string(), Some(me));
        Ok(me)
    }
}
