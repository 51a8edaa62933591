//! Kinematics of the arms: forward kinematics from standard DH rows and a damped-least-squares
//! inverse kinematics, with joint limits.

use nalgebra::{DMatrix, Matrix3, Matrix4, Matrix6, Rotation3, Vector3, Vector6};
use schema::cell::{DhRow, RobotModel};

/// Default joint limits (degrees) when the cell does not give any: ±180° per joint.
const DEFAULT_LIMIT_DEG: f64 = 180.0;
/// Default joint speed (degrees/s) when the cell does not give any.
const DEFAULT_SPEED_DEG_S: f64 = 120.0;

/// One arm's kinematic model, ready for FK/IK.
#[derive(Debug, Clone)]
pub struct Arm {
    /// Robot name.
    pub name: String,
    dh: Vec<DhRow>,
    base: Matrix4<f64>,
    /// Joint limits in radians, `(min, max)` per joint.
    pub limits: Vec<(f64, f64)>,
    /// Maximum joint speeds (rad/s).
    pub speeds: Vec<f64>,
    /// Home configuration (rad).
    pub home: Vec<f64>,
}

/// Converts a row-major array transform to a matrix.
pub fn to_matrix(t: &[[f64; 4]; 4]) -> Matrix4<f64> {
    Matrix4::from_fn(|i, j| t[i][j])
}

fn dh_matrix(theta: f64, d: f64, a: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(ct, -st * ca, st * sa, a * ct, st, ct * ca, -ct * sa, a * st, 0.0, sa, ca, d, 0.0, 0.0, 0.0, 1.0)
}

impl Arm {
    /// Builds the arm from the cell's model, using the tool DH table `tool` when present (else
    /// `tool`, then `lego_tool`, then the bare flange), and the robot's home pose in degrees.
    pub fn new(model: &RobotModel, home_deg: &[f64], tool: Option<&str>) -> Arm {
        let dh = tool
            .and_then(|t| model.tools.get(t))
            .or_else(|| model.tools.get("tool"))
            .or_else(|| model.tools.get("lego_tool"))
            .cloned()
            .unwrap_or_else(|| model.dh.clone());
        let n = dh.len();
        let limits = if model.joint_limits_deg.len() == n {
            model.joint_limits_deg.iter().map(|l| (l[0].to_radians(), l[1].to_radians())).collect()
        } else {
            vec![(-DEFAULT_LIMIT_DEG.to_radians(), DEFAULT_LIMIT_DEG.to_radians()); n]
        };
        let speeds = if model.max_speed_deg_s.len() == n {
            model.max_speed_deg_s.iter().map(|s| s.to_radians()).collect()
        } else {
            vec![DEFAULT_SPEED_DEG_S.to_radians(); n]
        };
        let mut home: Vec<f64> = home_deg.iter().map(|d| d.to_radians()).collect();
        home.resize(n, 0.0);
        Arm { name: model.name.clone(), dh, base: to_matrix(&model.base), limits, speeds, home }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.dh.len()
    }

    /// The arm's base transform.
    pub fn base(&self) -> &Matrix4<f64> {
        &self.base
    }

    /// Tool pose in the world frame for joint angles `q` (rad).
    pub fn fk(&self, q: &[f64]) -> Matrix4<f64> {
        let mut t = self.base;
        for (row, qi) in self.dh.iter().zip(q) {
            t *= dh_matrix(qi + row.theta, row.d, row.a, row.alpha);
        }
        t
    }

    /// Geometric Jacobian (6 × n: linear rows then angular rows) at `q`.
    pub fn jacobian(&self, q: &[f64]) -> DMatrix<f64> {
        let n = self.dof();
        let mut frames = Vec::with_capacity(n + 1);
        let mut t = self.base;
        frames.push(t);
        for (row, qi) in self.dh.iter().zip(q) {
            t *= dh_matrix(qi + row.theta, row.d, row.a, row.alpha);
            frames.push(t);
        }
        let pe = frames[n].fixed_view::<3, 1>(0, 3).into_owned();
        let mut j = DMatrix::zeros(6, n);
        for i in 0..n {
            let z = frames[i].fixed_view::<3, 1>(0, 2).into_owned();
            let p = frames[i].fixed_view::<3, 1>(0, 3).into_owned();
            let lin = z.cross(&(pe - p));
            for r in 0..3 {
                j[(r, i)] = lin[r];
                j[(r + 3, i)] = z[r];
            }
        }
        j
    }

    /// True when every joint is within its limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.iter().zip(&self.limits).all(|(v, (lo, hi))| *v >= lo - 1e-9 && *v <= hi + 1e-9)
    }

    /// Inverse kinematics by damped least squares from each seed in turn. Returns joint angles
    /// within limits whose FK matches `target` to 0.1 mm and 0.1°, or None.
    pub fn ik(&self, target: &Matrix4<f64>, seeds: &[Vec<f64>]) -> Option<Vec<f64>> {
        let pt: Vector3<f64> = target.fixed_view::<3, 1>(0, 3).into_owned();
        let rt: Matrix3<f64> = target.fixed_view::<3, 3>(0, 0).into_owned();
        let lambda2 = 0.05f64.powi(2);
        // no configuration reaches farther than the sum of all link lengths and offsets
        let reach: f64 = self.dh.iter().map(|r| r.a.abs() + r.d.abs()).sum();
        let origin: Vector3<f64> = self.base.fixed_view::<3, 1>(0, 3).into_owned();
        if (pt - origin).norm() > reach {
            return None;
        }
        let n = self.dof();
        let mut cols: Vec<Vector6<f64>> = vec![Vector6::zeros(); n];
        let mut frames: Vec<Matrix4<f64>> = vec![Matrix4::identity(); n + 1];
        for seed in seeds {
            let mut q = seed.clone();
            for it in 0..200 {
                // frames once per iteration: pose and Jacobian from the same pass
                frames[0] = self.base;
                for (i, (row, qi)) in self.dh.iter().zip(&q).enumerate() {
                    frames[i + 1] = frames[i] * dh_matrix(qi + row.theta, row.d, row.a, row.alpha);
                }
                let t = &frames[n];
                let p: Vector3<f64> = t.fixed_view::<3, 1>(0, 3).into_owned();
                let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
                let ep = pt - p;
                // orientation error as ½ Σ cᵢ × dᵢ over the frame axes: robust to slightly
                // non-orthonormal calibration matrices (a rotation log would give NaN there)
                let er = (r.column(0).cross(&rt.column(0))
                    + r.column(1).cross(&rt.column(1))
                    + r.column(2).cross(&rt.column(2)))
                    * 0.5;
                if ep.norm() < 1e-4 && er.norm() < 1.7e-3 {
                    match self.wrap_into_limits(q) {
                        Some(q) => return Some(q),
                        None => break,
                    }
                }
                if it >= 40 && ep.norm() > 0.005 {
                    break; // this seed is stuck away from the target: try the next
                }
                let s = (0.05 / ep.norm().max(1e-12)).min(1.0);
                let sr = (0.3 / er.norm().max(1e-12)).min(1.0);
                let e = Vector6::new(ep[0] * s, ep[1] * s, ep[2] * s, er[0] * sr, er[1] * sr, er[2] * sr);
                let pe = p;
                let mut jjt = Matrix6::identity() * lambda2;
                for i in 0..n {
                    let z: Vector3<f64> = frames[i].fixed_view::<3, 1>(0, 2).into_owned();
                    let pi: Vector3<f64> = frames[i].fixed_view::<3, 1>(0, 3).into_owned();
                    let lin = z.cross(&(pe - pi));
                    cols[i] = Vector6::new(lin[0], lin[1], lin[2], z[0], z[1], z[2]);
                    jjt += cols[i] * cols[i].transpose();
                }
                let Some(y) = jjt.lu().solve(&e) else { break };
                for (qi, c) in q.iter_mut().zip(&cols) {
                    *qi += c.dot(&y);
                }
            }
        }
        None
    }

    fn wrap_into_limits(&self, mut q: Vec<f64>) -> Option<Vec<f64>> {
        use std::f64::consts::TAU;
        for (v, (lo, hi)) in q.iter_mut().zip(&self.limits) {
            while *v > *hi + 1e-9 && *v - TAU >= *lo - 1e-9 {
                *v -= TAU;
            }
            while *v < *lo - 1e-9 && *v + TAU <= *hi + 1e-9 {
                *v += TAU;
            }
        }
        if self.within_limits(&q) {
            Some(q)
        } else {
            None
        }
    }

    /// Seeds for IK toward a target: home with the base joint turned toward the target and the
    /// last joint at four quarter turns (so the wrist never starts half a turn away), then home.
    pub fn seeds_toward(&self, target: &Matrix4<f64>) -> Vec<Vec<f64>> {
        let inv = self.base.try_inverse().unwrap_or_else(Matrix4::identity);
        let local = inv * target;
        let yaw = local[(1, 3)].atan2(local[(0, 3)]);
        let mut out = vec![];
        let n = self.home.len();
        if n > 0 {
            let elbows: [Option<(f64, f64)>; 3] = [None, Some((0.6, 0.35)), Some((0.3, -0.2))];
            for elbow in elbows {
                for quarter in [0.0, 2.0, 1.0, -1.0] {
                    let mut a = self.home.clone();
                    a[0] = yaw;
                    if let (Some((l, u)), true) = (elbow, n > 2) {
                        a[1] = l;
                        a[2] = u;
                    }
                    if n > 5 {
                        a[n - 1] += quarter * std::f64::consts::FRAC_PI_2;
                    }
                    out.push(a);
                }
            }
        }
        out.push(self.home.clone());
        out
    }

    /// Time (s) to move from `a` to `b` at `speed_factor` × the joint speed limits, with a
    /// trapezoidal profile's acceleration overhead.
    pub fn move_time(&self, a: &[f64], b: &[f64], speed_factor: f64) -> f64 {
        let t = a
            .iter()
            .zip(b)
            .zip(&self.speeds)
            .map(|((x, y), v)| (x - y).abs() / (v * speed_factor.max(1e-3)))
            .fold(0.0, f64::max);
        t + 0.4
    }
}

/// A tool pose at `xyz` with the tool axis pointing down (`down = true`) or up, yawed by `yaw`.
pub fn tool_pose(xyz: [f64; 3], yaw: f64, down: bool) -> Matrix4<f64> {
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    let flip =
        if down { Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI) } else { Rotation3::identity() };
    let r = rz * flip;
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(r.matrix());
    m[(0, 3)] = xyz[0];
    m[(1, 3)] = xyz[1];
    m[(2, 3)] = xyz[2];
    m
}

/// A tool pose at `xyz` with the tool axis horizontal, pointing along `heading` (rad, world z-rotation).
pub fn horizontal_pose(xyz: [f64; 3], heading: f64) -> Matrix4<f64> {
    // tool z along (cos h, sin h, 0); tool x pointing down
    let z = Vector3::new(heading.cos(), heading.sin(), 0.0);
    let x = Vector3::new(0.0, 0.0, -1.0);
    let y = z.cross(&x);
    let mut m = Matrix4::identity();
    for r in 0..3 {
        m[(r, 0)] = x[r];
        m[(r, 1)] = y[r];
        m[(r, 2)] = z[r];
    }
    m[(0, 3)] = xyz[0];
    m[(1, 3)] = xyz[1];
    m[(2, 3)] = xyz[2];
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use schema::format::bundled_graph;

    fn arm(i: usize) -> Arm {
        let (g, cell) = bundled_graph();
        Arm::new(&cell.robots[i], &g.robots[i].home_deg, None)
    }

    #[test]
    fn home_pose_points_the_tool_down_in_front_of_the_base() {
        let a = arm(0);
        let t = a.fk(&a.home);
        assert!(t[(2, 2)] < -0.999, "tool z axis points down at home: {t}");
        assert!(t[(0, 3)] > 0.1 && t[(0, 3)] < 0.35, "in front of the base: {t}");
        let b = arm(1);
        let t = b.fk(&b.home);
        assert!(t[(0, 3)] > 0.5, "the right arm faces the left one from x = 0.88: {t}");
    }

    #[test]
    fn ik_round_trips_reachable_poses_and_rejects_far_ones() {
        let a = arm(0);
        for (x, y, z) in [(0.35, 0.0, 0.2), (0.45, 0.1, 0.25), (0.3, -0.15, 0.22), (0.5, 0.05, 0.3)] {
            let target = tool_pose([x, y, z], 0.3, true);
            let q = a.ik(&target, &a.seeds_toward(&target)).unwrap_or_else(|| panic!("({x}, {y}, {z}) reachable"));
            let t = a.fk(&q);
            assert!((t.fixed_view::<3, 1>(0, 3) - target.fixed_view::<3, 1>(0, 3)).norm() < 2e-4);
            assert!(a.within_limits(&q));
        }
        let far = tool_pose([1.2, 0.0, 0.2], 0.0, true);
        assert!(a.ik(&far, &a.seeds_toward(&far)).is_none(), "1.2 m is out of the GP4's reach");
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let a = arm(0);
        let q = vec![0.1, -0.3, -0.5, 0.2, -1.0, 0.4];
        let j = a.jacobian(&q);
        let h = 1e-6;
        for i in 0..6 {
            let mut q2 = q.clone();
            q2[i] += h;
            let d = (a.fk(&q2).fixed_view::<3, 1>(0, 3) - a.fk(&q).fixed_view::<3, 1>(0, 3)) / h;
            for r in 0..3 {
                assert!((d[r] - j[(r, i)]).abs() < 1e-4, "joint {i} row {r}: {} vs {}", d[r], j[(r, i)]);
            }
        }
    }
}
