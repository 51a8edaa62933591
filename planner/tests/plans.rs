//! Plans for the bundled designs and the AIDF designs in ../shared/aidf, checked by an
//! independent validator (written against the design, not the planner's internals).

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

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

#[test]
fn large_station_fed_design_plans() {
    let (g, cell) = bundled_graph();
    let d = planner::bench::synthetic_block(258, &cell.library);
    assert_eq!(d.task.steps.len(), 258);
    let (p, stats) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let l = Loaded {
        graph: g.clone(),
        cell: cell.clone(),
        design: Some(d.clone()),
        graph_source: String::new(),
        warnings: Default::default(),
    };
    validate(&p, &d, &l);
    assert!(p.steps.iter().all(|s| matches!(s.source, BrickSource::Station { .. })));
    summary("block258", &p);
    notice(&format!("block258: kinematics {:.0} ms, search {:.0} ms (debug build)", stats.problem_ms, stats.search_ms));
}

#[test]
fn faucet_aidf_export_matches_aidf_action_counts() {
    let Some((_tmp, root)) = shared_root() else { return };
    let l = aidf(&root, "faucet");
    let d = l.design.clone().unwrap();
    let (p, _) = plan(&l.graph, &l.cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let v = planner::aidf_export::export(&p, &l.graph, &d);
    assert_eq!(v["schema"], "aidf.skillplan");
    let actions = v["actions"].as_array().unwrap();
    assert_eq!(v["summary"]["num_meta_skills"], 14);
    assert_eq!(actions.len(), 86, "AIDF's planner produces 86 actions for faucet");
    let mut per_meta: HashMap<String, HashSet<u64>> = HashMap::new();
    let mut per_meta_actions: HashMap<String, usize> = HashMap::new();
    for a in actions {
        let m = a["meta_skill"]["name"].as_str().unwrap().to_string();
        per_meta.entry(m.clone()).or_default().insert(a["meta_skill"]["index"].as_u64().unwrap());
        *per_meta_actions.entry(m).or_default() += 1;
        assert_eq!(a["goal"]["joint_positions"].as_array().unwrap().len(), 7, "6 joints + AIDF's dummy gripper DOF");
    }
    assert_eq!(per_meta["PickAndPlace"].len(), 11);
    assert_eq!(per_meta["PickAndPlaceWithSupport"].len(), 2);
    assert_eq!(per_meta["PickHandoverAndPlace"].len(), 1);
    assert_eq!(per_meta_actions["PickAndPlace"], 55);
    assert_eq!(per_meta_actions["PickAndPlaceWithSupport"], 18);
    assert_eq!(per_meta_actions["PickHandoverAndPlace"], 13);
    // depends_on is AIDF's sequential chain
    assert_eq!(actions[1]["depends_on"][0], actions[0]["id"]);
    // and the key format follows AIDF's
    assert_eq!(actions[0]["key"].as_str().unwrap().split('_').next(), Some("t001"));
}

#[test]
fn faucet_and_fish_high_tpg_is_at_most_0_7_of_sequential() {
    let Some((_tmp, root)) = shared_root() else { return };
    for name in ["faucet", "fish_high"] {
        let l = aidf(&root, name);
        let (p, _) = plan(
            &l.graph,
            &l.cell,
            l.design.as_ref().unwrap(),
            &StaticCostModel::default(),
            &PlannerOptions::default(),
        )
        .unwrap();
        let t = p.tpg.unwrap();
        let ratio = t.makespan_s / t.sequential_s;
        assert!(
            ratio <= 0.7,
            "{name}: TPG makespan {:.1} s is {ratio:.3} of sequential {:.1} s",
            t.makespan_s,
            t.sequential_s
        );
        // both arms take part
        let arms: HashSet<&str> = p.actions.iter().map(|a| a.robot.as_str()).collect();
        assert_eq!(arms.len(), 2, "{name}");
    }
}

#[test]
fn aidf_sample_goals_reproduce_brick_poses_with_our_kinematics() {
    // The exported AIDF plan's first Transit goal (the pick approach) lies on b12_1's storage pose:
    // our FK of AIDF's joint vector must land on the brick computed from the plate calibration.
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/aidf/skillplan_sample.json");
    let Some((_tmp, root)) = shared_root() else { return };
    let l = aidf(&root, "faucet");
    let sample: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(src).unwrap()).unwrap();
    let a0 = &sample["actions"][0];
    let q: Vec<f64> =
        a0["goal"]["joint_positions"].as_array().unwrap().iter().take(6).map(|v| v.as_f64().unwrap()).collect();
    let arm = planner::kin::Arm::new(&l.cell.robots[0], &l.graph.robots[0].home_deg, Some("tool"));
    let t = arm.fk(&q);
    let plate = l.cell.plate("storage_plate").unwrap();
    let bt = l.cell.library.get(12).unwrap();
    let c = &a0["constraints"];
    let b = plate.brick_pose(
        bt,
        c["pick_x"].as_i64().unwrap(),
        c["pick_y"].as_i64().unwrap(),
        c["pick_z"].as_i64().unwrap(),
        0,
    );
    let d = ((t[(0, 3)] - b[0][3]).powi(2) + (t[(1, 3)] - b[1][3]).powi(2)).sqrt();
    assert!(d < 0.01, "FK of AIDF's pick approach is {d:.4} m from the brick in the plane");
    assert!((t[(2, 3)] - b[2][3]).abs() < 0.01, "and at the brick's height: {} vs {}", t[(2, 3)], b[2][3]);
    assert!(t[(2, 2)] < -0.99, "tool pointing down");
}

/// A cost model that makes picks risky, to exercise the verification hook.
struct RiskyPicks;

impl planner::CostModel for RiskyPicks {
    fn name(&self) -> String {
        "risky-picks/test".into()
    }
    fn duration_s(&self, ctx: &planner::SkillContext) -> f64 {
        StaticCostModel::default().duration_s(ctx)
    }
    fn p_fail(&self, ctx: &planner::SkillContext) -> f64 {
        if ctx.skill == "Pick" {
            0.3
        } else {
            0.01
        }
    }
}

/// [`RiskyPicks`] in a cell whose defective structures collapse: half of them by the end of each
/// step.
struct FragileRiskyPicks;

impl planner::CostModel for FragileRiskyPicks {
    fn name(&self) -> String {
        "fragile-risky-picks/test".into()
    }
    fn duration_s(&self, ctx: &planner::SkillContext) -> f64 {
        RiskyPicks.duration_s(ctx)
    }
    fn p_fail(&self, ctx: &planner::SkillContext) -> f64 {
        RiskyPicks.p_fail(ctx)
    }
    fn collapse_per_step(&self) -> f64 {
        0.5
    }
}

#[test]
fn verification_hook_inserts_checks_only_above_threshold() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (base, _) = plan(&g, &cell, &d, &RiskyPicks, &PlannerOptions::default()).unwrap();
    assert!(base.actions.iter().all(|a| !a.inserted), "off by default");
    let opts = PlannerOptions { verify_threshold: Some(0.1), ..Default::default() };
    let (p, _) = plan(&g, &cell, &d, &RiskyPicks, &opts).unwrap();
    let inserted: Vec<_> = p.actions.iter().filter(|a| a.inserted && a.skill != "AnomalyCheck").collect();
    assert_eq!(inserted.len(), 4, "one DetectPick per step (Pick p_fail 0.3 > 0.1), no DetectPlace (0.01)");
    assert!(inserted.iter().all(|a| a.skill == "DetectPick"));
    for a in &inserted {
        assert_eq!(p.actions[a.id - 1].skill, "Pick", "inserted right after the Pick it verifies");
    }
    assert!(p.sequential_s() > base.sequential_s(), "each insertion adds its duration");
    let (low, _) =
        plan(&g, &cell, &d, &RiskyPicks, &PlannerOptions { verify_threshold: Some(0.005), ..Default::default() })
            .unwrap();
    assert!(low.actions.iter().any(|a| a.skill == "DetectPlace"));
    // a makespan budget drops the least valuable checks first
    let ms = |p: &schema::plan::Plan| p.tpg.as_ref().unwrap().makespan_s;
    let all = low.actions.iter().filter(|a| a.inserted).count();
    let budget = 0.05;
    let (capped, _) = plan(
        &g,
        &cell,
        &d,
        &RiskyPicks,
        &PlannerOptions { verify_threshold: Some(0.005), verify_budget: Some(budget), ..Default::default() },
    )
    .unwrap();
    let kept: Vec<_> = capped.actions.iter().filter(|a| a.inserted).collect();
    assert!(ms(&low) > ms(&base) * (1.0 + budget), "the uncapped checks cost more than the budget");
    assert!(ms(&capped) <= ms(&base) * (1.0 + budget) + 1e-9, "{} vs {}", ms(&capped), ms(&base));
    assert!(kept.len() < all);
    // the riskier picks keep their checks first (a structure check may fill what is left)
    let per_action: Vec<_> = kept.iter().filter(|a| a.skill != "AnomalyCheck").collect();
    assert!(!per_action.is_empty() && per_action.iter().all(|a| a.skill == "DetectPick"), "{kept:?}");
    assert_eq!(capped.verify_threshold, Some(0.005), "the plan records the threshold its checks passed");
    // no budget at all: the plan is as fast as without checks, yet keeps the checks that run off
    // the critical path (in hanger one arm works while the other waits for it)
    let d = bundled_design("hanger", &cell.library).unwrap();
    let o = |b: Option<f64>| PlannerOptions { verify_threshold: Some(0.005), verify_budget: b, ..Default::default() };
    let (bare, _) = plan(&g, &cell, &d, &RiskyPicks, &PlannerOptions::default()).unwrap();
    let (every, _) = plan(&g, &cell, &d, &RiskyPicks, &o(None)).unwrap();
    let (free, _) = plan(&g, &cell, &d, &RiskyPicks, &o(Some(0.0))).unwrap();
    let n = |p: &schema::plan::Plan| p.actions.iter().filter(|a| a.inserted).count();
    assert!(ms(&every) > ms(&bare) + 1e-9, "checks on the critical path cost time");
    assert!(ms(&free) <= ms(&bare) + 1e-9, "{} vs {}", ms(&free), ms(&bare));
    assert!(n(&free) > 0 && n(&free) < n(&every), "{} of {} checks kept", n(&free), n(&every));
}

#[test]
fn structure_checks_close_steps_whose_defects_would_go_unnoticed() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let ms = |p: &schema::plan::Plan| p.tpg.as_ref().unwrap().makespan_s;
    let count = |p: &schema::plan::Plan, skill: &str| p.actions.iter().filter(|a| a.skill == skill).count();
    // threshold 0.02: each Pick (0.3) gets its check; what a step still leaves unnoticed is
    // 0.3 × (1 − 0.9) + 0.01 (its unchecked place) = 0.04 > 0.02, so every step is closed by one
    let o =
        |t: f64, b: Option<f64>| PlannerOptions { verify_threshold: Some(t), verify_budget: b, ..Default::default() };
    let (p, _) = plan(&g, &cell, &d, &RiskyPicks, &o(0.02, None)).unwrap();
    assert_eq!(count(&p, "DetectPick"), 4);
    assert_eq!(count(&p, "DetectPlace"), 0);
    assert_eq!(count(&p, "AnomalyCheck"), 4);
    for s in &p.steps {
        let last = &p.actions[*s.actions.last().unwrap()];
        assert_eq!(last.skill, "AnomalyCheck", "step {} ends with its structure check", s.step_index);
        assert!(last.inserted && last.goal == "inspect");
    }
    // in the TPG the camera starts once the step's arm has left the structure's region: with its
    // leave segment, not after the rest of the arm's way home, which runs alongside the check
    let t = p.tpg.as_ref().unwrap();
    let end = |n: &schema::plan::TpgNode| t.start_s[n.id] + n.duration_s;
    for s in &p.steps {
        let check = *s.actions.last().unwrap();
        let node = t.nodes.iter().find(|n| n.action == check).unwrap();
        let home = s.actions.iter().rev().find(|&&a| p.actions[a].goal == "home").unwrap();
        let leave = t.nodes.iter().find(|n| n.action == *home && n.segment == "leave").unwrap();
        let depart = t.nodes.iter().find(|n| n.action == *home && n.segment == "depart").unwrap();
        assert!((t.start_s[node.id] - end(leave)).abs() < 1e-9, "step {}", s.step_index);
        assert!(t.start_s[node.id] < end(depart) - 0.1, "step {}", s.step_index);
    }
    // at 0.1 one step's 0.04 is not enough, but a structure check sees every step before it, so
    // what the steps leave unchecked carries over: 0.04, 0.078, 0.115 > 0.1 closes the third
    let (p, _) = plan(&g, &cell, &d, &RiskyPicks, &o(0.1, None)).unwrap();
    assert_eq!(count(&p, "AnomalyCheck"), 1);
    let closes = |s: &schema::plan::PlanStep| p.actions[*s.actions.last().unwrap()].skill == "AnomalyCheck";
    assert_eq!(p.steps.iter().map(closes).collect::<Vec<_>>(), [false, false, true, false]);
    // where half the defective structures fall by a step's end, a later check finds only what
    // still stands: 0.04 → 0.02, then 1 − 0.98 × 0.96 = 0.059 → 0.03, 0.068 → 0.034, 0.073: no
    // step reaches 0.1, so no structure check is worth its time
    let (p, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &o(0.1, None)).unwrap();
    assert_eq!(count(&p, "AnomalyCheck"), 0);
    // at 0.05 the second step's 0.059 closes it
    let (p, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &o(0.05, None)).unwrap();
    let closes = |s: &schema::plan::PlanStep| p.actions[*s.actions.last().unwrap()].skill == "AnomalyCheck";
    assert_eq!(p.steps.iter().map(closes).collect::<Vec<_>>()[..2], [false, true]);
    // a budget holds even when cutting per-action checks makes structure checks worth inserting
    let (bare, _) = plan(&g, &cell, &d, &RiskyPicks, &PlannerOptions::default()).unwrap();
    for budget in [0.0, 0.05, 0.1] {
        let (capped, _) = plan(&g, &cell, &d, &RiskyPicks, &o(0.005, Some(budget))).unwrap();
        assert!(ms(&capped) <= ms(&bare) * (1.0 + budget) + 1e-9, "budget {budget}: {} vs {}", ms(&capped), ms(&bare));
    }
}

/// [`RiskyPicks`] in a cell whose perception checks catch only half of what they look for.
struct BlurryChecks;

impl planner::CostModel for BlurryChecks {
    fn name(&self) -> String {
        "blurry-checks/test".into()
    }
    fn duration_s(&self, ctx: &planner::SkillContext) -> f64 {
        RiskyPicks.duration_s(ctx)
    }
    fn p_fail(&self, ctx: &planner::SkillContext) -> f64 {
        RiskyPicks.p_fail(ctx)
    }
    fn check_recall(&self, _check: &str) -> f64 {
        0.5
    }
}

#[test]
fn checks_that_miss_more_leave_more_for_the_structure_check() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let o = PlannerOptions { verify_threshold: Some(0.1), ..Default::default() };
    let closes = |p: &schema::plan::Plan| {
        p.steps.iter().map(|s| p.actions[*s.actions.last().unwrap()].skill == "AnomalyCheck").collect::<Vec<_>>()
    };
    // recall 0.9 (the default): a step leaves 0.3 × 0.1 + 0.01 = 0.04 unnoticed, and only the
    // third step's carried 0.115 passes 0.1
    let (sharp, _) = plan(&g, &cell, &d, &RiskyPicks, &o).unwrap();
    assert_eq!(closes(&sharp), [false, false, true, false]);
    // recall 0.5: a step leaves 0.3 × 0.5 + 0.01 = 0.16, and a structure check leaves half of
    // what it looks for to the next one (0.08, then 1 − 0.92 × 0.84 = 0.227, …): every step closes
    let (blurry, _) = plan(&g, &cell, &d, &BlurryChecks, &o).unwrap();
    assert_eq!(closes(&blurry), [true, true, true, true]);
    let picks = |p: &schema::plan::Plan| p.actions.iter().filter(|a| a.skill == "DetectPick").count();
    assert_eq!((picks(&sharp), picks(&blurry)), (4, 4), "each pick keeps its own check");
}

/// [`RiskyPicks`] whose perception checks raise false alarms, in a cell that aborts a run after
/// `attempts` noticed failures or alarms of one action, and where a structure holding a defect
/// the step's checks left collapses at each step end with probability `collapse` (1: at once, no
/// later structure check gets to find it, so what a check saves is not discounted by later ones).
struct AlarmingChecks {
    false_alarm: f64,
    attempts: Option<u32>,
    collapse: f64,
}

impl planner::CostModel for AlarmingChecks {
    fn name(&self) -> String {
        "alarming-checks/test".into()
    }
    fn duration_s(&self, ctx: &planner::SkillContext) -> f64 {
        RiskyPicks.duration_s(ctx)
    }
    fn p_fail(&self, ctx: &planner::SkillContext) -> f64 {
        RiskyPicks.p_fail(ctx)
    }
    fn false_alarm(&self, _check: &str) -> f64 {
        self.false_alarm
    }
    fn max_attempts(&self) -> Option<u32> {
        self.attempts
    }
    fn collapse_per_step(&self) -> f64 {
        self.collapse
    }
}

#[test]
fn checks_whose_false_alarms_abort_more_runs_than_they_save_are_left_out() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let count = |p: &schema::plan::Plan, skill: &str| p.actions.iter().filter(|a| a.skill == skill).count();
    let o = PlannerOptions { verify_threshold: Some(0.02), ..Default::default() };
    let run = |false_alarm: f64, attempts: Option<u32>| {
        plan(&g, &cell, &d, &AlarmingChecks { false_alarm, attempts, collapse: 1.0 }, &o).unwrap().0
    };
    // every step is closed by a structure check (see above), so a Pick's check adds only what
    // that one misses: 0.3 × 0.9 × 0.1 = 0.027. Its cost: each retry of the Pick (its failure
    // caught, 0.27, or a false alarm on a success) spends an attempt, and three abort the run.
    // Without false alarms that is 0.27³ = 0.0197 < 0.027: the check stays
    let p = run(0.0, Some(3));
    assert_eq!((count(&p, "DetectPick"), count(&p, "AnomalyCheck")), (4, 4));
    // with 5% false alarms (0.27 + 0.7 × 0.05)³ = 0.0284 > 0.027: it goes, the structure check stays
    let p = run(0.05, Some(3));
    assert_eq!((count(&p, "DetectPick"), count(&p, "AnomalyCheck")), (0, 4));
    // a cell with more attempts, or none known, keeps it
    assert_eq!(count(&run(0.05, Some(4)), "DetectPick"), 4);
    assert_eq!(count(&run(0.05, None), "DetectPick"), 4);
    // the harm itself: q_with^R − q_without^R
    let h = planner::assemble::abort_harm(
        &AlarmingChecks { false_alarm: 0.05, attempts: Some(3), collapse: 1.0 },
        "DetectPick",
        0.3,
        0.3,
        true,
    );
    assert!((h - (0.27f64 + 0.7 * 0.05).powi(3)).abs() < 1e-12, "{h}");
    let h = planner::assemble::abort_harm(
        &AlarmingChecks { false_alarm: 0.05, attempts: Some(3), collapse: 1.0 },
        "DetectPick",
        0.1,
        0.03,
        false,
    );
    assert!((h - ((0.07f64 + 0.027 + 0.9 * 0.05).powi(3) - 0.07f64.powi(3))).abs() < 1e-12, "{h}");
    // a DetectPlace in a step a structure check closes defers to it on the last attempt: only
    // the skill's own notice (none, for a place) aborts there, and the failures it would have
    // sent back there go ahead, charged at the structure check's miss rate: q² · 0.3 · 0.9 · 0.1
    let cells = AlarmingChecks { false_alarm: 0.05, attempts: Some(3), collapse: 1.0 };
    let q = 0.27f64 + 0.7 * 0.05;
    let h = planner::assemble::abort_harm(&cells, "DetectPlace", 0.3, 0.3, true);
    assert!((h - q.powi(2) * 0.3 * 0.9 * 0.1).abs() < 1e-12, "{h}");
    // a Place-Down with its own notice 0.1 of 0.3: q² · 0.1 − 0.1³ of aborts plus the deferred catches
    let q = 0.1 + 0.2 * 0.9 + 0.7 * 0.05;
    let h = planner::assemble::abort_harm(&cells, "DetectPlace", 0.3, 0.2, true);
    assert!((h - (q * q * 0.1 - 0.001 + q * q * 0.2 * 0.9 * 0.1)).abs() < 1e-12, "{h}");
    // in a step no structure check closes, its alarm aborts as any other: q³
    let q = 0.27f64 + 0.7 * 0.05;
    let h = planner::assemble::abort_harm(&cells, "DetectPlace", 0.3, 0.3, false);
    assert!((h - q.powi(3)).abs() < 1e-12, "{h}");
}

#[test]
fn a_check_is_worth_only_the_defects_no_later_structure_check_would_find() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let o = PlannerOptions { verify_threshold: Some(0.02), ..Default::default() };
    let picks = |p: &schema::plan::Plan| -> Vec<u32> {
        p.actions.iter().filter(|a| a.skill == "DetectPick").map(|a| a.step_index).collect()
    };
    // a Pick's check in a closed step saves 0.3 × 0.9 × 0.1 = 0.027 of defects and costs
    // 0.27³ = 0.0197 of aborts (no false alarms, three attempts). When such a defect collapses
    // the structure at once every DetectPick pays
    let (p, _) =
        plan(&g, &cell, &d, &AlarmingChecks { false_alarm: 0.0, attempts: Some(3), collapse: 1.0 }, &o).unwrap();
    assert_eq!(picks(&p), [1, 2, 3, 4]);
    // when it stands a step end 65% of the time, the next structure check finds most of it:
    // of a defect step 1 leaves, 1 − (0.65·0.9 + 0.65²·0.1·0.9 + 0.65³·0.01·0.9) = 0.37 is lost,
    // 0.027 × 0.37 = 0.010 < 0.0197. Only the last step, with no later check, keeps its DetectPick
    let cost = AlarmingChecks { false_alarm: 0.0, attempts: Some(3), collapse: 0.35 };
    let (p, _) = plan(&g, &cell, &d, &cost, &o).unwrap();
    assert_eq!(picks(&p), [4]);
    assert_eq!(p.actions.iter().filter(|a| a.skill == "AnomalyCheck").count(), 4);
}

fn fixed_pillar(n: i64) -> Vec<schema::design::StorageBrick> {
    (1..=n)
        .map(|z| schema::design::StorageBrick {
            name: format!("b12_{z}"),
            brick_type: 12,
            x: 24,
            y: 24,
            z,
            ori: 0,
            fixed: true,
        })
        .collect()
}

#[test]
fn no_plan_errors_name_the_step_and_the_reason() {
    let (g, cell) = bundled_graph();
    let mut d = bundled_design("tower", &cell.library).unwrap();
    // five 2x4 steps, four 2x4 bricks
    d.env.bricks.truncate(4);
    let mut extra = d.task.steps[3].clone();
    extra.index = 5;
    extra.z = 5;
    extra.ori = 0;
    d.task.steps.push(extra);
    let e = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap_err();
    assert_eq!(e.to_string(), "no plan: step 5: no 2x4 brick left in storage (earlier steps used every one a robot able to place it can reach)");
    // a brick at layer 3 with nothing under it
    let mut f = bundled_design("tower", &cell.library).unwrap();
    f.task.steps[1].x = 40;
    let e = plan(&g, &cell, &f, &StaticCostModel::default(), &PlannerOptions::default()).unwrap_err();
    assert!(e.to_string().starts_with("no plan: step 2: the 2x4 brick would float"), "{e}");
    // on top of a 40-layer pillar: out of both arms' reach
    let mut h = bundled_design("tower", &cell.library).unwrap();
    h.env.bricks.extend(fixed_pillar(40));
    h.task.steps.truncate(1);
    h.task.steps[0].brick_type = 12;
    (h.task.steps[0].x, h.task.steps[0].y, h.task.steps[0].z) = (24, 24, 41);
    h.env.bricks.push(schema::design::StorageBrick {
        name: "b12_99".into(),
        brick_type: 12,
        x: 2,
        y: 40,
        z: 1,
        ori: 0,
        fixed: false,
    });
    let e = plan(&g, &cell, &h, &StaticCostModel::default(), &PlannerOptions::default()).unwrap_err();
    assert_eq!(e.to_string(), "no plan: step 1: target unreachable for left_arm and right_arm");
}

#[test]
fn overhanging_press_gets_a_support_chosen_by_the_planner() {
    let (g, cell) = bundled_graph();
    let mut d = bundled_design("overhang", &cell.library).unwrap();
    // drop the design's support and press on the overhanging end
    d.task.steps[2].support = None;
    d.task.steps[2].press.y = 23;
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let s = &p.steps[2];
    assert_eq!(s.meta_skill, "PickAndPlaceWithSupport");
    assert!(s.support_chosen_by_planner);
    assert_eq!(s.support.map(|x| (x.x, x.y, x.z)), Some((20, 23, 2)));
    assert!(p.notes.iter().any(|n| n.contains("added a support")));
}

#[test]
fn a_budget_cut_leaves_no_room_a_skipped_check_fits_in() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let ms = |p: &schema::plan::Plan| p.tpg.as_ref().unwrap().makespan_s;
    let inserted = |p: &schema::plan::Plan| -> Vec<(u32, String)> {
        p.actions.iter().filter(|a| a.inserted).map(|a| (a.step_index, a.skill.clone())).collect()
    };
    // every step is closed by a structure check, so the DetectPicks are skipped as redundant
    // (their false alarms abort about as many runs as they save, see the test above)
    let cost = AlarmingChecks { false_alarm: 0.05, attempts: Some(3), collapse: 1.0 };
    let (bare, _) = plan(&g, &cell, &d, &cost, &PlannerOptions::default()).unwrap();
    let capped = |budget: f64| {
        let o = PlannerOptions { verify_threshold: Some(0.005), verify_budget: Some(budget), ..Default::default() };
        plan(&g, &cell, &d, &cost, &o).unwrap().0
    };
    for budget in [0.0, 0.05, 0.1, 0.15, 0.2] {
        let p = capped(budget);
        assert!(ms(&p) <= ms(&bare) * (1.0 + budget) + 1e-9, "budget {budget}: {} vs {}", ms(&p), ms(&bare));
    }
    // at 5% the cut to fit took every check (dropping them one at a time, the plan fit only
    // when the last had gone); a structure check fits in what that left, and the step it no
    // longer closes gets its DetectPick back where that one runs off the critical path
    let p = capped(0.05);
    assert!(inserted(&p).contains(&(3, "AnomalyCheck".into())), "{:?}", inserted(&p));
    assert!(inserted(&p).contains(&(2, "DetectPick".into())), "{:?}", inserted(&p));
    // with no budget at all only a check off the critical path stays: step 2's structure check
    // runs while step 3's arm is still on its way (the camera starts once step 2's arm has left
    // the structure's region)
    let p = capped(0.0);
    assert_eq!(inserted(&p), [(2, "AnomalyCheck".to_string())]);
    assert!((ms(&p) - ms(&bare)).abs() < 1e-9);
    // at 15% all four structure checks fit (each waits only for the arms to leave the region,
    // not for them to get home); no per-action check fits on top
    let p = capped(0.15);
    assert_eq!(
        inserted(&p),
        (1..=4).map(|k| (k, "AnomalyCheck".to_string())).collect::<Vec<_>>(),
        "{:?}",
        inserted(&p)
    );
}

/// [`FragileRiskyPicks`] in a cell that pauses `pause` seconds after a structure check's alarm,
/// with 2% false alarms.
struct PausingLooks {
    pause: f64,
}

impl planner::CostModel for PausingLooks {
    fn name(&self) -> String {
        "pausing-looks/test".into()
    }
    fn duration_s(&self, ctx: &planner::SkillContext) -> f64 {
        RiskyPicks.duration_s(ctx)
    }
    fn p_fail(&self, ctx: &planner::SkillContext) -> f64 {
        RiskyPicks.p_fail(ctx)
    }
    fn collapse_per_step(&self) -> f64 {
        FragileRiskyPicks.collapse_per_step()
    }
    fn intervention_s(&self) -> f64 {
        self.pause
    }
    fn structure_false_alarm(&self) -> f64 {
        0.02
    }
}

#[test]
fn a_second_structure_look_goes_where_what_the_first_misses_would_lose_the_run() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let looks_of = |p: &schema::plan::Plan, s: &schema::plan::PlanStep| {
        s.actions.iter().filter(|&&a| p.actions[a].skill == "AnomalyCheck").count()
    };
    let o = |looks: u32, budget: Option<f64>| PlannerOptions {
        verify_threshold: Some(0.002),
        verify_budget: budget,
        structure_looks: looks,
        ..Default::default()
    };
    // each step leaves 0.3 × 0.1 (its checked Pick) + 0.01 × 0.1 (its checked place) unnoticed,
    // plus what stands from earlier steps: the first look leaves a tenth of that, above 0.002, so
    // a second look goes in; the third would face a hundredth, below it
    let (one, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &o(1, None)).unwrap();
    let (three, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &o(3, None)).unwrap();
    assert!(one.steps.iter().all(|s| looks_of(&one, s) == 1));
    assert!(
        three.steps.iter().all(|s| looks_of(&three, s) == 2),
        "{:?}",
        three.steps.iter().map(|s| looks_of(&three, s)).collect::<Vec<_>>()
    );
    for (a, b) in one.steps.iter().zip(&three.steps) {
        // the looks close the step, one after the other
        let tail: Vec<&str> =
            b.actions[b.actions.len() - 2..].iter().map(|&x| three.actions[x].skill.as_str()).collect();
        assert_eq!(tail, ["AnomalyCheck", "AnomalyCheck"], "step {}", b.step_index);
        // and what the step leaves falls about tenfold (half of the defects fall at once)
        let (pa, pb) = (a.p_unplaced.unwrap(), b.p_unplaced.unwrap());
        assert!(pb < pa * 0.5, "step {}: {pb} vs {pa}", b.step_index);
    }
    // in the TPG the second look waits for the first (whose alarm may have the structure repaired)
    let t = three.tpg.as_ref().unwrap();
    for s in &three.steps {
        let n = s.actions.len();
        let node = |a: usize| t.nodes.iter().find(|x| x.action == a).unwrap();
        let (first, second) = (node(s.actions[n - 2]), node(s.actions[n - 1]));
        assert!(t.edges.iter().any(|e| e.from == first.id && e.to == second.id), "step {}", s.step_index);
        assert!(t.start_s[second.id] >= t.start_s[first.id] + first.duration_s - 1e-9);
    }
    // with nothing collapsing, the later steps' looks find what a second look would, so it saves
    // almost nothing (step 1's least, three later steps' looks being there to find its defect); a
    // budget cuts it, and the per-action checks whose failures the looks find anyway, before any
    // step's first look
    let (bare, _) = plan(&g, &cell, &d, &RiskyPicks, &PlannerOptions::default()).unwrap();
    let (single, _) = plan(&g, &cell, &d, &RiskyPicks, &o(1, None)).unwrap();
    let ms = |p: &schema::plan::Plan| p.tpg.as_ref().unwrap().makespan_s;
    let budget = ms(&single) / ms(&bare) - 1.0 + 1e-6;
    let (capped, _) = plan(&g, &cell, &d, &RiskyPicks, &o(2, Some(budget))).unwrap();
    assert!(ms(&capped) <= ms(&bare) * (1.0 + budget) + 1e-9);
    let looks: Vec<usize> = capped.steps.iter().map(|s| looks_of(&capped, s)).collect();
    assert!(looks.iter().all(|&n| n >= 1), "{looks:?}");
    assert_eq!(looks[0], 1, "{looks:?}");
    // a look expects the intervention its false alarm costs the cell: 2% over an intact
    // structure, which step 1 leaves with 1 − (0.3 × 0.1 + 0.01 × 0.1); the whole cell waits
    // it out, so it is a pause beside the look's own time, and the makespan carries it in full
    let (paused, _) = plan(&g, &cell, &d, &PausingLooks { pause: 5.0 }, &o(1, None)).unwrap();
    let first = |p: &schema::plan::Plan| p.actions.iter().find(|a| a.skill == "AnomalyCheck").unwrap().clone();
    let u = 0.3 * 0.1 + 0.01 * 0.1;
    let want = 5.0 * 0.02 * (1.0 - u);
    let (calm, _) = plan(&g, &cell, &d, &PausingLooks { pause: 0.0 }, &o(1, None)).unwrap();
    let (look, quiet) = (first(&paused), first(&calm));
    assert!((look.expected_pause_s - want).abs() < 1e-3, "{} vs {want}", look.expected_pause_s);
    assert_eq!((quiet.expected_pause_s, look.expected_duration_s), (0.0, quiet.expected_duration_s));
    let pauses: f64 = paused.actions.iter().map(|a| a.expected_pause_s).sum();
    assert!(pauses > want * paused.steps.len() as f64 * 0.9, "every step's look: {pauses}");
    assert!((ms(&paused) - ms(&calm) - pauses).abs() < 1e-6, "{} vs {} + {pauses}", ms(&paused), ms(&calm));
}

/// A cell like the simulated one a few dozen runs into a round: worn bricks make picks risky,
/// though their force check notices most failures; places fail unnoticed; checks raise false
/// alarms, a structure check's alarm pauses the cell, and a defect may bring the structure down
/// by a step's end.
struct WornCell;

impl planner::CostModel for WornCell {
    fn name(&self) -> String {
        "worn-cell/test".into()
    }
    fn duration_s(&self, ctx: &planner::SkillContext) -> f64 {
        StaticCostModel::default().duration_s(ctx)
    }
    fn p_fail(&self, ctx: &planner::SkillContext) -> f64 {
        match ctx.skill {
            "Pick" => 0.1,
            "Place-Down" => 0.045,
            "Transit" => 0.02,
            _ => 0.001,
        }
    }
    fn p_undetected(&self, ctx: &planner::SkillContext) -> f64 {
        match ctx.skill {
            "Pick" => 0.03,
            "Transit" => 0.0,
            _ => self.p_fail(ctx),
        }
    }
    fn false_alarm(&self, _check: &str) -> f64 {
        0.05
    }
    fn max_attempts(&self) -> Option<u32> {
        Some(3)
    }
    fn collapse_per_step(&self) -> f64 {
        0.35
    }
    fn intervention_s(&self) -> f64 {
        30.0
    }
    fn structure_false_alarm(&self) -> f64 {
        0.02
    }
}

#[test]
fn a_budget_keeps_the_checks_that_make_the_plan_likeliest_to_succeed() {
    use planner::assemble::{self, CheckKey, Checked, Verify};
    use schema::plan::STRUCTURE_CHECK;
    use std::collections::BTreeSet;
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let ms = |p: &Plan| p.tpg.as_ref().unwrap().makespan_s;
    let o = |looks: u32, budget: f64| PlannerOptions {
        verify_threshold: Some(0.002),
        verify_budget: Some(budget),
        structure_looks: looks,
        ..Default::default()
    };
    let (bare, _) = plan(&g, &cell, &d, &WornCell, &PlannerOptions::default()).unwrap();
    // the same selection problem built by hand: any set of checks, with its plan's TPG
    let problem = planner::problem::Problem::new(&g, &cell, &d, &WornCell).unwrap();
    let result = planner::search::search(&problem, &Default::default()).unwrap();
    let build = |skip: BTreeSet<CheckKey>, looks: u32| {
        let v = Verify { threshold: 0.002, skip, looks };
        let (mut p, _) = assemble::assemble(&problem, &result, &WornCell, 10.0, Some(&v), false);
        p.tpg = Some(planner::tpg::build(&p, &g, &cell.library));
        p
    };
    // a plan's checks as keys: a per-action check carries its action's index in the meta skill,
    // a step's n-th structure look is Look(n)
    let held = |p: &Plan| -> BTreeSet<CheckKey> {
        let mut keys = BTreeSet::new();
        for s in &p.steps {
            let mut look = 0;
            for a in s.actions.iter().map(|&a| &p.actions[a]).filter(|a| a.inserted) {
                if a.skill == STRUCTURE_CHECK {
                    keys.insert((s.step_index, Checked::Look(look)));
                    look += 1;
                } else {
                    keys.insert((s.step_index, Checked::Action(a.index_in_meta)));
                }
            }
        }
        keys
    };
    let mut success = vec![];
    for looks in [1, 2] {
        // every check a plan could hold: each step's looks and the per-action checks of a plan
        // without structure checks (where they are worth most)
        let open: BTreeSet<_> = bare.steps.iter().map(|s| (s.step_index, Checked::Look(0))).collect();
        let mut every = held(&build(open, looks));
        for s in &bare.steps {
            every.extend((0..looks).map(|n| (s.step_index, Checked::Look(n))));
        }
        let mut row = vec![];
        for budget in [0.05, 0.1, 0.15, 0.2] {
            let (capped, _) = plan(&g, &cell, &d, &WornCell, &o(looks, budget)).unwrap();
            let limit = ms(&bare) * (1.0 + budget) + 1e-9;
            assert!(ms(&capped) <= limit, "looks {looks}, budget {budget}: {} vs {}", ms(&capped), ms(&bare));
            let now = capped.planned_success().unwrap();
            // rebuilt with all other checks left out, it is the same plan
            let mine = held(&capped);
            let skip: BTreeSet<_> = every.difference(&mine).copied().collect();
            let again = build(skip.clone(), looks);
            assert_eq!(held(&again), mine, "looks {looks}, budget {budget}");
            assert!((again.planned_success().unwrap() - now).abs() < 1e-12);
            // no single check added or dropped that still fits makes it likelier to succeed
            for k in &every {
                let mut s = skip.clone();
                if !s.remove(k) {
                    s.insert(*k);
                }
                let p = build(s, looks);
                assert!(
                    ms(&p) > limit || p.planned_success().unwrap() <= now + 1e-9,
                    "looks {looks}, budget {budget}: toggling {k:?} gives {} over {now}",
                    p.planned_success().unwrap()
                );
            }
            row.push(now);
        }
        assert!(row.windows(2).all(|w| w[1] >= w[0] - 1e-9), "looks {looks}: more budget, no less success {row:?}");
        success.push(row);
    }
    // allowing a second look is one choice more, not a worse plan
    for (b, (one, two)) in [0.05, 0.1, 0.15, 0.2].iter().zip(success[0].iter().zip(&success[1])) {
        assert!(two >= &(one - 1e-9), "budget {b}: {two} with two looks vs {one} with one");
    }
}

/// For throughput the checks earn their place by successful builds per hour: the chosen plan's
/// predicted throughput is at least that of no checks and of every check, and a long reset
/// (failures cost more) buys more checks than a short one.
#[test]
fn the_throughput_objective_beats_both_reference_policies_on_its_own_model() {
    let (g, cell) = bundled_graph();
    let o = |objective: planner::Objective, reset_s: f64| PlannerOptions {
        verify_threshold: Some(0.0),
        structure_looks: 2,
        objective,
        reset_s,
        ..Default::default()
    };
    let n = |p: &schema::plan::Plan| p.actions.iter().filter(|a| a.inserted).count();
    for design in ["tower", "hanger"] {
        let d = bundled_design(design, &cell.library).unwrap();
        let (none, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &PlannerOptions::default()).unwrap();
        let (every, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &o(planner::Objective::EveryCheck, 120.0)).unwrap();
        let (chosen, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &o(planner::Objective::Throughput, 120.0)).unwrap();
        let tp = |p: &schema::plan::Plan| p.planned_throughput(120.0).unwrap();
        // the attempt's expected time: the makespan when nothing fails, the first step's end and
        // the reset when the first step surely fails
        let mut sure = none.clone();
        sure.steps.iter_mut().for_each(|s| s.p_unplaced = Some(0.0));
        assert!((sure.expected_attempt_s(120.0).unwrap() - sure.tpg.as_ref().unwrap().makespan_s).abs() < 1e-9);
        sure.steps[0].p_unplaced = Some(1.0);
        let first_end = sure.step_ends_s().unwrap()[0];
        assert!(first_end > 0.0 && first_end < sure.tpg.as_ref().unwrap().makespan_s);
        assert!((sure.expected_attempt_s(120.0).unwrap() - (first_end + 120.0)).abs() < 1e-9);
        assert_eq!(sure.planned_throughput(120.0), Some(0.0));
        assert!(tp(&chosen) >= tp(&none) - 1e-9, "{design}: {} vs no checks {}", tp(&chosen), tp(&none));
        assert!(tp(&chosen) >= tp(&every) - 1e-9, "{design}: {} vs every check {}", tp(&chosen), tp(&every));
        assert!(n(&every) > n(&chosen) && n(&chosen) > 0, "{design}: {} of {} checks", n(&chosen), n(&every));
        // a success floor between the chosen plan's prediction and every check's buys success
        let (sc, se) = (chosen.planned_success().unwrap(), every.planned_success().unwrap());
        if se > sc + 1e-6 {
            let floor =
                PlannerOptions { min_success: Some((sc + se) / 2.0), ..o(planner::Objective::Throughput, 120.0) };
            let (floored, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &floor).unwrap();
            assert!(floored.planned_success().unwrap() >= (sc + se) / 2.0, "{design}: {sc} {se}");
        }
        // a failure that costs nothing to reset buys fewer checks than one that costs an hour
        let (quick, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &o(planner::Objective::Throughput, 0.0)).unwrap();
        let (slow, _) = plan(&g, &cell, &d, &FragileRiskyPicks, &o(planner::Objective::Throughput, 3600.0)).unwrap();
        assert!(
            slow.planned_success().unwrap() >= quick.planned_success().unwrap() - 1e-9,
            "{design}: {} vs {}",
            slow.planned_success().unwrap(),
            quick.planned_success().unwrap()
        );
    }
}
