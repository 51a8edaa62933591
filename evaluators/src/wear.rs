//! Brick wear: pick failures as a linear trend in the brick's use count (the type level, shared by
//! every instance), plus each instance's residual shrunk toward zero by its number of picks (so a
//! brick that fails more than its use count explains is marked worn, and a brick seen twice is not).
//! A brick instance is named within its design's environment (two designs' `b3_1` are two bricks
//! with their own use counts), so instances are keyed by design and name ([`WearModel::key`]).

use crate::data::Invocation;
use schema::vocab::skill;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Shrinkage of an instance's residual: picks worth of prior at residual 0.
const KAPPA_WEAR: f64 = 20.0;

/// The largest maintenance limit [`WearModel::use_limit`] reports (beyond it, wear is no concern).
const MAX_LIMIT: u32 = 10_000;

/// One brick instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BrickWear {
    /// Picks logged.
    pub picks: u64,
    /// Failed picks.
    pub failures: u64,
    /// Highest use count logged (-1 for a new brick not yet picked).
    pub last_uses: i64,
    /// Times the brick was replaced by a new one: picks, failures, uses and residual are the
    /// current brick's alone (the logged `brick_serial`, or [`WearModel::replaced`]).
    #[serde(default)]
    pub serial: u32,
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
    /// Instances by [`WearModel::key`] (`design/brick`).
    pub bricks: BTreeMap<String, BrickWear>,
}

impl WearModel {
    /// Fits the model on the logged picks.
    pub fn fit(invs: &[Invocation]) -> WearModel {
        let picks: Vec<&Invocation> = invs.iter().filter(|i| i.skill == skill::PICK && !i.inserted).collect();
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
        // per brick instance, its current brick's (highest serial) picks: serial, picks, failures,
        // highest uses, residual sum (the trend above is fitted on every pick, old bricks' too)
        let mut bricks: BTreeMap<String, (u32, u64, u64, i64, f64)> = BTreeMap::new();
        for i in &picks {
            let Some(b) = &i.brick else { continue };
            let e = bricks.entry(WearModel::key(&i.design, b)).or_insert((i.brick_serial, 0, 0, 0, 0.0));
            if i.brick_serial > e.0 {
                *e = (i.brick_serial, 0, 0, 0, 0.0);
            } else if i.brick_serial < e.0 {
                continue;
            }
            e.1 += 1;
            e.2 += i.failed as u64;
            e.3 = e.3.max(i.brick_uses);
            e.4 += i.failed as u8 as f64 - (base + per_use * i.brick_uses as f64);
        }
        let bricks = bricks
            .into_iter()
            .map(|(b, (serial, picks, failures, last_uses, resid))| {
                let residual = resid / (picks as f64 + KAPPA_WEAR);
                (b, BrickWear { picks, failures, last_uses, serial, residual })
            })
            .collect();
        WearModel { base, per_use, mean_uses: mx, bricks }
    }

    /// The key of brick instance `brick` of `design` (a station's bricks, `station#serial`, share
    /// the station's entry).
    pub fn key(design: &str, brick: &str) -> String {
        format!("{design}/{}", station_base(brick))
    }

    fn get(&self, design: &str, brick: Option<&str>) -> Option<&BrickWear> {
        brick.and_then(|b| self.bricks.get(&WearModel::key(design, b)))
    }

    /// Pick failure probability of `brick` of `design` at its next use (the trend at
    /// [`WearModel::next_uses`], plus its shrunk residual if it was ever picked).
    pub fn pick_p(&self, design: &str, brick: Option<&str>) -> f64 {
        self.pick_p_at(design, brick, self.next_uses(design, brick))
    }

    /// Pick failure probability of `brick` of `design` at `uses` previous uses (trend plus its
    /// residual).
    pub fn pick_p_at(&self, design: &str, brick: Option<&str>, uses: f64) -> f64 {
        self.trend(uses, self.get(design, brick).map(|w| w.residual).unwrap_or(0.0))
    }

    /// The trend at `uses` previous uses plus `residual`, as a probability.
    fn trend(&self, uses: f64, residual: f64) -> f64 {
        (self.base + self.per_use * uses + residual).clamp(0.0, 0.95)
    }

    /// The use count the next pick of `brick` of `design` will have: one more than its last
    /// logged one; for a brick never picked, what the design's picked bricks will have on average
    /// (it has been in the same storage as long; over every design's bricks when the design has
    /// none, the mean logged use count when nothing was picked). Seen and unseen bricks are so
    /// compared at the same point in time: an unseen brick at the mean count of past picks would
    /// look fresher than every brick in use and draw the planner to it.
    pub fn next_uses(&self, design: &str, brick: Option<&str>) -> f64 {
        if let Some(w) = self.get(design, brick) {
            return (w.last_uses + 1) as f64;
        }
        let prefix = WearModel::key(design, "");
        let mean_next = |it: &mut dyn Iterator<Item = &BrickWear>| {
            let (n, sum) =
                it.filter(|w| w.picks > 0).fold((0u64, 0.0), |(n, s), w| (n + 1, s + (w.last_uses + 1) as f64));
            (n > 0).then(|| sum / n as f64)
        };
        mean_next(&mut self.bricks.range(prefix.clone()..).take_while(|(k, _)| k.starts_with(&prefix)).map(|x| x.1))
            .or_else(|| mean_next(&mut self.bricks.values()))
            .unwrap_or(self.mean_uses)
    }

    /// The pick failure probability at the mean logged use count (what the hierarchy averages over).
    pub fn mean_pick_p(&self) -> f64 {
        self.trend(self.mean_uses, 0.0)
    }

    /// Bricks ranked by predicted pick failure, most worn first: (`design/brick`, p, picks,
    /// failures).
    pub fn ranking(&self) -> Vec<(String, f64, u64, u64)> {
        let mut v: Vec<_> = self
            .bricks
            .iter()
            .map(|(b, w)| (b.clone(), self.trend((w.last_uses + 1) as f64, w.residual), w.picks, w.failures))
            .collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        v
    }

    /// The bricks of `design` worn out: logged picks, and a predicted next pick failure above
    /// `above`; (brick, p), most worn first. What to replace with new bricks.
    pub fn worn(&self, design: &str, above: f64) -> Vec<(String, f64)> {
        let prefix = WearModel::key(design, "");
        self.ranking()
            .into_iter()
            .filter(|(k, p, picks, _)| *picks > 0 && *p > above && k.starts_with(&prefix))
            .map(|(k, p, ..)| (k[prefix.len()..].to_string(), p))
            .collect()
    }

    /// The maintenance limit for `above`: the fewest previous uses at which a new brick's pick
    /// (the trend, no residual) fails likelier than `above`, so a brick swapped once it has that
    /// many uses never does. None when wear does not raise the trend past `above` within
    /// `MAX_LIMIT` uses, or when even an unused brick is past it (a new brick would not help).
    pub fn use_limit(&self, above: f64) -> Option<u32> {
        if self.per_use <= 0.0 || self.base >= above {
            return None;
        }
        let uses = ((above - self.base) / self.per_use).floor() + 1.0;
        (uses <= f64::from(MAX_LIMIT)).then_some(uses as u32)
    }

    /// Records that `brick` of `design` is its `serial`-th replacement (a new brick): unless the
    /// fit already saw that brick's picks, its next pick is predicted at 0 previous uses with no
    /// residual, until a refit sees the new brick's own picks (logged with `brick_serial`).
    pub fn replaced(&mut self, design: &str, brick: &str, serial: u32) {
        let key = WearModel::key(design, brick);
        if self.bricks.get(&key).is_none_or(|w| w.serial < serial) {
            self.bricks.insert(key, BrickWear { picks: 0, failures: 0, last_uses: -1, serial, residual: 0.0 });
        }
    }
}

/// Station bricks are named `station#serial`; a station's bricks share its wear entry.
fn station_base(b: &str) -> &str {
    b.split('#').next().unwrap_or(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pick(design: &str, brick: &str, uses: i64, failed: bool) -> Invocation {
        Invocation {
            design: design.into(),
            skill: "Pick".into(),
            brick: Some(brick.into()),
            brick_uses: uses,
            failed,
            ..Default::default()
        }
    }

    #[test]
    fn two_designs_bricks_of_one_name_are_two_bricks() {
        // faucet's b3_1 is far into its life, fish's b3_1 nearly new; fish's b3_1 also fails
        let mut invs: Vec<Invocation> = (0..40).map(|k| pick("faucet", "b3_1", 60 + k, k % 10 == 0)).collect();
        invs.extend((0..40).map(|k| pick("fish", "b3_1", 2 + k / 4, k % 3 == 0)));
        invs.extend((0..40).map(|k| pick("fish", "b2_1", 2 + k / 4, false)));
        let w = WearModel::fit(&invs);
        assert_eq!(w.next_uses("faucet", Some("b3_1")), 100.0);
        assert_eq!(w.next_uses("fish", Some("b3_1")), 12.0);
        // a brick never picked is as far into its life as the design's picked bricks on average;
        // in a design without any, as all picked bricks
        assert_eq!(w.next_uses("fish", Some("b2_9")), 12.0);
        assert_eq!(w.next_uses("tower", Some("b3_1")), (100.0 + 12.0 + 12.0) / 3.0, "not fish's b3_1");
        assert_eq!(w.pick_p("fish", Some("b2_9")), w.pick_p_at("fish", None, 12.0));
        assert_eq!(w.bricks[&WearModel::key("fish", "b3_1")].failures, 14);
        assert_eq!(w.bricks[&WearModel::key("faucet", "b3_1")].failures, 4);
        assert!(
            w.pick_p_at("fish", Some("b3_1"), 12.0) > w.pick_p_at("fish", Some("b2_1"), 12.0) + 0.1,
            "fish's b3_1 fails more than its use count explains"
        );
        assert_eq!(WearModel::key("fish", "station_2x4#3"), WearModel::key("fish", "station_2x4#7"));
    }

    #[test]
    fn a_replaced_brick_is_predicted_as_the_new_brick_and_worn_bricks_are_listed() {
        // fish's b5_1 wore out (uses 40..60, often failing) and was replaced: the new brick's
        // picks log serial 1 and count from 0 again; b5_2 stays worn; faucet's b5_1 is another brick
        let serial = |s: u32, i: Invocation| Invocation { brick_serial: s, ..i };
        let mut invs: Vec<Invocation> = (0..20).map(|k| pick("fish", "b5_1", 40 + k, k % 2 == 0)).collect();
        invs.extend((0..5).map(|k| serial(1, pick("fish", "b5_1", k, false))));
        invs.extend((0..40).map(|k| pick("fish", "b5_2", 30 + k, k % 3 == 0)));
        invs.extend((0..40).map(|k| pick("fish", "b2_1", k / 4, false)));
        invs.extend((0..40).map(|k| pick("faucet", "b5_1", 50 + k, k % 2 == 0)));
        let mut w = WearModel::fit(&invs);
        let new = &w.bricks[&WearModel::key("fish", "b5_1")];
        assert_eq!((new.serial, new.picks, new.failures), (1, 5, 0), "the new brick's picks alone");
        assert_eq!(w.next_uses("fish", Some("b5_1")), 5.0, "the new brick's count");
        assert_eq!(w.next_uses("fish", Some("b5_2")), 70.0);
        let worn = w.worn("fish", 0.3);
        assert_eq!(worn.iter().map(|x| x.0.as_str()).collect::<Vec<_>>(), ["b5_2"], "{worn:?} of {:?}", w.ranking());
        assert!(worn[0].1 > 0.3);
        assert_eq!(w.worn("faucet", 0.3).len(), 1);
        assert!(w.worn("fish", 0.95).is_empty());
        // replacing b5_2 makes its next pick a new brick's; a serial the fit saw changes nothing
        let before = w.pick_p("fish", Some("b5_2"));
        w.replaced("fish", "b5_2", 1);
        assert_eq!(w.next_uses("fish", Some("b5_2")), 0.0);
        assert_eq!(w.pick_p("fish", Some("b5_2")), w.pick_p_at("fish", None, 0.0));
        assert!(w.pick_p("fish", Some("b5_2")) < before - 0.2);
        assert!(w.worn("fish", 0.3).is_empty());
        w.replaced("fish", "b5_1", 1);
        assert_eq!(w.next_uses("fish", Some("b5_1")), 5.0);
        // a brick never picked is still at the picked bricks' mean, not at the new brick's 0
        assert_eq!(w.next_uses("fish", Some("b9_1")), (5.0 + 10.0) / 2.0);
    }

    #[test]
    fn the_use_limit_is_the_first_count_whose_pick_fails_likelier_than_the_threshold() {
        let w = |base: f64, per_use: f64| WearModel { base, per_use, mean_uses: 0.0, bricks: BTreeMap::new() };
        let m = w(0.01, 0.008);
        let limit = m.use_limit(0.15).expect("wear crosses 0.15");
        assert_eq!(limit, 18, "0.01 + 0.008 * 17.5 = 0.15");
        assert!(m.pick_p_at("d", None, f64::from(limit)) > 0.15);
        assert!(m.pick_p_at("d", None, f64::from(limit - 1)) <= 0.15);
        assert_eq!(w(0.01, 0.0).use_limit(0.15), None, "no wear: no limit");
        assert_eq!(w(0.2, 0.01).use_limit(0.15), None, "a new brick is already past it");
        assert_eq!(w(0.01, 1e-7).use_limit(0.15), None, "beyond MAX_LIMIT");
    }
}
