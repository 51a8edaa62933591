//! The outcome pass: every action's attempts in plan order, what happened and who noticed.
//!
//! The random draws of a run come in one fixed order (duration, structure alarm, failure, the
//! skill's own check, the perception check, false alarm, failure mode, drift), so the same seed
//! gives the same run.

use super::{calibration_offsets, check_all, lognormal, normal, Advisor, Attempt, Ctx, State, TransitQuery};
use crate::world::FailureInputs;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use schema::condition::Condition;
use schema::graph::Skill;
use schema::log::{reason, Outcome};
use schema::plan::{PlanAction, PlanStep, STRUCTURE_CHECK};
use schema::recorder::RunEnd;
use schema::vocab::skill;
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::ops::ControlFlow;

/// What the outcome pass found: the attempts (not yet placed in time) and each step's result.
pub(super) struct Outcomes {
    /// Every attempt, in execution order.
    pub attempts: Vec<Attempt>,
    /// Whether each step that ran ended placed (steps after an abort are missing).
    pub step_ok: BTreeMap<u32, bool>,
    /// The brick each step that ran used (its spare after a reallocation).
    pub step_brick: HashMap<u32, String>,
    /// Why the run ended early, if it did.
    pub ended: Option<String>,
    /// AnomalyCheck alarms that repaired a defect.
    pub repairs: u32,
    /// AnomalyCheck alarms over an intact structure.
    pub false_alarms: u32,
    /// What changed in the cell's geometry, by the attempt at whose end it happened (the cameras
    /// draw it).
    pub scene: Vec<(usize, SceneEvent)>,
}

/// A change in what the cameras see.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum SceneEvent {
    /// A robot (by index) holds the brick of a step.
    Grab { robot: usize, step: u32 },
    /// A robot's gripper is empty.
    Release { robot: usize },
    /// A step's brick sits on the structure, with its defect if it has one.
    Placed { step: u32, defect: Option<Defect> },
    /// An intervention re-seated these steps' bricks.
    Repaired { steps: Vec<u32> },
    /// The structure collapsed.
    Collapsed,
}

/// How a defective brick sits.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Defect {
    /// The failure mode that left it (or `defect` when an earlier attempt of the step did).
    pub mode: String,
    /// The arm's uncorrected calibration offset when it placed the brick (mm).
    pub offset_mm: [f64; 2],
}

impl Outcomes {
    /// The run's end record: outcome, bricks placed and why it ended.
    pub fn run_end(&self, steps: usize) -> RunEnd {
        let survival_length = self.step_ok.values().filter(|v| **v).count() as u32;
        let all_ok = self.ended.is_none() && self.step_ok.len() == steps && self.step_ok.values().all(|v| *v);
        let reason = self.ended.clone().unwrap_or_else(|| {
            if all_ok {
                reason::COMPLETED.into()
            } else {
                reason::COMPLETED_WITH_DEFECTS.into()
            }
        });
        let outcome = if all_ok { Outcome::Success } else { Outcome::Failure };
        RunEnd { outcome, survival_length, steps_total: steps as u32, reason }
    }
}

/// Runs the outcome pass of `ctx`'s plan, asking `advisor` for transit algorithms and corrections.
pub(super) fn run(ctx: &Ctx<'_>, advisor: &mut dyn Advisor) -> Outcomes {
    let transit_options: Vec<String> =
        ctx.graph.skill(skill::TRANSIT).map(|s| s.policies.iter().map(|p| p.id.clone()).collect()).unwrap_or_default();
    let mut pass = Pass {
        ctx,
        advisor,
        rng: ctx.stream(0),
        meas_rng: ctx.stream(0x0ff5_e7ed),
        offsets: calibration_offsets(ctx.world, &ctx.robots, ctx.spec.run_index),
        clock: 0.0,
        transit_options,
        state: State::default(),
        uses_this_run: HashMap::new(),
        defect_steps: BTreeSet::new(),
        spent: HashSet::new(),
        out: Outcomes {
            attempts: vec![],
            step_ok: BTreeMap::new(),
            step_brick: HashMap::new(),
            ended: None,
            repairs: 0,
            false_alarms: 0,
            scene: vec![],
        },
    };
    for step in &ctx.plan.steps {
        if pass.step(step).is_break() {
            break;
        }
    }
    pass.out
}

/// The outcome pass's state while it walks the plan.
struct Pass<'c, 'a> {
    ctx: &'c Ctx<'a>,
    advisor: &'c mut dyn Advisor,
    /// Durations, failures, detections and drift.
    rng: ChaCha8Rng,
    /// The wrist camera's tool-offset measurements.
    meas_rng: ChaCha8Rng,
    /// Each arm's calibration offset (mm), drifting with the execution clock.
    offsets: Vec<[f64; 2]>,
    /// Execution clock: the sum of executed attempt durations (drift follows it).
    clock: f64,
    transit_options: Vec<String>,
    state: State,
    uses_this_run: HashMap<String, u32>,
    /// Steps holding an undetected defect.
    defect_steps: BTreeSet<u32>,
    /// Spare bricks already reallocated this run (steps share the pool; each brick serves once).
    spent: HashSet<String>,
    out: Outcomes,
}

/// One step in progress.
struct StepRun<'s> {
    step: &'s PlanStep,
    /// The step ends placed (so far).
    ok: bool,
    /// The step's brick: the planned one until a detected pick failure reallocates a spare.
    brick_now: String,
    /// The spare brick's pick goal, after a reallocation.
    pick_joints: Option<Vec<f64>>,
}

/// One action of a step, with what its attempts share.
struct ActionRun<'s> {
    act: &'s PlanAction,
    /// A perception check right after this action verifies it.
    check: Option<&'s PlanAction>,
    /// A structure check closes the step after this action.
    closed: bool,
    skill: Option<&'s Skill>,
    ri: usize,
    me: String,
    peer: String,
    cluttered: bool,
}

impl ActionRun<'_> {
    /// `c` grounded for this action: `robot`/`peer`, `brick` and `step` replaced.
    fn bind(&self, c: &Condition, brick: &str, step: u32) -> Condition {
        let mut c = c.rename_robots(&|v| if v == "peer" { self.peer.clone() } else { self.me.clone() });
        for a in c.args.iter_mut() {
            if a == "brick" {
                *a = brick.to_string();
            } else if a == "step" {
                *a = step.to_string();
            }
        }
        c
    }

    /// The transit query of this action.
    fn query<'q>(&'q self, options: &'q [String], layer: i64) -> TransitQuery<'q> {
        TransitQuery {
            robot: &self.me,
            cluttered: self.cluttered,
            near_structure: self.act.near_structure,
            layer,
            options,
        }
    }
}

/// Whether an attempt failed and who noticed.
struct Verdict {
    failed: bool,
    /// `None` for inserted checks and successes; else whether anything noticed the failure.
    detected: Option<bool>,
    /// The perception check raised an alarm on a success.
    false_alarm: bool,
    /// The check whose last-attempt alarm was deferred to the step's structure check.
    deferred: Option<String>,
    mode: Option<String>,
}

impl<'c, 'a> Pass<'c, 'a> {
    /// One step: its actions in order; `Break` when the run ends (abort or collapse).
    fn step(&mut self, step: &PlanStep) -> ControlFlow<()> {
        let mut sr = StepRun { step, ok: true, brick_now: step.brick.clone(), pick_joints: None };
        for i in 0..step.actions.len() {
            self.action(&mut sr, i)?;
        }
        self.out.step_brick.insert(step.step_index, sr.brick_now);
        self.out.step_ok.insert(step.step_index, sr.ok);
        if self.state.defects > 0 && self.rng.random::<f64>() < self.ctx.world.failure.collapse_per_step_after_defect {
            self.out.ended = Some(reason::COLLAPSE.into());
            if let Some(last) = self.out.attempts.len().checked_sub(1) {
                self.out.scene.push((last, SceneEvent::Collapsed));
            }
            return ControlFlow::Break(());
        }
        ControlFlow::Continue(())
    }

    /// The attempts of the step's `i`-th action until one goes ahead; `Break` when retries run out.
    fn action(&mut self, sr: &mut StepRun<'_>, i: usize) -> ControlFlow<()> {
        let plan = self.ctx.plan;
        let step = sr.step;
        let act: &PlanAction = &plan.actions[step.actions[i]];
        let me = act.robot.clone();
        let peer = step.robots.iter().find(|x| **x != me).cloned().unwrap_or_else(|| me.clone());
        let prev_goal = if i > 0 { plan.actions[step.actions[i - 1]].goal.as_str() } else { "" };
        let near = |g: &str| g.starts_with("place") || g.starts_with("support");
        let a = ActionRun {
            act,
            check: step
                .actions
                .get(i + 1)
                .map(|&n| &plan.actions[n])
                .filter(|n| n.inserted && n.skill != STRUCTURE_CHECK),
            closed: step.actions[i + 1..].iter().any(|&n| plan.actions[n].skill == STRUCTURE_CHECK),
            skill: self.ctx.graph.skill(&act.skill),
            ri: self.ctx.robot_index(&act.robot),
            me,
            peer,
            cluttered: step.target.z >= 3 && (near(&act.goal) || near(prev_goal)),
        };
        let mut attempt = 0u32;
        loop {
            let v = self.attempt(sr, &a, attempt);
            if v.deferred.is_none() && ((v.failed && v.detected == Some(true)) || v.false_alarm) {
                if attempt >= self.ctx.world.max_retries {
                    self.out.ended = Some(reason::ABORTED_AFTER_RETRIES.into());
                    return ControlFlow::Break(());
                }
                if act.skill == skill::PICK && v.failed {
                    self.reallocate(sr);
                }
                attempt += 1;
                continue;
            }
            return ControlFlow::Continue(());
        }
    }

    /// A pick that failed (and was noticed) goes to the step's spare brick, if any is left.
    fn reallocate(&mut self, sr: &mut StepRun<'_>) {
        if let Some(spare) = sr.step.alternates.iter().find(|s| self.spent.insert(s.brick.clone())) {
            sr.brick_now = spare.brick.clone();
            sr.pick_joints = Some(spare.pick_joints.clone());
            self.out.attempts.last_mut().expect("just pushed").reallocated_to = Some(spare.brick.clone());
        }
    }

    /// One attempt of `a`: sampled, applied to the state and pushed to the attempts.
    fn attempt(&mut self, sr: &mut StepRun<'_>, a: &ActionRun<'_>, attempt: u32) -> Verdict {
        let (act, step) = (a.act, sr.step);
        let brick = act.brick.as_ref().map(|_| sr.brick_now.clone());
        let brick_now = sr.brick_now.clone();
        let bind = |c: &Condition| a.bind(c, &brick_now, step.step_index);
        let pre = a.skill.map(|s| check_all(&s.pre, &bind, &self.state)).unwrap_or_default();
        let wear = &self.ctx.wear;
        let uses = brick
            .as_ref()
            .map(|b| wear.get(b).map(|w| w.uses).unwrap_or(0) + self.uses_this_run.get(b).copied().unwrap_or(0))
            .unwrap_or(0);
        let off = self.offsets[a.ri];
        let corr =
            if act.skill.starts_with("Place") { self.advisor.correction_mm(&a.me, self.clock) } else { [0.0, 0.0] };
        let res = [off[0] - corr[0], off[1] - corr[1]];
        let off_mm = (res[0] * res[0] + res[1] * res[1]).sqrt();
        let policy = self.policy(a, step.target.z);
        let nominal = if act.nominal_duration_s > 0.0 { act.nominal_duration_s } else { act.expected_duration_s };
        let mut dur = self.duration(act, &policy, a.cluttered, nominal);
        let alarm = self.structure_alarm(sr, act);
        if alarm.is_some() {
            dur += self.ctx.world.detection.repair_s;
        }
        let inputs = FailureInputs {
            skill: &act.skill,
            policy: &policy,
            cluttered: a.cluttered,
            brick_uses: uses,
            offset_mm: off_mm,
            layer: step.target.z,
            supported: step.support.is_some(),
        };
        let v = self.verdict(a, &inputs, attempt);
        let dur = self.advance(dur);
        if act.skill == skill::TRANSIT {
            let q = a.query(&self.transit_options, step.target.z);
            self.advisor.observe_transit(&q, &policy, !v.failed, dur / nominal.max(1e-9));
        }
        let measured = (act.skill == skill::PICK).then(|| {
            let sd = self.ctx.world.signals.tool_offset_noise_mm;
            let m = [off[0] + normal(&mut self.meas_rng, sd), off[1] + normal(&mut self.meas_rng, sd)];
            self.advisor.observe_offset(&a.me, self.clock, m);
            m
        });
        self.apply(sr, a, &v, brick.as_deref());
        self.scene_events(sr, a, &v, res);
        // on the simulated state: a detected failure changed nothing, an undetected one went
        // ahead with a defect (the outcome says which)
        let post = a.skill.map(|s| check_all(&s.post, &bind, &self.state)).unwrap_or_default();
        let flagged = act.inserted
            && act.skill != STRUCTURE_CHECK
            && self.out.attempts.last().is_some_and(|p| p.deferred.is_some());
        self.out.attempts.push(Attempt {
            action: act.id,
            attempt,
            duration_s: dur,
            outcome: if v.failed { Outcome::Failure } else { Outcome::Success },
            failure_mode: v.mode.clone(),
            detected: v.detected,
            pre,
            post,
            offset_mm: off,
            correction_mm: corr,
            measured_mm: measured,
            policy,
            verified: a.check.is_some(),
            brick_uses: uses,
            cluttered: a.cluttered,
            alarm,
            brick,
            goal_joints: if act.skill == skill::PICK { sr.pick_joints.clone() } else { None },
            reallocated_to: None,
            flagged,
            deferred: v.deferred.clone(),
            start_s: 0.0,
        });
        v
    }

    /// The transit algorithm the advisor picks (one of the graph's), else the plan's policy.
    fn policy(&mut self, a: &ActionRun<'_>, layer: i64) -> String {
        if a.act.skill != skill::TRANSIT {
            return a.act.policy.clone();
        }
        let q = a.query(&self.transit_options, layer);
        self.advisor
            .transit_policy(&q)
            .filter(|p| self.transit_options.contains(p))
            .unwrap_or_else(|| a.act.policy.clone())
    }

    /// The attempt's duration before any pause: per motion planner for transits, lognormal
    /// around the nominal for contact skills.
    fn duration(&mut self, act: &PlanAction, policy: &str, cluttered: bool, nominal: f64) -> f64 {
        let cv = match act.skill.as_str() {
            skill::PICK | skill::PLACE_DOWN | skill::PLACE_UP => Some((1.0, 0.08)),
            skill::SUPPORT_TOP | skill::SUPPORT_BOTTOM => Some((1.0, 0.05)),
            skill::HANDOVER => Some((1.0, 0.1)),
            _ => None,
        };
        match act.skill.as_str() {
            skill::TRANSIT => {
                let mc = self.ctx.world.motion(policy, cluttered);
                nominal * lognormal(&mut self.rng, mc.duration_factor, mc.cv)
            }
            _ => match cv {
                Some((m, c)) => nominal * lognormal(&mut self.rng, m, c),
                None => nominal,
            },
        }
    }

    /// A structure check finds the defects the structure holds (or raises a false alarm); either
    /// way execution pauses for the intervention. Returns the steps it repaired, if it alarmed.
    fn structure_alarm(&mut self, sr: &mut StepRun<'_>, act: &PlanAction) -> Option<Vec<u32>> {
        if act.skill != STRUCTURE_CHECK {
            return None;
        }
        let d = &self.ctx.world.detection;
        let intact = self.state.defects == 0;
        let alarm = if !intact {
            (self.rng.random::<f64>() < d.structure_tpr).then(|| std::mem::take(&mut self.defect_steps))
        } else {
            (self.rng.random::<f64>() < d.structure_fpr).then(BTreeSet::new)
        };
        let fixed: Vec<u32> = alarm?.into_iter().collect();
        self.out.false_alarms += intact as u32;
        if !fixed.is_empty() {
            self.out.scene.push((self.out.attempts.len(), SceneEvent::Repaired { steps: fixed.clone() }));
            self.out.repairs += 1;
            self.state.defects = 0;
            for s in &fixed {
                if *s == sr.step.step_index {
                    sr.ok = true;
                } else {
                    self.out.step_ok.insert(*s, true);
                }
            }
        }
        Some(fixed)
    }

    /// Whether the attempt fails, who notices, and whether a last-attempt alarm is deferred.
    fn verdict(&mut self, a: &ActionRun<'_>, inputs: &FailureInputs<'_>, attempt: u32) -> Verdict {
        let (act, d) = (a.act, &self.ctx.world.detection);
        let modes = self.ctx.world.failure_modes(inputs);
        let p: f64 = modes.iter().map(|m| m.1).sum();
        let failed = self.rng.random::<f64>() < p.clamp(0.0, 0.95);
        let mut own_noticed = false;
        let detected = if act.inserted {
            None
        } else if failed {
            // the skill's own force check first; an inserted perception check comes on top
            own_noticed = match act.skill.as_str() {
                skill::TRANSIT => true,
                skill::PICK => self.rng.random::<f64>() < d.pick_force_check,
                skill::HANDOVER => self.rng.random::<f64>() < d.handover_force_check,
                _ => false,
            };
            Some(own_noticed || (a.check.is_some() && self.rng.random::<f64>() < d.perception_tpr))
        } else {
            None
        };
        let false_alarm = !failed && a.check.is_some() && !act.inserted && self.rng.random::<f64>() < d.perception_fpr;
        // the last attempt: a deferring check's alarm (the skill noticed nothing) does not abort
        // the run when a structure check closes the step; the attempt goes ahead, a failure as a
        // defect for that check to find
        let deferred = a
            .check
            .filter(|c| {
                attempt >= self.ctx.world.max_retries
                    && !own_noticed
                    && a.closed
                    && schema::plan::defers_to_structure_check(&c.skill)
                    && (false_alarm || detected == Some(true))
            })
            .map(|c| c.skill.clone());
        let mode = failed.then(|| {
            let mut x = self.rng.random::<f64>() * p.max(1e-12);
            modes
                .iter()
                .find(|m| {
                    x -= m.1;
                    x <= 0.0
                })
                .or(modes.last())
                .map(|m| m.0.to_string())
                .unwrap_or_else(|| "failed".into())
        });
        Verdict { failed, detected, false_alarm, deferred, mode }
    }

    /// Drift over an attempt of `dur` seconds, then the clock moves on; returns the duration
    /// (at least 50 ms).
    fn advance(&mut self, dur: f64) -> f64 {
        let drift = self.ctx.world.calibration.drift_mm_per_sqrt_s;
        for o in self.offsets.iter_mut() {
            o[0] += normal(&mut self.rng, drift * dur.sqrt());
            o[1] += normal(&mut self.rng, drift * dur.sqrt());
        }
        let dur = dur.max(0.05);
        self.clock += dur;
        dur
    }

    /// What the attempt about to be pushed changed in the geometry: the post-conditions it made
    /// true about grippers and placed bricks (a noticed failure changed nothing).
    fn scene_events(&mut self, sr: &StepRun<'_>, a: &ActionRun<'_>, v: &Verdict, offset_mm: [f64; 2]) {
        let undetected = v.failed && (v.detected == Some(false) || v.deferred.is_some());
        let Some(skill) = a.skill.filter(|_| !v.failed || undetected) else { return };
        let k = self.out.attempts.len();
        let robot = |name: &str| self.ctx.robots.iter().position(|r| r == name);
        for c in &skill.post {
            let b = a.bind(c, &sr.brick_now, sr.step.step_index);
            let arg = |i: usize| b.args.get(i).map(String::as_str).unwrap_or("");
            let ev = match (b.predicate.as_str(), b.negated) {
                ("holding", false) => robot(arg(0)).map(|r| SceneEvent::Grab { robot: r, step: sr.step.step_index }),
                ("holding", true) | ("gripper_empty", false) => robot(arg(0)).map(|r| SceneEvent::Release { robot: r }),
                ("placed", false) => Some(SceneEvent::Placed {
                    step: sr.step.step_index,
                    defect: (!sr.ok)
                        .then(|| Defect { mode: v.mode.clone().unwrap_or_else(|| "defect".into()), offset_mm }),
                }),
                _ => None,
            };
            self.out.scene.extend(ev.map(|e| (k, e)));
        }
    }

    /// A success, or a failure nobody noticed, takes effect on the state; the latter as a defect.
    fn apply(&mut self, sr: &mut StepRun<'_>, a: &ActionRun<'_>, v: &Verdict, brick: Option<&str>) {
        let undetected = v.failed && (v.detected == Some(false) || v.deferred.is_some());
        if !v.failed || undetected {
            if let Some(s) = a.skill {
                for c in &s.post {
                    self.state.apply(&a.bind(c, &sr.brick_now, sr.step.step_index), &a.act.goal);
                }
            }
            if a.act.skill == skill::PICK {
                if let Some(b) = brick {
                    *self.uses_this_run.entry(b.to_string()).or_default() += 1;
                }
            }
        }
        if undetected {
            self.state.defects += 1;
            self.defect_steps.insert(sr.step.step_index);
            sr.ok = false;
        }
    }
}
