//! Hierarchical Beta-Binomial failure model.
//!
//! Four levels per skill: `skill` → `skill × robot` → `… × brick type` → `… × height band ×
//! support × near structure` (for transits the skill is `Transit/<algorithm>`). Each node's
//! posterior is Beta(f + κ·p̂, n − f + κ·(1 − p̂)) where p̂ is its parent's posterior mean, so
//! sparse contexts shrink toward their parent. κ is an empirical-Bayes estimate per skill (method
//! of moments over the skill's leaf contexts: the between-context variance of the failure rate
//! beyond the binomial noise); the skill level shrinks toward the pooled rate of all skills
//! (its interval's prior failure pseudo-count at least Jeffreys' 0.5).

use crate::data::Invocation;
use schema::vocab::skill;
use serde::{Deserialize, Serialize};
use statrs::distribution::{Beta, ContinuousCDF};
use std::collections::BTreeMap;

/// Least shrinkage strength κ.
const KAPPA_MIN: f64 = 2.0;
/// Most shrinkage strength κ, what a skill gets when its contexts show no spread beyond binomial
/// noise: a context with 200 invocations weighs its own rate half (at 5000 a demo lake's
/// Place-Down contexts, supported or not, at any layer, were all predicted one rate).
const KAPPA_MAX: f64 = 200.0;
/// Strength of the skill level's pull toward the pooled rate of all skills.
const KAPPA_ROOT: f64 = 2.0;
/// Least prior failure pseudo-count of a skill-level *interval* (Jeffreys' 0.5). Two
/// pseudo-observations at a pooled rate of 3% make a prior α of 0.06, which piles the prior at
/// zero: a sparse skill with no failure yet (0 of 16 handovers) would get a 95% interval of
/// [0, 0.03] while one in ten could still fail; with α ≥ 0.5 it reaches 0.13. The point estimate
/// keeps the empirical-Bayes prior: raising it too moved the planner's checks toward rarely seen
/// skills and lost slightly more demo runs (28 design × world cells: 2692 → 2675 points).
const ALPHA_ROOT_MIN: f64 = 0.5;

/// The interval of a skill-level node (or of the pooled prior): its posterior with the prior's
/// failure pseudo-count raised to at least [`ALPHA_ROOT_MIN`].
fn root_interval(n: &Node) -> (f64, f64) {
    let prior_alpha = (n.alpha - n.failures as f64).max(ALPHA_ROOT_MIN);
    Node { alpha: n.failures as f64 + prior_alpha, ..n.clone() }.interval(0.95)
}

/// The height band of a layer: `1-2`, `3-4`, `5-8`, `9-12`, `13-16`, `17+` (tall designs such as
/// faucet and fish_high place every brick above layer 8, where a press deflects the stack more
/// the higher it is, so one `9+` band hid the layers their failures come from).
pub fn height_band(layer: i64) -> &'static str {
    match layer {
        i64::MIN..=2 => "1-2",
        3..=4 => "3-4",
        5..=8 => "5-8",
        9..=12 => "9-12",
        13..=16 => "13-16",
        _ => "17+",
    }
}

/// The model's skill key: the skill, with the algorithm for transits.
pub fn skill_key(skill: &str, policy: &str) -> String {
    if skill == skill::TRANSIT {
        format!("Transit/{policy}")
    } else {
        skill.to_string()
    }
}

/// The context of one prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureContext<'a> {
    /// Skill key ([`skill_key`]).
    pub skill: &'a str,
    /// Robot.
    pub robot: &'a str,
    /// Brick type.
    pub brick_type: u32,
    /// Target layer.
    pub layer: i64,
    /// Step supported.
    pub supported: bool,
    /// Move into or out of the region over the structure.
    pub near_structure: bool,
}

impl FailureContext<'_> {
    /// Node keys from the skill level to the leaf.
    pub fn keys(&self) -> [String; 4] {
        let l0 = self.skill.to_string();
        let l1 = format!("{l0} | {}", self.robot);
        let l2 = format!("{l1} | type {}", self.brick_type);
        let l3 = format!(
            "{l2} | layer {}, {}, {}",
            height_band(self.layer),
            if self.supported { "supported" } else { "unsupported" },
            if self.near_structure { "near" } else { "free" }
        );
        [l0, l1, l2, l3]
    }

    /// The context of a logged invocation.
    pub fn of<'b>(inv: &'b Invocation, key: &'b str) -> FailureContext<'b> {
        FailureContext {
            skill: key,
            robot: &inv.robot,
            brick_type: inv.brick_type,
            layer: inv.layer,
            supported: inv.supported,
            near_structure: inv.near_structure,
        }
    }
}

/// A node's counts and posterior.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    /// Invocations.
    pub n: u64,
    /// Failures.
    pub failures: u64,
    /// Posterior α.
    pub alpha: f64,
    /// Posterior β.
    pub beta: f64,
}

impl Node {
    /// Posterior mean failure probability.
    pub fn mean(&self) -> f64 {
        self.alpha / (self.alpha + self.beta)
    }

    /// Equal-tailed credible interval at `level` (e.g. 0.95).
    pub fn interval(&self, level: f64) -> (f64, f64) {
        match Beta::new(self.alpha, self.beta) {
            Ok(d) => (d.inverse_cdf((1.0 - level) / 2.0), d.inverse_cdf(1.0 - (1.0 - level) / 2.0)),
            Err(_) => (0.0, 1.0),
        }
    }
}

/// A prediction: mean, 95% interval, and how deep in the hierarchy it came from (0 = skill).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Posterior mean.
    pub p: f64,
    /// 2.5% quantile.
    pub lo: f64,
    /// 97.5% quantile.
    pub hi: f64,
    /// Level of the node used (0–3), or −1 for the pooled prior of an unseen skill.
    pub level: i32,
}

/// The fitted model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureModel {
    /// Pooled failure rate of all skills (the prior of unseen skills).
    pub pooled: f64,
    /// κ per skill key.
    pub kappa: BTreeMap<String, f64>,
    /// Every node with data, by key.
    pub nodes: BTreeMap<String, Node>,
}

impl FailureModel {
    /// Fits the model on atomic invocations (skill keys from [`skill_key`]).
    pub fn fit(invs: &[Invocation]) -> FailureModel {
        let mut counts: BTreeMap<String, (u64, u64)> = BTreeMap::new();
        let mut leaves: BTreeMap<String, BTreeMap<String, (u64, u64)>> = BTreeMap::new();
        let (mut n_all, mut f_all) = (0u64, 0u64);
        for inv in invs {
            let key = skill_key(&inv.skill, &inv.policy);
            let keys = FailureContext::of(inv, &key).keys();
            for k in &keys {
                let c = counts.entry(k.clone()).or_default();
                c.0 += 1;
                c.1 += inv.failed as u64;
            }
            let c = leaves.entry(key.clone()).or_default().entry(keys[3].clone()).or_default();
            c.0 += 1;
            c.1 += inv.failed as u64;
            n_all += 1;
            f_all += inv.failed as u64;
        }
        let pooled = if n_all > 0 { (f_all as f64 + 0.5) / (n_all as f64 + 1.0) } else { 0.02 };
        let kappa: BTreeMap<String, f64> = leaves.iter().map(|(s, cells)| (s.clone(), eb_kappa(cells))).collect();
        let mut nodes: BTreeMap<String, Node> = BTreeMap::new();
        // parents before children: keys sort by prefix, so walk by level
        for level in 0..4 {
            for (k, (n, f)) in &counts {
                if k.matches(" | ").count() != level {
                    continue;
                }
                let (parent_p, skill) = match k.rsplit_once(" | ") {
                    None => (pooled, k.as_str()),
                    Some((parent, _)) => (nodes[parent].mean(), k.split(" | ").next().expect("a skill")),
                };
                let kap = if level == 0 { KAPPA_ROOT } else { kappa.get(skill).copied().unwrap_or(KAPPA_MAX) };
                nodes.insert(
                    k.clone(),
                    Node {
                        n: *n,
                        failures: *f,
                        alpha: *f as f64 + kap * parent_p,
                        beta: (*n - *f) as f64 + kap * (1.0 - parent_p),
                    },
                );
            }
        }
        FailureModel { pooled, kappa, nodes }
    }

    /// The estimate for a context: the deepest node with data.
    pub fn estimate(&self, ctx: &FailureContext) -> Estimate {
        let mut best: Option<(&Node, i32)> = None;
        for (level, k) in ctx.keys().iter().enumerate() {
            match self.nodes.get(k) {
                Some(n) => best = Some((n, level as i32)),
                None => break,
            }
        }
        match best {
            Some((n, level)) => {
                let (lo, hi) = if level == 0 { root_interval(n) } else { n.interval(0.95) };
                Estimate { p: n.mean(), lo, hi, level }
            }
            None => {
                let prior =
                    Node { n: 0, failures: 0, alpha: KAPPA_ROOT * self.pooled, beta: KAPPA_ROOT * (1.0 - self.pooled) };
                let (lo, hi) = root_interval(&prior);
                Estimate { p: self.pooled, lo, hi, level: -1 }
            }
        }
    }

    /// Skill-level estimates: (skill key, n, failures, mean, lo, hi), by key.
    pub fn skills(&self) -> Vec<(String, u64, u64, f64, f64, f64)> {
        self.nodes
            .iter()
            .filter(|(k, _)| !k.contains(" | "))
            .map(|(k, n)| {
                let (lo, hi) = root_interval(n);
                (k.clone(), n.n, n.failures, n.mean(), lo, hi)
            })
            .collect()
    }
}

/// Empirical-Bayes κ of one skill from its leaf cells: κ = m(1 − m)/τ² − 1 with τ² the
/// between-cell variance of the rate beyond binomial noise (method of moments), clamped.
fn eb_kappa(cells: &BTreeMap<String, (u64, u64)>) -> f64 {
    let n: f64 = cells.values().map(|c| c.0 as f64).sum();
    let f: f64 = cells.values().map(|c| c.1 as f64).sum();
    if cells.len() < 2 || n <= 0.0 {
        return KAPPA_MAX;
    }
    let m = f / n;
    if m <= 0.0 || m >= 1.0 {
        return KAPPA_MAX;
    }
    let ss: f64 = cells.values().map(|c| c.0 as f64 * (c.1 as f64 / c.0 as f64 - m).powi(2)).sum();
    let sum_n2: f64 = cells.values().map(|c| (c.0 as f64).powi(2)).sum();
    let tau2 = (ss - (cells.len() as f64 - 1.0) * m * (1.0 - m)) / (n - sum_n2 / n);
    if tau2 <= 0.0 {
        return KAPPA_MAX;
    }
    (m * (1.0 - m) / tau2 - 1.0).clamp(KAPPA_MIN, KAPPA_MAX)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A logged atomic invocation of `skill` by `robot` at `layer`.
    pub(crate) fn inv(skill: &str, robot: &str, layer: i64, failed: bool) -> Invocation {
        Invocation {
            run_id: "r".into(),
            run_start_ns: 0,
            design: "d".into(),
            invocation_id: 0,
            start_ns: 0,
            end_ns: 0,
            step_index: 1,
            skill: skill.into(),
            meta_skill: "PickAndPlace".into(),
            robot: robot.into(),
            brick: None,
            policy: "p".into(),
            failed,
            failure_mode: None,
            duration_s: 1.0,
            predicted_p_fail: None,
            layer,
            supported: false,
            brick_uses: 0,
            brick_serial: 0,
            attempt: 0,
            cluttered: false,
            near_structure: false,
            brick_type: 2,
            nominal_duration_s: 1.0,
            inserted: false,
            verified: false,
            detected: None,
            alarm: None,
            sim_residual_offset_mm: None,
        }
    }

    #[test]
    fn sparse_context_shrinks_toward_its_parent_and_rich_one_keeps_its_rate() {
        let mut v = vec![];
        // left_arm: 2000 invocations at 5% failure at layer 1
        for k in 0..2000 {
            v.push(inv("Place-Down", "left_arm", 1, k % 20 == 0));
        }
        // a single failed invocation at layer 9: alone it would say 100%
        v.push(inv("Place-Down", "left_arm", 9, true));
        let m = FailureModel::fit(&v);
        let rich = m.estimate(&FailureContext::of(&v[0], "Place-Down"));
        assert!((rich.p - 0.05).abs() < 0.01, "{rich:?}");
        assert_eq!(rich.level, 3);
        let sparse = m.estimate(&FailureContext::of(&v[2000], "Place-Down"));
        assert!(sparse.p < 0.5, "one failure must not make the context certain: {sparse:?}");
        assert!(sparse.p > rich.p, "but it moves the estimate up: {sparse:?}");
        assert!(sparse.hi - sparse.lo > rich.hi - rich.lo, "and leaves it more uncertain");
        // an unseen robot falls back to the skill level
        let other = inv("Place-Down", "right_arm", 1, false);
        let e = m.estimate(&FailureContext::of(&other, "Place-Down"));
        assert_eq!(e.level, 0);
        assert!(e.lo < e.p && e.p < e.hi);
    }

    #[test]
    fn a_rich_context_keeps_its_own_rate_when_the_pooled_moments_see_no_spread() {
        // 400 supported places at 4% and 400 unsupported at 6% at layer 14, and twenty thin
        // contexts (other arms, 10 places each, half with one failure) whose binomial noise
        // hides the real spread from the method of moments (τ² ≤ 0)
        let mut v = vec![];
        for (supported, failures) in [(true, 16), (false, 24)] {
            for k in 0..400 {
                v.push(Invocation { supported, ..inv("Place-Down", "left_arm", 14, k < failures) });
            }
        }
        for a in 0..20 {
            for k in 0..10 {
                v.push(inv("Place-Down", &format!("arm{a}"), 1, a < 10 && k == 0));
            }
        }
        let m = FailureModel::fit(&v);
        assert_eq!(m.kappa["Place-Down"], KAPPA_MAX, "the moments see no spread beyond noise");
        let p = |i: usize| m.estimate(&FailureContext::of(&v[i], "Place-Down")).p;
        let (sup, unsup) = (p(0), p(400));
        // a cap of thousands of pseudo-observations pooled them (0.049 vs 0.051)
        assert!(unsup - sup > 0.01, "supported {sup:.4} vs unsupported {unsup:.4}");
        assert!(sup > 0.04 && unsup < 0.06, "still shrunk toward each other: {sup:.4}, {unsup:.4}");
        // and the bands above layer 8 are told apart
        assert_ne!(height_band(10), height_band(14));
        assert_ne!(height_band(14), height_band(18));
    }

    #[test]
    fn a_sparse_skill_without_failures_keeps_an_honest_interval() {
        // 3000 picks at 3% set the pooled rate; 16 handovers, none failed yet
        let mut v: Vec<Invocation> = (0..3000).map(|k| inv("Pick", "left_arm", 1, k % 33 == 0)).collect();
        v.extend((0..16).map(|_| inv("Handover", "left_arm", 1, false)));
        let m = FailureModel::fit(&v);
        let (_, n, f, p, lo, hi) = m.skills().into_iter().find(|s| s.0 == "Handover").unwrap();
        assert_eq!((n, f), (16, 0));
        // 0 of 16 rules out neither 1 in 100 nor 1 in 10 (P(0 of 16 | 0.1) = 0.19)
        assert!(hi > 0.1, "upper bound {hi:.4} would exclude a one-in-ten skill");
        assert!(lo < 0.001 && lo <= p && p < 0.01, "{p:.4} [{lo:.4}, {hi:.4}]");
        // a rich skill hardly feels the prior
        let pick = m.skills().into_iter().find(|s| s.0 == "Pick").unwrap();
        assert!((pick.3 - 91.0 / 3000.0).abs() < 0.001, "{pick:?}");
    }
}
