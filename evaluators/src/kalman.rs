//! Calibration corrector: a Kalman filter per robot over the wrist camera's tool-offset estimates.
//!
//! State: the tool offset (x, y, mm), a random walk with variance `q` per second; observation:
//! the estimate with variance `r`. Both are fitted from the lake: over every pair of estimates of one
//! robot in one run, E[Δz²] = 2r + q·Δt. The prior of the next run is the latest
//! run's first estimate with the run-to-run variance. The executor asks the filter before each
//! placement and subtracts its estimate.

use crate::data::OffsetObs;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The fitted corrector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorrectorModel {
    /// Observation noise variance (mm²).
    pub r: f64,
    /// Drift variance per second (mm²/s).
    pub q: f64,
    /// Prior variance of a run's offset (mm²).
    pub p0: f64,
    /// Prior mean per robot (mm).
    pub prior: BTreeMap<String, [f64; 2]>,
    /// Observations it was fitted on.
    pub observations: u64,
}

/// A running filter for one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Filter {
    model: CorrectorModel,
    state: BTreeMap<String, ([f64; 2], f64, f64)>, // mean, variance, time of last update
}

impl CorrectorModel {
    /// Fits the corrector on tool-offset observations (sorted by run start, run, robot, time).
    pub fn fit(obs: &[OffsetObs]) -> CorrectorModel {
        // (Δt, Δz²) pairs per axis
        let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut firsts: BTreeMap<String, Vec<(i64, [f64; 2])>> = BTreeMap::new();
        // every pair of estimates of one robot within one run (not only neighbours: the long
        // gaps carry the drift)
        let mut start = 0;
        for (k, o) in obs.iter().enumerate() {
            if k > 0 && (obs[k - 1].run_id != o.run_id || obs[k - 1].robot != o.robot) {
                start = k;
            }
            if k == start {
                firsts.entry(o.robot.clone()).or_default().push((o.run_start_ns, o.offset_mm));
            }
            for p in &obs[start..k] {
                let dt = (o.log_ns - p.log_ns) as f64 / 1e9;
                for ax in 0..2 {
                    let d2 = (o.offset_mm[ax] - p.offset_mm[ax]).powi(2);
                    n += 1.0;
                    sx += dt;
                    sy += d2;
                    sxx += dt * dt;
                    sxy += dt * d2;
                }
            }
        }
        let (mut r, mut q) = (0.09, 0.0025);
        if n >= 4.0 {
            let den = n * sxx - sx * sx;
            let slope = if den.abs() > 1e-12 { (n * sxy - sx * sy) / den } else { 0.0 };
            let icpt = (sy - slope * sx) / n;
            q = slope.max(1e-6);
            r = (icpt / 2.0).max(1e-4);
        }
        // run-to-run variance of the first estimates
        let (mut dn, mut ds) = (0.0, 0.0);
        for f in firsts.values() {
            for w in f.windows(2) {
                for ax in 0..2 {
                    ds += (w[1].1[ax] - w[0].1[ax]).powi(2);
                    dn += 1.0;
                }
            }
        }
        let p0 = if dn > 0.0 { (ds / dn - r).max(r) } else { 1.0 };
        let prior = firsts.iter().filter_map(|(robot, f)| f.last().map(|l| (robot.clone(), l.1))).collect();
        CorrectorModel { r, q, p0, prior, observations: obs.len() as u64 }
    }

    /// A fresh filter at the start of a run.
    pub fn filter(&self) -> Filter {
        Filter { model: self.clone(), state: BTreeMap::new() }
    }

    /// One-step-ahead prediction error on `obs` (RMS, mm) of the filter and of no correction.
    pub fn rmse(&self, obs: &[OffsetObs]) -> (f64, f64) {
        let (mut se_f, mut se_0, mut n) = (0.0, 0.0, 0.0);
        let mut run = String::new();
        let mut f = self.filter();
        for o in obs {
            if o.run_id != run {
                run = o.run_id.clone();
                f = self.filter();
            }
            let t = o.log_ns as f64 / 1e9;
            let pred = f.correction(&o.robot, t);
            for (z, p) in o.offset_mm.iter().zip(pred) {
                se_f += (z - p).powi(2);
                se_0 += z.powi(2);
                n += 1.0;
            }
            f.observe(&o.robot, t, o.offset_mm);
        }
        if n == 0.0 {
            return (0.0, 0.0);
        }
        ((se_f / n).sqrt(), (se_0 / n).sqrt())
    }
}

impl Filter {
    fn entry(&mut self, robot: &str, t: f64) -> &mut ([f64; 2], f64, f64) {
        let (m, p0) = (self.model.prior.get(robot).copied().unwrap_or([0.0, 0.0]), self.model.p0);
        let e = self.state.entry(robot.to_string()).or_insert((m, p0, t));
        if t > e.2 {
            e.1 += self.model.q * (t - e.2);
            e.2 = t;
        }
        e
    }

    /// The current offset estimate of `robot` at time `t` (s): the correction to apply.
    pub fn correction(&mut self, robot: &str, t: f64) -> [f64; 2] {
        self.entry(robot, t).0
    }

    /// Variance of the estimate (mm²).
    pub fn variance(&mut self, robot: &str, t: f64) -> f64 {
        self.entry(robot, t).1
    }

    /// Folds in an observation made at time `t`.
    pub fn observe(&mut self, robot: &str, t: f64, z: [f64; 2]) {
        let r = self.model.r;
        let e = self.entry(robot, t);
        let k = e.1 / (e.1 + r);
        for (m, zi) in e.0.iter_mut().zip(z) {
            *m += k * (zi - *m);
        }
        e.1 *= 1.0 - k;
    }
}
