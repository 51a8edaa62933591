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
//!
//! Each pass is a module: [`outcome`] samples what happened, [`schedule`] places it in time and
//! [`emit`] writes the log. They share the run's read-only [`Ctx`]; the outcome pass hands the
//! other two its [`outcome::Outcomes`].

mod camera;
mod emit;
mod outcome;
mod schedule;

use crate::world::WorldConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, LogNormal, Normal};
use schema::design::Design;
use schema::graph::SkillGraph;
use schema::log::{ConditionResult, Outcome};
use schema::plan::Plan;
use schema::recorder::RecorderError;
use std::collections::{BTreeMap, HashMap, HashSet};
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
    /// A camera frame could not be encoded.
    #[error("camera frame: {0}")]
    Frame(String),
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

/// The arms' calibration offsets (mm) at the start of run `run_index`, from the world seed.
fn calibration_offsets(world: &WorldConfig, robots: &[String], run_index: u32) -> Vec<[f64; 2]> {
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
    offsets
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
pub fn simulate_with<W: Write + Seek>(
    w: W,
    graph: &SkillGraph,
    design: &Design,
    plan: &Plan,
    world: &WorldConfig,
    spec: &RunSpec,
    advisor: &mut dyn Advisor,
) -> Result<RunResult, SimError> {
    let ctx = Ctx::new(graph, design, plan, world, spec)?;
    let mut o = outcome::run(&ctx, advisor);
    let makespan_s = schedule::schedule(&ctx, &mut o.attempts);
    let run_id = format!("{}-{}-s{}-r{}", design.name, spec.mode.as_str(), spec.seed, spec.run_index);
    let end = o.run_end(plan.steps.len());
    let messages = emit::emit(
        &ctx,
        &o,
        w,
        &emit::EmitOptions { run_id: &run_id, makespan_s, advisor: advisor.name(), end: &end },
    )?;
    Ok(RunResult {
        run_id,
        outcome: end.outcome,
        survival_length: end.survival_length,
        steps_total: end.steps_total,
        reason: end.reason,
        makespan_s,
        attempts: o.attempts.len() as u32,
        failures: o.attempts.iter().filter(|a| a.outcome == Outcome::Failure).count() as u32,
        repairs: o.repairs,
        false_alarms: o.false_alarms,
        messages,
    })
}

/// Checks every index a plan file holds (action ids, a step's actions and an action's step, TPG
/// nodes and edges) and its durations, so that a hand-edited or damaged plan is an error naming
/// the entry, not a panic or a run without end.
fn check_plan(plan: &Plan) -> Result<(), String> {
    let n = plan.actions.len();
    let steps: HashSet<u32> = plan.steps.iter().map(|s| s.step_index).collect();
    for (i, a) in plan.actions.iter().enumerate() {
        if a.id != i {
            return Err(format!("actions[{i}]: id {} is not its position {i}", a.id));
        }
        if !steps.contains(&a.step_index) {
            return Err(format!("actions[{i}]: step_index {} names no step of the plan", a.step_index));
        }
    }
    for (k, s) in plan.steps.iter().enumerate() {
        if let Some(bad) = s.actions.iter().find(|&&x| x >= n) {
            return Err(format!("steps[{k}].actions: action {bad} is out of range ({n} actions)"));
        }
    }
    let Some(tpg) = &plan.tpg else { return Ok(()) };
    let m = tpg.nodes.len();
    for (k, node) in tpg.nodes.iter().enumerate() {
        if node.id != k || node.action >= n {
            return Err(format!(
                "tpg.nodes[{k}]: id {} / action {} out of range ({m} nodes, {n} actions)",
                node.id, node.action
            ));
        }
    }
    if let Some(k) = tpg.edges.iter().position(|e| e.from >= m || e.to >= m) {
        return Err(format!("tpg.edges[{k}]: a node index is out of range ({m} nodes)"));
    }
    check_durations(plan)
}

/// The longest duration (s) a plan may give one action or TPG node: an hour.
pub const MAX_ACTION_S: f64 = 3600.0;

/// Checks that every duration of the plan is a number of seconds in `0..=MAX_ACTION_S`, and that
/// each action's TPG nodes add up to its expected duration (the simulator scales node times by
/// their action's actual over expected duration: a mismatch stretches the run without bound).
fn check_durations(plan: &Plan) -> Result<(), String> {
    let bad = |v: f64| !(v.is_finite() && (0.0..=MAX_ACTION_S).contains(&v));
    for (i, a) in plan.actions.iter().enumerate() {
        let fields = [
            ("expected_duration_s", a.expected_duration_s),
            ("nominal_duration_s", a.nominal_duration_s),
            ("expected_pause_s", a.expected_pause_s),
        ];
        if let Some((field, v)) = fields.into_iter().find(|(_, v)| bad(*v)) {
            return Err(format!("actions[{i}].{field}: {v} is not a duration of 0 to {MAX_ACTION_S} s"));
        }
    }
    let Some(tpg) = &plan.tpg else { return Ok(()) };
    let mut sums = vec![0.0; plan.actions.len()];
    for (k, n) in tpg.nodes.iter().enumerate() {
        if bad(n.duration_s) {
            return Err(format!(
                "tpg.nodes[{k}].duration_s: {} is not a duration of 0 to {MAX_ACTION_S} s",
                n.duration_s
            ));
        }
        sums[n.action] += n.duration_s;
    }
    let has_nodes: HashSet<usize> = tpg.nodes.iter().map(|n| n.action).collect();
    for (i, a) in plan.actions.iter().enumerate().filter(|(i, _)| has_nodes.contains(i)) {
        if (sums[i] - a.expected_duration_s).abs() > 1e-3 + 0.01 * a.expected_duration_s {
            return Err(format!(
                "tpg.nodes of actions[{i}] add up to {} s, but its expected_duration_s is {} s",
                sums[i], a.expected_duration_s
            ));
        }
    }
    Ok(())
}

/// What every pass of one run reads: the inputs, the robots in graph order and the storage bricks'
/// wear at the start of the run.
struct Ctx<'a> {
    graph: &'a SkillGraph,
    design: &'a Design,
    plan: &'a Plan,
    world: &'a WorldConfig,
    spec: &'a RunSpec,
    robots: Vec<String>,
    wear: BTreeMap<String, BrickState>,
}

impl<'a> Ctx<'a> {
    /// Checks that the plan can run in `spec.mode` on the graph's robots.
    fn new(
        graph: &'a SkillGraph,
        design: &'a Design,
        plan: &'a Plan,
        world: &'a WorldConfig,
        spec: &'a RunSpec,
    ) -> Result<Self, SimError> {
        if spec.mode == Mode::Tpg && plan.tpg.is_none() {
            return Err(SimError::Plan(
                "the plan has no TPG: plan it with the planner (which builds one) or run it in sequential mode".into(),
            ));
        }
        check_plan(plan).map_err(SimError::Plan)?;
        let robots: Vec<String> = graph.robots.iter().map(|r| r.name.clone()).collect();
        if let Some(a) = plan.actions.iter().find(|a| !robots.contains(&a.robot)) {
            return Err(SimError::Plan(format!(
                "action {} ({}) names robot {:?}, which is not in the skill graph",
                a.id, a.skill, a.robot
            )));
        }
        let wear = brick_states(world, design, spec.run_index);
        Ok(Self { graph, design, plan, world, spec, robots, wear })
    }

    /// Index of `name` among the graph's robots (every action's robot was checked in `new`).
    fn robot_index(&self, name: &str) -> usize {
        self.robots.iter().position(|r| r == name).expect("every action's robot was checked against the graph")
    }

    /// An independent random stream of this run, `salt` naming its purpose.
    fn stream(&self, salt: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(mix(mix(self.spec.seed ^ salt) ^ u64::from(self.spec.run_index)))
    }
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
