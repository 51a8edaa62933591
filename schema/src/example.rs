//! A scripted example run written through the recorder: the bundled demo's tiny run and the
//! fixture generator of the log-format tests. It follows a design's meta skills step by step
//! with smooth joint-space motions, contact wrenches and perception outputs. It is *scripted*,
//! not simulated: outcomes are chosen by the caller (`fail_at`), no physics or failure model runs.

use crate::design::Design;
use crate::graph::SkillGraph;
use crate::log::{
    ConditionResult, InvocationInfo, InvocationKind, JointCommand, JointState, JointStates, LogLevel, Outcome,
    Perception, Timestamp, Vector3, Wrench,
};
use crate::recorder::{Recorder, RecorderError, RecorderOptions, RunAttachments, RunEnd, RunInfo};
use crate::vocab::{failure, skill};
use serde_json::{json, Map};
use std::io::{Seek, Write};

/// Settings of an example run.
#[derive(Debug, Clone)]
pub struct ExampleOptions {
    /// Seed of the small deterministic noise in signals.
    pub seed: u64,
    /// Signal rate in Hz.
    pub rate_hz: u32,
    /// Run start, ns since the epoch.
    pub start_ns: u64,
    /// 1-based step whose Place fails undetected (ending the run), if any.
    pub fail_at: Option<u32>,
    /// Recorder settings.
    pub recorder: RecorderOptions,
    /// The plan to attach (and whose id to log), if one was made.
    pub plan: Option<(String, serde_json::Value)>,
}

impl Default for ExampleOptions {
    fn default() -> Self {
        ExampleOptions {
            seed: 1,
            rate_hz: 50,
            start_ns: 1_765_000_000_000_000_000,
            fail_at: None,
            recorder: RecorderOptions::default(),
            plan: None,
        }
    }
}

/// What was written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExampleStats {
    /// Atomic invocations ended.
    pub atomic: u64,
    /// Meta invocations ended.
    pub meta: u64,
    /// Messages written.
    pub messages: u64,
    /// Bricks placed.
    pub survival_length: u32,
}

/// SplitMix64: a tiny deterministic generator for signal noise.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn noise(&mut self, scale: f64) -> f64 {
        (self.next() - 0.5) * 2.0 * scale
    }
}

const JOINTS: [&str; 6] = ["s", "l", "u", "r", "b", "t"];

/// Writes an example run of `design` on `graph` to `w`.
///
/// A scripted run written top to bottom, message by message, as a real executor would log it.
#[allow(clippy::too_many_lines)]
pub fn write_example<W: Write + Seek>(
    w: W,
    graph: &SkillGraph,
    design: &Design,
    opts: &ExampleOptions,
) -> Result<ExampleStats, RecorderError> {
    let mut rec = Recorder::new(w, opts.recorder.clone())?;
    let mut rng = Rng(opts.seed);
    let mut stats = ExampleStats::default();
    let robots: Vec<String> = graph.robots.iter().map(|r| r.name.clone()).collect();
    let run_id = format!("example-{}-{}", design.name, opts.seed);
    let info = RunInfo {
        run_id: run_id.clone(),
        design: design.name.clone(),
        skill_graph_hash: graph.content_hash(),
        plan_id: opts.plan.as_ref().map(|p| p.0.clone()).unwrap_or_else(|| format!("scripted-{}", design.name)),
        seed: opts.seed,
        start_time_ns: opts.start_ns,
        robots: robots.clone(),
        evaluator_version: String::new(),
        tags: [("source".to_string(), "scripted example".to_string())].into_iter().collect(),
    };
    let att = RunAttachments {
        skill_graph: Some(serde_json::to_value(graph)?),
        task: Some(serde_json::to_value(design)?),
        plan: opts.plan.as_ref().map(|p| p.1.clone()),
        extra: vec![],
    };
    rec.begin_run(&info, &att)?;
    stats.messages += 1;
    let dt = 1_000_000_000 / opts.rate_hz.max(1) as u64;
    let mut t = opts.start_ns;
    let mut q: Vec<Vec<f64>> =
        graph.robots.iter().map(|r| r.home_deg.iter().map(|d| d.to_radians()).collect()).collect();
    let mut placed = 0u32;
    let mut ended_early = false;
    for step in &design.task.steps {
        let meta_name = step.default_meta_skill();
        let Some(meta) = graph.meta_skill(meta_name) else {
            continue;
        };
        let role_robot = |role: usize| -> usize { (role + (step.index as usize)) % robots.len().max(1) };
        let brick = format!("b{}_{}", step.brick_type, step.brick_seq.unwrap_or(step.index));
        let mut ctx = Map::new();
        ctx.insert(crate::log::context::LAYER.into(), json!(step.z));
        ctx.insert(crate::log::context::SUPPORTED.into(), json!(step.support.is_some()));
        let meta_robots: Vec<String> = (0..meta.roles.len()).map(|r| robots[role_robot(r)].clone()).collect();
        let meta_id = rec.begin_invocation(
            t,
            InvocationInfo {
                run_id: String::new(),
                invocation_id: 0,
                parent_id: None,
                step_index: Some(step.index),
                kind: InvocationKind::Meta,
                skill: meta.name.clone(),
                verb: "assemble".into(),
                meta_skill: Some(meta.name.clone()),
                robots: meta_robots.clone(),
                object: Some("lego_brick".into()),
                brick: Some(brick.clone()),
                policy: None,
                params: Map::new(),
                predicted_p_fail: Some(0.05),
                context: ctx.clone(),
            },
            meta.pre.iter().map(|c| ConditionResult { name: c.to_string(), passed: true, value: None }).collect(),
        )?;
        stats.messages += 1;
        let mut meta_outcome = Outcome::Success;
        for st in &meta.steps {
            let Some(skill) = graph.skill(&st.skill) else {
                continue;
            };
            let ri = role_robot(st.role);
            let robot = robots[ri].clone();
            let policy = skill.default_policy().cloned();
            let id = rec.begin_invocation(
                t,
                InvocationInfo {
                    run_id: String::new(),
                    invocation_id: 0,
                    parent_id: Some(meta_id),
                    step_index: Some(step.index),
                    kind: InvocationKind::Atomic,
                    skill: skill.name.clone(),
                    verb: skill.verb.clone(),
                    meta_skill: Some(meta.name.clone()),
                    robots: vec![robot.clone()],
                    object: skill.nouns.objects.first().cloned(),
                    brick: if skill.nouns.objects.is_empty() { None } else { Some(brick.clone()) },
                    policy: policy.as_ref().map(|p| p.id.clone()),
                    params: policy.map(|p| p.params).unwrap_or_default(),
                    predicted_p_fail: Some(0.01),
                    context: ctx.clone(),
                },
                skill
                    .pre
                    .iter()
                    .map(|c| ConditionResult {
                        name: c.rename_robots(&|_| robot.clone()).to_string(),
                        passed: true,
                        value: None,
                    })
                    .collect(),
            )?;
            stats.messages += 1;
            // a smooth joint-space move for transits, a short contact phase otherwise
            let contact = !skill.name.starts_with(skill::TRANSIT);
            let samples = if contact { opts.rate_hz / 2 } else { opts.rate_hz } as usize;
            let goal: Vec<f64> = q[ri].iter().map(|v| v + rng.noise(0.4)).collect();
            let start = q[ri].clone();
            rec.command(
                t,
                &robot,
                &JointCommand {
                    timestamp: Timestamp::from_ns(t),
                    names: JOINTS.iter().map(|s| s.to_string()).collect(),
                    positions: goal.clone(),
                    velocities: vec![],
                    mode: if contact { "compliant".into() } else { "position".into() },
                    invocation_id: Some(id),
                },
            )?;
            stats.messages += 1;
            let fails = opts.fail_at == Some(step.index) && skill.name.starts_with("Place");
            for k in 0..samples {
                let s = (k + 1) as f64 / samples as f64;
                let blend = 3.0 * s * s - 2.0 * s * s * s; // smoothstep
                let vel = 6.0 * s * (1.0 - s) / (samples as f64 * dt as f64 * 1e-9);
                let joints = JOINTS
                    .iter()
                    .enumerate()
                    .map(|(j, name)| {
                        let pos = start[j] + (goal[j] - start[j]) * blend;
                        JointState {
                            name: name.to_string(),
                            position: pos,
                            velocity: (goal[j] - start[j]) * vel,
                            effort: 2.0 * pos.sin() + rng.noise(0.05),
                        }
                    })
                    .collect();
                rec.joint_states(
                    t,
                    &robot,
                    &JointStates { timestamp: Timestamp::from_ns(t), joints, invocation_id: Some(id) },
                )?;
                stats.messages += 1;
                if contact {
                    let peak = if fails { 2.0 } else { 9.0 };
                    let fz = -peak * (std::f64::consts::PI * s).sin() + rng.noise(0.2);
                    rec.wrench(
                        t,
                        &robot,
                        &Wrench {
                            timestamp: Timestamp::from_ns(t),
                            frame_id: format!("{robot}_fts"),
                            force: Vector3 { x: rng.noise(0.3), y: rng.noise(0.3), z: fz },
                            torque: Vector3 { x: rng.noise(0.02), y: rng.noise(0.02), z: rng.noise(0.02) },
                            invocation_id: Some(id),
                        },
                    )?;
                    stats.messages += 1;
                }
                t += dt;
            }
            q[ri] = goal;
            if skill.name == skill::PICK {
                rec.perception(
                    t,
                    &robot,
                    &Perception {
                        timestamp: Timestamp::from_ns(t),
                        sensor: "wrist_camera".into(),
                        kind: "tool_offset".into(),
                        offset: Some(Vector3 { x: rng.noise(0.0005), y: rng.noise(0.0005), z: 0.0 }),
                        score: None,
                        label: None,
                        invocation_id: Some(id),
                    },
                )?;
                stats.messages += 1;
            }
            let (outcome, mode) = if fails {
                (Outcome::Failure, Some(failure::MISALIGNED.to_string()))
            } else {
                (Outcome::Success, None)
            };
            let post = skill
                .post
                .iter()
                .map(|c| ConditionResult {
                    name: c.rename_robots(&|_| robot.clone()).to_string(),
                    passed: !fails,
                    value: None,
                })
                .collect();
            rec.end_invocation(t, id, outcome, mode, if fails { Some(false) } else { None }, post)?;
            stats.messages += 1;
            stats.atomic += 1;
            if fails {
                meta_outcome = Outcome::Failure;
                break;
            }
        }
        rec.end_invocation(
            t,
            meta_id,
            meta_outcome,
            (meta_outcome == Outcome::Failure).then(|| failure::MISALIGNED.to_string()),
            None,
            vec![],
        )?;
        stats.messages += 1;
        stats.meta += 1;
        if meta_outcome == Outcome::Failure {
            rec.log(
                t,
                LogLevel::Error,
                "executor",
                &format!("step {}: undetected misalignment, structure collapsed", step.index),
            )?;
            stats.messages += 1;
            ended_early = true;
            break;
        }
        placed += 1;
        rec.log(t, LogLevel::Info, "executor", &format!("step {} placed ({brick})", step.index))?;
        stats.messages += 1;
    }
    let total = design.task.steps.len() as u32;
    let end = RunEnd {
        outcome: if ended_early { Outcome::Failure } else { Outcome::Success },
        survival_length: placed,
        steps_total: total,
        reason: if ended_early { "collapse".into() } else { "completed".into() },
    };
    rec.end_run(t, &end)?;
    stats.messages += 1;
    stats.survival_length = placed;
    Ok(stats)
}
