//! The physical cell: robot kinematic models (DH tables, base transforms), plates and the brick
//! library. Kinematics themselves (FK/IK) live with the planner and the simulator.

use crate::lego::{LegoLibrary, Plate, Transform};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One standard Denavit–Hartenberg row, in AIDF's column order: θ offset, d, a, α.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DhRow {
    /// Joint angle offset θ₀ (rad).
    pub theta: f64,
    /// Link offset d (m).
    pub d: f64,
    /// Link length a (m).
    pub a: f64,
    /// Link twist α (rad).
    pub alpha: f64,
}

/// The kinematic model of one arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotModel {
    /// Robot name (matches the skill graph's robot).
    pub name: String,
    /// DH table of the bare flange, one row per joint.
    pub dh: Vec<DhRow>,
    /// Tool variants: name → full DH table (the last row changes with the tool).
    #[serde(default)]
    pub tools: BTreeMap<String, Vec<DhRow>>,
    /// Base transform in the world frame (row-major 4×4).
    pub base: Transform,
    /// Joint limits in degrees, one `[min, max]` per joint.
    #[serde(default)]
    pub joint_limits_deg: Vec<[f64; 2]>,
    /// Maximum joint speeds in degrees per second.
    #[serde(default)]
    pub max_speed_deg_s: Vec<f64>,
}

/// Everything physical about the cell that planning and simulation need.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Arms, in the skill graph's robot order.
    pub robots: Vec<RobotModel>,
    /// Plates by role (`assemble_plate`, `storage_plate`).
    pub plates: Vec<Plate>,
    /// Brick types.
    pub library: LegoLibrary,
    /// World base transform (table frame).
    #[serde(default = "identity")]
    pub world_base: Transform,
}

fn identity() -> Transform {
    crate::lego::IDENTITY
}

impl Cell {
    /// Finds a plate by name.
    pub fn plate(&self, name: &str) -> Option<&Plate> {
        self.plates.iter().find(|p| p.name == name)
    }

    /// Finds a robot model by name.
    pub fn robot(&self, name: &str) -> Option<&RobotModel> {
        self.robots.iter().find(|r| r.name == name)
    }
}

/// Why a DH table or transform file was not accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NumbersError {
    /// A token is not a number.
    #[error("line {line}: {token:?} is not a number")]
    NotANumber {
        /// 1-based line.
        line: usize,
        /// The token.
        token: String,
    },
    /// A DH table without rows.
    #[error("no DH rows")]
    NoRows,
    /// A DH row without exactly four columns.
    #[error("row {row}: expected 4 columns (theta d a alpha), got {got}")]
    DhColumns {
        /// 1-based row.
        row: usize,
        /// Columns found.
        got: usize,
    },
    /// A transform that is not 4 × 4.
    #[error("expected 4 rows of 4 numbers, got {0} row(s)")]
    TransformShape(usize),
    /// A transform whose last row is not 0 0 0 1.
    #[error("last row must be 0 0 0 1")]
    TransformLastRow,
}

/// Parses whitespace-separated numbers line by line; errors name the 1-based line and token.
pub fn parse_number_rows(text: &str) -> Result<Vec<Vec<f64>>, NumbersError> {
    let mut rows = vec![];
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut row = vec![];
        for tok in line.split(|c: char| c.is_whitespace() || c == ',').filter(|t| !t.is_empty()) {
            row.push(tok.parse::<f64>().map_err(|_| NumbersError::NotANumber { line: i + 1, token: tok.to_string() })?);
        }
        rows.push(row);
    }
    Ok(rows)
}

/// Parses a DH file (one row per joint: θ offset, d, a, α).
pub fn parse_dh(text: &str) -> Result<Vec<DhRow>, NumbersError> {
    let rows = parse_number_rows(text)?;
    if rows.is_empty() {
        return Err(NumbersError::NoRows);
    }
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            if r.len() != 4 {
                Err(NumbersError::DhColumns { row: i + 1, got: r.len() })
            } else {
                Ok(DhRow { theta: r[0], d: r[1], a: r[2], alpha: r[3] })
            }
        })
        .collect()
}

/// Parses a 4×4 transform file (four rows of four numbers).
pub fn parse_transform(text: &str) -> Result<Transform, NumbersError> {
    let rows = parse_number_rows(text)?;
    if rows.len() != 4 || rows.iter().any(|r| r.len() != 4) {
        return Err(NumbersError::TransformShape(rows.len()));
    }
    let mut t = [[0.0; 4]; 4];
    for (i, r) in rows.iter().enumerate() {
        t[i].copy_from_slice(r);
    }
    if (t[3][0], t[3][1], t[3][2], t[3][3]) != (0.0, 0.0, 0.0, 1.0) {
        return Err(NumbersError::TransformLastRow);
    }
    Ok(t)
}
