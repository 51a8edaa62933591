//! The training data, read from the lake through `query`'s training queries only.

use query::{string_rows, training, AsOf, SessionOptions};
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

struct Row<'a> {
    query: &'static str,
    i: usize,
    cells: &'a [Option<String>],
    names: &'static [&'static str],
}

impl Row<'_> {
    fn get(&self, col: &'static str) -> Option<&str> {
        let k = self.names.iter().position(|n| *n == col).expect("known column");
        self.cells.get(k).and_then(|c| c.as_deref())
    }
    fn err(&self, column: &'static str, value: &str, message: &str) -> DataError {
        DataError::Value { query: self.query, row: self.i, column, value: value.into(), message: message.into() }
    }
    fn s(&self, col: &'static str) -> String {
        self.get(col).unwrap_or_default().to_string()
    }
    fn i64(&self, col: &'static str) -> Result<i64, DataError> {
        match self.get(col) {
            None => Ok(0),
            Some(v) => v.parse().map_err(|_| self.err(col, v, "not an integer")),
        }
    }
    fn f64(&self, col: &'static str) -> Result<Option<f64>, DataError> {
        match self.get(col) {
            None => Ok(None),
            Some(v) => v.parse().map(Some).map_err(|_| self.err(col, v, "not a number")),
        }
    }
    fn bool(&self, col: &'static str) -> bool {
        self.get(col) == Some("true")
    }
}

const INV_COLS: &[&str] = &[
    "run_id",
    "run_start_ns",
    "design",
    "invocation_id",
    "start_ns",
    "end_ns",
    "step_index",
    "skill",
    "meta_skill",
    "robot",
    "brick",
    "policy",
    "outcome",
    "failure_mode",
    "detected",
    "duration_s",
    "predicted_p_fail",
    "layer",
    "supported",
    "brick_uses",
    "attempt",
    "cluttered",
    "context",
    "alarm",
];
const OFF_COLS: &[&str] = &["run_id", "run_start_ns", "robot", "log_ns", "offset_x", "offset_y"];
const RUN_COLS: &[&str] = &["run_id", "start_ns", "design", "outcome", "survival_length", "steps_total", "reason"];

fn residual(ctx: &Value) -> Option<f64> {
    let v = |k: &str, i: usize| ctx.get(k).and_then(|a| a.get(i)).and_then(Value::as_f64);
    let (x, y) = (v(key::CALIBRATION_OFFSET_MM, 0)?, v(key::CALIBRATION_OFFSET_MM, 1)?);
    let (cx, cy) = (v(key::CORRECTION_MM, 0).unwrap_or(0.0), v(key::CORRECTION_MM, 1).unwrap_or(0.0));
    Some(((x - cx).powi(2) + (y - cy).powi(2)).sqrt())
}

/// The rows of training query `name`, every value as a string.
async fn rows(ctx: &query::Session, name: &'static str) -> Result<Vec<Vec<Option<String>>>, DataError> {
    string_rows(&training(ctx, name).await?).map_err(|e| DataError::Results { query: name, source: e })
}

/// Reads the training data of the lake at `location` (as of `as_of`).
pub async fn load(location: &str, as_of: AsOf) -> Result<TrainingData, DataError> {
    let ctx = query::open(location, &SessionOptions { as_of, ..Default::default() }).await?;
    let mut out = TrainingData { lake_version: query::lake_version(location).await?, ..Default::default() };
    for (i, cells) in rows(&ctx, "invocations").await?.iter().enumerate() {
        let r = Row { query: "invocations", i, cells, names: INV_COLS };
        let ctx_json: Value = serde_json::from_str(r.get("context").unwrap_or("{}"))
            .map_err(|e| r.err("context", r.get("context").unwrap_or(""), &e.to_string()))?;
        let cb = |k: &str| ctx_json.get(k).and_then(Value::as_bool).unwrap_or(false);
        out.invocations.push(Invocation {
            run_id: r.s("run_id"),
            run_start_ns: r.i64("run_start_ns")?,
            design: r.s("design"),
            invocation_id: r.i64("invocation_id")?,
            start_ns: r.i64("start_ns")?,
            end_ns: match r.get("end_ns") {
                Some(_) => r.i64("end_ns")?,
                None => r.i64("start_ns")?,
            },
            step_index: r.i64("step_index")?,
            skill: r.s("skill"),
            meta_skill: r.s("meta_skill"),
            robot: r.s("robot"),
            brick: r.get("brick").map(str::to_string),
            policy: r.s("policy"),
            failed: r.get("outcome") != Some("success"),
            failure_mode: r.get("failure_mode").map(str::to_string),
            duration_s: r.f64("duration_s")?.unwrap_or(0.0),
            predicted_p_fail: r.f64("predicted_p_fail")?,
            layer: r.i64("layer")?,
            supported: r.bool("supported"),
            brick_uses: r.i64("brick_uses")?,
            brick_serial: ctx_json.get(key::BRICK_SERIAL).and_then(Value::as_u64).unwrap_or(0) as u32,
            attempt: r.i64("attempt")?,
            cluttered: r.bool("cluttered"),
            near_structure: cb(key::NEAR_STRUCTURE),
            brick_type: ctx_json.get(key::BRICK_TYPE).and_then(Value::as_u64).unwrap_or(0) as u32,
            nominal_duration_s: ctx_json.get(key::NOMINAL_DURATION_S).and_then(Value::as_f64).unwrap_or(0.0),
            inserted: cb(key::INSERTED),
            verified: cb(key::VERIFIED),
            detected: r.get("detected").map(|d| d == "true"),
            alarm: r.get("alarm").map(|d| d == "true"),
            sim_residual_offset_mm: residual(&ctx_json),
        });
    }
    for (i, cells) in rows(&ctx, "offsets").await?.iter().enumerate() {
        let r = Row { query: "offsets", i, cells, names: OFF_COLS };
        out.offsets.push(OffsetObs {
            run_id: r.s("run_id"),
            run_start_ns: r.i64("run_start_ns")?,
            robot: r.s("robot"),
            log_ns: r.i64("log_ns")?,
            offset_mm: [r.f64("offset_x")?.unwrap_or(0.0) * 1e3, r.f64("offset_y")?.unwrap_or(0.0) * 1e3],
        });
    }
    for (i, cells) in rows(&ctx, "runs").await?.iter().enumerate() {
        let r = Row { query: "runs", i, cells, names: RUN_COLS };
        out.runs.push(RunRow {
            run_id: r.s("run_id"),
            start_ns: r.i64("start_ns")?,
            design: r.s("design"),
            outcome: r.get("outcome").map(str::to_string),
            reason: r.get("reason").map(str::to_string),
        });
    }
    let mut h = schema::sha256::Sha256::new();
    for cells in rows(&ctx, "watermark").await? {
        h.update(cells.first().cloned().flatten().unwrap_or_default().as_bytes());
        h.update(b"\n");
    }
    out.fingerprint = h.finish_hex();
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
