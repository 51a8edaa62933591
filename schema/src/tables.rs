//! The lake's tables: one definition per table and column, from which the Arrow schemas (used
//! by ingest and query) and `docs/tables.md` (checked by a test) are derived.

use arrow_schema::{DataType, Field, Schema, TimeUnit};
use std::sync::Arc;

/// Column types used by the lake (Delta-compatible: signed integers, microsecond timestamps).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColType {
    /// UTF-8 string.
    Str,
    /// 64-bit signed integer.
    I64,
    /// 32-bit signed integer.
    I32,
    /// 64-bit float.
    F64,
    /// Boolean.
    Bool,
    /// Timestamp, microseconds, UTC.
    Time,
    /// Binary.
    Bytes,
    /// List of 64-bit floats.
    F64List,
    /// List of strings.
    StrList,
}

impl ColType {
    /// The Arrow type.
    pub fn arrow(self) -> DataType {
        match self {
            ColType::Str => DataType::Utf8,
            ColType::I64 => DataType::Int64,
            ColType::I32 => DataType::Int32,
            ColType::F64 => DataType::Float64,
            ColType::Bool => DataType::Boolean,
            ColType::Time => DataType::Timestamp(TimeUnit::Microsecond, Some("UTC".into())),
            ColType::Bytes => DataType::Binary,
            ColType::F64List => DataType::List(Arc::new(Field::new("item", DataType::Float64, true))),
            ColType::StrList => DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))),
        }
    }

    /// Name in the docs.
    pub fn doc_name(self) -> &'static str {
        match self {
            ColType::Str => "string",
            ColType::I64 => "int64",
            ColType::I32 => "int32",
            ColType::F64 => "float64",
            ColType::Bool => "boolean",
            ColType::Time => "timestamp(us, UTC)",
            ColType::Bytes => "binary",
            ColType::F64List => "list<float64>",
            ColType::StrList => "list<string>",
        }
    }
}

/// One column.
#[derive(Debug, Clone, Copy)]
pub struct Column {
    /// Name.
    pub name: &'static str,
    /// Type.
    pub ty: ColType,
    /// May be null.
    pub nullable: bool,
    /// Meaning.
    pub doc: &'static str,
}

/// One table.
#[derive(Debug, Clone, Copy)]
pub struct Table {
    /// Name (directory under the lake root).
    pub name: &'static str,
    /// Meaning.
    pub doc: &'static str,
    /// Partition columns.
    pub partition_by: &'static [&'static str],
    /// Columns in order.
    pub columns: &'static [Column],
}

impl Table {
    /// The Arrow schema.
    pub fn arrow_schema(&self) -> Schema {
        Schema::new(self.columns.iter().map(|c| Field::new(c.name, c.ty.arrow(), c.nullable)).collect::<Vec<_>>())
    }

    /// Index of a column.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c.name == name)
    }
}

const fn c(name: &'static str, ty: ColType, nullable: bool, doc: &'static str) -> Column {
    Column { name, ty, nullable, doc }
}

use ColType::*;

const FILE: Column = c("file_sha256", Str, false, "sha256 of the source file; rows are visible once `files` lists it");
const RUN: Column = c("run_id", Str, false, "run id");
const DATE: Column = c("date", Str, false, "UTC date of the run start, `YYYY-MM-DD` (partition)");
const ROBOT: Column = c("robot", Str, false, "robot name");
const INV: Column = c("invocation_id", I64, true, "the robot's active invocation (join key to `invocations`)");
const LOG_NS: Column = c("log_ns", I64, false, "log time, ns since the epoch");
const STAMP: Column =
    c("stamp_ns", I64, true, "the message's own header stamp, ns since the epoch (ROS recordings; null otherwise)");

/// `files`: the ingest registry (the commit point of every batch).
pub const FILES: Table = Table {
    name: "files",
    doc: "one row per ingested (or rejected) source file; a file's rows in the other tables count only once its sha256 is here with status `ingested` or `truncated` and no later file supersedes it",
    partition_by: &[],
    columns: &[
        c("sha256", Str, false, "sha256 of the file's bytes"),
        c("path", Str, false, "path as given to `skillbase ingest`"),
        c("size_bytes", I64, false, "file size"),
        c("status", Str, false, "`ingested`, `truncated` (recoverable prefix ingested), `duplicate_run` or `failed`"),
        c("error", Str, true, "why the file failed or what was cut off, with the byte offset"),
        c("run_id", Str, true, "run id from the file's metadata"),
        c("rows", Str, false, "rows written per table, as a JSON object"),
        c("batch_id", Str, false, "id of the ingest batch that committed the file"),
        c("ingested_at", Time, false, "when the batch committed"),
        c("supersedes", Str, true, "sha256 of a truncated copy of the same run that this complete file replaces"),
    ],
};

/// SQL (over the `files` table) selecting the sha256 of every file whose rows are visible: registered
/// as `ingested` or `truncated` and not superseded by a complete copy of the same run.
pub const VISIBLE_FILES_SQL: &str = "SELECT sha256 FROM files WHERE status IN ('ingested', 'truncated') \
     AND sha256 NOT IN (SELECT supersedes FROM files WHERE supersedes IS NOT NULL)";

/// `runs`: one row per run.
pub const RUNS: Table = Table {
    name: "runs",
    doc: "one row per run",
    partition_by: &["date"],
    columns: &[
        RUN,
        c("design", Str, true, "design name"),
        c("seed", I64, true, "random seed"),
        c("plan_id", Str, true, "executed plan"),
        c("skill_graph_hash", Str, true, "sha256 of the skill graph"),
        c("evaluator_version", Str, true, "evaluator registry version used for planning"),
        c("software_version", Str, true, "skillbase version that wrote the log"),
        c("mode", Str, true, "executor mode (`seq`, `tpg`) from the run tags"),
        c("robots", StrList, false, "robots of the cell"),
        c("tags", Str, true, "run tags as JSON"),
        c("start_ns", I64, false, "run start, ns since the epoch"),
        c("start_time", Time, false, "run start"),
        c("end_ns", I64, true, "run end (null if the log was cut off)"),
        c("outcome", Str, true, "`success`, `failure` (null if cut off)"),
        c("survival_length", I32, true, "bricks correctly placed before the run ended"),
        c("steps_total", I32, true, "steps in the task"),
        c("reason", Str, true, "why the run ended"),
        c("source_file", Str, false, "path of the source file"),
        FILE,
        c("truncated", Bool, false, "the file was cut off; what it held up to the cut is ingested"),
        DATE,
    ],
};

/// `invocations`: one row per atomic or meta invocation that ended.
pub const INVOCATIONS: Table = Table {
    name: "invocations",
    doc: "one row per atomic or meta invocation whose end event was logged",
    partition_by: &["date"],
    columns: &[
        RUN,
        c("invocation_id", I64, false, "unique within the run"),
        c("parent_id", I64, true, "enclosing meta invocation"),
        c(
            "next_invocation_id",
            I64,
            true,
            "the invocation this one hands over to (the `transitions` pairing): the same robot's next atomic invocation, or the run's next meta invocation, by start time; null for the last of its sequence",
        ),
        c("step_index", I32, true, "1-based assembly step"),
        c("kind", Str, false, "`atomic` or `meta`"),
        c("skill", Str, false, "skill or meta skill name"),
        c("verb", Str, false, "the skill's verb"),
        c("meta_skill", Str, true, "enclosing (or own) meta skill"),
        c("robot", Str, false, "executing (primary) robot"),
        c("robots", StrList, false, "robots taking part"),
        c("object", Str, true, "object type"),
        c("brick", Str, true, "brick instance"),
        c("policy", Str, true, "policy id (e.g. the transit algorithm)"),
        c("params", Str, false, "policy parameters as JSON"),
        c("start_ns", I64, false, "start time"),
        c("end_ns", I64, false, "end time"),
        c("duration_s", F64, false, "duration in seconds"),
        c("outcome", Str, false, "`success`, `failure` or `aborted`"),
        c("failure_mode", Str, true, "failure mode"),
        c("detected", Bool, true, "whether the failure was noticed"),
        c("predicted_p_fail", F64, true, "the evaluator's prediction at planning time"),
        c("layer", I32, true, "context: target layer"),
        c("supported", Bool, true, "context: step supported"),
        c("brick_uses", I32, true, "context: previous uses of the brick"),
        c("attempt", I32, true, "context: retry number (0 = first attempt)"),
        c("cluttered", Bool, true, "context: transit near the structure"),
        c("context", Str, false, "all context features as JSON"),
        FILE,
        DATE,
    ],
};

/// `conditions`: pre/post-condition results.
pub const CONDITIONS: Table = Table {
    name: "conditions",
    doc: "one row per pre- or post-condition result of an ended invocation",
    partition_by: &["date"],
    columns: &[
        RUN,
        c("invocation_id", I64, false, "invocation"),
        c("phase", Str, false, "`pre` or `post`"),
        c("name", Str, false, "grounded literal, e.g. `holding(left_arm, b2_3)`"),
        c("predicate", Str, false, "predicate name"),
        c("passed", Bool, false, "whether it held"),
        c("value", F64, true, "measured value behind the check"),
        FILE,
        DATE,
    ],
};

/// `joint_states`.
pub const JOINT_STATES: Table = Table {
    name: "joint_states",
    doc: "one row per joint-state message (all joints of one robot)",
    partition_by: &["date"],
    columns: &[
        RUN,
        ROBOT,
        INV,
        LOG_NS,
        STAMP,
        c("names", StrList, false, "joint names"),
        c("position", F64List, false, "positions (rad)"),
        c("velocity", F64List, false, "velocities (rad/s)"),
        c("effort", F64List, false, "efforts (N·m)"),
        FILE,
        DATE,
    ],
};

/// `wrenches`.
pub const WRENCHES: Table = Table {
    name: "wrenches",
    doc: "one row per force-torque sample",
    partition_by: &["date"],
    columns: &[
        RUN,
        ROBOT,
        INV,
        LOG_NS,
        STAMP,
        c("fx", F64, false, "force x (N)"),
        c("fy", F64, false, "force y (N)"),
        c("fz", F64, false, "force z (N)"),
        c("tx", F64, false, "torque x (N·m)"),
        c("ty", F64, false, "torque y (N·m)"),
        c("tz", F64, false, "torque z (N·m)"),
        FILE,
        DATE,
    ],
};

/// `commands`.
pub const COMMANDS: Table = Table {
    name: "commands",
    doc: "one row per controller command",
    partition_by: &["date"],
    columns: &[
        RUN,
        ROBOT,
        INV,
        LOG_NS,
        STAMP,
        c("mode", Str, false, "control mode"),
        c("positions", F64List, false, "target joint positions (rad)"),
        FILE,
        DATE,
    ],
};

/// `perception`.
pub const PERCEPTION: Table = Table {
    name: "perception",
    doc: "one row per perception output",
    partition_by: &["date"],
    columns: &[
        RUN,
        ROBOT,
        INV,
        LOG_NS,
        STAMP,
        c("sensor", Str, false, "sensor, e.g. `wrist_camera`, `third_view_camera`"),
        c("kind", Str, false, "`tool_offset`, `pick_classifier`, `place_classifier`, `support_classifier`, `structure_anomaly` (AnomalyCheck)"),
        c("offset_x", F64, true, "tool offset estimate x (m)"),
        c("offset_y", F64, true, "tool offset estimate y (m)"),
        c("offset_z", F64, true, "tool offset estimate z (m)"),
        c("score", F64, true, "classifier score"),
        c("label", Bool, true, "classifier decision"),
        FILE,
        DATE,
    ],
};

/// `images`.
pub const IMAGES: Table = Table {
    name: "images",
    doc: "one row per camera frame: skillbase's `foxglove.CompressedImage` frames and ROS `sensor_msgs/CompressedImage` and `sensor_msgs/Image` messages",
    partition_by: &["date"],
    columns: &[
        RUN,
        c("camera", Str, false, "camera: the name in `/camera/{camera}/image`, or the ROS topic"),
        c("invocation_id", I64, true, "the invocation the frame belongs to (a wrist camera's arm's, a fixed camera's newest open step; null for ROS recordings)"),
        LOG_NS,
        c("stamp_ns", I64, true, "the frame's own time, ns since the epoch (the payload's `timestamp`, or the ROS header stamp)"),
        c("format", Str, false, "`png` or `jpeg` (an encoded file), or the raw encoding (`rgb8`, `bgr8`, `mono8`, …)"),
        c("width", I32, true, "width (px): the raw image's, or read from the encoded file's header"),
        c("height", I32, true, "height (px), likewise"),
        c("data", Bytes, false, "the image: the encoded file as recorded, or the raw pixels row by row (`step` bytes per row)"),
        FILE,
        DATE,
    ],
};

/// `logs`.
pub const LOGS: Table = Table {
    name: "logs",
    doc: "one row per log line",
    partition_by: &["date"],
    columns: &[
        RUN,
        LOG_NS,
        c("level", I32, false, "1 debug … 5 fatal"),
        c("name", Str, false, "logger"),
        c("message", Str, false, "text"),
        FILE,
        DATE,
    ],
};

/// `messages`: everything skillbase does not know, losslessly.
pub const MESSAGES: Table = Table {
    name: "messages",
    doc: "one row per message on a channel skillbase does not map to a table (foreign files lose nothing)",
    partition_by: &["date"],
    columns: &[
        c("run_id", Str, true, "run id, when the file has skillbase run metadata"),
        c("topic", Str, false, "topic"),
        c("schema_name", Str, false, "schema name (empty if none)"),
        c("schema_encoding", Str, false, "schema encoding"),
        c("message_encoding", Str, false, "message encoding"),
        c("channel_id", I32, false, "channel id in the file"),
        c("channel_metadata", Str, false, "the channel's metadata map as a JSON object"),
        c(
            "schema_data",
            Bytes,
            false,
            "the schema's bytes (empty if none; repeats cost next to nothing under Parquet dictionary encoding)",
        ),
        LOG_NS,
        c("publish_ns", I64, false, "publish time, ns"),
        c("sequence", I64, false, "sequence number"),
        c("payload", Bytes, false, "message bytes as recorded"),
        c("decoded", Str, true, "the decoded message as JSON (ROS messages whose type decodes; null otherwise)"),
        FILE,
        c("date", Str, false, "UTC date of the message, `YYYY-MM-DD` (partition)"),
    ],
};

/// Every table, data tables first and the registry last (the order of commits).
pub const TABLES: &[&Table] = &[
    &RUNS,
    &INVOCATIONS,
    &CONDITIONS,
    &JOINT_STATES,
    &WRENCHES,
    &COMMANDS,
    &PERCEPTION,
    &IMAGES,
    &LOGS,
    &MESSAGES,
    &FILES,
];

/// Looks a table up by name.
pub fn table(name: &str) -> Option<&'static Table> {
    TABLES.iter().copied().find(|t| t.name == name)
}

/// Renders docs/tables.md's generated part.
pub fn tables_markdown() -> String {
    let mut s = String::new();
    for t in TABLES {
        s.push_str(&format!("### `{}`\n\n{}.", t.name, t.doc));
        if !t.partition_by.is_empty() {
            s.push_str(&format!(" Partitioned by `{}`.", t.partition_by.join("`, `")));
        }
        s.push_str("\n\n| column | type | null | meaning |\n|---|---|---|---|\n");
        for c in t.columns {
            s.push_str(&format!(
                "| `{}` | {} | {} | {} |\n",
                c.name,
                c.ty.doc_name(),
                if c.nullable { "yes" } else { "no" },
                c.doc
            ));
        }
        s.push('\n');
    }
    s
}
