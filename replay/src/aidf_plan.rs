//! Execution of AIDF-exported `skillplan.json` files: converts one into a design and a plan the
//! simulator executes. Accepts AIDF's quirks: 6- or 7-entry joint vectors (a dummy gripper DOF),
//! trajectory times relative to each action, `trajectory.robot_id` −1 meaning "the action's
//! robot", Pick and Handover actions with a goal but no trajectory, `depends_on` a sequential
//! chain.

use schema::design::{
    AssemblyStep, AssemblyTask, Design, EnvSetup, Manipulation, PressPose, StorageBrick, SupportPose,
};
use schema::graph::SkillGraph;
use schema::jv::{as_float, as_int};
use schema::plan::{BrickSource, Plan, PlanAction, PlanStep, Target, PLAN_FORMAT, PLAN_VERSION};
use schema::vocab::skill;
use serde_json::Value;
use std::collections::BTreeMap;

/// Fixed durations (s) for actions without a trajectory, by skill.
fn contact_duration(skill: &str) -> f64 {
    match skill {
        skill::PICK => 2.5,
        skill::PLACE_DOWN => 3.0,
        skill::PLACE_UP => 3.5,
        skill::HANDOVER => 3.0,
        s if s.starts_with("Support") => 1.5,
        _ => 1.0,
    }
}

/// An AIDF skill plan entry that cannot be converted: the file, the field and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}: {field}: {problem}")]
pub struct AidfPlanError {
    /// The plan file.
    pub file: String,
    /// The field, e.g. `actions[3].robot.name`.
    pub field: String,
    /// What is wrong with it.
    pub problem: String,
}

impl AidfPlanError {
    fn new(file: &str, field: &str, problem: &str) -> Self {
        Self { file: file.to_string(), field: field.to_string(), problem: problem.to_string() }
    }
}

/// Converts an AIDF skill plan into (design, plan). Errors name the action and field.
///
/// One pass over the AIDF plan's entries in file order, each problem reported with its index.
#[allow(clippy::too_many_lines)]
pub fn convert(file: &str, v: &Value, graph: &SkillGraph) -> Result<(Design, Plan), AidfPlanError> {
    let actions = v
        .get("actions")
        .and_then(Value::as_array)
        .ok_or_else(|| AidfPlanError::new(file, "actions", "missing or not an array"))?;
    if actions.is_empty() {
        return Err(AidfPlanError::new(file, "actions", "empty"));
    }
    let name = v.pointer("/tasks/name").and_then(Value::as_str).unwrap_or("aidf_plan").to_string();
    let dof = |robot: &str| graph.robot(robot).map(|r| r.home_deg.len()).unwrap_or(6);
    let mut last_q: BTreeMap<String, Vec<f64>> =
        graph.robots.iter().map(|r| (r.name.clone(), r.home_deg.iter().map(|d| d.to_radians()).collect())).collect();
    let mut steps: BTreeMap<i64, (PlanStep, AssemblyStep, Option<StorageBrick>)> = BTreeMap::new();
    let mut plan_actions = vec![];
    for (i, a) in actions.iter().enumerate() {
        let at = |field: &str, problem: &str| AidfPlanError::new(file, &format!("actions[{i}].{field}"), problem);
        let skill = a
            .pointer("/skill/name")
            .and_then(Value::as_str)
            .or_else(|| a.get("skill").and_then(Value::as_str))
            .ok_or_else(|| at("skill.name", "missing"))?
            .to_string();
        let meta = a
            .pointer("/meta_skill/name")
            .and_then(Value::as_str)
            .ok_or_else(|| at("meta_skill.name", "missing"))?
            .to_string();
        let meta_index =
            a.pointer("/meta_skill/index").and_then(as_int).ok_or_else(|| at("meta_skill.index", "missing"))?;
        let index_in_meta = a.pointer("/skill/index_in_meta").and_then(as_int).unwrap_or(0).max(0) as usize;
        let mut robot = a.pointer("/robot/name").and_then(Value::as_str).map(String::from);
        if robot.is_none() {
            let id = a.pointer("/robot/id").and_then(as_int).ok_or_else(|| at("robot", "missing"))?;
            robot = graph.robots.get(id.max(0) as usize).map(|r| r.name.clone());
        }
        let robot = robot.ok_or_else(|| at("robot", "unknown robot"))?;
        if graph.robot(&robot).is_none() {
            return Err(at("robot.name", &format!("{robot:?} is not a robot of the skill graph")));
        }
        let n = dof(&robot);
        let goal: Option<Vec<f64>> = a
            .pointer("/goal/joint_positions")
            .and_then(Value::as_array)
            .map(|q| q.iter().filter_map(as_float).take(n).collect());
        if let Some(q) = &goal {
            if q.len() < n {
                return Err(at("goal.joint_positions", &format!("{} entries, the robot has {n} joints", q.len())));
            }
        }
        // trajectory: times are relative to the action; robot_id −1 = the action's robot
        let traj = a.get("trajectory").filter(|t| !t.is_null());
        let duration = match traj {
            Some(t) => {
                if let Some(rid) = t.get("robot_id").and_then(as_int) {
                    if rid >= 0 && graph.robots.get(rid as usize).is_some_and(|r| r.name != robot) {
                        return Err(at("trajectory.robot_id", &format!("{rid} names another robot than the action's")));
                    }
                }
                let times: Vec<f64> = t
                    .get("times")
                    .and_then(Value::as_array)
                    .map(|x| x.iter().filter_map(as_float).collect())
                    .unwrap_or_default();
                times.last().copied().unwrap_or(1.0).max(0.05)
            }
            None => contact_duration(&skill),
        };
        let q = goal
            .clone()
            .or_else(|| {
                traj.and_then(|t| t.pointer("/points").and_then(Value::as_array))
                    .and_then(|p| p.last())
                    .and_then(|p| p.get("joint_positions"))
                    .and_then(Value::as_array)
                    .map(|q| q.iter().filter_map(as_float).take(n).collect())
            })
            .unwrap_or_else(|| last_q[&robot].clone());
        last_q.insert(robot.clone(), q.clone());
        let c = a.get("constraints").cloned().unwrap_or(Value::Null);
        let ci = |k: &str, d: i64| c.get(k).and_then(as_int).unwrap_or(d);
        let brick = a.pointer("/object/name").and_then(Value::as_str).map(String::from);
        let brick_type = a.pointer("/object/brick_id").and_then(as_int).unwrap_or(ci("brick_id", 0)).max(0) as u32;
        let entry =
            steps.entry(meta_index).or_insert_with(|| {
                let (x, y, z, ori) = (ci("x", 0), ci("y", 0), ci("z", 1), ci("ori", 0) as u8);
                let support = (ci("support_x", -1) != -1 && ci("support_y", -1) != -1 && ci("support_z", -1) != -1)
                    .then(|| SupportPose {
                        x: ci("support_x", 0),
                        y: ci("support_y", 0),
                        z: ci("support_z", 0),
                        ori: ci("support_ori", 0).max(0) as u8,
                    });
                let step_index = meta_index as u32 + 1;
                let b = brick.clone().unwrap_or_else(|| format!("b{brick_type}_{step_index}"));
                let storage = c.get("pick_x").map(|_| StorageBrick {
                    name: b.clone(),
                    brick_type,
                    x: ci("pick_x", 0),
                    y: ci("pick_y", 0),
                    z: ci("pick_z", 1),
                    ori: ci("pick_ori", 0) as u8,
                    fixed: false,
                });
                (
                    PlanStep {
                        step_index,
                        meta_skill: meta.clone(),
                        brick_type,
                        brick_label: String::new(),
                        brick: b.clone(),
                        source: BrickSource::Storage {
                            x: ci("pick_x", 0),
                            y: ci("pick_y", 0),
                            z: ci("pick_z", 1),
                            ori: ci("pick_ori", 0) as u8,
                        },
                        target: Target { x, y, z, ori },
                        robots: vec![],
                        support,
                        support_chosen_by_planner: false,
                        actions: vec![],
                        expected_duration_s: 0.0,
                        p_fail: 0.0,
                        p_unplaced: None,
                        alternates: vec![],
                    },
                    AssemblyStep {
                        index: step_index,
                        brick_type,
                        x,
                        y,
                        z,
                        ori,
                        press: PressPose {
                            x: ci("press_x", x),
                            y: ci("press_y", y),
                            z: ci("press_z", z + 1),
                            ori: ci("press_ori", ori as i64) as u8,
                            side: ci("press_side", 1) as u8,
                            offset: ci("press_offset", 0),
                        },
                        manipulation: if ci("manipulate_type", 0) == 1 {
                            Manipulation::HandoverPlaceUp
                        } else {
                            Manipulation::PlaceTop
                        },
                        attack_dir: ci("attack_dir", 0) as i8,
                        support,
                        brick_seq: None,
                    },
                    storage,
                )
            });
        let (ps, _, _) = entry;
        if !ps.robots.contains(&robot) {
            ps.robots.push(robot.clone());
        }
        let id = plan_actions.len();
        ps.actions.push(id);
        ps.expected_duration_s += duration;
        let handles = matches!(skill.as_str(), skill::PICK | skill::PLACE_DOWN | skill::PLACE_UP | skill::HANDOVER);
        let policy = graph
            .skill(&skill)
            .and_then(|s| s.default_policy())
            .map(|p| p.id.clone())
            .unwrap_or_else(|| "default".into());
        let goal_label = match skill.as_str() {
            skill::PICK => "pick",
            skill::PLACE_DOWN => "place",
            skill::PLACE_UP => "place_up",
            skill::HANDOVER => "handover",
            s if s.starts_with("Support") => "support",
            _ => "transit",
        };
        plan_actions.push(PlanAction {
            id,
            step_index: ps.step_index,
            meta_skill: meta,
            index_in_meta,
            skill,
            robot,
            role: String::new(),
            policy,
            brick: handles.then(|| ps.brick.clone()),
            goal: goal_label.into(),
            goal_joints: q,
            goal_xyz: None,
            expected_duration_s: duration,
            p_fail: 0.0,
            inserted: false,
            nominal_duration_s: duration,
            near_structure: false,
            expected_pause_s: 0.0,
        });
    }
    let mut task_steps = vec![];
    let mut plan_steps = vec![];
    let mut bricks: Vec<StorageBrick> = vec![];
    for (_, (ps, st, sb)) in steps {
        if let Some(b) = sb {
            if !bricks.iter().any(|x| x.name == b.name) {
                bricks.push(b);
            }
        }
        plan_steps.push(ps);
        task_steps.push(st);
    }
    let design = Design {
        name: name.clone(),
        description: format!("from the AIDF skill plan {file}"),
        task: AssemblyTask { name: name.clone(), steps: task_steps },
        env: EnvSetup { bricks, stations: vec![] },
    };
    let plan = Plan {
        format: PLAN_FORMAT.into(),
        version: PLAN_VERSION,
        plan_id: format!("aidf-{name}-{}", plan_actions.len()),
        design: name,
        skill_graph_hash: graph.content_hash(),
        cost_model: "aidf".into(),
        lambda: 0.0,
        verify_threshold: None,
        steps: plan_steps,
        actions: plan_actions,
        tpg: None,
        notes: vec![format!("converted from {file}")],
    };
    Ok((design, plan))
}
