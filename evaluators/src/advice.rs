//! Online advice for one executed run: the bandit's transit algorithm choices (updated with each
//! transit's outcome) and the corrector's filter (updated with each tool-offset estimate).
//! The executor reaches it through its own advisor trait; the CLI wires the two.

use crate::bandit::{BanditContext, LinUcb, Pull, Thompson};
use crate::kalman::Filter;
use crate::model::Evaluators;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Which bandit picks transit algorithms.
pub use schema::vocab::Bandit as BanditKind;

/// The advice state of one run.
#[derive(Debug, Clone)]
pub struct Advice {
    version: u32,
    kind: BanditKind,
    thompson: Thompson,
    linucb: LinUcb,
    filter: Option<Filter>,
    rng: ChaCha8Rng,
}

impl Advice {
    /// Advice from `e` for one run; `seed` drives Thompson sampling.
    pub fn new(e: &Evaluators, kind: BanditKind, corrector: bool, seed: u64) -> Advice {
        Advice {
            version: e.version,
            kind,
            thompson: e.thompson.clone(),
            linucb: e.linucb.clone(),
            filter: corrector.then(|| e.corrector.filter()),
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0xbad1_7b07),
        }
    }

    /// The algorithm for a transit among `options` (the skill's policies; arms never tried start
    /// from flat priors), or None to keep the plan's.
    pub fn transit(&mut self, ctx: &BanditContext, options: &[String]) -> Option<String> {
        self.thompson.add_arms(options);
        self.linucb.add_arms(options);
        match self.kind {
            BanditKind::Thompson => self.thompson.choose(ctx, &mut self.rng),
            BanditKind::LinUcb => self.linucb.choose(ctx),
            BanditKind::Off => None,
        }
    }

    /// Folds in a transit's outcome.
    pub fn observe_transit(&mut self, p: &Pull) {
        self.thompson.update(p);
        self.linucb.update(p);
    }

    /// The calibration correction (mm) for `robot` at time `t` (s).
    pub fn correction(&mut self, robot: &str, t: f64) -> [f64; 2] {
        self.filter.as_mut().map(|f| f.correction(robot, t)).unwrap_or([0.0, 0.0])
    }

    /// Folds in a tool-offset estimate.
    pub fn observe_offset(&mut self, robot: &str, t: f64, z: [f64; 2]) {
        if let Some(f) = self.filter.as_mut() {
            f.observe(robot, t, z);
        }
    }

    /// Name for the run tags, e.g. `evaluators/v3 bandit=thompson corrector=on`.
    pub fn name(&self) -> String {
        format!(
            "evaluators/v{} bandit={} corrector={}",
            self.version,
            match self.kind {
                BanditKind::Thompson => "thompson",
                BanditKind::LinUcb => "linucb",
                BanditKind::Off => "off",
            },
            if self.filter.is_some() { "on" } else { "off" }
        )
    }
}
