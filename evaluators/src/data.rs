//! The training data, read from the lake through `query`'s training queries only.

use query::arrow::array::{Array, ArrayRef, AsArray, RecordBatch};
use query::arrow::compute::{cast_with_options, concat_batches, CastOptions};
use query::arrow::datatypes::{DataType, Float64Type, Int64Type, Schema};
use query::{training, AsOf, SessionOptions};
use schema::log::context as key;
use serde_json::Value;

/// One ended atomic invocation with its context.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Invocation {
    /// Run id.
    pub run_id: String,
    /// Run start (ns since the epoch).
    pub run_start_ns: i64,
    /// Design of the run.
    pub design: String,
    /// Invocation id within the run.
    pub invocation_id: i64,
    /// Start (ns since the epoch).
    pub start_ns: i64,
    /// End (ns since the epoch; the start when not logged).
    pub end_ns: i64,
    /// 1-based step.
    pub step_index: i64,
    /// Atomic skill.
    pub skill: String,
    /// Enclosing meta skill.
    pub meta_skill: String,
    /// Executing robot.
    pub robot: String,
    /// Brick instance, if the skill handles one.
    pub brick: Option<String>,
    /// Policy id.
    pub policy: String,
    /// True when the invocation failed (failure or aborted).
    pub failed: bool,
    /// Failure mode.
    pub failure_mode: Option<String>,
    /// Duration (s).
    pub duration_s: f64,
    /// The p_fail the planner predicted when it planned this invocation.
    pub predicted_p_fail: Option<f64>,
    /// Target layer.
    pub layer: i64,
    /// Step supported by the other arm.
    pub supported: bool,
    /// Previous uses of the brick instance.
    pub brick_uses: i64,
    /// Times the brick was replaced by a new one (context `brick_serial`; 0: the original).
    pub brick_serial: u32,
    /// Retry number.
    pub attempt: i64,
    /// Transit near the structure at layer ≥ 3 (executor context).
    pub cluttered: bool,
    /// Move into or out of the region over the structure.
    pub near_structure: bool,
    /// Brick type id (0 if unknown).
    pub brick_type: u32,
    /// Nominal (kinematic) duration the plan gave (s; 0 if unknown).
    pub nominal_duration_s: f64,
    /// Inserted perception check.
    pub inserted: bool,
    /// A perception check verified this invocation.
    pub verified: bool,
    /// Whether the failure was noticed (None for successes).
    pub detected: Option<bool>,
    /// A structure check's verdict: true when it raised an alarm (None for other skills, or when
    /// no reading was logged).
    pub alarm: Option<bool>,
    /// Simulator ground truth, when the log carries it: the uncorrected calibration offset left
    /// at this invocation (mm). For evaluating against the truth only; no model reads it.
    pub sim_residual_offset_mm: Option<f64>,
}

/// One tool-offset estimate of the wrist camera.
#[derive(Debug, Clone, PartialEq)]
pub struct OffsetObs {
    /// Run id.
    pub run_id: String,
    /// Run start (ns).
    pub run_start_ns: i64,
    /// Robot.
    pub robot: String,
    /// Log time (ns).
    pub log_ns: i64,
    /// Estimate (mm), x and y.
    pub offset_mm: [f64; 2],
}

/// One run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// Run id.
    pub run_id: String,
    /// Start (ns).
    pub start_ns: i64,
    /// Design.
    pub design: String,
    /// `success`, `failure` or None (cut off).
    pub outcome: Option<String>,
    /// Why the run ended (`schema::log::reason`), None if cut off.
    pub reason: Option<String>,
}

/// Everything the evaluators are fitted from.
#[derive(Debug, Clone, Default)]
pub struct TrainingData {
    /// Atomic invocations in run-start order.
    pub invocations: Vec<Invocation>,
    /// Tool-offset observations.
    pub offsets: Vec<OffsetObs>,
    /// Runs in start order.
    pub runs: Vec<RunRow>,
    /// Delta version of the `files` registry the data was read at.
    pub lake_version: Option<u64>,
    /// sha256 over the sorted visible source files: equal fingerprints, equal data.
    pub fingerprint: String,
}

/// An error reading the training data, naming the query, row and column.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The lake could not be queried.
    #[error(transparent)]
    Query(#[from] query::QueryError),
    /// A training query's results could not be read back.
    #[error("training query {query}: {source}")]
    Results {
        /// Query name.
        query: &'static str,
        /// The error.
        source: query::ArrowError,
    },
    /// A training query did not return a column the evaluators read.
    #[error("training query {query}: no column {column}")]
    Column {
        /// Query name.
        query: &'static str,
        /// Column.
        column: &'static str,
    },
    /// A column's values do not convert to the type the evaluators read it as.
    #[error("training query {query}: column {column} ({from}): {source}")]
    Cast {
        /// Query name.
        query: &'static str,
        /// Column.
        column: &'static str,
        /// The column's type.
        from: String,
        /// The error.
        source: query::ArrowError,
    },
    /// A value did not parse.
    #[error("training query {query}: row {row}: column {column} = {value:?}: {message}")]
    Value {
        /// Query name.
        query: &'static str,
        /// 0-based row.
        row: usize,
        /// Column.
        column: &'static str,
        /// Value.
        value: String,
        /// What is wrong.
        message: String,
    },
}

/// A training query's result, its columns read by name and type. The SQL file is the one
/// definition of what a query returns: a column it does not return is an error naming it.
struct Columns {
    query: &'static str,
    batch: RecordBatch,
}

impl Columns {
    /// Runs training query `query`.
    async fn read(ctx: &query::Session, query: &'static str) -> Result<Columns, DataError> {
        let batches = training(ctx, query).await?;
        let batch = match batches.first() {
            Some(first) => {
                concat_batches(&first.schema(), &batches).map_err(|source| DataError::Results { query, source })?
            }
            None => RecordBatch::new_empty(std::sync::Arc::new(Schema::empty())),
        };
        Ok(Columns { query, batch })
    }

    fn rows(&self) -> usize {
        self.batch.num_rows()
    }

    /// Column `name` cast to `to`; a value that does not convert is an error, not a null.
    fn column(&self, name: &'static str, to: &DataType) -> Result<ArrayRef, DataError> {
        if self.batch.num_columns() == 0 {
            return Ok(query::arrow::array::new_empty_array(to));
        }
        let c = self.batch.column_by_name(name).ok_or(DataError::Column { query: self.query, column: name })?;
        let opts = CastOptions { safe: false, ..Default::default() };
        cast_with_options(c, to, &opts).map_err(|source| DataError::Cast {
            query: self.query,
            column: name,
            from: c.data_type().to_string(),
            source,
        })
    }

    fn strs(&self, name: &'static str) -> Result<Vec<Option<String>>, DataError> {
        let a = self.column(name, &DataType::Utf8)?;
        let a = a.as_string::<i32>();
        Ok((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i).to_string())).collect())
    }

    fn i64s(&self, name: &'static str) -> Result<Vec<Option<i64>>, DataError> {
        let a = self.column(name, &DataType::Int64)?;
        Ok(a.as_primitive::<Int64Type>().iter().collect())
    }

    fn f64s(&self, name: &'static str) -> Result<Vec<Option<f64>>, DataError> {
        let a = self.column(name, &DataType::Float64)?;
        Ok(a.as_primitive::<Float64Type>().iter().collect())
    }

    fn bools(&self, name: &'static str) -> Result<Vec<Option<bool>>, DataError> {
        let a = self.column(name, &DataType::Boolean)?;
        Ok(a.as_boolean().iter().collect())
    }
}

fn residual(ctx: &Value) -> Option<f64> {
    let v = |k: &str, i: usize| ctx.get(k).and_then(|a| a.get(i)).and_then(Value::as_f64);
    let (x, y) = (v(key::CALIBRATION_OFFSET_MM, 0)?, v(key::CALIBRATION_OFFSET_MM, 1)?);
    let (cx, cy) = (v(key::CORRECTION_MM, 0).unwrap_or(0.0), v(key::CORRECTION_MM, 1).unwrap_or(0.0));
    Some(((x - cx).powi(2) + (y - cy).powi(2)).sqrt())
}

/// Reads the training data of the lake at `location` (as of `as_of`).
pub async fn load(location: &str, as_of: AsOf) -> Result<TrainingData, DataError> {
    let ctx = query::open(location, &SessionOptions { as_of, ..Default::default() }).await?;
    let mut out = TrainingData { lake_version: query::lake_version(location).await?, ..Default::default() };
    out.invocations = invocations(&Columns::read(&ctx, "invocations").await?)?;
    out.offsets = offsets(&Columns::read(&ctx, "offsets").await?)?;
    let c = Columns::read(&ctx, "runs").await?;
    let (run, start, design) = (c.strs("run_id")?, c.i64s("start_ns")?, c.strs("design")?);
    let (outcome, reason) = (c.strs("outcome")?, c.strs("reason")?);
    for i in 0..c.rows() {
        out.runs.push(RunRow {
            run_id: run[i].clone().unwrap_or_default(),
            start_ns: start[i].unwrap_or(0),
            design: design[i].clone().unwrap_or_default(),
            outcome: outcome[i].clone(),
            reason: reason[i].clone(),
        });
    }
    // the watermark's one column, whatever its name, as text
    let c = Columns::read(&ctx, "watermark").await?;
    let mut h = schema::sha256::Sha256::new();
    if c.batch.num_columns() > 0 {
        let col = query::arrow::compute::cast(c.batch.column(0), &DataType::Utf8)
            .map_err(|source| DataError::Results { query: c.query, source })?;
        let col = col.as_string::<i32>();
        for i in 0..col.len() {
            h.update(if col.is_valid(i) { col.value(i) } else { "" }.as_bytes());
            h.update(b"\n");
        }
    }
    out.fingerprint = h.finish_hex();
    Ok(out)
}

/// The `offsets` training rows (tool-offset estimates, m → mm).
fn offsets(c: &Columns) -> Result<Vec<OffsetObs>, DataError> {
    let (run, start, robot, log_ns) = (c.strs("run_id")?, c.i64s("run_start_ns")?, c.strs("robot")?, c.i64s("log_ns")?);
    let (x, y) = (c.f64s("offset_x")?, c.f64s("offset_y")?);
    Ok((0..c.rows())
        .map(|i| OffsetObs {
            run_id: run[i].clone().unwrap_or_default(),
            run_start_ns: start[i].unwrap_or(0),
            robot: robot[i].clone().unwrap_or_default(),
            log_ns: log_ns[i].unwrap_or(0),
            offset_mm: [x[i].unwrap_or(0.0) * 1e3, y[i].unwrap_or(0.0) * 1e3],
        })
        .collect())
}

/// The `invocations` training rows.
fn invocations(c: &Columns) -> Result<Vec<Invocation>, DataError> {
    let s = |n| c.strs(n);
    let (run, design, skill, meta, robot) = (s("run_id")?, s("design")?, s("skill")?, s("meta_skill")?, s("robot")?);
    let (brick, policy, outcome) = (s("brick")?, s("policy")?, s("outcome")?);
    let (mode, context) = (s("failure_mode")?, s("context")?);
    let n = |n| c.i64s(n);
    let (run_start, id, start, end) = (n("run_start_ns")?, n("invocation_id")?, n("start_ns")?, n("end_ns")?);
    let (step, layer, uses, attempt) = (n("step_index")?, n("layer")?, n("brick_uses")?, n("attempt")?);
    let (duration, predicted) = (c.f64s("duration_s")?, c.f64s("predicted_p_fail")?);
    let b = |n| c.bools(n);
    let (detected, supported, cluttered, alarm) = (b("detected")?, b("supported")?, b("cluttered")?, b("alarm")?);
    let mut out = Vec::with_capacity(c.rows());
    for i in 0..c.rows() {
        let text = context[i].as_deref().unwrap_or("{}");
        let ctx_json: Value = serde_json::from_str(text).map_err(|e| DataError::Value {
            query: c.query,
            row: i,
            column: "context",
            value: text.to_string(),
            message: e.to_string(),
        })?;
        let cb = |k: &str| ctx_json.get(k).and_then(Value::as_bool).unwrap_or(false);
        let owned = |v: &[Option<String>]| v[i].clone().unwrap_or_default();
        out.push(Invocation {
            run_id: owned(&run),
            run_start_ns: run_start[i].unwrap_or(0),
            design: owned(&design),
            invocation_id: id[i].unwrap_or(0),
            start_ns: start[i].unwrap_or(0),
            end_ns: end[i].or(start[i]).unwrap_or(0),
            step_index: step[i].unwrap_or(0),
            skill: owned(&skill),
            meta_skill: owned(&meta),
            robot: owned(&robot),
            brick: brick[i].clone(),
            policy: owned(&policy),
            failed: outcome[i].as_deref() != Some("success"),
            failure_mode: mode[i].clone(),
            duration_s: duration[i].unwrap_or(0.0),
            predicted_p_fail: predicted[i],
            layer: layer[i].unwrap_or(0),
            supported: supported[i] == Some(true),
            brick_uses: uses[i].unwrap_or(0),
            brick_serial: ctx_json.get(key::BRICK_SERIAL).and_then(Value::as_u64).unwrap_or(0) as u32,
            attempt: attempt[i].unwrap_or(0),
            cluttered: cluttered[i] == Some(true),
            near_structure: cb(key::NEAR_STRUCTURE),
            brick_type: ctx_json.get(key::BRICK_TYPE).and_then(Value::as_u64).unwrap_or(0) as u32,
            nominal_duration_s: ctx_json.get(key::NOMINAL_DURATION_S).and_then(Value::as_f64).unwrap_or(0.0),
            inserted: cb(key::INSERTED),
            verified: cb(key::VERIFIED),
            detected: detected[i],
            alarm: alarm[i],
            sim_residual_offset_mm: residual(&ctx_json),
        });
    }
    Ok(out)
}

impl TrainingData {
    /// Splits by run start: the most recent `holdout` fraction of runs (at least one when there
    /// are two or more runs) is held out. Returns (train, held-out).
    pub fn split(&self, holdout: f64) -> (TrainingData, TrainingData) {
        let n = self.runs.len();
        let k = if n >= 2 { ((n as f64 * holdout).round() as usize).clamp(1, n - 1) } else { 0 };
        let held: std::collections::HashSet<&str> = self.runs[n - k..].iter().map(|r| r.run_id.as_str()).collect();
        let part = |keep: bool| TrainingData {
            invocations: self
                .invocations
                .iter()
                .filter(|i| held.contains(i.run_id.as_str()) != keep)
                .cloned()
                .collect(),
            offsets: self.offsets.iter().filter(|o| held.contains(o.run_id.as_str()) != keep).cloned().collect(),
            runs: self.runs.iter().filter(|r| held.contains(r.run_id.as_str()) != keep).cloned().collect(),
            lake_version: self.lake_version,
            fingerprint: self.fingerprint.clone(),
        };
        (part(true), part(false))
    }
}
