//! Designs: an assembly task (ordered steps) and its environment setup (storage and stations).

use serde::{Deserialize, Serialize};

/// How a step's brick reaches its target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Manipulation {
    /// Placed from the top (AIDF `manipulate_type` 0).
    #[default]
    PlaceTop,
    /// Handed over to the other arm and placed from below/up (AIDF `manipulate_type` 1).
    HandoverPlaceUp,
}

/// A support pose on the plate for a helper robot (AIDF `support_x/y/z/ori`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SupportPose {
    /// Stud cell x.
    pub x: i64,
    /// Stud cell y.
    pub y: i64,
    /// Layer.
    pub z: i64,
    /// Orientation 0/1.
    pub ori: u8,
}

/// The pose the tool presses at (AIDF `press_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PressPose {
    /// Stud cell x.
    pub x: i64,
    /// Stud cell y.
    pub y: i64,
    /// Layer.
    pub z: i64,
    /// Orientation 0/1.
    pub ori: u8,
    /// Side of the brick pressed (1–4).
    pub side: u8,
    /// Offset along that side in studs.
    pub offset: i64,
}

/// One assembly step: a brick type at a discrete pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AssemblyStep {
    /// 1-based step number (the AIDF key).
    pub index: u32,
    /// Brick type id.
    pub brick_type: u32,
    /// Stud cell x on the 48×48 plate.
    pub x: i64,
    /// Stud cell y.
    pub y: i64,
    /// Layer, 1 = on the plate.
    pub z: i64,
    /// Orientation 0/1 (1 = rotated 90°).
    pub ori: u8,
    /// Where and how the tool presses.
    pub press: PressPose,
    /// Top placement or handover.
    pub manipulation: Manipulation,
    /// Approach direction (±1).
    pub attack_dir: i8,
    /// Support pose the design asks for, if any.
    pub support: Option<SupportPose>,
    /// Preferred brick instance number (AIDF `brick_seq`); a hint, not a requirement.
    pub brick_seq: Option<u32>,
}

impl AssemblyStep {
    /// AIDF's meta-skill rule: handover → PickHandoverAndPlace; support → PickAndPlaceWithSupport;
    /// else PickAndPlace.
    pub fn default_meta_skill(&self) -> &'static str {
        match (self.manipulation, self.support) {
            (Manipulation::HandoverPlaceUp, _) => "PickHandoverAndPlace",
            (_, Some(_)) => "PickAndPlaceWithSupport",
            _ => "PickAndPlace",
        }
    }
}

/// An ordered assembly task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AssemblyTask {
    /// Design name, e.g. `faucet`.
    pub name: String,
    /// Steps in execution order.
    pub steps: Vec<AssemblyStep>,
}

/// A brick lying in storage (or pre-placed and fixed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StorageBrick {
    /// Instance name `b{type}_{k}`.
    pub name: String,
    /// Brick type id.
    pub brick_type: u32,
    /// Stud cell x on the storage plate.
    pub x: i64,
    /// Stud cell y.
    pub y: i64,
    /// Layer.
    pub z: i64,
    /// Orientation 0/1.
    pub ori: u8,
    /// Fixed bricks are part of the base structure and never picked.
    pub fixed: bool,
}

/// A refilling dispenser `b{type}_station{k}` supplying fresh bricks of one type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Station {
    /// Station name `b{type}_station{k}`.
    pub name: String,
    /// Brick type it dispenses.
    pub brick_type: u32,
    /// Stud cell x.
    pub x: i64,
    /// Stud cell y.
    pub y: i64,
    /// Layer.
    pub z: i64,
    /// Orientation 0/1.
    pub ori: u8,
    /// Total supply (the library's `inventory` for the type).
    pub capacity: u64,
}

/// Storage and stations at the start of a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EnvSetup {
    /// Bricks in storage (fixed ones included).
    pub bricks: Vec<StorageBrick>,
    /// Refilling stations.
    pub stations: Vec<Station>,
}

impl EnvSetup {
    /// How many bricks of `brick_type` can be picked in total (free storage + station supply).
    pub fn supply(&self, brick_type: u32) -> u64 {
        let free = self.bricks.iter().filter(|b| b.brick_type == brick_type && !b.fixed).count() as u64;
        let st: u64 = self.stations.iter().filter(|s| s.brick_type == brick_type).map(|s| s.capacity).sum();
        free.saturating_add(st)
    }
}

/// A design: task plus environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// Design name.
    pub name: String,
    /// One-line description.
    #[serde(default)]
    pub description: String,
    /// The assembly steps.
    pub task: AssemblyTask,
    /// Storage and stations.
    pub env: EnvSetup,
}

/// Parses an instance name `b{type}_{k}` or a station name `b{type}_station{k}`.
/// Returns (type, Some(k)) for instances, (type, None) for stations.
pub fn parse_brick_name(name: &str) -> Option<(u32, Option<u32>)> {
    let rest = name.strip_prefix('b')?;
    let (ty, tail) = rest.split_once('_')?;
    let ty: u32 = ty.parse().ok()?;
    if let Some(k) = tail.strip_prefix("station") {
        k.parse::<u32>().ok()?;
        Some((ty, None))
    } else {
        Some((ty, Some(tail.parse().ok()?)))
    }
}
