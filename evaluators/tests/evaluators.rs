//! Evaluators against simulated runs: estimates vs the hidden world, registry promotion rules,
//! bandit regret, the calibration corrector. Real logs through the recorder, a real Delta lake,
//! reads only through `query`.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use evaluators::advice::{Advice, BanditKind};
use evaluators::bandit::{BanditContext, LinUcb, Pull, Thompson};
use evaluators::failure::skill_key;
use evaluators::model::Evaluators;
use evaluators::registry::Registry;
use evaluators::retrain::{retrain, submit, Decision, RetrainError, RetrainOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, LogNormal};
use replay::world::FailureInputs;
use replay::{Mode, RunSpec, WorldConfig};
use schema::format::{bundled_design, bundled_graph};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::OnceLock;

/// Runs in the shared lake (of `hanger`, the bundled design that uses every contact skill).
const RUNS: u32 = 200;

fn world() -> WorldConfig {
    let mut w = WorldConfig::default_world();
    w.signal_rate_hz = 5; // the evaluators read invocations and perception, not signals
    w
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap()
}

/// Simulates `runs` runs of each design into `dir` with the static plan (run index cycles so
/// brick wear stays in the range a cell sees between brick replacements).
fn simulate(dir: &std::path::Path, designs: &[&str], runs: u32, seed0: u64) -> Vec<PathBuf> {
    simulate_in(dir, designs, runs, seed0, &world(), &planner::PlannerOptions::default())
}

/// [`simulate`] in world `w`, planned with `opts` (and the static cost model).
fn simulate_in(
    dir: &std::path::Path,
    designs: &[&str],
    runs: u32,
    seed0: u64,
    w: &WorldConfig,
    opts: &planner::PlannerOptions,
) -> Vec<PathBuf> {
    testkit::Simulation::new(designs, runs)
        .seed(seed0)
        .world(w.clone())
        .index_cycle(25)
        .planner(opts.clone())
        .naming(|design, _, seed| format!("{design}-{seed}.mcap"))
        .files(dir)
}

/// One lake of 200 simulated runs, built once for all tests.
fn lake() -> &'static str {
    static LAKE: OnceLock<(tempfile::TempDir, String)> = OnceLock::new();
    &LAKE
        .get_or_init(|| {
            let tmp = tempfile::tempdir().unwrap();
            let runs = tmp.path().join("runs");
            std::fs::create_dir_all(&runs).unwrap();
            let files = simulate(&runs, &["hanger"], RUNS, 1);
            let lake = tmp.path().join("lake").display().to_string();
            let reports =
                rt().block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
            assert!(reports.iter().all(|r| matches!(r.status, ingest::FileStatus::Ingested)));
            (tmp, lake)
        })
        .1
}

#[test]
fn per_skill_estimates_are_within_0_03_of_the_hidden_truth_after_200_runs() {
    let data = rt().block_on(evaluators::data::load(lake(), query::AsOf::Latest)).unwrap();
    assert_eq!(data.runs.len(), 200);
    let (train, holdout) = data.split(0.0);
    assert!(holdout.runs.is_empty() || holdout.runs.len() == 1);
    let e = Evaluators::fit(&data, &holdout, 0.5, "test");
    let _ = train;
    // truth: the world's failure model at each logged invocation's context
    let w = world();
    let mut truth: BTreeMap<String, (f64, u64)> = BTreeMap::new();
    for i in &data.invocations {
        let p = w.true_p_fail(&FailureInputs {
            skill: &i.skill,
            policy: &i.policy,
            cluttered: i.cluttered,
            brick_uses: i.brick_uses as u32,
            offset_mm: i.sim_residual_offset_mm.expect("simulated logs carry the ground truth"),
            layer: i.layer,
            supported: i.supported,
        });
        let t = truth.entry(skill_key(&i.skill, &i.policy)).or_default();
        t.0 += p;
        t.1 += 1;
    }
    let skills = e.failure.skills();
    assert!(skills.len() >= 6, "{skills:?}");
    for (k, n, f, p, lo, hi) in &skills {
        let (s, m) = truth[k];
        let t = s / m as f64;
        eprintln!("{k:<22} n {n:>6} failures {f:>4}  estimate {p:.4} [{lo:.4}, {hi:.4}]  truth {t:.4}");
        assert!((p - t).abs() <= 0.03, "{k}: estimate {p:.4} vs truth {t:.4}");
    }
    // and the contexts that matter most: worn bricks and risky transits come out riskier
    let pick = |uses: f64| e.wear.pick_p_at("", None, uses);
    assert!(pick(20.0) > pick(0.0) + 0.04, "wear trend: {:?} per use", e.wear.per_use);
    assert!((e.wear.per_use - w.failure.pick.per_use).abs() < 0.003, "per-use slope {}", e.wear.per_use);
}

#[test]
fn the_collapse_rate_of_a_defective_structure_is_recovered_from_the_runs() {
    let data = rt().block_on(evaluators::data::load(lake(), query::AsOf::Latest)).unwrap();
    let e = Evaluators::fit(&data, &Default::default(), 0.5, "test");
    let (n, k) = e.collapse;
    let truth = world().failure.collapse_per_step_after_defect;
    let p = e.p_collapse();
    eprintln!("collapse per step: {k}/{n} step ends, estimate {p:.4}, truth {truth}");
    // the static plans check nothing, so every unnoticed failure exposes the structure
    assert!(n >= 50, "{n} exposures");
    let sd = (truth * (1.0 - truth) / n as f64).sqrt();
    assert!((p - truth).abs() <= 3.0 * sd + 0.01, "estimate {p:.4} vs truth {truth} (sd {sd:.4})");
    assert!((planner::CostModel::collapse_per_step(&e) - p).abs() < 1e-12);
    // no logs, no exposures: the Jeffreys prior's mean
    let none = Evaluators::fit(&Default::default(), &Default::default(), 0.5, "test");
    assert_eq!(none.collapse, (0, 0));
    assert!((none.p_collapse() - 0.5).abs() < 1e-12);
}

#[test]
fn the_recall_of_perception_checks_is_recovered_from_checked_runs() {
    // a cell with poor checks: unchecked runs (which show how often each skill's own force check
    // notices its failures), then runs planned with every check the hook knows — a DetectPick/
    // DetectPlace/DetectSupport after each contact action and a structure check closing each step
    let mut w = world();
    w.detection.perception_tpr = 0.5;
    w.detection.structure_tpr = 0.6;
    w.detection.structure_fpr = 0.1;
    w.detection.repair_s = 12.0;
    w.detection.pick_force_check = 0.5;
    w.failure.pick.base = 0.05;
    w.failure.place_down.base = 0.06;
    w.max_retries = 4;
    let tmp = tempfile::tempdir().unwrap();
    let checked = planner::PlannerOptions { verify_threshold: Some(0.0), ..Default::default() };
    let mut files = simulate_in(tmp.path(), &["hanger"], 80, 4000, &w, &Default::default());
    files.extend(simulate_in(tmp.path(), &["hanger"], 150, 5000, &w, &checked));
    let lake = tmp.path().join("lake").display().to_string();
    rt().block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    let data = rt().block_on(evaluators::data::load(&lake, query::AsOf::Latest)).unwrap();
    let e = Evaluators::fit(&data, &Default::default(), 0.5, "test");
    eprintln!("verified {:?}\nunverified {:?}", e.verified_detection, e.detection);
    // `n` failures the check alone decides (those the skill's own check missed)
    let near = |check: &str, truth: f64, n: f64| {
        let r = e.p_recall(check);
        let sd = (truth * (1.0 - truth) / n.max(1.0)).sqrt();
        eprintln!("{check}: recall {r:.3} vs truth {truth} over {n:.0} failures only it could notice");
        assert!((r - truth).abs() <= 3.0 * sd + 0.02, "{check}: {r:.3} vs {truth} (sd {sd:.3})");
        assert!((planner::CostModel::check_recall(&e, check) - r).abs() < 1e-12);
    };
    let (n, k) = e.structure_recall;
    assert!(n >= 40, "{k}/{n} structure checks over a defect");
    near("AnomalyCheck", w.detection.structure_tpr, n as f64);
    // its false alarms over an intact structure, and the pause an alarm costs the cell
    let (n, k) = e.structure_false_alarms;
    let (p, truth) = (e.p_structure_false_alarm(), w.detection.structure_fpr);
    let sd = (truth * (1.0 - truth) / n.max(1) as f64).sqrt();
    eprintln!("AnomalyCheck: {k} false alarms in {n} checks over an intact structure, {p:.4}");
    assert!(n >= 300 && (p - truth).abs() <= 3.0 * sd + 0.01, "{k}/{n}: {p:.4} vs {truth}");
    let pause = e.intervention_s.expect("alarms were logged");
    assert!((pause - w.detection.repair_s).abs() < 1.0, "intervention {pause:.2} s vs {} s", w.detection.repair_s);
    assert_eq!(planner::CostModel::intervention_s(&e), pause);
    assert_eq!(planner::CostModel::structure_false_alarm(&e), p);
    // places have no force check of their own: what is noticed is what DetectPlace found
    let (n, k) = e.verified_detection["Place-Down"];
    assert!(n >= 40, "{k}/{n} checked Place-Down failures");
    near("DetectPlace", w.detection.perception_tpr, n as f64);
    // a pick's own force check notices half its failures first; the recall is of the rest
    let n = e.verified_detection["Pick"].0 as f64 * (1.0 - w.detection.pick_force_check);
    assert!(n >= 20.0, "{n} checked Pick failures its force check missed");
    near("DetectPick", w.detection.perception_tpr, n);
    // no checked failures: the planner's assumption
    let none = Evaluators::fit(&Default::default(), &Default::default(), 0.5, "test");
    for c in ["AnomalyCheck", "DetectPick", "DetectPlace"] {
        assert!((none.p_recall(c) - planner::assemble::CHECK_RECALL).abs() < 0.002, "{c}");
    }
    // no alarm logged: no pause is fitted, and the assumed one is charged (false alarms not free)
    assert_eq!(none.intervention_s, None);
    assert_eq!(planner::CostModel::intervention_s(&none), planner::assemble::ASSUMED_INTERVENTION_S);
}

/// A fresh registry (in a temporary directory) whose first retrain from the shared lake promoted v1.
fn first_retrain(rt: &tokio::runtime::Runtime) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let reg_dir = tmp.path().join("registry");
    let first = rt.block_on(retrain(lake(), &reg_dir, &RetrainOptions::default())).unwrap();
    assert_eq!(first.decision, Decision::Promoted { version: 1, previous: None });
    (tmp, reg_dir)
}

/// The promotion gate: no held-out invocation promotes nothing (both log-losses used to be 0, so
/// any candidate passed); a NaN score, the candidate's or the serving version's, is an error
/// (a NaN serving version used to keep every candidate out, silently, forever).
#[test]
fn the_gate_promotes_nothing_without_held_out_data_and_refuses_nan() {
    let rt = rt();
    let (_tmp, reg_dir) = first_retrain(&rt);
    let reg = Registry::open(&reg_dir).unwrap();
    let data = rt.block_on(evaluators::data::load(lake(), query::AsOf::Latest)).unwrap();
    let (train, holdout) = data.split(0.2);
    let fit = || Evaluators::fit(&train, &holdout, 0.5, "test");
    let (d, _) = submit(&reg, fit(), &evaluators::data::TrainingData::default()).unwrap();
    assert_eq!(d, Decision::Unscored { version: 2, current: Some(1) });
    assert_eq!(reg.current_version(), Some(1));
    // a Beta(0, 0) everywhere predicts 0/0 (a NaN that survives the registry's JSON)
    let nan = || {
        let mut e = fit();
        for n in e.failure.nodes.values_mut() {
            (n.alpha, n.beta) = (0.0, 0.0);
        }
        e.classifier = None;
        e.serving = evaluators::model::Serving::BetaBinomial;
        e
    };
    match submit(&reg, nan(), &holdout) {
        Err(RetrainError::NotANumber { model, .. }) => assert_eq!(model, "the candidate"),
        other => panic!("a NaN candidate: {other:?}"),
    }
    assert_eq!(reg.versions().unwrap(), vec![1, 2], "nothing stored for a NaN candidate");
    let mut broken = nan();
    let n = reg.store(&mut broken, &serde_json::json!({})).unwrap();
    reg.promote(n).unwrap();
    match submit(&reg, fit(), &holdout) {
        Err(e @ RetrainError::NotANumber { .. }) => {
            assert!(e.to_string().contains(&format!("v{n}, the serving")), "{e}")
        }
        other => panic!("a NaN serving version: {other:?}"),
    }
    assert_eq!(reg.current_version(), Some(n));
}

#[test]
fn retrain_is_idempotent_and_a_worse_model_is_not_promoted() {
    let rt = rt();
    let opts = RetrainOptions::default();
    let (_tmp, reg_dir) = first_retrain(&rt);
    let reg = Registry::open(&reg_dir).unwrap();
    assert_eq!(reg.current_version(), Some(1));
    assert!(reg_dir.join("v1/model.json").exists() && reg_dir.join("v1/metrics.json").exists());
    // nothing new: no new version
    let again = rt.block_on(retrain(lake(), &reg_dir, &opts)).unwrap();
    assert_eq!(again.decision, Decision::NothingNew { latest: 1 });
    assert_eq!(reg.versions().unwrap(), vec![1]);
    // a deliberately worse candidate (every failure node pushed to 40%) is stored, not promoted
    let data = rt.block_on(evaluators::data::load(lake(), query::AsOf::Latest)).unwrap();
    let (train, holdout) = data.split(0.2);
    let mut worse = Evaluators::fit(&train, &holdout, 0.5, "test");
    for n in worse.failure.nodes.values_mut() {
        let total = n.alpha + n.beta;
        n.alpha = 0.4 * total;
        n.beta = 0.6 * total;
    }
    worse.classifier = None;
    worse.serving = evaluators::model::Serving::BetaBinomial;
    let (d, _) = submit(&reg, worse, &holdout).unwrap();
    match d {
        Decision::Kept { version: 2, current: 1, reason } => assert!(reason.contains("worse"), "{reason}"),
        other => panic!("expected the worse model to be kept out, got {other:?}"),
    }
    assert_eq!(reg.current_version(), Some(1));
    // the same model again is "not worse": promoted
    let same = Evaluators::fit(&train, &holdout, 0.5, "test");
    // the held-out calibration per skill key covers every held-out invocation once
    let per = &same.metrics.per_skill;
    assert_eq!(per.iter().map(|k| k.n).sum::<u64>(), holdout.invocations.len() as u64);
    assert_eq!(
        per.iter().map(|k| k.failures).sum::<u64>(),
        holdout.invocations.iter().filter(|i| i.failed).count() as u64
    );
    assert!(per.iter().any(|k| k.skill == "Pick" && k.failures > 0), "{per:?}");
    for k in per {
        assert!(k.beta_binomial > 0.0 && k.beta_binomial < 1.0, "{k:?}");
        assert_eq!(k.logistic.is_some(), same.classifier.is_some(), "{k:?}");
    }
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(reg_dir.join("v1/metrics.json")).unwrap()).unwrap();
    assert!(metrics["holdout"]["per_skill"].as_array().is_some_and(|a| !a.is_empty()), "{metrics}");
    let (d, _) = submit(&reg, same, &holdout).unwrap();
    assert_eq!(d, Decision::Promoted { version: 3, previous: Some(1) });
    // a second retrain while one holds the lock is refused
    let _held = reg.lock().unwrap();
    let err = rt.block_on(retrain(lake(), &reg_dir, &RetrainOptions { force: true, ..opts })).unwrap_err();
    assert!(err.to_string().contains("lock"), "{err}");
}

#[test]
fn a_registry_of_older_context_keys_is_refitted_without_new_data() {
    let rt = rt();
    let opts = RetrainOptions::default();
    let (_tmp, reg_dir) = first_retrain(&rt);
    // v1 as an earlier build wrote it: no `context_keys` field (its bands had one `9+`)
    let path = reg_dir.join("v1/model.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["context_keys"], serde_json::json!(evaluators::model::CONTEXT_KEYS));
    v.as_object_mut().unwrap().remove("context_keys");
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
    assert_eq!(evaluators::registry::load(&path).unwrap().context_keys, 1);
    // the lake has not changed, yet the stale keys are refitted
    let refit = rt.block_on(retrain(lake(), &reg_dir, &opts)).unwrap();
    assert!(refit.lines.iter().any(|l| l.contains("context keys v1")), "{:?}", refit.lines);
    assert!(matches!(refit.decision, Decision::Promoted { version: 2, .. }), "{:?}", refit.decision);
    // and then nothing is new
    let again = rt.block_on(retrain(lake(), &reg_dir, &opts)).unwrap();
    assert_eq!(again.decision, Decision::NothingNew { latest: 2 });
}

fn pull(w: &WorldConfig, arm: &str, cluttered: bool, rng: &mut ChaCha8Rng) -> (bool, f64) {
    let mc = w.motion(arm, cluttered);
    let s2 = (1.0 + mc.cv * mc.cv).ln();
    let ratio = LogNormal::new(mc.duration_factor.ln() - s2 / 2.0, s2.sqrt()).unwrap().sample(rng);
    (rng.random::<f64>() >= mc.p_fail, ratio)
}

#[test]
fn bandit_regret_grows_sublinearly_over_4000_pulls() {
    let w = WorldConfig::default_world();
    let arms = vec!["rrt_connect".to_string(), "bit_star".to_string()];
    let kappa = 0.5;
    for kind in ["thompson", "linucb"] {
        let mut ts = Thompson::new(&arms, kappa);
        let mut lu = LinUcb::new(&arms, kappa, 0.5);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut regret = vec![0.0f64];
        for _ in 0..4000 {
            let cluttered = rng.random::<f64>() < 0.4;
            let ctx = BanditContext { cluttered, near_structure: cluttered, layer: if cluttered { 5 } else { 1 } };
            let arm = if kind == "thompson" { ts.choose(&ctx, &mut rng) } else { lu.choose(&ctx) }.unwrap();
            let best = arms.iter().map(|a| w.transit_reward(a, cluttered, kappa)).fold(f64::MIN, f64::max);
            regret.push(regret.last().unwrap() + best - w.transit_reward(&arm, cluttered, kappa));
            let (success, ratio) = pull(&w, &arm, cluttered, &mut rng);
            let p = Pull { arm: &arm, ctx, success, ratio };
            ts.update(&p);
            lu.update(&p);
        }
        let r = |t: usize| regret[t];
        eprintln!(
            "{kind}: regret after 500 {:.2}, 1000 {:.2}, 2000 {:.2}, 4000 {:.2}",
            r(500),
            r(1000),
            r(2000),
            r(4000)
        );
        // a uniformly random choice loses ~0.1 per pull in each context; sublinear: each doubling
        // of the horizon adds much less than the previous span did
        assert!(r(4000) - r(2000) < 0.5 * (r(2000) - r(0)).max(1.0), "{kind}: not sublinear");
        assert!(r(4000) < 0.1 * 4000.0 * 0.1, "{kind}: regret {:.1} too close to random", r(4000));
    }
}

struct TestAdvisor(Advice);

impl replay::Advisor for TestAdvisor {
    fn transit_policy(&mut self, _: &replay::TransitQuery) -> Option<String> {
        None
    }
    fn correction_mm(&mut self, robot: &str, t: f64) -> [f64; 2] {
        self.0.correction(robot, t)
    }
    fn observe_offset(&mut self, robot: &str, t: f64, z: [f64; 2]) {
        self.0.observe_offset(robot, t, z)
    }
    fn name(&self) -> String {
        self.0.name()
    }
}

#[test]
fn the_corrector_cuts_misalignment_failures() {
    let data = rt().block_on(evaluators::data::load(lake(), query::AsOf::Latest)).unwrap();
    let (train, holdout) = data.split(0.2);
    let e = Evaluators::fit(&train, &holdout, 0.5, "test");
    assert!(e.metrics.corrector_rmse_mm < e.metrics.uncorrected_rmse_mm, "{:?}", e.metrics);
    // a world in which only misalignment fails, strongly
    let mut w = world().without_failures();
    w.failure.place_down.per_mm_offset = 0.1;
    w.failure.place_up.per_mm_offset = 0.1;
    let (graph, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (plan, _) =
        planner::plan(&graph, &cell, &d, &planner::StaticCostModel::default(), &planner::PlannerOptions::default())
            .unwrap();
    let (mut without, mut with) = (0u32, 0u32);
    for k in 0..60u32 {
        let spec = RunSpec { seed: 500 + u64::from(k), run_index: k % 25, mode: Mode::Tpg };
        let buf = || std::io::Cursor::new(Vec::new());
        without += replay::simulate(buf(), &graph, &d, &plan, &w, &spec).unwrap().failures;
        let mut adv = TestAdvisor(Advice::new(&e, BanditKind::Off, true, spec.seed));
        with += replay::simulate_with(buf(), &graph, &d, &plan, &w, &spec, &mut adv).unwrap().failures;
    }
    eprintln!("misalignment failures over 60 runs: {without} without the corrector, {with} with it");
    assert!(without >= 10, "the test world must produce misalignment: {without}");
    assert!(f64::from(with) < 0.5 * f64::from(without), "{with} vs {without}");
}

#[test]
fn the_planner_moves_off_a_worn_brick_when_an_alternative_exists() {
    let data = rt().block_on(evaluators::data::load(lake(), query::AsOf::Latest)).unwrap();
    let (train, holdout) = data.split(0.2);
    let mut e = Evaluators::fit(&train, &holdout, 0.5, "test");
    e.serving = evaluators::model::Serving::BetaBinomial; // the wear model feeds the Beta-Binomial path
    let (graph, cell) = bundled_graph();
    let d = bundled_design("hanger", &cell.library).unwrap();
    let mut opts = planner::PlannerOptions::default();
    opts.search.bricks_per_assignment = 3;
    let first = planner::plan(&graph, &cell, &d, &e, &opts).unwrap().0;
    let worn = first.steps[0].brick.clone();
    assert!(!worn.contains('#'), "step 1 takes a storage brick: {worn}");
    let p_before =
        first.actions.iter().find(|a| a.skill == "Pick" && a.brick.as_deref() == Some(&worn)).unwrap().p_fail;
    // the lake says this brick fails far more than its use count explains
    let w = e
        .wear
        .bricks
        .entry(evaluators::wear::WearModel::key(&d.name, &worn))
        .or_insert(evaluators::wear::BrickWear { picks: 0, failures: 0, last_uses: 0, serial: 0, residual: 0.0 });
    w.residual = 0.3;
    let second = planner::plan(&graph, &cell, &d, &e, &opts).unwrap().0;
    assert_ne!(second.steps[0].brick, worn, "the planner keeps the worn brick {worn}");
    assert!(second.steps.iter().all(|s| s.brick != worn), "the worn brick is used at another step");
    let p_after = second.actions.iter().find(|a| a.skill == "Pick" && a.step_index == 1).unwrap().p_fail;
    assert!(p_after < p_before + 0.3 - 0.05, "{p_after} vs {p_before}");
}

/// The bundled hanger planned with a check after every checkable action, and the training data
/// of `runs` of it simulated in `w` (seeds from `seed`, run indices `k % indices`).
fn checked_hanger_data(w: &WorldConfig, runs: u32, seed: u64, indices: u32) -> evaluators::data::TrainingData {
    let tmp = tempfile::tempdir().unwrap();
    let (graph, cell) = bundled_graph();
    let d = bundled_design("hanger", &cell.library).unwrap();
    let opts = planner::PlannerOptions { verify_threshold: Some(0.0), ..Default::default() };
    let (plan, _) = planner::plan(&graph, &cell, &d, &planner::StaticCostModel::default(), &opts).unwrap();
    assert!(
        plan.actions.iter().any(|a| a.skill == "DetectPick") && plan.actions.iter().any(|a| a.skill == "DetectPlace")
    );
    let mut files = vec![];
    for k in 0..runs {
        let p = tmp.path().join(format!("hanger-{k}.mcap"));
        let f = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
        let spec = RunSpec { seed: seed + u64::from(k), run_index: k % indices, mode: Mode::Tpg };
        replay::simulate(f, &graph, &d, &plan, w, &spec).unwrap();
        files.push(p);
    }
    let lake = tmp.path().join("lake").display().to_string();
    let rt = rt();
    rt.block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    rt.block_on(evaluators::data::load(&lake, query::AsOf::Latest)).unwrap()
}

#[test]
fn false_alarms_and_the_attempt_limit_are_recovered_from_logged_retries() {
    // runs with a check after every Pick, Place and Support: their retries show the checks'
    // false alarms, and the noticed failures that were not retried show the attempt limit
    let mut w = world();
    w.failure.pick.per_use = 0.02; // worn bricks: noticed pick failures often use up every attempt
                                   // a camera far from the prior's 5%, so that what the fit recovers is the logs' rate
    w.detection.perception_fpr = 0.12;
    let data = checked_hanger_data(&w, 150, 9000, 25);
    let (train, holdout) = data.split(0.0);
    let e = Evaluators::fit(&train, &holdout, 0.5, "test");
    assert_eq!(e.max_attempts, w.max_retries + 1, "attempt limit");
    assert_eq!(planner::CostModel::max_attempts(&e), Some(w.max_retries + 1));
    for check in ["DetectPick", "DetectPlace"] {
        let (n, k) = e.false_alarms[check];
        let p = e.p_false_alarm(check);
        eprintln!("{check}: {k} false alarms in {n} verified successes, estimate {p:.4}");
        assert!(n >= 400, "{check}: {n} verified successes");
        assert!((p - w.detection.perception_fpr).abs() < 0.02, "{check}: {p:.4} vs {}", w.detection.perception_fpr);
    }
    // an empty lake knows no limit (so no check is charged with aborts) and assumes the prior's
    // false-alarm rate
    let none = Evaluators::fit(&Default::default(), &Default::default(), 0.5, "test");
    assert_eq!(planner::CostModel::max_attempts(&none), None);
    assert!((none.p_false_alarm("DetectPick") - planner::assemble::CHECK_FALSE_ALARM).abs() < 1e-12);
    assert!((none.p_structure_false_alarm() - planner::assemble::CHECK_FALSE_ALARM).abs() < 1e-12);
    // a check no plan inserted starts from what the other perception checks showed, not the guess
    let mut only_place = none.clone();
    only_place.false_alarms.insert("DetectPlace".into(), e.false_alarms["DetectPlace"]);
    let pooled = only_place.p_false_alarm_pooled();
    assert!((pooled - only_place.p_false_alarm("DetectPlace")).abs() < 3e-3, "{pooled:.4}");
    assert!((only_place.p_false_alarm("DetectPick") - pooled).abs() < 1e-12);
    assert!((only_place.p_false_alarm("DetectPick") - w.detection.perception_fpr).abs() < 0.02);
}

#[test]
fn an_abort_on_false_alarms_alone_shows_the_attempt_limit() {
    // nothing ever fails and the checks raise many false alarms: every abort ends on a verified
    // success that was flagged once too often, and no noticed failure marks the limit
    let mut w = world();
    let f = &mut w.failure;
    (f.pick.base, f.pick.per_use) = (0.0, 0.0);
    (f.place_down.base, f.place_down.per_mm_offset, f.place_down.per_layer_unsupported) = (0.0, 0.0, 0.0);
    (f.place_up.base, f.place_up.per_mm_offset) = (0.0, 0.0);
    (f.support.base, f.handover.base) = (0.0, 0.0);
    for m in [&mut w.transit.rrt_connect, &mut w.transit.bit_star] {
        (m.free.p_fail, m.cluttered.p_fail) = (0.0, 0.0);
    }
    w.detection.perception_fpr = 0.4;
    let data = checked_hanger_data(&w, 30, 7000, 30);
    assert!(data.invocations.iter().all(|i| !i.failed), "a failure in a world where nothing fails");
    let aborted =
        data.runs.iter().filter(|r| r.reason.as_deref() == Some(schema::log::reason::ABORTED_AFTER_RETRIES)).count();
    assert!(aborted > 0, "no run aborted");
    let (train, holdout) = data.split(0.0);
    let e = Evaluators::fit(&train, &holdout, 0.5, "test");
    assert_eq!(e.max_attempts, w.max_retries + 1, "attempt limit from {aborted} aborted runs");
    assert!(e.max_attempts_logged, "the aborted runs show the limit itself");
    // without the aborted runs the retries only bound the limit from below
    let mut kept = train.clone();
    kept.runs.retain(|r| r.reason.as_deref() != Some(schema::log::reason::ABORTED_AFTER_RETRIES));
    let ids: std::collections::HashSet<String> = kept.runs.iter().map(|r| r.run_id.clone()).collect();
    kept.invocations.retain(|i| ids.contains(&i.run_id));
    let bound = Evaluators::fit(&kept, &holdout, 0.5, "test");
    assert!(!bound.max_attempts_logged);
    assert!((2..=w.max_retries + 1).contains(&bound.max_attempts), "lower bound {}", bound.max_attempts);
}

#[test]
fn a_steps_logged_prediction_matches_how_often_it_ends_unplaced() {
    // the meta invocation's outcome is whether its step ended placed, so its logged prediction
    // is the plan's p_unplaced (aborts plus defects no check finds), not the chance that some
    // action fails once (most such failures are noticed and retried)
    let mut w = world();
    w.failure.pick.per_use = 0.01; // worn bricks: pick failures the force check misses
    w.failure.place_down.base = 0.04;
    w.detection.pick_force_check = 0.5;
    let tmp = tempfile::tempdir().unwrap();
    let files = simulate_in(tmp.path(), &["hanger"], 150, 21_000, &w, &Default::default());
    let lake = tmp.path().join("lake").display().to_string();
    let rt = rt();
    rt.block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    let data = rt.block_on(evaluators::data::load(&lake, query::AsOf::Latest)).unwrap();
    let (train, holdout) = data.split(0.2);
    let e = Evaluators::fit(&train, &holdout, 0.5, "test");
    let (graph, cell) = bundled_graph();
    let d = bundled_design("hanger", &cell.library).unwrap();
    let opts = planner::PlannerOptions {
        verify_threshold: Some(0.002),
        verify_budget: Some(0.15),
        spares: true,
        ..Default::default()
    };
    let plan = planner::plan(&graph, &cell, &d, &e, &opts).unwrap().0;
    assert!(plan.actions.iter().any(|a| a.inserted), "the plan holds checks");
    for s in &plan.steps {
        let u = s.p_unplaced.expect("planned with p_unplaced");
        assert!((0.0..1.0).contains(&u), "step {}: p_unplaced {u}", s.step_index);
    }
    let checked = tmp.path().join("checked");
    std::fs::create_dir_all(&checked).unwrap();
    let mut files = vec![];
    for k in 0..300u32 {
        let p = checked.join(format!("hanger-{k}.mcap"));
        let f = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
        let spec = RunSpec { seed: 22_000 + u64::from(k), run_index: k % 25, mode: Mode::Tpg };
        replay::simulate(f, &graph, &d, &plan, &w, &spec).unwrap();
        files.push(p);
    }
    let lake2 = tmp.path().join("lake2").display().to_string();
    rt.block_on(ingest::ingest(&lake2, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    let ctx = rt.block_on(query::open(&lake2, &Default::default())).unwrap();
    let sql = "SELECT COUNT(*), SUM(predicted_p_fail), SUM(predicted_p_fail * (1 - predicted_p_fail)), \
               SUM(CASE WHEN outcome = 'success' THEN 0 ELSE 1 END) FROM invocations WHERE kind = 'meta'";
    let rows = ingest::lake::string_rows(&rt.block_on(query::run_sql(&ctx, sql, false)).unwrap()).unwrap();
    let num = |i: usize| rows[0][i].as_deref().unwrap().parse::<f64>().unwrap();
    let (n, expected, var, observed) = (num(0), num(1), num(2), num(3));
    // the chance that some action fails once, summed over the same started steps
    let p_fail: BTreeMap<u32, f64> = plan.steps.iter().map(|s| (s.step_index, s.p_fail)).collect();
    let sql = "SELECT step_index, COUNT(*) FROM invocations WHERE kind = 'meta' GROUP BY step_index";
    let started = ingest::lake::string_rows(&rt.block_on(query::run_sql(&ctx, sql, false)).unwrap()).unwrap();
    let once: f64 = started
        .iter()
        .map(|r| {
            p_fail[&r[0].as_deref().unwrap().parse::<u32>().unwrap()] * r[1].as_deref().unwrap().parse::<f64>().unwrap()
        })
        .sum();
    let sd = var.sqrt();
    eprintln!("{n} steps started: {observed} not placed, predicted {expected:.1} (sd {sd:.1}); some action failing once: {once:.1}");
    assert!(observed >= 10.0, "too few unplaced steps to judge: {observed}");
    assert!(
        (observed - expected).abs() <= 3.0 * sd + 0.25 * expected,
        "{observed} steps not placed, predicted {expected:.1} (sd {sd:.1})"
    );
    assert!(once > observed + 3.0 * sd, "the once-failing chance {once:.1} would also have fit {observed}");
}

/// Replacing worn bricks: the wear model lists the worn ones from the lake; once the world has
/// replaced them, the new bricks' logged `brick_serial` keeps their picks apart from the old
/// bricks', so the refit predicts them as new and no longer lists them.
#[test]
fn replaced_worn_bricks_are_refitted_as_new_bricks() {
    let tmp = tempfile::tempdir().unwrap();
    let mut w = world();
    w.wear.max_initial_uses = 40;
    w.failure.pick.per_use = 0.01;
    let rt = rt();
    let lake = tmp.path().join("lake").display().to_string();
    let fit = |files: &[PathBuf]| {
        rt.block_on(ingest::ingest(&lake, files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
        let data = rt.block_on(evaluators::data::load(&lake, query::AsOf::Latest)).unwrap();
        (evaluators::wear::WearModel::fit(&data.invocations), data)
    };
    let old = tmp.path().join("old");
    std::fs::create_dir_all(&old).unwrap();
    let (before, _) = fit(&simulate_in(&old, &["hanger"], 12, 100, &w, &Default::default()));
    let worn = before.worn("hanger", 0.2);
    assert!(!worn.is_empty(), "bricks at up to 40 + 12 uses are worn: {:?}", before.ranking());
    for (b, _) in &worn {
        w.wear.replaced.entry("hanger".into()).or_default().insert(b.clone(), 1);
    }
    let new = tmp.path().join("new");
    std::fs::create_dir_all(&new).unwrap();
    let (after, data) = fit(&simulate_in(&new, &["hanger"], 12, 200, &w, &Default::default()));
    for (b, p_old) in &worn {
        let e = &after.bricks[&evaluators::wear::WearModel::key("hanger", b)];
        let new_picks: Vec<&evaluators::data::Invocation> = data
            .invocations
            .iter()
            .filter(|i| {
                i.skill == "Pick" && !i.inserted && i.brick.as_deref() == Some(b.as_str()) && i.brick_serial == 1
            })
            .collect();
        assert!(!new_picks.is_empty(), "the new {b} was picked");
        assert_eq!((e.serial, e.picks), (1, new_picks.len() as u64), "{b}: the new brick's picks alone");
        assert_eq!(e.last_uses, new_picks.iter().map(|i| i.brick_uses).max().unwrap(), "{b}");
        assert!(e.last_uses < 12 + 4, "{b}: a new brick's count: {}", e.last_uses);
        let p_new = after.pick_p("hanger", Some(b));
        assert!(p_new < p_old - 0.05, "{b}: predicted {p_new:.3}, was {p_old:.3}");
    }
    let still: Vec<String> = after.worn("hanger", 0.2).into_iter().map(|x| x.0).collect();
    assert!(worn.iter().all(|(b, _)| !still.contains(b)), "replaced bricks listed worn again: {still:?}");
}

#[test]
fn recorded_replacements_make_the_serving_model_see_new_bricks_until_a_fit_does() {
    let rt = rt();
    let (_tmp, reg_dir) = first_retrain(&rt);
    let reg = evaluators::registry::Registry::open(&reg_dir).unwrap();
    let fitted = reg.load(1).unwrap();
    let (key, p_old, ..) = fitted.wear.ranking().into_iter().find(|r| r.2 > 0).expect("a picked brick");
    let (design, brick) = key.split_once('/').unwrap();
    assert!(reg.replacements().unwrap().is_empty());
    let serials = reg
        .record_replacements(&[(design.into(), brick.into(), None), ("tower".into(), "b_never".into(), Some(4))])
        .unwrap();
    assert_eq!(serials, [1, 4], "the next serial after the fitted 0; an explicit one as given");
    // every way of naming the serving model applies the record; the version as fitted does not
    let v1 = reg_dir.join("v1");
    for path in [reg_dir.clone(), reg_dir.join("current"), v1.clone(), v1.join("model.json")] {
        let e = evaluators::registry::load(&path).unwrap();
        let w = &e.wear.bricks[&key];
        assert_eq!((w.serial, w.picks), (1, 0), "{}", path.display());
        assert_eq!(e.wear.pick_p(design, Some(brick)), e.wear.pick_p_at(design, None, 0.0));
        assert!(e.wear.pick_p(design, Some(brick)) < p_old, "{}", path.display());
    }
    assert_eq!(reg.load(1).unwrap(), fitted);
    // a second replacement counts on; a lower explicit serial does not lower the record
    assert_eq!(reg.record_replacements(&[(design.into(), brick.into(), None)]).unwrap(), [2]);
    reg.record_replacements(&[(design.into(), brick.into(), Some(1))]).unwrap();
    assert_eq!(reg.replacements().unwrap()[design][brick], 2);
    // while a retrain holds the lock a record is refused (try again), and nothing is lost
    let lock = reg.lock().unwrap();
    let err = reg.record_replacements(&[(design.into(), brick.into(), None)]).unwrap_err();
    assert!(matches!(err, evaluators::registry::RegistryError::Locked(_)), "{err}");
    drop(lock);
    assert_eq!(reg.replacements().unwrap()[design][brick], 2);
}
