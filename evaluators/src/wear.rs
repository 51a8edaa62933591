//! Brick wear: pick failures as a linear trend in the brick's use count (the type level, shared by
//! every instance), plus each instance's residual shrunk toward zero by its number of picks (so a
//! brick that fails more than its use count explains is marked worn, and a brick seen twice is not).

use crate::data::Invocation;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Shrinkage of an instance's residual: picks worth of prior at residual 0.
const KAPPA_WEAR: f64 = 20.0;

/// One brick instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BrickWear {
    /// Picks logged.
    pub picks: u64,
    /// Failed picks.
    pub failures: u64,
    /// Highest use count logged.
    pub last_uses: i64,
    /// Shrunk residual failure rate beyond the trend.
    pub residual: f64,
}

/// The fitted wear model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WearModel {
    /// Trend intercept: pick failure probability of an unused brick.
    pub base: f64,
    /// Trend slope: added failure probability per previous use.
    pub per_use: f64,
    /// Mean use count over the logged picks.
    pub mean_uses: f64,
    /// Instances by name.
    pub bricks: BTreeMap<String, BrickWear>,
}

impl WearModel {
    /// Fits the model on the logged picks.
    pub fn fit(invs: &[Invocation]) -> WearModel {
        let picks: Vec<&Invocation> = invs.iter().filter(|i| i.skill == "Pick" && !i.inserted).collect();
        let n = picks.len() as f64;
        if picks.is_empty() {
            return WearModel { base: 0.02, per_use: 0.0, mean_uses: 0.0, bricks: BTreeMap::new() };
        }
        let mx = picks.iter().map(|i| i.brick_uses as f64).sum::<f64>() / n;
        let my = picks.iter().map(|i| i.failed as u8 as f64).sum::<f64>() / n;
        let sxx: f64 = picks.iter().map(|i| (i.brick_uses as f64 - mx).powi(2)).sum();
        let sxy: f64 = picks.iter().map(|i| (i.brick_uses as f64 - mx) * (i.failed as u8 as f64 - my)).sum();
        let per_use = if sxx > 0.0 { (sxy / sxx).max(0.0) } else { 0.0 };
        let base = (my - per_use * mx).max(0.0);
        let mut bricks: BTreeMap<String, (u64, u64, i64, f64)> = BTreeMap::new();
        for i in &picks {
            let Some(b) = &i.brick else { continue };
            let e = bricks.entry(b.clone()).or_insert((0, 0, 0, 0.0));
            e.0 += 1;
            e.1 += i.failed as u64;
            e.2 = e.2.max(i.brick_uses);
            e.3 += i.failed as u8 as f64 - (base + per_use * i.brick_uses as f64);
        }
        let bricks = bricks
            .into_iter()
            .map(|(b, (picks, failures, last_uses, resid))| {
                (b, BrickWear { picks, failures, last_uses, residual: resid / (picks as f64 + KAPPA_WEAR) })
            })
            .collect();
        WearModel { base, per_use, mean_uses: mx, bricks }
    }

    /// Pick failure probability of `brick` at its next use (the trend at its use count after the
    /// last logged one, plus its shrunk residual); the trend at the mean use count if unknown.
    pub fn pick_p(&self, brick: Option<&str>) -> f64 {
        match brick.and_then(|b| self.bricks.get(station_base(b))) {
            Some(w) => (self.base + self.per_use * (w.last_uses + 1) as f64 + w.residual).clamp(0.0, 0.95),
            None => (self.base + self.per_use * self.mean_uses).clamp(0.0, 0.95),
        }
    }

    /// Pick failure probability of `brick` at `uses` previous uses (trend plus its residual).
    pub fn pick_p_at(&self, brick: Option<&str>, uses: f64) -> f64 {
        let resid = brick.and_then(|b| self.bricks.get(station_base(b))).map(|w| w.residual).unwrap_or(0.0);
        (self.base + self.per_use * uses + resid).clamp(0.0, 0.95)
    }

    /// The use count the next pick of `brick` will have (the mean if unknown).
    pub fn next_uses(&self, brick: Option<&str>) -> f64 {
        brick.and_then(|b| self.bricks.get(station_base(b))).map(|w| (w.last_uses + 1) as f64).unwrap_or(self.mean_uses)
    }

    /// The pick failure probability at the mean logged use count (what the hierarchy averages over).
    pub fn mean_pick_p(&self) -> f64 {
        (self.base + self.per_use * self.mean_uses).clamp(0.0, 0.95)
    }

    /// Bricks ranked by predicted pick failure, most worn first: (brick, p, picks, failures).
    pub fn ranking(&self) -> Vec<(String, f64, u64, u64)> {
        let mut v: Vec<_> =
            self.bricks.iter().map(|(b, w)| (b.clone(), self.pick_p(Some(b)), w.picks, w.failures)).collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        v
    }
}

/// Station bricks are named `station#serial`; a station's bricks share its wear entry.
fn station_base(b: &str) -> &str {
    b.split('#').next().unwrap_or(b)
}
