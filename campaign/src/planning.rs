//! The planner settings every command shares: how `plan`, `simulate` and `demo` plan with fitted
//! evaluators (checks chosen for throughput, structure looks, bricks tried) and without them (the
//! defaults), and the two reference check policies a plan is compared with.

use evaluators::model::Evaluators;
use planner::{CostModel, Objective, PlannerOptions, StaticCostModel};

/// Default perception-check threshold (on the probability of an unnoticed failure) when planning with evaluators.
pub const DEFAULT_VERIFY_THRESHOLD: f64 = 0.002;
/// Default cap on the makespan the checks add when planning for success (fraction); planning
/// for throughput has none unless one is given.
pub const DEFAULT_VERIFY_BUDGET: f64 = 0.15;
/// Storage bricks tried per robot assignment when planning with evaluators (so wear can matter).
pub const EVALUATOR_BRICKS_PER_ASSIGNMENT: usize = 3;
/// Most structure-check looks per step when planning with evaluators: their fitted collapse rate
/// says what a defect the first look missed costs, so a second side view can be worth its time.
pub const DEFAULT_STRUCTURE_LOOKS: u32 = 2;

/// Planner options for planning with (or without) evaluators: checks above
/// [`DEFAULT_VERIFY_THRESHOLD`] chosen for the most successful builds per hour with `reset_s` to
/// reset the cell after a failure, up to [`DEFAULT_STRUCTURE_LOOKS`] structure looks per step and
/// several bricks per assignment with them; the defaults without.
pub fn planner_options(ev: Option<&Evaluators>, reset_s: f64) -> PlannerOptions {
    let mut o = PlannerOptions { reset_s, ..PlannerOptions::default() };
    if ev.is_some() {
        o.search.bricks_per_assignment = EVALUATOR_BRICKS_PER_ASSIGNMENT;
        o.verify_threshold = Some(DEFAULT_VERIFY_THRESHOLD);
        o.objective = Objective::Throughput;
        o.structure_looks = DEFAULT_STRUCTURE_LOOKS;
        o.spares = true;
    }
    o
}

/// A plan's check policy: the one chosen, or one of the two references it is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// The checks the options choose.
    Chosen,
    /// No perception checks at all.
    NoChecks,
    /// Every check the planner can place: after every Pick, Place and Handover (but those whose
    /// false alarms would abort more runs than their catches save), and
    /// [`DEFAULT_STRUCTURE_LOOKS`] looks after every step.
    EveryCheck,
}

impl Policy {
    /// The reference policies, in report order.
    pub const REFERENCES: [Policy; 2] = [Policy::NoChecks, Policy::EveryCheck];

    /// The policy's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Chosen => "chosen",
            Policy::NoChecks => "no checks",
            Policy::EveryCheck => "every check",
        }
    }

    /// `o` with this policy's checks.
    pub fn options(self, o: &PlannerOptions) -> PlannerOptions {
        let mut o = o.clone();
        match self {
            Policy::Chosen => {}
            Policy::NoChecks => o.verify_threshold = None,
            Policy::EveryCheck => {
                o.verify_threshold = Some(0.0);
                o.verify_budget = None;
                o.objective = Objective::EveryCheck;
                o.structure_looks = o.structure_looks.max(DEFAULT_STRUCTURE_LOOKS);
            }
        }
        o
    }
}

/// The cost model to plan with: the fitted evaluators, exploring checks never measured
/// ([`evaluators::explore`]), if there are any; else the static model.
pub struct Costs<'a> {
    ev: Option<evaluators::explore::Exploring<'a>>,
    fallback: StaticCostModel,
}

impl<'a> Costs<'a> {
    /// The evaluators' cost model, or the static one without evaluators.
    pub fn new(ev: Option<&'a Evaluators>) -> Costs<'a> {
        Costs { ev: ev.map(evaluators::explore::Exploring), fallback: StaticCostModel::default() }
    }

    /// The cost model as the planner takes it.
    pub fn model(&self) -> &dyn CostModel {
        match &self.ev {
            Some(e) => e,
            None => &self.fallback,
        }
    }
}
