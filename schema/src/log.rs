//! Log format v1: the MCAP profile, topics, JSON schemas and payload types of a skillbase run log.
//!
//! This module is the single definition of every log channel. The recorder writes through it,
//! readers (inspect, ingest) parse through it, and `docs/log-format.md` is checked against
//! [`channel_table_markdown`] by a test so the docs cannot drift.

use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;

/// MCAP profile string of skillbase logs.
pub const PROFILE: &str = "skillbase";
/// Log format version written to the run metadata.
pub const LOG_FORMAT_VERSION: u32 = 1;
/// Message encoding of every skillbase channel.
pub const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of every skillbase channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Name of the Metadata record written when the run begins.
pub const RUN_METADATA: &str = "skillbase.run";
/// Name of the Metadata record written when the run ends.
pub const RUN_END_METADATA: &str = "skillbase.run_end";
/// Attachment name of the skill graph JSON.
pub const ATTACH_SKILL_GRAPH: &str = "skill_graph.json";
/// Attachment name of the design (task + env setup) JSON.
pub const ATTACH_TASK: &str = "task.json";
/// Attachment name of the plan JSON.
pub const ATTACH_PLAN: &str = "plan.json";
/// Attachment name of the simulator's world configuration (simulated runs only).
pub const ATTACH_WORLD: &str = "world.json";

/// MCAP library string: `skillbase/<version>`.
pub fn library() -> String {
    format!("skillbase/{}", env!("CARGO_PKG_VERSION"))
}

/// The kinds of channel in log format v1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ChannelKind {
    /// Run start and end events.
    Run,
    /// Invocation start events.
    InvocationStart,
    /// Invocation end events.
    InvocationEnd,
    /// Joint states of one robot (Foxglove `JointStates`).
    JointStates,
    /// Force/torque at one robot's wrist.
    Wrench,
    /// Controller commands to one robot.
    Command,
    /// Perception outputs.
    Perception,
    /// Text log lines (Foxglove `Log`).
    Log,
    /// Frames of one camera (Foxglove `CompressedImage`).
    Image,
    /// One camera's intrinsics (Foxglove `CameraCalibration`), once per run.
    CameraCalibration,
    /// One camera's pose in the plate frame (Foxglove `FrameTransform`), once per run.
    CameraPose,
}

/// One channel definition: topic pattern, schema name and meaning.
#[derive(Debug, Clone, Copy)]
pub struct ChannelDef {
    /// Channel kind.
    pub kind: ChannelKind,
    /// Topic; `{robot}` is replaced by the robot name, `{camera}` by the camera name.
    pub topic: &'static str,
    /// Schema name (jsonschema encoding).
    pub schema_name: &'static str,
    /// One-line meaning for the docs.
    pub doc: &'static str,
}

/// Every channel of log format v1.
pub const CHANNELS: &[ChannelDef] = &[
    ChannelDef {
        kind: ChannelKind::Run,
        topic: "/skillbase/run",
        schema_name: "skillbase.RunEvent",
        doc: "run start and end events (outcome, survival length)",
    },
    ChannelDef {
        kind: ChannelKind::InvocationStart,
        topic: "/skillbase/invocation/start",
        schema_name: "skillbase.InvocationStart",
        doc: "a skill invocation begins: identity, policy, parameters, pre-condition results, predicted p_fail",
    },
    ChannelDef {
        kind: ChannelKind::InvocationEnd,
        topic: "/skillbase/invocation/end",
        schema_name: "skillbase.InvocationEnd",
        doc: "a skill invocation ends: identity again, outcome, failure mode, post-condition results, timing",
    },
    ChannelDef {
        kind: ChannelKind::JointStates,
        topic: "/robot/{robot}/joint_states",
        schema_name: "foxglove.JointStates",
        doc: "joint positions (rad), velocities (rad/s), efforts (N·m) of one arm",
    },
    ChannelDef {
        kind: ChannelKind::Wrench,
        topic: "/robot/{robot}/wrench",
        schema_name: "skillbase.Wrench",
        doc: "force (N) and torque (N·m) at the arm's force-torque sensor",
    },
    ChannelDef {
        kind: ChannelKind::Command,
        topic: "/robot/{robot}/command",
        schema_name: "skillbase.JointCommand",
        doc: "joint targets sent to the arm's controller",
    },
    ChannelDef {
        kind: ChannelKind::Perception,
        topic: "/robot/{robot}/perception",
        schema_name: "skillbase.Perception",
        doc: "perception outputs: tool offset estimates, pick/place classifier scores, anomaly scores",
    },
    ChannelDef { kind: ChannelKind::Log, topic: "/log", schema_name: "foxglove.Log", doc: "human-readable log lines" },
    ChannelDef {
        kind: ChannelKind::Image,
        topic: "/camera/{camera}/image",
        schema_name: "foxglove.CompressedImage",
        doc: "one camera's frames (PNG), base64 in JSON as Foxglove reads it",
    },
    ChannelDef {
        kind: ChannelKind::CameraCalibration,
        topic: "/camera/{camera}/calibration",
        schema_name: "foxglove.CameraCalibration",
        doc: "the camera's intrinsics (pinhole, no distortion), once per run",
    },
    ChannelDef {
        kind: ChannelKind::CameraPose,
        topic: "/camera/{camera}/pose",
        schema_name: "foxglove.FrameTransform",
        doc: "the camera's pose in the `plate` frame (optical frame: x right, y down, z forward), once per run",
    },
];

/// The two name slots a topic pattern may hold.
const SLOTS: [&str; 2] = ["{robot}", "{camera}"];

/// A pattern's text before and after its name slot, if it has one.
fn slot(pattern: &str) -> Option<(&str, &str)> {
    SLOTS.iter().find_map(|s| pattern.split_once(s))
}

/// Whether a channel kind's topic names a robot or a camera (one channel per name).
pub fn is_per_name(kind: ChannelKind) -> bool {
    slot(channel(kind).topic).is_some()
}

/// The definition of a channel kind.
pub fn channel(kind: ChannelKind) -> &'static ChannelDef {
    CHANNELS.iter().find(|c| c.kind == kind).expect("every kind is defined")
}

/// The concrete topic of a channel kind for a robot or camera (ignored for channels without a
/// name slot).
pub fn topic(kind: ChannelKind, name: &str) -> String {
    match slot(channel(kind).topic) {
        Some((pre, post)) => format!("{pre}{name}{post}"),
        None => channel(kind).topic.to_string(),
    }
}

/// Identifies the channel kind of a topic/schema pair read from a file.
pub fn kind_of(topic: &str, schema_name: &str) -> Option<ChannelKind> {
    CHANNELS.iter().find(|c| c.schema_name == schema_name && topic_matches(c.topic, topic)).map(|c| c.kind)
}

fn topic_matches(pattern: &str, topic: &str) -> bool {
    match slot(pattern) {
        None => pattern == topic,
        Some((pre, post)) => {
            topic.len() > pre.len() + post.len()
                && topic.starts_with(pre)
                && topic.ends_with(post)
                && !topic[pre.len()..topic.len() - post.len()].contains('/')
        }
    }
}

/// The robot (or camera) name embedded in a per-robot (per-camera) topic.
pub fn robot_of_topic(kind: ChannelKind, t: &str) -> Option<String> {
    let (pre, post) = slot(channel(kind).topic)?;
    t.strip_prefix(pre)?.strip_suffix(post).map(String::from)
}

/// Foxglove `Timestamp`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Timestamp {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl Timestamp {
    /// From nanoseconds since the epoch.
    pub fn from_ns(ns: u64) -> Self {
        Timestamp { sec: ns / 1_000_000_000, nsec: (ns % 1_000_000_000) as u32 }
    }

    /// To nanoseconds since the epoch.
    pub fn to_ns(self) -> u64 {
        self.sec * 1_000_000_000 + self.nsec as u64
    }
}

/// Outcome of an invocation or a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Post-conditions hold.
    Success,
    /// The skill failed (detected or not).
    Failure,
    /// Not finished: the executor aborted it (e.g. the run ended).
    Aborted,
}

impl Outcome {
    /// Lower-case name as logged.
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Failure => "failure",
            Outcome::Aborted => "aborted",
        }
    }
}

/// Whether an invocation is of an atomic or a meta skill.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InvocationKind {
    /// An atomic skill.
    Atomic,
    /// A meta skill (its atomic invocations name it as parent).
    Meta,
}

/// The result of checking one condition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionResult {
    /// The grounded literal, e.g. `holding(left_arm, b2_3)`.
    pub name: String,
    /// Whether it held.
    pub passed: bool,
    /// A measured value behind the check (e.g. a distance or score), if any.
    #[serde(default)]
    pub value: Option<f64>,
}

/// Identity and grounding of one invocation, repeated in its start and end events.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InvocationInfo {
    /// Run this invocation belongs to.
    pub run_id: String,
    /// Unique within the run (assigned by the recorder, 1, 2, …).
    pub invocation_id: u64,
    /// The enclosing meta invocation, if any.
    pub parent_id: Option<u64>,
    /// Assembly step index (1-based), if the invocation serves a step.
    pub step_index: Option<u32>,
    /// Atomic or meta.
    pub kind: InvocationKind,
    /// Skill (or meta skill) name.
    pub skill: String,
    /// The skill's verb.
    pub verb: String,
    /// Name of the enclosing meta skill (for atomic invocations) or of this meta skill.
    pub meta_skill: Option<String>,
    /// Robots taking part; the first is the executing (primary) robot.
    pub robots: Vec<String>,
    /// Object type acted on, e.g. `lego_brick`.
    pub object: Option<String>,
    /// Brick instance, e.g. `b2_3`.
    pub brick: Option<String>,
    /// Policy (implementation) id.
    pub policy: Option<String>,
    /// Policy parameters.
    #[serde(default)]
    pub params: Map<String, Value>,
    /// The evaluator's predicted failure probability at planning time.
    pub predicted_p_fail: Option<f64>,
    /// Context features (layer, support, brick uses, clutter, …) for evaluators.
    #[serde(default)]
    pub context: Map<String, Value>,
}

/// Payload of `/skillbase/invocation/start`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InvocationStart {
    /// Start time in ns.
    pub start_ns: u64,
    /// Identity and grounding.
    #[serde(flatten)]
    pub info: InvocationInfo,
    /// Pre-condition results.
    pub pre: Vec<ConditionResult>,
}

/// Payload of `/skillbase/invocation/end`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InvocationEnd {
    /// Start time in ns.
    pub start_ns: u64,
    /// End time in ns.
    pub end_ns: u64,
    /// `end_ns - start_ns`.
    pub duration_ns: u64,
    /// Identity and grounding.
    #[serde(flatten)]
    pub info: InvocationInfo,
    /// Success, failure or aborted.
    pub outcome: Outcome,
    /// Failure mode when not successful (e.g. `misaligned`, `dropped`, `timeout`).
    pub failure_mode: Option<String>,
    /// Whether perception detected the failure (None when no check ran).
    #[serde(default)]
    pub detected: Option<bool>,
    /// Pre-condition results (repeated so an end event stands alone).
    pub pre: Vec<ConditionResult>,
    /// Post-condition results.
    pub post: Vec<ConditionResult>,
}

/// `event` of a run event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunEventKind {
    /// The run began.
    Start,
    /// The run ended.
    End,
}

/// Payload of `/skillbase/run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunEvent {
    /// Start or end.
    pub event: RunEventKind,
    /// Run id.
    pub run_id: String,
    /// Event time in ns.
    pub time_ns: u64,
    /// Run outcome (end only).
    #[serde(default)]
    pub outcome: Option<Outcome>,
    /// Bricks correctly placed before the run ended (end only).
    #[serde(default)]
    pub survival_length: Option<u32>,
    /// Number of steps in the task.
    #[serde(default)]
    pub steps_total: Option<u32>,
    /// Why the run ended (end only), e.g. `completed`, `collapse`, `aborted_after_retries`
    /// (the simulated cell's reasons are in [`reason`]).
    #[serde(default)]
    pub reason: Option<String>,
    /// Run metadata a ROS executor sends with the start event (the keys of the MCAP run
    /// metadata record: `design`, `robots`, `seed`, `tags`, …); skillbase's own logs carry it in
    /// that record instead.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub metadata: BTreeMap<String, String>,
}

/// The keys of an invocation's `context` object (`docs/log-format.md`), written by the cell and
/// read by ingest, the evaluators and the dataset export.
pub mod context {
    /// Target layer of the step (integer).
    pub const LAYER: &str = "layer";
    /// The step is supported (boolean).
    pub const SUPPORTED: &str = "supported";
    /// Previous uses of the brick handled (integer).
    pub const BRICK_USES: &str = "brick_uses";
    /// Times the brick handled was replaced by a new one (integer; only when above 0).
    pub const BRICK_SERIAL: &str = "brick_serial";
    /// A transit near the structure (boolean).
    pub const CLUTTERED: &str = "cluttered";
    /// The action works near the structure (boolean).
    pub const NEAR_STRUCTURE: &str = "near_structure";
    /// Brick type of the step (integer).
    pub const BRICK_TYPE: &str = "brick_type";
    /// Brick label of the step, such as `2x4` (string).
    pub const BRICK_LABEL: &str = "brick_label";
    /// The step's target `[x, y, layer]` (integer array).
    pub const TARGET: &str = "target";
    /// Retry number, 0 for the first attempt (integer).
    pub const ATTEMPT: &str = "attempt";
    /// The action's goal pose name (string).
    pub const GOAL: &str = "goal";
    /// The plan's expected duration of the action (s).
    pub const NOMINAL_DURATION_S: &str = "nominal_duration_s";
    /// The action is an inserted perception check (boolean).
    pub const INSERTED: &str = "inserted";
    /// A perception check follows the action (boolean).
    pub const VERIFIED: &str = "verified";
    /// Simulated runs: the arm's true calibration offset `[x, y]` (mm).
    pub const CALIBRATION_OFFSET_MM: &str = "calibration_offset_mm";
    /// Simulated runs: the correction `[x, y]` applied (mm).
    pub const CORRECTION_MM: &str = "correction_mm";
}

/// The `reason`s the simulated cell ends a run with.
pub mod reason {
    use crate::vocab::RunEnd;
    /// Every step placed, no defect left.
    pub const COMPLETED: &str = RunEnd::Completed.as_str();
    /// Every step done, but a defect nothing found is still in the structure.
    pub const COMPLETED_WITH_DEFECTS: &str = RunEnd::CompletedWithDefects.as_str();
    /// The structure collapsed on an undetected defect.
    pub const COLLAPSE: &str = RunEnd::Collapse.as_str();
    /// One action used up its attempts on noticed failures and false alarms.
    pub const ABORTED_AFTER_RETRIES: &str = RunEnd::AbortedAfterRetries.as_str();
}

/// One joint of Foxglove `JointStates`, its name held as `S` (see [`JointState`], [`JointStateRef`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointStateOf<S> {
    /// Joint name.
    pub name: S,
    /// Position (rad).
    pub position: f64,
    /// Velocity (rad/s).
    pub velocity: f64,
    /// Effort (N·m).
    pub effort: f64,
}

/// One joint of Foxglove `JointStates`, owning its name.
pub type JointState = JointStateOf<String>;

/// One joint read in place: its name borrowed from the payload (a name with JSON escapes does
/// not borrow and fails to parse this way; read it as [`JointState`] then).
pub type JointStateRef<'a> = JointStateOf<&'a str>;

/// Payload of `/robot/{robot}/joint_states` (Foxglove `JointStates` plus skillbase join keys),
/// joint names held as `S`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointStatesOf<S> {
    /// Sample time.
    pub timestamp: Timestamp,
    /// One entry per joint.
    pub joints: Vec<JointStateOf<S>>,
    /// Active invocation of this robot (join key; Foxglove ignores it).
    #[serde(default)]
    pub invocation_id: Option<u64>,
}

/// Payload of `/robot/{robot}/joint_states`, owning its joint names (what the recorder writes).
pub type JointStates = JointStatesOf<String>;

/// Payload of `/robot/{robot}/joint_states` read in place, without allocating a string per joint
/// (ingest's hot path; the same JSON as [`JointStates`]).
pub type JointStatesRef<'a> = JointStatesOf<&'a str>;

/// A 3-vector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// Payload of `/robot/{robot}/wrench`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Sample time.
    pub timestamp: Timestamp,
    /// Sensor frame.
    pub frame_id: String,
    /// Force (N).
    pub force: Vector3,
    /// Torque (N·m).
    pub torque: Vector3,
    /// Active invocation of this robot.
    #[serde(default)]
    pub invocation_id: Option<u64>,
}

/// Payload of `/robot/{robot}/command`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointCommand {
    /// Command time.
    pub timestamp: Timestamp,
    /// Joint names, in the order of the vectors.
    pub names: Vec<String>,
    /// Target joint positions (rad).
    pub positions: Vec<f64>,
    /// Target joint velocities (rad/s); may be empty.
    #[serde(default)]
    pub velocities: Vec<f64>,
    /// Control mode, e.g. `position`, `compliant`.
    pub mode: String,
    /// Active invocation of this robot.
    #[serde(default)]
    pub invocation_id: Option<u64>,
}

/// Payload of `/robot/{robot}/perception`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Perception {
    /// Measurement time.
    pub timestamp: Timestamp,
    /// Sensor name, e.g. `wrist_camera`.
    pub sensor: String,
    /// What was measured: `tool_offset`, `pick_classifier`, `place_classifier`, `support_classifier`, `structure_anomaly` (AnomalyCheck).
    pub kind: String,
    /// Estimated tool offset in metres (for `tool_offset`).
    #[serde(default)]
    pub offset: Option<Vector3>,
    /// Classifier or anomaly score in [0, 1].
    #[serde(default)]
    pub score: Option<f64>,
    /// Classifier decision (`true` = success / no anomaly).
    #[serde(default)]
    pub label: Option<bool>,
    /// Active invocation of this robot.
    #[serde(default)]
    pub invocation_id: Option<u64>,
}

/// Foxglove `Log` levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "u8", try_from = "u8")]
pub enum LogLevel {
    /// 1.
    Debug,
    /// 2.
    Info,
    /// 3.
    Warning,
    /// 4.
    Error,
    /// 5.
    Fatal,
}

impl From<LogLevel> for u8 {
    fn from(l: LogLevel) -> u8 {
        match l {
            LogLevel::Debug => 1,
            LogLevel::Info => 2,
            LogLevel::Warning => 3,
            LogLevel::Error => 4,
            LogLevel::Fatal => 5,
        }
    }
}

/// A log level outside 1–5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("log level {0} is not 1–5")]
pub struct UnknownLogLevel(pub u8);

impl TryFrom<u8> for LogLevel {
    type Error = UnknownLogLevel;
    fn try_from(v: u8) -> Result<Self, UnknownLogLevel> {
        Ok(match v {
            1 => LogLevel::Debug,
            2 => LogLevel::Info,
            3 => LogLevel::Warning,
            4 => LogLevel::Error,
            5 => LogLevel::Fatal,
            other => return Err(UnknownLogLevel(other)),
        })
    }
}

/// Payload of `/log` (Foxglove `Log`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Log {
    /// Time.
    pub timestamp: Timestamp,
    /// Level 1–5.
    pub level: LogLevel,
    /// The text.
    pub message: String,
    /// Logger name.
    pub name: String,
    /// Source file.
    pub file: String,
    /// Source line.
    pub line: u32,
}

fn timestamp_schema() -> Value {
    json!({"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}, "required": ["sec", "nsec"]})
}

fn vec3_schema() -> Value {
    json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}, "required": ["x", "y", "z"]})
}

fn opt(t: &str) -> Value {
    json!({"type": [t, "null"]})
}

fn invocation_id_prop() -> Value {
    json!({"type": ["integer", "null"], "minimum": 1, "description": "active invocation of this robot (join key)"})
}

fn condition_results() -> Value {
    json!({"type": "array", "items": {"type": "object", "properties": {"name": {"type": "string"}, "passed": {"type": "boolean"}, "value": {"type": ["number", "null"]}}, "required": ["name", "passed"]}})
}

fn info_props() -> Map<String, Value> {
    let v = json!({
        "run_id": {"type": "string"},
        "invocation_id": {"type": "integer", "minimum": 1},
        "parent_id": {"type": ["integer", "null"], "minimum": 1},
        "step_index": {"type": ["integer", "null"], "minimum": 1},
        "kind": {"enum": ["atomic", "meta"]},
        "skill": {"type": "string"},
        "verb": {"type": "string"},
        "meta_skill": opt("string"),
        "robots": {"type": "array", "items": {"type": "string"}, "minItems": 1},
        "object": opt("string"),
        "brick": opt("string"),
        "policy": opt("string"),
        "params": {"type": "object"},
        "predicted_p_fail": {"type": ["number", "null"], "minimum": 0, "maximum": 1},
        "context": {"type": "object"}
    });
    v.as_object().expect("an object literal").clone()
}

const INFO_REQUIRED: &[&str] = &[
    "run_id",
    "invocation_id",
    "parent_id",
    "step_index",
    "kind",
    "skill",
    "verb",
    "meta_skill",
    "robots",
    "object",
    "brick",
    "policy",
    "params",
    "predicted_p_fail",
];

/// The JSON schema (draft 2020-12) of a channel kind.
pub fn json_schema(kind: ChannelKind) -> Value {
    let def = channel(kind);
    let mut schema = match kind {
        ChannelKind::Run => json!({
            "type": "object",
            "properties": {
                "event": {"enum": ["start", "end"]},
                "run_id": {"type": "string"},
                "time_ns": {"type": "integer", "minimum": 0},
                "outcome": {"enum": ["success", "failure", "aborted", null]},
                "survival_length": {"type": ["integer", "null"], "minimum": 0},
                "steps_total": {"type": ["integer", "null"], "minimum": 0},
                "reason": opt("string"),
                "metadata": {"type": "object", "additionalProperties": {"type": "string"}}
            },
            "required": ["event", "run_id", "time_ns"]
        }),
        ChannelKind::InvocationStart => {
            let mut p = info_props();
            p.insert("start_ns".into(), json!({"type": "integer", "minimum": 0}));
            p.insert("pre".into(), condition_results());
            let mut req: Vec<&str> = INFO_REQUIRED.to_vec();
            req.extend(["start_ns", "pre"]);
            json!({"type": "object", "properties": p, "required": req})
        }
        ChannelKind::InvocationEnd => {
            let mut p = info_props();
            for k in ["start_ns", "end_ns", "duration_ns"] {
                p.insert(k.into(), json!({"type": "integer", "minimum": 0}));
            }
            p.insert("outcome".into(), json!({"enum": ["success", "failure", "aborted"]}));
            p.insert("failure_mode".into(), opt("string"));
            p.insert("detected".into(), opt("boolean"));
            p.insert("pre".into(), condition_results());
            p.insert("post".into(), condition_results());
            let mut req: Vec<&str> = INFO_REQUIRED.to_vec();
            req.extend(["start_ns", "end_ns", "duration_ns", "outcome", "failure_mode", "pre", "post"]);
            json!({"type": "object", "properties": p, "required": req})
        }
        ChannelKind::JointStates => json!({
            "type": "object",
            "description": "The state of a set of joints at a given time (Foxglove JointStates)",
            "properties": {
                "timestamp": timestamp_schema(),
                "joints": {"type": "array", "items": {"type": "object", "title": "foxglove.JointState", "properties": {
                    "name": {"type": "string"}, "position": {"type": "number"}, "velocity": {"type": "number"},
                    "acceleration": {"type": "number"}, "effort": {"type": "number"}}, "required": ["name"]}},
                "invocation_id": invocation_id_prop()
            },
            "required": ["timestamp", "joints"]
        }),
        ChannelKind::Wrench => json!({
            "type": "object",
            "properties": {"timestamp": timestamp_schema(), "frame_id": {"type": "string"}, "force": vec3_schema(), "torque": vec3_schema(), "invocation_id": invocation_id_prop()},
            "required": ["timestamp", "frame_id", "force", "torque"]
        }),
        ChannelKind::Command => json!({
            "type": "object",
            "properties": {
                "timestamp": timestamp_schema(),
                "names": {"type": "array", "items": {"type": "string"}},
                "positions": {"type": "array", "items": {"type": "number"}},
                "velocities": {"type": "array", "items": {"type": "number"}},
                "mode": {"type": "string"},
                "invocation_id": invocation_id_prop()
            },
            "required": ["timestamp", "names", "positions", "mode"]
        }),
        ChannelKind::Perception => json!({
            "type": "object",
            "properties": {
                "timestamp": timestamp_schema(),
                "sensor": {"type": "string"},
                "kind": {"enum": ["tool_offset", "pick_classifier", "place_classifier", "support_classifier", "structure_anomaly"]},
                "offset": {"oneOf": [vec3_schema(), {"type": "null"}]},
                "score": {"type": ["number", "null"], "minimum": 0, "maximum": 1},
                "label": opt("boolean"),
                "invocation_id": invocation_id_prop()
            },
            "required": ["timestamp", "sensor", "kind"]
        }),
        ChannelKind::Log => json!({
            "type": "object",
            "description": "A log message (Foxglove Log)",
            "properties": {
                "timestamp": timestamp_schema(),
                "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5], "description": "0 UNKNOWN, 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"},
                "message": {"type": "string"},
                "name": {"type": "string"},
                "file": {"type": "string"},
                "line": {"type": "integer", "minimum": 0}
            },
            "required": ["timestamp", "level", "message", "name", "file", "line"]
        }),
        ChannelKind::Image => json!({
            "type": "object",
            "description": "A compressed image (Foxglove CompressedImage)",
            "properties": {
                "timestamp": timestamp_schema(),
                "frame_id": {"type": "string"},
                "data": {"type": "string", "contentEncoding": "base64"},
                "format": {"type": "string"},
                "invocation_id": invocation_id_prop()
            },
            "required": ["timestamp", "frame_id", "data", "format"]
        }),
        ChannelKind::CameraCalibration => {
            let nums = |n: usize| json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n});
            json!({
                "type": "object",
                "description": "Camera calibration parameters (Foxglove CameraCalibration)",
                "properties": {
                    "timestamp": timestamp_schema(),
                    "frame_id": {"type": "string"},
                    "width": {"type": "integer", "minimum": 0},
                    "height": {"type": "integer", "minimum": 0},
                    "distortion_model": {"type": "string"},
                    "D": {"type": "array", "items": {"type": "number"}},
                    "K": nums(9),
                    "R": nums(9),
                    "P": nums(12)
                },
                "required": ["timestamp", "frame_id", "width", "height", "distortion_model", "D", "K", "R", "P"]
            })
        }
        ChannelKind::CameraPose => json!({
            "type": "object",
            "description": "A transform between two reference frames (Foxglove FrameTransform)",
            "properties": {
                "timestamp": timestamp_schema(),
                "parent_frame_id": {"type": "string"},
                "child_frame_id": {"type": "string"},
                "translation": vec3_schema(),
                "rotation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}, "required": ["x", "y", "z", "w"]}
            },
            "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
        }),
    };
    let o = schema.as_object_mut().expect("an object literal");
    let mut out = Map::new();
    out.insert("$schema".into(), json!("https://json-schema.org/draft/2020-12/schema"));
    out.insert("title".into(), json!(def.schema_name));
    for (k, v) in std::mem::take(o) {
        out.insert(k, v);
    }
    Value::Object(out)
}

/// Payload of `/camera/{camera}/image` (Foxglove `CompressedImage` plus a skillbase join key).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Exposure time.
    pub timestamp: Timestamp,
    /// The camera's optical frame.
    pub frame_id: String,
    /// The encoded image (base64 in JSON).
    #[serde(with = "base64_bytes")]
    pub data: Vec<u8>,
    /// `png` or `jpeg`.
    pub format: String,
    /// The invocation the frame belongs to: the wrist camera's arm's, or the newest open step's
    /// for a fixed camera (join key; Foxglove ignores it).
    #[serde(default)]
    pub invocation_id: Option<u64>,
}

/// Payload of `/camera/{camera}/calibration` (Foxglove `CameraCalibration`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct CameraCalibration {
    /// Time the calibration holds from.
    pub timestamp: Timestamp,
    /// The camera's optical frame.
    pub frame_id: String,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Distortion model (`plumb_bob`).
    pub distortion_model: String,
    /// Distortion coefficients (all zero: a pinhole).
    pub D: Vec<f64>,
    /// Intrinsic matrix, row-major 3×3.
    pub K: [f64; 9],
    /// Rectification matrix, row-major 3×3 (identity).
    pub R: [f64; 9],
    /// Projection matrix, row-major 3×4.
    pub P: [f64; 12],
}

/// A rotation as a unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// Payload of `/camera/{camera}/pose` (Foxglove `FrameTransform`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// Time the transform holds from.
    pub timestamp: Timestamp,
    /// Parent frame (`plate`).
    pub parent_frame_id: String,
    /// Child frame (the camera's optical frame).
    pub child_frame_id: String,
    /// The child's origin in the parent frame (m).
    pub translation: Vector3,
    /// The child's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// The parent frame of every camera pose: the assembly plate's corner at stud (0, 0), z up.
pub const PLATE_FRAME: &str = "plate";

/// Bytes as base64 text, as Foxglove's JSON encoding of `bytes` fields has them.
mod base64_bytes {
    use base64::Engine;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&base64::engine::general_purpose::STANDARD.encode(v))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        base64::engine::general_purpose::STANDARD.decode(text.as_bytes()).map_err(serde::de::Error::custom)
    }
}

/// Keys of the run Metadata record, with their meaning (documented in docs/log-format.md).
pub const RUN_METADATA_KEYS: &[(&str, &str)] = &[
    ("log_format_version", "log format version (\"1\")"),
    ("run_id", "unique run id"),
    ("design", "design name"),
    ("skill_graph_hash", "sha256 of the skill graph's canonical JSON"),
    ("plan_id", "id of the executed plan"),
    ("seed", "random seed of the run (decimal)"),
    ("software_version", "skillbase version that wrote the file"),
    ("start_time_ns", "run start, ns since the Unix epoch (decimal)"),
    ("robots", "comma-separated robot names"),
    ("evaluator_version", "evaluator registry version the plan was made with (empty if none)"),
    ("tags", "free-form tags as a JSON object"),
];

/// Renders the channel table of docs/log-format.md from [`CHANNELS`].
pub fn channel_table_markdown() -> String {
    let mut s = String::from("| topic | schema (jsonschema) | meaning |\n|---|---|---|\n");
    for c in CHANNELS {
        s.push_str(&format!("| `{}` | `{}` | {} |\n", c.topic, c.schema_name, c.doc));
    }
    s
}

/// Renders the run metadata table of docs/log-format.md from [`RUN_METADATA_KEYS`].
pub fn metadata_table_markdown() -> String {
    let mut s = String::from("| key | meaning |\n|---|---|\n");
    for (k, d) in RUN_METADATA_KEYS {
        s.push_str(&format!("| `{k}` | {d} |\n"));
    }
    s
}
