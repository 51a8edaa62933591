//! Retraining: read the lake, fit every evaluator on all but the most recent runs, score on
//! those, store the next registry version and promote it only if it is not worse than the
//! serving one on the same held-out runs.

use crate::data::{self, TrainingData};
use crate::model::{Evaluators, CONTEXT_KEYS};
use crate::registry::{Registry, RegistryError};
use serde_json::json;
use std::path::Path;

/// Options of a retrain.
#[derive(Debug, Clone)]
pub struct RetrainOptions {
    /// Fraction of the most recent runs held out (default 0.2).
    pub holdout: f64,
    /// Duration weight κ of the bandit reward.
    pub kappa: f64,
    /// skillbase version, recorded in the artifact.
    pub code_version: String,
    /// Fit a new version even if the lake has not changed.
    pub force: bool,
}

impl Default for RetrainOptions {
    fn default() -> Self {
        RetrainOptions {
            holdout: 0.2,
            kappa: crate::bandit::DEFAULT_KAPPA,
            code_version: env!("CARGO_PKG_VERSION").into(),
            force: false,
        }
    }
}

/// What a retrain did.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// The lake holds what the latest version saw: nothing stored.
    NothingNew {
        /// Latest stored version.
        latest: u32,
    },
    /// Stored and promoted.
    Promoted {
        /// The new version.
        version: u32,
        /// The version it replaced.
        previous: Option<u32>,
    },
    /// Stored but not promoted: the held-out runs hold no invocation to score it on.
    Unscored {
        /// The new version.
        version: u32,
        /// The version still serving, if any.
        current: Option<u32>,
    },
    /// Stored but not promoted: the serving version stays.
    Kept {
        /// The new version.
        version: u32,
        /// The version still serving.
        current: u32,
        /// Why.
        reason: String,
    },
}

/// Errors of a retrain.
#[derive(Debug, thiserror::Error)]
pub enum RetrainError {
    /// Reading the lake failed.
    #[error(transparent)]
    Data(#[from] data::DataError),
    /// The registry failed.
    #[error(transparent)]
    Registry(#[from] RegistryError),
    /// Too little data.
    #[error("{0}")]
    NoData(String),
    /// A model's held-out log-loss is not a number: it cannot be compared.
    #[error(
        "{model} scores NaN on the {invocations} held-out invocations: no comparison is possible (a NaN serving \
         version is repaired by pointing the registry's `current` link at a sound version)"
    )]
    NotANumber {
        /// Which model: `the candidate` or `vN, the serving version`.
        model: String,
        /// Held-out invocations scored.
        invocations: usize,
    },
}

/// A retrain's result.
#[derive(Debug, Clone)]
pub struct RetrainReport {
    /// The decision.
    pub decision: Decision,
    /// The candidate (None when nothing new).
    pub candidate: Option<Evaluators>,
    /// Log lines (one event each, `key=value` style).
    pub lines: Vec<String>,
}

/// Retrains from the lake at `lake` into the registry at `registry`.
pub async fn retrain(lake: &str, registry: &Path, opts: &RetrainOptions) -> Result<RetrainReport, RetrainError> {
    let reg = Registry::open(registry)?;
    let _lock = reg.lock()?;
    let data = data::load(lake, query::AsOf::Latest).await?;
    let mut lines = vec![format!(
        "read lake={lake} version={} runs={} invocations={} offsets={}",
        data.lake_version.map(|v| v.to_string()).unwrap_or("none".into()),
        data.runs.len(),
        data.invocations.len(),
        data.offsets.len()
    )];
    if data.runs.len() < 2 || data.invocations.is_empty() {
        return Err(RetrainError::NoData(format!(
            "{lake}: {} run(s) with {} invocations: retraining needs at least 2 runs (ingest some logs first)",
            data.runs.len(),
            data.invocations.len()
        )));
    }
    if let Some(&latest) = reg.versions()?.last() {
        let prev = reg.load(latest)?;
        if prev.watermark.fingerprint == data.fingerprint && !opts.force {
            if prev.context_keys == CONTEXT_KEYS {
                lines.push(format!(
                    "nothing new since v{latest} (same {} source files): no new version",
                    data.runs.len()
                ));
                return Ok(RetrainReport { decision: Decision::NothingNew { latest }, candidate: None, lines });
            }
            lines.push(format!(
                "refitting: v{latest} is keyed by context keys v{} and this build by v{CONTEXT_KEYS} (same {} source files)",
                prev.context_keys,
                data.runs.len()
            ));
        }
    }
    let (train, holdout) = data.split(opts.holdout);
    let candidate = Evaluators::fit(&train, &holdout, opts.kappa, &opts.code_version);
    lines.push(format!(
        "fitted train_runs={} holdout_runs={} serving={:?} logloss_bb={:.5} logloss_logistic={} logloss_static={:.5}",
        train.runs.len(),
        holdout.runs.len(),
        candidate.serving,
        candidate.metrics.beta_binomial.log_loss,
        candidate.metrics.logistic.as_ref().map(|s| format!("{:.5}", s.log_loss)).unwrap_or("none".into()),
        candidate.metrics.static_model.log_loss
    ));
    let alarms: Vec<String> = planner::assemble::PER_ACTION_CHECKS
        .iter()
        .map(|c| {
            let (n, k) = candidate.false_alarms.get(*c).copied().unwrap_or((0, 0));
            format!("{c}={:.4}({k}/{n})", candidate.p_false_alarm(c))
        })
        .collect();
    lines.push(format!(
        "retries max_attempts={} false_alarms {}",
        match (candidate.max_attempts, candidate.max_attempts_logged) {
            (0, _) => "unknown".to_string(),
            (n, true) => n.to_string(),
            (n, false) => format!("{n}(at least; no run aborted yet)"),
        },
        alarms.join(" ")
    ));
    let (exposures, falls) = candidate.collapse;
    lines.push(format!(
        "defects collapse_per_step={:.4}({falls}/{exposures} step ends with an unnoticed defect)",
        candidate.p_collapse()
    ));
    let recalls: Vec<String> = planner::assemble::PER_ACTION_CHECKS
        .iter()
        .map(|c| {
            let (n, k) = candidate.verified_failures(c);
            format!("{c}={:.3}({k}/{n} checked failures noticed)", candidate.p_recall(c))
        })
        .collect();
    let (n, k) = candidate.structure_recall;
    lines.push(format!(
        "checks recall {} {}={:.3}({k}/{n} checks over a defect alarmed)",
        recalls.join(" "),
        schema::plan::STRUCTURE_CHECK,
        candidate.p_recall(schema::plan::STRUCTURE_CHECK)
    ));
    let (n, k) = candidate.structure_false_alarms;
    lines.push(format!(
        "structure checks false_alarms={:.4}({k}/{n} checks over an intact structure) intervention_s={}",
        candidate.p_structure_false_alarm(),
        candidate
            .intervention_s
            .map(|s| format!("{s:.1}"))
            .unwrap_or_else(|| format!("{:.1}(assumed: no alarm yet)", planner::assemble::ASSUMED_INTERVENTION_S))
    ));
    let (decision, candidate) = submit(&reg, candidate, &holdout)?;
    lines.push(match &decision {
        Decision::Promoted { version, previous } => format!(
            "promoted v{version} to current (was {})",
            previous.map(|p| format!("v{p}")).unwrap_or("none".into())
        ),
        Decision::Kept { version, current, reason } => format!("stored v{version}, kept v{current}: {reason}"),
        Decision::Unscored { version, current } => format!(
            "stored v{version}, not promoted: the held-out runs hold no invocation to score it on (serving: {})",
            current.map(|c| format!("v{c}")).unwrap_or("none".into())
        ),
        Decision::NothingNew { latest } => format!("nothing new since v{latest}"),
    });
    Ok(RetrainReport { decision, candidate: Some(candidate), lines })
}

/// Stores `candidate` and promotes it if its serving model's log-loss on `holdout` is not worse
/// than the current version's on the same runs (or if nothing serves yet). No held-out
/// invocation: stored, not promoted. A NaN score (candidate or serving): an error, nothing stored.
pub fn submit(
    reg: &Registry,
    mut candidate: Evaluators,
    holdout: &TrainingData,
) -> Result<(Decision, Evaluators), RetrainError> {
    let invocations = holdout.invocations.len();
    let nan = |model: String| RetrainError::NotANumber { model, invocations };
    let cand = candidate.score_on(holdout);
    if cand.log_loss.is_nan() {
        return Err(nan("the candidate".into()));
    }
    let current = match reg.current_version() {
        Some(v) => Some((v, reg.load(v)?)),
        None => None,
    };
    let verdict = match &current {
        Some((v, cur)) => {
            let s = cur.score_on(holdout);
            if s.log_loss.is_nan() {
                return Err(nan(format!("v{v}, the serving version,")));
            }
            Some((*v, s.log_loss, cand.log_loss <= s.log_loss + 1e-9))
        }
        None => None,
    };
    let scored = invocations > 0;
    let record = json!({
        "holdout_runs": holdout.runs.len(),
        "holdout_invocations": invocations,
        "candidate_log_loss": cand.log_loss,
        "current": verdict.map(|(v, ll, _)| json!({"version": v, "log_loss": ll})),
        "promoted": scored && verdict.is_none_or(|v| v.2),
    });
    let n = reg.store(&mut candidate, &record)?;
    let decision = match verdict {
        _ if !scored => Decision::Unscored { version: n, current: current.map(|c| c.0) },
        Some((v, ll, false)) => Decision::Kept {
            version: n,
            current: v,
            reason: format!(
                "held-out log-loss {:.5} is worse than v{v}'s {:.5} on the same {} runs",
                cand.log_loss,
                ll,
                holdout.runs.len()
            ),
        },
        other => {
            reg.promote(n)?;
            Decision::Promoted { version: n, previous: other.map(|o| o.0) }
        }
    };
    Ok((decision, candidate))
}
