//! Row-wise builders for the lake tables, typed by the column definitions in `schema::tables`.

use deltalake::arrow::array::{
    ArrayRef, BinaryBuilder, BooleanBuilder, Float64Builder, Int32Builder, Int64Builder, ListBuilder, RecordBatch,
    StringBuilder, TimestampMicrosecondBuilder,
};
use schema::tables::{ColType, Table};
use std::sync::Arc;

/// One cell value.
#[derive(Debug, Clone)]
pub enum Val<'a> {
    /// String (or null).
    Str(Option<&'a str>),
    /// Owned string (or null).
    String(Option<String>),
    /// Integer (or null); also used for int32 columns.
    Int(Option<i64>),
    /// Float (or null).
    F64(Option<f64>),
    /// Boolean (or null).
    Bool(Option<bool>),
    /// Timestamp in microseconds since the epoch.
    TimeUs(i64),
    /// Bytes.
    Bytes(&'a [u8]),
    /// List of floats.
    F64s(&'a [f64]),
    /// List of strings.
    Strs(Vec<String>),
}

enum Col {
    Str(StringBuilder),
    I64(Int64Builder),
    I32(Int32Builder),
    F64(Float64Builder),
    Bool(BooleanBuilder),
    Time(TimestampMicrosecondBuilder),
    Bytes(BinaryBuilder),
    F64List(ListBuilder<Float64Builder>),
    StrList(ListBuilder<StringBuilder>),
}

/// Accumulates rows of one table.
pub struct Rows {
    /// The table.
    pub table: &'static Table,
    cols: Vec<Col>,
    /// Rows pushed since the last `finish`.
    pub len: usize,
}

impl Rows {
    /// Empty builders for `table`.
    pub fn new(table: &'static Table) -> Rows {
        let cols = table
            .columns
            .iter()
            .map(|c| match c.ty {
                ColType::Str => Col::Str(StringBuilder::new()),
                ColType::I64 => Col::I64(Int64Builder::new()),
                ColType::I32 => Col::I32(Int32Builder::new()),
                ColType::F64 => Col::F64(Float64Builder::new()),
                ColType::Bool => Col::Bool(BooleanBuilder::new()),
                ColType::Time => Col::Time(TimestampMicrosecondBuilder::new().with_timezone("UTC")),
                ColType::Bytes => Col::Bytes(BinaryBuilder::new()),
                ColType::F64List => Col::F64List(ListBuilder::new(Float64Builder::new())),
                ColType::StrList => Col::StrList(ListBuilder::new(StringBuilder::new())),
            })
            .collect();
        Rows { table, cols, len: 0 }
    }

    /// Appends one row; `vals` follow the table's column order.
    pub fn push(&mut self, vals: &[Val]) {
        assert_eq!(vals.len(), self.cols.len(), "row width for table {}", self.table.name);
        for (col, v) in self.cols.iter_mut().zip(vals) {
            match (col, v) {
                (Col::Str(b), Val::Str(s)) => b.append_option(*s),
                (Col::Str(b), Val::String(s)) => b.append_option(s.as_deref()),
                (Col::I64(b), Val::Int(i)) => b.append_option(*i),
                (Col::I32(b), Val::Int(i)) => {
                    b.append_option(i.map(|x| x.clamp(i32::MIN as i64, i32::MAX as i64) as i32))
                }
                (Col::F64(b), Val::F64(f)) => b.append_option(*f),
                (Col::Bool(b), Val::Bool(x)) => b.append_option(*x),
                (Col::Time(b), Val::TimeUs(t)) => b.append_value(*t),
                (Col::Bytes(b), Val::Bytes(x)) => b.append_value(x),
                (Col::F64List(b), Val::F64s(xs)) => {
                    b.values().append_slice(xs);
                    b.append(true);
                }
                (Col::StrList(b), Val::Strs(xs)) => {
                    for x in xs {
                        b.values().append_value(x);
                    }
                    b.append(true);
                }
                (_, v) => panic!("table {}: value {v:?} does not fit its column", self.table.name),
            }
        }
        self.len += 1;
    }

    /// Takes the accumulated rows as a record batch (None when empty).
    pub fn finish(&mut self) -> Option<RecordBatch> {
        if self.len == 0 {
            return None;
        }
        let arrays: Vec<ArrayRef> = self
            .cols
            .iter_mut()
            .map(|c| -> ArrayRef {
                match c {
                    Col::Str(b) => Arc::new(b.finish()),
                    Col::I64(b) => Arc::new(b.finish()),
                    Col::I32(b) => Arc::new(b.finish()),
                    Col::F64(b) => Arc::new(b.finish()),
                    Col::Bool(b) => Arc::new(b.finish()),
                    Col::Time(b) => Arc::new(b.finish()),
                    Col::Bytes(b) => Arc::new(b.finish()),
                    Col::F64List(b) => Arc::new(b.finish()),
                    Col::StrList(b) => Arc::new(b.finish()),
                }
            })
            .collect();
        self.len = 0;
        Some(
            RecordBatch::try_new(Arc::new(self.table.arrow_schema()), arrays)
                .expect("builders follow the table schema"),
        )
    }
}
