//! # planner
//!
//! Best-first (A*) grounding of an assembly task into a skill plan over the skill graph from
//! `schema`: each step becomes a meta skill with a primary robot, a helper role and a brick
//! instance, checked against pre-conditions (brick availability, gripper state, reachability via
//! forward/inverse kinematics, support and stability). The planner knows only the [`CostModel`]
//! trait (expected duration and failure probability of a grounded skill); a static default ships
//! here and the fitted models from `evaluators` plug in behind the same trait. Plans are
//! post-processed into a Temporal Plan Graph (TPG) for asynchronous two-robot execution and can be
//! exported to AIDF's `skillplan.json`.

pub mod aidf_export;
pub mod assemble;
pub mod bench;
mod checks;
pub mod cost;
pub mod coupling;
pub mod kin;
pub mod problem;
pub mod search;
pub mod tpg;

pub use cost::{CostModel, SkillContext, StaticCostModel};
pub use search::{PlanError, SearchOptions};

use schema::cell::Cell;
use schema::design::Design;
use schema::graph::SkillGraph;
use schema::plan::Plan;

/// Planner settings.
#[derive(Debug, Clone)]
pub struct PlannerOptions {
    /// Search settings (λ, heuristic weight, budget).
    pub search: SearchOptions,
    /// Insert perception checks after Pick/Place-*/Handover whose probability of an unnoticed
    /// failure exceeds this (off when None), unless the cost model expects the check's false
    /// alarms to abort more runs than it saves (`CostModel::false_alarm`, `max_attempts`).
    pub verify_threshold: Option<f64>,
    /// At most this fraction of makespan (TPG) for the inserted checks: checks are dropped least
    /// valuable per second first (probability of an unnoticed failure it removes, less the
    /// aborts its false alarms add, over the makespan the check adds alone), keeping those whose
    /// removal would not shorten the makespan (off the critical path), until the plan fits;
    /// then skipped checks that became worth something (a per-action check in a step that lost
    /// its structure check) go back in while the plan still fits; a local search from there and
    /// from no checks then adds, drops or swaps single checks while that raises the plan's
    /// predicted success and it still fits (None: no limit).
    pub verify_budget: Option<f64>,
    /// Give each step a spare brick the executor picks when the planned one's pick fails
    /// (`PlanStep::alternates`).
    pub spares: bool,
    /// Most structure checks (AnomalyCheck looks, each from another side view) after a step (0
    /// counts as 1): a further look goes in while what the looks before it leave unnoticed is
    /// above `verify_threshold`, and stays if it saves runs (a later structure check would not
    /// find the defect before the structure collapses) and fits `verify_budget`.
    pub structure_looks: u32,
    /// What the check selection maximises.
    pub objective: Objective,
    /// Time to reset the cell after a failed attempt (s), for [`Objective::Throughput`].
    pub reset_s: f64,
    /// A floor on the predicted success for [`Objective::Throughput`]: a plan under it loses to
    /// every plan that reaches it, and of two under it the likelier wins (None: no floor).
    pub min_success: Option<f64>,
}

pub use schema::plan::DEFAULT_RESET_S;

impl Default for PlannerOptions {
    fn default() -> Self {
        PlannerOptions {
            search: SearchOptions::default(),
            verify_threshold: None,
            verify_budget: None,
            spares: false,
            structure_looks: 0,
            objective: Objective::default(),
            reset_s: DEFAULT_RESET_S,
            min_success: None,
        }
    }
}

impl PlannerOptions {
    /// A plan's score under these options (higher is better): the objective's, with the success
    /// floor for throughput (a plan under it scores its shortfall, negative).
    pub fn score(&self, plan: &Plan) -> f64 {
        let success = plan.planned_success().unwrap_or(0.0);
        match (self.objective, self.min_success) {
            (Objective::Throughput, Some(floor)) if success < floor => success - floor,
            (objective, _) => objective.score(plan, self.reset_s),
        }
    }
}

/// What the check selection maximises (with `verify_threshold` set). skillbase's commands plan
/// for [`Objective::Throughput`] with evaluators (`campaign::planning`); the library's default
/// is [`Objective::Success`], which without a budget only drops harmful checks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Objective {
    /// Successful builds per hour ([`schema::plan::Plan::planned_throughput`]): a check stays
    /// only if what it saves is worth its time, the reset after a failure included.
    Throughput,
    /// The probability of success ([`schema::plan::Plan::planned_success`]), within
    /// `verify_budget`; shorter wins a tie.
    #[default]
    Success,
    /// No selection: every check above `verify_threshold` (a reference policy for comparisons).
    EveryCheck,
}

impl Objective {
    /// The objective's score of a plan (higher is better).
    pub fn score(self, plan: &Plan, reset_s: f64) -> f64 {
        match self {
            Objective::Throughput => plan.planned_throughput(reset_s).unwrap_or(0.0),
            Objective::Success | Objective::EveryCheck => plan.planned_success().unwrap_or(0.0),
        }
    }
}

/// What planning cost.
#[derive(Debug, Clone)]
pub struct PlanStats {
    /// Nodes expanded.
    pub expansions: usize,
    /// True when the search budget ran out and the plan was completed greedily.
    pub greedy: bool,
    /// Estimated makespan of the search's schedule model (s).
    pub search_makespan_s: f64,
    /// Time spent on kinematics and groundings (ms).
    pub problem_ms: f64,
    /// Time spent searching (ms).
    pub search_ms: f64,
}

/// Plans `design` on `graph` and `cell` with `cost`; the returned plan carries its TPG.
pub fn plan(
    graph: &SkillGraph,
    cell: &Cell,
    design: &Design,
    cost: &dyn CostModel,
    opts: &PlannerOptions,
) -> Result<(Plan, PlanStats), PlanError> {
    if design.task.steps.is_empty() {
        return Err(PlanError::Setup(problem::SetupError::NoSteps { design: design.name.clone() }));
    }
    let t0 = std::time::Instant::now();
    let problem = problem::Problem::new(graph, cell, design, cost)?;
    let t1 = std::time::Instant::now();
    let result = search::search(&problem, &opts.search)?;
    let t2 = std::time::Instant::now();
    let build = |verify: Option<&assemble::Verify>| {
        let (mut p, checks) = assemble::assemble(&problem, &result, cost, opts.search.lambda, verify, opts.spares);
        p.tpg = Some(tpg::build(&p, graph, &cell.library));
        (p, checks)
    };
    let plan = checks::select(&build, &problem, cost, opts);
    Ok((
        plan,
        PlanStats {
            expansions: result.expansions,
            greedy: result.greedy,
            search_makespan_s: result.makespan_s,
            problem_ms: (t1 - t0).as_secs_f64() * 1e3,
            search_ms: (t2 - t1).as_secs_f64() * 1e3,
        },
    ))
}
