//! The cost model seam: expected duration and failure probability of a grounded skill.
//!
//! The planner knows only [`CostModel`]; [`StaticCostModel`] ships here (durations from the
//! kinematic distance at the configured joint speed, constant failure probabilities), and the
//! evaluators' fitted models implement the same trait.

use schema::vocab::skill;

/// Everything known about a grounded atomic skill when it is costed.
#[derive(Debug, Clone)]
pub struct SkillContext<'a> {
    /// Design being built (brick instances are named per design, so wear is per design and name).
    pub design: &'a str,
    /// Atomic skill name (`Transit`, `Pick`, …).
    pub skill: &'a str,
    /// Enclosing meta skill.
    pub meta_skill: &'a str,
    /// Executing robot.
    pub robot: &'a str,
    /// Policy id.
    pub policy: &'a str,
    /// Brick instance, if the skill handles one.
    pub brick: Option<&'a str>,
    /// Brick type id.
    pub brick_type: u32,
    /// How often this brick instance has been used before (wear).
    pub brick_uses: u32,
    /// Layer of the step's target (1 = on the plate).
    pub layer: i64,
    /// Whether the step is supported by the other arm.
    pub supported: bool,
    /// 1-based step index.
    pub step_index: u32,
    /// Pure motion time of the skill's joint-space move at full speed (s), from kinematics.
    pub motion_s: f64,
    /// What the goal is (`pick_approach`, `place`, `home`, …; `inspect` for perception checks).
    pub goal: &'a str,
    /// The move goes into or out of the region over the structure.
    pub near_structure: bool,
}

/// Share of failures a perception check is assumed to catch when the cost model knows no better
/// ([`CostModel::check_recall`]'s default).
pub const CHECK_RECALL: f64 = 0.9;

/// Share of successes a perception check is assumed to flag as failures before its own alarms
/// were logged (the fitted false-alarm rates' prior mean: a deployed classifier's threshold is set
/// for few false alarms, since each costs a retry or an intervention).
pub const CHECK_FALSE_ALARM: f64 = 0.05;

/// How long an alarm is assumed to pause the cell for the corrective intervention before any
/// was logged (s): a person walks over and re-seats a brick. Without it the first plans with
/// evaluators would count their looks' false alarms as free and overrun the checks' makespan
/// budget.
pub const ASSUMED_INTERVENTION_S: f64 = 30.0;

/// The physical nominal duration of a grounded skill (s): the static model's estimate, which the
/// simulated cell scales by its hidden per-context factors.
pub fn nominal_duration_s(ctx: &SkillContext) -> f64 {
    StaticCostModel::default().duration_s(ctx)
}

/// Expected duration and failure probability of grounded skills.
pub trait CostModel: Send + Sync {
    /// Name and version, recorded in the plan.
    fn name(&self) -> String;
    /// Expected duration (s).
    fn duration_s(&self, ctx: &SkillContext) -> f64;
    /// Probability of failure in [0, 1).
    fn p_fail(&self, ctx: &SkillContext) -> f64;
    /// Probability that the skill fails and nothing notices (no force check, no perception
    /// check): what an inserted perception check protects against. Default: p_fail.
    fn p_undetected(&self, ctx: &SkillContext) -> f64 {
        self.p_fail(ctx)
    }
    /// Probability that the inserted perception check `check` (DetectPick, DetectPlace, …) flags
    /// a success as a failure, so the action is retried. Default: 0 (checks cost only time).
    fn false_alarm(&self, _check: &str) -> f64 {
        0.0
    }
    /// Attempts an action gets before the run is aborted (None: no limit known, and a check's
    /// false alarms are not charged with the aborts they cause).
    fn max_attempts(&self) -> Option<u32> {
        None
    }
    /// Probability that a structure holding an unnoticed defect collapses by the end of a step,
    /// before a later structure check can find the defect. Default: 0 (a defect waits for the
    /// next check).
    fn collapse_per_step(&self) -> f64 {
        0.0
    }
    /// Share of the failures it guards against that perception check `check` catches: for a
    /// per-action check (DetectPick, …) the failures its action's own force check missed, for
    /// the structure check (AnomalyCheck) the unnoticed defects the structure holds. Default:
    /// [`CHECK_RECALL`].
    fn check_recall(&self, _check: &str) -> f64 {
        CHECK_RECALL
    }
    /// How long the cell pauses after a structure check's alarm for the corrective intervention
    /// (s). Default: 0 (unknown until an alarm is logged).
    fn intervention_s(&self) -> f64 {
        0.0
    }
    /// Probability that a structure check raises a false alarm over an intact structure.
    /// Default: 0.
    fn structure_false_alarm(&self) -> f64 {
        0.0
    }
}

/// Risk of a failure probability: −ln(1 − p).
pub fn risk(p_fail: f64) -> f64 {
    -(1.0 - p_fail.clamp(0.0, 0.999_999)).ln()
}

/// The static default: motion time for transits (plus a settle time), fixed durations for
/// contact and perception skills, one constant failure probability per skill kind.
#[derive(Debug, Clone)]
pub struct StaticCostModel {
    /// Multiplier on joint speed limits (AIDF `speed` parameter).
    pub speed_factor: f64,
    /// Settle time added to every transit (s).
    pub settle_s: f64,
    /// Constant failure probability of contact skills.
    pub p_fail_contact: f64,
    /// Constant failure probability of transits.
    pub p_fail_transit: f64,
}

impl Default for StaticCostModel {
    fn default() -> Self {
        StaticCostModel { speed_factor: 1.0, settle_s: 0.3, p_fail_contact: 0.02, p_fail_transit: 0.005 }
    }
}

/// Fixed durations (s) of non-transit skills in the static model.
pub fn fixed_duration_s(skill: &str) -> f64 {
    match skill {
        skill::PICK => 2.5,
        skill::PLACE_DOWN => 3.0,
        skill::PLACE_UP => 3.5,
        skill::SUPPORT_TOP | skill::SUPPORT_BOTTOM => 1.5,
        skill::HANDOVER => 3.0,
        skill::DETECT_PICK | skill::DETECT_PLACE | skill::DETECT_SUPPORT | skill::ANOMALY_CHECK => 1.0,
        _ => 1.0,
    }
}

impl CostModel for StaticCostModel {
    fn name(&self) -> String {
        "static/1".into()
    }

    fn duration_s(&self, ctx: &SkillContext) -> f64 {
        match ctx.skill {
            skill::TRANSIT | "Translate" | "Rotate" => ctx.motion_s / self.speed_factor.max(1e-3) + self.settle_s,
            other => fixed_duration_s(other) + ctx.motion_s,
        }
    }

    fn p_fail(&self, ctx: &SkillContext) -> f64 {
        match ctx.skill {
            skill::TRANSIT | "Translate" | "Rotate" => self.p_fail_transit,
            skill::DETECT_PICK | skill::DETECT_PLACE | skill::DETECT_SUPPORT | skill::ANOMALY_CHECK => 0.0,
            _ => self.p_fail_contact,
        }
    }
}
