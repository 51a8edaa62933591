//! The loop measured against the hidden world it ran in: fitted estimates vs the world's true
//! failure probabilities, and the bandit's regret against the world's best transit algorithm.

use evaluators::data::{Invocation, TrainingData};
use evaluators::model::Evaluators;
use replay::world::FailureInputs;
use replay::WorldConfig;
use schema::vocab::{policy, skill};
use std::collections::{BTreeMap, HashMap};

/// One skill key's fitted failure probability next to the hidden truth.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRow {
    /// Skill key (skill, or skill/policy).
    pub key: String,
    /// Fitted failure probability.
    pub estimate: f64,
    /// Lower end of its 95% interval.
    pub lo: f64,
    /// Upper end of its 95% interval.
    pub hi: f64,
    /// Mean hidden failure probability over the invocations.
    pub truth: f64,
    /// Invocations averaged.
    pub n: u64,
}

/// Per skill key: the fitted estimate and the mean hidden failure probability of the given
/// invocations (the world's failure model at each invocation's logged context).
pub fn truth_vs_estimate(world: &WorldConfig, ev: &Evaluators, invocations: &[&Invocation]) -> Vec<TruthRow> {
    let mut acc: BTreeMap<String, (f64, u64)> = BTreeMap::new();
    for i in invocations {
        let p = world.true_p_fail(&FailureInputs {
            skill: &i.skill,
            policy: &i.policy,
            cluttered: i.cluttered,
            brick_uses: i.brick_uses.max(0) as u32,
            offset_mm: i.sim_residual_offset_mm.unwrap_or(0.0),
            layer: i.layer,
            supported: i.supported,
        });
        let e = acc.entry(evaluators::failure::skill_key(&i.skill, &i.policy)).or_default();
        e.0 += p;
        e.1 += 1;
    }
    ev.failure
        .skills()
        .into_iter()
        .filter_map(|(key, _, _, estimate, lo, hi)| {
            acc.get(&key).map(|(s, n)| TruthRow { key, estimate, lo, hi, truth: s / *n as f64, n: *n })
        })
        .collect()
}

/// A fitted check or defect rate next to the world's true one.
#[derive(Debug, Clone, PartialEq)]
pub struct RateRow {
    /// What is measured ("AnomalyCheck recall").
    pub label: String,
    /// The evaluators' estimate.
    pub estimate: f64,
    /// The world's value.
    pub truth: f64,
    /// The evidence behind the estimate, if counted ("(3 alarms in 4 checks over a defect)").
    pub evidence: Option<String>,
}

/// The perception checks' recall and the collapse rate: estimate vs hidden world.
pub fn checks_vs_world(world: &WorldConfig, ev: &Evaluators) -> Vec<RateRow> {
    let d = &world.detection;
    let (n, k) = ev.structure_recall;
    let mut rows = vec![RateRow {
        label: "AnomalyCheck recall".into(),
        estimate: ev.p_recall(schema::plan::STRUCTURE_CHECK),
        truth: d.structure_tpr,
        evidence: Some(format!("({k} alarms in {n} checks over a defect)")),
    }];
    for check in planner::assemble::PER_ACTION_CHECKS {
        rows.push(RateRow {
            label: format!("{check} recall"),
            estimate: ev.p_recall(check),
            truth: d.perception_tpr,
            evidence: None,
        });
    }
    let (n, k) = ev.structure_false_alarms;
    rows.push(RateRow {
        label: "AnomalyCheck false alarm".into(),
        estimate: ev.p_structure_false_alarm(),
        truth: d.structure_fpr,
        evidence: Some(format!("({k} alarms in {n} checks over an intact structure{})", interval_note(n, k))),
    });
    for check in planner::assemble::PER_ACTION_CHECKS {
        let (n, k) = ev.false_alarms.get(check).copied().unwrap_or((0, 0));
        rows.push(RateRow {
            label: format!("{check} false alarm"),
            estimate: ev.p_false_alarm(check),
            truth: d.perception_fpr,
            evidence: Some(format!("({k} retries of {n} verified successes{})", interval_note(n, k))),
        });
    }
    let (n, k) = ev.collapse;
    rows.push(RateRow {
        label: "collapse per step".into(),
        estimate: ev.p_collapse(),
        truth: world.failure.collapse_per_step_after_defect,
        evidence: Some(format!("({k} collapses in {n} step ends with an unnoticed defect)")),
    });
    rows
}

/// The 95% Wilson interval of `k` in `n`, as a note (", 95% [lo, hi]"; empty without data).
fn interval_note(n: u64, k: u64) -> String {
    query::udf::wilson(k as f64, n as f64, 0.95).map(|(lo, hi)| format!(", 95% [{lo:.3}, {hi:.3}]")).unwrap_or_default()
}

/// Per round: (transits, cumulative regret) of the logged transit algorithm choices.
pub fn regret_by_round(
    world: &WorldConfig,
    data: &TrainingData,
    run_round: &HashMap<String, u32>,
    kappa: f64,
) -> BTreeMap<u32, (u64, f64)> {
    let mut out: BTreeMap<u32, (u64, f64)> = BTreeMap::new();
    for i in data.invocations.iter().filter(|i| i.skill == skill::TRANSIT) {
        let Some(&round) = run_round.get(&i.run_id) else { continue };
        let best = [policy::RRT_CONNECT, policy::BIT_STAR]
            .iter()
            .map(|p| world.transit_reward(p, i.cluttered, kappa))
            .fold(f64::NEG_INFINITY, f64::max);
        let e = out.entry(round).or_default();
        e.0 += 1;
        e.1 += best - world.transit_reward(&i.policy, i.cluttered, kappa);
    }
    out
}
