//! Statistical SQL functions: Beta posterior and Wilson interval.
//!
//! - `beta_mean(s, f, a, b)`: mean of Beta(a + s, b + f), the posterior of a success probability
//!   after `s` successes and `f` failures under a Beta(a, b) prior.
//! - `beta_lower(s, f, a, b, level)`, `beta_upper(…)`: the equal-tailed `level` credible interval
//!   of that posterior (quantiles (1 − level)/2 and (1 + level)/2).
//! - `wilson_lower(s, n, level)`, `wilson_upper(…)`: Wilson score interval of `s` successes in `n`.
//!
//! Arguments are coerced to DOUBLE; a NULL argument or an invalid one (negative count, level
//! outside (0, 1), a non-positive prior) gives NULL.

use deltalake::datafusion::arrow::array::{Array, ArrayRef, AsArray, Float64Array};
use deltalake::datafusion::arrow::datatypes::{DataType, Float64Type};
use deltalake::datafusion::common::Result;
use deltalake::datafusion::logical_expr::{
    ColumnarValue, ScalarFunctionArgs, ScalarUDF, ScalarUDFImpl, Signature, Volatility,
};
use deltalake::datafusion::prelude::SessionContext;
use statrs::distribution::{Beta, ContinuousCDF, Normal};
use std::sync::Arc;

/// Posterior mean of Beta(a + s, b + f).
pub fn beta_mean(s: f64, f: f64, a: f64, b: f64) -> Option<f64> {
    (s >= 0.0 && f >= 0.0 && a > 0.0 && b > 0.0).then(|| (a + s) / (a + s + b + f))
}

/// Quantile `q` of Beta(a + s, b + f).
pub fn beta_quantile(s: f64, f: f64, a: f64, b: f64, q: f64) -> Option<f64> {
    if !(s >= 0.0 && f >= 0.0 && a > 0.0 && b > 0.0 && (0.0..=1.0).contains(&q)) {
        return None;
    }
    Beta::new(a + s, b + f).ok().map(|d| d.inverse_cdf(q))
}

/// Wilson score interval of `s` successes in `n` trials at `level`: (lower, upper).
pub fn wilson(s: f64, n: f64, level: f64) -> Option<(f64, f64)> {
    if !(n > 0.0 && s >= 0.0 && s <= n && level > 0.0 && level < 1.0) {
        return None;
    }
    let z = Normal::standard().inverse_cdf(0.5 + level / 2.0);
    let p = s / n;
    let d = 1.0 + z * z / n;
    let c = p + z * z / (2.0 * n);
    let h = z * ((p * (1.0 - p) + z * z / (4.0 * n)) / n).sqrt();
    Some((((c - h) / d).max(0.0), ((c + h) / d).min(1.0)))
}

/// A scalar function of `arity` DOUBLE arguments.
#[derive(Debug)]
struct StatFn {
    name: &'static str,
    signature: Signature,
    f: fn(&[f64]) -> Option<f64>,
}

// functions are identified by name (names are unique in a session)
impl PartialEq for StatFn {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name && self.signature == other.signature
    }
}

impl Eq for StatFn {}

impl std::hash::Hash for StatFn {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.name.hash(h);
        self.signature.hash(h);
    }
}

impl ScalarUDFImpl for StatFn {
    fn name(&self) -> &str {
        self.name
    }

    fn signature(&self) -> &Signature {
        &self.signature
    }

    fn return_type(&self, _args: &[DataType]) -> Result<DataType> {
        Ok(DataType::Float64)
    }

    fn invoke_with_args(&self, args: ScalarFunctionArgs) -> Result<ColumnarValue> {
        let n = args.number_rows;
        let arrays: Vec<ArrayRef> = args.args.iter().map(|a| a.to_array(n)).collect::<Result<Vec<_>>>()?;
        let cols: Vec<&Float64Array> = arrays.iter().map(|a| a.as_primitive::<Float64Type>()).collect();
        let mut x = vec![0.0; cols.len()];
        let out: Float64Array = (0..n)
            .map(|i| {
                for (k, c) in cols.iter().enumerate() {
                    if c.is_null(i) {
                        return None;
                    }
                    x[k] = c.value(i);
                }
                (self.f)(&x)
            })
            .collect();
        Ok(ColumnarValue::Array(Arc::new(out)))
    }
}

fn udf(name: &'static str, arity: usize, f: fn(&[f64]) -> Option<f64>) -> ScalarUDF {
    ScalarUDF::new_from_impl(StatFn {
        name,
        signature: Signature::uniform(arity, vec![DataType::Float64], Volatility::Immutable),
        f,
    })
}

/// Every function of this module.
pub fn all() -> Vec<ScalarUDF> {
    vec![
        udf("beta_mean", 4, |x| beta_mean(x[0], x[1], x[2], x[3])),
        udf("beta_lower", 5, |x| {
            (x[4] > 0.0 && x[4] < 1.0).then(|| beta_quantile(x[0], x[1], x[2], x[3], (1.0 - x[4]) / 2.0)).flatten()
        }),
        udf("beta_upper", 5, |x| {
            (x[4] > 0.0 && x[4] < 1.0).then(|| beta_quantile(x[0], x[1], x[2], x[3], (1.0 + x[4]) / 2.0)).flatten()
        }),
        udf("wilson_lower", 3, |x| wilson(x[0], x[1], x[2]).map(|w| w.0)),
        udf("wilson_upper", 3, |x| wilson(x[0], x[1], x[2]).map(|w| w.1)),
    ]
}

/// Registers every function in a session.
pub fn register(ctx: &SessionContext) {
    for f in all() {
        ctx.register_udf(f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_values() {
        // Beta(1+3, 1+7): mean 4/12
        assert!((beta_mean(3.0, 7.0, 1.0, 1.0).unwrap() - 1.0 / 3.0).abs() < 1e-12);
        // the median of Beta(2, 2) is 0.5; Beta(1, 1) quantiles are the identity
        assert!((beta_quantile(1.0, 1.0, 1.0, 1.0, 0.5).unwrap() - 0.5).abs() < 1e-9);
        assert!((beta_quantile(0.0, 0.0, 1.0, 1.0, 0.025).unwrap() - 0.025).abs() < 1e-9);
        // Wilson 95% for 8/10: (0.4902, 0.9433) (Newcombe 1998, method 3)
        let (lo, hi) = wilson(8.0, 10.0, 0.95).unwrap();
        assert!((lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3, "{lo} {hi}");
        assert_eq!(wilson(11.0, 10.0, 0.95), None);
        assert_eq!(beta_mean(-1.0, 1.0, 1.0, 1.0), None);
    }
}
