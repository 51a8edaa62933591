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
