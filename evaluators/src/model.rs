//! The evaluator artifact: every fitted model, the serving choice, and the planner's `CostModel`.

use crate::bandit::{self, BanditContext, LinUcb, Thompson};
use crate::classifier::{Classifier, Features};
use crate::data::{Invocation, RunRow, TrainingData};
use crate::durations::DurationModel;
use crate::failure::{height_band, skill_key, FailureContext, FailureModel};
use crate::kalman::CorrectorModel;
use crate::metrics::{per_skill, score, Scores, SkillCalibration};
use crate::wear::WearModel;
use planner::{CostModel, SkillContext, StaticCostModel};
use schema::vocab::skill;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `format` tag of an artifact.
pub const FORMAT: &str = "skillbase.evaluators";

/// Version of the context keys the models are keyed by (height bands, [`height_band`]; brick
/// instances, [`WearModel::key`]): 1 had one `9+` band, 2 splits it into `9-12`, `13-16` and
/// `17+`, 3 keys brick wear by design and brick instead of the brick's name alone. An artifact of another version still
/// loads, but its keys miss this build's lookups, which fall back to coarser levels; `retrain`
/// refits it even when the lake has not changed.
pub const CONTEXT_KEYS: u32 = 3;

/// The context-key version of artifacts written before it was recorded.
fn context_keys_v1() -> u32 {
    1
}

/// Which failure model serves p_fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Serving {
    /// The hierarchical Beta-Binomial with brick wear.
    BetaBinomial,
    /// The calibrated logistic classifier.
    Logistic,
}

/// What the artifact was fitted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Watermark {
    /// Delta version of the lake's `files` registry.
    pub lake_version: Option<u64>,
    /// sha256 over the visible source files.
    pub fingerprint: String,
    /// Runs in the lake.
    pub runs: u64,
    /// Runs fitted on.
    pub train_runs: u64,
    /// Held-out runs (the most recent).
    pub holdout_runs: Vec<String>,
    /// Atomic invocations fitted on.
    pub train_invocations: u64,
}

/// Held-out scores of each candidate failure model, and of the corrector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Static cost model (the planner's default).
    pub static_model: Scores,
    /// Hierarchical Beta-Binomial (+ wear).
    pub beta_binomial: Scores,
    /// Logistic classifier (None when it could not be fitted).
    pub logistic: Option<Scores>,
    /// The p_fail the planner predicted and logged with each held-out invocation (calibration of
    /// what was actually used; invocations without a logged prediction are left out).
    pub logged_predictions: Scores,
    /// One-step-ahead RMS error of the corrector's tool-offset prediction (mm).
    pub corrector_rmse_mm: f64,
    /// The same without correction (mm).
    pub uncorrected_rmse_mm: f64,
    /// Per skill key, held-out failures against each model's mean prediction (empty in artifacts
    /// fitted before it was recorded).
    #[serde(default)]
    pub per_skill: Vec<SkillCalibration>,
}

/// Every fitted evaluator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluators {
    /// Always [`FORMAT`].
    pub format: String,
    /// Registry version (0 before it is stored).
    pub version: u32,
    /// skillbase version that fitted it.
    pub code_version: String,
    /// Version of the context keys it was fitted with ([`CONTEXT_KEYS`] when this build fitted it).
    #[serde(default = "context_keys_v1")]
    pub context_keys: u32,
    /// Data it saw.
    pub watermark: Watermark,
    /// Failure model.
    pub failure: FailureModel,
    /// Brick wear.
    pub wear: WearModel,
    /// Duration ratios.
    pub durations: DurationModel,
    /// Thompson sampler for transit algorithms.
    pub thompson: Thompson,
    /// LinUCB for transit algorithms.
    pub linucb: LinUcb,
    /// Calibration corrector.
    pub corrector: CorrectorModel,
    /// Logistic classifier.
    pub classifier: Option<Classifier>,
    /// Which failure model serves.
    pub serving: Serving,
    /// Share of logged transits that were cluttered, by `near|free` and height band: (n, cluttered).
    pub clutter: BTreeMap<String, (u64, u64)>,
    /// Per skill key: (failures of unverified invocations whose detection is known, detected):
    /// how often the skill's own checks (force) notice its failures.
    pub detection: BTreeMap<String, (u64, u64)>,
    /// Per perception check (DetectPick, …): (successes it verified, of them retried): how often
    /// it raises a false alarm (a verified success is retried only on the check's word).
    #[serde(default)]
    pub false_alarms: BTreeMap<String, (u64, u64)>,
    /// Attempts an action gets before the run aborts, as the logs show it: one more than the
    /// attempt index of a noticed failure that was not retried or of the last action of an aborted
    /// run; before a log shows the limit, the lower bound the logged retries give (0: no retry).
    #[serde(default)]
    pub max_attempts: u32,
    /// Whether a log showed the attempt limit itself (else `max_attempts` is a lower bound).
    #[serde(default)]
    pub max_attempts_logged: bool,
    /// Step ends the structure went through holding a defect no check had had a chance to find,
    /// and of them the ones where it collapsed: (exposures, collapses) ([`collapses`]).
    #[serde(default)]
    pub collapse: (u64, u64),
    /// Structure checks (AnomalyCheck) run while the structure held an unnoticed defect, and how
    /// many of them raised the alarm ([`structure_recall`]).
    #[serde(default)]
    pub structure_recall: (u64, u64),
    /// Structure checks run over an intact structure, and how many of them raised the alarm
    /// ([`structure_alarms`]).
    #[serde(default)]
    pub structure_false_alarms: (u64, u64),
    /// The cell's pause after a structure check's alarm (s; [`intervention_s`]), None before an
    /// alarm was logged.
    #[serde(default)]
    pub intervention_s: Option<f64>,
    /// Per skill (and transit policy): failed invocations a perception check verified, and how
    /// many of those failures were noticed (by the skill's own force check or the perception
    /// check); with [`Evaluators::detection`] this gives the per-action checks' recall.
    #[serde(default)]
    pub verified_detection: BTreeMap<String, (u64, u64)>,
    /// Per perception check: the share of the failures it guards against that it catches
    /// ([`fit_recalls`]).
    #[serde(default)]
    pub recall: BTreeMap<String, f64>,
    /// Held-out scores.
    pub metrics: Metrics,
}

/// A failure prediction request.
#[derive(Debug, Clone)]
pub struct Query<'a> {
    /// Design (brick instances are named per design).
    pub design: &'a str,
    /// Atomic skill.
    pub skill: &'a str,
    /// Policy (algorithm).
    pub policy: &'a str,
    /// Robot.
    pub robot: &'a str,
    /// Brick instance.
    pub brick: Option<&'a str>,
    /// Brick type.
    pub brick_type: u32,
    /// Layer.
    pub layer: i64,
    /// Supported step.
    pub supported: bool,
    /// Near the structure.
    pub near_structure: bool,
    /// Previous uses of the brick (None: the wear model's next use count).
    pub brick_uses: Option<f64>,
    /// Inserted perception check.
    pub inserted: bool,
}

impl<'a> Query<'a> {
    /// The request of a logged invocation.
    pub fn of(i: &'a Invocation) -> Query<'a> {
        Query {
            design: &i.design,
            skill: &i.skill,
            policy: &i.policy,
            robot: &i.robot,
            brick: i.brick.as_deref(),
            brick_type: i.brick_type,
            layer: i.layer,
            supported: i.supported,
            near_structure: i.near_structure,
            brick_uses: Some(i.brick_uses as f64),
            inserted: i.inserted,
        }
    }
}

fn clutter_key(near: bool, layer: i64) -> String {
    format!("{} | {}", if near { "near" } else { "free" }, height_band(layer))
}

impl Evaluators {
    /// Fits every evaluator on `train` and scores the failure models on `holdout`.
    pub fn fit(train: &TrainingData, holdout: &TrainingData, kappa: f64, code_version: &str) -> Evaluators {
        let invs = &train.invocations;
        let arms: Vec<String> = {
            let mut v: Vec<String> =
                invs.iter().filter(|i| i.skill == skill::TRANSIT).map(|i| i.policy.clone()).collect();
            v.sort();
            v.dedup();
            v
        };
        let mut thompson = Thompson::new(&arms, kappa);
        let mut linucb = LinUcb::new(&arms, kappa, 0.5);
        for p in bandit::pulls(invs) {
            thompson.update(&p);
            linucb.update(&p);
        }
        let mut clutter: BTreeMap<String, (u64, u64)> = BTreeMap::new();
        for i in invs.iter().filter(|i| i.skill == skill::TRANSIT) {
            let e = clutter.entry(clutter_key(i.near_structure, i.layer)).or_default();
            e.0 += 1;
            e.1 += i.cluttered as u64;
        }
        let mut detection: BTreeMap<String, (u64, u64)> = BTreeMap::new();
        let mut verified_detection: BTreeMap<String, (u64, u64)> = BTreeMap::new();
        for i in invs.iter().filter(|i| i.failed && !i.inserted) {
            if let Some(d) = i.detected {
                let map = if i.verified { &mut verified_detection } else { &mut detection };
                let e = map.entry(skill_key(&i.skill, &i.policy)).or_default();
                e.0 += 1;
                e.1 += d as u64;
            }
        }
        let (false_alarms, max_attempts, max_attempts_logged) = retries(invs, &train.runs);
        let collapse = collapses(invs, &train.runs);
        let (structure_recall, structure_false_alarms) = structure_alarms(invs);
        let intervention_s = intervention_s(invs);
        let recall = fit_recalls(structure_recall, &verified_detection, &detection);
        let mut e = Evaluators {
            format: FORMAT.into(),
            version: 0,
            code_version: code_version.into(),
            context_keys: CONTEXT_KEYS,
            watermark: Watermark {
                lake_version: train.lake_version,
                fingerprint: train.fingerprint.clone(),
                runs: (train.runs.len() + holdout.runs.len()) as u64,
                train_runs: train.runs.len() as u64,
                holdout_runs: holdout.runs.iter().map(|r| r.run_id.clone()).collect(),
                train_invocations: invs.len() as u64,
            },
            failure: FailureModel::fit(invs),
            wear: WearModel::fit(invs),
            durations: DurationModel::fit(invs),
            thompson,
            linucb,
            corrector: CorrectorModel::fit(&train.offsets),
            classifier: Classifier::fit(invs),
            serving: Serving::BetaBinomial,
            clutter,
            detection,
            false_alarms,
            max_attempts,
            max_attempts_logged,
            collapse,
            recall,
            structure_recall,
            structure_false_alarms,
            intervention_s,
            verified_detection,
            metrics: Metrics {
                static_model: score(&[], &[]),
                beta_binomial: score(&[], &[]),
                logistic: None,
                logged_predictions: score(&[], &[]),
                corrector_rmse_mm: 0.0,
                uncorrected_rmse_mm: 0.0,
                per_skill: vec![],
            },
        };
        let y: Vec<bool> = holdout.invocations.iter().map(|i| i.failed).collect();
        let stat = StaticCostModel::default();
        let p_static: Vec<f64> = holdout.invocations.iter().map(|i| stat.p_fail(&static_ctx(i))).collect();
        let p_bb: Vec<f64> = holdout.invocations.iter().map(|i| e.p_beta_binomial(&Query::of(i))).collect();
        e.metrics.static_model = score(&p_static, &y);
        let (pl, yl): (Vec<f64>, Vec<bool>) =
            holdout.invocations.iter().filter_map(|i| i.predicted_p_fail.map(|p| (p, i.failed))).unzip();
        e.metrics.logged_predictions = score(&pl, &yl);
        e.metrics.beta_binomial = score(&p_bb, &y);
        let p_log: Option<Vec<f64>> =
            e.classifier.as_ref().map(|_| holdout.invocations.iter().map(|i| e.p_logistic(&Query::of(i))).collect());
        e.metrics.logistic = p_log.as_ref().map(|p| score(p, &y));
        let keys: Vec<String> = holdout.invocations.iter().map(|i| skill_key(&i.skill, &i.policy)).collect();
        e.metrics.per_skill = per_skill(&keys, &y, &p_bb, p_log.as_deref());
        let (rf, r0) = e.corrector.rmse(&holdout.offsets);
        e.metrics.corrector_rmse_mm = rf;
        e.metrics.uncorrected_rmse_mm = r0;
        if let Some(l) = &e.metrics.logistic {
            if l.n > 0 && l.log_loss < e.metrics.beta_binomial.log_loss {
                e.serving = Serving::Logistic;
            }
        }
        e
    }

    /// Failure probability from the Beta-Binomial hierarchy, adjusted by brick wear for picks.
    pub fn p_beta_binomial(&self, q: &Query) -> f64 {
        let key = skill_key(q.skill, q.policy);
        let est = self.failure.estimate(&FailureContext {
            skill: &key,
            robot: q.robot,
            brick_type: q.brick_type,
            layer: q.layer,
            supported: q.supported,
            near_structure: q.near_structure,
        });
        let mut p = est.p;
        if q.skill == skill::PICK && !q.inserted {
            let uses = q.brick_uses.unwrap_or_else(|| self.wear.next_uses(q.design, q.brick));
            p += self.wear.pick_p_at(q.design, q.brick, uses) - self.wear.mean_pick_p();
        }
        p.clamp(1e-4, 0.95)
    }

    /// Failure probability from the logistic classifier (the Beta-Binomial when it is absent).
    pub fn p_logistic(&self, q: &Query) -> f64 {
        let Some(c) = &self.classifier else { return self.p_beta_binomial(q) };
        let key = skill_key(q.skill, q.policy);
        let uses = q.brick_uses.unwrap_or_else(|| self.wear.next_uses(q.design, q.brick));
        c.p_fail(&Features {
            skill: &key,
            robot: q.robot,
            layer: q.layer,
            supported: q.supported,
            near_structure: q.near_structure,
            brick_uses: uses,
        })
        .clamp(1e-4, 0.95)
    }

    /// Failure probability from the serving model.
    pub fn p_fail_of(&self, q: &Query) -> f64 {
        match self.serving {
            Serving::BetaBinomial => self.p_beta_binomial(q),
            Serving::Logistic => self.p_logistic(q),
        }
    }

    /// Scores of the serving model on `data`.
    pub fn score_on(&self, data: &TrainingData) -> Scores {
        let y: Vec<bool> = data.invocations.iter().map(|i| i.failed).collect();
        let p: Vec<f64> = data.invocations.iter().map(|i| self.p_fail_of(&Query::of(i))).collect();
        score(&p, &y)
    }

    /// Posterior mean probability that the skill's own checks notice its failure (Beta(1, 1) prior).
    pub fn p_detect(&self, skill: &str, policy: &str) -> f64 {
        let (n, d) = self.detection.get(&skill_key(skill, policy)).copied().unwrap_or((0, 0));
        (d as f64 + 1.0) / (n as f64 + 2.0)
    }

    /// Probability that perception check `check` flags a success as a failure: the posterior mean
    /// of its own counts, shrunk toward [`Evaluators::p_false_alarm_pooled`] (empirical Bayes:
    /// the per-action checks share one camera classifier, so a check the plans never inserted
    /// starts from what the others showed instead of a fixed guess).
    pub fn p_false_alarm(&self, check: &str) -> f64 {
        false_alarm_mean(self.false_alarms.get(check).copied().unwrap_or((0, 0)), self.p_false_alarm_pooled())
    }

    /// False-alarm rate of the per-action perception checks pooled (posterior mean of all their
    /// counts, prior mean [`planner::assemble::CHECK_FALSE_ALARM`]).
    pub fn p_false_alarm_pooled(&self) -> f64 {
        let counts = self
            .false_alarms
            .iter()
            .filter(|(c, _)| planner::assemble::PER_ACTION_CHECKS.contains(&c.as_str()))
            .fold((0, 0), |(n, k), (_, v)| (n + v.0, k + v.1));
        false_alarm_mean(counts, planner::assemble::CHECK_FALSE_ALARM)
    }

    /// Probability that a structure check raises a false alarm on an intact structure (posterior
    /// mean of [`Evaluators::structure_false_alarms`], the per-action checks' prior: 10 checks at
    /// [`planner::assemble::CHECK_FALSE_ALARM`]).
    pub fn p_structure_false_alarm(&self) -> f64 {
        false_alarm_mean(self.structure_false_alarms, planner::assemble::CHECK_FALSE_ALARM)
    }

    /// The intervention pause an alarm costs (s): the fitted [`Evaluators::intervention_s`], or
    /// before any alarm was logged [`planner::assemble::ASSUMED_INTERVENTION_S`].
    pub fn pause_s(&self) -> f64 {
        self.intervention_s.unwrap_or(planner::assemble::ASSUMED_INTERVENTION_S)
    }

    /// Probability that a structure holding an unnoticed defect collapses by the end of a step
    /// (posterior mean of [`Evaluators::collapse`] under a Jeffreys Beta(½, ½) prior).
    pub fn p_collapse(&self) -> f64 {
        let (n, k) = self.collapse;
        (k as f64 + 0.5) / (n as f64 + 1.0)
    }

    /// Share of the failures it guards against that perception check `check` catches (fitted,
    /// [`Evaluators::recall`]; the planner's assumed [`planner::assemble::CHECK_RECALL`] for a
    /// check not fitted).
    pub fn p_recall(&self, check: &str) -> f64 {
        self.recall.get(check).copied().unwrap_or(planner::assemble::CHECK_RECALL)
    }

    /// Failures that perception check `check` verified, and how many of them were noticed (summed
    /// over the skills it verifies, [`Evaluators::verified_detection`]).
    pub fn verified_failures(&self, check: &str) -> (u64, u64) {
        self.verified_detection
            .iter()
            .filter(|(key, _)| verified_by(key, check))
            .fold((0, 0), |(n, k), (_, v)| (n + v.0, k + v.1))
    }

    /// Whether a transit in this context is predicted to be cluttered (most logged ones were).
    pub fn predicts_cluttered(&self, near: bool, layer: i64) -> bool {
        self.clutter.get(&clutter_key(near, layer)).is_some_and(|(n, c)| *c * 2 > *n)
    }

    /// The transit algorithm the bandit prefers (posterior mean) in a planning context.
    pub fn transit_policy(&self, near: bool, layer: i64, default: &str) -> String {
        let ctx = BanditContext { cluttered: self.predicts_cluttered(near, layer), near_structure: near, layer };
        self.thompson.greedy(&ctx).unwrap_or_else(|| default.to_string())
    }

    fn query<'a>(&self, ctx: &'a SkillContext, policy: &'a str) -> Query<'a> {
        Query {
            design: ctx.design,
            skill: ctx.skill,
            policy,
            robot: ctx.robot,
            brick: ctx.brick,
            brick_type: ctx.brick_type,
            layer: ctx.layer,
            supported: ctx.supported,
            near_structure: ctx.near_structure,
            brick_uses: None,
            inserted: ctx.goal == "inspect",
        }
    }
}

/// The static model's view of a logged invocation.
fn static_ctx(i: &Invocation) -> SkillContext<'_> {
    SkillContext {
        design: &i.design,
        skill: &i.skill,
        meta_skill: &i.meta_skill,
        robot: &i.robot,
        policy: &i.policy,
        brick: i.brick.as_deref(),
        brick_type: i.brick_type,
        brick_uses: i.brick_uses.max(0) as u32,
        layer: i.layer,
        supported: i.supported,
        step_index: i.step_index.max(0) as u32,
        motion_s: 0.0,
        goal: "",
        near_structure: i.near_structure,
    }
}

impl CostModel for Evaluators {
    fn name(&self) -> String {
        format!("evaluators/v{}", self.version)
    }

    fn duration_s(&self, ctx: &SkillContext) -> f64 {
        let policy = if ctx.skill == skill::TRANSIT {
            self.transit_policy(ctx.near_structure, ctx.layer, ctx.policy)
        } else {
            ctx.policy.to_string()
        };
        let ratio = self.durations.ratio(&skill_key(ctx.skill, &policy), ctx.near_structure, ctx.layer);
        planner::cost::nominal_duration_s(ctx) * ratio
    }

    fn p_fail(&self, ctx: &SkillContext) -> f64 {
        let policy = if ctx.skill == skill::TRANSIT {
            self.transit_policy(ctx.near_structure, ctx.layer, ctx.policy)
        } else {
            ctx.policy.to_string()
        };
        self.p_fail_of(&self.query(ctx, &policy))
    }

    fn p_undetected(&self, ctx: &SkillContext) -> f64 {
        self.p_fail(ctx) * (1.0 - self.p_detect(ctx.skill, ctx.policy))
    }

    fn false_alarm(&self, check: &str) -> f64 {
        self.p_false_alarm(check)
    }

    fn max_attempts(&self) -> Option<u32> {
        (self.max_attempts > 0).then_some(self.max_attempts)
    }

    fn collapse_per_step(&self) -> f64 {
        self.p_collapse()
    }

    fn check_recall(&self, check: &str) -> f64 {
        self.p_recall(check)
    }

    fn intervention_s(&self) -> f64 {
        self.pause_s()
    }

    fn structure_false_alarm(&self) -> f64 {
        self.p_structure_false_alarm()
    }
}

/// Pseudo-checks of the recall prior (mode [`planner::assemble::CHECK_RECALL`]): a few dozen
/// logged failures outweigh it.
pub const RECALL_PRIOR_N: f64 = 10.0;

/// Fits the recall of every perception check: the posterior mode of r under a Beta(1 +
/// [`RECALL_PRIOR_N`] × CHECK_RECALL, 1 + [`RECALL_PRIOR_N`] × (1 − CHECK_RECALL)) prior. The
/// structure check's alarms over a defect (`structure`) are binomial in r. A per-action check's
/// verified failures count as noticed when the skill's own force check noticed them (d) or the
/// check did (r): P = 1 − (1 − d)(1 − r), with d unknown but for the skill's unverified failures
/// (`detection`, a Beta(1, 1) prior), so each skill's likelihood integrates d out over its
/// posterior — a skill whose every failure was verified says little about r.
fn fit_recalls(
    structure: (u64, u64),
    verified: &BTreeMap<String, (u64, u64)>,
    detection: &BTreeMap<String, (u64, u64)>,
) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    out.insert(schema::plan::STRUCTURE_CHECK.to_string(), recall_mode(&[(vec![(0.0, 0.0)], structure)]));
    for check in planner::assemble::PER_ACTION_CHECKS {
        let groups: Vec<RecallGroup> = verified
            .iter()
            .filter(|(key, _)| verified_by(key, check))
            .map(|(key, &counts)| {
                let (n, k) = detection.get(key).copied().unwrap_or((0, 0));
                let d: Vec<(f64, f64)> = (0..200)
                    .map(|j| {
                        let d = (f64::from(j) + 0.5) / 200.0;
                        (d, k as f64 * d.ln() + (n - k.min(n)) as f64 * (1.0 - d).ln())
                    })
                    .collect();
                (d, counts)
            })
            .collect();
        out.insert(check.to_string(), recall_mode(&groups));
    }
    out
}

/// Whether perception check `check` verifies the skill of skill key `key` (`Transit/<policy>` or
/// the skill).
fn verified_by(key: &str, check: &str) -> bool {
    planner::assemble::check_for(key.split('/').next().unwrap_or(key)) == Some(check)
}

/// The checked failures of one skill: its own-detection grid of (d, log weight), and (n checked
/// failures, k of them noticed).
type RecallGroup = (Vec<(f64, f64)>, (u64, u64));

/// The r on a grid of step 0.001 that maximises the recall prior times the likelihood of
/// `groups`.
fn recall_mode(groups: &[RecallGroup]) -> f64 {
    let prior = planner::assemble::CHECK_RECALL;
    let (a, b) = (1.0 + RECALL_PRIOR_N * prior, 1.0 + RECALL_PRIOR_N * (1.0 - prior));
    let log_post = |r: f64| {
        let mut l = (a - 1.0) * r.ln() + (b - 1.0) * (1.0 - r).ln();
        for (grid, (n, k)) in groups {
            let terms: Vec<f64> = grid
                .iter()
                .map(|&(d, w)| {
                    let miss = ((1.0 - d) * (1.0 - r)).clamp(1e-12, 1.0);
                    w + *k as f64 * (1.0 - miss).max(1e-12).ln() + (n - k.min(n)) as f64 * miss.ln()
                })
                .collect();
            let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            l += top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln();
        }
        l
    };
    (1..1000).map(|i| f64::from(i) / 1000.0).max_by(|x, y| log_post(*x).total_cmp(&log_post(*y))).unwrap_or(prior)
}

/// How often a structure check (AnomalyCheck) raises the alarm when the structure holds an
/// unnoticed defect, from the logged runs: (checks run over a defect, alarms)
/// ([`structure_alarms`]).
pub fn structure_recall(invs: &[Invocation]) -> (u64, u64) {
    structure_alarms(invs).0
}

/// How often structure checks raise the alarm, from the logged runs: (checks run over an unnoticed
/// defect, alarms) and (checks run over an intact structure, false alarms). Each run is walked in
/// step order, the step's actions before its structure checks; an unnoticed failure (failed,
/// `detected` false) leaves a defect until an alarm (whose intervention repairs every defect it
/// finds). A check with no logged verdict is left out.
pub fn structure_alarms(invs: &[Invocation]) -> ((u64, u64), (u64, u64)) {
    let mut by_run: BTreeMap<&str, BTreeMap<i64, Vec<&Invocation>>> = BTreeMap::new();
    for i in invs {
        by_run.entry(i.run_id.as_str()).or_default().entry(i.step_index).or_default().push(i);
    }
    let (mut over_defect, mut intact) = ((0u64, 0u64), (0u64, 0u64));
    for steps in by_run.values() {
        let mut defect = false;
        for acts in steps.values() {
            let (checks, rest): (Vec<&&Invocation>, Vec<&&Invocation>) =
                acts.iter().partition(|i| i.skill == schema::plan::STRUCTURE_CHECK);
            defect |= rest.iter().any(|i| i.failed && i.detected == Some(false) && !i.inserted);
            for c in checks {
                let Some(alarm) = c.alarm else { continue };
                let counts = if defect { &mut over_defect } else { &mut intact };
                counts.0 += 1;
                counts.1 += alarm as u64;
                if alarm {
                    defect = false;
                }
            }
        }
    }
    (over_defect, intact)
}

/// How long the cell pauses after a structure check's alarm (the corrective intervention), from
/// the logged runs: per alarm, the first stretch after the check's end in which no invocation of
/// its run is running (work already under way when the alarm came goes on, its retries too, and
/// the pause starts once it is done; the rest waits); the median over alarms, in seconds. The gap
/// to the next invocation that starts after the check would be the retry of an action that failed
/// while the check ran, not the pause. None before any alarm was logged.
pub fn intervention_s(invs: &[Invocation]) -> Option<f64> {
    let mut by_run: BTreeMap<&str, Vec<&Invocation>> = BTreeMap::new();
    for i in invs {
        by_run.entry(i.run_id.as_str()).or_default().push(i);
    }
    let mut gaps: Vec<f64> = vec![];
    for list in by_run.values_mut() {
        list.sort_by_key(|i| (i.start_ns, i.end_ns));
        for c in list.iter().filter(|i| i.skill == schema::plan::STRUCTURE_CHECK && i.alarm == Some(true)) {
            // walk the run's busy time from the check's end: the first idle stretch is the pause
            let mut busy_until = c.end_ns;
            let later = list.iter().filter(|i| i.end_ns > c.end_ns && i.invocation_id != c.invocation_id);
            for i in later {
                if i.start_ns > busy_until + IDLE_NS {
                    gaps.push((i.start_ns - busy_until) as f64 / 1e9);
                    break;
                }
                busy_until = busy_until.max(i.end_ns);
            }
        }
    }
    gaps.sort_by(f64::total_cmp);
    (!gaps.is_empty()).then(|| gaps[gaps.len() / 2])
}

/// Idle time between invocations below this is scheduling, not a pause (ns).
const IDLE_NS: i64 = 1_000_000;

/// How often a structure holding an unnoticed defect collapses by the end of a step, from the
/// logged runs: (exposures, collapses). Each run is walked in step order; once an unnoticed
/// failure (failed, `detected` false) has left a defect, every step end counts as an exposure,
/// and as a collapse when the run ended `collapse` at that step (its last one). A run leaves the
/// count at the first structure check (AnomalyCheck) after the defect, since whether that one
/// found and repaired it is not in the invocation rows; censoring there does not depend on
/// whether the structure would have collapsed, so the rate stays unbiased.
pub fn collapses(invs: &[Invocation], runs: &[RunRow]) -> (u64, u64) {
    use schema::log::reason;
    let reasons: BTreeMap<&str, &str> =
        runs.iter().filter_map(|r| r.reason.as_deref().map(|x| (r.run_id.as_str(), x))).collect();
    let mut by_run: BTreeMap<&str, Vec<&Invocation>> = BTreeMap::new();
    for i in invs {
        by_run.entry(i.run_id.as_str()).or_default().push(i);
    }
    let (mut exposures, mut falls) = (0u64, 0u64);
    for (run, list) in by_run {
        let last_step = list.iter().map(|i| i.step_index).max().unwrap_or(0);
        let mut steps: BTreeMap<i64, Vec<&Invocation>> = BTreeMap::new();
        for i in list {
            steps.entry(i.step_index).or_default().push(i);
        }
        let mut defect = false;
        for (step, acts) in steps {
            let mut censored = false;
            for i in acts {
                if i.skill == schema::plan::STRUCTURE_CHECK && defect {
                    censored = true;
                }
                if i.failed && i.detected == Some(false) && !i.inserted {
                    defect = true;
                }
            }
            if censored {
                break;
            }
            // the run's last step ended (and the structure could fall) unless it aborted there or
            // was cut off
            let why = reasons.get(run).copied();
            let ended = step < last_step
                || matches!(why, Some(reason::COLLAPSE | reason::COMPLETED | reason::COMPLETED_WITH_DEFECTS));
            if defect && ended {
                exposures += 1;
                if step == last_step && why == Some(reason::COLLAPSE) {
                    falls += 1;
                }
            }
        }
    }
    (exposures, falls)
}

/// Posterior mean of a false-alarm rate from (checks, alarms) under a prior worth
/// [`FALSE_ALARM_PRIOR_N`] checks at `prior`.
fn false_alarm_mean((n, k): (u64, u64), prior: f64) -> f64 {
    (k as f64 + FALSE_ALARM_PRIOR_N * prior) / (n as f64 + FALSE_ALARM_PRIOR_N)
}

/// Pseudo-checks of each false-alarm prior: of the pooled rate and of the structure check's,
/// whose prior mean is `planner::assemble::CHECK_FALSE_ALARM`, and of each per-action check's
/// rate, whose prior mean is the pooled rate.
pub const FALSE_ALARM_PRIOR_N: f64 = 10.0;

/// False alarms per perception check and the attempt limit, from the logged retries: the next
/// attempt of the same action (run, step, skill, robot) after a verified success means the check
/// flagged it; a noticed failure with no next attempt means the action had used up its attempts,
/// and so does the action that ended a run `aborted_after_retries` (its last attempt may have been
/// a false alarm on a success, which nothing else marks). Before either, the highest attempt
/// logged gives a lower bound; the flag says whether the limit itself was logged.
fn retries(invs: &[Invocation], runs: &[RunRow]) -> (BTreeMap<String, (u64, u64)>, u32, bool) {
    let key =
        |i: &Invocation, attempt: i64| (i.run_id.clone(), i.step_index, i.skill.clone(), i.robot.clone(), attempt);
    let attempts: std::collections::HashSet<_> =
        invs.iter().filter(|i| !i.inserted).map(|i| key(i, i.attempt)).collect();
    let mut false_alarms: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    let mut max_attempts = 0u32;
    for i in invs.iter().filter(|i| !i.inserted) {
        let retried = attempts.contains(&key(i, i.attempt + 1));
        if i.verified && !i.failed {
            if let Some(check) = planner::assemble::check_for(&i.skill) {
                let e = false_alarms.entry(check.to_string()).or_default();
                e.0 += 1;
                e.1 += retried as u64;
            }
        }
        if i.failed && i.detected == Some(true) && !retried {
            max_attempts = max_attempts.max(u32::try_from(i.attempt + 1).unwrap_or(0));
        }
    }
    // no action gets more attempts than the limit, and the one that ended an aborted run used
    // them all: once a run aborted, the highest attempt logged anywhere is the last allowed one.
    // Before any run aborted it is a lower bound, and the limit charged is the fewest attempts the
    // logs allow rather than none (which would make every retry free)
    let aborted = runs.iter().any(|r| r.reason.as_deref() == Some(schema::log::reason::ABORTED_AFTER_RETRIES));
    let logged = aborted || max_attempts > 0;
    let highest = invs.iter().filter(|i| !i.inserted).map(|i| i.attempt).max().unwrap_or(0);
    if logged || highest > 0 {
        max_attempts = max_attempts.max(u32::try_from(highest + 1).unwrap_or(0));
    }
    (false_alarms, max_attempts, logged)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An atomic invocation of run `run` from `s` to `e` seconds.
    fn inv(run: &str, id: i64, skill: &str, robot: &str, s: f64, e: f64) -> Invocation {
        Invocation {
            run_id: run.into(),
            invocation_id: id,
            skill: skill.into(),
            robot: robot.into(),
            start_ns: (s * 1e9) as i64,
            end_ns: (e * 1e9) as i64,
            ..Default::default()
        }
    }

    #[test]
    fn the_intervention_pause_starts_once_the_work_under_way_and_its_retries_are_done() {
        // run a: the left arm's check alarms at 20.3 while the right arm's transit runs; that
        // transit fails at 20.9, its retry (under way work) ends at 22.0, then the cell waits 30 s
        let mut alarm = inv("a", 28, schema::plan::STRUCTURE_CHECK, "left_arm", 19.3, 20.3);
        alarm.alarm = Some(true);
        let mut failed = inv("a", 26, "Transit", "right_arm", 18.7, 20.9);
        failed.failed = true;
        let mut invs = vec![
            inv("a", 25, "Place-Down", "left_arm", 15.7, 19.0),
            failed,
            alarm,
            inv("a", 29, "Transit", "right_arm", 20.9, 22.0),
            inv("a", 30, "Place-Down", "right_arm", 52.0, 55.1),
            inv("a", 31, "Transit", "left_arm", 52.0, 52.5),
        ];
        // run b: nothing under way, the next invocation waits the whole pause
        let mut alarm = inv("b", 5, schema::plan::STRUCTURE_CHECK, "left_arm", 9.0, 10.0);
        alarm.alarm = Some(true);
        invs.extend([
            inv("b", 4, "Place-Down", "left_arm", 6.0, 9.0),
            alarm,
            inv("b", 6, "Transit", "left_arm", 40.2, 41.0),
        ]);
        // run c: an alarm on the run's last check has nothing after it to measure
        let mut alarm = inv("c", 9, schema::plan::STRUCTURE_CHECK, "right_arm", 30.0, 31.0);
        alarm.alarm = Some(true);
        invs.push(alarm);
        // the gap to the next start after the check would have been 0.6 s in run a
        let pauses: Vec<f64> = ["a", "b"]
            .iter()
            .map(|r| {
                let one: Vec<Invocation> = invs.iter().filter(|i| i.run_id == *r).cloned().collect();
                intervention_s(&one).expect("an alarm with work after it")
            })
            .collect();
        assert!((pauses[0] - 30.0).abs() < 1e-6, "run a: {}", pauses[0]);
        assert!((pauses[1] - 30.2).abs() < 1e-6, "run b: {}", pauses[1]);
        let c: Vec<Invocation> = invs.iter().filter(|i| i.run_id == "c").cloned().collect();
        assert_eq!(intervention_s(&c), None);
        // the median over the three alarms' two measured pauses
        assert!((intervention_s(&invs).unwrap() - 30.2).abs() < 1e-6);
        // a check without an alarm pauses nothing
        assert_eq!(intervention_s(&invs.iter().filter(|i| i.alarm.is_none()).cloned().collect::<Vec<_>>()), None);
    }
}
