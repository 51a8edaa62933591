//! The recorder: a typed API that writes log format v1 as chunked, zstd-compressed MCAP.
//!
//! `begin_run` → `begin_invocation` → signals → `end_invocation` → … → `end_run`. Crash safety:
//! the recorder finishes the current chunk and flushes the file after every invocation end (and
//! whenever a chunk reaches its size target), so a file cut off at any byte still yields, with
//! a streaming reader, every invocation whose end event lies in a completed chunk. A recorder
//! made by [`Recorder::create`] also syncs the file to the disk at each of those flushes
//! (`fdatasync`), so a power cut keeps them too.

use crate::log::{
    self, ChannelKind, ConditionResult, InvocationEnd, InvocationInfo, InvocationStart, Outcome, RunEvent,
    RunEventKind, Timestamp,
};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use serde::Serialize;
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{Seek, Write};
use std::path::Path;

/// Errors while recording.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The MCAP writer failed (I/O or format).
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    /// I/O error opening the file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// The API was used out of order.
    #[error("recorder misuse: {0}")]
    Misuse(String),
    /// A payload failed to serialize.
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
}

/// Recorder settings.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// Target uncompressed chunk size in bytes.
    pub chunk_size: u64,
    /// zstd level (0 = library default).
    pub compression_level: u32,
    /// Finish the chunk and flush after every invocation end (crash safety; default true).
    pub flush_on_invocation_end: bool,
    /// With [`Recorder::create`]: sync the file to the disk at every flush (power-cut safety;
    /// default true). A recorder on another writer cannot sync.
    pub sync: bool,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions { chunk_size: 1024 * 1024, compression_level: 0, flush_on_invocation_end: true, sync: true }
    }
}

/// Run-level facts written to the `skillbase.run` Metadata record.
#[derive(Debug, Clone, Default)]
pub struct RunInfo {
    /// Unique run id.
    pub run_id: String,
    /// Design name.
    pub design: String,
    /// Skill graph content hash.
    pub skill_graph_hash: String,
    /// Plan id.
    pub plan_id: String,
    /// Random seed.
    pub seed: u64,
    /// Start time, ns since the epoch.
    pub start_time_ns: u64,
    /// Robot names.
    pub robots: Vec<String>,
    /// Evaluator registry version used for planning (empty if none).
    pub evaluator_version: String,
    /// Free-form tags.
    pub tags: BTreeMap<String, String>,
}

/// JSON documents attached to the run.
#[derive(Debug, Clone, Default)]
pub struct RunAttachments {
    /// The skill graph.
    pub skill_graph: Option<Value>,
    /// The design (task + env setup).
    pub task: Option<Value>,
    /// The plan.
    pub plan: Option<Value>,
    /// Further JSON documents by attachment name (e.g. the simulator's `world.json`).
    pub extra: Vec<(String, Value)>,
}

/// How the run ended.
#[derive(Debug, Clone)]
pub struct RunEnd {
    /// Run outcome.
    pub outcome: Outcome,
    /// Bricks correctly placed before the end.
    pub survival_length: u32,
    /// Steps in the task.
    pub steps_total: u32,
    /// Why it ended.
    pub reason: String,
}

struct Open {
    start_ns: u64,
    info: InvocationInfo,
    pre: Vec<ConditionResult>,
}

/// Writes one run to one MCAP file.
pub struct Recorder<W: Write + Seek> {
    writer: Writer<W>,
    opts: RecorderOptions,
    run_id: Option<String>,
    channels: HashMap<(ChannelKind, String), u16>,
    schemas: HashMap<ChannelKind, u16>,
    sequence: HashMap<u16, u32>,
    next_invocation: u64,
    open: BTreeMap<u64, Open>,
    ended: bool,
    /// The file to sync after each flush, and its path (for errors).
    sync: Option<(File, String)>,
    syncs: u64,
}

impl Recorder<File> {
    /// Creates (truncates) `path` and starts an MCAP file there. With `opts.sync`, the new name
    /// and every later flush are synced to the disk. The file is written unbuffered (the MCAP
    /// writer buffers each chunk itself), so whatever it wrote is in the kernel when it syncs.
    pub fn create(path: &Path, opts: RecorderOptions) -> Result<Self, RecorderError> {
        let name = path.display().to_string();
        let io = |source| RecorderError::Io { path: name.clone(), source };
        let f = File::create(path).map_err(io)?;
        let sync = if opts.sync {
            crate::durable::sync_parent(path).map_err(io)?;
            Some((f.try_clone().map_err(io)?, name.clone()))
        } else {
            None
        };
        let mut rec = Recorder::new(f, opts)?;
        rec.sync = sync;
        Ok(rec)
    }
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts an MCAP file on `w`.
    pub fn new(w: W, opts: RecorderOptions) -> Result<Self, RecorderError> {
        let writer = WriteOptions::new()
            .profile(log::PROFILE)
            .library(log::library())
            .chunk_size(Some(opts.chunk_size))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(opts.compression_level)
            .compression_threads(0)
            .create(w)?;
        Ok(Recorder {
            writer,
            opts,
            run_id: None,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            sequence: HashMap::new(),
            next_invocation: 1,
            open: BTreeMap::new(),
            ended: false,
            sync: None,
            syncs: 0,
        })
    }

    /// Finishes the chunk, flushes the writer and, with a file to sync, syncs its data.
    fn flush(&mut self) -> Result<(), RecorderError> {
        self.writer.flush()?;
        self.sync_file()
    }

    fn sync_file(&mut self) -> Result<(), RecorderError> {
        if let Some((f, path)) = &self.sync {
            f.sync_data().map_err(|source| RecorderError::Io { path: path.clone(), source })?;
            self.syncs += 1;
        }
        Ok(())
    }

    /// How many times the file was synced to the disk (0 for a recorder that cannot sync).
    pub fn syncs(&self) -> u64 {
        self.syncs
    }

    fn channel_id(&mut self, kind: ChannelKind, robot: &str) -> Result<u16, RecorderError> {
        let key = (kind, if log::is_per_name(kind) { robot.to_string() } else { String::new() });
        if let Some(id) = self.channels.get(&key) {
            return Ok(*id);
        }
        let schema_id = match self.schemas.get(&kind) {
            Some(id) => *id,
            None => {
                let data = serde_json::to_vec(&log::json_schema(kind))?;
                let id = self.writer.add_schema(log::channel(kind).schema_name, log::SCHEMA_ENCODING, &data)?;
                self.schemas.insert(kind, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        if !key.1.is_empty() {
            let slot = if log::channel(kind).topic.contains("{camera}") { "camera" } else { "robot" };
            meta.insert(slot.to_string(), key.1.clone());
        }
        let id = self.writer.add_channel(schema_id, &log::topic(kind, robot), log::MESSAGE_ENCODING, &meta)?;
        self.channels.insert(key, id);
        Ok(id)
    }

    fn write<T: Serialize>(
        &mut self,
        kind: ChannelKind,
        robot: &str,
        t_ns: u64,
        payload: &T,
    ) -> Result<(), RecorderError> {
        if self.run_id.is_none() {
            return Err(RecorderError::Misuse("begin_run must come first".into()));
        }
        if self.ended {
            return Err(RecorderError::Misuse("the run has ended".into()));
        }
        let channel_id = self.channel_id(kind, robot)?;
        let seq = self.sequence.entry(channel_id).or_insert(0);
        *seq += 1;
        let data = serde_json::to_vec(payload)?;
        self.writer.write_to_known_channel(
            &MessageHeader { channel_id, sequence: *seq, log_time: t_ns, publish_time: t_ns },
            &data,
        )?;
        Ok(())
    }

    /// Writes the run metadata, attachments and the run start event.
    pub fn begin_run(&mut self, info: &RunInfo, attachments: &RunAttachments) -> Result<(), RecorderError> {
        if self.run_id.is_some() {
            return Err(RecorderError::Misuse("begin_run called twice".into()));
        }
        let mut md = BTreeMap::new();
        md.insert("log_format_version".to_string(), log::LOG_FORMAT_VERSION.to_string());
        md.insert("run_id".into(), info.run_id.clone());
        md.insert("design".into(), info.design.clone());
        md.insert("skill_graph_hash".into(), info.skill_graph_hash.clone());
        md.insert("plan_id".into(), info.plan_id.clone());
        md.insert("seed".into(), info.seed.to_string());
        md.insert("software_version".into(), env!("CARGO_PKG_VERSION").to_string());
        md.insert("start_time_ns".into(), info.start_time_ns.to_string());
        md.insert("robots".into(), info.robots.join(","));
        md.insert("evaluator_version".into(), info.evaluator_version.clone());
        md.insert("tags".into(), serde_json::to_string(&info.tags)?);
        self.writer.write_metadata(&Metadata { name: log::RUN_METADATA.to_string(), metadata: md })?;
        let fixed = [
            (log::ATTACH_SKILL_GRAPH, attachments.skill_graph.as_ref()),
            (log::ATTACH_TASK, attachments.task.as_ref()),
            (log::ATTACH_PLAN, attachments.plan.as_ref()),
        ];
        let extra = attachments.extra.iter().map(|(n, v)| (n.as_str(), Some(v)));
        for (name, doc) in fixed.into_iter().chain(extra) {
            if let Some(doc) = doc {
                let data = serde_json::to_vec_pretty(doc)?;
                self.writer.attach(&Attachment {
                    log_time: info.start_time_ns,
                    create_time: info.start_time_ns,
                    name: name.to_string(),
                    media_type: "application/json".to_string(),
                    data: data.into(),
                })?;
            }
        }
        self.run_id = Some(info.run_id.clone());
        let ev = RunEvent {
            event: RunEventKind::Start,
            run_id: info.run_id.clone(),
            time_ns: info.start_time_ns,
            outcome: None,
            survival_length: None,
            steps_total: None,
            reason: None,
            metadata: BTreeMap::new(),
        };
        self.write(ChannelKind::Run, "", info.start_time_ns, &ev)?;
        self.flush()
    }

    /// The run id given to `begin_run`.
    pub fn run_id(&self) -> Option<&str> {
        self.run_id.as_deref()
    }

    /// Starts an invocation; the recorder assigns its id (`info.invocation_id` and `info.run_id`
    /// are overwritten). Returns the id.
    pub fn begin_invocation(
        &mut self,
        t_ns: u64,
        mut info: InvocationInfo,
        pre: Vec<ConditionResult>,
    ) -> Result<u64, RecorderError> {
        let run_id = self.run_id.clone().ok_or_else(|| RecorderError::Misuse("begin_run must come first".into()))?;
        if let Some(p) = info.parent_id {
            if !self.open.contains_key(&p) {
                return Err(RecorderError::Misuse(format!("parent invocation {p} is not open")));
            }
        }
        if info.robots.is_empty() {
            return Err(RecorderError::Misuse("an invocation needs at least one robot".into()));
        }
        let id = self.next_invocation;
        self.next_invocation += 1;
        info.invocation_id = id;
        info.run_id = run_id;
        let ev = InvocationStart { start_ns: t_ns, info: info.clone(), pre: pre.clone() };
        self.write(ChannelKind::InvocationStart, "", t_ns, &ev)?;
        self.open.insert(id, Open { start_ns: t_ns, info, pre });
        Ok(id)
    }

    /// Ends an invocation with its outcome and post-condition results.
    pub fn end_invocation(
        &mut self,
        t_ns: u64,
        id: u64,
        outcome: Outcome,
        failure_mode: Option<String>,
        detected: Option<bool>,
        post: Vec<ConditionResult>,
    ) -> Result<(), RecorderError> {
        if self.open.values().any(|o| o.info.parent_id == Some(id)) {
            return Err(RecorderError::Misuse(format!("invocation {id} still has open children")));
        }
        let open =
            self.open.remove(&id).ok_or_else(|| RecorderError::Misuse(format!("invocation {id} is not open")))?;
        if t_ns < open.start_ns {
            return Err(RecorderError::Misuse(format!(
                "invocation {id} ends at {t_ns} before it started at {}",
                open.start_ns
            )));
        }
        let ev = InvocationEnd {
            start_ns: open.start_ns,
            end_ns: t_ns,
            duration_ns: t_ns - open.start_ns,
            info: open.info,
            outcome,
            failure_mode,
            detected,
            pre: open.pre,
            post,
        };
        self.write(ChannelKind::InvocationEnd, "", t_ns, &ev)?;
        if self.opts.flush_on_invocation_end {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes joint states of `robot`.
    pub fn joint_states(&mut self, t_ns: u64, robot: &str, msg: &log::JointStates) -> Result<(), RecorderError> {
        self.write(ChannelKind::JointStates, robot, t_ns, msg)
    }

    /// Writes a wrench sample of `robot`.
    pub fn wrench(&mut self, t_ns: u64, robot: &str, msg: &log::Wrench) -> Result<(), RecorderError> {
        self.write(ChannelKind::Wrench, robot, t_ns, msg)
    }

    /// Writes a controller command to `robot`.
    pub fn command(&mut self, t_ns: u64, robot: &str, msg: &log::JointCommand) -> Result<(), RecorderError> {
        self.write(ChannelKind::Command, robot, t_ns, msg)
    }

    /// Writes a perception output of `robot`'s sensors.
    pub fn perception(&mut self, t_ns: u64, robot: &str, msg: &log::Perception) -> Result<(), RecorderError> {
        self.write(ChannelKind::Perception, robot, t_ns, msg)
    }

    /// Writes one frame of `camera`.
    pub fn image(&mut self, t_ns: u64, camera: &str, msg: &log::CompressedImage) -> Result<(), RecorderError> {
        self.write(ChannelKind::Image, camera, t_ns, msg)
    }

    /// Writes `camera`'s intrinsics and its pose in the plate frame.
    pub fn camera(
        &mut self,
        t_ns: u64,
        camera: &str,
        calibration: &log::CameraCalibration,
        pose: &log::FrameTransform,
    ) -> Result<(), RecorderError> {
        self.camera_calibration(t_ns, camera, calibration)?;
        self.write(ChannelKind::CameraPose, camera, t_ns, pose)
    }

    /// Writes `camera`'s intrinsics (a camera that moves has no fixed pose).
    pub fn camera_calibration(
        &mut self,
        t_ns: u64,
        camera: &str,
        calibration: &log::CameraCalibration,
    ) -> Result<(), RecorderError> {
        self.write(ChannelKind::CameraCalibration, camera, t_ns, calibration)
    }

    /// Writes a log line.
    pub fn log(&mut self, t_ns: u64, level: log::LogLevel, name: &str, message: &str) -> Result<(), RecorderError> {
        let msg = log::Log {
            timestamp: Timestamp::from_ns(t_ns),
            level,
            message: message.to_string(),
            name: name.to_string(),
            file: String::new(),
            line: 0,
        };
        self.write(ChannelKind::Log, "", t_ns, &msg)
    }

    /// Aborts every open invocation (innermost first), writes the run end event and metadata,
    /// and finishes the file (summary, indexes, footer).
    pub fn end_run(&mut self, t_ns: u64, end: &RunEnd) -> Result<(), RecorderError> {
        let run_id = self.run_id.clone().ok_or_else(|| RecorderError::Misuse("begin_run must come first".into()))?;
        while let Some(&id) =
            self.open.keys().rev().find(|id| !self.open.values().any(|o| o.info.parent_id == Some(**id)))
        {
            self.end_invocation(t_ns, id, Outcome::Aborted, Some("run_ended".into()), None, vec![])?;
        }
        let ev = RunEvent {
            event: RunEventKind::End,
            run_id: run_id.clone(),
            time_ns: t_ns,
            outcome: Some(end.outcome),
            survival_length: Some(end.survival_length),
            steps_total: Some(end.steps_total),
            reason: Some(end.reason.clone()),
            metadata: BTreeMap::new(),
        };
        self.write(ChannelKind::Run, "", t_ns, &ev)?;
        let mut md = BTreeMap::new();
        md.insert("run_id".to_string(), run_id);
        md.insert("end_time_ns".into(), t_ns.to_string());
        md.insert("outcome".into(), end.outcome.as_str().to_string());
        md.insert("survival_length".into(), end.survival_length.to_string());
        md.insert("steps_total".into(), end.steps_total.to_string());
        md.insert("reason".into(), end.reason.clone());
        self.writer.write_metadata(&Metadata { name: log::RUN_END_METADATA.to_string(), metadata: md })?;
        self.ended = true;
        self.writer.finish()?;
        self.sync_file()
    }

    /// Finishes the file and returns the underlying writer (after `end_run`).
    pub fn into_inner(mut self) -> Result<W, RecorderError> {
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}
