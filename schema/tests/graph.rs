//! The bundled skill graph and designs, edges and meta-skill composition.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use schema::diag::Diagnostics;
use schema::format::{self, bundled_design, bundled_graph};

#[test]
fn bundled_graph_is_valid_and_has_expected_edges() {
    let (g, cell) = bundled_graph();
    assert_eq!(g.robots.len(), 2);
    assert_eq!(cell.robots.len(), 2);
    let edges = g.edges();
    let has = |a: &str, b: &str| edges.iter().any(|e| e.from == a && e.to == b);
    assert!(has("Pick", "Place-Down"), "holding(robot, brick) links Pick to Place-Down");
    assert!(has("Transit", "Pick"), "at(robot, ·) links Transit to Pick");
    assert!(has("Place-Down", "Pick"), "gripper_empty links Place-Down back to Pick");
    assert!(has("Support-Top", "Place-Up"), "supported(step) links Support-Top to Place-Up");
    assert!(has("Pick", "DetectPick"));
    assert!(!has("Pick", "Pick"), "Pick makes the gripper non-empty: no Pick→Pick edge");
    assert!(!has("Transit", "Transit"), "Transit needs only reachability");
}

#[test]
fn meta_conditions_are_composed_from_steps() {
    let (g, _) = bundled_graph();
    let pnp = g.meta_skill("PickAndPlace").unwrap();
    let pre: Vec<String> = pnp.pre.iter().map(|c| c.to_string()).collect();
    let post: Vec<String> = pnp.post.iter().map(|c| c.to_string()).collect();
    assert!(pre.contains(&"gripper_empty(primary)".to_string()), "{pre:?}");
    assert!(pre.contains(&"in_storage(brick)".to_string()), "{pre:?}");
    assert!(!pre.iter().any(|c| c.starts_with("holding")), "holding is established inside: {pre:?}");
    assert!(post.contains(&"placed(step)".to_string()), "{post:?}");
    assert!(post.contains(&"gripper_empty(primary)".to_string()), "{post:?}");
    let ho = g.meta_skill("PickHandoverAndPlace").unwrap();
    let pre: Vec<String> = ho.pre.iter().map(|c| c.to_string()).collect();
    assert!(pre.contains(&"gripper_empty(helper)".to_string()), "the helper picks: {pre:?}");
    assert!(pre.contains(&"gripper_empty(primary)".to_string()), "the primary receives: {pre:?}");
    let meta_edges = g.meta_edges();
    assert!(meta_edges.iter().any(|e| e.from == "PickAndPlace" && e.to == "PickHandoverAndPlace"));
}

#[test]
fn inconsistent_meta_skill_is_rejected() {
    let text = format::BUNDLED_GRAPH.1.replacen(
        r#"{ "skill": "Transit", "role": 0 }, { "skill": "Pick", "role": 0 }, { "skill": "Transit", "role": 0 },
        { "skill": "Place-Down", "role": 0 }"#,
        r#"{ "skill": "Transit", "role": 0 }, { "skill": "Place-Down", "role": 0 }, { "skill": "Transit", "role": 0 },
        { "skill": "Pick", "role": 0 }, { "skill": "Pick", "role": 0 }"#,
        1,
    );
    assert_ne!(text, format::BUNDLED_GRAPH.1, "the replacement must apply");
    let mut d = Diagnostics::new();
    format::parse_skillgraph("bad.json", &text, &mut d);
    assert!(d.has_errors());
    let msg = d.items.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("\n");
    assert!(
        msg.contains("requires gripper_empty(primary) but an earlier step made it !gripper_empty(primary)"),
        "{msg}"
    );
}

#[test]
fn skill_graph_errors_name_path_and_value() {
    let text = format::BUNDLED_GRAPH.1.replace(
        r#""pre": [ "gripper_empty(robot)", "in_storage(brick)", "at(robot, pick_pose)" ]"#,
        r#""pre": [ "gripper_empty(robot)", "flying(brick)", "at(robot)" ]"#,
    );
    let mut d = Diagnostics::new();
    format::parse_skillgraph("g.json", &text, &mut d);
    let msgs: Vec<String> = d.items.iter().map(|x| x.to_string()).collect();
    assert!(
        msgs.iter()
            .any(|m| m.starts_with("error: g.json: skills[1].pre[1] = \"flying(brick)\": unknown predicate `flying`")),
        "{msgs:#?}"
    );
    assert!(
        msgs.iter().any(|m| m
            .starts_with("error: g.json: skills[1].pre[2] = \"at(robot)\": predicate `at` takes 2 argument(s), got 1")),
        "{msgs:#?}"
    );
}

#[test]
fn bundled_designs_are_valid_and_cover_support_and_handover() {
    let (_, cell) = bundled_graph();
    let mut support = false;
    let mut handover = false;
    for (file, text) in format::BUNDLED_DESIGNS {
        let mut d = Diagnostics::new();
        let design = format::parse_design(file, text, &cell.library, &mut d).unwrap();
        assert!(d.items.is_empty(), "{file}: {:?}", d.items);
        support |= design.task.steps.iter().any(|s| s.default_meta_skill() == "PickAndPlaceWithSupport");
        handover |= design.task.steps.iter().any(|s| s.default_meta_skill() == "PickHandoverAndPlace");
    }
    assert!(support && handover);
    assert!(bundled_design("tower", &cell.library).is_some());
}

#[test]
fn design_errors_report_every_problem() {
    let (_, cell) = bundled_graph();
    let text = format::BUNDLED_DESIGNS[0].1.replacen(r#""brick": 2"#, r#""brick": 99"#, 1).replacen(
        r#""x": 22"#,
        r#""x": 60"#,
        2,
    );
    let mut d = Diagnostics::new();
    format::parse_design("tower.json", &text, &cell.library, &mut d);
    let msgs: Vec<String> = d.items.iter().map(|x| x.to_string()).collect();
    assert!(
        msgs.iter().any(|m| m.starts_with("error: tower.json: steps[0].brick = 99: no such brick type")),
        "{msgs:#?}"
    );
    assert!(
        msgs.iter().any(|m| m.starts_with("error: tower.json: steps[1].x = 60: outside the 48x48 plate")),
        "{msgs:#?}"
    );
    assert!(d.error_count() >= 2);
}

#[test]
fn graph_hash_is_stable_and_content_sensitive() {
    let (g, _) = bundled_graph();
    let (mut h, _) = bundled_graph();
    assert_eq!(g.content_hash(), h.content_hash());
    h.skills[0].verb = "go".into();
    assert_ne!(g.content_hash(), h.content_hash());
    assert!(g.to_dot().contains("\"Pick\" -> \"Place-Down\""));
}
