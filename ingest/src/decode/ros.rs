//! ROS recordings (ROS 1 bags, ROS 1 and ROS 2 MCAP): each channel's messages decoded by the
//! definition it carries and routed by the cell map; skill events from `/skillbase/*` topics.

use super::{FileDecoder, Keys};
use crate::rows::Val;
use rosmsg::grammar::Dialect;
use rosmsg::{Encoding, Plan, Value};
use schema::cellmap::SignalTable;
use schema::log::{self, ChannelKind};
use schema::logread::{read_log_with, ChannelInfo, Declarations, LogItem};
use schema::tables;
use std::collections::HashMap;
use std::io::Read;
use std::sync::Arc;

/// Messages bigger than this keep only their raw payload in `messages` (images, point clouds).
const JSON_MAX_BYTES: usize = 256 << 10;

/// Whether `c` is a ROS-encoded skill-event channel.
pub fn is_ros_event(c: &ChannelInfo) -> bool {
    event_kind(&c.topic).is_some() && Encoding::of_mcap(&c.message_encoding).is_some()
}

/// The skill-event kind a topic carries (`/skillbase/run`, `/skillbase/invocation/start|end`).
pub fn event_kind(topic: &str) -> Option<ChannelKind> {
    [ChannelKind::Run, ChannelKind::InvocationStart, ChannelKind::InvocationEnd]
        .into_iter()
        .find(|&k| log::channel(k).topic == topic)
}

/// What a ROS message became.
pub(super) enum Outcome {
    /// A row of its table.
    Row,
    /// Kept in `messages`, with its decoded JSON when it decoded.
    Raw(Option<String>),
}

/// Per-file ROS state.
pub(super) struct RosFile {
    /// The run id rows get until a run start event names the run: the file's stem and hash.
    pub derived_run_id: String,
    channels: HashMap<u16, Channel>,
}

/// One channel: its plan (or why it has none), its route and what it counted.
struct Channel {
    topic: String,
    plan: Result<Arc<Plan>, String>,
    route: Route,
    undecoded: u64,
}

/// Field paths of a route, resolved once per channel.
enum Route {
    Event(ChannelKind),
    Joints {
        robot: String,
        stamp: Option<Vec<usize>>,
        name: Vec<usize>,
        pos: Vec<usize>,
        vel: Vec<usize>,
        eff: Vec<usize>,
    },
    Wrench {
        robot: String,
        stamp: Option<Vec<usize>>,
        force: Vec<usize>,
        torque: Vec<usize>,
    },
    Command {
        robot: String,
        stamp: Option<Vec<usize>>,
        points: Vec<usize>,
        positions: usize,
    },
    Perception {
        robot: String,
        sensor: String,
        kind: String,
        scale: f64,
        data: Vec<usize>,
    },
    Log {
        ros1: bool,
        level: Vec<usize>,
        name: Vec<usize>,
        msg: Vec<usize>,
    },
    Image {
        camera: String,
        stamp: Option<Vec<usize>>,
        data: Vec<usize>,
        /// `CompressedImage.format`, or `Image`'s `encoding`, `width` and `height`.
        shape: ImageShape,
    },
    Messages,
}

/// Where an image message says what its bytes are.
enum ImageShape {
    Compressed { format: Vec<usize> },
    Raw { encoding: Vec<usize>, width: Vec<usize>, height: Vec<usize> },
}

impl RosFile {
    pub(super) fn new(path: &str, sha256: &str) -> RosFile {
        let name = std::path::Path::new(path).file_name().and_then(|n| n.to_str()).unwrap_or("ros");
        let stem = name.split('.').next().unwrap_or(name);
        RosFile { derived_run_id: format!("{stem}-{}", &sha256[..sha256.len().min(12)]), channels: HashMap::new() }
    }
}

impl Channel {
    fn new(c: &ChannelInfo, enc: Encoding, cell: &schema::cellmap::CellMap) -> Channel {
        let dialect = Dialect::of_mcap(&c.schema_encoding)
            .ok_or_else(|| format!("schema encoding {:?} is not decoded", c.schema_encoding));
        let text = std::str::from_utf8(&c.schema_data).map_err(|_| "schema text is not UTF-8".to_string());
        let plan = dialect
            .and_then(|d| Plan::from_text(&c.schema_name, text?, d, enc).map(Arc::new).map_err(|e| e.to_string()));
        let route = match &plan {
            Ok(p) => route(p, c, cell),
            Err(_) => Route::Messages,
        };
        Channel { topic: c.topic.clone(), plan, route, undecoded: 0 }
    }
}

/// The route of a channel whose plan is `p`.
fn route(p: &Plan, c: &ChannelInfo, cell: &schema::cellmap::CellMap) -> Route {
    if let Some(kind) = event_kind(&c.topic) {
        if p.type_name() == "std_msgs/String" {
            return Route::Event(kind);
        }
    }
    let Some(r) = cell.route(&c.topic, p.type_name()) else { return Route::Messages };
    let stamp = p.path(&["header", "stamp"]);
    let robot = r.robot;
    let built = match r.table {
        SignalTable::JointStates => (|| {
            Some(Route::Joints {
                robot,
                stamp,
                name: p.path(&["name"])?,
                pos: p.path(&["position"])?,
                vel: p.path(&["velocity"])?,
                eff: p.path(&["effort"])?,
            })
        })(),
        SignalTable::Wrenches => (|| {
            Some(Route::Wrench {
                robot,
                stamp,
                force: p.path(&["wrench", "force"])?,
                torque: p.path(&["wrench", "torque"])?,
            })
        })(),
        SignalTable::Commands => command_route(p, robot),
        SignalTable::Perception => p.path(&["data"]).map(|data| Route::Perception {
            robot,
            sensor: r.sensor.unwrap_or_default(),
            kind: r.kind.unwrap_or_else(|| "score".into()),
            scale: r.scale,
            data,
        }),
        SignalTable::Logs => (|| {
            Some(Route::Log {
                ros1: Dialect::of_mcap(&c.schema_encoding) == Some(Dialect::Ros1),
                level: p.path(&["level"])?,
                name: p.path(&["name"])?,
                msg: p.path(&["msg"])?,
            })
        })(),
        SignalTable::Images => image_route(p, r.sensor.unwrap_or_else(|| c.topic.clone())),
        SignalTable::Messages => None,
    };
    built.unwrap_or(Route::Messages)
}

/// A `CompressedImage` (`format`, `data`) or a raw `Image` (`encoding`, `width`, `height`, `data`).
fn image_route(p: &Plan, camera: String) -> Option<Route> {
    let shape = match p.path(&["format"]) {
        Some(format) => ImageShape::Compressed { format },
        None => ImageShape::Raw {
            encoding: p.path(&["encoding"])?,
            width: p.path(&["width"])?,
            height: p.path(&["height"])?,
        },
    };
    Some(Route::Image { camera, stamp: p.path(&["header", "stamp"]), data: p.path(&["data"])?, shape })
}

/// A `JointTrajectory`, at the root or as an action goal's `goal.trajectory`.
fn command_route(p: &Plan, robot: String) -> Option<Route> {
    let base: &[&str] = if p.path(&["points"]).is_some() { &[] } else { &["goal", "trajectory"] };
    let with = |tail: &[&str]| p.path(&[base, tail].concat());
    let points = with(&["points"])?;
    let mut s = 0;
    for &i in &points {
        s = match p.structs[s].fields[i].elem {
            rosmsg::Elem::Struct(n) => n,
            _ => return None,
        };
    }
    let positions = p.structs[s].fields.iter().position(|f| f.name == "positions")?;
    Some(Route::Command { robot, stamp: with(&["header", "stamp"]), points, positions })
}

/// ROS 1 log levels are bits (1, 2, 4, 8, 16), ROS 2 levels tens (10 … 50); the table's are 1 … 5.
fn log_level(ros1: bool, level: i64) -> i64 {
    if ros1 {
        match level {
            ..=1 => 1,
            2 | 3 => 2,
            4..=7 => 3,
            8..=15 => 4,
            _ => 5,
        }
    } else {
        (level / 10).clamp(1, 5)
    }
}

/// A skill event read ahead of the signals: its channel, log and publish time, sequence and
/// payload.
type Event = (Arc<ChannelInfo>, u64, u64, u32, Vec<u8>);

impl FileDecoder<'_> {
    /// Reads only the skill events of a ROS recording (a bag when `decl` is `None`), run events
    /// first, so that every signal row read after them gets its run id and invocation as it is
    /// made. Also notes the time of the file's first message. Problems are reported by the
    /// full read that follows.
    pub(super) fn read_events<R: Read>(&mut self, src: R, decl: Option<Declarations>) {
        let mut events: Vec<Event> = vec![];
        let mut first = None;
        let src = std::io::BufReader::with_capacity(1 << 20, src);
        match decl {
            None => {
                rosmsg::bag::read_bag(src, |item| {
                    let rosmsg::bag::BagItem::Message { conn, time_ns, data } = item;
                    first.get_or_insert(time_ns);
                    if event_kind(&conn.topic).is_some() {
                        events.push((self.bag_channel(conn), time_ns, time_ns, 0, data.to_vec()));
                    }
                });
            }
            Some(decl) => {
                read_log_with(src, decl, |item| {
                    if let LogItem::Message { channel, log_time, publish_time, sequence, data } = item {
                        first.get_or_insert(log_time);
                        if is_ros_event(channel) {
                            events.push((channel.clone(), log_time, publish_time, sequence, data.to_vec()));
                        }
                    }
                });
            }
        }
        if let Some(f) = first {
            self.first_ns.get_or_insert(f);
        }
        events.sort_by_key(|e| event_kind(&e.0.topic) != Some(ChannelKind::Run));
        for (channel, log_time, publish_time, sequence, data) in events {
            self.message(&channel, log_time, publish_time, sequence, &data);
        }
    }

    /// Sorts each robot's atomic invocations by start, once every event is read.
    pub(super) fn seal_lanes(&mut self) {
        for l in self.lanes.values_mut() {
            l.seal();
        }
    }

    /// The atomic invocation active on `robot` at `ns` (start inclusive, end exclusive).
    fn invocation_at(&self, robot: &str, ns: i64) -> Option<i64> {
        self.lanes.get(robot).and_then(|l| l.active(ns))
    }

    /// A ROS message into its table, as a skill event, or (decoded as JSON when it decodes)
    /// into `messages`.
    pub(super) fn ros_message(
        &mut self,
        enc: Encoding,
        channel: &ChannelInfo,
        log_time: u64,
        data: &[u8],
        k: &Keys,
    ) -> Outcome {
        let mut file = self.ros.take().expect("a ROS channel makes the file a ROS file");
        let ch = file.channels.entry(channel.id).or_insert_with(|| Channel::new(channel, enc, self.cell));
        let out = match &ch.plan {
            Err(_) => {
                ch.undecoded += 1;
                Outcome::Raw(None)
            }
            Ok(plan) => match plan.decode(data) {
                Err(e) => {
                    self.malformed.push(format!("{}: {} at {log_time} ns: {e}", self.path, channel.topic));
                    Outcome::Raw(None)
                }
                Ok(v) => {
                    let json = || (data.len() <= JSON_MAX_BYTES).then(|| plan.to_json(&v).to_string());
                    match self.route_row(&ch.route, &v, channel, log_time, k) {
                        true => Outcome::Row,
                        false => Outcome::Raw(json()),
                    }
                }
            },
        };
        self.ros = Some(file);
        out
    }

    /// Writes the row `route` makes of `v`; false when it goes to `messages`.
    fn route_row(&mut self, route: &Route, v: &Value, channel: &ChannelInfo, log_time: u64, k: &Keys) -> bool {
        let stamp = |p: &Option<Vec<usize>>| p.as_ref().and_then(|p| v.at(p)).and_then(Value::as_time_ns);
        let f64s = |p: &[usize]| v.at(p).and_then(Value::as_f64s);
        let xyz = |p: &[usize]| -> Option<[f64; 3]> {
            let s = v.at(p)?;
            Some([s.at(&[0])?.as_f64()?, s.at(&[1])?.as_f64()?, s.at(&[2])?.as_f64()?])
        };
        let (rid, sha, date, ns) = (Some(k.rid), Some(k.sha256), Some(k.date), Some(k.ns));
        match route {
            Route::Messages => false,
            Route::Event(kind) => match v.at(&[0]).and_then(Value::as_str) {
                Some(s) => self.typed(*kind, channel, log_time, s.as_bytes(), k),
                None => false,
            },
            Route::Joints { robot, stamp: st, name, pos, vel, eff } => {
                let (Some(Value::Strs(names)), Some(p), Some(ve), Some(e)) =
                    (v.at(name), f64s(pos), f64s(vel), f64s(eff))
                else {
                    return false;
                };
                let names: Vec<&str> = names.iter().map(String::as_str).collect();
                let row = [
                    Val::Str(rid),
                    Val::Str(Some(robot)),
                    Val::Int(self.invocation_at(robot, k.ns)),
                    Val::Int(ns),
                    Val::Int(stamp(st)),
                    Val::StrRefs(&names),
                    Val::F64s(&p),
                    Val::F64s(&ve),
                    Val::F64s(&e),
                    Val::Str(sha),
                    Val::Str(date),
                ];
                Self::push(&mut self.rows, &mut self.counts, &tables::JOINT_STATES, &row);
                true
            }
            Route::Wrench { robot, stamp: st, force, torque } => {
                let (Some(f), Some(t)) = (xyz(force), xyz(torque)) else { return false };
                let row = [
                    Val::Str(rid),
                    Val::Str(Some(robot)),
                    Val::Int(self.invocation_at(robot, k.ns)),
                    Val::Int(ns),
                    Val::Int(stamp(st)),
                    Val::F64(Some(f[0])),
                    Val::F64(Some(f[1])),
                    Val::F64(Some(f[2])),
                    Val::F64(Some(t[0])),
                    Val::F64(Some(t[1])),
                    Val::F64(Some(t[2])),
                    Val::Str(sha),
                    Val::Str(date),
                ];
                Self::push(&mut self.rows, &mut self.counts, &tables::WRENCHES, &row);
                true
            }
            Route::Command { robot, stamp: st, points, positions } => {
                let Some(Value::List(pts)) = v.at(points) else { return false };
                let target = pts.last().and_then(|p| p.at(&[*positions])).and_then(Value::as_f64s).unwrap_or_default();
                let target: &[f64] = &target;
                let row = [
                    Val::Str(rid),
                    Val::Str(Some(robot)),
                    Val::Int(self.invocation_at(robot, k.ns)),
                    Val::Int(ns),
                    Val::Int(stamp(st)),
                    Val::Str(Some("trajectory")),
                    Val::F64s(target),
                    Val::Str(sha),
                    Val::Str(date),
                ];
                Self::push(&mut self.rows, &mut self.counts, &tables::COMMANDS, &row);
                true
            }
            Route::Perception { robot, sensor, kind, scale, data } => {
                let (mut offset, mut score, mut label) = ([None; 3], None, None);
                match v.at(data) {
                    Some(Value::Bool(b)) => label = Some(*b),
                    Some(x @ (Value::F32(_) | Value::F64(_))) => score = x.as_f64(),
                    Some(x) => match x.as_f64s() {
                        Some(xs) => {
                            for (o, x) in offset.iter_mut().zip(xs.iter().copied()) {
                                *o = Some(x * scale);
                            }
                        }
                        None => return false,
                    },
                    None => return false,
                }
                let row = [
                    Val::Str(rid),
                    Val::Str(Some(robot)),
                    Val::Int(self.invocation_at(robot, k.ns)),
                    Val::Int(ns),
                    Val::Int(None),
                    Val::Str(Some(sensor)),
                    Val::Str(Some(kind)),
                    Val::F64(offset[0]),
                    Val::F64(offset[1]),
                    Val::F64(offset[2]),
                    Val::F64(score),
                    Val::Bool(label),
                    Val::Str(sha),
                    Val::Str(date),
                ];
                Self::push(&mut self.rows, &mut self.counts, &tables::PERCEPTION, &row);
                true
            }
            Route::Log { ros1, level, name, msg } => {
                let (Some(l), Some(n), Some(m)) = (v.at(level).and_then(Value::as_i64), v.at(name), v.at(msg)) else {
                    return false;
                };
                let row = [
                    Val::Str(rid),
                    Val::Int(ns),
                    Val::Int(Some(log_level(*ros1, l))),
                    Val::Str(n.as_str()),
                    Val::Str(m.as_str()),
                    Val::Str(sha),
                    Val::Str(date),
                ];
                Self::push(&mut self.rows, &mut self.counts, &tables::LOGS, &row);
                true
            }
            Route::Image { camera, stamp: st, data, shape } => self.image_row(camera, stamp(st), data, shape, v, k),
        }
    }

    /// An image message's `images` row: the bytes as recorded, with the format and size the
    /// message (or the encoded file's header) gives; false when it has no `data` bytes.
    fn image_row(
        &mut self,
        camera: &str,
        stamp: Option<i64>,
        data: &[usize],
        shape: &ImageShape,
        v: &Value,
        k: &Keys,
    ) -> bool {
        let (rid, sha, date, ns) = (Some(k.rid), Some(k.sha256), Some(k.date), Some(k.ns));
        let Some(Value::Bytes(bytes)) = v.at(data) else { return false };
        let (format, wh) = match shape {
            // the format string is free text (`jpeg`, `rgb8; jpeg compressed bgr8`): the
            // file's signature decides, the text stays when it is neither PNG nor JPEG
            ImageShape::Compressed { format } => match schema::image::format_of(bytes) {
                Some(f) => (f.to_string(), schema::image::dimensions(bytes)),
                None => (v.at(format).and_then(Value::as_str).unwrap_or_default().to_string(), None),
            },
            ImageShape::Raw { encoding, width, height } => {
                let dim = |p: &[usize]| v.at(p).and_then(Value::as_i64).and_then(|x| u32::try_from(x).ok());
                let enc = v.at(encoding).and_then(Value::as_str).unwrap_or_default().to_string();
                (enc, dim(width).zip(dim(height)))
            }
        };
        let row = [
            Val::Str(rid),
            Val::Str(Some(camera)),
            Val::Int(None),
            Val::Int(ns),
            Val::Int(stamp),
            Val::Str(Some(&format)),
            Val::Int(wh.map(|d| i64::from(d.0))),
            Val::Int(wh.map(|d| i64::from(d.1))),
            Val::Bytes(bytes),
            Val::Str(sha),
            Val::Str(date),
        ];
        Self::push(&mut self.rows, &mut self.counts, &tables::IMAGES, &row);
        true
    }

    /// After the last message: reports the channels whose type could not be decoded, and gives
    /// a ROS file with no run event its `runs` row under the derived run id.
    pub(super) fn finish_ros(&mut self) {
        let Some(file) = &self.ros else { return };
        let mut undecoded: Vec<&Channel> = file.channels.values().filter(|c| c.undecoded > 0).collect();
        undecoded.sort_by(|a, b| a.topic.cmp(&b.topic));
        for c in undecoded {
            let why = c.plan.as_ref().err().map(String::as_str).unwrap_or_default();
            self.malformed
                .push(format!("{}: {}: {} messages kept raw, not decoded: {why}", self.path, c.topic, c.undecoded));
        }
        if !self.run_md.contains_key("run_id") {
            let start = self.first_ns.unwrap_or(0);
            self.run_md.insert("run_id".into(), file.derived_run_id.clone());
            self.run_md.insert("start_time_ns".into(), start.to_string());
        }
    }
}

/// One robot's atomic invocations as (start, end, id), sorted by start once sealed.
#[derive(Debug, Default)]
pub(super) struct Lane {
    /// The invocations.
    ivs: Vec<(i64, i64, i64)>,
    /// The latest end among `ivs[..=i]`: a lookup stops where no earlier invocation reaches.
    reach: Vec<i64>,
}

impl Lane {
    /// Adds an invocation (before [`Lane::seal`]).
    pub(super) fn push(&mut self, iv: (i64, i64, i64)) {
        self.ivs.push(iv);
    }

    /// Sorts the invocations and computes their reach.
    fn seal(&mut self) {
        self.ivs.sort_unstable();
        let mut end = i64::MIN;
        self.reach = self
            .ivs
            .iter()
            .map(|iv| {
                end = end.max(iv.1);
                end
            })
            .collect();
    }

    /// The id of the invocation that holds `t` (the latest started, if several do).
    fn active(&self, t: i64) -> Option<i64> {
        let n = self.ivs.partition_point(|iv| iv.0 <= t);
        (0..n).rev().take_while(|&i| self.reach[i] > t).find(|&i| t < self.ivs[i].1).map(|i| self.ivs[i].2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The invocation each of `times` falls in, on a lane of `ivs` (in any order).
    fn active_at(ivs: &[(i64, i64, i64)], times: &[i64]) -> Vec<Option<i64>> {
        let mut lane = Lane::default();
        ivs.iter().for_each(|&iv| lane.push(iv));
        lane.seal();
        times.iter().map(|&t| lane.active(t)).collect()
    }

    #[test]
    fn the_active_interval_is_start_inclusive_end_exclusive() {
        let got = active_at(&[(40, 50, 3), (10, 20, 1), (20, 30, 2)], &[9, 10, 19, 20, 30, 35, 45, 50]);
        assert_eq!(got, [None, Some(1), Some(1), Some(2), None, None, Some(3), None]);
    }

    #[test]
    fn a_long_invocation_holds_the_times_between_shorter_later_ones() {
        let got = active_at(&[(0, 100, 1), (10, 20, 2), (30, 40, 3)], &[15, 25, 35, 45, 100]);
        assert_eq!(got, [Some(2), Some(1), Some(3), Some(1), None]);
    }

    #[test]
    fn log_levels_of_both_generations_map_to_one_to_five() {
        let ros1: Vec<_> = [1, 2, 4, 8, 16].iter().map(|&l| log_level(true, l)).collect();
        let ros2: Vec<_> = [10, 20, 30, 40, 50].iter().map(|&l| log_level(false, l)).collect();
        assert_eq!(ros1, [1, 2, 3, 4, 5]);
        assert_eq!(ros2, [1, 2, 3, 4, 5]);
    }
}
