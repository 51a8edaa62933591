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
    /// List of borrowed strings.
    StrRefs(&'a [&'a str]),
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

/// How big a column's last batch was on this thread: (rows, list values, bytes of string data).
#[derive(Debug, Clone, Copy, Default)]
struct Size {
    rows: usize,
    values: usize,
    bytes: usize,
}

thread_local! {
    /// Per table, the sizes of the columns of the batch this thread finished last. A decode
    /// thread reads one file after another of much the same shape, so the next file's builders
    /// start at that size instead of doubling up to it (each doubling copied the column and
    /// touched fresh pages: ~a quarter of ingest's page faults).
    static LAST: std::cell::RefCell<std::collections::HashMap<&'static str, Vec<Size>>> = Default::default();
}

impl Rows {
    /// Empty builders for `table`, sized like the last batch of it this thread finished.
    pub fn new(table: &'static Table) -> Rows {
        let last = LAST.with(|l| l.borrow().get(table.name).cloned()).unwrap_or_default();
        let cols = table
            .columns
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let Size { rows: n, values: v, bytes: b } = last.get(i).copied().unwrap_or_default();
                match c.ty {
                    ColType::Str => Col::Str(StringBuilder::with_capacity(n, b)),
                    ColType::I64 => Col::I64(Int64Builder::with_capacity(n)),
                    ColType::I32 => Col::I32(Int32Builder::with_capacity(n)),
                    ColType::F64 => Col::F64(Float64Builder::with_capacity(n)),
                    ColType::Bool => Col::Bool(BooleanBuilder::with_capacity(n)),
                    ColType::Time => Col::Time(TimestampMicrosecondBuilder::with_capacity(n).with_timezone("UTC")),
                    ColType::Bytes => Col::Bytes(BinaryBuilder::with_capacity(n, b)),
                    ColType::F64List => Col::F64List(ListBuilder::with_capacity(Float64Builder::with_capacity(v), n)),
                    ColType::StrList => Col::StrList(ListBuilder::with_capacity(StringBuilder::with_capacity(v, b), n)),
                }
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
                (Col::StrList(b), Val::StrRefs(xs)) => {
                    for x in *xs {
                        b.values().append_value(x);
                    }
                    b.append(true);
                }
                (_, v) => panic!("table {}: value {v:?} does not fit its column", self.table.name),
            }
        }
        self.len += 1;
    }

    /// Takes the accumulated rows as a record batch (None when empty); the builders start again
    /// at the batch's size.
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
        LAST.with(|l| l.borrow_mut().insert(self.table.name, arrays.iter().map(size_of).collect()));
        // Arrow's builders restart empty; the next batch starts at this one's size instead.
        self.cols = Rows::new(self.table).cols;
        Some(
            RecordBatch::try_new(Arc::new(self.table.arrow_schema()), arrays)
                .expect("builders follow the table schema"),
        )
    }
}

/// The [`Size`] of a finished column.
fn size_of(a: &ArrayRef) -> Size {
    use deltalake::arrow::array::{Array, AsArray};
    use deltalake::arrow::datatypes::DataType;
    let rows = a.len();
    match a.data_type() {
        DataType::Utf8 => Size { rows, values: 0, bytes: a.as_string::<i32>().value_data().len() },
        DataType::Binary => Size { rows, values: 0, bytes: a.as_binary::<i32>().value_data().len() },
        DataType::List(_) => {
            let values = a.as_list::<i32>().values();
            let bytes = values.as_string_opt::<i32>().map(|s| s.value_data().len()).unwrap_or(0);
            Size { rows, values: values.len(), bytes }
        }
        _ => Size { rows, values: 0, bytes: 0 },
    }
}
