//! Duration estimates: the logged duration relative to the plan's nominal (kinematic) duration,
//! per skill key × near-structure × height band, falling back to the skill key, then to 1.

use crate::data::Invocation;
use crate::failure::{height_band, skill_key};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Mean and spread of the duration ratio in one context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ratio {
    /// Samples.
    pub n: u64,
    /// Mean of actual / nominal.
    pub mean: f64,
    /// Sample variance of actual / nominal.
    pub var: f64,
}

/// The fitted duration model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DurationModel {
    /// Ratios by context key (`skill key | near|free | band`) and by skill key alone.
    pub ratios: BTreeMap<String, Ratio>,
}

/// Fewer samples than this in a context: use the skill key's ratio.
const MIN_SAMPLES: u64 = 5;

/// The context key of a duration.
pub fn context_key(skill_key: &str, near: bool, layer: i64) -> String {
    format!("{skill_key} | {} | {}", if near { "near" } else { "free" }, height_band(layer))
}

impl DurationModel {
    /// Fits the ratios from invocations with a nominal duration.
    pub fn fit(invs: &[Invocation]) -> DurationModel {
        let mut acc: BTreeMap<String, (u64, f64, f64)> = BTreeMap::new();
        for i in invs.iter().filter(|i| i.nominal_duration_s > 0.0) {
            let r = i.duration_s / i.nominal_duration_s;
            let k = skill_key(&i.skill, &i.policy);
            for key in [context_key(&k, i.near_structure, i.layer), k] {
                let e = acc.entry(key).or_default();
                e.0 += 1;
                e.1 += r;
                e.2 += r * r;
            }
        }
        let ratios = acc
            .into_iter()
            .map(|(k, (n, s, s2))| {
                let mean = s / n as f64;
                let var = if n > 1 { ((s2 - n as f64 * mean * mean) / (n as f64 - 1.0)).max(0.0) } else { 0.0 };
                (k, Ratio { n, mean, var })
            })
            .collect();
        DurationModel { ratios }
    }

    /// The ratio for a context (1 with no data).
    pub fn ratio(&self, skill_key: &str, near: bool, layer: i64) -> f64 {
        match self.ratios.get(&context_key(skill_key, near, layer)) {
            Some(r) if r.n >= MIN_SAMPLES => r.mean,
            _ => self.ratios.get(skill_key).map(|r| r.mean).unwrap_or(1.0),
        }
    }
}
