//! One MCAP file → rows of every table, streaming, with damage classified.

use crate::rows::{Rows, Val};
use deltalake::arrow::array::{AsArray, Int64Array, RecordBatch};
use deltalake::arrow::datatypes::Int64Type;
use deltalake::arrow::error::ArrowError;
use schema::log::context as key;
use schema::log::{
    self, ChannelKind, CompressedImage, InvocationEnd, JointCommand, JointStates, JointStatesRef, Log, Perception,
    RunEvent, RunEventKind, Wrench,
};
use schema::logread::{read_declarations, read_log_with, ChannelInfo, LogItem};
use schema::tables;
use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek};
use std::sync::Arc;

mod ros;
use schema::cellmap::CellMap;

/// How a file ended up.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Read to the end.
    Complete,
    /// Cut off: what it held up to `at` is ingested.
    Truncated {
        /// Offset just past the last whole record.
        at: u64,
    },
    /// Damaged or not MCAP: rejected.
    Corrupt {
        /// Byte offset of the first problem.
        at: u64,
        /// What is wrong.
        message: String,
    },
}

impl Verdict {
    /// A reader's report as a verdict: its first problem, else whether it was cut off.
    fn of(problem: Option<(u64, &String)>, truncated: bool, valid_until: u64) -> Verdict {
        match problem {
            Some((at, message)) => Verdict::Corrupt { at, message: message.clone() },
            None if truncated => Verdict::Truncated { at: valid_until },
            None => Verdict::Complete,
        }
    }
}

/// All rows of one file, by table name.
pub struct Decoded {
    /// Rows per table (registry excluded).
    pub rows: BTreeMap<&'static str, Rows>,
    /// Damage classification.
    pub verdict: Verdict,
    /// Run id from the metadata.
    pub run_id: Option<String>,
    /// Payloads that did not parse as their schema's type and were kept in `messages`.
    pub malformed: Vec<String>,
    /// Rows per table.
    pub counts: BTreeMap<&'static str, usize>,
}

fn date_of(ns: u64) -> String {
    // days since the epoch → civil date (Howard Hinnant's algorithm)
    let z = (ns / 86_400_000_000_000) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    format!("{:04}-{:02}-{:02}", if m <= 2 { y + 1 } else { y }, m, d)
}

/// Parses one JSON payload as its channel's type. sonic-rs (SIMD) instead of serde_json: the signal
/// payloads are most of a log's bytes and this parse was a fifth of ingest's CPU; sonic-rs takes
/// ~5% less CPU over the whole ingest. It rounds floats exactly, as serde_json's `float_roundtrip`
/// does, except that sonic-number 0.1 reads `-0.0` as `0.0`: a payload holding a negative-zero
/// literal goes through serde_json instead (tested below).
pub fn parse_payload<'a, T: serde::Deserialize<'a>>(data: &'a [u8]) -> Result<T, PayloadError> {
    if has_negative_zero(data) {
        Ok(serde_json::from_slice(data)?)
    } else {
        Ok(sonic_rs::from_slice(data)?)
    }
}

/// A JSON payload that does not parse as its channel's type, from whichever parser read it.
#[derive(Debug, thiserror::Error)]
pub enum PayloadError {
    /// Read by serde_json (payloads holding a negative zero).
    #[error(transparent)]
    Serde(#[from] serde_json::Error),
    /// Read by sonic-rs (every other payload).
    #[error(transparent)]
    Sonic(#[from] sonic_rs::Error),
}

/// Whether `data` may hold a JSON number that is a negative zero (`-0`, `-0.000`, `-0e5`, …).
/// Conservative: a `-0` inside a string also counts, which only costs the slower parser.
fn has_negative_zero(data: &[u8]) -> bool {
    memchr::memchr_iter(b'-', data).any(|i| {
        let mut j = i + 1;
        if data.get(j) != Some(&b'0') {
            return false;
        }
        j += 1;
        if data.get(j) == Some(&b'.') {
            j += 1;
            while data.get(j) == Some(&b'0') {
                j += 1;
            }
        }
        !matches!(data.get(j), Some(b'1'..=b'9'))
    })
}

/// What [`decode`] needs besides the bytes.
pub struct DecodeOptions<'a> {
    /// The file's path (in errors and the `runs` row).
    pub path: &'a str,
    /// The file's sha256.
    pub sha256: &'a str,
    /// Rows a table's builder holds before `flush` is called.
    pub max_rows: usize,
    /// Where ROS topics go.
    pub cell: &'a CellMap,
    /// Skill events from a sidecar file (ROS recordings made without `/skillbase/*` topics).
    pub sidecar: Vec<SidecarEvent>,
}

/// Decodes `src` (a file's bytes, seekable: an MCAP file or a ROS 1 bag) into rows; `flush` is
/// called with the tables whose builders grew past `max_rows`. Flushed rows are final, except
/// `invocations` (linked to their successors at the file's end).
///
/// A ROS recording that may carry skill events (`/skillbase/*` topics) is read twice: once for
/// its events, then for its signals, so each signal row gets its run id and invocation as it is
/// made.
pub fn decode<R: Read + Seek>(
    mut src: R,
    opts: DecodeOptions,
    flush: &mut dyn FnMut(&mut BTreeMap<&'static str, Rows>),
) -> Decoded {
    let mut head = [0u8; 13];
    let is_bag = src.read_exact(&mut head).is_ok() && rosmsg::bag::is_bag(&head);
    let _ = src.seek(std::io::SeekFrom::Start(0));
    let decl = (!is_bag).then(|| read_declarations(&mut src));
    let mut d = FileDecoder::new(&opts);
    if is_bag || !opts.sidecar.is_empty() {
        d.ros = Some(ros::RosFile::new(opts.path, opts.sha256));
    }
    for ev in &opts.sidecar {
        d.sidecar(ev);
    }
    let events_first = match &decl {
        None => rosmsg::bag::indexed_topics(&mut src).is_none_or(|t| t.iter().any(|t| ros::event_kind(t).is_some())),
        Some(decl) => decl.summary_channels().is_none_or(|c| c.iter().any(|c| ros::is_ros_event(c))),
    };
    if events_first {
        let _ = src.seek(std::io::SeekFrom::Start(0));
        d.read_events(&mut src, decl.clone());
        let _ = src.seek(std::io::SeekFrom::Start(0));
    }
    d.seal_lanes();
    let max_rows = opts.max_rows;
    let verdict = if is_bag {
        let report = rosmsg::bag::read_bag(std::io::BufReader::with_capacity(1 << 20, src), |item| {
            let rosmsg::bag::BagItem::Message { conn, time_ns, data } = item;
            if events_first && ros::event_kind(&conn.topic).is_some() {
                return;
            }
            let channel = d.bag_channel(conn);
            d.message(&channel, time_ns, time_ns, 0, data);
            if d.rows.values().any(|r| r.len >= max_rows) {
                flush(&mut d.rows);
            }
        });
        Verdict::of(report.problems.first().map(|p| (p.offset, &p.message)), report.truncated, report.valid_until)
    } else {
        let decl = decl.unwrap_or_default();
        let report = read_log_with(std::io::BufReader::with_capacity(1 << 20, src), decl, |item| match item {
            LogItem::Metadata { name, map } if name == log::RUN_METADATA => {
                d.run_md = map.clone();
                d.run_cache = None;
            }
            LogItem::Metadata { .. } | LogItem::Attachment { .. } => {}
            LogItem::Message { channel, .. } if events_first && ros::is_ros_event(channel) => {}
            LogItem::Message { channel, log_time, publish_time, sequence, data } => {
                d.message(channel, log_time, publish_time, sequence, data);
                if d.rows.values().any(|r| r.len >= max_rows) {
                    flush(&mut d.rows);
                }
            }
        });
        Verdict::of(report.problems.first().map(|p| (p.offset, &p.message)), report.truncated, report.valid_until)
    };
    d.finish_ros();
    d.run_row(&verdict);
    Decoded { verdict, run_id: d.run_md.get("run_id").cloned(), rows: d.rows, malformed: d.malformed, counts: d.counts }
}

/// One line of a sidecar file: a skill event as it would have been published on its topic.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct SidecarEvent {
    /// `/skillbase/run`, `/skillbase/invocation/start` or `/skillbase/invocation/end`.
    pub topic: String,
    /// When it was (or would have been) received, ns since the epoch.
    pub time_ns: u64,
    /// The event (log format v1 JSON).
    pub data: serde_json::Value,
}

/// What [`decode`] knows while it reads one file.
struct FileDecoder<'p> {
    path: &'p str,
    sha256: &'p str,
    cell: &'p CellMap,
    rows: BTreeMap<&'static str, Rows>,
    counts: BTreeMap<&'static str, usize>,
    run_md: BTreeMap<String, String>,
    run_end: Option<RunEvent>,
    malformed: Vec<String>,
    first_ns: Option<u64>,
    /// The run id and partition date, per file rather than per message (until the run metadata
    /// changes).
    run_cache: Option<(Option<String>, String)>,
    /// Each channel's robot.
    robot_of: HashMap<u16, String>,
    /// A joint-states row's position, velocity and effort lists, reused from message to message.
    scratch: (Vec<f64>, Vec<f64>, Vec<f64>),
    /// Set once the file shows a ROS channel: decode plans, routes, the file-derived run id.
    ros: Option<ros::RosFile>,
    /// Channels made up for a bag's connections.
    bag_channels: HashMap<u32, Arc<ChannelInfo>>,
    /// Each robot's atomic invocations: what ROS signal rows are assigned to.
    lanes: BTreeMap<String, ros::Lane>,
}

/// The row keys every signal row of one message shares.
struct Keys<'a> {
    rid: &'a str,
    robot: &'a str,
    ns: i64,
    sha256: &'a str,
    date: &'a str,
}

impl<'p> FileDecoder<'p> {
    fn new(opts: &DecodeOptions<'p>) -> Self {
        FileDecoder {
            path: opts.path,
            sha256: opts.sha256,
            cell: opts.cell,
            rows: tables::TABLES
                .iter()
                .filter(|t| t.name != tables::FILES.name)
                .map(|t| (t.name, Rows::new(t)))
                .collect(),
            counts: BTreeMap::new(),
            run_md: BTreeMap::new(),
            run_end: None,
            malformed: vec![],
            first_ns: None,
            run_cache: None,
            robot_of: HashMap::new(),
            scratch: Default::default(),
            ros: None,
            bag_channels: HashMap::new(),
            lanes: BTreeMap::new(),
        }
    }

    /// A bag connection as the channel [`FileDecoder::message`] reads (made once per connection).
    fn bag_channel(&mut self, conn: &rosmsg::bag::Connection) -> Arc<ChannelInfo> {
        self.bag_channels
            .entry(conn.id)
            .or_insert_with(|| {
                let mut metadata = BTreeMap::from([("md5sum".to_string(), conn.md5sum.clone())]);
                if let Some(c) = &conn.callerid {
                    metadata.insert("callerid".into(), c.clone());
                }
                metadata.insert("latching".into(), if conn.latching { "1" } else { "0" }.into());
                Arc::new(ChannelInfo {
                    id: u16::try_from(conn.id).unwrap_or(u16::MAX),
                    topic: conn.topic.clone(),
                    schema_name: conn.msg_type.clone(),
                    schema_encoding: rosmsg::grammar::Dialect::ROS1_SCHEMA_ENCODING.into(),
                    schema_data: conn.definition.clone().into_bytes(),
                    message_encoding: rosmsg::Encoding::ROS1_MESSAGE_ENCODING.into(),
                    metadata,
                    kind: None,
                })
            })
            .clone()
    }

    /// A sidecar event, read as if it were a message on its topic.
    fn sidecar(&mut self, ev: &SidecarEvent) {
        let Some(kind) = ros::event_kind(&ev.topic) else {
            self.malformed
                .push(format!("{}: sidecar event on {:?}, which is not a skill-event topic", self.path, ev.topic));
            return;
        };
        let channel = ChannelInfo {
            id: u16::MAX,
            topic: ev.topic.clone(),
            schema_name: log::channel(kind).schema_name.into(),
            schema_encoding: log::SCHEMA_ENCODING.into(),
            schema_data: vec![],
            message_encoding: log::MESSAGE_ENCODING.into(),
            metadata: BTreeMap::new(),
            kind: Some(kind),
        };
        let data = ev.data.to_string();
        self.message(&channel, ev.time_ns, ev.time_ns, 0, data.as_bytes());
    }

    /// Appends a row to table `t`.
    fn push(
        rows: &mut BTreeMap<&'static str, Rows>,
        counts: &mut BTreeMap<&'static str, usize>,
        t: &'static tables::Table,
        vals: &[Val],
    ) {
        rows.entry(t.name).or_insert_with(|| Rows::new(t)).push(vals);
        *counts.entry(t.name).or_default() += 1;
    }

    /// Parses a payload as `T`; a payload that does not parse is counted as malformed.
    fn parse<'a, T: serde::Deserialize<'a>>(
        &mut self,
        channel: &ChannelInfo,
        log_time: u64,
        data: &'a [u8],
    ) -> Option<T> {
        match parse_payload::<T>(data) {
            Ok(v) => Some(v),
            Err(e) => {
                self.malformed.push(format!("{}: {} at {log_time} ns: {e}", self.path, channel.topic));
                None
            }
        }
    }

    /// One message: into its table, or kept raw in `messages` (foreign channels, messages before
    /// the run metadata, payloads that do not parse).
    fn message(&mut self, channel: &ChannelInfo, log_time: u64, publish_time: u64, sequence: u32, data: &[u8]) {
        let first = *self.first_ns.get_or_insert(log_time);
        let encoding = rosmsg::Encoding::of_mcap(&channel.message_encoding);
        if encoding.is_some() && self.ros.is_none() {
            self.ros = Some(ros::RosFile::new(self.path, self.sha256));
            self.run_cache = None;
        }
        // taken out of `self` for the message (moves, no copies) so that rows can borrow them
        let (run_id, date) = self.run_cache.take().unwrap_or_else(|| {
            let start = self.metadata_start_ns().unwrap_or(first);
            let rid =
                self.run_md.get("run_id").cloned().or_else(|| self.ros.as_ref().map(|r| r.derived_run_id.clone()));
            (rid, date_of(start))
        });
        let mut robot_of = std::mem::take(&mut self.robot_of);
        let robot: &str = robot_of
            .entry(channel.id)
            .or_insert_with(|| channel.kind.and_then(|k| log::robot_of_topic(k, &channel.topic)).unwrap_or_default());
        let md_before = self.run_md.len();
        let (parsed, decoded) = match (channel.kind, &run_id, encoding) {
            (_, Some(rid), Some(enc)) => {
                let k = Keys { rid, robot: "", ns: log_time as i64, sha256: self.sha256, date: &date };
                match self.ros_message(enc, channel, log_time, data, &k) {
                    ros::Outcome::Row => (true, None),
                    ros::Outcome::Raw(json) => (false, json),
                }
            }
            (Some(kind), Some(rid), None) => {
                let k = Keys { rid, robot, ns: log_time as i64, sha256: self.sha256, date: &date };
                (self.typed(kind, channel, log_time, data, &k), None)
            }
            _ => (false, None),
        };
        if !parsed {
            let raw = RawMessage { channel, log_time, publish_time, sequence, data, decoded };
            Self::push(&mut self.rows, &mut self.counts, &tables::MESSAGES, &raw.row(run_id.as_deref(), self.sha256));
        }
        self.robot_of = robot_of;
        // a run start event that filled the run metadata changes the run id and date
        if self.run_md.len() == md_before {
            self.run_cache = Some((run_id, date));
        }
    }

    /// A skillbase channel's message into its table; false when its payload did not parse.
    fn typed(&mut self, kind: ChannelKind, channel: &ChannelInfo, log_time: u64, data: &[u8], k: &Keys) -> bool {
        macro_rules! parsed {
            ($t:ty) => {
                self.parse::<$t>(channel, log_time, data)
            };
        }
        match kind {
            ChannelKind::InvocationEnd => match parsed!(InvocationEnd) {
                Some(ev) => {
                    self.invocation(&ev, k);
                    true
                }
                None => false,
            },
            // the end event repeats everything; a start without an end is an invocation that
            // never finished (cut off) and is not a row
            ChannelKind::InvocationStart => true,
            ChannelKind::Run => match parsed!(RunEvent) {
                Some(ev) => {
                    match ev.event {
                        RunEventKind::End => self.run_end = Some(ev),
                        // a ROS executor's start event is the run metadata (skillbase's own
                        // logs have a metadata record before it)
                        RunEventKind::Start if !self.run_md.contains_key("run_id") => {
                            self.run_md = ev.metadata.clone();
                            self.run_md.insert("run_id".into(), ev.run_id.clone());
                            self.run_md.insert("start_time_ns".into(), ev.time_ns.to_string());
                        }
                        RunEventKind::Start => {}
                    }
                    true
                }
                None => false,
            },
            ChannelKind::JointStates => self.joint_states(channel, log_time, data, k),
            ChannelKind::Wrench => parsed!(Wrench)
                .map(|m| Self::push(&mut self.rows, &mut self.counts, &tables::WRENCHES, &wrench_row(&m, k)))
                .is_some(),
            ChannelKind::Command => parsed!(JointCommand)
                .map(|m| Self::push(&mut self.rows, &mut self.counts, &tables::COMMANDS, &command_row(&m, k)))
                .is_some(),
            ChannelKind::Perception => parsed!(Perception)
                .map(|m| Self::push(&mut self.rows, &mut self.counts, &tables::PERCEPTION, &perception_row(&m, k)))
                .is_some(),
            ChannelKind::Log => parsed!(Log)
                .map(|m| Self::push(&mut self.rows, &mut self.counts, &tables::LOGS, &log_row(&m, k)))
                .is_some(),
            ChannelKind::Image => parsed!(CompressedImage)
                .map(|m| Self::push(&mut self.rows, &mut self.counts, &tables::IMAGES, &image_row(&m, k)))
                .is_some(),
            // once per run: kept whole in `messages`
            ChannelKind::CameraCalibration | ChannelKind::CameraPose => false,
        }
    }

    /// An ended invocation: its `invocations` row and its `conditions` rows.
    fn invocation(&mut self, ev: &InvocationEnd, k: &Keys) {
        let i = &ev.info;
        if matches!(i.kind, log::InvocationKind::Atomic) {
            for r in &i.robots {
                let iv = (ev.start_ns as i64, ev.end_ns as i64, i.invocation_id as i64);
                self.lanes.entry(r.clone()).or_default().push(iv);
            }
        }
        let ctx = |name: &str| i.context.get(name);
        let (rid, sha256, date) = (Some(k.rid), Some(k.sha256), Some(k.date));
        Self::push(
            &mut self.rows,
            &mut self.counts,
            &tables::INVOCATIONS,
            &[
                Val::Str(rid),
                Val::Int(Some(i.invocation_id as i64)),
                Val::Int(i.parent_id.map(|p| p as i64)),
                // linked once the file's invocations are all known
                Val::Int(None),
                Val::Int(i.step_index.map(i64::from)),
                Val::Str(Some(match i.kind {
                    log::InvocationKind::Atomic => "atomic",
                    log::InvocationKind::Meta => "meta",
                })),
                Val::Str(Some(&i.skill)),
                Val::Str(Some(&i.verb)),
                Val::Str(i.meta_skill.as_deref()),
                Val::Str(Some(i.robots.first().map(String::as_str).unwrap_or(""))),
                Val::Strs(i.robots.clone()),
                Val::Str(i.object.as_deref()),
                Val::Str(i.brick.as_deref()),
                Val::Str(i.policy.as_deref()),
                Val::String(Some(serde_json::Value::Object(i.params.clone()).to_string())),
                Val::Int(Some(ev.start_ns as i64)),
                Val::Int(Some(ev.end_ns as i64)),
                Val::F64(Some(ev.duration_ns as f64 / 1e9)),
                Val::Str(Some(ev.outcome.as_str())),
                Val::Str(ev.failure_mode.as_deref()),
                Val::Bool(ev.detected),
                Val::F64(i.predicted_p_fail),
                Val::Int(ctx(key::LAYER).and_then(|v| v.as_i64())),
                Val::Bool(ctx(key::SUPPORTED).and_then(|v| v.as_bool())),
                Val::Int(ctx(key::BRICK_USES).and_then(|v| v.as_i64())),
                Val::Int(ctx(key::ATTEMPT).and_then(|v| v.as_i64())),
                Val::Bool(ctx(key::CLUTTERED).and_then(|v| v.as_bool())),
                Val::String(Some(serde_json::Value::Object(i.context.clone()).to_string())),
                Val::Str(sha256),
                Val::Str(date),
            ],
        );
        for (phase, list) in [("pre", &ev.pre), ("post", &ev.post)] {
            for c in list {
                let pred = c.name.trim_start_matches('!').split('(').next().unwrap_or("").to_string();
                Self::push(
                    &mut self.rows,
                    &mut self.counts,
                    &tables::CONDITIONS,
                    &[
                        Val::Str(rid),
                        Val::Int(Some(i.invocation_id as i64)),
                        Val::Str(Some(phase)),
                        Val::Str(Some(&c.name)),
                        Val::String(Some(pred)),
                        Val::Bool(Some(c.passed)),
                        Val::F64(c.value),
                        Val::Str(sha256),
                        Val::Str(date),
                    ],
                );
            }
        }
    }

    /// A joint-states message. Names are borrowed from the payload instead of a string allocated
    /// per joint (~3% less ingest CPU on the bench logs); a name with escapes cannot borrow and
    /// goes through the owned type, whose error is the one reported.
    fn joint_states(&mut self, channel: &ChannelInfo, log_time: u64, data: &[u8], k: &Keys) -> bool {
        let (mut p, mut v, mut e) = std::mem::take(&mut self.scratch);
        let owned_names: Vec<String>;
        let (mut names, mut invocation_id, mut ok) = (Vec::new(), None, true);
        match parse_payload::<JointStatesRef>(data) {
            Ok(m) => {
                names.reserve(m.joints.len());
                for j in &m.joints {
                    p.push(j.position);
                    v.push(j.velocity);
                    e.push(j.effort);
                    names.push(j.name);
                }
                invocation_id = m.invocation_id;
            }
            Err(_) => match self.parse::<JointStates>(channel, log_time, data) {
                Some(m) => {
                    for j in &m.joints {
                        p.push(j.position);
                        v.push(j.velocity);
                        e.push(j.effort);
                    }
                    owned_names = m.joints.into_iter().map(|j| j.name).collect();
                    names.extend(owned_names.iter().map(String::as_str));
                    invocation_id = m.invocation_id;
                }
                None => ok = false,
            },
        }
        if ok {
            Self::push(
                &mut self.rows,
                &mut self.counts,
                &tables::JOINT_STATES,
                &[
                    Val::Str(Some(k.rid)),
                    Val::Str(Some(k.robot)),
                    Val::Int(invocation_id.map(|x| x as i64)),
                    Val::Int(Some(k.ns)),
                    Val::Int(None), // stamp_ns: skillbase payloads carry none
                    Val::StrRefs(&names),
                    Val::F64s(&p),
                    Val::F64s(&v),
                    Val::F64s(&e),
                    Val::Str(Some(k.sha256)),
                    Val::Str(Some(k.date)),
                ],
            );
        }
        p.clear();
        v.clear();
        e.clear();
        self.scratch = (p, v, e);
        ok
    }

    /// The run start the metadata gives, if it gives a number.
    fn metadata_start_ns(&self) -> Option<u64> {
        self.run_md.get("start_time_ns").and_then(|s| s.parse::<u64>().ok())
    }

    /// The file's `runs` row, from the run metadata and the run-end event.
    fn run_row(&mut self, verdict: &Verdict) {
        if !self.run_md.contains_key("run_id") {
            return;
        }
        // the run's partition is the one its rows went to: the first message's when the metadata
        // has no start time (it used to be 1970-01-01 for the run and the message date for the rest)
        let start = match self.metadata_start_ns() {
            Some(t) => t,
            None => {
                let first = self.first_ns.unwrap_or(0);
                let given = self.run_md.get("start_time_ns").map(String::as_str).unwrap_or("(none)");
                self.malformed.push(format!(
                    "{}: run metadata start_time_ns {given:?} is not a time in ns; the run starts at its first \
                     message ({first} ns)",
                    self.path
                ));
                first
            }
        };
        let md = &self.run_md;
        let Some(run_id) = md.get("run_id") else { return };
        let tags: BTreeMap<String, String> =
            md.get("tags").and_then(|t| serde_json::from_str(t).ok()).unwrap_or_default();
        let robots: Vec<String> = md
            .get("robots")
            .map(|r| r.split(',').filter(|s| !s.is_empty()).map(String::from).collect())
            .unwrap_or_default();
        let g = |k: &str| md.get(k).cloned().filter(|s| !s.is_empty());
        let end = self.run_end.as_ref();
        let row = [
            Val::Str(Some(run_id)),
            Val::String(g("design")),
            Val::Int(md.get("seed").and_then(|s| s.parse::<u64>().ok()).map(|s| s as i64)),
            Val::String(g("plan_id")),
            Val::String(g("skill_graph_hash")),
            Val::String(g("evaluator_version")),
            Val::String(g("software_version")),
            Val::String(tags.get("mode").cloned()),
            Val::Strs(robots),
            Val::String(g("tags")),
            Val::Int(Some(start as i64)),
            Val::TimeUs((start / 1000) as i64),
            Val::Int(end.map(|e| e.time_ns as i64)),
            Val::Str(end.and_then(|e| e.outcome).map(|o| o.as_str())),
            Val::Int(end.and_then(|e| e.survival_length).map(i64::from)),
            Val::Int(end.and_then(|e| e.steps_total).map(i64::from)),
            Val::String(end.and_then(|e| e.reason.clone())),
            Val::Str(Some(self.path)),
            Val::Str(Some(self.sha256)),
            Val::Bool(Some(matches!(verdict, Verdict::Truncated { .. }))),
            Val::String(Some(date_of(start))),
        ];
        Self::push(&mut self.rows, &mut self.counts, &tables::RUNS, &row);
    }
}

/// A message kept as it was recorded (the `messages` table).
struct RawMessage<'a> {
    channel: &'a ChannelInfo,
    log_time: u64,
    publish_time: u64,
    sequence: u32,
    data: &'a [u8],
    /// The decoded value as JSON (ROS messages).
    decoded: Option<String>,
}

impl RawMessage<'_> {
    fn row<'v>(&'v self, run_id: Option<&'v str>, sha256: &'v str) -> [Val<'v>; 15] {
        let c = self.channel;
        [
            Val::Str(run_id),
            Val::Str(Some(&c.topic)),
            Val::Str(Some(&c.schema_name)),
            Val::Str(Some(&c.schema_encoding)),
            Val::Str(Some(&c.message_encoding)),
            Val::Int(Some(i64::from(c.id))),
            Val::String(Some(serde_json::to_string(&c.metadata).unwrap_or_default())),
            Val::Bytes(&c.schema_data),
            Val::Int(Some(self.log_time as i64)),
            Val::Int(Some(self.publish_time as i64)),
            Val::Int(Some(i64::from(self.sequence))),
            Val::Bytes(self.data),
            Val::Str(self.decoded.as_deref()),
            Val::Str(Some(sha256)),
            Val::String(Some(date_of(self.log_time))),
        ]
    }
}

fn wrench_row<'a>(m: &Wrench, k: &Keys<'a>) -> [Val<'a>; 13] {
    [
        Val::Str(Some(k.rid)),
        Val::Str(Some(k.robot)),
        Val::Int(m.invocation_id.map(|x| x as i64)),
        Val::Int(Some(k.ns)),
        Val::Int(None), // stamp_ns: skillbase payloads carry none
        Val::F64(Some(m.force.x)),
        Val::F64(Some(m.force.y)),
        Val::F64(Some(m.force.z)),
        Val::F64(Some(m.torque.x)),
        Val::F64(Some(m.torque.y)),
        Val::F64(Some(m.torque.z)),
        Val::Str(Some(k.sha256)),
        Val::Str(Some(k.date)),
    ]
}

fn command_row<'a>(m: &'a JointCommand, k: &Keys<'a>) -> [Val<'a>; 9] {
    [
        Val::Str(Some(k.rid)),
        Val::Str(Some(k.robot)),
        Val::Int(m.invocation_id.map(|x| x as i64)),
        Val::Int(Some(k.ns)),
        Val::Int(None), // stamp_ns: skillbase payloads carry none
        Val::Str(Some(&m.mode)),
        Val::F64s(&m.positions),
        Val::Str(Some(k.sha256)),
        Val::Str(Some(k.date)),
    ]
}

fn perception_row<'a>(m: &'a Perception, k: &Keys<'a>) -> [Val<'a>; 14] {
    [
        Val::Str(Some(k.rid)),
        Val::Str(Some(k.robot)),
        Val::Int(m.invocation_id.map(|x| x as i64)),
        Val::Int(Some(k.ns)),
        Val::Int(None), // stamp_ns: skillbase payloads carry none
        Val::Str(Some(&m.sensor)),
        Val::Str(Some(&m.kind)),
        Val::F64(m.offset.map(|o| o.x)),
        Val::F64(m.offset.map(|o| o.y)),
        Val::F64(m.offset.map(|o| o.z)),
        Val::F64(m.score),
        Val::Bool(m.label),
        Val::Str(Some(k.sha256)),
        Val::Str(Some(k.date)),
    ]
}

/// A skillbase frame's `images` row (`k.robot` holds the camera: the topic's name slot).
fn image_row<'a>(m: &'a CompressedImage, k: &Keys<'a>) -> [Val<'a>; 11] {
    let (w, h) = schema::image::dimensions(&m.data).map_or((None, None), |(w, h)| (Some(w), Some(h)));
    [
        Val::Str(Some(k.rid)),
        Val::Str(Some(k.robot)),
        Val::Int(m.invocation_id.map(|x| x as i64)),
        Val::Int(Some(k.ns)),
        Val::Int(Some(m.timestamp.to_ns() as i64)),
        Val::Str(Some(&m.format)),
        Val::Int(w.map(i64::from)),
        Val::Int(h.map(i64::from)),
        Val::Bytes(&m.data),
        Val::Str(Some(k.sha256)),
        Val::Str(Some(k.date)),
    ]
}

fn log_row<'a>(m: &'a Log, k: &Keys<'a>) -> [Val<'a>; 7] {
    [
        Val::Str(Some(k.rid)),
        Val::Int(Some(k.ns)),
        Val::Int(Some(i64::from(u8::from(m.level)))),
        Val::Str(Some(&m.name)),
        Val::Str(Some(&m.message)),
        Val::Str(Some(k.sha256)),
        Val::Str(Some(k.date)),
    ]
}

/// Fills `invocations.next_invocation_id` across one file's invocation batches: within a lane (a
/// robot's atomic invocations, or the run's meta invocations) ordered by start time and id, each
/// row points at the one after it; the last of a lane gets null. A file is one run, so this is
/// the whole run's pairing, done once at ingest instead of a window over every run at query time.
pub fn link_successors(batches: &mut [(&'static str, RecordBatch)]) -> Result<(), ArrowError> {
    let col = |b: &RecordBatch, name: &str| b.column(b.schema().index_of(name).expect("invocations column")).clone();
    let mut keys: Vec<(bool, String, i64, i64, usize, usize)> = vec![];
    for (k, (t, b)) in batches.iter().enumerate() {
        if *t != "invocations" {
            continue;
        }
        let (kind, robot, start, id) = (col(b, "kind"), col(b, "robot"), col(b, "start_ns"), col(b, "invocation_id"));
        let kind = kind.as_string::<i32>();
        let robot = robot.as_string::<i32>();
        let start = start.as_primitive::<Int64Type>();
        let id = id.as_primitive::<Int64Type>();
        for r in 0..b.num_rows() {
            let meta = kind.value(r) == "meta";
            let lane = if meta { String::new() } else { robot.value(r).to_string() };
            keys.push((meta, lane, start.value(r), id.value(r), k, r));
        }
    }
    keys.sort_unstable();
    let mut next: BTreeMap<usize, Vec<Option<i64>>> = BTreeMap::new();
    for (j, key) in keys.iter().enumerate() {
        let succ = keys.get(j + 1).filter(|n| n.0 == key.0 && n.1 == key.1).map(|n| n.3);
        let n = batches[key.4].1.num_rows();
        next.entry(key.4).or_insert_with(|| vec![None; n])[key.5] = succ;
    }
    for (k, ids) in next {
        let b = &batches[k].1;
        let at = b.schema().index_of("next_invocation_id")?;
        let mut cols = b.columns().to_vec();
        cols[at] = Arc::new(Int64Array::from(ids));
        batches[k].1 = RecordBatch::try_new(b.schema(), cols)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{has_negative_zero, parse_payload};
    use rand::{Rng, SeedableRng};
    use schema::log::{JointState, JointStates, Timestamp, Vector3, Wrench};

    #[test]
    fn payload_floats_parse_bit_exact_like_serde_json_float_roundtrip() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut floats: Vec<f64> =
            vec![0.0, -0.0, f64::MIN_POSITIVE, -5e-324, 5e-324, f64::MAX, -f64::MAX, 0.1, 1.0 / 3.0, -0.05];
        while floats.len() < 60_000 {
            let bits: u64 = rng.random();
            let x = if floats.len().is_multiple_of(2) {
                f64::from_bits(bits) // any exponent, subnormals included
            } else {
                (bits >> 11) as f64 / (1u64 << 53) as f64 * 6.4 - 3.2 // joint-angle range
            };
            if x.is_finite() {
                floats.push(x);
            }
            if floats.len().is_multiple_of(997) {
                floats.push(-0.0);
            }
        }
        for c in floats.chunks(18) {
            let msg = JointStates {
                timestamp: Timestamp { sec: 1_767_236_400, nsec: 5 },
                joints: c
                    .chunks(3)
                    .enumerate()
                    .map(|(i, j)| JointState {
                        name: format!("joint_{i}"),
                        position: j[0],
                        velocity: *j.get(1).unwrap_or(&0.0),
                        effort: *j.get(2).unwrap_or(&0.0),
                    })
                    .collect(),
                invocation_id: Some(3),
            };
            // what the recorder writes
            let json = serde_json::to_vec(&msg).unwrap();
            let ours: JointStates = parse_payload(&json).unwrap();
            let reference: JointStates = serde_json::from_slice(&json).unwrap();
            let bits = |m: &JointStates| -> Vec<u64> {
                m.joints.iter().flat_map(|j| [j.position, j.velocity, j.effort]).map(f64::to_bits).collect()
            };
            assert_eq!(bits(&ours), bits(&msg), "read back differently: {}", String::from_utf8_lossy(&json));
            assert_eq!(bits(&ours), bits(&reference), "differs from serde_json: {}", String::from_utf8_lossy(&json));
            assert_eq!(ours, reference);
        }
    }

    #[test]
    fn negative_zero_literals_are_recognised() {
        for z in ["-0", "-0.0", "-0.000", "-0e3", "-0.0E-2", "-0]", "-0}"] {
            assert!(has_negative_zero(format!(r#"{{"x":{z}}}"#).as_bytes()), "{z}");
        }
        for n in ["-0.5", "-0.0001", "-01", "-1.0", "0.0", "-10", "3e-05"] {
            assert!(!has_negative_zero(format!(r#"{{"x":{n}}}"#).as_bytes()), "{n}");
        }
        // sonic-rs alone loses the sign; through parse_payload it is kept
        let v: Vector3 = parse_payload(br#"{"x":-0.0,"y":-0.5,"z":0.0}"#).unwrap();
        assert_eq!(v.x.to_bits(), (-0.0f64).to_bits());
        assert_eq!(v.y, -0.5);
    }

    #[test]
    fn payload_parse_errors_and_defaults_match_the_schema() {
        // a missing optional field defaults, a wrong type is an error
        let w: Wrench = parse_payload(
            br#"{"timestamp":{"sec":1,"nsec":2},"frame_id":"f","force":{"x":1,"y":2,"z":3},"torque":{"x":0,"y":0,"z":0}}"#,
        )
        .unwrap();
        assert_eq!(w.invocation_id, None);
        assert_eq!(w.force, Vector3 { x: 1.0, y: 2.0, z: 3.0 });
        let e = parse_payload::<Wrench>(br#"{"timestamp":{"sec":1,"nsec":2},"frame_id":7}"#).unwrap_err();
        assert!(e.to_string().contains("invalid type"), "{e}");
        assert!(parse_payload::<Wrench>(br#"{"timestamp":{"sec":1,"nsec":2},"frame_id":"f""#).is_err());
        assert!(parse_payload::<Wrench>(b"not json").is_err());
    }

    #[test]
    fn joint_names_borrow_from_the_payload_and_escaped_ones_are_read_owned() {
        use deltalake::arrow::array::{Array, AsArray};
        let mut w = mcap::WriteOptions::new().create(std::io::Cursor::new(Vec::new())).unwrap();
        let md = [("run_id", "r1"), ("start_time_ns", "1")].into_iter().map(|(k, v)| (k.into(), v.into())).collect();
        w.write_metadata(&mcap::records::Metadata { name: schema::log::RUN_METADATA.into(), metadata: md }).unwrap();
        let sid = w.add_schema("foxglove.JointStates", "jsonschema", b"{}").unwrap();
        let cid = w.add_channel(sid, "/robot/left_arm/joint_states", "json", &Default::default()).unwrap();
        let payloads: [&[u8]; 3] = [
            br#"{"timestamp":{"sec":1,"nsec":0},"joints":[{"name":"j1","position":0.5,"velocity":-1.0,"effort":2.0}],"invocation_id":4}"#,
            br#"{"timestamp":{"sec":1,"nsec":1},"joints":[{"name":"j\"1\u00e9","position":-0.0,"velocity":1.0,"effort":3.0},{"name":"j2","position":1.5,"velocity":0.0,"effort":0.0}]}"#,
            br#"{"timestamp":{"sec":1,"nsec":2},"joints":[{"name":7,"position":0.5,"velocity":0.0,"effort":0.0}]}"#,
        ];
        for (i, p) in payloads.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: cid,
                sequence: i as u32,
                log_time: 1 + i as u64,
                publish_time: 0,
            };
            w.write_to_known_channel(&header, p).unwrap();
        }
        w.finish().unwrap();
        let bytes = w.into_inner().into_inner();
        let cell = schema::cellmap::CellMap::default_cell();
        let opts =
            super::DecodeOptions { path: "t.mcap", sha256: "sha", max_rows: 1 << 20, cell: &cell, sidecar: vec![] };
        let mut d = super::decode(std::io::Cursor::new(bytes), opts, &mut |_| {});
        assert_eq!(d.malformed.len(), 1, "the payload with a numeric name: {:?}", d.malformed);
        assert!(d.malformed[0].contains("invalid type"), "{:?}", d.malformed);
        let b = d.rows.get_mut("joint_states").unwrap().finish().unwrap();
        assert_eq!(b.num_rows(), 2);
        let col = |n: &str| b.column(b.schema().index_of(n).unwrap()).clone();
        let names = col("names");
        let names = names.as_list::<i32>();
        let row = |r: usize| -> Vec<String> {
            let v = names.value(r);
            let v = v.as_string::<i32>();
            (0..v.len()).map(|i| v.value(i).to_string()).collect()
        };
        assert_eq!(row(0), ["j1"]);
        assert_eq!(row(1), ["j\"1\u{e9}", "j2"]);
        let pos = col("position");
        let pos = pos.as_list::<i32>().value(1);
        let pos = pos.as_primitive::<deltalake::arrow::datatypes::Float64Type>();
        assert_eq!((pos.value(0).to_bits(), pos.value(1)), ((-0.0f64).to_bits(), 1.5));
        let inv = col("invocation_id");
        let inv = inv.as_primitive::<deltalake::arrow::datatypes::Int64Type>();
        assert_eq!((inv.value(0), inv.is_null(1)), (4, true));
        assert_eq!(d.counts.get("messages"), Some(&1), "the malformed payload is kept raw");
    }

    #[test]
    fn civil_dates() {
        assert_eq!(super::date_of(0), "1970-01-01");
        assert_eq!(super::date_of(1_767_225_600_000_000_000), "2026-01-01");
        assert_eq!(super::date_of(951_782_400_000_000_000), "2000-02-29");
    }
}
