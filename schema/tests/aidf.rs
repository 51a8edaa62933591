//! The AIDF importer against the real AIDF files in `../shared/aidf` (skipped when absent).
//! The flat copy is laid out as a real AIDF checkout (`config/lego_tasks/...`) in a temp dir.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use schema::aidf::{self, AidfTree};
use schema::diag::Diagnostics;
use schema::format::bundled_graph;
use schema::load::{self, InputSpec};
use std::path::{Path, PathBuf};

fn shared_aidf() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/aidf");
    if p.join("skillgraph.json").is_file() {
        Some(p)
    } else {
        notice("../shared/aidf not found; AIDF import tests skipped");
        None
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), &dst).unwrap();
        }
    }
}

/// Lays the flat shared copy out as `ROOT/config/lego_tasks/…` in a temp dir.
fn aidf_tree() -> Option<(tempfile::TempDir, PathBuf)> {
    let src = shared_aidf()?;
    let tmp = tempfile::tempdir().unwrap();
    let lego = tmp.path().join("config/lego_tasks");
    copy_dir(&src, &lego);
    let root = tmp.path().to_path_buf();
    Some((tmp, root))
}

#[test]
fn imports_every_shared_design_through_an_aidf_root() {
    let Some((_tmp, root)) = aidf_tree() else {
        return;
    };
    let expect =
        [("faucet", 14usize, 1usize, 3usize), ("fish_high", 29, 6, 12), ("stairs", 10, 0, 0), ("bridge", 38, 0, 18)];
    for (name, steps, handovers, supports) in expect {
        let spec = InputSpec { aidf_root: Some(root.clone()), graph: None, design: Some(name.into()) };
        let loaded = load::load(&spec).unwrap_or_else(|e| panic!("{name}: {e}"));
        let d = loaded.design.expect("design loaded");
        assert_eq!(d.task.steps.len(), steps, "{name}");
        assert_eq!(
            d.task.steps.iter().filter(|s| s.default_meta_skill() == "PickHandoverAndPlace").count(),
            handovers,
            "{name}"
        );
        assert_eq!(d.task.steps.iter().filter(|s| s.support.is_some()).count(), supports, "{name}");
        assert_eq!(loaded.graph.robots.len(), 2);
        assert_eq!(loaded.cell.robots[1].base[0][3], 0.88128092);
        assert_eq!(loaded.cell.robots[0].dh.len(), 6);
        assert!(loaded.cell.robots[0].tools.contains_key("tool_assemble"));
        assert!(loaded.graph.meta_skill("PickHandoverAndPlace").unwrap().steps.len() == 13);
    }
}

#[test]
fn skillgraph_params_and_defaults_are_applied() {
    let Some((_tmp, root)) = aidf_tree() else {
        return;
    };
    let spec = InputSpec { aidf_root: Some(root), graph: None, design: Some("stairs".into()) };
    let loaded = load::load(&spec).unwrap();
    let pick = loaded.graph.skill("Pick").unwrap();
    assert_eq!(pick.default_policy().unwrap().params["twist_deg"], 15);
    assert!(!pick.pre.is_empty(), "vocabulary conditions attached");
    assert!(loaded.graph.skill("Translate").is_some(), "AIDF-only skills are imported");
    // stairs omits manipulate_type, brick_seq and support_*: AIDF defaults apply
    let d = loaded.design.unwrap();
    assert!(d
        .task
        .steps
        .iter()
        .all(|s| s.support.is_none() && s.brick_seq.is_none() && s.default_meta_skill() == "PickAndPlace"));
    assert_eq!(d.task.steps[0].press.z, d.task.steps[0].z + 1);
}

#[test]
fn flat_layout_resolves_references_beside_the_file() {
    let Some(src) = shared_aidf() else { return };
    let mut d = Diagnostics::new();
    let (vocab, _) = bundled_graph();
    let tree = AidfTree::from_skillgraph(&src.join("skillgraph.json"), None);
    let imp = aidf::import(&src.join("skillgraph.json"), &tree, None, &vocab, &mut d).unwrap();
    assert!(!d.has_errors(), "{:?}", d.items);
    assert_eq!(imp.design.unwrap().name, "faucet");
    assert_eq!(imp.cell.library.types.len(), 11);
}

#[test]
fn validate_file_accepts_every_shared_file() {
    let Some(src) = shared_aidf() else { return };
    let mut files = vec![
        src.join("skillgraph.json"),
        src.join("lego_library.json"),
        src.join("plate_calibration.json"),
        src.join("skillplan_sample.json"),
    ];
    for dir in ["assembly_tasks", "env_setup"] {
        for e in std::fs::read_dir(src.join(dir)).unwrap() {
            files.push(e.unwrap().path());
        }
    }
    for f in files {
        let r = load::validate_file(&f, None);
        assert!(!r.diagnostics.has_errors(), "{}: {:?}", r.file, r.diagnostics.items);
        assert_ne!(r.summary, "unknown");
    }
}

#[test]
fn broken_task_reports_file_path_and_value_for_every_problem() {
    let Some((_tmp, root)) = aidf_tree() else {
        return;
    };
    let task = root.join("config/lego_tasks/assembly_tasks/faucet.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&task).unwrap()).unwrap();
    v["7"]["brick_id"] = 99.into();
    v["3"]["manipulate_type"] = 4.into();
    v["5"]["x"] = "left".into();
    let bad = task.with_file_name("broken.json");
    std::fs::write(&bad, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    std::fs::copy(
        root.join("config/lego_tasks/env_setup/env_setup_faucet.json"),
        root.join("config/lego_tasks/env_setup/env_setup_broken.json"),
    )
    .unwrap();
    let r = load::validate_file(&bad, None);
    let msgs: Vec<String> = r.diagnostics.items.iter().map(|d| d.to_string()).collect();
    let name = bad.display().to_string();
    assert!(
        msgs.iter()
            .any(|m| m
                .starts_with(&format!("error: {name}: \"7\".brick_id = 99: no such brick type in lego_library.json"))),
        "{msgs:#?}"
    );
    assert!(msgs.iter().any(|m| m.starts_with(&format!("error: {name}: \"3\".manipulate_type = 4:"))), "{msgs:#?}");
    assert!(
        msgs.iter().any(|m| m.starts_with(&format!("error: {name}: \"5\".x = \"left\": expected an integer"))),
        "{msgs:#?}"
    );
    assert_eq!(r.diagnostics.error_count(), 3, "{msgs:#?}");
}

#[test]
fn stations_and_null_fields_are_modeled() {
    let Some((_tmp, root)) = aidf_tree() else {
        return;
    };
    let lego = root.join("config/lego_tasks");
    // an older-style design: nulls and omitted fields, stations instead of storage
    std::fs::write(
        lego.join("assembly_tasks/mini.json"),
        r#"{"1": {"x": 10, "y": 10, "z": 1, "brick_id": 2, "ori": 0, "manipulate_type": null, "support_x": null},
            "2": {"x": 10, "y": 10, "z": 2, "brick_id": 2, "ori": 1, "brick_seq": null},
            "10": {"x": 12, "y": 10, "z": 1, "brick_id": 9}}"#,
    )
    .unwrap();
    std::fs::write(lego.join("env_setup/env_setup_mini.json"), r#"{"b2_station1": {"x": 0, "y": 0, "z": 1, "ori": 0}, "b9_1": {"x": 5, "y": 0, "z": 1, "ori": 0, "fixed": "false"}}"#).unwrap();
    let loaded = load::load(&InputSpec { aidf_root: Some(root), graph: None, design: Some("mini".into()) }).unwrap();
    let d = loaded.design.unwrap();
    assert_eq!(d.task.steps.iter().map(|s| s.index).collect::<Vec<_>>(), vec![1, 2, 10], "numeric order");
    assert_eq!(d.env.stations.len(), 1);
    assert_eq!(d.env.stations[0].capacity, 10000, "station supply from lego_library inventory");
    assert_eq!(d.env.supply(2), 10000);
    assert!(loaded.warnings.items.iter().any(|w| w.message.contains("jump from 2 to 10")));
}

#[test]
fn nested_and_functional_meta_skills_import() {
    let Some((_tmp, root)) = aidf_tree() else { return };
    let sg = root.join("config/lego_tasks/skillgraph.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&sg).unwrap()).unwrap();
    // older AIDF graphs: perception skills, "functional" meta skills, robotId longer than
    // atomicSkills, and meta skills built from other meta skills
    v["skills"]["gp4"]["Detection"] = serde_json::json!({"default_params": {"confidence_threshold": 0.5}});
    v["metaskills"]["gp4"]["DetectAndTransit"] = serde_json::json!({"type": "functional", "numRobot": 1, "atomicSkills": ["Detection", "Transit"], "robotId": [0, 0, 0]});
    v["metaskills"]["gp4"]["DetectAndPlace"] = serde_json::json!({"type": "temporal", "numRobot": 1, "atomicSkills": ["DetectAndTransit", "Place-Down"], "robotId": [0, 0]});
    std::fs::write(&sg, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let loaded = load::load(&InputSpec { aidf_root: Some(root.clone()), graph: None, design: None }).unwrap();
    let m = loaded.graph.meta_skill("DetectAndPlace").unwrap();
    let steps: Vec<&str> = m.steps.iter().map(|s| s.skill.as_str()).collect();
    assert_eq!(steps, vec!["Detection", "Transit", "Place-Down"]);
    assert_eq!(loaded.graph.meta_skill("DetectAndTransit").unwrap().kind, schema::graph::MetaKind::Functional);
    assert!(m.pre.iter().any(|c| c.to_string() == "holding(primary, brick)"), "{:?}", m.pre);
    assert!(
        loaded.warnings.items.iter().any(|w| w.path.ends_with("DetectAndTransit.robotId")),
        "{:?}",
        loaded.warnings.items
    );
    // a cycle and an unknown name are errors naming the path
    v["metaskills"]["gp4"]["DetectAndTransit"]["atomicSkills"] = serde_json::json!(["DetectAndPlace", "Teleport"]);
    std::fs::write(&sg, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let err = load::load(&InputSpec { aidf_root: Some(root), graph: None, design: None }).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("contains itself"), "{msg}");
    assert!(msg.contains("metaskills.gp4.DetectAndTransit.atomicSkills[1] = \"Teleport\": no such skill"), "{msg}");
}

/// Prints a skip notice past the test harness's output capture (so it shows in CI logs).
fn notice(msg: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "NOTICE: {msg}");
}
