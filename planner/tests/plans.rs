//! Plans for the bundled designs and the AIDF designs in ../shared/aidf, checked by an
//! independent validator (written against the design, not the planner's internals).

use planner::{plan, PlannerOptions, StaticCostModel};
use schema::design::{Design, Manipulation};
use schema::format::{bundled_design, bundled_graph};
use schema::lego::footprint;
use schema::load::{self, InputSpec, Loaded};
use schema::plan::{BrickSource, Plan, TpgEdgeKind};
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

fn notice(msg: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "NOTICE: {msg}");
}

fn shared_root() -> Option<(tempfile::TempDir, PathBuf)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/aidf");
    if !src.join("skillgraph.json").is_file() {
        notice("../shared/aidf not found; AIDF planning tests skipped");
        return None;
    }
    let tmp = tempfile::tempdir().unwrap();
    copy_dir(&src, &tmp.path().join("config/lego_tasks"));
    let root = tmp.path().to_path_buf();
    Some((tmp, root))
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// Independent validator: each step grounded once and in order, no brick used twice, only
/// non-fixed storage bricks or station bricks within capacity, the right brick type, support
/// where the design asks for it, handover steps use two robots, every action's robot exists.
fn validate(plan: &Plan, d: &Design, l: &Loaded) {
    assert_eq!(plan.steps.len(), d.task.steps.len(), "every step grounded once");
    let mut used = HashSet::new();
    let mut station_use: HashMap<String, u64> = HashMap::new();
    let robots: HashSet<&str> = l.graph.robots.iter().map(|r| r.name.as_str()).collect();
    for (ps, ds) in plan.steps.iter().zip(&d.task.steps) {
        assert_eq!(ps.step_index, ds.index, "design order");
        assert_eq!(ps.brick_type, ds.brick_type, "step {}: brick type", ds.index);
        assert_eq!((ps.target.x, ps.target.y, ps.target.z, ps.target.ori), (ds.x, ds.y, ds.z, ds.ori));
        assert!(used.insert(ps.brick.clone()), "step {}: brick {} used twice", ds.index, ps.brick);
        match &ps.source {
            BrickSource::Storage { .. } => {
                let b = d
                    .env
                    .bricks
                    .iter()
                    .find(|b| b.name == ps.brick)
                    .unwrap_or_else(|| panic!("step {}: {} is not in storage", ds.index, ps.brick));
                assert!(!b.fixed, "step {}: fixed brick {} picked", ds.index, b.name);
                assert_eq!(b.brick_type, ds.brick_type);
            }
            BrickSource::Station { station, .. } => {
                let st = d.env.stations.iter().find(|s| &s.name == station).expect("station exists");
                assert_eq!(st.brick_type, ds.brick_type);
                let n = station_use.entry(station.clone()).or_default();
                *n += 1;
                assert!(*n <= st.capacity, "station {station} over capacity");
            }
        }
        if ds.support.is_some() && ds.manipulation == Manipulation::PlaceTop {
            assert_eq!(ps.meta_skill, "PickAndPlaceWithSupport", "step {}: the design asks for support", ds.index);
            assert_eq!(ps.support, ds.support);
        }
        if ds.manipulation == Manipulation::HandoverPlaceUp {
            assert_eq!(ps.meta_skill, "PickHandoverAndPlace");
        }
        if ps.meta_skill != "PickAndPlace" {
            assert_eq!(ps.robots.len(), 2);
            assert_ne!(ps.robots[0], ps.robots[1]);
        }
        for &a in &ps.actions {
            let act = &plan.actions[a];
            assert!(robots.contains(act.robot.as_str()));
            assert_eq!(act.step_index, ds.index);
            assert!(act.expected_duration_s > 0.0 && act.expected_duration_s.is_finite());
        }
    }
    // no two steps occupy the same cell (independent occupancy replay)
    let mut occ = HashSet::new();
    for b in d.env.bricks.iter().filter(|b| b.fixed) {
        for c in footprint(l.cell.library.get(b.brick_type).unwrap(), b.x, b.y, b.ori) {
            occ.insert((c.0, c.1, b.z));
        }
    }
    for s in &d.task.steps {
        for c in footprint(l.cell.library.get(s.brick_type).unwrap(), s.x, s.y, s.ori) {
            assert!(occ.insert((c.0, c.1, s.z)), "step {} overlaps", s.index);
        }
    }
    let tpg = plan.tpg.as_ref().expect("tpg built");
    assert!(planner::tpg::is_acyclic(tpg.nodes.len(), &tpg.edges), "TPG is acyclic");
    for e in &tpg.edges {
        if e.kind != TpgEdgeKind::IntraRobot {
            assert!(!e.reason.is_empty(), "inter-robot edge {} → {} has a reason", e.from, e.to);
            assert_ne!(tpg.nodes[e.from].robot, tpg.nodes[e.to].robot);
        }
    }
    assert!(tpg.makespan_s <= tpg.sequential_s + 1e-9);
}

fn aidf(root: &Path, name: &str) -> Loaded {
    load::load(&InputSpec { aidf_root: Some(root.to_path_buf()), graph: None, design: Some(name.into()) }).unwrap()
}

fn summary(name: &str, p: &Plan) {
    let t = p.tpg.as_ref().unwrap();
    notice(&format!(
        "{name}: {} steps, {} actions, sequential {:.1}s, TPG {:.1}s ({:.2}x); {}",
        p.steps.len(),
        p.actions.len(),
        t.sequential_s,
        t.makespan_s,
        t.makespan_s / t.sequential_s,
        p.notes.last().unwrap()
    ));
}

#[test]
fn bundled_designs_plan_and_validate() {
    let (g, cell) = bundled_graph();
    for name in ["tower", "overhang", "hanger"] {
        let d = bundled_design(name, &cell.library).unwrap();
        let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let l = Loaded {
            graph: g.clone(),
            cell: cell.clone(),
            design: Some(d.clone()),
            graph_source: String::new(),
            warnings: Default::default(),
        };
        validate(&p, &d, &l);
        summary(name, &p);
    }
}

#[test]
fn shared_aidf_designs_plan_and_validate() {
    let Some((_tmp, root)) = shared_root() else { return };
    for name in ["faucet", "fish_high", "stairs", "bridge"] {
        let l = aidf(&root, name);
        let d = l.design.clone().unwrap();
        let (p, _) = plan(&l.graph, &l.cell, &d, &StaticCostModel::default(), &PlannerOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        validate(&p, &d, &l);
        summary(name, &p);
    }
}
