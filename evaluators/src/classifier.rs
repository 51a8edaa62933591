//! Learned success classifier: `linfa` logistic regression on invocation features, Platt-calibrated
//! on the most recent part of its training runs.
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
    /// Platt scaling: p = σ(a · logit + b).
    pub platt: [f64; 2],
    /// Per skill key (one-hot order), the [min, max] of layer and of brick uses it was fitted on:
    /// a prediction clamps its layer and uses into them, so the linear terms are not extrapolated
    /// (a baseline round that rarely got past layer 6 otherwise predicted places at layer 15
    /// failing three to ten times as often as they did). Empty in registries written before it:
    /// no clamping.
    #[serde(default)]
    pub ranges: Vec<[[f64; 2]; 2]>,
}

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
        sigmoid(self.platt[0] * self.logit(f) + self.platt[1])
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
        let mut c = Classifier { skills, robots, weights: vec![0.0; width], intercept: 0.0, platt: [1.0, 0.0], ranges };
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
            let z = (xc.dot(&w) + b).insert_axis(ndarray::Axis(1));
            if let Ok(p) = LogisticRegression::default().alpha(1e-6).max_iterations(200).fit(&Dataset::new(z, yc)) {
                let s = if p.labels().pos.class { 1.0 } else { -1.0 };
                c.platt = [p.params()[0] * s, p.intercept() * s];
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
}
