//! Lenient, diagnosing accessors over `serde_json::Value` used by the loaders.
//!
//! Real configuration files vary: numbers arrive as integers, integral floats or numeric strings,
//! booleans as `true`, `1` or `"true"`, optional fields as missing or `null`. These helpers accept
//! all of those and record a diagnostic naming the file, JSON path and value for anything else.

use crate::diag::{key_segment, Diagnostics};
use serde_json::{Map, Value};

/// A cursor on one JSON object inside one file, for reading fields with diagnostics.
pub struct Obj<'a> {
    /// File name used in diagnostics.
    pub file: &'a str,
    /// JSON path of this object.
    pub path: String,
    /// The object itself.
    pub map: &'a Map<String, Value>,
}

impl<'a> Obj<'a> {
    /// Wraps `value` as an object, recording an error if it is not one.
    pub fn new(file: &'a str, path: String, value: &'a Value, diags: &mut Diagnostics) -> Option<Self> {
        match value.as_object() {
            Some(map) => Some(Obj { file, path, map }),
            None => {
                diags.error(file, &path, short(value), "expected a JSON object");
                None
            }
        }
    }

    /// JSON path of field `key`.
    pub fn field_path(&self, key: &str) -> String {
        key_segment(&self.path, key)
    }

    /// The raw field, treating `null` as absent.
    pub fn get(&self, key: &str) -> Option<&'a Value> {
        self.map.get(key).filter(|v| !v.is_null())
    }

    /// An integer field; `default` applies when absent or null (None = required).
    pub fn int(&self, key: &str, default: Option<i64>, diags: &mut Diagnostics) -> Option<i64> {
        match self.get(key) {
            None => {
                if default.is_none() {
                    diags.error(self.file, &self.field_path(key), "", "required integer field is missing");
                }
                default
            }
            Some(v) => match as_int(v) {
                Some(i) => Some(i),
                None => {
                    diags.error(self.file, &self.field_path(key), short(v), "expected an integer");
                    default
                }
            },
        }
    }

    /// A float field; `default` applies when absent or null (None = required).
    pub fn float(&self, key: &str, default: Option<f64>, diags: &mut Diagnostics) -> Option<f64> {
        match self.get(key) {
            None => {
                if default.is_none() {
                    diags.error(self.file, &self.field_path(key), "", "required number field is missing");
                }
                default
            }
            Some(v) => match as_float(v) {
                Some(f) => Some(f),
                None => {
                    diags.error(self.file, &self.field_path(key), short(v), "expected a number");
                    default
                }
            },
        }
    }

    /// A boolean field (accepts true/false, 0/1, "true"/"false").
    pub fn bool(&self, key: &str, default: bool, diags: &mut Diagnostics) -> bool {
        match self.get(key) {
            None => default,
            Some(v) => match as_bool(v) {
                Some(b) => b,
                None => {
                    diags.error(self.file, &self.field_path(key), short(v), "expected a boolean");
                    default
                }
            },
        }
    }

    /// A string field; required when `required`.
    pub fn string(&self, key: &str, required: bool, diags: &mut Diagnostics) -> Option<String> {
        match self.get(key) {
            None => {
                if required {
                    diags.error(self.file, &self.field_path(key), "", "required string field is missing");
                }
                None
            }
            Some(Value::String(s)) => Some(s.clone()),
            Some(v) => {
                diags.error(self.file, &self.field_path(key), short(v), "expected a string");
                None
            }
        }
    }

    /// A nested object field.
    pub fn obj(&self, key: &str, required: bool, diags: &mut Diagnostics) -> Option<Obj<'a>> {
        match self.get(key) {
            None => {
                if required {
                    diags.error(self.file, &self.field_path(key), "", "required object field is missing");
                }
                None
            }
            Some(v) => Obj::new(self.file, self.field_path(key), v, diags),
        }
    }

    /// An array field.
    pub fn array(&self, key: &str, required: bool, diags: &mut Diagnostics) -> Option<&'a Vec<Value>> {
        match self.get(key) {
            None => {
                if required {
                    diags.error(self.file, &self.field_path(key), "", "required array field is missing");
                }
                None
            }
            Some(Value::Array(a)) => Some(a),
            Some(v) => {
                diags.error(self.file, &self.field_path(key), short(v), "expected an array");
                None
            }
        }
    }
}

/// Integer from an integer, an integral float or a numeric string.
pub fn as_int(v: &Value) -> Option<i64> {
    match v {
        Value::Number(n) => {
            n.as_i64().or_else(|| n.as_f64().filter(|f| f.fract() == 0.0 && f.abs() < 9e15).map(|f| f as i64))
        }
        Value::String(s) => s.trim().parse::<i64>().ok(),
        _ => None,
    }
}

/// Float from a number or a numeric string.
pub fn as_float(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse::<f64>().ok(),
        _ => None,
    }
}

/// Boolean from true/false, 0/1 or "true"/"false".
pub fn as_bool(v: &Value) -> Option<bool> {
    match v {
        Value::Bool(b) => Some(*b),
        Value::Number(n) => match n.as_i64() {
            Some(0) => Some(false),
            Some(1) => Some(true),
            _ => None,
        },
        Value::String(s) => match s.trim().to_ascii_lowercase().as_str() {
            "true" | "1" | "yes" => Some(true),
            "false" | "0" | "no" => Some(false),
            _ => None,
        },
        _ => None,
    }
}

/// A value rendered as compact JSON, cut to 60 characters for messages.
pub fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 60 {
        format!("{}…", s.chars().take(57).collect::<String>())
    } else {
        s
    }
}
