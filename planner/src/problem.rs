//! The planning problem: per-step groundings (meta skill, robots per role, brick, support) with
//! their kinematically checked goals, durations and failure probabilities.

use crate::cost::{risk, CostModel, SkillContext};
use crate::kin::{horizontal_pose, tool_pose, Arm};
use nalgebra::Matrix4;
use schema::cell::Cell;
use schema::design::{AssemblyStep, Design, Manipulation, SupportPose};
use schema::graph::{MetaSkill, SkillGraph};
use schema::lego::{footprint, LegoLibrary, Plate, BRICK_HEIGHT};
use schema::plan::{BrickSource, Target};
use schema::vocab::{meta, skill};
use std::collections::{BTreeMap, HashMap, HashSet};

/// Approach offset above (or below) a contact pose (m).
pub const APPROACH_M: f64 = 0.02;

/// A pickable brick: an instance in storage or a station slot.
#[derive(Debug, Clone)]
pub struct BrickOption {
    /// Index into the storage list (instances) or `n_storage + station index` (stations).
    pub id: usize,
    /// Brick type.
    pub brick_type: u32,
    /// Instance or station name.
    pub name: String,
    /// Where it is.
    pub source: BrickSource,
    /// Pose of the brick's top on the storage plate.
    pub pose: Matrix4<f64>,
    /// True for stations (unlimited up to capacity).
    pub station: bool,
    /// Station capacity.
    pub capacity: u64,
}

/// One drafted action of a grounding.
#[derive(Debug, Clone)]
pub struct ActionDraft {
    /// Atomic skill.
    pub skill: String,
    /// Index in the meta skill's steps.
    pub index_in_meta: usize,
    /// Role index.
    pub role: usize,
    /// Arm index.
    pub arm: usize,
    /// Policy id.
    pub policy: String,
    /// Goal label.
    pub goal: String,
    /// Goal joints.
    pub q: Vec<f64>,
    /// Goal tool position.
    pub xyz: Option<[f64; 3]>,
    /// Expected duration (s).
    pub duration_s: f64,
    /// Failure probability.
    pub p_fail: f64,
    /// Whether the action works over the assembly plate (for the plate-zone timing model).
    pub in_plate_zone: bool,
    /// Handles the step's brick.
    pub handles_brick: bool,
    /// A transit that leaves the region right after working in it.
    pub leaving: bool,
    /// Physical nominal duration (s), independent of the cost model.
    pub nominal_s: f64,
    /// Goal or the previous action's goal in the grounding is over the structure.
    pub near_structure: bool,
}

/// A complete grounding of one step (brick left open for storage choice: `brick` is set).
#[derive(Debug, Clone)]
pub struct Grounding {
    /// Meta skill name.
    pub meta: String,
    /// Arm index per role.
    pub arms: Vec<usize>,
    /// Brick option id.
    pub brick: usize,
    /// Support pose.
    pub support: Option<SupportPose>,
    /// Chosen by the planner (not in the design).
    pub support_by_planner: bool,
    /// Actions in order.
    pub actions: Vec<ActionDraft>,
    /// Cross-robot couplings between actions (indices), see [`crate::coupling`].
    pub couplings: Vec<(usize, usize)>,
    /// Lower bound of the time the step occupies the region over the structure (its press).
    pub zone_lb_s: f64,
    /// Σ durations.
    pub total_s: f64,
    /// Σ risk.
    pub risk: f64,
}

impl Grounding {
    /// Sum of all durations.
    pub fn total_s(&self) -> f64 {
        self.total_s
    }
}

/// Static facts about one step.
#[derive(Debug, Clone)]
pub struct StepInfo {
    /// Design step index (1-based).
    pub index: u32,
    /// Target.
    pub target: Target,
    /// Brick type.
    pub brick_type: u32,
    /// Cells covered.
    pub cells: Vec<(i64, i64)>,
    /// Brick label, e.g. `2x4`.
    pub label: String,
    /// Groundings sorted by total duration.
    pub groundings: Vec<Grounding>,
    /// Why no grounding exists (when empty).
    pub infeasible: Option<String>,
    /// Remark for the plan (e.g. support added).
    pub note: Option<String>,
}

/// The whole problem.
pub struct Problem<'a> {
    /// The graph.
    pub graph: &'a SkillGraph,
    /// The design.
    pub design: &'a Design,
    /// The arms, in graph robot order.
    pub arms: Vec<Arm>,
    /// Pickable bricks: storage instances first, then stations.
    pub bricks: Vec<BrickOption>,
    /// Number of storage instances (station options follow).
    pub n_storage: usize,
    /// Steps.
    pub steps: Vec<StepInfo>,
    /// For each step, the earlier steps whose region it shares (see [`crate::tpg::conflict`]).
    pub conflicts: Vec<Vec<usize>>,
}

/// IK solutions of an approach pose and its contact pose.
type ApproachContact = (Vec<f64>, Vec<f64>);
/// IK solutions of an approach pose and its contact pose, and the contact position.
type PoseSolution = (Vec<f64>, Vec<f64>, [f64; 3]);

fn yaw_of(plate: &Plate, ori: u8) -> f64 {
    plate.rpy[2] + if ori == 1 { std::f64::consts::FRAC_PI_2 } else { 0.0 }
}

fn pos(m: &Matrix4<f64>) -> [f64; 3] {
    [m[(0, 3)], m[(1, 3)], m[(2, 3)]]
}

fn lifted(p: [f64; 3], dz: f64) -> [f64; 3] {
    [p[0], p[1], p[2] + dz]
}

/// Memo key of an IK query: 10 µm and 0.1 mrad resolution.
fn memo_key(arm: usize, xyz: [f64; 3], yaw: f64, down: bool) -> (usize, [i64; 4], bool) {
    (arm, [(xyz[0] * 1e5) as i64, (xyz[1] * 1e5) as i64, (xyz[2] * 1e5) as i64, (yaw * 1e4) as i64], down)
}

struct IkCache<'c> {
    arms: &'c [Arm],
    memo: HashMap<(usize, [i64; 4], bool), Option<Vec<f64>>>,
}

impl IkCache<'_> {
    /// Solves a pose near an already solved one (e.g. an approach 2 cm from its contact pose),
    /// seeding from that solution first; None when there is no solution to start from.
    fn solve_near(
        &mut self,
        arm: usize,
        xyz: [f64; 3],
        yaw: f64,
        down: bool,
        near: &Option<Vec<f64>>,
    ) -> Option<Vec<f64>> {
        let seed = near.as_ref()?;
        self.solve_seeded(arm, xyz, yaw, down, Some(seed))
    }

    fn solve(&mut self, arm: usize, xyz: [f64; 3], yaw: f64, down: bool) -> Option<Vec<f64>> {
        self.solve_seeded(arm, xyz, yaw, down, None)
    }

    /// Memoized IK: from `seed` first (if any), then from the arm's default seeds; the tool
    /// turned by 180° about its axis grips the same brick, so that yaw is tried too.
    fn solve_seeded(
        &mut self,
        arm: usize,
        xyz: [f64; 3],
        yaw: f64,
        down: bool,
        seed: Option<&Vec<f64>>,
    ) -> Option<Vec<f64>> {
        let key = memo_key(arm, xyz, yaw, down);
        if let Some(v) = self.memo.get(&key) {
            return v.clone();
        }
        let a = &self.arms[arm];
        let target = tool_pose(xyz, yaw, down);
        let alt = tool_pose(xyz, yaw + std::f64::consts::PI, down);
        let seeded =
            seed.and_then(|q| a.ik(&target, std::slice::from_ref(q)).or_else(|| a.ik(&alt, std::slice::from_ref(q))));
        let r =
            seeded.or_else(|| a.ik(&target, &a.seeds_toward(&target)).or_else(|| a.ik(&alt, &a.seeds_toward(&alt))));
        self.memo.insert(key, r.clone());
        r
    }
}

/// Why a planning problem cannot be built from a graph, cell and design.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SetupError {
    /// The design has no assembly steps.
    #[error("design {design} has no steps")]
    NoSteps {
        /// The design's name.
        design: String,
    },
    /// A robot of the graph has no kinematic model in the cell.
    #[error("no kinematic model for robot {robot}")]
    NoKinematicModel {
        /// The robot's name.
        robot: String,
    },
    /// The skill graph has no robots.
    #[error("the skill graph has no robots")]
    NoRobots,
    /// The cell has no plate to build on.
    #[error("the cell has no plate")]
    NoPlate,
    /// A brick's type is not in the cell's library.
    #[error("brick type {brick_type} is not in the library")]
    UnknownBrickType {
        /// The type id.
        brick_type: u32,
    },
}

impl<'a> Problem<'a> {
    /// Builds the problem: IK of every pick, place, support and handover pose, stability and
    /// support analysis, and all groundings of every step.
    pub fn new(
        graph: &'a SkillGraph,
        cell: &Cell,
        design: &'a Design,
        cost: &dyn CostModel,
    ) -> Result<Self, SetupError> {
        let arms: Vec<Arm> = graph
            .robots
            .iter()
            .map(|r| {
                cell.robot(&r.name)
                    .map(|m| Arm::new(m, &r.home_deg, None))
                    .ok_or_else(|| SetupError::NoKinematicModel { robot: r.name.clone() })
            })
            .collect::<Result<_, _>>()?;
        if arms.is_empty() {
            return Err(SetupError::NoRobots);
        }
        let assemble = cell.plate("assemble_plate").or_else(|| cell.plates.first()).ok_or(SetupError::NoPlate)?.clone();
        let storage = cell.plate("storage_plate").cloned().unwrap_or_else(|| assemble.clone());
        let lib = &cell.library;
        let btype = |t: u32| lib.get(t).ok_or(SetupError::UnknownBrickType { brick_type: t });

        // pickable bricks
        let mut bricks = vec![];
        for b in design.env.bricks.iter().filter(|b| !b.fixed) {
            let bt = btype(b.brick_type)?;
            let pose = to_m(&storage.brick_pose(bt, b.x, b.y, b.z, b.ori));
            bricks.push(BrickOption {
                id: bricks.len(),
                brick_type: b.brick_type,
                name: b.name.clone(),
                source: BrickSource::Storage { x: b.x, y: b.y, z: b.z, ori: b.ori },
                pose,
                station: false,
                capacity: 1,
            });
        }
        let n_storage = bricks.len();
        for s in &design.env.stations {
            let bt = btype(s.brick_type)?;
            let pose = to_m(&storage.brick_pose(bt, s.x, s.y, s.z, s.ori));
            bricks.push(BrickOption {
                id: bricks.len(),
                brick_type: s.brick_type,
                name: s.name.clone(),
                source: BrickSource::Station { station: s.name.clone(), x: s.x, y: s.y, serial: 0 },
                pose,
                station: true,
                capacity: s.capacity,
            });
        }
        let storage_yaw = |b: &BrickOption| -> f64 {
            match &b.source {
                BrickSource::Storage { ori, .. } => yaw_of(&storage, *ori),
                BrickSource::Station { .. } => yaw_of(&storage, 0),
            }
        };

        let mut ik = IkCache { arms: &arms, memo: HashMap::new() };
        // pick reachability per (arm, brick)
        let mut pick_q: Vec<Vec<Option<ApproachContact>>> = vec![vec![None; bricks.len()]; arms.len()];
        for (ai, row) in pick_q.iter_mut().enumerate() {
            for b in &bricks {
                let p = pos(&b.pose);
                let y = storage_yaw(b);
                let qp = ik.solve(ai, p, y, true);
                if let (Some(qa), Some(qp)) = (ik.solve_near(ai, lifted(p, APPROACH_M), y, true, &qp), qp) {
                    row[b.id] = Some((qa, qp));
                }
            }
        }
        // handover: the receiver at the Handover policy's receive_q, the giver facing it
        let receive_deg: Option<Vec<f64>> = graph
            .skill(skill::HANDOVER)
            .and_then(|s| s.default_policy())
            .and_then(|p| p.params.get("receive_q"))
            .and_then(|v| v.as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).collect()));

        // occupancy: fixed bricks are part of the structure from the start
        let mut occ: HashMap<(i64, i64, i64), u32> = HashMap::new();
        for b in design.env.bricks.iter().filter(|b| b.fixed) {
            if let Ok(bt) = btype(b.brick_type) {
                for (x, y) in footprint(bt, b.x, b.y, b.ori) {
                    occ.insert((x, y, b.z), 0);
                }
            }
        }
        let ctx = StepCtx {
            graph,
            design,
            cost,
            arms: &arms,
            assemble: &assemble,
            lib,
            bricks: &bricks,
            pick_q: &pick_q,
            receive_deg: receive_deg.as_deref(),
        };
        let mut steps = vec![];
        for s in &design.task.steps {
            steps.push(ctx.step(s, &mut occ, &mut ik)?);
        }
        let conflicts = (0..steps.len())
            .map(|j| {
                (0..j)
                    .filter(|&i| {
                        crate::tpg::conflict(&steps[i].cells, steps[i].target.z, &steps[j].cells, steps[j].target.z)
                            .is_some()
                    })
                    .collect()
            })
            .collect();
        Ok(Problem { graph, design, arms, bricks, n_storage, steps, conflicts })
    }
}

/// Where a step's brick goes and what holds the structure: the poses per arm.
struct StepPoses {
    /// The brick is pressed up from below after a handover.
    place_up: bool,
    /// Where the other arm supports the structure, if it does.
    support: Option<SupportPose>,
    /// The support was added by the planner (an overhanging press point).
    by_planner: bool,
    /// Per arm: approach and contact IK of the placement, and its position.
    place: Vec<Option<PoseSolution>>,
    /// Per arm: approach and contact IK of the support, and its position.
    support_q: Vec<Option<PoseSolution>>,
}

/// What the analysis of every step shares: the cell, the bricks and where each arm can pick them.
struct StepCtx<'a, 'g> {
    graph: &'g SkillGraph,
    design: &'g Design,
    cost: &'a dyn CostModel,
    arms: &'a [Arm],
    assemble: &'a Plate,
    lib: &'a LegoLibrary,
    bricks: &'a [BrickOption],
    pick_q: &'a [Vec<Option<ApproachContact>>],
    receive_deg: Option<&'a [f64]>,
}

impl StepCtx<'_, '_> {
    /// One step: collision with the structure, stability, support, the poses per arm, and every
    /// grounding per robot assignment and brick. `occ` gains the step's cells.
    fn step(
        &self,
        s: &AssemblyStep,
        occ: &mut HashMap<(i64, i64, i64), u32>,
        ik: &mut IkCache,
    ) -> Result<StepInfo, SetupError> {
        let (graph, arms, assemble, lib, bricks) = (self.graph, self.arms, self.assemble, self.lib, self.bricks);
        let btype = |t: u32| lib.get(t).ok_or(SetupError::UnknownBrickType { brick_type: t });
        let bt = btype(s.brick_type)?;
        let cells = footprint(bt, s.x, s.y, s.ori);
        let target = Target { x: s.x, y: s.y, z: s.z, ori: s.ori };
        let mut info = StepInfo {
            index: s.index,
            target,
            brick_type: s.brick_type,
            cells: cells.clone(),
            label: bt.label(),
            groundings: vec![],
            infeasible: None,
            note: None,
        };
        let label = bt.label();
        // collision with the structure
        if let Some((x, y)) = cells.iter().find(|(x, y)| occ.contains_key(&(*x, *y, s.z))) {
            let by = occ[&(*x, *y, s.z)];
            info.infeasible = Some(format!(
                "target cell ({x}, {y}, layer {}) is already occupied by {}",
                s.z,
                if by == 0 { "a fixed brick".to_string() } else { format!("step {by}") }
            ));
        }
        // stability: connected through ≥ 1 stud below (or above, for place-up), or on the plate
        let below: HashSet<(i64, i64)> =
            cells.iter().copied().filter(|(x, y)| s.z == 1 || occ.contains_key(&(*x, *y, s.z - 1))).collect();
        let above = cells.iter().filter(|(x, y)| occ.contains_key(&(*x, *y, s.z + 1))).count();
        let place_up = s.manipulation == Manipulation::HandoverPlaceUp;
        if info.infeasible.is_none() && below.is_empty() && (above == 0 || !place_up) {
            info.infeasible =
                Some(format!("the {label} brick would float: no stud connects it to the plate or a placed brick"));
        }
        let mut support = s.support;
        let mut by_planner = false;
        if support.is_none()
            && !place_up
            && s.z > 1
            && !below.contains(&(s.press.x, s.press.y))
            && cells.contains(&(s.press.x, s.press.y))
        {
            support = Some(SupportPose { x: s.press.x, y: s.press.y, z: s.z - 1, ori: s.ori });
            by_planner = true;
            info.note = Some(format!(
                "step {}: the press point ({}, {}) overhangs with nothing below: the planner added a support at ({}, {}, layer {})",
                s.index,
                s.press.x,
                s.press.y,
                s.press.x,
                s.press.y,
                s.z - 1
            ));
        }
        for (x, y) in &cells {
            occ.insert((*x, *y, s.z), s.index);
        }
        if info.infeasible.is_some() {
            return Ok(info);
        }
        let meta_name = if place_up {
            meta::PICK_HANDOVER_AND_PLACE
        } else if support.is_some() {
            meta::PICK_AND_PLACE_WITH_SUPPORT
        } else {
            meta::PICK_AND_PLACE
        };
        let Some(meta) = graph.meta_skill(meta_name) else {
            info.infeasible = Some(format!("the skill graph has no meta skill {meta_name}"));
            return Ok(info);
        };
        if meta.roles.len() > arms.len() {
            info.infeasible =
                Some(format!("{meta_name} needs {} robots, the cell has {}", meta.roles.len(), arms.len()));
            return Ok(info);
        }
        // place poses per arm
        let tpose = to_m(&assemble.brick_pose(bt, s.x, s.y, s.z, s.ori));
        let tp = pos(&tpose);
        let tyaw = yaw_of(assemble, s.ori);
        let place: Vec<Option<PoseSolution>> = (0..arms.len())
            .map(|ai| {
                if place_up {
                    let p = lifted(tp, -BRICK_HEIGHT);
                    let qc = ik.solve(ai, p, tyaw, false);
                    Some((ik.solve_near(ai, lifted(p, -APPROACH_M), tyaw, false, &qc)?, qc?, p))
                } else {
                    let qc = ik.solve(ai, tp, tyaw, true);
                    Some((ik.solve_near(ai, lifted(tp, APPROACH_M), tyaw, true, &qc)?, qc?, tp))
                }
            })
            .collect();
        let support_q: Vec<Option<PoseSolution>> = (0..arms.len())
            .map(|ai| {
                let sp = support?;
                let sb = lib.get(12).unwrap_or(bt);
                let p = pos(&to_m(&assemble.brick_pose(sb, sp.x, sp.y, sp.z.max(1), sp.ori.min(1))));
                let y = yaw_of(assemble, sp.ori.min(1));
                let qc = ik.solve(ai, p, y, true);
                Some((ik.solve_near(ai, lifted(p, APPROACH_M), y, true, &qc)?, qc?, p))
            })
            .collect();
        let mut reasons: BTreeMap<String, ()> = BTreeMap::new();
        let candidates: Vec<&BrickOption> = bricks.iter().filter(|b| b.brick_type == s.brick_type).collect();
        if candidates.is_empty() {
            info.infeasible = Some(format!("no {label} brick (type {}) in storage or at a station", s.brick_type));
            return Ok(info);
        }
        let assignments: Vec<Vec<usize>> = if meta.roles.len() == 1 {
            (0..arms.len()).map(|a| vec![a]).collect()
        } else {
            let mut v = vec![];
            for a in 0..arms.len() {
                for b in 0..arms.len() {
                    if a != b {
                        v.push(vec![a, b]);
                    }
                }
            }
            v
        };
        let poses = StepPoses { place_up, support, by_planner, place, support_q };
        for asg in &assignments {
            match self.ground(s, meta, asg, &poses, &candidates, &label) {
                Ok(g) => info.groundings.extend(g),
                Err(why) => {
                    reasons.insert(why, ());
                }
            }
        }
        let place = poses.place;
        if info.groundings.is_empty() {
            let names: Vec<&str> = arms.iter().map(|a| a.name.as_str()).collect();
            let all_unreachable = (0..arms.len()).all(|a| place[a].is_none());
            info.infeasible = Some(if all_unreachable {
                format!("target unreachable for {}", names.join(" and "))
            } else {
                reasons.keys().cloned().collect::<Vec<_>>().join("; ")
            });
        }
        info.groundings.sort_by(|a, b| a.total_s().total_cmp(&b.total_s()));
        Ok(info)
    }

    /// The groundings of step `s` with robot assignment `asg`, one per brick the picker reaches,
    /// or why there are none.
    fn ground(
        &self,
        s: &AssemblyStep,
        meta: &MetaSkill,
        asg: &[usize],
        poses: &StepPoses,
        candidates: &[&BrickOption],
        label: &str,
    ) -> Result<Vec<Grounding>, String> {
        let (graph, design, cost, arms, pick_q, receive_deg) =
            (self.graph, self.design, self.cost, self.arms, self.pick_q, self.receive_deg);
        let StepPoses { place_up, support, by_planner, place, support_q } = poses;
        let (place_up, support, by_planner) = (*place_up, *support, *by_planner);
        let (primary, helper) = (asg[0], asg.get(1).copied());
        let picker = if place_up { helper.unwrap_or(primary) } else { primary };
        let Some(pl) = &place[primary] else {
            return Err(format!("target unreachable for {}", arms[primary].name));
        };
        let sup = match (support, helper) {
            (Some(_), Some(h)) => match &support_q[h] {
                Some(x) => Some(x.clone()),
                None => {
                    return Err(format!("support pose unreachable for {}", arms[h].name));
                }
            },
            _ => None,
        };
        // handover goals
        let handover = if place_up {
            let h = helper.expect("handover has two roles");
            let recv: Vec<f64> = match &receive_deg {
                Some(d) if d.len() >= arms[primary].dof() => {
                    d.iter().take(arms[primary].dof()).map(|x| x.to_radians()).collect()
                }
                _ => arms[primary].home.clone(),
            };
            let t = arms[primary].fk(&recv);
            let z = nalgebra::Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)]);
            let gap = 0.01;
            let meet = [t[(0, 3)] + z[0] * gap, t[(1, 3)] + z[1] * gap, t[(2, 3)] + z[2] * gap];
            let heading = (-z[1]).atan2(-z[0]);
            let target = horizontal_pose(meet, heading);
            let a = &arms[h];
            match a.ik(&target, &a.seeds_toward(&target)) {
                Some(qg) if arms[primary].within_limits(&recv) => Some((recv, qg, meet)),
                _ => {
                    return Err(format!("handover pose unreachable for {}", arms[h].name));
                }
            }
        } else {
            None
        };
        let mut any_brick = false;
        let mut groundings = vec![];
        for b in candidates {
            let Some((qa, qp)) = &pick_q[picker][b.id] else { continue };
            any_brick = true;
            let g = draft(
                &design.name,
                graph,
                meta,
                cost,
                arms,
                asg,
                s.index,
                s.z,
                support.is_some(),
                b,
                (qa, qp, pos(&b.pose)),
                pl,
                sup.as_ref(),
                handover.as_ref(),
            );
            let mut g = g;
            g.support = support;
            g.support_by_planner = by_planner;
            groundings.push(g);
        }
        if !any_brick {
            return Err(format!("no reachable {label} brick for {}", arms[picker].name));
        }
        Ok(groundings)
    }
}

fn to_m(t: &schema::lego::Transform) -> Matrix4<f64> {
    crate::kin::to_matrix(t)
}

/// Drafts the actions of one grounding by walking the meta skill's steps. One walk: each step's
/// goal depends on the steps before it (the last contact) and after it (the next own skill).
#[allow(clippy::too_many_arguments, clippy::too_many_lines)]
fn draft(
    design: &str,
    graph: &SkillGraph,
    meta: &MetaSkill,
    cost: &dyn CostModel,
    arms: &[Arm],
    asg: &[usize],
    step_index: u32,
    layer: i64,
    supported: bool,
    brick: &BrickOption,
    pick: (&Vec<f64>, &Vec<f64>, [f64; 3]),
    place: &(Vec<f64>, Vec<f64>, [f64; 3]),
    support: Option<&(Vec<f64>, Vec<f64>, [f64; 3])>,
    handover: Option<&(Vec<f64>, Vec<f64>, [f64; 3])>,
) -> Grounding {
    let mut q: Vec<Vec<f64>> = asg.iter().map(|a| arms[*a].home.clone()).collect();
    let mut last_contact: Vec<Option<&str>> = vec![None; asg.len()];
    let mut actions = vec![];
    let handover_at = meta.steps.iter().position(|s| s.skill == skill::HANDOVER);
    for (k, st) in meta.steps.iter().enumerate() {
        let role = st.role.min(asg.len() - 1);
        let arm = asg[role];
        let skill = graph.skill(&st.skill);
        let policy = skill.and_then(|s| s.default_policy()).map(|p| p.id.clone()).unwrap_or_else(|| "default".into());
        let next_own = meta.steps[k + 1..]
            .iter()
            .find(|n| n.role == st.role && !n.skill.starts_with(skill::TRANSIT))
            .map(|n| n.skill.as_str());
        let next_transit_own = meta.steps[k + 1..]
            .iter()
            .take_while(|n| n.skill.starts_with(skill::TRANSIT) || n.role != st.role)
            .any(|n| n.role == st.role && n.skill.starts_with(skill::TRANSIT));
        let (goal, gq, xyz): (String, Vec<f64>, Option<[f64; 3]>) = if st.skill == skill::TRANSIT {
            let receiver = handover_at.is_some_and(|h| k < h && meta.steps[h].role != st.role)
                && next_own.is_some_and(|n| n != skill::HANDOVER);
            if let (true, None, Some(h)) = (receiver, last_contact[role], handover) {
                ("receive".into(), h.0.clone(), None)
            } else if next_transit_own && last_contact[role] == Some(skill::PICK) {
                ("pick_retreat".into(), pick.0.clone(), Some([pick.2[0], pick.2[1], pick.2[2] + APPROACH_M]))
            } else if next_transit_own && last_contact[role].is_some() {
                ("home".into(), arms[arm].home.clone(), None)
            } else {
                match next_own {
                    Some(skill::PICK) => {
                        ("pick_approach".into(), pick.0.clone(), Some([pick.2[0], pick.2[1], pick.2[2] + APPROACH_M]))
                    }
                    Some(skill::PLACE_DOWN) => (
                        "place_approach".into(),
                        place.0.clone(),
                        Some([place.2[0], place.2[1], place.2[2] + APPROACH_M]),
                    ),
                    Some(skill::PLACE_UP) => (
                        "place_up_approach".into(),
                        place.0.clone(),
                        Some([place.2[0], place.2[1], place.2[2] - APPROACH_M]),
                    ),
                    Some(s) if s.starts_with("Support") => match support {
                        Some(sp) => {
                            ("support_approach".into(), sp.0.clone(), Some([sp.2[0], sp.2[1], sp.2[2] + APPROACH_M]))
                        }
                        None => ("support_approach".into(), place.0.clone(), None),
                    },
                    Some(skill::HANDOVER) => match handover {
                        Some(h) => ("handover".into(), h.1.clone(), Some(h.2)),
                        None => ("home".into(), arms[arm].home.clone(), None),
                    },
                    _ => ("home".into(), arms[arm].home.clone(), None),
                }
            }
        } else {
            last_contact[role] = Some(match st.skill.as_str() {
                skill::PICK => skill::PICK,
                skill::HANDOVER => skill::HANDOVER,
                s if s.starts_with("Place") => "Place",
                s if s.starts_with("Support") => "Support",
                _ => "Other",
            });
            match st.skill.as_str() {
                skill::PICK => ("pick".into(), pick.1.clone(), Some(pick.2)),
                skill::PLACE_DOWN => ("place".into(), place.1.clone(), Some(place.2)),
                skill::PLACE_UP => ("place_up".into(), place.1.clone(), Some(place.2)),
                s if s.starts_with("Support") => match support {
                    Some(sp) => ("support".into(), sp.1.clone(), Some(sp.2)),
                    None => ("support".into(), q[role].clone(), None),
                },
                skill::HANDOVER => ("handover".into(), q[role].clone(), handover.map(|h| h.2)),
                _ => (st.skill.to_ascii_lowercase(), q[role].clone(), None),
            }
        };
        let motion = arms[arm].move_time(&q[role], &gq, 1.0) - 0.4;
        let handles = matches!(st.skill.as_str(), skill::PICK | skill::PLACE_DOWN | skill::PLACE_UP | skill::HANDOVER);
        let zone_goal = |g: &str| g.starts_with("place") || g.starts_with("support");
        let near = zone_goal(&goal) || actions.last().is_some_and(|p: &ActionDraft| zone_goal(&p.goal));
        let ctx = SkillContext {
            design,
            skill: &st.skill,
            meta_skill: &meta.name,
            robot: &arms[arm].name,
            policy: &policy,
            brick: handles.then_some(brick.name.as_str()),
            brick_type: brick.brick_type,
            brick_uses: 0,
            layer,
            supported,
            step_index,
            motion_s: motion.max(0.0),
            goal: &goal,
            near_structure: near,
        };
        let duration_s = cost.duration_s(&ctx);
        let nominal_s = crate::cost::nominal_duration_s(&ctx);
        let p_fail = cost.p_fail(&ctx);
        let zone = goal.starts_with("place") || goal.starts_with("support");
        actions.push(ActionDraft {
            skill: st.skill.clone(),
            index_in_meta: k,
            role,
            arm,
            policy,
            goal,
            q: gq.clone(),
            xyz,
            duration_s,
            p_fail,
            in_plate_zone: zone,
            handles_brick: handles,
            leaving: false,
            nominal_s,
            near_structure: near,
        });
        q[role] = gq;
    }
    // leaving transits: the first transit of a robot after it worked over the structure
    let mut was_in = vec![false; asg.len()];
    for a in actions.iter_mut() {
        let transit = a.skill.starts_with(skill::TRANSIT);
        a.leaving = transit && !a.in_plate_zone && was_in[a.role];
        was_in[a.role] = a.in_plate_zone;
    }
    let names: Vec<(&str, &str)> = actions.iter().map(|a| (a.skill.as_str(), arms[a.arm].name.as_str())).collect();
    let couplings =
        crate::coupling::couplings(graph, &meta.name, step_index, &names).into_iter().map(|c| (c.from, c.to)).collect();
    let zone_lb_s = actions.iter().filter(|a| a.skill.starts_with("Place")).map(|a| a.duration_s).sum();
    let total_s = actions.iter().map(|a| a.duration_s).sum();
    let r = actions.iter().map(|a| risk(a.p_fail)).sum();
    Grounding {
        meta: meta.name.clone(),
        arms: asg.to_vec(),
        brick: brick.id,
        support: None,
        support_by_planner: false,
        actions,
        couplings,
        zone_lb_s,
        total_s,
        risk: r,
    }
}
