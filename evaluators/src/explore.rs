//! Exploration of checks never measured: the planner prices a perception check whose rates rest
//! on the prior alone optimistically, so that the next plans run it and the logs measure it.
//!
//! Without this, a prior that makes a check look too costly locks it out for good: no check
//! planned, no alarm logged, the prior never updated (the block24 structure looks were the case).
//!
//! [`Exploring`] wraps the fitted [`Evaluators`] as the planner's cost model. While a check has
//! fewer than [`EXPLORE_UNTIL`] logged verdicts over intact actions or structures, its false-alarm
//! rate is the low end of its posterior's 90% interval; from then on it is the posterior mean, as
//! without exploration, and the data decide.
//!
//! Only the false-alarm rate explores. It is what makes a check look costly, so a pessimistic
//! prior there locks the check out. A recall prior that is too low only undervalues a check the
//! planner may still run, and a check it runs measures its recall as failures come. An optimistic
//! recall, on the other hand, stays optimistic for many rounds (failures are rare) and inflates
//! every predicted success of a plan with checks.
//!
//! ```
//! use evaluators::explore::Exploring;
//! use planner::CostModel;
//! let none = evaluators::data::TrainingData::default();
//! let ev = evaluators::model::Evaluators::fit(&none, &none, 0.5, "doc");
//! let explore = Exploring(&ev);
//! // nothing logged yet: the structure check's false alarms are priced below the prior mean
//! assert!(explore.structure_false_alarm() < ev.p_structure_false_alarm());
//! ```

use crate::model::{Evaluators, FALSE_ALARM_PRIOR_N};
use planner::{CostModel, SkillContext};

/// Logged verdicts over intact actions or structures from which a check's false-alarm rate is
/// its posterior mean, not an optimistic bound.
pub const EXPLORE_UNTIL: u64 = 20;

/// Two-sided level of the interval whose optimistic end prices an unmeasured rate.
pub const EXPLORE_LEVEL: f64 = 0.90;

/// The fitted evaluators as a cost model that explores unmeasured checks (see the module docs).
#[derive(Debug, Clone, Copy)]
pub struct Exploring<'a>(pub &'a Evaluators);

/// A rate's interval ends from `k` of `n` logged verdicts and a prior of `prior_n` pseudo-verdicts
/// at `mean` (Wilson's interval on the pooled counts).
fn interval((n, k): (u64, u64), prior_n: f64, mean: f64) -> (f64, f64) {
    let (pn, pk) = (n as f64 + prior_n, k as f64 + prior_n * mean);
    query::udf::wilson(pk.min(pn), pn, EXPLORE_LEVEL).unwrap_or((mean, mean))
}

impl Exploring<'_> {
    /// The false-alarm rate to plan with: the optimistic (low) end until measured.
    fn false_alarm_of(&self, counts: (u64, u64), mean: f64) -> f64 {
        if counts.0 >= EXPLORE_UNTIL {
            return mean;
        }
        interval(counts, FALSE_ALARM_PRIOR_N, mean).0.min(mean)
    }
}

impl CostModel for Exploring<'_> {
    /// The evaluators' own name: runs planned with it log the registry version as before.
    fn name(&self) -> String {
        self.0.name()
    }

    fn duration_s(&self, ctx: &SkillContext) -> f64 {
        self.0.duration_s(ctx)
    }

    fn p_fail(&self, ctx: &SkillContext) -> f64 {
        self.0.p_fail(ctx)
    }

    fn p_undetected(&self, ctx: &SkillContext) -> f64 {
        self.0.p_undetected(ctx)
    }

    fn false_alarm(&self, check: &str) -> f64 {
        let counts = self.0.false_alarms.get(check).copied().unwrap_or((0, 0));
        self.false_alarm_of(counts, self.0.p_false_alarm(check))
    }

    fn max_attempts(&self) -> Option<u32> {
        self.0.max_attempts()
    }

    fn collapse_per_step(&self) -> f64 {
        self.0.collapse_per_step()
    }

    fn check_recall(&self, check: &str) -> f64 {
        self.0.check_recall(check)
    }

    fn intervention_s(&self) -> f64 {
        self.0.intervention_s()
    }

    fn structure_false_alarm(&self) -> f64 {
        self.false_alarm_of(self.0.structure_false_alarms, self.0.p_structure_false_alarm())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fitted_on_nothing() -> Evaluators {
        let none = crate::data::TrainingData::default();
        Evaluators::fit(&none, &none, 0.5, "test")
    }

    #[test]
    fn an_unmeasured_rate_is_optimistic_and_a_measured_one_is_the_posterior_mean() {
        let mut ev = fitted_on_nothing();
        let e = Exploring(&ev);
        let (fa, mean) = (e.structure_false_alarm(), ev.p_structure_false_alarm());
        assert!(fa < mean / 3.0 && fa >= 0.0, "{fa} vs {mean}");
        // a few verdicts narrow the interval; enough of them end the exploration
        ev.structure_false_alarms = (5, 0);
        let few = Exploring(&ev).structure_false_alarm();
        assert!(few < ev.p_structure_false_alarm(), "{few}");
        ev.structure_false_alarms = (EXPLORE_UNTIL, 1);
        assert_eq!(Exploring(&ev).structure_false_alarm(), ev.p_structure_false_alarm());
        assert_eq!(Exploring(&ev).collapse_per_step(), ev.collapse_per_step(), "only check rates explore");
    }

    #[test]
    fn recall_does_not_explore() {
        let ev = fitted_on_nothing();
        let check = schema::plan::STRUCTURE_CHECK;
        assert_eq!(Exploring(&ev).check_recall(check), ev.check_recall(check));
        assert!(Exploring(&ev).false_alarm("DetectPlace") < ev.false_alarm("DetectPlace"));
    }
}
