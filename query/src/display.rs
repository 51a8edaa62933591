//! Terminal tables of query results: Arrow's pretty printer with floats shown to
//! [`TABLE_DIGITS`] significant digits (CSV, JSON and Parquet output keep every digit).

use deltalake::datafusion::arrow::array::{Array, AsArray, RecordBatch};
use deltalake::datafusion::arrow::datatypes::{DataType, Field, Float32Type, Float64Type};
use deltalake::datafusion::arrow::error::ArrowError;
use deltalake::datafusion::arrow::util::display::{
    ArrayFormatter, ArrayFormatterFactory, DisplayIndex, FormatOptions, FormatResult,
};
use deltalake::datafusion::arrow::util::pretty::pretty_format_batches_with_options;
use std::fmt::Write;

/// Significant digits of a float in a terminal table.
pub const TABLE_DIGITS: i32 = 6;

/// `v` rounded to `digits` significant digits (non-finite values and zero as they are).
pub fn round_significant(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let exp = digits - 1 - v.abs().log10().floor() as i32;
    // scale by an exact power of ten in both directions, so the result prints shortest
    let r = if exp >= 0 {
        let m = 10f64.powi(exp.min(300));
        (v * m).round() / m
    } else {
        let m = 10f64.powi((-exp).min(300));
        (v / m).round() * m
    };
    if r.is_finite() {
        r
    } else {
        v
    }
}

/// Query results as a boxed text table, floats rounded to [`TABLE_DIGITS`] significant digits.
pub fn table(batches: &[RecordBatch]) -> Result<String, ArrowError> {
    let factory = RoundedFloats;
    let options = FormatOptions::default().with_display_error(true).with_formatter_factory(Some(&factory));
    Ok(pretty_format_batches_with_options(batches, &options)?.to_string())
}

/// Formats Float64/Float32 columns rounded; every other type the default way.
#[derive(Debug)]
struct RoundedFloats;

impl ArrayFormatterFactory for RoundedFloats {
    fn create_array_formatter<'f>(
        &self,
        array: &'f dyn Array,
        options: &FormatOptions<'f>,
        _field: Option<&'f Field>,
    ) -> Result<Option<ArrayFormatter<'f>>, ArrowError> {
        let null = options.null();
        let shown: Box<dyn DisplayIndex + 'f> = match array.data_type() {
            DataType::Float64 => {
                Box::new(Floats { array, null, value: |a, i| a.as_primitive::<Float64Type>().value(i) })
            }
            DataType::Float32 => {
                Box::new(Floats { array, null, value: |a, i| f64::from(a.as_primitive::<Float32Type>().value(i)) })
            }
            _ => return Ok(None),
        };
        Ok(Some(ArrayFormatter::new(shown, options.safe())))
    }
}

/// A float column shown rounded.
struct Floats<'a> {
    array: &'a dyn Array,
    null: &'a str,
    value: fn(&dyn Array, usize) -> f64,
}

impl DisplayIndex for Floats<'_> {
    fn write(&self, idx: usize, f: &mut dyn Write) -> FormatResult {
        if self.array.is_null(idx) {
            f.write_str(self.null)?;
        } else {
            let v = round_significant((self.value)(self.array, idx), TABLE_DIGITS);
            write!(f, "{v:?}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use deltalake::datafusion::arrow::array::{Float64Array, Int64Array};
    use deltalake::datafusion::arrow::datatypes::Schema;
    use std::sync::Arc;

    #[test]
    fn floats_show_six_significant_digits_and_other_columns_are_untouched() {
        assert_eq!(round_significant(0.03376857271499325, 6), 0.0337686);
        assert_eq!(round_significant(1234567.891, 6), 1234570.0);
        assert_eq!(round_significant(-0.000012345678, 6), -0.0000123457);
        assert_eq!(round_significant(0.016, 6), 0.016);
        assert!(round_significant(f64::NAN, 6).is_nan());
        let schema = Arc::new(Schema::new(vec![
            Field::new("p", DataType::Float64, true),
            Field::new("n", DataType::Int64, false),
        ]));
        let b = RecordBatch::try_new(
            schema,
            vec![
                Arc::new(Float64Array::from(vec![Some(0.026663910831495437), None, Some(3.0)])),
                Arc::new(Int64Array::from(vec![123456789012, 2, 3])),
            ],
        )
        .unwrap();
        let t = table(&[b]).unwrap();
        assert!(t.contains("| 0.0266639 | 123456789012 |"), "{t}");
        assert!(t.contains("| 3.0       | 3            |"), "{t}");
        assert!(!t.contains("0.026663910831495437"), "{t}");
    }
}
