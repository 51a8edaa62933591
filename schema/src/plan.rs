//! Plan and Temporal Plan Graph types: what the planner produces and the executors consume.
//! Documented in `docs/plan-format.md`.

use crate::design::SupportPose;
use serde::{Deserialize, Serialize};

/// `format` tag of a plan file.
pub const PLAN_FORMAT: &str = "skillbase.plan";
/// Plan format version.
pub const PLAN_VERSION: u32 = 1;

/// The step-level perception skill the planner inserts after a step's last action: a third-view
/// comparison of the structure with its model that finds defects the per-action checks missed.
pub const STRUCTURE_CHECK: &str = crate::vocab::skill::ANOMALY_CHECK;

/// Per-action perception checks that defer to the step's structure check on an action's last
/// attempt: they verify an action that leaves a brick on the structure, so when their alarm
/// comes with no attempts left (and the skill itself noticed nothing) the executor does not abort
/// the run on the camera's word but goes ahead, and the [`STRUCTURE_CHECK`] closing the step
/// decides (its alarm has the brick re-seated).
pub const DEFERRING_CHECKS: [&str; 2] = [crate::vocab::skill::DETECT_PLACE, crate::vocab::skill::DETECT_SUPPORT];

/// Whether `check`'s last-attempt alarm defers to the step's structure check ([`DEFERRING_CHECKS`]).
pub fn defers_to_structure_check(check: &str) -> bool {
    DEFERRING_CHECKS.contains(&check)
}

/// Where a step's brick comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum BrickSource {
    /// A brick lying in storage.
    Storage {
        /// Stud cell x on the storage plate.
        x: i64,
        /// Stud cell y.
        y: i64,
        /// Layer.
        z: i64,
        /// Orientation 0/1.
        ori: u8,
    },
    /// A fresh brick from a refilling station.
    Station {
        /// Station name `b{type}_station{k}`.
        station: String,
        /// Stud cell x of the station.
        x: i64,
        /// Stud cell y.
        y: i64,
        /// How many bricks this station had dispensed before this one.
        serial: u32,
    },
}

/// The target pose of a step on the assembly plate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Target {
    /// Stud cell x.
    pub x: i64,
    /// Stud cell y.
    pub y: i64,
    /// Layer (1 = on the plate).
    pub z: i64,
    /// Orientation 0/1.
    pub ori: u8,
}

/// One atomic action of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanAction {
    /// Index in `Plan::actions`.
    pub id: usize,
    /// Assembly step served (1-based).
    pub step_index: u32,
    /// Meta skill this action belongs to.
    pub meta_skill: String,
    /// Position within the meta skill's steps (inserted perception actions repeat the index of
    /// the action they verify).
    pub index_in_meta: usize,
    /// Atomic skill name.
    pub skill: String,
    /// Executing robot.
    pub robot: String,
    /// Role of the robot in the meta skill (`primary`, `helper`).
    pub role: String,
    /// Policy id.
    pub policy: String,
    /// Brick instance handled, if any.
    pub brick: Option<String>,
    /// What the goal is (`pick_approach`, `pick`, `place_approach`, `place`, `support`, `handover`,
    /// `receive`, `home`, …).
    pub goal: String,
    /// Goal joint positions (rad), from inverse kinematics.
    pub goal_joints: Vec<f64>,
    /// Goal tool position in the world frame (m), when the goal is a Cartesian pose.
    pub goal_xyz: Option<[f64; 3]>,
    /// Expected duration (s) from the cost model.
    pub expected_duration_s: f64,
    /// Failure probability from the cost model.
    pub p_fail: f64,
    /// True for perception checks inserted by the verification hook.
    #[serde(default)]
    pub inserted: bool,
    /// Physical nominal duration (s): kinematic motion time plus the skill's fixed time, whatever
    /// the cost model predicts; the simulator scales it (0 = unknown: use `expected_duration_s`).
    #[serde(default)]
    pub nominal_duration_s: f64,
    /// The move goes into or out of the region over the structure (goal or previous goal is a
    /// place or support pose).
    #[serde(default)]
    pub near_structure: bool,
    /// Expected time (s) the whole cell stands still for the intervention this action's false
    /// alarm calls (a structure check: its false-alarm rate × the pause × P(the structure is
    /// intact); 0 for others). Not part of `expected_duration_s`: the TPG adds it to the makespan
    /// in full, since no arm moves during the pause.
    #[serde(default)]
    pub expected_pause_s: f64,
}

/// One grounded assembly step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanStep {
    /// 1-based step index of the design.
    pub step_index: u32,
    /// Meta skill chosen.
    pub meta_skill: String,
    /// Brick type id.
    pub brick_type: u32,
    /// Brick type label from the library, e.g. `2x4` (empty when unknown).
    #[serde(default)]
    pub brick_label: String,
    /// Brick instance name (`b2_3`, or `b2_station1#4` for a station brick).
    pub brick: String,
    /// Where the brick comes from.
    pub source: BrickSource,
    /// Target pose.
    pub target: Target,
    /// Robot per role, in role order (`[primary, helper]`).
    pub robots: Vec<String>,
    /// Support pose used, if any.
    pub support: Option<SupportPose>,
    /// True when the design gave no support but the stability check required one.
    pub support_chosen_by_planner: bool,
    /// Indices of this step's actions in `Plan::actions`, in execution order.
    pub actions: Vec<usize>,
    /// Expected duration of the step's actions run one after another (s).
    pub expected_duration_s: f64,
    /// Probability that some action of the step fails (on its first attempt).
    pub p_fail: f64,
    /// Probability that the step does not end placed: its run aborts in it (an action sent back
    /// on every attempt), or it leaves a defect that neither its own checks nor a later structure
    /// check find. What the step's meta invocation logs as its predicted p_fail, so it can be
    /// compared with that invocation's outcome (absent in plans made before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_unplaced: Option<f64>,
    /// Spare bricks the executor may pick instead when a pick of `brick` fails (the plan uses
    /// them nowhere else), least worn first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alternates: Vec<BrickAlternate>,
}

/// A spare brick for a step: reallocated to it by the executor when the planned brick's pick fails.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BrickAlternate {
    /// Brick instance name.
    pub brick: String,
    /// Where it lies.
    pub source: BrickSource,
    /// Joint goal of the picking arm's Pick of this brick (rad).
    pub pick_joints: Vec<f64>,
    /// The cost model's pick failure probability for it.
    pub p_fail: f64,
}

/// Kind of a TPG edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TpgEdgeKind {
    /// Consecutive actions of one robot.
    IntraRobot,
    /// Order inside a two-robot meta skill (handover, support coupling).
    Coupling,
    /// A step builds on a brick the other arm placed.
    Dependency,
    /// Both arms would work over the same plate region.
    Workspace,
}

/// A TPG node: an action, or one segment of a transit split where it enters or leaves the
/// region over the structure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TpgNode {
    /// Node id (index in `Tpg::nodes`).
    pub id: usize,
    /// The plan action it belongs to.
    pub action: usize,
    /// `whole`, or for split transits `approach`/`enter` (moving in) or `leave`/`depart` (moving out).
    pub segment: String,
    /// Robot.
    pub robot: String,
    /// Duration (s).
    pub duration_s: f64,
    /// True when the robot works over the structure during this node.
    pub in_zone: bool,
}

/// A TPG edge: node `to` may start only after node `from` has finished.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TpgEdge {
    /// Node id.
    pub from: usize,
    /// Node id.
    pub to: usize,
    /// Why the edge exists.
    pub kind: TpgEdgeKind,
    /// Human-readable reason (always set for inter-robot edges).
    pub reason: String,
}

/// Temporal Plan Graph: nodes are the plan's actions (transits split where they cross into or
/// out of the structure's region); edges order them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tpg {
    /// Nodes.
    pub nodes: Vec<TpgNode>,
    /// Edges.
    pub edges: Vec<TpgEdge>,
    /// Earliest start time of each node (s), from the longest path.
    pub start_s: Vec<f64>,
    /// Makespan of asynchronous execution (s): the schedule's, plus the actions' expected pauses
    /// (`PlanAction::expected_pause_s`, during which the whole cell waits).
    pub makespan_s: f64,
    /// Makespan of sequential execution (s): the sum of all durations and expected pauses.
    pub sequential_s: f64,
}

/// A grounded skill plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Always [`PLAN_FORMAT`].
    pub format: String,
    /// Always [`PLAN_VERSION`].
    pub version: u32,
    /// Plan id (hash of the content).
    pub plan_id: String,
    /// Design name.
    pub design: String,
    /// Hash of the skill graph planned with.
    pub skill_graph_hash: String,
    /// Cost model name and version.
    pub cost_model: String,
    /// Risk weight λ in node cost = time + λ·(−ln(1−p_fail)).
    pub lambda: f64,
    /// Verification threshold used (None = no perception checks inserted).
    pub verify_threshold: Option<f64>,
    /// Steps in design order.
    pub steps: Vec<PlanStep>,
    /// All atomic actions in sequential execution order.
    pub actions: Vec<PlanAction>,
    /// The TPG, when built.
    pub tpg: Option<Tpg>,
    /// Search statistics and remarks (e.g. supports the planner added).
    pub notes: Vec<String>,
}

/// The reset time (s) assumed without a better figure (the paper gives none): an operator clears
/// the plate and restocks in about two minutes. The planner's default and a world file's.
pub const DEFAULT_RESET_S: f64 = 120.0;

impl Plan {
    /// Sum of all action durations (sequential execution).
    pub fn sequential_s(&self) -> f64 {
        self.actions.iter().map(|a| a.expected_duration_s + a.expected_pause_s).sum()
    }

    /// The plan's own success prediction: the product of its steps' 1 − `p_unplaced` (None when
    /// a step lacks the prediction).
    pub fn planned_success(&self) -> Option<f64> {
        self.steps.iter().map(|s| s.p_unplaced.map(|p| 1.0 - p.clamp(0.0, 1.0))).product()
    }

    /// The TPG time (s) at which each step's last action ends, in step order (None without a TPG).
    pub fn step_ends_s(&self) -> Option<Vec<f64>> {
        let tpg = self.tpg.as_ref()?;
        let mut end_of_action = vec![0.0f64; self.actions.len()];
        for (n, start) in tpg.nodes.iter().zip(&tpg.start_s) {
            if let Some(e) = end_of_action.get_mut(n.action) {
                *e = e.max(start + n.duration_s);
            }
        }
        let ends = self
            .steps
            .iter()
            .map(|s| s.actions.iter().filter_map(|a| end_of_action.get(*a)).fold(0.0f64, |m, e| m.max(*e)));
        Some(ends.collect())
    }

    /// The plan's expected throughput, successful builds per hour, with `reset_s` to clear the
    /// plate and restock after a failed attempt: P(success) / E[time per attempt]. A success
    /// takes the makespan; a failure at step k ends the attempt when step k ends (its
    /// `p_unplaced`, the steps before it placed), then the reset. None without the predictions.
    pub fn planned_throughput(&self, reset_s: f64) -> Option<f64> {
        let attempt = self.expected_attempt_s(reset_s)?;
        Some(self.planned_success()? * 3600.0 / attempt.max(1e-9))
    }

    /// Expected time of one attempt (s) under the plan's own predictions, the reset after a
    /// failure included (see [`Plan::planned_throughput`]).
    pub fn expected_attempt_s(&self, reset_s: f64) -> Option<f64> {
        let makespan = self.tpg.as_ref()?.makespan_s;
        let ends = self.step_ends_s()?;
        let (mut alive, mut t) = (1.0, 0.0);
        for (s, end) in self.steps.iter().zip(ends) {
            let p = s.p_unplaced?.clamp(0.0, 1.0);
            t += alive * p * (end + reset_s.max(0.0));
            alive *= 1.0 - p;
        }
        Some(t + alive * makespan)
    }
}
