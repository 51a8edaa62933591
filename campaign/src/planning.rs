//! The planner settings every command shares: how `plan`, `simulate` and `demo` plan with fitted
//! evaluators (checks, budget, structure looks, bricks tried) and without them (the defaults).

use evaluators::model::Evaluators;
use planner::{CostModel, PlannerOptions, StaticCostModel};

/// Default perception-check threshold (on the probability of an unnoticed failure) when planning with evaluators.
pub const DEFAULT_VERIFY_THRESHOLD: f64 = 0.002;
/// Default cap on the makespan the checks add when planning with evaluators (fraction).
pub const DEFAULT_VERIFY_BUDGET: f64 = 0.15;
/// Storage bricks tried per robot assignment when planning with evaluators (so wear can matter).
pub const EVALUATOR_BRICKS_PER_ASSIGNMENT: usize = 3;
/// Most structure-check looks per step when planning with evaluators: their fitted collapse rate
/// says what a defect the first look missed costs, so a second side view can be worth its time.
pub const DEFAULT_STRUCTURE_LOOKS: u32 = 2;

/// Planner options for planning with (or without) evaluators: checks above
/// [`DEFAULT_VERIFY_THRESHOLD`] within [`DEFAULT_VERIFY_BUDGET`], up to
/// [`DEFAULT_STRUCTURE_LOOKS`] structure looks per step and several bricks per assignment with
/// them, the defaults without.
pub fn planner_options(ev: Option<&Evaluators>) -> PlannerOptions {
    let mut o = PlannerOptions::default();
    if ev.is_some() {
        o.search.bricks_per_assignment = EVALUATOR_BRICKS_PER_ASSIGNMENT;
        o.verify_threshold = Some(DEFAULT_VERIFY_THRESHOLD);
        o.verify_budget = Some(DEFAULT_VERIFY_BUDGET);
        o.structure_looks = DEFAULT_STRUCTURE_LOOKS;
        o.spares = true;
    }
    o
}

/// The cost model to plan with: the fitted evaluators if there are any, else the static model.
pub struct Costs<'a> {
    ev: Option<&'a Evaluators>,
    fallback: StaticCostModel,
}

impl<'a> Costs<'a> {
    /// The evaluators' cost model, or the static one without evaluators.
    pub fn new(ev: Option<&'a Evaluators>) -> Costs<'a> {
        Costs { ev, fallback: StaticCostModel::default() }
    }

    /// The cost model as the planner takes it.
    pub fn model(&self) -> &dyn CostModel {
        match self.ev {
            Some(e) => e,
            None => &self.fallback,
        }
    }
}
