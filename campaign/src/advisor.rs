//! The executor's advisor backed by fitted evaluators: the bandit picks transit algorithms, the
//! corrector filters tool-offset estimates. The simulator knows only [`replay::Advisor`].

use evaluators::advice::{Advice, BanditKind};
use evaluators::bandit::{BanditContext, Pull};
use evaluators::model::Evaluators;
use replay::{Advisor, NoAdvisor, TransitQuery};

/// [`replay::Advisor`] over the evaluators' per-run [`Advice`].
pub struct SimAdvisor(pub Advice);

impl SimAdvisor {
    /// Advice for one run of seed `seed`.
    pub fn new(e: &Evaluators, bandit: BanditKind, corrector: bool, seed: u64) -> SimAdvisor {
        SimAdvisor(Advice::new(e, bandit, corrector, seed))
    }
}

fn bandit_ctx(q: &TransitQuery) -> BanditContext {
    BanditContext { cluttered: q.cluttered, near_structure: q.near_structure, layer: q.layer }
}

impl Advisor for SimAdvisor {
    fn transit_policy(&mut self, q: &TransitQuery) -> Option<String> {
        self.0.transit(&bandit_ctx(q), q.options)
    }
    fn correction_mm(&mut self, robot: &str, t_s: f64) -> [f64; 2] {
        self.0.correction(robot, t_s)
    }
    fn observe_offset(&mut self, robot: &str, t_s: f64, measured_mm: [f64; 2]) {
        self.0.observe_offset(robot, t_s, measured_mm)
    }
    fn observe_transit(&mut self, q: &TransitQuery, policy: &str, success: bool, ratio: f64) {
        self.0.observe_transit(&Pull { arm: policy, ctx: bandit_ctx(q), success, ratio })
    }
    fn name(&self) -> String {
        self.0.name()
    }
}

/// How the runs of a pool are advised: not at all, or by fitted evaluators.
#[derive(Clone, Copy)]
pub enum Advising<'a> {
    /// The plan's policies, no correction.
    None,
    /// The evaluators' bandit (`bandit`) and, if `corrector`, their calibration corrector.
    Evaluators {
        /// The fitted evaluators.
        ev: &'a Evaluators,
        /// Which bandit picks transit algorithms.
        bandit: BanditKind,
        /// Apply the calibration corrector.
        corrector: bool,
    },
}

impl Advising<'_> {
    /// A fresh advisor for the run of seed `seed`.
    pub fn advisor(&self, seed: u64) -> Box<dyn Advisor> {
        match *self {
            Advising::None => Box::new(NoAdvisor),
            Advising::Evaluators { ev, bandit, corrector } => Box::new(SimAdvisor::new(ev, bandit, corrector, seed)),
        }
    }
}
