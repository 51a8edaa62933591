//! `export lerobot`: the lake's signals as a LeRobot dataset (format v3.0, as `lerobot` 0.4.4
//! reads it), one episode per run, meta or atomic invocation, with skill outcome labels.
//!
//! - Episodes are the rows of `query/sql/export_episodes.sql` at the chosen level, filtered by
//!   `--where` (parsed as a DataFusion expression over those columns, not spliced into SQL).
//! - Each episode's frames lie on a fixed grid `start + k/fps`; every signal stream (joint states,
//!   wrenches, commands of each chosen arm) is aligned onto it with a backward as-of join
//!   per (run, robot). Joint states and wrenches must be at most `tolerance` old; frames where one
//!   is stale are trimmed from the episode's ends and counted, and an episode with a stale frame
//!   in its middle is dropped and counted (its timestamps could not be spaced exactly 1/fps).
//!   Commands are held: `action` is the latest commanded target, or the measured position before
//!   an arm's first command. `frame_time_ns` keeps each frame's absolute time (join key back to
//!   the lake's signal tables).
//! - Splits are deterministic: an episode's split comes from the sha256 of its id (`run_id` or
//!   `run_id/invocation_id`); episodes are written split by split, so `info.json`'s `splits` are
//!   contiguous episode ranges.
//! - Everything is written to a temporary directory beside the output and renamed at the end.

use crate::cameras::{self, image_key, option, CameraFeature, ImageStats, ImageStream};
use crate::language::{instruction, Semantics};
use crate::segments::ExportError;
use crate::video::{self, VideoFile, VideoShape};
use deltalake::arrow::array::{
    Array, ArrayRef, AsArray, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Float64Builder, Int64Array,
    Int64Builder, ListBuilder, RecordBatch, StringArray, StringBuilder, StructArray,
};
use deltalake::arrow::compute::{cast, concat_batches};
use deltalake::arrow::datatypes::{DataType, Field, Float64Type, Int64Type, Schema};
use deltalake::arrow::error::ArrowError;
use deltalake::datafusion::prelude::{col, lit, SessionContext};
use deltalake::parquet::arrow::ArrowWriter;
use deltalake::parquet::basic::{Compression, ZstdLevel};
use deltalake::parquet::file::properties::WriterProperties;
use serde_json::{json, Map, Value};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The LeRobot dataset format version written.
pub const CODEBASE_VERSION: &str = "v3.0";
/// Maximum data files per chunk directory (LeRobot's default).
pub const CHUNKS_SIZE: usize = 1000;
/// Target size of one data file in MB (LeRobot's default); a file is closed at the first episode
/// boundary past it.
pub const DATA_FILE_SIZE_MB: usize = 100;
/// Runs whose signals are loaded at once.
const RUNS_PER_CHUNK: usize = 16;
/// The quantiles LeRobot's stats carry.
const QUANTILES: [(f64, &str); 5] = [(0.01, "q01"), (0.10, "q10"), (0.50, "q50"), (0.90, "q90"), (0.99, "q99")];

/// What one episode is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeLevel {
    /// A whole run.
    Run,
    /// One meta invocation (e.g. PickAndPlace).
    Meta,
    /// One atomic invocation (e.g. Pick).
    Atomic,
}

impl EpisodeLevel {
    /// The `level` value of `export_episodes.sql`.
    pub fn as_str(self) -> &'static str {
        match self {
            EpisodeLevel::Run => "run",
            EpisodeLevel::Meta => "meta",
            EpisodeLevel::Atomic => "atomic",
        }
    }
}

/// Which arms the state and action vectors cover.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RobotSelection {
    /// Every robot of the lake, in name order (state = all arms' joints, concatenated).
    Both,
    /// One robot; episodes it takes no part in are left out.
    Named(String),
}

/// Options of a LeRobot export.
#[derive(Debug, Clone)]
pub struct LerobotOptions {
    /// Lake state and run filters (design, since, as-of).
    pub session: query::SessionOptions,
    /// Frames per second of the grid.
    pub fps: u32,
    /// Filter over the columns of `export_episodes.sql`.
    pub where_sql: Option<String>,
    /// Episode granularity.
    pub episode: EpisodeLevel,
    /// Splits with their fractions, in writing order (e.g. train 0.9, val 0.1).
    pub split: Vec<(String, f64)>,
    /// Arms of the state/action vectors.
    pub robot: RobotSelection,
    /// Maximum age of a joint-state or wrench sample at a frame, in ms.
    pub tolerance_ms: f64,
    /// Append each arm's wrench (fx, fy, fz, tx, ty, tz) to `observation.state`.
    pub wrench: bool,
    /// `robot_type` in `info.json`.
    pub robot_type: String,
    /// Replace a non-empty output directory.
    pub force: bool,
    /// Cameras (the `images` table's `camera`) exported as `observation.images.<camera>`.
    pub cameras: Vec<String>,
    /// Maximum age of a camera frame at a frame of the grid, in ms.
    pub image_tolerance_ms: f64,
    /// Store the cameras as MP4 video features (H.264, by `ffmpeg`) instead of PNG bytes in the
    /// data files.
    pub video: bool,
}

impl Default for LerobotOptions {
    fn default() -> Self {
        LerobotOptions {
            session: query::SessionOptions::default(),
            fps: 20,
            where_sql: None,
            episode: EpisodeLevel::Atomic,
            split: vec![("train".into(), 0.9), ("val".into(), 0.1)],
            robot: RobotSelection::Both,
            tolerance_ms: 100.0,
            wrench: true,
            robot_type: "skillbase_dual_arm".into(),
            force: false,
            cameras: vec![],
            image_tolerance_ms: 150.0,
            video: false,
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct LerobotReport {
    /// The dataset directory.
    pub path: PathBuf,
    /// Episodes that matched the selection.
    pub candidates: u64,
    /// Episodes written.
    pub episodes: u64,
    /// Frames written.
    pub frames: u64,
    /// Episodes written per split, in split order.
    pub splits: Vec<(String, u64)>,
    /// Distinct task strings.
    pub tasks: u64,
    /// Frames trimmed from episode ends because a stream was stale.
    pub frames_dropped_stale: u64,
    /// Episodes dropped because a stream went stale in their middle.
    pub episodes_dropped_gap: u64,
    /// Episodes dropped because no frame had fresh signals.
    pub episodes_dropped_empty: u64,
    /// Episodes dropped because they never ended (runs of cut-off recordings): no end, no label.
    pub episodes_dropped_unended: u64,
    /// Data files written.
    pub data_files: u64,
    /// Video files written (with `video`: one per camera and data file).
    pub video_files: u64,
    /// Bytes written.
    pub bytes: u64,
}

/// One candidate episode (a row of `export_episodes.sql`).
#[derive(Debug, Clone)]
struct Episode {
    run_id: String,
    invocation_id: Option<i64>,
    design: String,
    skill: String,
    verb: String,
    robots: Vec<String>,
    brick: Option<String>,
    context: String,
    start_ns: i64,
    end_ns: i64,
    outcome: String,
    failure_mode: Option<String>,
    level: String,
}

impl Episode {
    fn key(&self) -> String {
        match self.invocation_id {
            Some(i) => format!("{}/{i}", self.run_id),
            None => self.run_id.clone(),
        }
    }
}

fn qerr(what: &str) -> impl Fn(deltalake::datafusion::error::DataFusionError) -> ExportError + '_ {
    move |e| ExportError::Query(query::QueryError::Sql(format!("{what}: {e}")))
}

fn werr(p: &Path) -> impl Fn(String) -> ExportError + '_ {
    move |message| ExportError::Write { path: p.display().to_string(), message }
}

fn utf8(a: &ArrayRef) -> Result<Vec<Option<String>>, ArrowError> {
    let a = cast(a, &DataType::Utf8)?;
    let s = a.as_string::<i32>();
    Ok((0..s.len()).map(|i| s.is_valid(i).then(|| s.value(i).to_string())).collect())
}

fn i64s(a: &ArrayRef) -> Result<Vec<Option<i64>>, ArrowError> {
    let a = cast(a, &DataType::Int64)?;
    let s = a.as_primitive::<Int64Type>();
    Ok((0..s.len()).map(|i| s.is_valid(i).then(|| s.value(i))).collect())
}

fn f64s(a: &ArrayRef) -> Result<Vec<f64>, ArrowError> {
    let a = cast(a, &DataType::Float64)?;
    let s = a.as_primitive::<Float64Type>();
    Ok((0..s.len()).map(|i| if s.is_valid(i) { s.value(i) } else { f64::NAN }).collect())
}

/// A list<float64> column as (values, offsets).
fn f64_lists(a: &ArrayRef) -> Result<(Vec<f64>, Vec<usize>), ArrowError> {
    let t = DataType::List(Arc::new(Field::new("item", DataType::Float64, true)));
    let a = cast(a, &t)?;
    let l = a.as_list::<i32>();
    let offs: Vec<usize> = l.value_offsets().iter().map(|&o| o as usize).collect();
    let vals = l.values().as_primitive::<Float64Type>();
    Ok(((0..vals.len()).map(|i| vals.value(i)).collect(), offs))
}

/// The batches as one (their own schema: DataFusion may return views where the plan said Utf8).
fn concat(schema: &Arc<Schema>, batches: &[RecordBatch]) -> Result<RecordBatch, ArrowError> {
    match batches.first() {
        Some(b) => concat_batches(&b.schema(), batches),
        None => Ok(RecordBatch::new_empty(schema.clone())),
    }
}

fn column(b: &RecordBatch, name: &str) -> Result<ArrayRef, ArrowError> {
    b.column_by_name(name).cloned().ok_or_else(|| ArrowError::SchemaError(format!("column {name} missing")))
}

/// For each query `(group, time)` the row of the latest sample of the same group at or before
/// that time, at most `tolerance_ns` old (`None`: any age). Samples are sorted by time within
/// each group; of samples with equal times the last one is taken.
/// A backward as-of join, by binary search per query.
fn asof_backward(queries: &[(i64, i64)], samples: &[(i64, i64)], tolerance_ns: Option<i64>) -> Vec<Option<u32>> {
    let mut by_group: HashMap<i64, Vec<u32>> = HashMap::new();
    for (k, s) in samples.iter().enumerate() {
        by_group.entry(s.0).or_default().push(k as u32);
    }
    queries
        .iter()
        .map(|&(g, t)| {
            let rows = by_group.get(&g)?;
            let n = rows.partition_point(|&k| samples[k as usize].1 <= t);
            let k = *rows.get(n.checked_sub(1)?)?;
            let age = t - samples[k as usize].1;
            tolerance_ns.is_none_or(|tol| age <= tol).then_some(k)
        })
        .collect()
}

/// One signal stream of a chunk of runs, sorted by (group, time).
#[derive(Default)]
struct Stream {
    /// (group, log time) per sample.
    keys: Vec<(i64, i64)>,
    /// Values, `offsets[i]..offsets[i+1]` per sample.
    values: Vec<f64>,
    offsets: Vec<usize>,
    /// The robot's active invocation per sample (joint states only).
    invocation: Vec<Option<i64>>,
}

impl Stream {
    fn row(&self, i: u32) -> &[f64] {
        let i = i as usize;
        &self.values[self.offsets[i]..self.offsets[i + 1]]
    }
}

/// Per-dimension statistics in LeRobot's layout (min, max, mean, std, count, q01…q99).
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Float,
    Int,
    Bool,
}

struct DimStats {
    min: f64,
    max: f64,
    mean: f64,
    std: f64,
    count: u64,
    q: [f64; 5],
}

fn dim_stats(v: &mut [f64]) -> DimStats {
    let n = v.len();
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
    v.sort_by(f64::total_cmp);
    let quant = |p: f64| {
        let pos = p * (n - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    };
    DimStats {
        min: v[0],
        max: v[n - 1],
        mean,
        std: var.sqrt(),
        count: n as u64,
        q: [quant(0.01), quant(0.10), quant(0.50), quant(0.90), quant(0.99)],
    }
}

/// The dataset statistics: per feature and dimension, aggregated over episodes the way
/// `lerobot`'s `aggregate_stats` does (count-weighted means, pooled variance, count-weighted
/// quantiles).
struct Aggregate {
    kind: Kind,
    min: Vec<f64>,
    max: Vec<f64>,
    count: u64,
    sum_mean: Vec<f64>,
    sum_sq: Vec<f64>,
    sum_q: Vec<[f64; 5]>,
}

impl Aggregate {
    fn new(kind: Kind, dims: usize) -> Self {
        Aggregate {
            kind,
            min: vec![f64::INFINITY; dims],
            max: vec![f64::NEG_INFINITY; dims],
            count: 0,
            sum_mean: vec![0.0; dims],
            sum_sq: vec![0.0; dims],
            sum_q: vec![[0.0; 5]; dims],
        }
    }

    fn add(&mut self, s: &[DimStats]) {
        let c = s.first().map(|d| d.count).unwrap_or(0);
        self.count += c;
        for (d, st) in s.iter().enumerate() {
            self.min[d] = self.min[d].min(st.min);
            self.max[d] = self.max[d].max(st.max);
            self.sum_mean[d] += st.mean * c as f64;
            self.sum_sq[d] += (st.std * st.std + st.mean * st.mean) * c as f64;
            for k in 0..5 {
                self.sum_q[d][k] += st.q[k] * c as f64;
            }
        }
    }

    fn to_json(&self) -> Value {
        let n = self.count.max(1) as f64;
        let mean: Vec<f64> = self.sum_mean.iter().map(|s| s / n).collect();
        let std: Vec<f64> = self.sum_sq.iter().zip(&mean).map(|(s, m)| (s / n - m * m).max(0.0).sqrt()).collect();
        let mut o = Map::new();
        o.insert("min".into(), extreme(self.kind, &self.min));
        o.insert("max".into(), extreme(self.kind, &self.max));
        o.insert("mean".into(), json!(mean));
        o.insert("std".into(), json!(std));
        o.insert("count".into(), json!([self.count]));
        for (k, (_, name)) in QUANTILES.iter().enumerate() {
            o.insert((*name).into(), json!(self.sum_q.iter().map(|q| q[k] / n).collect::<Vec<f64>>()));
        }
        Value::Object(o)
    }
}

fn extreme(kind: Kind, v: &[f64]) -> Value {
    match kind {
        Kind::Float => json!(v),
        Kind::Int => json!(v.iter().map(|x| *x as i64).collect::<Vec<i64>>()),
        Kind::Bool => json!(v.iter().map(|x| *x > 0.5).collect::<Vec<bool>>()),
    }
}

/// Frames of the data file being filled.
#[derive(Default)]
struct Frames {
    state: Vec<f32>,
    action: Vec<f32>,
    done: Vec<bool>,
    success: Vec<bool>,
    episode_success: Vec<bool>,
    invocation_id: Vec<i64>,
    skill: Vec<String>,
    time_ns: Vec<i64>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    index: Vec<i64>,
    task_index: Vec<i64>,
    /// Per camera, each frame's PNG (or JPEG) bytes.
    images: Vec<Vec<Vec<u8>>>,
}

impl Frames {
    fn len(&self) -> usize {
        self.timestamp.len()
    }

    fn batch(&mut self, schema: &Arc<Schema>, state_dim: i32, action_dim: i32) -> Result<RecordBatch, ArrowError> {
        let fsl = |v: Vec<f32>, dim: i32| -> Result<ArrayRef, ArrowError> {
            let item = Arc::new(Field::new("element", DataType::Float32, true));
            Ok(Arc::new(FixedSizeListArray::try_new(item, dim, Arc::new(Float32Array::from(v)), None)?))
        };
        let f = std::mem::take(self);
        let n = f.timestamp.len();
        let cols: Vec<ArrayRef> = vec![
            fsl(f.state, state_dim)?,
            fsl(f.action, action_dim)?,
            Arc::new(BooleanArray::from(f.done)),
            Arc::new(BooleanArray::from(f.success)),
            Arc::new(BooleanArray::from(f.episode_success)),
            Arc::new(Int64Array::from(f.invocation_id)),
            Arc::new(StringArray::from(f.skill)),
            Arc::new(Int64Array::from(f.time_ns)),
            Arc::new(Float32Array::from(f.timestamp)),
            Arc::new(Int64Array::from(f.frame_index)),
            Arc::new(Int64Array::from(f.episode_index)),
            Arc::new(Int64Array::from(f.index)),
            Arc::new(Int64Array::from(f.task_index)),
        ];
        let mut cols = cols;
        for k in 0..schema.fields().len() - cols.len() {
            let frames = f.images.get(k).map(Vec::as_slice).unwrap_or_default();
            cols.push(image_column(frames, n)?);
        }
        RecordBatch::try_new(schema.clone(), cols)
    }
}

/// An image feature's column type: what Hugging Face `datasets` stores an `Image` as.
fn image_type() -> DataType {
    DataType::Struct(vec![Field::new("bytes", DataType::Binary, true), Field::new("path", DataType::Utf8, true)].into())
}

/// A camera's frames as an image column (`n` rows; no path, the bytes are the image).
fn image_column(frames: &[Vec<u8>], n: usize) -> Result<ArrayRef, ArrowError> {
    let bytes: BinaryArray = (0..n).map(|i| frames.get(i).map(Vec::as_slice)).collect();
    let paths = StringArray::new_null(n);
    let DataType::Struct(fields) = image_type() else { unreachable!("a struct type") };
    Ok(Arc::new(StructArray::try_new(fields, vec![Arc::new(bytes), Arc::new(paths)], None)?))
}

/// The frame-level features in file order: (name, dtype, kind, dims, names).
fn frame_features(
    state_names: &[String],
    action_names: &[String],
) -> Vec<(&'static str, &'static str, Kind, usize, Value)> {
    vec![
        ("observation.state", "float32", Kind::Float, state_names.len(), json!(state_names)),
        ("action", "float32", Kind::Float, action_names.len(), json!(action_names)),
        ("next.done", "bool", Kind::Bool, 1, Value::Null),
        ("next.success", "bool", Kind::Bool, 1, Value::Null),
        ("episode_success", "bool", Kind::Bool, 1, Value::Null),
        ("invocation_id", "int64", Kind::Int, 1, Value::Null),
        ("skill", "string", Kind::Float, 1, Value::Null),
        ("frame_time_ns", "int64", Kind::Int, 1, Value::Null),
        ("timestamp", "float32", Kind::Float, 1, Value::Null),
        ("frame_index", "int64", Kind::Int, 1, Value::Null),
        ("episode_index", "int64", Kind::Int, 1, Value::Null),
        ("index", "int64", Kind::Int, 1, Value::Null),
        ("task_index", "int64", Kind::Int, 1, Value::Null),
    ]
}

/// Per-episode statistics of the frames `from..to` of `f`, per stats feature in order.
fn episode_stats(f: &Frames, from: usize, to: usize, sdim: usize, adim: usize) -> Vec<Vec<DimStats>> {
    let vec_stats = |v: &[f32], dim: usize| -> Vec<DimStats> {
        (0..dim)
            .map(|d| {
                let mut col: Vec<f64> = (from..to).map(|i| v[i * dim + d] as f64).collect();
                dim_stats(&mut col)
            })
            .collect()
    };
    let one = |it: &mut dyn Iterator<Item = f64>| -> Vec<DimStats> {
        let mut v: Vec<f64> = it.collect();
        vec![dim_stats(&mut v)]
    };
    let b = |x: &bool| if *x { 1.0 } else { 0.0 };
    vec![
        vec_stats(&f.state, sdim),
        vec_stats(&f.action, adim),
        one(&mut f.done[from..to].iter().map(b)),
        one(&mut f.success[from..to].iter().map(b)),
        one(&mut f.episode_success[from..to].iter().map(b)),
        one(&mut f.invocation_id[from..to].iter().map(|x| *x as f64)),
        one(&mut f.time_ns[from..to].iter().map(|x| *x as f64)),
        one(&mut f.timestamp[from..to].iter().map(|x| *x as f64)),
        one(&mut f.frame_index[from..to].iter().map(|x| *x as f64)),
        one(&mut f.episode_index[from..to].iter().map(|x| *x as f64)),
        one(&mut f.index[from..to].iter().map(|x| *x as f64)),
        one(&mut f.task_index[from..to].iter().map(|x| *x as f64)),
    ]
}

/// One feature's per-episode stats columns: (name, kind, the float stats in [`STAT_FLOATS`]
/// order, count).
type StatColumns = (String, Kind, Vec<ListBuilder<Float64Builder>>, ListBuilder<Int64Builder>);

/// One camera's per-episode image stats columns: its feature name, the float stats in
/// [`STAT_FLOATS`] order (each `[3, 1, 1]`), count.
type ImageStatColumns = (String, Vec<ListBuilder<ListBuilder<ListBuilder<Float64Builder>>>>, ListBuilder<Int64Builder>);

/// One camera's per-episode video columns: its feature name, the MP4's chunk and file index, and
/// the episode's first and end timestamps in it (s).
type VideoColumns = (String, Int64Builder, Int64Builder, Float64Builder, Float64Builder);

/// The episodes-table rows being collected (one parquet file, `meta/episodes/chunk-000/file-000`).
struct EpisodeRows {
    episode_index: Int64Builder,
    tasks: ListBuilder<StringBuilder>,
    length: Int64Builder,
    data_chunk: Int64Builder,
    data_file: Int64Builder,
    from: Int64Builder,
    to: Int64Builder,
    /// Per stats feature: min, max, mean, std, count, quantiles.
    stats: Vec<StatColumns>,
    /// Per camera, likewise.
    image_stats: Vec<ImageStatColumns>,
    /// Per camera with video: where each episode's frames are.
    videos: Vec<VideoColumns>,
    meta_chunk: Int64Builder,
    meta_file: Int64Builder,
    split: StringBuilder,
    run_id: StringBuilder,
    invocation: Int64Builder,
    level: StringBuilder,
    skill: StringBuilder,
    outcome: StringBuilder,
    failure_mode: StringBuilder,
    design: StringBuilder,
    frames_dropped: Int64Builder,
}

const STAT_FLOATS: [&str; 9] = ["min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"];

impl EpisodeRows {
    fn new(stat_features: &[(&str, Kind)], cameras: &[CameraFeature], video: bool) -> Self {
        EpisodeRows {
            episode_index: Int64Builder::new(),
            tasks: ListBuilder::new(StringBuilder::new()),
            length: Int64Builder::new(),
            data_chunk: Int64Builder::new(),
            data_file: Int64Builder::new(),
            from: Int64Builder::new(),
            to: Int64Builder::new(),
            stats: stat_features
                .iter()
                .map(|(n, k)| {
                    (
                        n.to_string(),
                        *k,
                        (0..STAT_FLOATS.len()).map(|_| ListBuilder::new(Float64Builder::new())).collect(),
                        ListBuilder::new(Int64Builder::new()),
                    )
                })
                .collect(),
            image_stats: cameras
                .iter()
                .map(|c| {
                    let nested = || ListBuilder::new(ListBuilder::new(ListBuilder::new(Float64Builder::new())));
                    (
                        image_key(&c.name),
                        (0..STAT_FLOATS.len()).map(|_| nested()).collect(),
                        ListBuilder::new(Int64Builder::new()),
                    )
                })
                .collect(),
            videos: cameras
                .iter()
                .filter(|_| video)
                .map(|c| {
                    let (i, f) = (Int64Builder::new, Float64Builder::new);
                    (image_key(&c.name), i(), i(), f(), f())
                })
                .collect(),
            meta_chunk: Int64Builder::new(),
            meta_file: Int64Builder::new(),
            split: StringBuilder::new(),
            run_id: StringBuilder::new(),
            invocation: Int64Builder::new(),
            level: StringBuilder::new(),
            skill: StringBuilder::new(),
            outcome: StringBuilder::new(),
            failure_mode: StringBuilder::new(),
            design: StringBuilder::new(),
            frames_dropped: Int64Builder::new(),
        }
    }

    fn finish(mut self) -> Result<RecordBatch, ArrowError> {
        let mut fields: Vec<Field> = vec![];
        let mut cols: Vec<ArrayRef> = vec![];
        let mut push = |name: &str, a: ArrayRef| {
            fields.push(Field::new(name, a.data_type().clone(), true));
            cols.push(a);
        };
        push("episode_index", Arc::new(self.episode_index.finish()));
        push("tasks", Arc::new(self.tasks.finish()));
        push("length", Arc::new(self.length.finish()));
        push("data/chunk_index", Arc::new(self.data_chunk.finish()));
        push("data/file_index", Arc::new(self.data_file.finish()));
        push("dataset_from_index", Arc::new(self.from.finish()));
        push("dataset_to_index", Arc::new(self.to.finish()));
        for (name, kind, floats, count) in self.stats.iter_mut() {
            for (k, stat) in STAT_FLOATS.iter().enumerate() {
                let a: ArrayRef = Arc::new(floats[k].finish());
                // min/max keep the feature's own type, as lerobot writes them
                let a = match (*stat, *kind) {
                    ("min" | "max", Kind::Int) => {
                        cast(&a, &DataType::List(Arc::new(Field::new("item", DataType::Int64, true))))
                    }
                    ("min" | "max", Kind::Bool) => {
                        cast(&a, &DataType::List(Arc::new(Field::new("item", DataType::Boolean, true))))
                    }
                    _ => Ok(a),
                }?;
                push(&format!("stats/{name}/{stat}"), a);
                if *stat == "std" {
                    push(&format!("stats/{name}/count"), Arc::new(count.finish()));
                }
            }
        }
        for (name, floats, count) in self.image_stats.iter_mut() {
            for (k, stat) in STAT_FLOATS.iter().enumerate() {
                push(&format!("stats/{name}/{stat}"), Arc::new(floats[k].finish()));
                if *stat == "std" {
                    push(&format!("stats/{name}/count"), Arc::new(count.finish()));
                }
            }
        }
        for (name, chunk, file, from, to) in self.videos.iter_mut() {
            push(&format!("videos/{name}/chunk_index"), Arc::new(chunk.finish()));
            push(&format!("videos/{name}/file_index"), Arc::new(file.finish()));
            push(&format!("videos/{name}/from_timestamp"), Arc::new(from.finish()));
            push(&format!("videos/{name}/to_timestamp"), Arc::new(to.finish()));
        }
        push("meta/episodes/chunk_index", Arc::new(self.meta_chunk.finish()));
        push("meta/episodes/file_index", Arc::new(self.meta_file.finish()));
        push("split", Arc::new(self.split.finish()));
        push("run_id", Arc::new(self.run_id.finish()));
        push("source_invocation_id", Arc::new(self.invocation.finish()));
        push("level", Arc::new(self.level.finish()));
        push("skill", Arc::new(self.skill.finish()));
        push("outcome", Arc::new(self.outcome.finish()));
        push("failure_mode", Arc::new(self.failure_mode.finish()));
        push("design", Arc::new(self.design.finish()));
        push("frames_dropped", Arc::new(self.frames_dropped.finish()));
        RecordBatch::try_new(Arc::new(Schema::new(fields)), cols)
    }
}

fn props() -> WriterProperties {
    WriterProperties::builder().set_compression(Compression::ZSTD(ZstdLevel::try_new(1).expect("valid level"))).build()
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<(), ExportError> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| werr(d)(e.to_string()))?;
    }
    let f = std::fs::File::create(path).map_err(|e| werr(path)(e.to_string()))?;
    let mut w = ArrowWriter::try_new(f, batch.schema(), Some(props())).map_err(|e| werr(path)(e.to_string()))?;
    w.write(batch).map_err(|e| werr(path)(e.to_string()))?;
    w.close().map_err(|e| werr(path)(e.to_string()))?;
    Ok(())
}

/// The split of an episode: sha256 of its id mapped to [0, 1) against the cumulative fractions.
fn split_of(key: &str, split: &[(String, f64)]) -> usize {
    let h = schema::sha256::digest(key.as_bytes());
    let u = u64::from_be_bytes(h[..8].try_into().expect("8 bytes")) as f64 / 2f64.powi(64);
    let total: f64 = split.iter().map(|s| s.1).sum();
    let mut acc = 0.0;
    for (i, (_, f)) in split.iter().enumerate() {
        acc += f / total;
        if u < acc {
            return i;
        }
    }
    split.len() - 1
}

/// A split specification that does not parse: the whole text and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("split {spec:?}: {problem}")]
pub struct SplitError {
    /// The text given, e.g. `train=0.9,val=0.2`.
    pub spec: String,
    /// What is wrong with it.
    pub problem: String,
}

/// Parses `train=0.9,val=0.1`.
pub fn parse_split(s: &str) -> Result<Vec<(String, f64)>, SplitError> {
    let err = |problem: String| SplitError { spec: s.to_string(), problem };
    let mut out = vec![];
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (name, frac) = part
            .split_once('=')
            .ok_or_else(|| err(format!("{part:?} is not NAME=FRACTION (e.g. train=0.9,val=0.1)")))?;
        let f: f64 = frac.trim().parse().map_err(|_| err(format!("{frac:?} is not a number")))?;
        if !(0.0..=1.0).contains(&f) {
            return Err(err(format!("fraction {f} of {name:?} is not in [0, 1]")));
        }
        if out.iter().any(|(n, _): &(String, f64)| n == name.trim()) {
            return Err(err(format!("split {name:?} given twice")));
        }
        out.push((name.trim().to_string(), f));
    }
    let total: f64 = out.iter().map(|s| s.1).sum();
    if out.is_empty() || (total - 1.0).abs() > 1e-6 {
        return Err(err(format!("fractions must sum to 1 (they sum to {total})")));
    }
    Ok(out)
}

/// The episodes of the selection that ended, and how many never did.
async fn candidates(ctx: &SessionContext, opts: &LerobotOptions) -> Result<(Vec<Episode>, u64), ExportError> {
    let mut df = ctx.sql(query::EXPORT_EPISODES_SQL).await.map_err(qerr("query/sql/export_episodes.sql"))?;
    df = df.filter(col("level").eq(lit(opts.episode.as_str()))).map_err(qerr("episode level"))?;
    if let Some(w) = &opts.where_sql {
        let e = df.parse_sql_expr(w).map_err(qerr("where filter"))?;
        df = df.filter(e).map_err(qerr("where filter"))?;
    }
    df = df
        .sort(vec![
            col("run_start_ns").sort(true, false),
            col("run_id").sort(true, false),
            col("start_ns").sort(true, false),
            col("invocation_id").sort(true, true),
        ])
        .map_err(qerr("episodes"))?;
    let schema = Arc::new(df.schema().as_arrow().clone());
    let batches = df.collect().await.map_err(qerr("where filter"))?;
    let b = concat(&schema, &batches).map_err(|e| ExportError::Query(query::QueryError::Sql(e.to_string())))?;
    let bad = |e: ArrowError| ExportError::Query(query::QueryError::Sql(format!("episodes: {e}")));
    let s = |n: &str| column(&b, n).and_then(|c| utf8(&c)).map_err(bad);
    let i = |n: &str| column(&b, n).and_then(|c| i64s(&c)).map_err(bad);
    let (run, inv, design, skill, verb) = (s("run_id")?, i("invocation_id")?, s("design")?, s("skill")?, s("verb")?);
    let (robots, brick, context, start, end) = (s("robots")?, s("brick")?, s("context")?, i("start_ns")?, i("end_ns")?);
    let (outcome, fmode, level) = (s("outcome")?, s("failure_mode")?, s("level")?);
    let (mut out, mut unended) = (vec![], 0u64);
    for k in 0..b.num_rows() {
        let robots: Vec<String> =
            robots[k].clone().unwrap_or_default().split(',').filter(|r| !r.is_empty()).map(String::from).collect();
        if let RobotSelection::Named(r) = &opts.robot {
            if opts.episode != EpisodeLevel::Run && !robots.contains(r) {
                continue;
            }
        }
        let (Some(start_ns), Some(end_ns), Some(label)) = (start[k], end[k], outcome[k].clone()) else {
            unended += 1;
            continue;
        };
        out.push(Episode {
            run_id: run[k].clone().unwrap_or_default(),
            invocation_id: inv[k],
            design: design[k].clone().unwrap_or_default(),
            skill: skill[k].clone().unwrap_or_default(),
            verb: verb[k].clone().unwrap_or_default(),
            robots,
            brick: brick[k].clone(),
            context: context[k].clone().unwrap_or_else(|| "{}".into()),
            start_ns,
            end_ns,
            outcome: label,
            failure_mode: fmode[k].clone(),
            level: level[k].clone().unwrap_or_default(),
        });
    }
    Ok((out, unended))
}

/// The robots of the lake with their joint names (from their first joint-state row).
async fn robot_joints(ctx: &SessionContext) -> Result<Vec<(String, Vec<String>)>, ExportError> {
    let sql =
        "SELECT robot, first_value(names ORDER BY log_ns) AS names FROM joint_states GROUP BY robot ORDER BY robot";
    let batches = query::run_sql(ctx, sql, false).await?;
    let mut out = vec![];
    for b in &batches {
        let bad = |e: ArrowError| ExportError::Query(query::QueryError::Sql(format!("joint names: {e}")));
        let robots = column(b, "robot").and_then(|c| utf8(&c)).map_err(bad)?;
        let names = column(b, "names").map_err(bad)?;
        let names = cast(&names, &DataType::List(Arc::new(Field::new("item", DataType::Utf8, true)))).map_err(bad)?;
        let l = names.as_list::<i32>();
        for (k, r) in robots.into_iter().enumerate() {
            let v = l.value(k);
            let v = v.as_string::<i32>();
            out.push((r.unwrap_or_default(), (0..v.len()).map(|i| v.value(i).to_string()).collect()));
        }
    }
    Ok(out)
}

/// Loads one signal table for `runs` × `robots`, sorted by (group, time).
async fn load_stream(
    ctx: &SessionContext,
    table: &str,
    value_cols: &[&str],
    runs: &HashMap<String, i64>,
    robots: &[String],
    with_invocation: bool,
) -> Result<Stream, ExportError> {
    let what = format!("table {table}");
    let mut cols = vec!["run_id", "robot", "log_ns"];
    cols.extend_from_slice(value_cols);
    if with_invocation {
        cols.push("invocation_id");
    }
    let df = ctx
        .table(table)
        .await
        .map_err(qerr(&what))?
        .filter(col("run_id").in_list(runs.keys().map(|r| lit(r.as_str())).collect(), false))
        .map_err(qerr(&what))?
        .filter(col("robot").in_list(robots.iter().map(|r| lit(r.as_str())).collect(), false))
        .map_err(qerr(&what))?
        .select_columns(&cols)
        .map_err(qerr(&what))?;
    let schema = Arc::new(df.schema().as_arrow().clone());
    let batches = df.collect().await.map_err(qerr(&what))?;
    let b = concat(&schema, &batches).map_err(|e| qerr(&what)(e.into()))?;
    let bad = |e: ArrowError| ExportError::Query(query::QueryError::Sql(format!("{what}: {e}")));
    let run = column(&b, "run_id").and_then(|c| utf8(&c)).map_err(bad)?;
    let robot = column(&b, "robot").and_then(|c| utf8(&c)).map_err(bad)?;
    let t = column(&b, "log_ns").and_then(|c| i64s(&c)).map_err(bad)?;
    let nrob = robots.len() as i64;
    let rob_ix: HashMap<&str, i64> = robots.iter().enumerate().map(|(i, r)| (r.as_str(), i as i64)).collect();
    let (values, offsets): (Vec<f64>, Vec<usize>) = if value_cols.len() == 1 {
        column(&b, value_cols[0]).and_then(|c| f64_lists(&c)).map_err(bad)?
    } else {
        let cols: Vec<Vec<f64>> =
            value_cols.iter().map(|c| column(&b, c).and_then(|a| f64s(&a))).collect::<Result<_, _>>().map_err(bad)?;
        let n = b.num_rows();
        let w = cols.len();
        ((0..n).flat_map(|i| cols.iter().map(move |c| c[i])).collect(), (0..=n).map(|i| i * w).collect())
    };
    let inv = if with_invocation { column(&b, "invocation_id").and_then(|c| i64s(&c)).map_err(bad)? } else { vec![] };
    let mut order: Vec<(i64, i64, usize)> = (0..b.num_rows())
        .map(|i| {
            let g = runs[run[i].as_deref().unwrap_or("")] * nrob + rob_ix[robot[i].as_deref().unwrap_or("")];
            (g, t[i].unwrap_or(i64::MIN), i)
        })
        .collect();
    order.sort_unstable();
    let mut s = Stream { offsets: vec![0], ..Default::default() };
    for (g, t, i) in order {
        s.keys.push((g, t));
        s.values.extend_from_slice(&values[offsets[i]..offsets[i + 1]]);
        s.offsets.push(s.values.len());
        if with_invocation {
            s.invocation.push(inv[i]);
        }
    }
    Ok(s)
}

/// Aligns `stream` onto `queries` (group, time, slot) and returns the matched row per slot.
fn align(
    queries: &[(i64, i64, usize)],
    n_slots: usize,
    stream: &Stream,
    tol: Option<i64>,
) -> Result<Vec<Option<u32>>, String> {
    let keys: Vec<(i64, i64)> = queries.iter().map(|q| (q.0, q.1)).collect();
    let rows = asof_backward(&keys, &stream.keys, tol);
    let mut out = vec![None; n_slots];
    for (q, r) in queries.iter().zip(rows) {
        out[q.2] = r;
    }
    Ok(out)
}

/// Exports the lake at `lake` as a LeRobot v3.0 dataset in `out`; `progress(done, total)` is
/// called as episodes are processed.
pub async fn export_lerobot(
    lake: &str,
    out: &Path,
    opts: &LerobotOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<LerobotReport, ExportError> {
    if opts.fps == 0 {
        return Err(ExportError::Query(query::QueryError::Option("fps must be at least 1".into())));
    }
    let nonempty = out.is_file() || std::fs::read_dir(out).map(|mut d| d.next().is_some()).unwrap_or(false);
    if nonempty && !opts.force {
        return Err(ExportError::Exists(out.display().to_string()));
    }
    let ctx = query::open(lake, &opts.session).await?;
    let (episodes, unended) = candidates(&ctx, opts).await?;
    let joints = robot_joints(&ctx).await?;
    let robots: Vec<(String, Vec<String>)> = match &opts.robot {
        RobotSelection::Both => joints,
        RobotSelection::Named(r) => match joints.iter().find(|(n, _)| n == r) {
            Some(j) => vec![j.clone()],
            None => {
                return Err(ExportError::Query(query::QueryError::Option(format!(
                    "robot {r:?}: no joint states of that robot in the lake (robots: {})",
                    joints.iter().map(|j| j.0.as_str()).collect::<Vec<_>>().join(", ")
                ))))
            }
        },
    };
    if robots.is_empty() && !episodes.is_empty() {
        return Err(ExportError::Query(query::QueryError::Option(
            "the lake has no joint states: nothing to align (were the runs logged with signals?)".into(),
        )));
    }
    let robot_names: Vec<String> = robots.iter().map(|r| r.0.clone()).collect();
    let nrob = robots.len();
    let mut state_names: Vec<String> = vec![];
    let mut action_names: Vec<String> = vec![];
    for (r, j) in &robots {
        state_names.extend(j.iter().cloned());
        if opts.wrench {
            state_names.extend(["fx", "fy", "fz", "tx", "ty", "tz"].iter().map(|c| format!("{r}.{c}")));
        }
        action_names.extend(j.iter().map(|n| format!("{n}.target")));
    }
    let (sdim, adim) = (state_names.len(), action_names.len());
    let features = frame_features(&state_names, &action_names);
    let fields: Vec<Field> = features
        .iter()
        .map(|(name, dtype, _, dims, _)| {
            let t = match *dtype {
                "float32" if *name == "observation.state" || *name == "action" => {
                    DataType::FixedSizeList(Arc::new(Field::new("element", DataType::Float32, true)), *dims as i32)
                }
                "float32" => DataType::Float32,
                "bool" => DataType::Boolean,
                "int64" => DataType::Int64,
                _ => DataType::Utf8,
            };
            Field::new(*name, t, true)
        })
        .collect();
    let cams = cameras::camera_features(&ctx, &opts.cameras).await?;
    let ffmpeg = match (opts.video, cams.is_empty()) {
        (true, true) => return Err(option("video: no cameras to encode (name them in `cameras`)".into())),
        (true, false) => Some(video::find_ffmpeg()?),
        (false, _) => None,
    };
    let mut fields = fields;
    if ffmpeg.is_none() {
        fields.extend(cams.iter().map(|c| Field::new(image_key(&c.name), image_type(), true)));
    }
    let schema = Arc::new(Schema::new(fields));
    let stat_features: Vec<(&str, Kind)> = features.iter().filter(|f| f.1 != "string").map(|f| (f.0, f.2)).collect();

    // splits: deterministic by episode id, written split by split
    let mut by_split: Vec<Vec<&Episode>> = vec![vec![]; opts.split.len()];
    for e in &episodes {
        by_split[split_of(&e.key(), &opts.split)].push(e);
    }

    let name = out.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "dataset".into());
    let tmp = out.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    schema::durable::remove_stale_partials(out);
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(tmp.join("meta")).map_err(|e| werr(&tmp)(e.to_string()))?;
    let layout = Layout {
        robots: &robot_names,
        nrob,
        sdim,
        adim,
        schema: &schema,
        features: &features,
        stat_features: &stat_features,
        cameras: &cams,
        ffmpeg: ffmpeg.as_deref(),
    };
    let result = write_dataset(&ctx, opts, &tmp, &by_split, &layout, progress, episodes.len() as u64).await;
    let mut report = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    // swap in, in one step: the synced new dataset takes the name, the old one (with --force)
    // gets the temporary name and is removed; a reader finds the old or the new one, whole
    let swapped = schema::durable::sync_tree(&tmp).and_then(|()| {
        if out.exists() {
            schema::durable::exchange(&tmp, out)
        } else {
            schema::durable::publish(&tmp, out)
        }
    });
    if let Err(e) = swapped {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(werr(out)(e.to_string()));
    }
    if tmp.is_dir() {
        let _ = std::fs::remove_dir_all(&tmp);
    } else if tmp.exists() {
        let _ = std::fs::remove_file(&tmp);
    }
    report.path = out.to_path_buf();
    report.episodes_dropped_unended = unended;
    Ok(report)
}

/// What every frame of a dataset holds: the robots, the state and action widths, the data files'
/// Arrow schema and the LeRobot features (with those that get statistics).
struct Layout<'a> {
    robots: &'a [String],
    nrob: usize,
    sdim: usize,
    adim: usize,
    schema: &'a Arc<Schema>,
    features: &'a [(&'static str, &'static str, Kind, usize, Value)],
    stat_features: &'a [(&'a str, Kind)],
    cameras: &'a [CameraFeature],
    /// The ffmpeg that encodes the cameras as videos; none: PNG bytes in the data files.
    ffmpeg: Option<&'a Path>,
}

/// Writes the dataset's episodes, split by split, into `root`: chunk by chunk of runs, the
/// signals aligned onto each episode's frame grid, then `meta/`.
///
/// One loop over the episodes: the data-file rolling, frame indices and statistics it carries
/// from episode to episode keep it long, but it reads top to bottom.
#[allow(clippy::too_many_lines)]
async fn write_dataset(
    ctx: &SessionContext,
    opts: &LerobotOptions,
    root: &Path,
    by_split: &[Vec<&Episode>],
    layout: &Layout<'_>,
    progress: &(dyn Fn(u64, u64) + Sync),
    total: u64,
) -> Result<LerobotReport, ExportError> {
    let Layout { robots, nrob, sdim, adim, schema, features, stat_features, cameras, ffmpeg } = *layout;
    let fps = opts.fps as f64;
    let tol = Some((opts.tolerance_ms * 1e6).round() as i64);
    let itol = Some((opts.image_tolerance_ms * 1e6).round() as i64);
    // an encoded frame is taken as an eighth of its raw size
    let image_bytes: usize = cameras.iter().map(|c| (c.width * c.height * 3 / 8) as usize).sum();
    let frame_bytes = 4 * (sdim + adim) + 3 + 8 * 6 + 4 + 16 + image_bytes;
    let mut image_stats: Vec<ImageStats> = vec![ImageStats::default(); cameras.len()];
    let frames_per_file = (DATA_FILE_SIZE_MB << 20) / frame_bytes.max(1);
    let mut report = LerobotReport {
        path: root.to_path_buf(),
        candidates: total,
        episodes: 0,
        frames: 0,
        splits: vec![],
        tasks: 0,
        frames_dropped_stale: 0,
        episodes_dropped_gap: 0,
        episodes_dropped_empty: 0,
        episodes_dropped_unended: 0,
        data_files: 0,
        video_files: 0,
        bytes: 0,
    };
    let mut tasks: Vec<String> = vec![];
    let mut task_ix: HashMap<String, i64> = HashMap::new();
    let mut rows = EpisodeRows::new(stat_features, cameras, ffmpeg.is_some());
    // with video: per camera, the MP4 of the data file being filled (started at its first frame)
    let mut videos: Vec<Option<VideoFile>> = cameras.iter().map(|_| None).collect();
    let mut agg: Vec<Aggregate> = stat_features
        .iter()
        .zip(features.iter().filter(|f| f.1 != "string"))
        .map(|((_, k), f)| Aggregate::new(*k, f.3))
        .collect();
    let mut frames = Frames::default();
    let (mut file_index, mut frames_in_file, mut global_index, mut episode_index) = (0usize, 0usize, 0i64, 0i64);
    let mut writer: Option<ArrowWriter<std::fs::File>> = None;
    let mut done = 0u64;
    let data_path = |file_index: usize| {
        root.join(format!("data/chunk-{:03}/file-{:03}.parquet", file_index / CHUNKS_SIZE, file_index % CHUNKS_SIZE))
    };
    for (si, eps) in by_split.iter().enumerate() {
        let split_start = episode_index;
        let mut k = 0;
        while k < eps.len() {
            let (runs, end) = next_chunk(eps, k);
            let chunk = &eps[k..end];
            let states = load_stream(ctx, "joint_states", &["position"], &runs, robots, true).await?;
            let wrenches = if opts.wrench {
                load_stream(ctx, "wrenches", &["fx", "fy", "fz", "tx", "ty", "tz"], &runs, robots, false).await?
            } else {
                Stream { offsets: vec![0], ..Default::default() }
            };
            let commands = load_stream(ctx, "commands", &["positions"], &runs, robots, false).await?;
            let skills = invocation_skills(ctx, &runs).await?;
            let Grid { grids, queries, times } = frame_grid(chunk, &runs, fps, nrob);
            let n_slots = times.len() * nrob;
            let mut images: Vec<ImageStream> = vec![];
            for c in cameras {
                images.push(cameras::load_images(ctx, &c.name, &runs).await?);
            }
            let slot_keys: Vec<(i64, i64)> = chunk
                .iter()
                .zip(&grids)
                .flat_map(|(e, (first, n))| (*first..first + n).map(|s| (runs[&e.run_id], times[s])))
                .collect();
            let im: Vec<Vec<Option<u32>>> = images.iter().map(|s| asof_backward(&slot_keys, &s.keys, itol)).collect();
            let perr = |e: String| ExportError::Query(query::QueryError::Sql(e));
            let st = align(&queries, n_slots, &states, tol).map_err(perr)?;
            let wr = if opts.wrench { align(&queries, n_slots, &wrenches, tol).map_err(perr)? } else { vec![] };
            let cm = align(&queries, n_slots, &commands, None).map_err(perr)?;
            for (e, (first, n)) in chunk.iter().zip(grids) {
                done += 1;
                let fresh = |f: usize| {
                    (0..nrob).all(|r| {
                        let s = (first + f) * nrob + r;
                        st[s].is_some() && (!opts.wrench || wr[s].is_some())
                    }) && im.iter().all(|v| v[first + f].is_some())
                };
                let ok: Vec<bool> = (0..n).map(fresh).collect();
                let (Some(k0), Some(k1)) = (ok.iter().position(|x| *x), ok.iter().rposition(|x| *x)) else {
                    report.episodes_dropped_empty += 1;
                    report.frames_dropped_stale += n as u64;
                    continue;
                };
                if ok[k0..=k1].iter().any(|x| !x) {
                    report.episodes_dropped_gap += 1;
                    report.frames_dropped_stale += n as u64;
                    continue;
                }
                let dropped = (n - (k1 - k0 + 1)) as u64;
                report.frames_dropped_stale += dropped;
                // an episode never spans two data files
                if frames_in_file > 0 && frames_in_file + (k1 - k0 + 1) > frames_per_file {
                    flush(&mut writer, &mut frames, schema, sdim, adim, &data_path(file_index))?;
                    if let Some(w) = writer.take() {
                        w.close().map_err(|e| werr(&data_path(file_index))(e.to_string()))?;
                    }
                    report.video_files += finish_videos(&mut videos)?;
                    file_index += 1;
                    frames_in_file = 0;
                }
                let task = instruction(&Semantics {
                    level: &e.level,
                    skill: &e.skill,
                    verb: &e.verb,
                    design: &e.design,
                    robots: e.robots.iter().map(String::as_str).collect(),
                    brick: e.brick.as_deref(),
                    context: &e.context,
                });
                let ti = *task_ix.entry(task.clone()).or_insert_with(|| {
                    tasks.push(task.clone());
                    tasks.len() as i64 - 1
                });
                let success = e.outcome == "success";
                let from = frames.len();
                let mut episode_images: Vec<ImageStats> = vec![ImageStats::default(); cameras.len()];
                let len = k1 - k0 + 1;
                for (fi, f) in (k0..=k1).enumerate() {
                    let slot = first + f;
                    let mut active: Option<i64> = None;
                    for r in 0..nrob {
                        let s = slot * nrob + r;
                        let srow = st[s].expect("fresh");
                        let q = states.row(srow);
                        frames.state.extend(q.iter().map(|x| *x as f32));
                        if opts.wrench {
                            frames.state.extend(wrenches.row(wr[s].expect("fresh")).iter().map(|x| *x as f32));
                        }
                        match cm[s] {
                            Some(c) if commands.row(c).len() == q.len() => {
                                frames.action.extend(commands.row(c).iter().map(|x| *x as f32))
                            }
                            _ => frames.action.extend(q.iter().map(|x| *x as f32)),
                        }
                        // the frame's active atomic invocation: the episode's own, or (runs and
                        // meta skills) the first chosen arm's active child invocation
                        if active.is_none() {
                            if let Some(inv) = states.invocation[srow as usize] {
                                let belongs = match e.level.as_str() {
                                    "meta" => skills.get(&(e.run_id.clone(), inv)).and_then(|s| s.1) == e.invocation_id,
                                    _ => true,
                                };
                                if belongs {
                                    active = Some(inv);
                                }
                            }
                        }
                    }
                    let (inv, skill) = if e.level == "atomic" {
                        (e.invocation_id.unwrap_or(-1), e.skill.clone())
                    } else {
                        match active {
                            Some(i) => (
                                i,
                                skills
                                    .get(&(e.run_id.clone(), i))
                                    .map(|s| s.0.clone())
                                    .unwrap_or_else(|| "unknown".into()),
                            ),
                            None => (-1, "idle".into()),
                        }
                    };
                    let last = fi + 1 == len;
                    frames.done.push(last);
                    frames.success.push(last && success);
                    frames.episode_success.push(success);
                    frames.invocation_id.push(inv);
                    frames.skill.push(skill);
                    frames.time_ns.push(times[slot]);
                    frames.timestamp.push((fi as f64 / fps) as f32);
                    frames.frame_index.push(fi as i64);
                    frames.episode_index.push(episode_index);
                    frames.index.push(global_index + fi as i64);
                    frames.task_index.push(ti);
                    // up to 8 frames per episode and camera go into the image statistics
                    let sampled = fi % (len / 8).max(1) == 0;
                    frames.images.resize_with(cameras.len(), Vec::new);
                    for (c, cam) in cameras.iter().enumerate() {
                        let row = im[c][slot].expect("fresh");
                        if images[c].size(row) != (cam.width, cam.height) {
                            return Err(cameras::size_changed(cam, images[c].size(row)));
                        }
                        let (bytes, px) = images[c].frame(&cam.name, row, sampled || ffmpeg.is_some())?;
                        if let Some(px) = px.as_ref().filter(|_| sampled) {
                            episode_images[c].add_pixels(px);
                        }
                        episode_images[c].frames += 1;
                        match (ffmpeg, px) {
                            (Some(exe), Some(px)) => {
                                let path = root.join(video_path(&cam.name, file_index));
                                let shape = VideoShape { width: cam.width, height: cam.height, fps: opts.fps };
                                let v = match &mut videos[c] {
                                    Some(v) => v,
                                    none => none.insert(VideoFile::start(exe, &path, shape)?),
                                };
                                v.push(&px)?;
                            }
                            _ => frames.images[c].push(bytes),
                        }
                    }
                }
                let stats = episode_stats(&frames, from, from + len, sdim, adim);
                for (a, s) in agg.iter_mut().zip(&stats) {
                    a.add(s);
                }
                let at = EpisodeAt { index: episode_index, from: global_index, len, file_index, dropped };
                rows.push(e, &at, task, &stats, &opts.split[si].0);
                rows.push_images(&episode_images);
                if ffmpeg.is_some() {
                    rows.push_videos(&at, frames_in_file, fps);
                }
                for (all, ep) in image_stats.iter_mut().zip(&episode_images) {
                    all.merge(ep);
                }
                global_index += len as i64;
                episode_index += 1;
                frames_in_file += len;
                report.frames += len as u64;
                report.episodes += 1;
            }
            flush(&mut writer, &mut frames, schema, sdim, adim, &data_path(file_index))?;
            progress(done, total);
            k = end;
        }
        report.splits.push((opts.split[si].0.clone(), (episode_index - split_start) as u64));
    }
    if let Some(w) = writer.take() {
        w.close().map_err(|e| werr(&data_path(file_index))(e.to_string()))?;
    }
    report.video_files += finish_videos(&mut videos)?;
    report.data_files = if report.frames > 0 { file_index as u64 + 1 } else { 0 };
    if report.frames == 0 {
        // lerobot needs at least one data file; an empty selection writes an empty one
        let p = data_path(0);
        let b = frames.batch(schema, sdim as i32, adim as i32).map_err(|e| werr(&p)(e.to_string()))?;
        write_parquet(&p, &b)?;
        report.data_files = 1;
    }
    report.tasks = tasks.len() as u64;

    write_meta(root, opts, layout, &report, rows, &tasks, (&agg, &image_stats))?;
    report.bytes = dir_bytes(root);
    Ok(report)
}

/// A camera's MP4 beside data file `file_index`, relative to the dataset (`info.json`'s
/// `video_path`).
fn video_path(camera: &str, file_index: usize) -> String {
    format!(
        "videos/{}/chunk-{:03}/file-{:03}.mp4",
        image_key(camera),
        file_index / CHUNKS_SIZE,
        file_index % CHUNKS_SIZE
    )
}

/// Ends the cameras' open video files (at a data file's end); returns how many there were.
fn finish_videos(videos: &mut [Option<VideoFile>]) -> Result<u64, ExportError> {
    let mut n = 0;
    for v in videos {
        if let Some(v) = v.take() {
            v.finish()?;
            n += 1;
        }
    }
    Ok(n)
}

/// The next chunk of a split from episode `k` on: consecutive episodes of at most
/// [`RUNS_PER_CHUNK`] runs, with each run's index in the chunk; returns the runs and where the
/// chunk ends.
fn next_chunk(eps: &[&Episode], k: usize) -> (HashMap<String, i64>, usize) {
    let mut runs: HashMap<String, i64> = HashMap::new();
    let mut end = k;
    while end < eps.len() {
        let r = &eps[end].run_id;
        if !runs.contains_key(r) {
            if runs.len() == RUNS_PER_CHUNK {
                break;
            }
            let n = runs.len() as i64;
            runs.insert(r.clone(), n);
        }
        end += 1;
    }
    (runs, end)
}

/// The frame grid of a chunk's episodes.
struct Grid {
    /// Per episode: its first slot and its number of frames.
    grids: Vec<(usize, usize)>,
    /// (run × robot group, time, slot × robots + robot), sorted: what [`align`] looks up.
    queries: Vec<(i64, i64, usize)>,
    /// Each slot's time (ns).
    times: Vec<i64>,
}

/// Every episode's frames at `fps` from its start, one query per frame and robot.
fn frame_grid(chunk: &[&Episode], runs: &HashMap<String, i64>, fps: f64, nrob: usize) -> Grid {
    let mut grids: Vec<(usize, usize)> = vec![];
    let mut queries: Vec<(i64, i64, usize)> = vec![];
    let mut times: Vec<i64> = vec![];
    for e in chunk {
        let n = (((e.end_ns - e.start_ns).max(0) as f64) * fps / 1e9).floor() as usize + 1;
        let first = times.len();
        for f in 0..n {
            let t = e.start_ns + (f as f64 * 1e9 / fps).round() as i64;
            let slot = times.len();
            times.push(t);
            for r in 0..nrob {
                queries.push((runs[&e.run_id] * nrob as i64 + r as i64, t, slot * nrob + r));
            }
        }
        grids.push((first, n));
    }
    queries.sort_unstable();
    Grid { grids, queries, times }
}

/// Where an episode landed: its index, its first global frame index, its length, its data file
/// and the stale frames trimmed from its ends.
struct EpisodeAt {
    index: i64,
    from: i64,
    len: usize,
    file_index: usize,
    dropped: u64,
}

impl EpisodeRows {
    /// One episode's image statistics, per camera (`[3, 1, 1]` per stat, as lerobot writes them).
    fn push_images(&mut self, stats: &[ImageStats]) {
        for ((_, floats, count), st) in self.image_stats.iter_mut().zip(stats) {
            let v = st.values();
            for (b, per_channel) in floats.iter_mut().zip(v) {
                b.append_value(per_channel.iter().map(|x| Some(vec![Some(vec![Some(*x)])])));
            }
            count.append_value([Some(st.frames as i64)]);
        }
    }

    /// Where one episode's frames are in the cameras' videos: after `before` frames of the file.
    fn push_videos(&mut self, at: &EpisodeAt, before: usize, fps: f64) {
        for (_, chunk, file, from, to) in self.videos.iter_mut() {
            chunk.append_value((at.file_index / CHUNKS_SIZE) as i64);
            file.append_value((at.file_index % CHUNKS_SIZE) as i64);
            from.append_value(before as f64 / fps);
            to.append_value((before + at.len) as f64 / fps);
        }
    }

    /// One episode's row of `meta/episodes`.
    fn push(&mut self, e: &Episode, at: &EpisodeAt, task: String, stats: &[Vec<DimStats>], split: &str) {
        let rows = self;
        let (episode_index, global_index, len, file_index, dropped) =
            (at.index, at.from, at.len, at.file_index, at.dropped);
        rows.episode_index.append_value(episode_index);
        rows.tasks.append_value([Some(task)]);
        rows.length.append_value(len as i64);
        rows.data_chunk.append_value((file_index / CHUNKS_SIZE) as i64);
        rows.data_file.append_value((file_index % CHUNKS_SIZE) as i64);
        rows.from.append_value(global_index);
        rows.to.append_value(global_index + len as i64);
        for ((_, _, floats, count), s) in rows.stats.iter_mut().zip(stats) {
            let pick = |st: &DimStats, k: usize| match k {
                0 => st.min,
                1 => st.max,
                2 => st.mean,
                3 => st.std,
                q => st.q[q - 4],
            };
            for (k, b) in floats.iter_mut().enumerate() {
                b.append_value(s.iter().map(|st| Some(pick(st, k))));
            }
            count.append_value([Some(s.first().map(|d| d.count as i64).unwrap_or(0))]);
        }
        rows.meta_chunk.append_value(0);
        rows.meta_file.append_value(0);
        rows.split.append_value(split);
        rows.run_id.append_value(&e.run_id);
        rows.invocation.append_option(e.invocation_id);
        rows.level.append_value(&e.level);
        rows.skill.append_value(&e.skill);
        rows.outcome.append_value(&e.outcome);
        rows.failure_mode.append_option(e.failure_mode.as_deref());
        rows.design.append_value(&e.design);
        rows.frames_dropped.append_value(dropped as i64);
    }
}

/// Writes `meta/`: the episodes, the tasks, `stats.json` and `info.json`.
fn write_meta(
    root: &Path,
    opts: &LerobotOptions,
    layout: &Layout<'_>,
    report: &LerobotReport,
    rows: EpisodeRows,
    tasks: &[String],
    (agg, image_stats): (&[Aggregate], &[ImageStats]),
) -> Result<(), ExportError> {
    let (features, stat_features) = (layout.features, layout.stat_features);
    // meta/episodes, meta/tasks, meta/stats.json, meta/info.json
    let ep = rows.finish().map_err(|e| werr(root)(e.to_string()))?;
    write_parquet(&root.join("meta/episodes/chunk-000/file-000.parquet"), &ep)?;
    write_tasks(&root.join("meta/tasks.parquet"), tasks)?;
    let mut stats = Map::new();
    for ((name, _), a) in stat_features.iter().zip(agg) {
        if a.count > 0 {
            stats.insert(name.to_string(), a.to_json());
        }
    }
    for (c, st) in layout.cameras.iter().zip(image_stats) {
        if st.frames > 0 {
            stats.insert(image_key(&c.name), st.to_json());
        }
    }
    write_json(&root.join("meta/stats.json"), &Value::Object(stats))?;
    let mut splits = Map::new();
    let mut at = 0u64;
    for (n, c) in &report.splits {
        splits.insert(n.clone(), json!(format!("{at}:{}", at + c)));
        at += c;
    }
    let mut feats = Map::new();
    for (name, dtype, _, dims, names) in features {
        feats.insert(name.to_string(), json!({ "dtype": dtype, "shape": [dims], "names": names }));
    }
    for c in layout.cameras {
        let mut f =
            json!({ "dtype": "image", "shape": [c.height, c.width, 3], "names": ["height", "width", "channels"] });
        if layout.ffmpeg.is_some() {
            f["dtype"] = json!("video");
            f["info"] = json!({
                "video.height": c.height,
                "video.width": c.width,
                "video.codec": video::CODEC.0,
                "video.pix_fmt": video::PIX_FMT,
                "video.is_depth_map": false,
                "video.fps": opts.fps,
                "video.channels": 3,
                "has_audio": false,
            });
        }
        feats.insert(image_key(&c.name), f);
    }
    let video_path = layout.ffmpeg.map(|_| "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4");
    let info = json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": opts.robot_type,
        "total_episodes": report.episodes,
        "total_frames": report.frames,
        "total_tasks": report.tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_SIZE_MB,
        "video_files_size_in_mb": 200,
        "fps": opts.fps,
        "splits": splits,
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": video_path,
        "features": feats,
    });
    write_json(&root.join("meta/info.json"), &info)?;
    Ok(())
}

fn flush(
    writer: &mut Option<ArrowWriter<std::fs::File>>,
    frames: &mut Frames,
    schema: &Arc<Schema>,
    sdim: usize,
    adim: usize,
    path: &Path,
) -> Result<(), ExportError> {
    if frames.len() == 0 {
        return Ok(());
    }
    let b = frames.batch(schema, sdim as i32, adim as i32).map_err(|e| werr(path)(e.to_string()))?;
    if writer.is_none() {
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| werr(d)(e.to_string()))?;
        }
        let f = std::fs::File::create(path).map_err(|e| werr(path)(e.to_string()))?;
        *writer = Some(ArrowWriter::try_new(f, schema.clone(), Some(props())).map_err(|e| werr(path)(e.to_string()))?);
    }
    writer.as_mut().expect("open").write(&b).map_err(|e| werr(path)(e.to_string()))
}

/// (run, invocation) → (skill, parent) for the runs of a chunk.
async fn invocation_skills(
    ctx: &SessionContext,
    runs: &HashMap<String, i64>,
) -> Result<HashMap<(String, i64), (String, Option<i64>)>, ExportError> {
    let what = "table invocations";
    let df = ctx
        .table("invocations")
        .await
        .map_err(qerr(what))?
        .filter(col("run_id").in_list(runs.keys().map(|r| lit(r.as_str())).collect(), false))
        .map_err(qerr(what))?
        .select_columns(&["run_id", "invocation_id", "skill", "parent_id"])
        .map_err(qerr(what))?;
    let mut out = HashMap::new();
    for b in df.collect().await.map_err(qerr(what))? {
        let bad = |e: ArrowError| ExportError::Query(query::QueryError::Sql(format!("{what}: {e}")));
        let run = column(&b, "run_id").and_then(|c| utf8(&c)).map_err(bad)?;
        let id = column(&b, "invocation_id").and_then(|c| i64s(&c)).map_err(bad)?;
        let skill = column(&b, "skill").and_then(|c| utf8(&c)).map_err(bad)?;
        let parent = column(&b, "parent_id").and_then(|c| i64s(&c)).map_err(bad)?;
        for i in 0..b.num_rows() {
            if let (Some(r), Some(id)) = (run[i].clone(), id[i]) {
                out.insert((r, id), (skill[i].clone().unwrap_or_default(), parent[i]));
            }
        }
    }
    Ok(out)
}

/// `meta/tasks.parquet` as pandas writes it: `task_index` with the task string as the index.
fn write_tasks(path: &Path, tasks: &[String]) -> Result<(), ExportError> {
    let pandas = json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "attributes": {},
        "creator": {"library": "skillbase", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3"
    });
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, true),
        Field::new("__index_level_0__", DataType::Utf8, true),
    ])
    .with_metadata([("pandas".to_string(), pandas.to_string())].into_iter().collect());
    let b = RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(Int64Array::from((0..tasks.len() as i64).collect::<Vec<i64>>())),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )
    .map_err(|e| werr(path)(e.to_string()))?;
    write_parquet(path, &b)
}

fn write_json(path: &Path, v: &Value) -> Result<(), ExportError> {
    let s = serde_json::to_string_pretty(v).map_err(|e| werr(path)(e.to_string()))?;
    std::fs::write(path, s + "\n").map_err(|e| werr(path)(e.to_string()))
}

fn dir_bytes(p: &Path) -> u64 {
    std::fs::read_dir(p)
        .map(|d| {
            d.flatten()
                .map(|e| {
                    let p = e.path();
                    if p.is_dir() {
                        dir_bytes(&p)
                    } else {
                        e.metadata().map(|m| m.len()).unwrap_or(0)
                    }
                })
                .sum()
        })
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asof_join_takes_the_latest_sample_within_tolerance_per_group() {
        let samples = [(0, 10), (0, 20), (1, 5)];
        let queries = [(0, 9), (0, 10), (0, 25), (0, 100), (1, 4), (1, 6)];
        let rows = asof_backward(&queries, &samples, Some(10));
        assert_eq!(rows, vec![None, Some(0), Some(1), None, None, Some(2)]);
        let rows = asof_backward(&queries, &samples, None);
        assert_eq!(rows[3], Some(1));
    }

    /// Against the definition, on random groups with repeated times: the last sample of the group
    /// at or before the query time, within the tolerance.
    #[test]
    fn asof_join_matches_its_definition() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = |m: u64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % m) as i64
        };
        for _ in 0..200 {
            let mut samples: Vec<(i64, i64)> = (0..next(40)).map(|_| (next(3), next(50))).collect();
            samples.sort_unstable();
            let mut queries: Vec<(i64, i64)> = (0..next(40)).map(|_| (next(4), next(60))).collect();
            queries.sort_unstable();
            let tol = (next(2) == 0).then(|| next(20));
            let want: Vec<Option<u32>> = queries
                .iter()
                .map(|&(g, t)| {
                    (0..samples.len())
                        .rev()
                        .find(|&k| samples[k].0 == g && samples[k].1 <= t)
                        .filter(|&k| tol.is_none_or(|tol| t - samples[k].1 <= tol))
                        .map(|k| k as u32)
                })
                .collect();
            assert_eq!(asof_backward(&queries, &samples, tol), want, "{samples:?} {queries:?} {tol:?}");
        }
    }

    #[test]
    fn splits_parse_and_are_deterministic() {
        let s = parse_split("train=0.9,val=0.1").unwrap();
        assert_eq!(s.len(), 2);
        assert!(parse_split("train=0.9,val=0.2").is_err());
        assert!(parse_split("train").is_err());
        let n = 2000;
        let val = (0..n).filter(|i| split_of(&format!("run-{i}"), &s) == 1).count();
        assert!((120..280).contains(&val), "{val}");
        assert_eq!(split_of("run-7/3", &s), split_of("run-7/3", &s));
    }

    #[test]
    fn stats_match_numpy_definitions() {
        let mut v = vec![4.0, 1.0, 3.0, 2.0];
        let s = dim_stats(&mut v);
        assert_eq!((s.min, s.max, s.mean, s.count), (1.0, 4.0, 2.5, 4));
        assert!((s.std - 1.118033988749895).abs() < 1e-12);
        assert!((s.q[2] - 2.5).abs() < 1e-12);
    }
}
