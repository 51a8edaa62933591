//! Decoded message values.

/// One decoded value. Arrays of primitives are typed vectors (one allocation, not one per element).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `bool`.
    Bool(bool),
    /// Signed integers of any width.
    Int(i64),
    /// `uint64` (the unsigned narrower ones are [`Value::Int`]).
    UInt(u64),
    /// `float32`.
    F32(f32),
    /// `float64`.
    F64(f64),
    /// `string`.
    Str(String),
    /// ROS 1 `time` or `duration`.
    Time {
        /// Seconds.
        sec: i64,
        /// Nanoseconds.
        nsec: i64,
    },
    /// `uint8[]`, `byte[]`, `char[]` (ROS 2) arrays.
    Bytes(Vec<u8>),
    /// `bool[]`.
    Bools(Vec<bool>),
    /// Arrays of signed and narrow unsigned integers.
    Ints(Vec<i64>),
    /// `uint64[]`.
    UInts(Vec<u64>),
    /// `float32[]`.
    F32s(Vec<f32>),
    /// `float64[]`.
    F64s(Vec<f64>),
    /// `string[]`.
    Strs(Vec<String>),
    /// Arrays of messages, times and durations.
    List(Vec<Value>),
    /// A message: its fields in definition order (names are in the [`crate::Plan`]).
    Struct(Vec<Value>),
}

impl Value {
    /// The value at a path of field indices (see [`crate::Plan::path`]).
    pub fn at(&self, path: &[usize]) -> Option<&Value> {
        path.iter().try_fold(self, |v, &i| match v {
            Value::Struct(fields) => fields.get(i),
            _ => None,
        })
    }

    /// A time as nanoseconds: ROS 1 `time`, or a ROS 2 `builtin_interfaces/Time` (sec, nanosec).
    pub fn as_time_ns(&self) -> Option<i64> {
        match self {
            Value::Time { sec, nsec } => Some(sec * 1_000_000_000 + nsec),
            Value::Struct(f) => match f.as_slice() {
                [Value::Int(sec), Value::Int(nsec)] => Some(sec * 1_000_000_000 + nsec),
                _ => None,
            },
            _ => None,
        }
    }

    /// A number as f64 (integers converted, floats widened exactly).
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::F64(x) => Some(x),
            Value::F32(x) => Some(f64::from(x)),
            Value::Int(x) => Some(x as f64),
            Value::UInt(x) => Some(x as f64),
            _ => None,
        }
    }

    /// An integer value.
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Int(x) => Some(x),
            Value::UInt(x) => i64::try_from(x).ok(),
            _ => None,
        }
    }

    /// A string value.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    /// A numeric array as f64s: float64 borrowed, float32 widened exactly, integers converted.
    pub fn as_f64s(&self) -> Option<std::borrow::Cow<'_, [f64]>> {
        use std::borrow::Cow;
        match self {
            Value::F64s(v) => Some(Cow::Borrowed(v)),
            Value::F32s(v) => Some(Cow::Owned(v.iter().map(|&x| f64::from(x)).collect())),
            Value::Ints(v) => Some(Cow::Owned(v.iter().map(|&x| x as f64).collect())),
            _ => None,
        }
    }
}
