//! # rosmsg — dynamic ROS message decoding
//!
//! Reads ROS messages whose types are known only at run time, from the definition text a
//! recording carries (MCAP schemas, bag connection headers). No Arrow, no I/O: small enough to
//! fuzz.
//!
//! ```
//! use rosmsg::{grammar::Dialect, Encoding, Plan, Value};
//! let plan = Plan::from_text("std_msgs/Float64", "float64 data", Dialect::Ros1, Encoding::Ros1).unwrap();
//! let v = plan.decode(&1.5f64.to_le_bytes()).unwrap();
//! assert_eq!(v, Value::Struct(vec![Value::F64(1.5)]));
//! assert_eq!(plan.to_json(&v).to_string(), r#"{"data":1.5}"#);
//! ```
//!
//! Layers, bottom up:
//! - [`grammar`]: the `.msg` text of both dialects, and the `MSG:` sections of schema text;
//! - [`Plan`]: a schema resolved once into a tree of fields, ready to decode many messages;
//! - [`wire`]: the byte readers for ROS 1 serialization and CDR (XCDR1 and XCDR2, either byte order);
//! - [`bag`]: the ROS 1 `.bag` v2.0 container, read front to back.

pub mod bag;
pub mod grammar;
mod plan;
mod value;
pub mod wire;

pub use plan::{Elem, FieldPlan, Plan, StructPlan};
pub use value::Value;

/// The wire format of a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Encoding {
    /// ROS 1 serialization (message encoding `ros1`).
    Ros1,
    /// CDR with its 4-byte encapsulation header (message encoding `cdr`).
    Cdr,
}

impl Encoding {
    /// The MCAP message encoding of ROS 1 serialization (also what a bag's messages are).
    pub const ROS1_MESSAGE_ENCODING: &'static str = "ros1";

    /// The encoding an MCAP channel's `message_encoding` names.
    pub fn of_mcap(message_encoding: &str) -> Option<Encoding> {
        match message_encoding {
            Encoding::ROS1_MESSAGE_ENCODING => Some(Encoding::Ros1),
            "cdr" => Some(Encoding::Cdr),
            _ => None,
        }
    }
}

/// A definition that cannot become a decode plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SchemaError {
    /// A line of the definition does not parse.
    #[error("definition of {ty}, line {line}: {message}")]
    Syntax {
        /// The type being defined.
        ty: String,
        /// Line within its section (1-based; 0 for the section itself).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A field names a type the schema does not define.
    #[error("{ty} uses {missing}, which the schema text does not define")]
    Missing {
        /// The type whose field names it.
        ty: String,
        /// The missing type.
        missing: String,
    },
    /// A type contains itself.
    #[error("{ty} contains itself")]
    Recursive {
        /// The type.
        ty: String,
    },
    /// A construct this decoder does not read (`wstring`, IDL schemas).
    #[error("{ty}: {what} are not decoded")]
    Unsupported {
        /// The type.
        ty: String,
        /// The construct.
        what: String,
    },
}

/// A message whose bytes do not fit its plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The payload ends before the plan does.
    #[error("payload ends at byte {len}, reading {field} needs bytes up to {needed}")]
    Short {
        /// The field being read.
        field: String,
        /// Bytes the read needs.
        needed: usize,
        /// Payload length.
        len: usize,
    },
    /// A length prefix claims more elements than the payload can hold.
    #[error("{field}: length {count} at byte {at} exceeds the payload")]
    Length {
        /// The field.
        field: String,
        /// The claimed count.
        count: u64,
        /// Offset of the prefix.
        at: usize,
    },
    /// A bounded array or string is longer than its bound.
    #[error("{field}: {count} elements exceed the bound {bound}")]
    Bound {
        /// The field.
        field: String,
        /// Elements on the wire.
        count: usize,
        /// The declared bound.
        bound: usize,
    },
    /// The CDR encapsulation header names a representation this decoder does not read.
    #[error("CDR representation {id:#06x} is not read (only plain and delimited CDR, XCDR1 and XCDR2)")]
    Representation {
        /// The representation identifier.
        id: u16,
    },
    /// Bytes left over after the last field (ROS 1 only, where nothing may follow).
    #[error("{extra} bytes left after the last field")]
    Trailing {
        /// How many.
        extra: usize,
    },
}
