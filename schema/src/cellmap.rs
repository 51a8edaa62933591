//! Which topics of a ROS cell's recordings belong to which robot and table.
//!
//! Well-known message types need no rule: `sensor_msgs/JointState` goes to `joint_states`,
//! `geometry_msgs/WrenchStamped` to `wrenches`, `trajectory_msgs/JointTrajectory` (and
//! `control_msgs/FollowJointTrajectoryActionGoal`) to `commands`, `rosgraph_msgs/Log` and
//! `rcl_interfaces/Log` to `logs`. The robot is the topic's first segment when it names one of
//! the cell's robots. Rules in the file come first; they map topics of generic types (a `Bool`,
//! a `Float32MultiArray`) and can send any topic to `messages`.
//!
//! ```
//! use schema::cellmap::{CellMap, SignalTable};
//! let map = CellMap::default_cell();
//! let r = map.route("/yk_architect/joint_states", "sensor_msgs/msg/JointState").unwrap();
//! assert_eq!((r.table, r.robot.as_str()), (SignalTable::JointStates, "yk_architect"));
//! let r = map.route("/yk_destroyer/tool_offset", "std_msgs/Float32MultiArray").unwrap();
//! assert_eq!((r.table, r.kind.as_deref()), (SignalTable::Perception, Some("tool_offset")));
//! assert!(map.route("/diagnostics", "diagnostic_msgs/DiagnosticArray").is_none());
//! ```

use serde::Deserialize;
use std::path::Path;

/// The mapping that fits the paper's dual-arm cell (`yk_architect`, `yk_destroyer`).
pub const DEFAULT_CELL_MAP: &str = include_str!("cellmap.default.json");

/// The tables a ROS topic can fill.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SignalTable {
    /// `joint_states` (from `sensor_msgs/JointState`).
    JointStates,
    /// `wrenches` (from `geometry_msgs/WrenchStamped`).
    Wrenches,
    /// `commands` (from `trajectory_msgs/JointTrajectory`: its last point).
    Commands,
    /// `perception` (`std_msgs/Bool` → label, `Float32MultiArray`/`Float64MultiArray` → offset, a
    /// float → score).
    Perception,
    /// `logs` (from `rosgraph_msgs/Log`, `rcl_interfaces/Log`).
    Logs,
    /// `images` (from `sensor_msgs/CompressedImage` and `sensor_msgs/Image`); a rule's `sensor`
    /// names the camera (default: the topic).
    Images,
    /// `messages`, with the decoded value as JSON.
    Messages,
}

/// One rule of a cell map.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicRule {
    /// Topic; `{robot}` stands for one segment naming one of the cell's robots.
    pub topic: String,
    /// Where its messages go.
    pub table: SignalTable,
    /// The robot, when the topic does not name it.
    #[serde(default)]
    pub robot: Option<String>,
    /// `perception.sensor` (default: the topic's last segment).
    #[serde(default)]
    pub sensor: Option<String>,
    /// `perception.kind`.
    #[serde(default)]
    pub kind: Option<String>,
    /// Factor applied to perception offsets (e.g. 0.001 for millimetres to metres).
    #[serde(default)]
    pub scale: Option<f64>,
}

/// A cell's topic mapping.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellMap {
    /// The cell's robots (topic prefixes).
    pub robots: Vec<String>,
    /// Rules, tried in order before the well-known types.
    #[serde(default)]
    pub topics: Vec<TopicRule>,
}

/// Where one topic's messages go.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// The table.
    pub table: SignalTable,
    /// The robot ("" when none applies).
    pub robot: String,
    /// `perception.sensor`.
    pub sensor: Option<String>,
    /// `perception.kind`.
    pub kind: Option<String>,
    /// Offset factor.
    pub scale: f64,
}

/// A cell-map file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CellMapError {
    /// The file cannot be read.
    #[error("{path}: cannot read the cell map: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a cell map.
    #[error("{path}: field `{field}`: {message}")]
    Parse {
        /// The file.
        path: String,
        /// Path of the offending field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl CellMap {
    /// The mapping of the paper's cell ([`DEFAULT_CELL_MAP`]).
    pub fn default_cell() -> CellMap {
        CellMap::parse("default cell map", DEFAULT_CELL_MAP).expect("the bundled cell map parses")
    }

    /// Reads a cell-map file (JSON, the shape of [`DEFAULT_CELL_MAP`]).
    pub fn load(path: &Path) -> Result<CellMap, CellMapError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| CellMapError::Read { path: path.display().to_string(), source })?;
        CellMap::parse(&path.display().to_string(), &text)
    }

    /// Parses cell-map JSON; `origin` names it in errors.
    pub fn parse(origin: &str, text: &str) -> Result<CellMap, CellMapError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        serde_path_to_error::deserialize(de).map_err(|e| CellMapError::Parse {
            path: origin.to_string(),
            field: e.path().to_string(),
            message: e.inner().to_string(),
        })
    }

    /// Where messages of `msg_type` (`pkg/Name` or `pkg/msg/Name`) on `topic` go; None for
    /// `messages` by default.
    pub fn route(&self, topic: &str, msg_type: &str) -> Option<Route> {
        for r in &self.topics {
            if let Some(robot) = self.matches(&r.topic, topic) {
                let robot = r.robot.clone().or(robot).unwrap_or_default();
                let sensor = r.sensor.clone().or_else(|| topic.rsplit('/').next().map(String::from));
                return Some(Route {
                    table: r.table,
                    robot,
                    sensor,
                    kind: r.kind.clone(),
                    scale: r.scale.unwrap_or(1.0),
                })
                .filter(|r| r.table != SignalTable::Messages);
            }
        }
        let table = well_known(msg_type)?;
        let first = topic.trim_start_matches('/').split('/').next().unwrap_or("");
        let robot = if self.robots.iter().any(|r| r == first) { first.to_string() } else { String::new() };
        Some(Route { table, robot, sensor: None, kind: None, scale: 1.0 })
    }

    /// `Some(robot)` when `topic` matches `pattern` (`robot` is the `{robot}` segment, if any).
    fn matches(&self, pattern: &str, topic: &str) -> Option<Option<String>> {
        let Some((pre, post)) = pattern.split_once("{robot}") else {
            return (pattern == topic).then_some(None);
        };
        let seg = topic.strip_prefix(pre)?.strip_suffix(post)?;
        self.robots.iter().any(|r| r == seg).then(|| Some(seg.to_string()))
    }
}

/// The table a well-known message type goes to.
pub fn well_known(msg_type: &str) -> Option<SignalTable> {
    let t = msg_type.replace("/msg/", "/");
    Some(match t.as_str() {
        "sensor_msgs/JointState" => SignalTable::JointStates,
        "geometry_msgs/WrenchStamped" => SignalTable::Wrenches,
        "trajectory_msgs/JointTrajectory" | "control_msgs/FollowJointTrajectoryActionGoal" => SignalTable::Commands,
        "rosgraph_msgs/Log" | "rcl_interfaces/Log" => SignalTable::Logs,
        "sensor_msgs/CompressedImage" | "sensor_msgs/Image" => SignalTable::Images,
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_come_before_types_and_can_send_a_topic_to_messages() {
        let map = CellMap::parse(
            "t",
            r#"{"robots": ["left"], "topics": [
                {"topic": "/left/joint_states", "table": "messages"},
                {"topic": "/gripper_force", "table": "wrenches", "robot": "left"}]}"#,
        )
        .unwrap();
        assert_eq!(map.route("/left/joint_states", "sensor_msgs/JointState"), None);
        assert_eq!(map.route("/gripper_force", "geometry_msgs/WrenchStamped").unwrap().robot, "left");
        assert_eq!(map.route("/other/joint_states", "sensor_msgs/JointState").unwrap().robot, "");
    }

    #[test]
    fn errors_name_the_file_and_field() {
        let e = CellMap::parse("cell.json", r#"{"robots": [], "topics": [{"topic": "/x", "table": "nope"}]}"#)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("cell.json: field `topics[0].table`"), "{e}");
    }
}
