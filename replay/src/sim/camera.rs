//! The simulated cameras: the cell's geometry at a run time, drawn by [`crate::render`].
//!
//! What is drawn, in the plate frame (`schema::log::PLATE_FRAME`: stud (0, 0) at the origin, z
//! up): the plate, every brick the outcome pass placed (a defective one where it really sits:
//! shifted by the arm's calibration offset, lifted and tilted), the bricks a collapse threw down,
//! and each arm's gripper with its link and the brick it holds. Gripper positions come from the
//! plan's Cartesian goals, moved into the plate frame by the offset that puts the plan's place
//! goals over their bricks.

use super::outcome::{Defect, Outcomes, SceneEvent};
use super::{Attempt, Ctx};
use crate::render::{Box3, Camera, Frame, V3};
use crate::world::{CameraModel, CameraMount};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use schema::lego::{BRICK_HEIGHT, PLATE_STUDS, STUD_PITCH};
use schema::log::Outcome;
use schema::plan::PlanStep;
use std::collections::BTreeMap;

const BACKGROUND: [u8; 3] = [214, 218, 224];
const TABLE: [u8; 3] = [150, 150, 146];
const PLATE: [u8; 3] = [46, 120, 70];
const GRIPPER: [u8; 3] = [58, 60, 66];
const LINK: [u8; 3] = [236, 140, 30];
/// Brick colours by brick type id (cycled).
const PALETTE: [[u8; 3]; 6] =
    [[200, 30, 36], [30, 80, 190], [240, 200, 30], [245, 245, 240], [30, 150, 60], [120, 60, 160]];

/// How far a defective brick sits above its seat (m), and how much it is tilted (rad).
const UNSEATED_M: f64 = 0.003;
const TILT_RAD: f64 = 0.12;
/// How much a misalignment is exaggerated so a camera of 128 px sees it.
const MISALIGN_GAIN: f64 = 2.5;

/// A brick's state in the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Sits {
    Seated,
    Defective([f64; 2], bool),
    Fallen(Box3),
}

/// One camera's view of the run.
struct View {
    model: CameraModel,
    /// A fixed camera's pose; wrist cameras are placed per frame.
    fixed: Option<Camera>,
    /// A wrist camera's robot.
    robot: Option<usize>,
}

/// One gripper move: from, to, start and end of the move (s).
#[derive(Debug, Clone, Copy)]
struct Move {
    t0: f64,
    t1: f64,
    from: V3,
    to: V3,
}

/// The cameras of a run and the geometry they draw.
pub(super) struct Cameras<'c> {
    steps: BTreeMap<u32, &'c PlanStep>,
    views: Vec<View>,
    /// Scene changes by time, and how many have been applied.
    changes: Vec<(f64, SceneEvent)>,
    applied: usize,
    bricks: BTreeMap<u32, Sits>,
    held: Vec<Option<u32>>,
    moves: Vec<Vec<Move>>,
    shoulders: Vec<V3>,
    rng: ChaCha8Rng,
}

impl<'c> Cameras<'c> {
    /// The world's cameras over the scheduled outcomes (`logged_end` gives an attempt's end).
    pub fn new(ctx: &Ctx<'c>, o: &Outcomes, logged_end: &dyn Fn(&Attempt) -> f64) -> Cameras<'c> {
        let plan = ctx.plan;
        let steps: BTreeMap<u32, &PlanStep> = plan.steps.iter().map(|s| (s.step_index, s)).collect();
        let (centre, radius) = structure_bounds(plan.steps.iter());
        let views = ctx
            .world
            .cameras
            .iter()
            .map(|m| View {
                fixed: (m.mount == CameraMount::Fixed).then(|| fixed_camera(m, centre, radius)),
                robot: match &m.mount {
                    CameraMount::Wrist(r) => ctx.robots.iter().position(|x| x == r),
                    CameraMount::Fixed => None,
                },
                model: m.clone(),
            })
            .collect();
        let mut changes: Vec<(f64, SceneEvent)> = o
            .scene
            .iter()
            .map(|(k, e)| {
                let a = &o.attempts[*k];
                // a repair happens during the alarm's pause, after the check's logged end
                let t = if matches!(e, SceneEvent::Repaired { .. }) { a.start_s + a.duration_s } else { logged_end(a) };
                (t, e.clone())
            })
            .collect();
        changes.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (moves, shoulders) = gripper_moves(ctx, o, logged_end);
        Cameras {
            steps,
            views,
            changes,
            applied: 0,
            bricks: BTreeMap::new(),
            held: vec![None; ctx.robots.len()],
            moves,
            shoulders,
            rng: ctx.stream(0x0ca3_e7a5),
        }
    }

    /// The cameras' names, sizes and rates, in order.
    pub fn models(&self) -> impl Iterator<Item = &CameraModel> {
        self.views.iter().map(|v| &v.model)
    }

    /// A fixed camera's pose (wrist cameras: `None`).
    pub fn fixed_pose(&self, i: usize) -> Option<Camera> {
        self.views[i].fixed
    }

    /// A wrist camera's robot index.
    pub fn wrist_robot(&self, i: usize) -> Option<usize> {
        self.views[i].robot
    }

    /// Camera `i`'s frame at run time `t` (s); calls come in time order.
    pub fn frame(&mut self, i: usize, t: f64) -> Frame {
        while self.applied < self.changes.len() && self.changes[self.applied].0 <= t {
            let e = self.changes[self.applied].1.clone();
            self.apply(&e);
            self.applied += 1;
        }
        let v = &self.views[i];
        let (w, h) = (v.model.width, v.model.height);
        let cam = v.fixed.unwrap_or_else(|| {
            let p = v.robot.map(|r| self.gripper(r, t)).unwrap_or([0.0, 0.0, 0.3]);
            let eye = [p[0], p[1] - 0.02, p[2] + 0.03];
            Camera::looking_at(eye, [p[0], p[1] - 0.021, p[2] - 0.3], w, h, v.model.hfov_deg)
        });
        let skip_gripper = v.robot;
        let mut f = Frame::new(w, h, BACKGROUND);
        for b in self.boxes(t, skip_gripper) {
            f.draw(&cam, &b);
        }
        f
    }

    fn apply(&mut self, e: &SceneEvent) {
        match e {
            SceneEvent::Grab { robot, step } => self.held[*robot] = Some(*step),
            SceneEvent::Release { robot } => self.held[*robot] = None,
            SceneEvent::Placed { step, defect } => {
                let sits = match defect {
                    Some(Defect { mode, offset_mm }) => Sits::Defective(*offset_mm, mode == "misaligned"),
                    None => Sits::Seated,
                };
                self.bricks.insert(*step, sits);
            }
            SceneEvent::Repaired { steps } => {
                for s in steps {
                    self.bricks.insert(*s, Sits::Seated);
                }
            }
            SceneEvent::Collapsed => self.collapse(),
        }
    }

    /// Every brick above the first layer, and every defective one, falls onto the plate around
    /// the structure.
    fn collapse(&mut self) {
        let (centre, radius) = structure_bounds(self.steps.values().copied());
        let spread = radius + 0.02;
        let falling: Vec<u32> = self
            .bricks
            .iter()
            .filter(|(s, sits)| self.steps.get(s).is_some_and(|st| st.target.z > 1) || !matches!(sits, Sits::Seated))
            .map(|(s, _)| *s)
            .collect();
        for s in falling {
            let Some(step) = self.steps.get(&s) else { continue };
            let b = brick_box(step);
            let (dx, dy) = (self.rng.random_range(-spread..spread), self.rng.random_range(-spread..spread));
            let yaw = self.rng.random_range(0.0..std::f64::consts::TAU);
            let lying = Box3 { center: [centre[0] + dx, centre[1] + dy, b.half[1]], ..b }
                .rotated([1.0, 0.0, 0.0], std::f64::consts::FRAC_PI_2)
                .rotated([0.0, 0.0, 1.0], yaw);
            self.bricks.insert(s, Sits::Fallen(lying));
        }
    }

    /// Everything in the scene at time `t`.
    fn boxes(&self, t: f64, skip_gripper: Option<usize>) -> Vec<Box3> {
        let side = f64::from(PLATE_STUDS as u32) * STUD_PITCH;
        let mut out = vec![
            Box3::axis_aligned([-0.6, -0.6, -0.05], [side + 0.6, side + 0.6, -0.004], TABLE),
            Box3::axis_aligned([0.0, 0.0, -0.004], [side, side, 0.0], PLATE),
        ];
        for (s, sits) in &self.bricks {
            let Some(step) = self.steps.get(s) else { continue };
            let b = brick_box(step);
            out.push(match *sits {
                Sits::Seated => b,
                Sits::Defective(off, misaligned) => {
                    let gain = if misaligned { MISALIGN_GAIN } else { 1.0 };
                    b.moved([off[0] * gain / 1000.0, off[1] * gain / 1000.0, UNSEATED_M])
                        .rotated([1.0, 0.3, 0.0], if misaligned { TILT_RAD / 2.0 } else { TILT_RAD })
                }
                Sits::Fallen(f) => f,
            });
        }
        for r in 0..self.moves.len() {
            let p = self.gripper(r, t);
            if skip_gripper != Some(r) {
                out.push(Box3::axis_aligned(
                    [p[0] - 0.012, p[1] - 0.012, p[2]],
                    [p[0] + 0.012, p[1] + 0.012, p[2] + 0.04],
                    GRIPPER,
                ));
                out.push(link(add(p, [0.0, 0.0, 0.04]), self.shoulders[r]));
            }
            if let Some(step) = self.held[r].and_then(|s| self.steps.get(&s)) {
                let b = brick_box(step);
                out.push(Box3 { center: [p[0], p[1], p[2] - b.half[2]], ..b });
            }
        }
        out
    }

    /// Robot `r`'s gripper (bottom centre) at time `t`.
    fn gripper(&self, r: usize, t: f64) -> V3 {
        let moves = &self.moves[r];
        let k = moves.partition_point(|m| m.t0 <= t);
        let Some(m) = k.checked_sub(1).map(|k| moves[k]) else {
            return moves.first().map(|m| m.from).unwrap_or(self.shoulders[r]);
        };
        let u = if m.t1 > m.t0 { ((t - m.t0) / (m.t1 - m.t0)).clamp(0.0, 1.0) } else { 1.0 };
        let s = u * u * (3.0 - 2.0 * u);
        add(m.from, [(m.to[0] - m.from[0]) * s, (m.to[1] - m.from[1]) * s, (m.to[2] - m.from[2]) * s])
    }
}

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// A link of the arm: a bar from `a` to `b`.
fn link(a: V3, b: V3) -> Box3 {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
    let z = [d[0] / len, d[1] / len, d[2] / len];
    let x = if z[2].abs() < 0.9 {
        let n = (z[1] * z[1] + z[0] * z[0]).sqrt();
        [-z[1] / n, z[0] / n, 0.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let y = [z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]];
    Box3 {
        center: [a[0] + d[0] / 2.0, a[1] + d[1] / 2.0, a[2] + d[2] / 2.0],
        axes: [x, y, z],
        half: [0.01, 0.01, len / 2.0],
        color: LINK,
    }
}

/// A step's brick seated at its target (`height × width` studs from its label; 2×2 if the label
/// does not say).
fn brick_box(step: &PlanStep) -> Box3 {
    let (h, w) = step
        .brick_label
        .split_once('x')
        .and_then(|(a, b)| Some((a.parse::<i64>().ok()?, b.parse::<i64>().ok()?)))
        .unwrap_or((2, 2));
    let t = &step.target;
    let (dx, dy) = if t.ori == 1 { (w, h) } else { (h, w) };
    let p = STUD_PITCH;
    let z0 = (t.z - 1) as f64 * BRICK_HEIGHT;
    let color = PALETTE[step.brick_type as usize % PALETTE.len()];
    // a hair smaller than the studs it covers, so neighbours show their edges
    Box3::axis_aligned(
        [t.x as f64 * p + 0.0003, t.y as f64 * p + 0.0003, z0],
        [(t.x + dx) as f64 * p - 0.0003, (t.y + dy) as f64 * p - 0.0003, z0 + BRICK_HEIGHT - 0.0002],
        color,
    )
}

/// The centre of the box around the design's bricks, and the radius of the sphere around it.
fn structure_bounds<'s>(steps: impl Iterator<Item = &'s PlanStep>) -> (V3, f64) {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for s in steps {
        let b = brick_box(s);
        for i in 0..3 {
            lo[i] = lo[i].min(b.center[i] - b.half[i]);
            hi[i] = hi[i].max(b.center[i] + b.half[i]);
        }
    }
    if lo[0] > hi[0] {
        let mid = f64::from(PLATE_STUDS as u32) * STUD_PITCH / 2.0;
        return ([mid, mid, 0.0], 0.05);
    }
    let d = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let radius = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / 2.0;
    ([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0], radius)
}

/// The nearest a fixed camera comes to the structure when it fits the distance itself (m).
const MIN_DISTANCE_M: f64 = 0.12;

/// A fixed camera looking at the structure's centre from its distance (by default: the sphere
/// around the structure, with room for the grippers, fills the narrower field of view), azimuth
/// and elevation.
fn fixed_camera(m: &CameraModel, centre: V3, radius: f64) -> Camera {
    let (az, el) = (m.azimuth_deg.to_radians(), m.elevation_deg.to_radians());
    let narrow = (m.hfov_deg.to_radians() / 2.0).tan() * f64::from(m.width.min(m.height)) / f64::from(m.width);
    let fit = (radius + 0.03) / narrow.atan().sin();
    let distance = m.distance_m.unwrap_or(fit.max(MIN_DISTANCE_M));
    let eye = [
        centre[0] + distance * el.cos() * az.cos(),
        centre[1] + distance * el.cos() * az.sin(),
        centre[2] + distance * el.sin(),
    ];
    Camera::looking_at(eye, centre, m.width, m.height, m.hfov_deg)
}

/// Each robot's gripper moves (to each attempt's Cartesian goal, over the same share of the
/// attempt as its joints), and the robots' shoulders (where their links start).
fn gripper_moves(ctx: &Ctx<'_>, o: &Outcomes, logged_end: &dyn Fn(&Attempt) -> f64) -> (Vec<Vec<Move>>, Vec<V3>) {
    let plan = ctx.plan;
    let side = f64::from(PLATE_STUDS as u32) * STUD_PITCH;
    let offset = plate_offset(ctx);
    let n = ctx.robots.len();
    // robot 0 on the plate's -x side, the others on its +x side
    let shoulders: Vec<V3> =
        (0..n).map(|r| if r == 0 { [-0.25, side / 2.0, 0.45] } else { [side + 0.25, side / 2.0, 0.45] }).collect();
    let rest: Vec<V3> =
        (0..n).map(|r| if r == 0 { [-0.08, side / 2.0, 0.2] } else { [side + 0.08, side / 2.0, 0.2] }).collect();
    let mut order: Vec<usize> = (0..o.attempts.len()).collect();
    order.sort_by(|&a, &b| o.attempts[a].start_s.total_cmp(&o.attempts[b].start_s));
    let mut moves: Vec<Vec<Move>> = vec![vec![]; n];
    let mut at = rest.clone();
    for k in order {
        let a = &o.attempts[k];
        let act = &plan.actions[a.action];
        let r = ctx.robot_index(&act.robot);
        let goal = match (act.goal.as_str(), act.goal_xyz) {
            ("home", _) => Some(rest[r]),
            (_, Some(x)) => Some([x[0] - offset[0], x[1] - offset[1], x[2] - offset[2]]),
            _ => None,
        };
        let Some(to) = goal else { continue };
        let reaches = a.outcome == Outcome::Success || a.detected != Some(true);
        let span = if super::is_contact(&act.skill) { 0.4 } else { 1.0 };
        let t1 = a.start_s + span * (logged_end(a) - a.start_s);
        let to = if reaches { to } else { at[r] };
        moves[r].push(Move { t0: a.start_s, t1, from: at[r], to });
        at[r] = to;
    }
    (moves, shoulders)
}

/// The translation from the plan's world frame to the plate frame: the mean difference between
/// each place goal and the top centre of its brick (zero when the plan has no Cartesian place
/// goals).
fn plate_offset(ctx: &Ctx<'_>) -> V3 {
    let plan = ctx.plan;
    let mut sum = [0.0; 3];
    let mut n = 0.0;
    for a in plan.actions.iter().filter(|a| a.skill.starts_with("Place")) {
        let (Some(x), Some(step)) = (a.goal_xyz, plan.steps.iter().find(|s| s.step_index == a.step_index)) else {
            continue;
        };
        let b = brick_box(step);
        let top = [b.center[0], b.center[1], b.center[2] + b.half[2]];
        for i in 0..3 {
            sum[i] += x[i] - top[i];
        }
        n += 1.0;
    }
    if n == 0.0 {
        return [0.0; 3];
    }
    sum.map(|v| v / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_points_from_its_start_to_its_end() {
        let l = link([0.0, 0.0, 0.0], [0.0, 0.3, 0.4]);
        assert!((l.half[2] - 0.25).abs() < 1e-12);
        assert!((l.axes[2][1] - 0.6).abs() < 1e-12 && (l.axes[2][2] - 0.8).abs() < 1e-12);
    }
}
