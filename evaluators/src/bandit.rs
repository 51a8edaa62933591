//! Transit algorithm selection as a contextual bandit.
//!
//! Reward of a pull = success − κ · (duration / nominal duration). Two policies:
//! - [`Thompson`]: per context (`free`, `cluttered`) and arm, a Beta posterior on success and a
//!   Normal posterior on the mean duration ratio; each decision samples both and takes the arm
//!   with the highest sampled reward.
//! - [`LinUcb`]: one ridge regression of the reward on context features per arm
//!   (`[1, cluttered, near_structure, layer / 10]`), choosing the highest upper confidence bound.

use crate::data::Invocation;
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Beta as BetaDist, Distribution, Normal};
use schema::vocab::skill;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Default duration weight κ of the reward.
pub const DEFAULT_KAPPA: f64 = 0.5;

/// A decision's context.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BanditContext {
    /// Transit near the structure at a height where it is cluttered.
    pub cluttered: bool,
    /// Into or out of the region over the structure.
    pub near_structure: bool,
    /// Target layer.
    pub layer: i64,
}

impl BanditContext {
    /// The Thompson sampler's discrete context.
    pub fn key(&self) -> &'static str {
        if self.cluttered {
            "cluttered"
        } else {
            "free"
        }
    }

    fn features(&self) -> DVector<f64> {
        DVector::from_vec(vec![
            1.0,
            self.cluttered as u8 as f64,
            self.near_structure as u8 as f64,
            self.layer as f64 / 10.0,
        ])
    }
}

/// One observed pull.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pull<'a> {
    /// Arm (algorithm).
    pub arm: &'a str,
    /// Context.
    pub ctx: BanditContext,
    /// Succeeded.
    pub success: bool,
    /// Duration / nominal duration.
    pub ratio: f64,
}

/// Logged transit pulls of the invocations.
pub fn pulls(invs: &[Invocation]) -> Vec<Pull<'_>> {
    invs.iter()
        .filter(|i| i.skill == skill::TRANSIT && i.nominal_duration_s > 0.0)
        .map(|i| Pull {
            arm: &i.policy,
            ctx: BanditContext { cluttered: i.cluttered, near_structure: i.near_structure, layer: i.layer },
            success: !i.failed,
            ratio: i.duration_s / i.nominal_duration_s,
        })
        .collect()
}

/// Posterior of one arm in one context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmPosterior {
    /// Pulls.
    pub pulls: u64,
    /// Successes.
    pub successes: u64,
    /// Sum of duration ratios.
    pub ratio_sum: f64,
    /// Sum of squared duration ratios.
    pub ratio_sq_sum: f64,
}

impl ArmPosterior {
    fn ratio_mean(&self) -> f64 {
        (self.ratio_sum + 1.0) / (self.pulls as f64 + 1.0) // prior: one pull at ratio 1
    }

    fn ratio_sd_of_mean(&self) -> f64 {
        let n = self.pulls as f64;
        let var = if self.pulls > 1 {
            ((self.ratio_sq_sum - self.ratio_sum * self.ratio_sum / n) / (n - 1.0)).max(1e-4)
        } else {
            0.25
        };
        (var / (n + 1.0)).sqrt()
    }

    /// Posterior mean reward with duration weight `kappa`.
    pub fn mean_reward(&self, kappa: f64) -> f64 {
        (self.successes as f64 + 1.0) / (self.pulls as f64 + 2.0) - kappa * self.ratio_mean()
    }
}

/// Thompson sampling over Beta success × Normal duration ratio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Thompson {
    /// Duration weight κ.
    pub kappa: f64,
    /// Arms.
    pub arms: Vec<String>,
    /// Posteriors by context key, then arm.
    pub posteriors: BTreeMap<String, BTreeMap<String, ArmPosterior>>,
}

impl Thompson {
    /// A sampler with flat priors over `arms`.
    pub fn new(arms: &[String], kappa: f64) -> Thompson {
        Thompson { kappa, arms: arms.to_vec(), posteriors: BTreeMap::new() }
    }

    /// Adds a pull.
    pub fn update(&mut self, p: &Pull) {
        if !self.arms.iter().any(|a| a == p.arm) {
            self.arms.push(p.arm.to_string());
        }
        let e = self.posteriors.entry(p.ctx.key().into()).or_default().entry(p.arm.into()).or_insert(ArmPosterior {
            pulls: 0,
            successes: 0,
            ratio_sum: 0.0,
            ratio_sq_sum: 0.0,
        });
        e.pulls += 1;
        e.successes += p.success as u64;
        e.ratio_sum += p.ratio;
        e.ratio_sq_sum += p.ratio * p.ratio;
    }

    fn posterior(&self, ctx: &BanditContext, arm: &str) -> ArmPosterior {
        self.posteriors.get(ctx.key()).and_then(|m| m.get(arm)).cloned().unwrap_or(ArmPosterior {
            pulls: 0,
            successes: 0,
            ratio_sum: 0.0,
            ratio_sq_sum: 0.0,
        })
    }

    /// Makes sure every one of `options` is an arm (unseen arms start from flat priors).
    pub fn add_arms(&mut self, options: &[String]) {
        for o in options {
            if !self.arms.contains(o) {
                self.arms.push(o.clone());
            }
        }
    }

    /// Samples a decision.
    pub fn choose<R: Rng>(&self, ctx: &BanditContext, rng: &mut R) -> Option<String> {
        let mut best: Option<(f64, &String)> = None;
        for arm in &self.arms {
            let a = self.posterior(ctx, arm);
            let s = BetaDist::new(a.successes as f64 + 1.0, (a.pulls - a.successes) as f64 + 1.0)
                .map(|d| d.sample(rng))
                .unwrap_or(0.5);
            let r = Normal::new(a.ratio_mean(), a.ratio_sd_of_mean()).map(|d| d.sample(rng)).unwrap_or(1.0);
            let v = s - self.kappa * r;
            if best.is_none_or(|b| v > b.0) {
                best = Some((v, arm));
            }
        }
        best.map(|b| b.1.clone())
    }

    /// The arm with the best posterior mean reward (what the planner assumes).
    pub fn greedy(&self, ctx: &BanditContext) -> Option<String> {
        let mut best: Option<(f64, &String)> = None;
        for arm in &self.arms {
            let v = self.posterior(ctx, arm).mean_reward(self.kappa);
            if best.is_none_or(|b| v > b.0) {
                best = Some((v, arm));
            }
        }
        best.map(|b| b.1.clone())
    }

    /// Per context and arm: (context, arm, pulls, success rate, mean ratio, mean reward).
    pub fn table(&self) -> Vec<(String, String, u64, f64, f64, f64)> {
        let mut v = vec![];
        for (c, arms) in &self.posteriors {
            for (a, p) in arms {
                v.push((
                    c.clone(),
                    a.clone(),
                    p.pulls,
                    p.successes as f64 / p.pulls.max(1) as f64,
                    p.ratio_sum / p.pulls.max(1) as f64,
                    p.mean_reward(self.kappa),
                ));
            }
        }
        v
    }
}

/// LinUCB: per arm, ridge regression of the reward on the context features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinUcb {
    /// Duration weight κ.
    pub kappa: f64,
    /// Exploration weight α.
    pub alpha: f64,
    /// Arms.
    pub arms: Vec<String>,
    /// Per arm: A = I + Σ x xᵀ (row-major, d × d).
    pub a: Vec<Vec<f64>>,
    /// Per arm: b = Σ r x.
    pub b: Vec<Vec<f64>>,
}

const D: usize = 4;

impl LinUcb {
    /// An untrained LinUCB over `arms`.
    pub fn new(arms: &[String], kappa: f64, alpha: f64) -> LinUcb {
        let eye: Vec<f64> = DMatrix::<f64>::identity(D, D).as_slice().to_vec();
        LinUcb { kappa, alpha, arms: arms.to_vec(), a: vec![eye; arms.len()], b: vec![vec![0.0; D]; arms.len()] }
    }

    /// Makes sure every one of `options` is an arm (unseen arms start untrained).
    pub fn add_arms(&mut self, options: &[String]) {
        for o in options {
            if !self.arms.contains(o) {
                self.arms.push(o.clone());
                self.a.push(DMatrix::<f64>::identity(D, D).as_slice().to_vec());
                self.b.push(vec![0.0; D]);
            }
        }
    }

    /// Adds a pull (an unseen arm is added).
    pub fn update(&mut self, p: &Pull) {
        self.add_arms(&[p.arm.to_string()]);
        let Some(k) = self.arms.iter().position(|a| a == p.arm) else { return };
        let x = p.ctx.features();
        let r = p.success as u8 as f64 - self.kappa * p.ratio;
        let mut a = DMatrix::from_column_slice(D, D, &self.a[k]);
        a += &x * x.transpose();
        self.a[k] = a.as_slice().to_vec();
        for (bi, xi) in self.b[k].iter_mut().zip(x.iter()) {
            *bi += r * xi;
        }
    }

    /// Highest upper confidence bound.
    pub fn choose(&self, ctx: &BanditContext) -> Option<String> {
        let x = ctx.features();
        let mut best: Option<(f64, usize)> = None;
        for k in 0..self.arms.len() {
            let a = DMatrix::from_column_slice(D, D, &self.a[k]);
            let Some(inv) = a.try_inverse() else { continue };
            let theta = &inv * DVector::from_column_slice(&self.b[k]);
            let v = theta.dot(&x) + self.alpha * (x.transpose() * &inv * &x)[(0, 0)].max(0.0).sqrt();
            if best.is_none_or(|b| v > b.0) {
                best = Some((v, k));
            }
        }
        best.map(|b| self.arms[b.1].clone())
    }
}
