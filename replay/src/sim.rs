//! Execution of a plan on the simulated cell, logged through the recorder.
//!
//! Two passes. The *outcome pass* walks the plan in order (a valid linearization of its TPG):
//! for every action it samples the actual duration (per motion planner and context for
//! transits), draws success from the hidden failure model (wear, calibration drift, height,
//! handover), decides whether the failure is noticed (force checks, perception skills), retries
//! or aborts, lets undetected defects collapse the structure later, and evaluates pre- and
//! post-conditions on the simulated state. The *schedule pass* places the attempts in time —
//! one after another (sequential) or by the TPG's longest path with the actual durations —
//! and the signals (joint states, wrenches, commands, perception) are generated on that
//! timeline at the configured rate and written in time order.

use crate::world::{FailureInputs, WorldConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, LogNormal, Normal};
use schema::design::Design;
use schema::graph::SkillGraph;
use schema::log::context as key;
use schema::log::{
    self, reason, ConditionResult, InvocationInfo, InvocationKind, JointCommand, JointState, JointStates, LogLevel,
    Outcome, Perception, Timestamp, Vector3, Wrench,
};
use schema::plan::{Plan, PlanAction, STRUCTURE_CHECK};
use schema::recorder::{Recorder, RecorderError, RecorderOptions, RunAttachments, RunEnd, RunInfo};
use schema::vocab::skill;
use serde_json::{json, Map};
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::io::{Seek, Write};

pub use schema::vocab::Mode;

/// What the executor asks before a transit: the algorithm to use in this context.
#[derive(Debug, Clone)]
pub struct TransitQuery<'a> {
    /// Executing robot.
    pub robot: &'a str,
    /// The transit goes into or out of the region over a structure at layer ≥ 3.
    pub cluttered: bool,
    /// The move goes into or out of the region over the structure.
    pub near_structure: bool,
    /// Target layer of the step.
    pub layer: i64,
    /// The transit skill's policies (algorithms) in the skill graph.
    pub options: &'a [String],
}

/// The executor's online advisors: transit algorithm selection (a bandit) and calibration
/// correction (a filter over the perception system's tool-offset estimates). The executor knows
/// this trait only; the evaluators implement it and the CLI wires them in.
pub trait Advisor {
    /// The algorithm for this transit, or `None` to keep the plan's policy.
    fn transit_policy(&mut self, q: &TransitQuery) -> Option<String>;
    /// Correction (mm, x and y) to subtract from `robot`'s tool offset before a placement, at
    /// time `t_s` of the run's execution clock (the sum of executed attempt durations).
    fn correction_mm(&mut self, robot: &str, t_s: f64) -> [f64; 2];
    /// A tool-offset estimate (mm) the wrist camera made after a pick at time `t_s`.
    fn observe_offset(&mut self, robot: &str, t_s: f64, measured_mm: [f64; 2]);
    /// How a transit went: its algorithm, success and duration relative to the nominal one.
    fn observe_transit(&mut self, _q: &TransitQuery, _policy: &str, _success: bool, _ratio: f64) {}
    /// Name and version, logged in the run tags.
    fn name(&self) -> String;
}

/// No advice: the plan's policies, no correction.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoAdvisor;

impl Advisor for NoAdvisor {
    fn transit_policy(&mut self, _: &TransitQuery) -> Option<String> {
        None
    }
    fn correction_mm(&mut self, _: &str, _: f64) -> [f64; 2] {
        [0.0, 0.0]
    }
    fn observe_offset(&mut self, _: &str, _: f64, _: [f64; 2]) {}
    fn name(&self) -> String {
        String::new()
    }
}

/// One run to simulate.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// Seed of this run.
    pub seed: u64,
    /// Index of the run within its world (wear and calibration drift accumulate over runs).
    pub run_index: u32,
    /// Executor.
    pub mode: Mode,
}

/// What happened in a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Run id.
    pub run_id: String,
    /// Success, or failure.
    pub outcome: Outcome,
    /// Bricks correctly placed before the run ended.
    pub survival_length: u32,
    /// Steps in the task.
    pub steps_total: u32,
    /// Why the run ended.
    pub reason: String,
    /// Simulated duration (s).
    pub makespan_s: f64,
    /// Atomic invocations (attempts) executed.
    pub attempts: u32,
    /// Failed attempts.
    pub failures: u32,
    /// AnomalyCheck alarms that found a defect, which the intervention repaired.
    pub repairs: u32,
    /// AnomalyCheck alarms over an intact structure: each paused the run for the intervention all
    /// the same (`detection.repair_s`) and repaired nothing.
    pub false_alarms: u32,
    /// Messages written.
    pub messages: u64,
}

/// Errors of a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The recorder failed.
    #[error(transparent)]
    Recorder(#[from] RecorderError),
    /// The plan cannot be executed as given.
    #[error("{0}")]
    Plan(String),
}

#[derive(Debug, Clone)]
struct Attempt {
    action: usize,
    attempt: u32,
    duration_s: f64,
    outcome: Outcome,
    failure_mode: Option<String>,
    detected: Option<bool>,
    pre: Vec<ConditionResult>,
    post: Vec<ConditionResult>,
    offset_mm: [f64; 2],
    correction_mm: [f64; 2],
    measured_mm: Option<[f64; 2]>,
    policy: String,
    verified: bool,
    brick_uses: u32,
    cluttered: bool,
    /// An AnomalyCheck's alarm: the steps whose defects the intervention repaired (empty: a false
    /// alarm); None when the check found nothing or the action is not a structure check.
    alarm: Option<Vec<u32>>,
    /// The brick handled (the step's spare after a reallocation).
    brick: Option<String>,
    /// The Pick's joint goal when it differs from the plan's (a spare brick's).
    goal_joints: Option<Vec<f64>>,
    /// This failed pick moved the step to this spare brick.
    reallocated_to: Option<String>,
    /// The check verifying this attempt raised an alarm on its last attempt and deferred to the
    /// step's structure check: the attempt went ahead (`schema::plan::DEFERRING_CHECKS`).
    deferred: Option<String>,
    /// A per-action check whose alarm on the attempt it verified was deferred (its reading flags).
    flagged: bool,
    // filled by the schedule pass
    start_s: f64,
}

#[derive(Default)]
struct State {
    holding: HashMap<String, String>,
    picked: HashSet<String>,
    placed: HashSet<u32>,
    supported: HashSet<u32>,
    at: HashMap<String, String>,
    defects: u32,
}

impl State {
    fn eval(&self, c: &schema::condition::Condition) -> bool {
        let a = |i: usize| c.args.get(i).map(String::as_str).unwrap_or("");
        let v = match c.predicate.as_str() {
            "gripper_empty" => !self.holding.contains_key(a(0)),
            "holding" => self.holding.get(a(0)).is_some_and(|b| b == a(1)),
            "in_storage" => !self.picked.contains(a(0)),
            "at" => self.at.contains_key(a(0)),
            "at_home" => self.at.get(a(0)).is_none_or(|g| g == "home"),
            "placed" => a(0).parse().is_ok_and(|s| self.placed.contains(&s)),
            "supported" => a(0).parse().is_ok_and(|s| self.supported.contains(&s)),
            "no_anomaly" => self.defects == 0,
            _ => true, // reachable, stable, verified_*: established by planning or by the check itself
        };
        v != c.negated
    }

    fn apply(&mut self, c: &schema::condition::Condition, goal: &str) {
        let a = |i: usize| c.args.get(i).cloned().unwrap_or_default();
        match (c.predicate.as_str(), c.negated) {
            ("holding", false) => {
                self.holding.insert(a(0), a(1));
            }
            ("holding", true) if self.holding.get(&a(0)) == Some(&a(1)) => {
                self.holding.remove(&a(0));
            }
            ("gripper_empty", false) => {
                self.holding.remove(&a(0));
            }
            ("in_storage", true) => {
                self.picked.insert(a(0));
            }
            ("placed", false) => {
                if let Ok(s) = a(0).parse() {
                    self.placed.insert(s);
                }
            }
            ("supported", false) => {
                if let Ok(s) = a(0).parse() {
                    self.supported.insert(s);
                }
            }
            ("at", false) => {
                self.at.insert(a(0), goal.to_string());
            }
            _ => {}
        }
    }
}

/// Grounds `conds` with `bind` and evaluates them on `state`.
fn check_all(
    conds: &[schema::condition::Condition],
    bind: &dyn Fn(&schema::condition::Condition) -> schema::condition::Condition,
    state: &State,
) -> Vec<ConditionResult> {
    conds
        .iter()
        .map(|c| {
            let b = bind(c);
            ConditionResult { name: b.to_string(), passed: state.eval(&b), value: None }
        })
        .collect()
}

fn lognormal(rng: &mut ChaCha8Rng, mean: f64, cv: f64) -> f64 {
    if cv <= 0.0 {
        return mean;
    }
    let s2 = (1.0 + cv * cv).ln();
    let mu = mean.ln() - s2 / 2.0;
    LogNormal::new(mu, s2.sqrt()).map(|d| d.sample(rng)).unwrap_or(mean)
}

fn normal(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    if sigma <= 0.0 {
        return 0.0;
    }
    Normal::new(0.0, sigma).map(|d| d.sample(rng)).unwrap_or(0.0)
}

/// A storage brick's state at the start of a run: previous uses and times replaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BrickState {
    /// Previous uses (the run's picks add to it).
    pub uses: u32,
    /// Times the brick was replaced by a new one (`brick_serial`): `wear.replaced`, plus the swaps
    /// of the maintenance rule `wear.replace_after_uses` up to this run.
    pub serial: u32,
}

/// The storage bricks of `design` at the start of run `run_index`, by name (from the world seed;
/// what the cell's inventory knows).
pub fn brick_states(world: &WorldConfig, design: &Design, run_index: u32) -> BTreeMap<String, BrickState> {
    let mut rng = ChaCha8Rng::seed_from_u64(world.world_seed);
    let mut names: Vec<&str> = design.env.bricks.iter().map(|b| b.name.as_str()).collect();
    names.sort();
    names
        .iter()
        .map(|n| {
            // drawn for every brick, replaced or not, so a replacement leaves the others' wear alone
            let drawn = rng.random_range(0..=world.wear.max_initial_uses);
            let serial = world.wear.replaced.get(&design.name).and_then(|r| r.get(*n)).copied().unwrap_or(0);
            let first = if serial > 0 { 0 } else { drawn };
            (n.to_string(), maintained(first, run_index, serial, world.wear.replace_after_uses))
        })
        .collect()
}

/// A brick with `first` uses at run 0 and `serial`, at run `k` under the maintenance rule `limit`:
/// swapped before the first run it would start with `limit` uses, then every `limit` runs.
fn maintained(first: u32, k: u32, serial: u32, limit: Option<u32>) -> BrickState {
    match limit.filter(|l| *l > 0) {
        Some(l) if first + k >= l => {
            let age = k - l.saturating_sub(first);
            BrickState { uses: age % l, serial: serial + 1 + age / l }
        }
        _ => BrickState { uses: first + k, serial },
    }
}

/// Persistent state of the world at the start of run `run_index`: the storage bricks (uses,
/// serial) and per-robot calibration offsets (mm), from the world seed.
fn world_state(
    world: &WorldConfig,
    design: &Design,
    robots: &[String],
    run_index: u32,
) -> (BTreeMap<String, BrickState>, Vec<[f64; 2]>) {
    let wear = brick_states(world, design, run_index);
    // the arms' calibration belongs to the cell, not to what it builds: its own stream, so every
    // design run at the same run index meets the same offsets
    let mut rng = ChaCha8Rng::seed_from_u64(mix(world.world_seed ^ 0xca1b_0ff5));
    let mut offsets: Vec<[f64; 2]> = robots
        .iter()
        .map(|_| {
            [normal(&mut rng, world.calibration.initial_sigma_mm), normal(&mut rng, world.calibration.initial_sigma_mm)]
        })
        .collect();
    for _ in 0..run_index {
        for o in offsets.iter_mut() {
            o[0] += normal(&mut rng, world.calibration.drift_per_run_mm);
            o[1] += normal(&mut rng, world.calibration.drift_per_run_mm);
        }
    }
    (wear, offsets)
}

fn is_contact(skill: &str) -> bool {
    schema::vocab::Skill::parse(skill).is_some_and(schema::vocab::Skill::is_contact)
}

/// Simulates `plan` and writes its log to `w`, with the plan's policies and no calibration
/// correction. Deterministic in (world, plan, spec).
pub fn simulate<W: Write + Seek>(
    w: W,
    graph: &SkillGraph,
    design: &Design,
    plan: &Plan,
    world: &WorldConfig,
    spec: &RunSpec,
) -> Result<RunResult, SimError> {
    simulate_with(w, graph, design, plan, world, spec, &mut NoAdvisor)
}

/// Simulates `plan` with `advisor` choosing transit algorithms and correcting calibration.
/// Deterministic in (world, plan, spec, advisor state).
///
/// Not yet split (issue 42): its outcome, schedule and emission passes share the run's state in
/// some forty locals, and splitting them needs that state as a type of its own first.
#[allow(clippy::too_many_lines)]
pub fn simulate_with<W: Write + Seek>(
    w: W,
    graph: &SkillGraph,
    design: &Design,
    plan: &Plan,
    world: &WorldConfig,
    spec: &RunSpec,
    advisor: &mut dyn Advisor,
) -> Result<RunResult, SimError> {
    if spec.mode == Mode::Tpg && plan.tpg.is_none() {
        return Err(SimError::Plan(
            "the plan has no TPG: plan it with `skillbase plan` (which builds one) or use --mode seq".into(),
        ));
    }
    let robots: Vec<String> = graph.robots.iter().map(|r| r.name.clone()).collect();
    let robot_index = |name: &str| robots.iter().position(|r| r == name);
    for a in &plan.actions {
        if robot_index(&a.robot).is_none() {
            return Err(SimError::Plan(format!(
                "action {} ({}) names robot {:?}, which is not in the skill graph",
                a.id, a.skill, a.robot
            )));
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(mix(mix(spec.seed) ^ u64::from(spec.run_index)));
    let (wear, mut offsets) = world_state(world, design, &robots, spec.run_index);
    let f = &world.failure;
    let d = &world.detection;
    let mut meas_rng = ChaCha8Rng::seed_from_u64(mix(mix(spec.seed ^ 0x0ff5_e7ed) ^ u64::from(spec.run_index)));
    let mut clock = 0.0f64; // execution clock: the sum of executed attempt durations (drift follows it)
    let transit_options: Vec<String> =
        graph.skill(skill::TRANSIT).map(|s| s.policies.iter().map(|p| p.id.clone()).collect()).unwrap_or_default();

    // ---- outcome pass ----
    let mut state = State::default();
    let mut attempts: Vec<Attempt> = vec![];
    let mut step_ok: BTreeMap<u32, bool> = BTreeMap::new();
    let mut step_brick: HashMap<u32, String> = HashMap::new();
    let mut ended: Option<String> = None;
    let mut uses_this_run: HashMap<String, u32> = HashMap::new();
    // steps holding an undetected defect, and how many AnomalyCheck alarms repaired one
    let mut defect_steps: BTreeSet<u32> = BTreeSet::new();
    let (mut repairs, mut false_alarms) = (0u32, 0u32);
    // spare bricks already reallocated this run (steps share the pool; each brick serves once)
    let mut spent: HashSet<String> = HashSet::new();
    'steps: for step in &plan.steps {
        let mut ok = true;
        // the step's brick: the planned one until a detected pick failure reallocates a spare
        let mut brick_now = step.brick.clone();
        let mut pick_joints: Option<Vec<f64>> = None;
        let target_z = step.target.z;
        let peer_of = |r: &str| step.robots.iter().find(|x| *x != r).cloned().unwrap_or_else(|| r.to_string());
        let mut i = 0;
        while i < step.actions.len() {
            let act: &PlanAction = &plan.actions[step.actions[i]];
            // a perception check right after this action verifies it
            let check =
                step.actions.get(i + 1).map(|&n| &plan.actions[n]).filter(|n| n.inserted && n.skill != STRUCTURE_CHECK);
            // a structure check closes the step after this action
            let closed = step.actions[i + 1..].iter().any(|&n| plan.actions[n].skill == STRUCTURE_CHECK);
            let skill = graph.skill(&act.skill);
            let ri = robot_index(&act.robot).expect("every action's robot was checked against the graph");
            let me = act.robot.clone();
            let peer = peer_of(&me);
            let bind_brick = |c: &schema::condition::Condition, brick: &str| {
                let (me, peer, brick, st) = (me.clone(), peer.clone(), brick.to_string(), step.step_index.to_string());
                let mut c = c.rename_robots(&|v| if v == "peer" { peer.clone() } else { me.clone() });
                for a in c.args.iter_mut() {
                    if a == "brick" {
                        *a = brick.clone();
                    } else if a == "step" {
                        *a = st.clone();
                    }
                }
                c
            };
            let prev_goal = if i > 0 { plan.actions[step.actions[i - 1]].goal.clone() } else { String::new() };
            let cluttered = target_z >= 3
                && (act.goal.starts_with("place")
                    || act.goal.starts_with("support")
                    || prev_goal.starts_with("place")
                    || prev_goal.starts_with("support"));
            let mut attempt = 0u32;
            loop {
                let brick = act.brick.as_ref().map(|_| brick_now.clone());
                let bind = |c: &schema::condition::Condition| bind_brick(c, &brick_now);
                let pre = skill.map(|s| check_all(&s.pre, &bind, &state)).unwrap_or_default();
                let uses = brick
                    .as_ref()
                    .map(|b| wear.get(b).map(|w| w.uses).unwrap_or(0) + uses_this_run.get(b).copied().unwrap_or(0))
                    .unwrap_or(0);
                let off = offsets[ri];
                let places = act.skill.starts_with("Place");
                let corr = if places { advisor.correction_mm(&me, clock) } else { [0.0, 0.0] };
                let res = [off[0] - corr[0], off[1] - corr[1]];
                let off_mm = (res[0] * res[0] + res[1] * res[1]).sqrt();
                let policy = if act.skill == skill::TRANSIT {
                    advisor
                        .transit_policy(&TransitQuery {
                            robot: &me,
                            cluttered,
                            near_structure: act.near_structure,
                            layer: target_z,
                            options: &transit_options,
                        })
                        .filter(|p| transit_options.contains(p))
                        .unwrap_or_else(|| act.policy.clone())
                } else {
                    act.policy.clone()
                };
                let nominal =
                    if act.nominal_duration_s > 0.0 { act.nominal_duration_s } else { act.expected_duration_s };
                // duration and true failure probability
                let cv = match act.skill.as_str() {
                    skill::PICK | skill::PLACE_DOWN | skill::PLACE_UP => Some((1.0, 0.08)),
                    skill::SUPPORT_TOP | skill::SUPPORT_BOTTOM => Some((1.0, 0.05)),
                    skill::HANDOVER => Some((1.0, 0.1)),
                    _ => None,
                };
                let mut dur = match act.skill.as_str() {
                    skill::TRANSIT => {
                        let mc = world.motion(&policy, cluttered);
                        nominal * lognormal(&mut rng, mc.duration_factor, mc.cv)
                    }
                    _ => match cv {
                        Some((m, c)) => nominal * lognormal(&mut rng, m, c),
                        None => nominal,
                    },
                };
                // a structure check finds the defects the structure holds (or raises a false
                // alarm); either way execution pauses for the intervention
                let intact = state.defects == 0;
                let alarm = (act.skill == STRUCTURE_CHECK).then(|| {
                    if !intact {
                        (rng.random::<f64>() < d.structure_tpr).then(|| std::mem::take(&mut defect_steps))
                    } else {
                        (rng.random::<f64>() < d.structure_fpr).then(BTreeSet::new)
                    }
                });
                let alarm: Option<Vec<u32>> = alarm.flatten().map(|steps| steps.into_iter().collect());
                if let Some(fixed) = &alarm {
                    dur += d.repair_s;
                    false_alarms += intact as u32;
                    if !fixed.is_empty() {
                        repairs += 1;
                        state.defects = 0;
                        for s in fixed {
                            if *s == step.step_index {
                                ok = true;
                            } else {
                                step_ok.insert(*s, true);
                            }
                        }
                    }
                }
                let modes = world.failure_modes(&FailureInputs {
                    skill: &act.skill,
                    policy: &policy,
                    cluttered,
                    brick_uses: uses,
                    offset_mm: off_mm,
                    layer: target_z,
                    supported: step.support.is_some(),
                });
                let p: f64 = modes.iter().map(|m| m.1).sum();
                let p = p.clamp(0.0, 0.95);
                let failed = rng.random::<f64>() < p;
                // who notices
                let mut own_noticed = false;
                let detected = if act.inserted {
                    None
                } else if failed {
                    // the skill's own force check first; an inserted perception check comes on top
                    own_noticed = match act.skill.as_str() {
                        skill::TRANSIT => true,
                        skill::PICK => rng.random::<f64>() < d.pick_force_check,
                        skill::HANDOVER => rng.random::<f64>() < d.handover_force_check,
                        _ => false,
                    };
                    Some(own_noticed || (check.is_some() && rng.random::<f64>() < d.perception_tpr))
                } else {
                    None
                };
                let false_alarm = !failed && check.is_some() && !act.inserted && rng.random::<f64>() < d.perception_fpr;
                // the last attempt: a deferring check's alarm (the skill noticed nothing) does not
                // abort the run when a structure check closes the step; the attempt goes ahead, a
                // failure as a defect for that check to find
                let deferred = check
                    .filter(|c| {
                        attempt >= world.max_retries
                            && !own_noticed
                            && closed
                            && schema::plan::defers_to_structure_check(&c.skill)
                            && (false_alarm || detected == Some(true))
                    })
                    .map(|c| c.skill.clone());
                let mode = failed.then(|| {
                    let total: f64 = modes.iter().map(|m| m.1).sum();
                    let mut x = rng.random::<f64>() * total.max(1e-12);
                    modes
                        .iter()
                        .find(|m| {
                            x -= m.1;
                            x <= 0.0
                        })
                        .or(modes.last())
                        .map(|m| m.0.to_string())
                        .unwrap_or_else(|| "failed".into())
                });
                // drift over the attempt's duration
                for o in offsets.iter_mut() {
                    o[0] += normal(&mut rng, world.calibration.drift_mm_per_sqrt_s * dur.sqrt());
                    o[1] += normal(&mut rng, world.calibration.drift_mm_per_sqrt_s * dur.sqrt());
                }
                let dur = dur.max(0.05);
                clock += dur;
                if act.skill == skill::TRANSIT {
                    let q = TransitQuery {
                        robot: &me,
                        cluttered,
                        near_structure: act.near_structure,
                        layer: target_z,
                        options: &transit_options,
                    };
                    advisor.observe_transit(&q, &policy, !failed, dur / nominal.max(1e-9));
                }
                let measured = (act.skill == skill::PICK).then(|| {
                    let sd = world.signals.tool_offset_noise_mm;
                    let m = [off[0] + normal(&mut meas_rng, sd), off[1] + normal(&mut meas_rng, sd)];
                    advisor.observe_offset(&me, clock, m);
                    m
                });
                let undetected = failed && (detected == Some(false) || deferred.is_some());
                if !failed || undetected {
                    if let Some(s) = skill {
                        for c in &s.post {
                            state.apply(&bind(c), &act.goal);
                        }
                    }
                    if act.skill == skill::PICK {
                        if let Some(b) = &brick {
                            *uses_this_run.entry(b.clone()).or_default() += 1;
                        }
                    }
                }
                if undetected {
                    state.defects += 1;
                    defect_steps.insert(step.step_index);
                    ok = false;
                }
                // on the simulated state: a detected failure changed nothing, an undetected one
                // went ahead with a defect (the outcome says which)
                let post = skill.map(|s| check_all(&s.post, &bind, &state)).unwrap_or_default();
                attempts.push(Attempt {
                    action: act.id,
                    attempt,
                    duration_s: dur,
                    outcome: if failed { Outcome::Failure } else { Outcome::Success },
                    failure_mode: mode,
                    detected,
                    pre,
                    post,
                    offset_mm: off,
                    correction_mm: corr,
                    measured_mm: measured,
                    policy,
                    verified: check.is_some(),
                    brick_uses: uses,
                    cluttered,
                    alarm,
                    brick,
                    goal_joints: if act.skill == skill::PICK { pick_joints.clone() } else { None },
                    reallocated_to: None,
                    flagged: act.inserted
                        && act.skill != STRUCTURE_CHECK
                        && attempts.last().is_some_and(|p| p.deferred.is_some()),
                    deferred: deferred.clone(),
                    start_s: 0.0,
                });
                if deferred.is_none() && ((failed && detected == Some(true)) || false_alarm) {
                    if attempt >= world.max_retries {
                        ended = Some(reason::ABORTED_AFTER_RETRIES.into());
                        break 'steps;
                    }
                    // a pick that failed (and was noticed) goes to the step's spare brick, if any
                    if act.skill == skill::PICK && failed {
                        if let Some(spare) = step.alternates.iter().find(|s| spent.insert(s.brick.clone())) {
                            brick_now = spare.brick.clone();
                            pick_joints = Some(spare.pick_joints.clone());
                            attempts.last_mut().expect("just pushed").reallocated_to = Some(spare.brick.clone());
                        }
                    }
                    attempt += 1;
                    continue;
                }
                break;
            }
            i += 1;
        }
        step_brick.insert(step.step_index, brick_now);
        step_ok.insert(step.step_index, ok);
        if state.defects > 0 && rng.random::<f64>() < f.collapse_per_step_after_defect {
            ended = Some(reason::COLLAPSE.into());
            break;
        }
    }
    let survival = step_ok.values().filter(|v| **v).count() as u32;
    let steps_total = plan.steps.len() as u32;
    let all_ok = ended.is_none() && step_ok.len() == plan.steps.len() && step_ok.values().all(|v| *v);
    let reason = ended.clone().unwrap_or_else(|| {
        if all_ok {
            reason::COMPLETED.into()
        } else {
            reason::COMPLETED_WITH_DEFECTS.into()
        }
    });

    // ---- schedule pass ----
    let mut by_action: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (k, a) in attempts.iter().enumerate() {
        by_action.entry(a.action).or_default().push(k);
    }
    match spec.mode {
        Mode::Sequential => {
            let mut t = 0.0;
            for a in attempts.iter_mut() {
                a.start_s = t;
                t += a.duration_s;
            }
        }
        Mode::Tpg => {
            let tpg = plan.tpg.as_ref().expect("a TPG run was checked to have a TPG");
            // an alarm's intervention halts the whole cell: scheduled without it, then every node
            // not yet started when the alarm is raised moves back by the pause
            let pause = |k: usize| if attempts[k].alarm.is_some() { world.detection.repair_s } else { 0.0 };
            let actual: HashMap<usize, f64> = by_action
                .iter()
                .map(|(act, ks)| (*act, ks.iter().map(|&k| attempts[k].duration_s - pause(k)).sum()))
                .collect();
            let paused: HashMap<usize, f64> =
                by_action.iter().map(|(act, ks)| (*act, ks.iter().map(|&k| pause(k)).sum())).collect();
            let durs: Vec<f64> = tpg
                .nodes
                .iter()
                .map(|n| {
                    let planned = plan.actions[n.action].expected_duration_s.max(1e-9);
                    actual.get(&n.action).map(|a| n.duration_s / planned * a).unwrap_or(0.0)
                })
                .collect();
            let mut preds: Vec<Vec<usize>> = vec![vec![]; tpg.nodes.len()];
            for e in &tpg.edges {
                preds[e.to].push(e.from);
            }
            let mut start = vec![0.0f64; tpg.nodes.len()];
            for v in 0..tpg.nodes.len() {
                start[v] = preds[v].iter().map(|&u| start[u] + durs[u]).fold(0.0, f64::max);
            }
            let mut alarms: Vec<usize> =
                (0..tpg.nodes.len()).filter(|&v| paused.get(&tpg.nodes[v].action).is_some_and(|p| *p > 0.0)).collect();
            alarms.sort_by(|&a, &b| (start[a] + durs[a]).total_cmp(&(start[b] + durs[b])));
            for a in alarms {
                let raised = start[a] + durs[a];
                let p = paused[&tpg.nodes[a].action];
                for (v, s) in start.iter_mut().enumerate() {
                    if v != a && *s >= raised - 1e-9 {
                        *s += p;
                    }
                }
            }
            let mut action_start: HashMap<usize, f64> = HashMap::new();
            for n in &tpg.nodes {
                action_start.entry(n.action).or_insert(start[n.id]);
            }
            for (act, ks) in &by_action {
                let mut t = action_start.get(act).copied().unwrap_or(0.0);
                for &k in ks {
                    attempts[k].start_s = t;
                    t += attempts[k].duration_s;
                }
            }
        }
    }
    let makespan_s = attempts.iter().map(|a| a.start_s + a.duration_s).fold(0.0, f64::max);

    // ---- emission ----
    let run_id = format!("{}-{}-s{}-r{}", design.name, spec.mode.as_str(), spec.seed, spec.run_index);
    let t0 = world.run_start_ns(u64::from(spec.run_index));
    let ns = |s: f64| t0 + (s * 1e9).round() as u64;
    let mut rec = Recorder::new(w, RecorderOptions::default())?;
    let mut tags = BTreeMap::new();
    tags.insert("source".to_string(), "simulated".to_string());
    tags.insert("mode".to_string(), spec.mode.as_str().to_string());
    tags.insert("run_index".to_string(), spec.run_index.to_string());
    tags.insert("cost_model".to_string(), plan.cost_model.clone());
    let advisor_name = advisor.name();
    if !advisor_name.is_empty() {
        tags.insert("advisor".to_string(), advisor_name);
    }
    let info = RunInfo {
        run_id: run_id.clone(),
        design: design.name.clone(),
        skill_graph_hash: graph.content_hash(),
        plan_id: plan.plan_id.clone(),
        seed: spec.seed,
        start_time_ns: t0,
        robots: robots.clone(),
        evaluator_version: if plan.cost_model.starts_with("evaluators/") {
            plan.cost_model.clone()
        } else {
            String::new()
        },
        tags,
    };
    let to_json = |v: serde_json::Result<serde_json::Value>| v.map_err(RecorderError::Json);
    let att = RunAttachments {
        skill_graph: Some(to_json(serde_json::to_value(graph))?),
        task: Some(to_json(serde_json::to_value(design))?),
        plan: Some(to_json(serde_json::to_value(plan))?),
        extra: vec![(log::ATTACH_WORLD.to_string(), to_json(serde_json::to_value(world))?)],
    };
    rec.begin_run(&info, &att)?;
    let mut messages = 1u64;

    // events in time order: (time ns, priority, kind)
    #[derive(Clone, Copy)]
    enum Ev {
        MetaStart(usize),
        Start(usize),
        End(usize),
        MetaEnd(usize),
        Sample(usize),
    }
    let step_of: HashMap<u32, usize> = plan.steps.iter().enumerate().map(|(i, s)| (s.step_index, i)).collect();
    let brick_of =
        |s: &schema::plan::PlanStep| step_brick.get(&s.step_index).cloned().unwrap_or_else(|| s.brick.clone());
    fn goal_of<'a>(plan: &'a Plan, a: &'a Attempt) -> &'a Vec<f64> {
        a.goal_joints.as_ref().unwrap_or(&plan.actions[a.action].goal_joints)
    }
    // an alarm's intervention is not part of the check: the check ends when it raises the
    // alarm, and the cell's pause shows as a gap (and a warning line) before what follows
    let logged_end =
        |a: &Attempt| a.start_s + a.duration_s - if a.alarm.is_some() { world.detection.repair_s } else { 0.0 };
    let mut meta_span: BTreeMap<usize, (f64, f64)> = BTreeMap::new();
    for a in &attempts {
        let si = step_of[&plan.actions[a.action].step_index];
        let e = meta_span.entry(si).or_insert((f64::INFINITY, 0.0));
        e.0 = e.0.min(a.start_s);
        e.1 = e.1.max(logged_end(a));
    }
    let mut events: Vec<(u64, u8, usize, Ev)> = vec![];
    for (si, (s, e)) in &meta_span {
        events.push((ns(*s), 2, *si, Ev::MetaStart(*si)));
        events.push((ns(*e), 1, *si, Ev::MetaEnd(*si)));
    }
    for (k, a) in attempts.iter().enumerate() {
        events.push((ns(a.start_s), 3, k, Ev::Start(k)));
        events.push((ns(logged_end(a)), 0, k, Ev::End(k)));
    }
    let rate = world.signal_rate_hz as f64;
    let n_samples = (makespan_s * rate).floor() as usize + 1;
    for i in 0..n_samples {
        events.push((ns(i as f64 / rate), 4, i, Ev::Sample(i)));
    }
    events.sort_by_key(|e| (e.0, e.1, e.2));

    // per-robot attempt intervals for signal generation
    let mut lanes: Vec<Vec<usize>> = vec![vec![]; robots.len()];
    for (k, a) in attempts.iter().enumerate() {
        lanes[robot_index(&plan.actions[a.action].robot).expect("every action's robot was checked")].push(k);
    }
    for l in lanes.iter_mut() {
        l.sort_by(|&x, &y| attempts[x].start_s.total_cmp(&attempts[y].start_s));
    }
    let homes: Vec<Vec<f64>> =
        graph.robots.iter().map(|r| r.home_deg.iter().map(|d| d.to_radians()).collect()).collect();
    // start configuration of each attempt = the robot's previous goal
    let mut q_from: Vec<Vec<f64>> = vec![vec![]; attempts.len()];
    for (ri, lane) in lanes.iter().enumerate() {
        let mut q = homes[ri].clone();
        for &k in lane {
            q_from[k] = q.clone();
            let g = attempts[k].goal_joints.as_ref().unwrap_or(&plan.actions[attempts[k].action].goal_joints);
            if attempts[k].outcome == Outcome::Success || attempts[k].detected != Some(true) {
                q = g.clone();
            }
        }
    }
    let mut lane_pos = vec![0usize; robots.len()];
    let mut sig_rng = ChaCha8Rng::seed_from_u64(mix(mix(spec.seed ^ 0x5167_a15e) ^ u64::from(spec.run_index)));
    let mut inv_id: HashMap<usize, u64> = HashMap::new();
    let mut meta_id: HashMap<usize, u64> = HashMap::new();
    let sg = &world.signals;
    for (t, _, _, ev) in events {
        match ev {
            Ev::MetaStart(si) => {
                let s = &plan.steps[si];
                let mut ctx = Map::new();
                ctx.insert(key::LAYER.into(), json!(s.target.z));
                ctx.insert(key::SUPPORTED.into(), json!(s.support.is_some()));
                ctx.insert(key::BRICK_TYPE.into(), json!(s.brick_type));
                ctx.insert(key::BRICK_LABEL.into(), json!(s.brick_label));
                ctx.insert(key::TARGET.into(), json!([s.target.x, s.target.y, s.target.z]));
                let id = rec.begin_invocation(
                    t,
                    InvocationInfo {
                        run_id: String::new(),
                        invocation_id: 0,
                        parent_id: None,
                        step_index: Some(s.step_index),
                        kind: InvocationKind::Meta,
                        skill: s.meta_skill.clone(),
                        verb: "assemble".into(),
                        meta_skill: Some(s.meta_skill.clone()),
                        robots: s.robots.clone(),
                        object: Some("lego_brick".into()),
                        brick: Some(brick_of(s)),
                        policy: None,
                        params: Map::new(),
                        // the step's outcome is whether it ended placed
                        predicted_p_fail: Some(s.p_unplaced.unwrap_or(s.p_fail)),
                        context: ctx,
                    },
                    vec![],
                )?;
                meta_id.insert(si, id);
                messages += 1;
            }
            Ev::MetaEnd(si) => {
                let s = &plan.steps[si];
                let ok = step_ok.get(&s.step_index).copied().unwrap_or(false);
                let aborted = !step_ok.contains_key(&s.step_index);
                let outcome = if aborted {
                    Outcome::Aborted
                } else if ok {
                    Outcome::Success
                } else {
                    Outcome::Failure
                };
                let mode = (!ok).then(|| if aborted { "aborted".to_string() } else { "defect".to_string() });
                rec.end_invocation(
                    t,
                    meta_id[&si],
                    outcome,
                    mode,
                    None,
                    vec![ConditionResult { name: format!("placed({})", s.step_index), passed: ok, value: None }],
                )?;
                messages += 1;
                let msg = if ok {
                    format!("step {} placed ({})", s.step_index, brick_of(s))
                } else {
                    format!(
                        "step {}: {} ({})",
                        s.step_index,
                        if aborted { "aborted" } else { "placed with an undetected defect" },
                        brick_of(s)
                    )
                };
                rec.log(t, if ok { LogLevel::Info } else { LogLevel::Warning }, "executor", &msg)?;
                messages += 1;
            }
            Ev::Start(k) => {
                let a = &attempts[k];
                let act = &plan.actions[a.action];
                let si = step_of[&act.step_index];
                let mut ctx = Map::new();
                ctx.insert(key::LAYER.into(), json!(plan.steps[si].target.z));
                ctx.insert(key::SUPPORTED.into(), json!(plan.steps[si].support.is_some()));
                ctx.insert(key::BRICK_USES.into(), json!(a.brick_uses));
                if let Some(serial) = a.brick.as_deref().and_then(|b| wear.get(b)).map(|w| w.serial).filter(|s| *s > 0)
                {
                    // a new brick in place of a worn one (the cell's inventory knows; logged so the
                    // evaluators keep the new brick's wear apart from the old one's)
                    ctx.insert(key::BRICK_SERIAL.into(), json!(serial));
                }
                ctx.insert(key::CLUTTERED.into(), json!(a.cluttered));
                ctx.insert(key::ATTEMPT.into(), json!(a.attempt));
                ctx.insert(key::GOAL.into(), json!(act.goal));
                ctx.insert(key::NEAR_STRUCTURE.into(), json!(act.near_structure));
                ctx.insert(key::BRICK_TYPE.into(), json!(plan.steps[si].brick_type));
                ctx.insert(key::BRICK_LABEL.into(), json!(plan.steps[si].brick_label));
                ctx.insert(
                    key::TARGET.into(),
                    json!([plan.steps[si].target.x, plan.steps[si].target.y, plan.steps[si].target.z]),
                );
                ctx.insert(key::NOMINAL_DURATION_S.into(), json!(act.nominal_duration_s));
                ctx.insert(key::INSERTED.into(), json!(act.inserted));
                ctx.insert(key::VERIFIED.into(), json!(a.verified));
                // simulator ground truth (a real cell does not know it; the evaluators never read it)
                ctx.insert(key::CALIBRATION_OFFSET_MM.into(), json!(a.offset_mm));
                ctx.insert(key::CORRECTION_MM.into(), json!(a.correction_mm));
                let params = graph
                    .skill(&act.skill)
                    .and_then(|s| s.policies.iter().find(|p| p.id == a.policy).or(s.policies.first()))
                    .map(|p| p.params.clone())
                    .unwrap_or_default();
                let id = rec.begin_invocation(
                    t,
                    InvocationInfo {
                        run_id: String::new(),
                        invocation_id: 0,
                        parent_id: meta_id.get(&si).copied(),
                        step_index: Some(act.step_index),
                        kind: InvocationKind::Atomic,
                        skill: act.skill.clone(),
                        verb: graph.skill(&act.skill).map(|s| s.verb.clone()).unwrap_or_default(),
                        meta_skill: Some(act.meta_skill.clone()),
                        robots: vec![act.robot.clone()],
                        object: a.brick.as_ref().map(|_| "lego_brick".to_string()),
                        brick: a.brick.clone(),
                        policy: Some(a.policy.clone()),
                        params,
                        predicted_p_fail: Some(act.p_fail),
                        context: ctx,
                    },
                    a.pre.clone(),
                )?;
                inv_id.insert(k, id);
                messages += 1;
                rec.command(
                    t,
                    &act.robot,
                    &JointCommand {
                        timestamp: Timestamp::from_ns(t),
                        names: joint_names(goal_of(plan, a).len()),
                        positions: goal_of(plan, a).clone(),
                        velocities: vec![],
                        mode: if is_contact(&act.skill) { "compliant".into() } else { "position".into() },
                        invocation_id: Some(id),
                    },
                )?;
                messages += 1;
            }
            Ev::End(k) => {
                let a = &attempts[k];
                let act = &plan.actions[a.action];
                if let Some(m) = a.measured_mm {
                    let est = Vector3 { x: m[0] / 1000.0, y: m[1] / 1000.0, z: 0.0 };
                    rec.perception(
                        t,
                        &act.robot,
                        &Perception {
                            timestamp: Timestamp::from_ns(t),
                            sensor: "wrist_camera".into(),
                            kind: "tool_offset".into(),
                            offset: Some(est),
                            score: None,
                            label: None,
                            invocation_id: Some(inv_id[&k]),
                        },
                    )?;
                    messages += 1;
                }
                // a perception check's score: the third-view camera's structure comparison, or the
                // wrist classifier's verdict on the attempt it verified. That verdict was "ok": a
                // check that noticed a failure (or raised a false alarm) sent its action back for
                // another attempt, and the check is logged once, after the attempt that went ahead
                // (which may still have failed unnoticed: a miss), unless its alarm came on the
                // last attempt and was deferred to the structure check (then it flags)
                let reading = if act.skill == STRUCTURE_CHECK {
                    Some(("third_view_camera", "structure_anomaly", a.alarm.is_some()))
                } else if act.inserted {
                    let kind = match act.skill.as_str() {
                        skill::DETECT_PICK => "pick_classifier",
                        skill::DETECT_SUPPORT => "support_classifier",
                        _ => "place_classifier",
                    };
                    Some(("wrist_camera", kind, a.flagged))
                } else {
                    None
                };
                if let Some((sensor, kind, negative)) = reading {
                    let score =
                        if negative { sig_rng.random_range(0.02..0.45) } else { sig_rng.random_range(0.55..0.99) };
                    rec.perception(
                        t,
                        &act.robot,
                        &Perception {
                            timestamp: Timestamp::from_ns(t),
                            sensor: sensor.into(),
                            kind: kind.into(),
                            offset: None,
                            score: Some(score),
                            label: Some(score >= 0.5),
                            invocation_id: Some(inv_id[&k]),
                        },
                    )?;
                    messages += 1;
                }
                if let Some(fixed) = &a.alarm {
                    let what = if fixed.is_empty() {
                        "false alarm, nothing to repair".to_string()
                    } else {
                        let list: Vec<String> = fixed.iter().map(u32::to_string).collect();
                        format!("re-seated the defective brick(s) of step(s) {}", list.join(", "))
                    };
                    rec.log(
                        t,
                        LogLevel::Warning,
                        &act.robot,
                        &format!(
                            "AnomalyCheck after step {}: the structure differs from its model; paused {:.0} s for \
                             corrective intervention: {what}",
                            act.step_index, world.detection.repair_s
                        ),
                    )?;
                    messages += 1;
                }
                rec.end_invocation(t, inv_id[&k], a.outcome, a.failure_mode.clone(), a.detected, a.post.clone())?;
                messages += 1;
                if let Some(check) = &a.deferred {
                    rec.log(
                        t,
                        LogLevel::Warning,
                        &act.robot,
                        &format!(
                            "{check} flagged the last attempt of {} at step {}: no attempts left, going ahead; the \
                             step's structure check decides",
                            act.skill, act.step_index
                        ),
                    )?;
                    messages += 1;
                }
                if a.outcome == Outcome::Failure {
                    let how = match (a.detected, &a.reallocated_to) {
                        (Some(true), _) if a.deferred.is_some() => {
                            "detected on the last attempt, going ahead".to_string()
                        }
                        (Some(true), Some(spare)) => format!("detected, retrying with the spare brick {spare}"),
                        (Some(true), None) => "detected, retrying".to_string(),
                        (Some(false), _) => "not detected".to_string(),
                        (None, _) => String::new(),
                    };
                    rec.log(
                        t,
                        LogLevel::Warning,
                        &act.robot,
                        &format!(
                            "{} failed at step {} ({}): {how}",
                            act.skill,
                            act.step_index,
                            a.failure_mode.as_deref().unwrap_or("?")
                        ),
                    )?;
                    messages += 1;
                }
            }
            Ev::Sample(i) => {
                let ts = i as f64 / rate;
                for (ri, lane) in lanes.iter().enumerate() {
                    while lane_pos[ri] + 1 < lane.len() && attempts[lane[lane_pos[ri] + 1]].start_s <= ts {
                        lane_pos[ri] += 1;
                    }
                    let cur = lane.get(lane_pos[ri]).copied().filter(|&k| attempts[k].start_s <= ts);
                    let (q, qd, active, contact_phase, failed) = match cur {
                        Some(k) => {
                            let a = &attempts[k];
                            let act = &plan.actions[a.action];
                            let goal = goal_of(plan, a);
                            let from = &q_from[k];
                            let d = (logged_end(a) - a.start_s).max(1e-9);
                            let u = ((ts - a.start_s) / d).clamp(0.0, 1.0);
                            let in_att = ts < a.start_s + d;
                            // transits move the whole attempt; contact skills move in the first 40%
                            let span = if is_contact(&act.skill) { 0.4 } else { 1.0 };
                            let v = (u / span).min(1.0);
                            let blend = v * v * (3.0 - 2.0 * v);
                            let dblend = if v < 1.0 && in_att { 6.0 * v * (1.0 - v) / (span * d) } else { 0.0 };
                            let reach_goal = a.outcome == Outcome::Success || a.detected != Some(true) || !in_att;
                            let q: Vec<f64> = from
                                .iter()
                                .zip(goal.iter())
                                .map(|(x, g)| if reach_goal || u < 0.9 { x + (g - x) * blend } else { *x })
                                .collect();
                            // a joint at rest reports +0.0, not the -0.0 of a negative distance times 0
                            let qd: Vec<f64> =
                                from.iter().zip(goal.iter()).map(|(x, g)| (g - x) * dblend + 0.0).collect();
                            let contact = in_att && is_contact(&act.skill) && (0.4..0.9).contains(&u);
                            (
                                q,
                                qd,
                                in_att.then(|| inv_id.get(&k).copied()).flatten(),
                                contact.then_some((u - 0.4) / 0.5),
                                a.outcome == Outcome::Failure,
                            )
                        }
                        None => (homes[ri].clone(), vec![0.0; homes[ri].len()], None, None, false),
                    };
                    let joints = q
                        .iter()
                        .zip(&qd)
                        .enumerate()
                        .map(|(j, (p, v))| JointState {
                            name: format!("{}_joint_{}", robots[ri], j + 1),
                            position: *p,
                            velocity: *v,
                            effort: gravity_effort(j, &q) + normal(&mut sig_rng, sg.effort_noise),
                        })
                        .collect();
                    rec.joint_states(
                        t,
                        &robots[ri],
                        &JointStates { timestamp: Timestamp::from_ns(t), joints, invocation_id: active },
                    )?;
                    let (fz, fx) = match contact_phase {
                        Some(phase) => {
                            let peak = if failed { sg.failed_contact_peak_n } else { sg.contact_peak_n };
                            let shape = (std::f64::consts::PI * phase).sin();
                            (-peak * shape, if failed { 0.4 * peak * shape } else { 0.0 })
                        }
                        None => (0.0, 0.0),
                    };
                    let n = sg.force_noise_n;
                    rec.wrench(
                        t,
                        &robots[ri],
                        &Wrench {
                            timestamp: Timestamp::from_ns(t),
                            frame_id: format!("{}_fts", robots[ri]),
                            force: Vector3 {
                                x: fx + normal(&mut sig_rng, n),
                                y: normal(&mut sig_rng, n),
                                z: fz + normal(&mut sig_rng, n),
                            },
                            torque: Vector3 {
                                x: normal(&mut sig_rng, n * 0.02),
                                y: normal(&mut sig_rng, n * 0.02),
                                z: normal(&mut sig_rng, n * 0.02),
                            },
                            invocation_id: active,
                        },
                    )?;
                    messages += 2;
                }
            }
        }
    }
    let outcome = if all_ok { Outcome::Success } else { Outcome::Failure };
    rec.end_run(ns(makespan_s), &RunEnd { outcome, survival_length: survival, steps_total, reason: reason.clone() })?;
    messages += 1;
    let failures = attempts.iter().filter(|a| a.outcome == Outcome::Failure).count() as u32;
    Ok(RunResult {
        run_id,
        outcome,
        survival_length: survival,
        steps_total,
        reason,
        makespan_s,
        attempts: attempts.len() as u32,
        failures,
        repairs,
        false_alarms,
        messages,
    })
}

/// SplitMix64 finalizer: decorrelates nearby seeds.
fn mix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn joint_names(n: usize) -> Vec<String> {
    (1..=n).map(|j| format!("joint_{j}")).collect()
}

/// A plausible gravity load on the shoulder and elbow joints (N·m).
fn gravity_effort(j: usize, q: &[f64]) -> f64 {
    match j {
        1 => 9.0 * q.get(1).copied().unwrap_or(0.0).cos(),
        2 => 4.0 * (q.get(1).copied().unwrap_or(0.0) + q.get(2).copied().unwrap_or(0.0)).cos(),
        4 => 0.6 * q.get(4).copied().unwrap_or(0.0).sin(),
        _ => 0.0,
    }
}
