//! Learned success classifier: `linfa` logistic regression on invocation features, Platt-calibrated
//! on the most recent part of its training runs, with a per-skill-key offset shrunk toward the
//! shared calibration (a shift in one skill, such as picks of bricks that wore on, does not move
//! the others).
//!
//! Features (all known when planning): one-hot skill key and robot, and per skill key its
//! interaction with layer / 10, support, near-structure and brick uses / 10.

use crate::data::Invocation;
use crate::failure::skill_key;
use linfa::prelude::*;
use linfa_logistic::LogisticRegression;
use ndarray::{Array1, Array2};
use serde::{Deserialize, Serialize};

/// The inputs of one prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct Features<'a> {
    /// Skill key.
    pub skill: &'a str,
    /// Robot.
    pub robot: &'a str,
    /// Target layer.
    pub layer: i64,
    /// Supported step.
    pub supported: bool,
    /// Near the structure.
    pub near_structure: bool,
    /// Previous uses of the brick.
    pub brick_uses: f64,
}

impl<'a> Features<'a> {
    /// The features of a logged invocation.
    pub fn of(i: &'a Invocation, key: &'a str) -> Features<'a> {
        Features {
            skill: key,
            robot: &i.robot,
            layer: i.layer,
            supported: i.supported,
            near_structure: i.near_structure,
            brick_uses: i.brick_uses as f64,
        }
    }
}

/// A fitted, calibrated classifier of failure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Classifier {
    /// Skill keys (one-hot order).
    pub skills: Vec<String>,
    /// Robots (one-hot order).
    pub robots: Vec<String>,
    /// Weights.
    pub weights: Vec<f64>,
    /// Intercept.
    pub intercept: f64,
    /// Platt scaling: p = σ(a · logit + b + offset of the skill key).
    pub platt: [f64; 2],
    /// Per skill key (one-hot order), its Platt offset: fitted on the calibration runs with a
    /// Gaussian prior (`PLATT_SKILL_ALPHA`) that shrinks a skill with few calibration samples
    /// toward the shared (a, b). Empty in registries written before it: no offsets.
    #[serde(default)]
    pub platt_skill: Vec<f64>,
    /// Per skill key (one-hot order), the [min, max] of layer and of brick uses it was fitted on:
    /// a prediction clamps its layer and uses into them, so the linear terms are not extrapolated
    /// (a baseline round that rarely got past layer 6 otherwise predicted places at layer 15
    /// failing three to ten times as often as they did). Empty in registries written before it:
    /// no clamping.
    #[serde(default)]
    pub ranges: Vec<[[f64; 2]; 2]>,
}

/// L2 weight of the per-skill Platt offsets (a N(0, 1) prior in logit units).
const PLATT_SKILL_ALPHA: f64 = 1.0;

/// Scale of the logit column in the Platt fit, so the prior on the offsets leaves its slope alone.
const PLATT_Z_SCALE: f64 = 100.0;

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

impl Classifier {
    fn width(skills: usize, robots: usize) -> usize {
        skills * 5 + robots
    }

    fn row(&self, f: &Features, out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        if let Some(s) = self.skills.iter().position(|k| k == f.skill) {
            let o = s * 5;
            let (mut layer, mut uses) = (f.layer as f64, f.brick_uses);
            if let Some([l, u]) = self.ranges.get(s) {
                layer = layer.clamp(l[0], l[1]);
                uses = uses.clamp(u[0], u[1]);
            }
            out[o] = 1.0;
            out[o + 1] = layer / 10.0;
            out[o + 2] = f.supported as u8 as f64;
            out[o + 3] = f.near_structure as u8 as f64;
            out[o + 4] = uses / 10.0;
        }
        if let Some(r) = self.robots.iter().position(|k| k == f.robot) {
            out[self.skills.len() * 5 + r] = 1.0;
        }
    }

    fn logit(&self, f: &Features) -> f64 {
        let mut x = vec![0.0; self.weights.len()];
        self.row(f, &mut x);
        self.intercept + x.iter().zip(&self.weights).map(|(a, b)| a * b).sum::<f64>()
    }

    /// Calibrated failure probability.
    pub fn p_fail(&self, f: &Features) -> f64 {
        let offset =
            self.skills.iter().position(|k| k == f.skill).and_then(|s| self.platt_skill.get(s)).copied().unwrap_or(0.0);
        sigmoid(self.platt[0] * self.logit(f) + self.platt[1] + offset)
    }

    /// Fits on `invs` (in run order): the first 80% of runs train the regression, the last 20%
    /// fit the Platt scaling. None when either part lacks a failure or a success.
    pub fn fit(invs: &[Invocation]) -> Option<Classifier> {
        let mut skills: Vec<String> = invs.iter().map(|i| skill_key(&i.skill, &i.policy)).collect();
        skills.sort();
        skills.dedup();
        let mut robots: Vec<String> = invs.iter().map(|i| i.robot.clone()).collect();
        robots.sort();
        robots.dedup();
        let mut runs: Vec<&str> = vec![];
        for i in invs {
            if runs.last() != Some(&i.run_id.as_str()) {
                runs.push(&i.run_id);
            }
        }
        let cut: std::collections::HashSet<&str> =
            runs[(runs.len() * 4 / 5).max(1).min(runs.len())..].iter().copied().collect();
        let width = Classifier::width(skills.len(), robots.len());
        let keys: Vec<String> = invs.iter().map(|i| skill_key(&i.skill, &i.policy)).collect();
        let mut ranges = vec![[[f64::INFINITY, f64::NEG_INFINITY]; 2]; skills.len()];
        for (i, k) in invs.iter().zip(&keys) {
            if let Ok(s) = skills.binary_search(k) {
                for (r, v) in ranges[s].iter_mut().zip([i.layer as f64, i.brick_uses as f64]) {
                    *r = [r[0].min(v), r[1].max(v)];
                }
            }
        }
        let mut c = Classifier {
            skills,
            robots,
            weights: vec![0.0; width],
            intercept: 0.0,
            platt: [1.0, 0.0],
            platt_skill: vec![],
            ranges,
        };
        let (fit_rows, cal_rows): (Vec<usize>, Vec<usize>) =
            (0..invs.len()).partition(|&k| !cut.contains(invs[k].run_id.as_str()));
        let matrix = |rows: &[usize]| {
            let mut x = Array2::<f64>::zeros((rows.len(), width));
            for (r, &k) in rows.iter().enumerate() {
                let mut buf = vec![0.0; width];
                c.row(&Features::of(&invs[k], &keys[k]), &mut buf);
                x.row_mut(r).assign(&Array1::from(buf));
            }
            (x, Array1::from_iter(rows.iter().map(|&k| invs[k].failed)))
        };
        let both = |y: &Array1<bool>| y.iter().any(|v| *v) && y.iter().any(|v| !*v);
        let (x, y) = matrix(&fit_rows);
        let (xc, yc) = matrix(&cal_rows);
        if !both(&y) {
            return None;
        }
        // linfa models the probability of its "positive" class, which is the more frequent label:
        // flip the sign so the logit is always that of failure
        let m = LogisticRegression::default().alpha(1e-3).max_iterations(200).fit(&Dataset::new(x, y)).ok()?;
        let sign = if m.labels().pos.class { 1.0 } else { -1.0 };
        let w: Array1<f64> = m.params() * sign;
        let b = m.intercept() * sign;
        if both(&yc) {
            // columns: the logit (scaled, so the prior barely touches its slope), then the one-hot
            // skill key, whose coefficients are the offsets (the intercept, unpenalized, is shared)
            let n_skills = c.skills.len();
            let z = xc.dot(&w) + b;
            let mut zc = Array2::<f64>::zeros((cal_rows.len(), 1 + n_skills));
            for (r, &k) in cal_rows.iter().enumerate() {
                zc[[r, 0]] = z[r] * PLATT_Z_SCALE;
                if let Ok(s) = c.skills.binary_search(&keys[k]) {
                    zc[[r, 1 + s]] = 1.0;
                }
            }
            let fit = LogisticRegression::default().alpha(PLATT_SKILL_ALPHA).max_iterations(400);
            if let Ok(p) = fit.fit(&Dataset::new(zc, yc)) {
                let s = if p.labels().pos.class { 1.0 } else { -1.0 };
                c.platt = [p.params()[0] * s * PLATT_Z_SCALE, p.intercept() * s];
                c.platt_skill = p.params().iter().skip(1).map(|v| v * s).collect();
            }
        }
        c.weights = w.to_vec();
        c.intercept = b;
        Some(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::failure::tests::inv;

    #[test]
    fn a_layer_beyond_the_training_range_is_predicted_at_its_edge() {
        // places at layers 1..=5 whose failure rate rises with the layer, over ten runs
        let mut invs = vec![];
        for run in 0..10 {
            for layer in 1..=5i64 {
                for k in 0..20 {
                    let failed = (k + run) % 20 < layer as usize;
                    invs.push(Invocation { run_id: format!("r{run}"), ..inv("Place-Down", "left_arm", layer, failed) });
                }
            }
        }
        let c = Classifier::fit(&invs).expect("both labels present");
        let p_of = |c: &Classifier, layer| {
            c.p_fail(&Features {
                skill: "Place-Down",
                robot: "left_arm",
                layer,
                supported: false,
                near_structure: false,
                brick_uses: 0.0,
            })
        };
        let p = |layer| p_of(&c, layer);
        let unclamped = Classifier { ranges: vec![], ..c.clone() };
        assert!(p_of(&unclamped, 15) > 2.0 * p(15), "without the ranges layer 15 is extrapolated");
        assert!(p(5) > 1.5 * p(1), "the trend in layer is learned: {} vs {}", p(5), p(1));
        assert!((p(15) - p(5)).abs() < 1e-12, "layer 15 is not extrapolated: {} vs {}", p(15), p(5));
        assert!((p(0) - p(1)).abs() < 1e-12, "nor layer 0: {} vs {}", p(0), p(1));
    }

    #[test]
    fn a_shift_in_one_skill_on_the_calibration_runs_moves_that_skill_alone() {
        // picks fail 5% over the first 16 runs and 30% over the last 4 (the bricks wore on, beyond
        // what the features say); places fail 5% throughout
        let mut invs = vec![];
        for run in 0..20usize {
            for k in 0..100usize {
                let pick_failed = if run < 16 { (k + run) % 20 == 0 } else { (k + run) % 10 < 3 };
                let place_failed = (k + 3 * run) % 20 == 0;
                for (skill, failed) in [("Pick", pick_failed), ("Place-Down", place_failed)] {
                    invs.push(Invocation { run_id: format!("r{run:02}"), ..inv(skill, "left_arm", 1, failed) });
                }
            }
        }
        let c = Classifier::fit(&invs).expect("both labels present");
        let p = |c: &Classifier, skill| {
            c.p_fail(&Features {
                skill,
                robot: "left_arm",
                layer: 1,
                supported: false,
                near_structure: false,
                brick_uses: 0.0,
            })
        };
        assert!(p(&c, "Pick") > 0.2, "picks follow the calibration runs: {}", p(&c, "Pick"));
        assert!((p(&c, "Place-Down") - 0.05).abs() < 0.02, "places stay at 5%: {}", p(&c, "Place-Down"));
        let shared = Classifier { platt_skill: vec![], ..c.clone() };
        assert!(
            p(&shared, "Place-Down") > 0.08,
            "the shared scaling alone moves places too: {}",
            p(&shared, "Place-Down")
        );
    }
}
