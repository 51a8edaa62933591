//! Scores of probabilistic predictions: log-loss, Brier score, expected calibration error.

use serde::{Deserialize, Serialize};

/// Scores of one model on one data set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// Predictions scored.
    pub n: u64,
    /// Mean negative log-likelihood (nats).
    pub log_loss: f64,
    /// Mean squared error of the probability.
    pub brier: f64,
    /// Expected calibration error over 10 equal-width bins.
    pub ece: f64,
}

/// Scores predictions `p` of outcomes `y` (true = failed).
pub fn score(p: &[f64], y: &[bool]) -> Scores {
    let n = p.len().min(y.len());
    if n == 0 {
        return Scores { n: 0, log_loss: 0.0, brier: 0.0, ece: 0.0 };
    }
    let eps = 1e-6;
    let (mut ll, mut br) = (0.0, 0.0);
    let mut bins = [(0.0f64, 0.0f64, 0u64); 10];
    for (pi, yi) in p.iter().zip(y) {
        let q = pi.clamp(eps, 1.0 - eps);
        let t = *yi as u8 as f64;
        ll -= t * q.ln() + (1.0 - t) * (1.0 - q).ln();
        br += (q - t).powi(2);
        let b = ((q * 10.0) as usize).min(9);
        bins[b].0 += q;
        bins[b].1 += t;
        bins[b].2 += 1;
    }
    let ece = bins.iter().filter(|b| b.2 > 0).map(|b| (b.0 - b.1).abs()).sum::<f64>() / n as f64;
    Scores { n: n as u64, log_loss: ll / n as f64, brier: br / n as f64, ece }
}

/// One skill key's held-out calibration: how often it failed against what each model predicted
/// on average. Pooled scores hide a sparse key predicted far off (a handful of handovers among
/// thousands of picks and checks); this shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillCalibration {
    /// Skill key (`Transit/<policy>` for transits).
    pub skill: String,
    /// Held-out invocations.
    pub n: u64,
    /// Of them failed.
    pub failures: u64,
    /// Mean p_fail of the Beta-Binomial (+ wear).
    pub beta_binomial: f64,
    /// Mean p_fail of the logistic classifier (None when it could not be fitted).
    pub logistic: Option<f64>,
}

/// Per skill key (sorted), the failures of `y` against the mean of `p_bb` and of `p_logistic`.
pub fn per_skill(keys: &[String], y: &[bool], p_bb: &[f64], p_logistic: Option<&[f64]>) -> Vec<SkillCalibration> {
    let mut by: std::collections::BTreeMap<&str, (u64, u64, f64, f64)> = Default::default();
    for (k, key) in keys.iter().enumerate() {
        let e = by.entry(key).or_default();
        e.0 += 1;
        e.1 += y[k] as u64;
        e.2 += p_bb[k];
        e.3 += p_logistic.map_or(0.0, |p| p[k]);
    }
    by.into_iter()
        .map(|(skill, (n, failures, bb, lg))| SkillCalibration {
            skill: skill.to_string(),
            n,
            failures,
            beta_binomial: bb / n as f64,
            logistic: p_logistic.map(|_| lg / n as f64),
        })
        .collect()
}
