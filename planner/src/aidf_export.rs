//! Export to AIDF's `skillplan.json` shape (schema `aidf.skillplan` v1).

use schema::design::Design;
use schema::graph::SkillGraph;
use schema::plan::{BrickSource, Plan};
use schema::vocab::{meta, skill};
use serde_json::{json, Value};

/// The AIDF skill plan of `plan`. Actions keep AIDF's quirks: 7-entry joint vectors (a dummy
/// gripper DOF), `depends_on` as a sequential chain, Pick and Handover goals only.
pub fn export(plan: &Plan, graph: &SkillGraph, design: &Design) -> Value {
    let robot_id = |name: &str| graph.robots.iter().position(|r| r.name == name).unwrap_or(0);
    let mut actions = vec![];
    let mut prev: Option<String> = None;
    for (si, s) in plan.steps.iter().enumerate() {
        let ds = design.task.steps.iter().find(|d| d.index == s.step_index);
        let mut constraints = json!({
            "x": s.target.x, "y": s.target.y, "z": s.target.z, "ori": s.target.ori, "brick_id": s.brick_type,
            "manipulate_type": if s.meta_skill == meta::PICK_HANDOVER_AND_PLACE { 1 } else { 0 },
            "press_side": ds.map(|d| d.press.side).unwrap_or(1), "press_offset": ds.map(|d| d.press.offset).unwrap_or(0),
            "press_x": ds.map(|d| d.press.x).unwrap_or(s.target.x), "press_y": ds.map(|d| d.press.y).unwrap_or(s.target.y),
            "press_z": ds.map(|d| d.press.z).unwrap_or(s.target.z + 1), "press_ori": ds.map(|d| d.press.ori).unwrap_or(s.target.ori),
            "attack_dir": ds.map(|d| d.attack_dir).unwrap_or(0),
            "support_x": s.support.map(|p| p.x).unwrap_or(-1), "support_y": s.support.map(|p| p.y).unwrap_or(-1),
            "support_z": s.support.map(|p| p.z).unwrap_or(0), "support_ori": s.support.map(|p| p.ori as i64).unwrap_or(-1),
        });
        let (px, py, pz, pori) = match &s.source {
            BrickSource::Storage { x, y, z, ori } => (*x, *y, *z, *ori),
            BrickSource::Station { x, y, .. } => (*x, *y, 1, 0),
        };
        constraints["pick_x"] = json!(px);
        constraints["pick_y"] = json!(py);
        constraints["pick_z"] = json!(pz);
        constraints["pick_ori"] = json!(pori);
        let mut holder: Option<String> = None;
        for &aid in &s.actions {
            let a = &plan.actions[aid];
            let rid = robot_id(&a.robot);
            let id = format!("a{:04}", actions.len());
            let key =
                format!("t{:03}_{}_s{:02}_{}_r{rid}", si + 1, s.meta_skill, a.index_in_meta, a.skill.replace('-', "_"));
            let link = format!("{}_link_tool", a.robot);
            let mut attachments = vec![];
            match a.skill.as_str() {
                skill::PICK => {
                    attachments.push(json!({"action": "attach", "link": link, "object": s.brick, "robot_id": rid}));
                    holder = Some(link.clone());
                }
                skill::HANDOVER => {
                    attachments.push(json!({"action": "detach", "link": link, "object": s.brick, "robot_id": rid}));
                    let other = plan.steps[si].robots.iter().find(|r| **r != a.robot).cloned().unwrap_or_default();
                    let ol = format!("{other}_link_tool");
                    attachments
                        .push(json!({"action": "attach", "link": ol, "object": s.brick, "robot_id": robot_id(&other)}));
                    holder = Some(ol);
                }
                skill::PLACE_DOWN | skill::PLACE_UP => {
                    attachments.push(json!({"action": "detach", "link": holder.clone().unwrap_or(link.clone()), "object": s.brick, "robot_id": rid}));
                }
                _ => {}
            }
            let mut q = a.goal_joints.clone();
            q.push(0.0); // AIDF's dummy gripper DOF
            let goal = json!({"joint_positions": q});
            actions.push(json!({
                "id": id,
                "key": key,
                "task_index": si + 1,
                "meta_skill": {"index": si, "name": s.meta_skill},
                "skill": {"index_in_meta": a.index_in_meta, "name": a.skill},
                "robot": {"id": rid, "name": a.robot, "end_effector_link": link},
                "object": {"brick_id": s.brick_type, "name": s.brick, "type": "LegoBrick"},
                "depends_on": prev.iter().cloned().collect::<Vec<_>>(),
                "goal": goal,
                "constraints": constraints,
                "scene_updates": {"attachments": attachments, "collisions_allow": [], "collisions_disallow": [], "objects": {"add": [], "remove": [], "update": []}},
                "trajectory": Value::Null,
            }));
            prev = Some(id);
        }
    }
    let robots: Vec<Value> = graph
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| json!({"id": i, "name": r.name, "type": r.robot_type.to_uppercase(), "dof": r.home_deg.len(), "end_effector_link": format!("{}_link_tool", r.name),
            "home_joint_positions": r.home_deg.iter().map(|d| d.to_radians()).collect::<Vec<_>>()}))
        .collect();
    json!({
        "schema": "aidf.skillplan",
        "schema_version": 1,
        "source": {"generator": "skillbase plan", "plan_id": plan.plan_id, "cost_model": plan.cost_model},
        "summary": {"num_meta_skills": plan.steps.len(), "num_actions": actions.len(), "num_robots": graph.robots.len()},
        "robots": robots,
        "tasks": {"type": "Lego", "name": plan.design, "assemble": "true"},
        "actions": actions,
    })
}
