//! The emission pass: the scheduled run written through the recorder, events and signals in
//! time order.

use super::camera::Cameras;
use super::outcome::Outcomes;
use super::{gravity_effort, is_contact, joint_names, normal, Attempt, Ctx, SimError};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use schema::log::context as key;
use schema::log::{
    self, CameraCalibration, CompressedImage, ConditionResult, FrameTransform, InvocationInfo, InvocationKind,
    JointCommand, JointState, JointStates, LogLevel, Outcome, Perception, Quaternion, Timestamp, Vector3, Wrench,
};
use schema::plan::{Plan, PlanStep, STRUCTURE_CHECK};
use schema::recorder::{Recorder, RecorderError, RecorderOptions, RunAttachments, RunEnd, RunInfo};
use schema::vocab::skill;
use serde_json::{json, Map};
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

/// What the emission needs besides the context and the outcomes.
pub(super) struct EmitOptions<'o> {
    /// The run's id.
    pub run_id: &'o str,
    /// The scheduled run's makespan (s).
    pub makespan_s: f64,
    /// The advisor's name and version (empty: none), logged in the run tags.
    pub advisor: String,
    /// The run's end record.
    pub end: &'o RunEnd,
}

/// One log event: (time ns, priority at equal times, tie-break index, what).
type Event = (u64, u8, usize, Ev);

/// What happens at an event's time.
#[derive(Clone, Copy)]
enum Ev {
    MetaStart(usize),
    Start(usize),
    End(usize),
    MetaEnd(usize),
    Sample(usize),
    /// Camera index, run time (s).
    Frame(usize, f64),
}

/// Writes the run to `w`; returns the number of messages written.
pub(super) fn emit<W: Write + Seek>(
    ctx: &Ctx<'_>,
    o: &Outcomes,
    w: W,
    opts: &EmitOptions<'_>,
) -> Result<u64, SimError> {
    let mut e = Emitter::begin(ctx, o, w, opts)?;
    for (t, _, _, ev) in e.events(opts.makespan_s) {
        match ev {
            Ev::MetaStart(si) => e.meta_start(t, si)?,
            Ev::MetaEnd(si) => e.meta_end(t, si)?,
            Ev::Start(k) => e.start(t, k)?,
            Ev::End(k) => e.end(t, k)?,
            Ev::Sample(i) => e.sample(t, i)?,
            Ev::Frame(c, s) => e.frame(t, c, s)?,
        }
    }
    e.rec.end_run(e.ns(opts.makespan_s), opts.end)?;
    Ok(e.messages + 1)
}

/// The emission's state: the recorder, the ids it gave, and the signal lanes.
struct Emitter<'c, 'a, W: Write + Seek> {
    ctx: &'c Ctx<'a>,
    o: &'c Outcomes,
    rec: Recorder<W>,
    messages: u64,
    t0: u64,
    step_of: HashMap<u32, usize>,
    inv_id: HashMap<usize, u64>,
    meta_id: HashMap<usize, u64>,
    /// Each robot's attempts by start time.
    lanes: Vec<Vec<usize>>,
    /// Each robot's position in its lane at the last sample.
    lane_pos: Vec<usize>,
    /// Each attempt's start configuration: the robot's previous goal.
    q_from: Vec<Vec<f64>>,
    homes: Vec<Vec<f64>>,
    sig_rng: ChaCha8Rng,
    cameras: Cameras<'c>,
    /// Meta invocations open now, oldest first.
    open_meta: Vec<u64>,
    /// Each robot's open atomic invocation.
    active: Vec<Option<u64>>,
}

/// The joint goal of an attempt (a spare brick's pick differs from the plan's).
fn goal_of<'p>(plan: &'p Plan, a: &'p Attempt) -> &'p Vec<f64> {
    a.goal_joints.as_ref().unwrap_or(&plan.actions[a.action].goal_joints)
}

impl<'c, 'a, W: Write + Seek> Emitter<'c, 'a, W> {
    /// Opens the recorder and writes the run's start with its attachments.
    fn begin(ctx: &'c Ctx<'a>, o: &'c Outcomes, w: W, opts: &EmitOptions<'_>) -> Result<Self, SimError> {
        let (spec, plan, world) = (ctx.spec, ctx.plan, ctx.world);
        let t0 = world.run_start_ns(u64::from(spec.run_index));
        let mut rec = Recorder::new(w, RecorderOptions::default())?;
        let mut tags = BTreeMap::new();
        tags.insert("source".to_string(), "simulated".to_string());
        tags.insert("mode".to_string(), spec.mode.as_str().to_string());
        tags.insert("run_index".to_string(), spec.run_index.to_string());
        tags.insert("cost_model".to_string(), plan.cost_model.clone());
        if !opts.advisor.is_empty() {
            tags.insert("advisor".to_string(), opts.advisor.clone());
        }
        let info = RunInfo {
            run_id: opts.run_id.to_string(),
            design: ctx.design.name.clone(),
            skill_graph_hash: ctx.graph.content_hash(),
            plan_id: plan.plan_id.clone(),
            seed: spec.seed,
            start_time_ns: t0,
            robots: ctx.robots.clone(),
            evaluator_version: if plan.cost_model.starts_with("evaluators/") {
                plan.cost_model.clone()
            } else {
                String::new()
            },
            tags,
        };
        let to_json = |v: serde_json::Result<serde_json::Value>| v.map_err(RecorderError::Json);
        let att = RunAttachments {
            skill_graph: Some(to_json(serde_json::to_value(ctx.graph))?),
            task: Some(to_json(serde_json::to_value(ctx.design))?),
            plan: Some(to_json(serde_json::to_value(plan))?),
            extra: vec![(log::ATTACH_WORLD.to_string(), to_json(serde_json::to_value(world))?)],
        };
        rec.begin_run(&info, &att)?;
        let (lanes, q_from, homes) = lanes(ctx, &o.attempts);
        let repair_s = world.detection.repair_s;
        let logged_end = |a: &Attempt| a.start_s + a.duration_s - if a.alarm.is_some() { repair_s } else { 0.0 };
        let cameras = Cameras::new(ctx, o, &logged_end);
        write_calibrations(&mut rec, &cameras, t0)?;
        Ok(Self {
            ctx,
            o,
            rec,
            messages: 1,
            t0,
            step_of: plan.steps.iter().enumerate().map(|(i, s)| (s.step_index, i)).collect(),
            inv_id: HashMap::new(),
            meta_id: HashMap::new(),
            lane_pos: vec![0; lanes.len()],
            lanes,
            q_from,
            homes,
            sig_rng: ctx.stream(0x5167_a15e),
            cameras,
            open_meta: vec![],
            active: vec![None; ctx.robots.len()],
        })
    }

    /// Run time `s` (seconds since the run's start) as log time (ns).
    fn ns(&self, s: f64) -> u64 {
        self.t0 + (s * 1e9).round() as u64
    }

    /// When the attempt's invocation ends in the log. An alarm's intervention is not part of the
    /// check: the check ends when it raises the alarm, and the cell's pause shows as a gap (and a
    /// warning line) before what follows.
    fn logged_end(&self, a: &Attempt) -> f64 {
        a.start_s + a.duration_s - if a.alarm.is_some() { self.ctx.world.detection.repair_s } else { 0.0 }
    }

    /// The step's brick: its spare after a reallocation.
    fn brick_of(&self, s: &PlanStep) -> String {
        self.o.step_brick.get(&s.step_index).cloned().unwrap_or_else(|| s.brick.clone())
    }

    /// Every event of the run in time order: meta skills, attempts and signal samples.
    fn events(&self, makespan_s: f64) -> Vec<Event> {
        let plan = self.ctx.plan;
        let mut meta_span: BTreeMap<usize, (f64, f64)> = BTreeMap::new();
        for a in &self.o.attempts {
            let si = self.step_of[&plan.actions[a.action].step_index];
            let e = meta_span.entry(si).or_insert((f64::INFINITY, 0.0));
            e.0 = e.0.min(a.start_s);
            e.1 = e.1.max(self.logged_end(a));
        }
        let mut events: Vec<Event> = vec![];
        for (si, (s, e)) in &meta_span {
            events.push((self.ns(*s), 2, *si, Ev::MetaStart(*si)));
            events.push((self.ns(*e), 1, *si, Ev::MetaEnd(*si)));
        }
        for (k, a) in self.o.attempts.iter().enumerate() {
            events.push((self.ns(a.start_s), 3, k, Ev::Start(k)));
            events.push((self.ns(self.logged_end(a)), 0, k, Ev::End(k)));
        }
        let rate = self.ctx.world.signal_rate_hz as f64;
        let n_samples = (makespan_s * rate).floor() as usize + 1;
        for i in 0..n_samples {
            events.push((self.ns(i as f64 / rate), 4, i, Ev::Sample(i)));
        }
        for (c, m) in self.cameras.models().enumerate() {
            // every 1/rate s, and one last frame at the end (what a collapse left)
            let n = (makespan_s * m.rate_hz).floor() as usize;
            let times = (0..=n).map(|i| i as f64 / m.rate_hz).filter(|s| *s < makespan_s).chain([makespan_s]);
            for (i, s) in times.enumerate() {
                events.push((self.ns(s), 5, c * 1_000_000_000 + i, Ev::Frame(c, s)));
            }
        }
        events.sort_by_key(|e| (e.0, e.1, e.2));
        events
    }

    /// A step's meta-skill invocation begins.
    fn meta_start(&mut self, t: u64, si: usize) -> Result<(), SimError> {
        let s = &self.ctx.plan.steps[si];
        let mut ctx = Map::new();
        ctx.insert(key::LAYER.into(), json!(s.target.z));
        ctx.insert(key::SUPPORTED.into(), json!(s.support.is_some()));
        ctx.insert(key::BRICK_TYPE.into(), json!(s.brick_type));
        ctx.insert(key::BRICK_LABEL.into(), json!(s.brick_label));
        ctx.insert(key::TARGET.into(), json!([s.target.x, s.target.y, s.target.z]));
        let info = InvocationInfo {
            run_id: String::new(),
            invocation_id: 0,
            parent_id: None,
            step_index: Some(s.step_index),
            kind: InvocationKind::Meta,
            skill: s.meta_skill.clone(),
            verb: "assemble".into(),
            meta_skill: Some(s.meta_skill.clone()),
            robots: s.robots.clone(),
            object: Some("lego_brick".into()),
            brick: Some(self.brick_of(s)),
            policy: None,
            params: Map::new(),
            // the step's outcome is whether it ended placed
            predicted_p_fail: Some(s.p_unplaced.unwrap_or(s.p_fail)),
            context: ctx,
        };
        let id = self.rec.begin_invocation(t, info, vec![])?;
        self.meta_id.insert(si, id);
        self.open_meta.push(id);
        self.messages += 1;
        Ok(())
    }

    /// A step's meta-skill invocation ends: placed, placed with a defect, or aborted.
    fn meta_end(&mut self, t: u64, si: usize) -> Result<(), SimError> {
        let s = &self.ctx.plan.steps[si];
        let ok = self.o.step_ok.get(&s.step_index).copied().unwrap_or(false);
        let aborted = !self.o.step_ok.contains_key(&s.step_index);
        let outcome = if aborted {
            Outcome::Aborted
        } else if ok {
            Outcome::Success
        } else {
            Outcome::Failure
        };
        let mode = (!ok).then(|| if aborted { "aborted".to_string() } else { "defect".to_string() });
        let placed = ConditionResult { name: format!("placed({})", s.step_index), passed: ok, value: None };
        self.rec.end_invocation(t, self.meta_id[&si], outcome, mode, None, vec![placed])?;
        self.open_meta.retain(|m| *m != self.meta_id[&si]);
        let msg = if ok {
            format!("step {} placed ({})", s.step_index, self.brick_of(s))
        } else {
            let what = if aborted { "aborted" } else { "placed with an undetected defect" };
            format!("step {}: {what} ({})", s.step_index, self.brick_of(s))
        };
        self.rec.log(t, if ok { LogLevel::Info } else { LogLevel::Warning }, "executor", &msg)?;
        self.messages += 2;
        Ok(())
    }

    /// An attempt begins: its invocation and the command sent to the arm.
    fn start(&mut self, t: u64, k: usize) -> Result<(), SimError> {
        let (o, plan, graph) = (self.o, self.ctx.plan, self.ctx.graph);
        let a = &o.attempts[k];
        let act = &plan.actions[a.action];
        let si = self.step_of[&act.step_index];
        let params = graph
            .skill(&act.skill)
            .and_then(|s| s.policies.iter().find(|p| p.id == a.policy).or(s.policies.first()))
            .map(|p| p.params.clone())
            .unwrap_or_default();
        let info = InvocationInfo {
            run_id: String::new(),
            invocation_id: 0,
            parent_id: self.meta_id.get(&si).copied(),
            step_index: Some(act.step_index),
            kind: InvocationKind::Atomic,
            skill: act.skill.clone(),
            verb: graph.skill(&act.skill).map(|s| s.verb.clone()).unwrap_or_default(),
            meta_skill: Some(act.meta_skill.clone()),
            robots: vec![act.robot.clone()],
            object: a.brick.as_ref().map(|_| "lego_brick".to_string()),
            brick: a.brick.clone(),
            policy: Some(a.policy.clone()),
            params,
            predicted_p_fail: Some(act.p_fail),
            context: self.attempt_context(a, si),
        };
        let id = self.rec.begin_invocation(t, info, a.pre.clone())?;
        self.inv_id.insert(k, id);
        self.active[self.ctx.robot_index(&act.robot)] = Some(id);
        let goal = goal_of(plan, a);
        let command = JointCommand {
            timestamp: Timestamp::from_ns(t),
            names: joint_names(goal.len()),
            positions: goal.clone(),
            velocities: vec![],
            mode: if is_contact(&act.skill) { "compliant".into() } else { "position".into() },
            invocation_id: Some(id),
        };
        self.rec.command(t, &act.robot, &command)?;
        self.messages += 2;
        Ok(())
    }

    /// The context an attempt's invocation is logged with.
    fn attempt_context(&self, a: &Attempt, si: usize) -> Map<String, serde_json::Value> {
        let act = &self.ctx.plan.actions[a.action];
        let step = &self.ctx.plan.steps[si];
        let mut ctx = Map::new();
        ctx.insert(key::LAYER.into(), json!(step.target.z));
        ctx.insert(key::SUPPORTED.into(), json!(step.support.is_some()));
        ctx.insert(key::BRICK_USES.into(), json!(a.brick_uses));
        if let Some(serial) = a.brick.as_deref().and_then(|b| self.ctx.wear.get(b)).map(|w| w.serial).filter(|s| *s > 0)
        {
            // a new brick in place of a worn one (the cell's inventory knows; logged so the
            // evaluators keep the new brick's wear apart from the old one's)
            ctx.insert(key::BRICK_SERIAL.into(), json!(serial));
        }
        ctx.insert(key::CLUTTERED.into(), json!(a.cluttered));
        ctx.insert(key::ATTEMPT.into(), json!(a.attempt));
        ctx.insert(key::GOAL.into(), json!(act.goal));
        ctx.insert(key::NEAR_STRUCTURE.into(), json!(act.near_structure));
        ctx.insert(key::BRICK_TYPE.into(), json!(step.brick_type));
        ctx.insert(key::BRICK_LABEL.into(), json!(step.brick_label));
        ctx.insert(key::TARGET.into(), json!([step.target.x, step.target.y, step.target.z]));
        ctx.insert(key::NOMINAL_DURATION_S.into(), json!(act.nominal_duration_s));
        ctx.insert(key::INSERTED.into(), json!(act.inserted));
        ctx.insert(key::VERIFIED.into(), json!(a.verified));
        // simulator ground truth (a real cell does not know it; the evaluators never read it)
        ctx.insert(key::CALIBRATION_OFFSET_MM.into(), json!(a.offset_mm));
        ctx.insert(key::CORRECTION_MM.into(), json!(a.correction_mm));
        ctx
    }

    /// An attempt ends: perception readings, the alarm's log line, the invocation's end, and the
    /// warnings of a deferral or a failure.
    fn end(&mut self, t: u64, k: usize) -> Result<(), SimError> {
        let (o, plan) = (self.o, self.ctx.plan);
        let a = &o.attempts[k];
        let act = &plan.actions[a.action];
        let id = self.inv_id[&k];
        if let Some(m) = a.measured_mm {
            let est = Vector3 { x: m[0] / 1000.0, y: m[1] / 1000.0, z: 0.0 };
            let p = Perception {
                timestamp: Timestamp::from_ns(t),
                sensor: "wrist_camera".into(),
                kind: "tool_offset".into(),
                offset: Some(est),
                score: None,
                label: None,
                invocation_id: Some(id),
            };
            self.rec.perception(t, &act.robot, &p)?;
            self.messages += 1;
        }
        self.check_reading(t, k)?;
        if let Some(fixed) = &a.alarm {
            let what = if fixed.is_empty() {
                "false alarm, nothing to repair".to_string()
            } else {
                let list: Vec<String> = fixed.iter().map(u32::to_string).collect();
                format!("re-seated the defective brick(s) of step(s) {}", list.join(", "))
            };
            let msg = format!(
                "AnomalyCheck after step {}: the structure differs from its model; paused {:.0} s for corrective \
                 intervention: {what}",
                act.step_index, self.ctx.world.detection.repair_s
            );
            self.rec.log(t, LogLevel::Warning, &act.robot, &msg)?;
            self.messages += 1;
        }
        self.rec.end_invocation(t, id, a.outcome, a.failure_mode.clone(), a.detected, a.post.clone())?;
        self.messages += 1;
        let r = self.ctx.robot_index(&act.robot);
        if self.active[r] == Some(id) {
            self.active[r] = None;
        }
        if let Some(check) = &a.deferred {
            let msg = format!(
                "{check} flagged the last attempt of {} at step {}: no attempts left, going ahead; the step's \
                 structure check decides",
                act.skill, act.step_index
            );
            self.rec.log(t, LogLevel::Warning, &act.robot, &msg)?;
            self.messages += 1;
        }
        if a.outcome == Outcome::Failure {
            let how = match (a.detected, &a.reallocated_to) {
                (Some(true), _) if a.deferred.is_some() => "detected on the last attempt, going ahead".to_string(),
                (Some(true), Some(spare)) => format!("detected, retrying with the spare brick {spare}"),
                (Some(true), None) => "detected, retrying".to_string(),
                (Some(false), _) => "not detected".to_string(),
                (None, _) => String::new(),
            };
            let msg = format!(
                "{} failed at step {} ({}): {how}",
                act.skill,
                act.step_index,
                a.failure_mode.as_deref().unwrap_or("?")
            );
            self.rec.log(t, LogLevel::Warning, &act.robot, &msg)?;
            self.messages += 1;
        }
        Ok(())
    }

    /// A perception check's score: the third-view camera's structure comparison, or the wrist
    /// classifier's verdict on the attempt it verified. That verdict was "ok": a check that
    /// noticed a failure (or raised a false alarm) sent its action back for another attempt, and
    /// the check is logged once, after the attempt that went ahead (which may still have failed
    /// unnoticed: a miss), unless its alarm came on the last attempt and was deferred to the
    /// structure check (then it flags).
    fn check_reading(&mut self, t: u64, k: usize) -> Result<(), SimError> {
        let (o, plan) = (self.o, self.ctx.plan);
        let a = &o.attempts[k];
        let act = &plan.actions[a.action];
        let reading = if act.skill == STRUCTURE_CHECK {
            Some(("third_view_camera", "structure_anomaly", a.alarm.is_some()))
        } else if act.inserted {
            let kind = match act.skill.as_str() {
                skill::DETECT_PICK => "pick_classifier",
                skill::DETECT_SUPPORT => "support_classifier",
                _ => "place_classifier",
            };
            Some(("wrist_camera", kind, a.flagged))
        } else {
            None
        };
        let Some((sensor, kind, negative)) = reading else { return Ok(()) };
        let score =
            if negative { self.sig_rng.random_range(0.02..0.45) } else { self.sig_rng.random_range(0.55..0.99) };
        let p = Perception {
            timestamp: Timestamp::from_ns(t),
            sensor: sensor.into(),
            kind: kind.into(),
            offset: None,
            score: Some(score),
            label: Some(score >= 0.5),
            invocation_id: Some(self.inv_id[&k]),
        };
        self.rec.perception(t, &act.robot, &p)?;
        self.messages += 1;
        Ok(())
    }

    /// One frame of camera `c` at run time `s`, with the invocation it belongs to: the wrist
    /// camera's arm's, or the newest open step's.
    fn frame(&mut self, t: u64, c: usize, s: f64) -> Result<(), SimError> {
        let png = self.cameras.frame(c, s).to_png().map_err(|e| SimError::Frame(e.to_string()))?;
        let invocation_id = match self.cameras.wrist_robot(c) {
            Some(r) => self.active[r],
            None => self.open_meta.last().copied(),
        };
        let name = self.cameras.models().nth(c).map(|m| m.name.clone()).unwrap_or_default();
        let img = CompressedImage {
            timestamp: Timestamp::from_ns(t),
            frame_id: format!("{name}_optical"),
            data: png,
            format: schema::image::PNG.into(),
            invocation_id,
        };
        self.rec.image(t, &name, &img)?;
        self.messages += 1;
        Ok(())
    }

    /// One signal sample: every robot's joint states and wrench at run time `i / rate`.
    fn sample(&mut self, t: u64, i: usize) -> Result<(), SimError> {
        let ts = i as f64 / self.ctx.world.signal_rate_hz as f64;
        for ri in 0..self.lanes.len() {
            let lane = &self.lanes[ri];
            let attempts = &self.o.attempts;
            while self.lane_pos[ri] + 1 < lane.len() && attempts[lane[self.lane_pos[ri] + 1]].start_s <= ts {
                self.lane_pos[ri] += 1;
            }
            let cur = lane.get(self.lane_pos[ri]).copied().filter(|&k| attempts[k].start_s <= ts);
            let pose = match cur {
                Some(k) => self.pose(k, ts),
                None => Pose {
                    q: self.homes[ri].clone(),
                    qd: vec![0.0; self.homes[ri].len()],
                    active: None,
                    contact_phase: None,
                    failed: false,
                },
            };
            self.signals(t, ri, &pose)?;
        }
        Ok(())
    }

    /// Where attempt `k`'s robot is at run time `ts`: a smooth move from its start configuration
    /// to the goal (transits over the whole attempt, contact skills in its first 40%).
    fn pose(&self, k: usize, ts: f64) -> Pose {
        let a = &self.o.attempts[k];
        let act = &self.ctx.plan.actions[a.action];
        let goal = goal_of(self.ctx.plan, a);
        let from = &self.q_from[k];
        let d = (self.logged_end(a) - a.start_s).max(1e-9);
        let u = ((ts - a.start_s) / d).clamp(0.0, 1.0);
        let in_att = ts < a.start_s + d;
        let span = if is_contact(&act.skill) { 0.4 } else { 1.0 };
        let v = (u / span).min(1.0);
        let blend = v * v * (3.0 - 2.0 * v);
        let dblend = if v < 1.0 && in_att { 6.0 * v * (1.0 - v) / (span * d) } else { 0.0 };
        let reach_goal = a.outcome == Outcome::Success || a.detected != Some(true) || !in_att;
        let q: Vec<f64> = from
            .iter()
            .zip(goal.iter())
            .map(|(x, g)| if reach_goal || u < 0.9 { x + (g - x) * blend } else { *x })
            .collect();
        // a joint at rest reports +0.0, not the -0.0 of a negative distance times 0
        let qd: Vec<f64> = from.iter().zip(goal.iter()).map(|(x, g)| (g - x) * dblend + 0.0).collect();
        let contact = in_att && is_contact(&act.skill) && (0.4..0.9).contains(&u);
        Pose {
            q,
            qd,
            active: in_att.then(|| self.inv_id.get(&k).copied()).flatten(),
            contact_phase: contact.then_some((u - 0.4) / 0.5),
            failed: a.outcome == Outcome::Failure,
        }
    }

    /// A robot's joint states and wrench at one sample, with the world's sensor noise.
    fn signals(&mut self, t: u64, ri: usize, p: &Pose) -> Result<(), SimError> {
        let sg = &self.ctx.world.signals;
        let robot = &self.ctx.robots[ri];
        let joints =
            p.q.iter()
                .zip(&p.qd)
                .enumerate()
                .map(|(j, (pos, vel))| JointState {
                    name: format!("{robot}_joint_{}", j + 1),
                    position: *pos,
                    velocity: *vel,
                    effort: gravity_effort(j, &p.q) + normal(&mut self.sig_rng, sg.effort_noise),
                })
                .collect();
        let js = JointStates { timestamp: Timestamp::from_ns(t), joints, invocation_id: p.active };
        self.rec.joint_states(t, robot, &js)?;
        let (fz, fx) = match p.contact_phase {
            Some(phase) => {
                let peak = if p.failed { sg.failed_contact_peak_n } else { sg.contact_peak_n };
                let shape = (std::f64::consts::PI * phase).sin();
                (-peak * shape, if p.failed { 0.4 * peak * shape } else { 0.0 })
            }
            None => (0.0, 0.0),
        };
        let n = sg.force_noise_n;
        let rng = &mut self.sig_rng;
        let wrench = Wrench {
            timestamp: Timestamp::from_ns(t),
            frame_id: format!("{robot}_fts"),
            force: Vector3 { x: fx + normal(rng, n), y: normal(rng, n), z: fz + normal(rng, n) },
            torque: Vector3 { x: normal(rng, n * 0.02), y: normal(rng, n * 0.02), z: normal(rng, n * 0.02) },
            invocation_id: p.active,
        };
        self.rec.wrench(t, robot, &wrench)?;
        self.messages += 2;
        Ok(())
    }
}

/// Each camera's intrinsics and (for a fixed camera) its pose, at the run's start.
fn write_calibrations<W: Write + Seek>(rec: &mut Recorder<W>, cams: &Cameras<'_>, t0: u64) -> Result<(), SimError> {
    for (i, m) in cams.models().enumerate() {
        let frame_id = format!("{}_optical", m.name);
        let (w, h) = (m.width, m.height);
        let cam = cams
            .fixed_pose(i)
            .unwrap_or_else(|| crate::render::Camera::looking_at([0.0; 3], [0.0, 0.0, -1.0], w, h, m.hfov_deg));
        let k = cam.k();
        let calibration = CameraCalibration {
            timestamp: Timestamp::from_ns(t0),
            frame_id: frame_id.clone(),
            width: w,
            height: h,
            distortion_model: "plumb_bob".into(),
            D: vec![0.0; 5],
            K: k,
            R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            P: [k[0], 0.0, k[2], 0.0, 0.0, k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0],
        };
        let [x, y, z, qw] = cam.quaternion();
        let pose = FrameTransform {
            timestamp: Timestamp::from_ns(t0),
            parent_frame_id: log::PLATE_FRAME.into(),
            child_frame_id: frame_id,
            translation: Vector3 { x: cam.origin[0], y: cam.origin[1], z: cam.origin[2] },
            rotation: Quaternion { x, y, z, w: qw },
        };
        // a wrist camera moves with its arm: its pose is the gripper's, not logged
        if cams.fixed_pose(i).is_some() {
            rec.camera(t0, &m.name, &calibration, &pose)?;
        } else {
            rec.camera_calibration(t0, &m.name, &calibration)?;
        }
    }
    Ok(())
}

/// A robot's state at one signal sample.
struct Pose {
    q: Vec<f64>,
    qd: Vec<f64>,
    /// The invocation active on the robot, if any.
    active: Option<u64>,
    /// How far into the contact phase (0..1), during one.
    contact_phase: Option<f64>,
    failed: bool,
}

/// Each robot's attempts by start time, each attempt's start configuration (the robot's previous
/// goal reached) and the robots' home configurations.
#[allow(clippy::type_complexity)]
fn lanes(ctx: &Ctx<'_>, attempts: &[Attempt]) -> (Vec<Vec<usize>>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let plan = ctx.plan;
    let mut lanes: Vec<Vec<usize>> = vec![vec![]; ctx.robots.len()];
    for (k, a) in attempts.iter().enumerate() {
        lanes[ctx.robot_index(&plan.actions[a.action].robot)].push(k);
    }
    for l in lanes.iter_mut() {
        l.sort_by(|&x, &y| attempts[x].start_s.total_cmp(&attempts[y].start_s));
    }
    let homes: Vec<Vec<f64>> =
        ctx.graph.robots.iter().map(|r| r.home_deg.iter().map(|d| d.to_radians()).collect()).collect();
    let mut q_from: Vec<Vec<f64>> = vec![vec![]; attempts.len()];
    for (ri, lane) in lanes.iter().enumerate() {
        let mut q = homes[ri].clone();
        for &k in lane {
            q_from[k] = q.clone();
            if attempts[k].outcome == Outcome::Success || attempts[k].detected != Some(true) {
                q = goal_of(plan, &attempts[k]).clone();
            }
        }
    }
    (lanes, q_from, homes)
}
