//! End-to-end tests of the `skillbase` binary.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn skillbase(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skillbase"))
        .args(args)
        .env_remove("AIDF_PROJECT_ROOT")
        .output()
        .expect("run skillbase")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn shared_aidf() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/aidf");
    if p.join("skillgraph.json").is_file() {
        Some(p)
    } else {
        notice("../shared/aidf not found; AIDF CLI tests skipped");
        None
    }
}

/// A scripted example run of a bundled design with its plan attached (fast, deterministic).
fn demo(dir: &Path, design: &str) -> PathBuf {
    let (g, cell) = schema::format::bundled_graph();
    let d = schema::format::bundled_design(design, &cell.library).unwrap();
    let (plan, _) =
        planner::plan(&g, &cell, &d, &planner::StaticCostModel::default(), &planner::PlannerOptions::default())
            .unwrap();
    let path = dir.join(format!("example-{design}-seed1.mcap"));
    let opts = schema::example::ExampleOptions {
        rate_hz: 50,
        plan: Some((plan.plan_id.clone(), serde_json::to_value(&plan).unwrap())),
        ..Default::default()
    };
    schema::example::write_example(std::io::BufWriter::new(std::fs::File::create(&path).unwrap()), &g, &d, &opts)
        .unwrap();
    path
}

#[test]
fn demo_closes_the_loop_and_the_registry_drives_plan_simulate_and_retrain() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_skillbase")).args(args).current_dir(dir.path()).output().unwrap()
    };
    // 6 runs: enough failed picks in the baseline for a wear trend (the maintenance list below)
    let o = run(&["demo", "--quick", "--runs", "6", "--designs", "tower,hanger"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    for row in ["tower      before", "tower      after1", "hanger     before", "hanger     after1"] {
        assert!(t.contains(row), "missing Table I row {row:?}: {t}");
    }
    // beside each round's measured success, its plan's own prediction (every step placed)
    assert!(t.lines().any(|l| l.starts_with("design") && l.contains("success  planned")), "{t}");
    for row in t.lines().filter(|l| l.starts_with("tower ") && l.contains("evaluators/")) {
        let cells: Vec<&str> = row.split_whitespace().collect();
        let planned: f64 = cells[4].trim_end_matches('%').parse().unwrap_or_else(|_| panic!("planned in {row:?}"));
        assert!((0.0..=100.0).contains(&planned), "{row}");
    }
    // v1 saw no alarm: the looks it plans are starred (their false alarms planned as free) and
    // what those alarms cost is measured below the table
    let starred: Vec<&str> = t
        .lines()
        .filter(|l| l.contains("evaluators/v1"))
        .filter(|l| l.split_whitespace().nth(9).is_some_and(|c| c.ends_with("%*")))
        .collect();
    assert!(!starred.is_empty(), "an after1 plan with looks, planned without a known pause: {t}");
    for row in starred {
        let name = row.split_whitespace().next().unwrap();
        let measured = format!("  {name} after1: ");
        assert!(t.lines().any(|l| l.starts_with(&measured) && l.contains("s per run")), "{measured:?} in {t}");
    }
    assert!(t.contains("round 0: retrain: promoted v1 to current"), "{t}");
    assert!(t.contains("evaluators/v1"), "the improved round plans with v1: {t}");
    assert!(t.contains("per-skill failure probability: estimate"), "{t}");
    // one improved round is the learning round alone: said to be too few to judge, with an
    // interval that holds its rate
    let pooled =
        t.lines().find(|l| l.trim_start().starts_with("tower") && l.contains("the learning round only")).unwrap();
    let nums: Vec<f64> = pooled
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter(|x| !x.is_empty() && *x != ".")
        .filter_map(|x| x.parse().ok())
        .collect();
    // [s, n, pct, lo, hi]
    assert_eq!(nums[1], 6.0, "{pooled}");
    assert!((nums[2] - 100.0 * nums[0] / nums[1]).abs() < 0.06, "{pooled}");
    assert!(nums[3] <= nums[2] && nums[2] <= nums[4], "{pooled}");
    // the loop judged: baseline, learning round and the two reference policies on the same seeds,
    // each with its throughput
    for policy in ["baseline", "learning (after1)", "ref: no checks", "ref: every check"] {
        let row = t.lines().find(|l| l.trim_start().starts_with("tower") && l.contains(policy));
        let row = row.unwrap_or_else(|| panic!("no judged row {policy:?}: {t}"));
        assert!(row.contains("/6 = ") && row.contains('×'), "{row}");
    }
    assert!(t.contains("too few to judge"), "{t}");
    assert!(t.contains("world: the bundled world (reset after a failed run: 120 s)"), "{t}");
    assert!(t.contains("cumulative regret"), "{t}");
    let report = std::fs::read_to_string(dir.path().join("skillbase-demo/report.html")).unwrap();
    assert!(report.contains("<svg") && report.contains("Table I analog"), "{report}");
    assert!(report.contains("Throughput per round") && report.contains("ref: every check"), "{report}");
    // the runs of the improved round name the evaluator version they were planned with
    let o = run(&[
        "sql",
        "SELECT evaluator_version, count(*) AS n FROM runs GROUP BY evaluator_version ORDER BY evaluator_version",
        "--lake",
        "skillbase-demo/lake",
        "--format",
        "csv",
    ]);
    let t = text(&o);
    assert!(t.contains(",12") && t.contains("evaluators/v1,12"), "{t}");
    let current = dir.path().join("skillbase-demo/registry/current");
    assert!(current.join("model.json").is_file());
    // the registry plans: fitted cost model, checks inserted
    let o = run(&["plan", "--design", "hanger", "--evaluators", "skillbase-demo/registry"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("cost model evaluators/v"), "{t}");
    // beside the chosen checks, the two reference policies' predictions
    for policy in ["chosen", "no checks", "every check"] {
        assert!(t.lines().any(|l| l.trim_start().starts_with(policy) && l.contains('%')), "{policy}: {t}");
    }
    // … and executes with the bandit and the corrector
    let o = run(&[
        "simulate",
        "--design",
        "tower",
        "--runs",
        "2",
        "--evaluators",
        "skillbase-demo/registry/current",
        "--out",
        "sim-ev",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    // the operator's maintenance list: every picked brick is past 0, most worn first; a replaced
    // brick is recorded with its next serial and is new (off the list) for the serving evaluators
    let worn = |design: &str| {
        let o =
            run(&["maintain", "worn", "--evaluators", "skillbase-demo/registry", "--above", "0", "--design", design]);
        let t = text(&o);
        assert!(o.status.success(), "{t}");
        assert!(t.contains("use limit:"), "{t}");
        t.lines()
            .filter(|l| l.starts_with(design))
            .map(|l| l.split_whitespace().nth(1).unwrap().to_string())
            .collect::<Vec<_>>()
    };
    let listed = worn("tower");
    assert!(listed.len() >= 2, "{listed:?}");
    let o = run(&["maintain", "replace", "--registry", "skillbase-demo/registry", "--design", "tower", &listed[0]]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains(&format!("tower/{}: replaced by a new brick, serial 1", listed[0])), "{t}");
    assert_eq!(worn("tower"), listed[1..], "the new brick is off the list, the others stay");
    let o = run(&["maintain", "replace", "--registry", "skillbase-demo/registry", "--design", "tower", &listed[0]]);
    assert!(text(&o).contains("serial 2"), "{}", text(&o));
    let o = run(&["maintain", "worn", "--evaluators", "skillbase-demo/registry", "--above", "1.5"]);
    assert!(!o.status.success() && text(&o).contains("--above 1.5"), "{}", text(&o));
    // nothing new since the demo's last retrain: no new version, exit 0
    let versions = || std::fs::read_dir(dir.path().join("skillbase-demo/registry")).unwrap().count();
    let before = versions();
    let o = run(&["retrain", "--lake", "skillbase-demo/lake", "--registry", "skillbase-demo/registry"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("nothing new since v"), "{t}");
    assert_eq!(versions(), before);
    // a missing lake is an error naming it, not an empty model
    let o = run(&["retrain", "--lake", "no-such-lake", "--registry", "reg2"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no-such-lake"), "{}", text(&o));
    // a second demo clears its own directory and runs again
    let o = run(&["demo", "--quick", "--runs", "2", "--designs", "tower"]);
    assert!(o.status.success(), "{}", text(&o));
}

/// The block24 deadlock: the baseline logs no structure look, so the looks' false-alarm rate rests
/// on its prior alone. Priced optimistically until measured, the learning round plans looks
/// (its overhead is starred: looks planned before any alarm was logged), and a world file the
/// tests never saw names itself in the output.
#[test]
fn the_learning_round_explores_looks_the_baseline_never_measured() {
    let dir = tempfile::tempdir().unwrap();
    let mut world = replay::WorldConfig::default_world();
    world.reset_s = 300.0;
    std::fs::write(dir.path().join("slow-reset.json"), serde_json::to_string_pretty(&world).unwrap()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_skillbase"))
        .args(["demo", "--quick", "--runs", "4", "--designs", "block24", "--no-cameras", "--world", "slow-reset.json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("world: slow-reset.json (reset after a failed run: 300 s)"), "{t}");
    let before = t.lines().find(|l| l.starts_with("block24 ") && l.contains("before")).unwrap();
    assert_eq!(before.split_whitespace().nth(8), Some("0"), "no checks in the baseline: {before}");
    let after = t.lines().find(|l| l.starts_with("block24 ") && l.contains("after1")).unwrap();
    let overhead = after.split_whitespace().nth(9).unwrap();
    assert!(overhead.ends_with("%*"), "looks planned on the prior alone: {after}");
    assert!(t.contains("AnomalyCheck false alarm"), "{t}");
}

/// In a cell of worn storage the demo's improved round follows the maintenance rule it prints:
/// no brick starts a pick at the fitted use limit, and the swapped bricks log `brick_serial`.
#[test]
fn demo_swaps_bricks_at_the_fitted_use_limit_in_a_worn_cell() {
    let dir = tempfile::tempdir().unwrap();
    let mut world = replay::WorldConfig::default_world();
    world.wear.max_initial_uses = 30;
    world.failure.pick.per_use = 0.008;
    std::fs::write(dir.path().join("worn.json"), serde_json::to_string_pretty(&world).unwrap()).unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_skillbase")).args(args).current_dir(dir.path()).output().unwrap()
    };
    let args =
        ["demo", "--quick", "--runs", "6", "--designs", "tower", "--world", "worn.json", "--replace-above", "0.1"];
    let o = run(&args);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let rule = t.lines().find(|l| l.contains("maintenance rule for round 1")).unwrap_or_else(|| panic!("{t}"));
    let limit: i64 = rule
        .split("swap each brick at ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("a use limit in {rule:?}"));
    assert!((2..=30).contains(&limit), "{rule}");
    let after = t.lines().find(|l| l.starts_with("tower ") && l.contains("after1")).unwrap();
    let new: u32 = after.split_whitespace().rev().nth(1).unwrap().parse().unwrap();
    assert!(new > 0, "bricks replaced for round 1: {after}");
    let sql = |q: &str| {
        let o = run(&["sql", q, "--lake", "skillbase-demo/lake", "--format", "csv"]);
        let t = text(&o);
        assert!(o.status.success(), "{t}");
        t.lines().nth(1).unwrap().trim().parse::<i64>().unwrap_or_else(|_| panic!("{q}: {t}"))
    };
    let improved = "FROM invocations i JOIN runs r ON i.run_id = r.run_id WHERE r.evaluator_version = 'evaluators/v1' \
                    AND i.skill = 'Pick' AND i.attempt = 0";
    let most = sql(&format!("SELECT max(i.brick_uses) {improved}"));
    assert!(most < limit, "a first pick at {most} uses, the limit is {limit}");
    assert!(sql(&format!("SELECT count(*) {improved} AND i.context LIKE '%brick_serial%'")) > 0);
    let before = "FROM invocations i JOIN runs r ON i.run_id = r.run_id WHERE r.evaluator_version IS NULL \
                  AND i.skill = 'Pick' AND i.attempt = 0";
    assert!(sql(&format!("SELECT max(i.brick_uses) {before}")) >= limit, "the baseline round picked worn bricks");
}

#[test]
fn validate_bundled_graph_and_designs() {
    let o = skillbase(&["graph", "validate"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("bundled design \"hanger\""), "{t}");
}

#[test]
fn validate_rejects_a_broken_design_naming_file_path_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.design.json");
    let src =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("schema/data/designs/tower.design.json"))
            .unwrap();
    std::fs::write(&bad, src.replacen("\"brick\": 2", "\"brick\": 99", 1).replacen("\"z\": 2", "\"z\": 0", 1)).unwrap();
    let o = skillbase(&["graph", "validate", bad.to_str().unwrap()]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    let name = bad.display().to_string();
    assert!(t.contains(&format!("error: {name}: steps[0].brick = 99: no such brick type")), "{t}");
    assert!(t.contains(&format!("error: {name}: steps[1].z = 0: layer must be")), "{t}");
    assert!(t.contains("1 failed; 2 error(s)"), "{t}");
}

#[test]
fn validate_accepts_every_shared_aidf_file_and_root() {
    let Some(aidf) = shared_aidf() else { return };
    let mut args: Vec<String> = vec!["graph".into(), "validate".into()];
    for dir in ["assembly_tasks", "env_setup"] {
        for e in std::fs::read_dir(aidf.join(dir)).unwrap() {
            args.push(e.unwrap().path().display().to_string());
        }
    }
    args.push(aidf.join("skillgraph.json").display().to_string());
    let o = skillbase(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", text(&o));
    // the flat copy itself works as --aidf-root too
    let o = skillbase(&["graph", "show", "--aidf-root", aidf.to_str().unwrap(), "--design", "fish_high"]);
    assert!(o.status.success(), "{}", text(&o));
    // the same files laid out as an AIDF checkout, validated through --aidf-root
    let tmp = tempfile::tempdir().unwrap();
    let lego = tmp.path().join("config/lego_tasks");
    copy_dir(&aidf, &lego);
    let o = skillbase(&["graph", "validate", "--aidf-root", tmp.path().to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("5 file(s): 5 ok"), "{t}");
    let o = skillbase(&["graph", "show", "--aidf-root", tmp.path().to_str().unwrap(), "--design", "fish_high"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("design \"fish_high\": 29 steps"), "{t}");
    assert!(t.contains("PickHandoverAndPlace"), "{t}");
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

#[test]
fn show_and_dot_print_the_graph() {
    let o = skillbase(&["graph", "show", "--design", "overhang"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("Pick            → Place-Down      via holding(robot, brick)"), "{t}");
    assert!(t.contains("PickAndPlaceWithSupport"), "{t}");
    let o = skillbase(&["graph", "dot"]);
    let t = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(t.starts_with("digraph") && t.contains("\"Pick\" -> \"Place-Down\""), "{t}");
}

#[test]
fn inspect_reports_complete_and_truncated_files() {
    let dir = tempfile::tempdir().unwrap();
    let run = demo(dir.path(), "tower");
    let o = skillbase(&["inspect", run.to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("complete") && t.contains("outcome success  survival 4 / 4 bricks"), "{t}");
    assert!(t.contains("foxglove.JointStates"), "{t}");
    assert!(t.contains("atomic  success      20"), "{t}");
    assert!(t.contains("plan.json"), "the plan is attached: {t}");
    let bytes = std::fs::read(&run).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let o = skillbase(&["inspect", cut.to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "a truncated file is summarized, not an error: {t}");
    assert!(t.contains("TRUNCATED"), "{t}");
    assert!(t.contains("run end not recorded"), "{t}");
    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an mcap file at all").unwrap();
    let o = skillbase(&["inspect", garbage.to_str().unwrap()]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("CORRUPT at byte 0"), "{t}");
}

/// The independent Python `mcap` reader opens a recorded file, every channel has its schema and
/// every payload validates against it. Needs a Python with `mcap` and `jsonschema`: set
/// SKILLBASE_PYTHON (CI does, see .ci/run); SKILLBASE_REQUIRE_PYTHON=1 turns a skip into a failure.
#[test]
fn python_mcap_reader_validates_every_payload() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    // a simulated run writes every channel, the camera's included
    let run = testkit::Simulation::new(&["hanger"], 1).files(dir.path()).remove(0);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/check_mcap.py");
    let o = Command::new(&python).arg(&script).arg(&run).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{}{}", out, String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["profile"], "skillbase");
    let schemas: Vec<String> =
        v["schemas"].as_array().unwrap().iter().map(|s| s.as_str().unwrap().to_string()).collect();
    for s in schema::log::CHANNELS {
        assert!(schemas.contains(&s.schema_name.to_string()), "{} missing from {schemas:?}", s.schema_name);
    }
    // the independent reader counts exactly what ours counts, channel by channel
    let ours = schema::logread::summarize(&run).unwrap();
    for c in &ours.channels {
        assert_eq!(v["counts"][&c.topic], c.messages, "{}", c.topic);
    }
    assert_eq!(v["counts"].as_object().unwrap().len(), ours.channels.len());
    assert_eq!(v["metadata"]["skillbase.run"]["design"], "hanger");
    assert_eq!(v["attachments"], serde_json::json!(["plan.json", "skill_graph.json", "task.json", "world.json"]));
}

/// Prints a skip notice past the test harness's output capture (so it shows in CI logs).
fn notice(msg: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "NOTICE: {msg}");
}

#[test]
fn plan_prints_the_table_and_writes_plan_tpg_and_aidf_files() {
    let dir = tempfile::tempdir().unwrap();
    let (plan, aidf, dot) =
        (dir.path().join("plan.json"), dir.path().join("skillplan.json"), dir.path().join("tpg.dot"));
    let o = skillbase(&[
        "plan",
        "--design",
        "hanger",
        "--out",
        plan.to_str().unwrap(),
        "--aidf-out",
        aidf.to_str().unwrap(),
        "--tpg-dot",
        dot.to_str().unwrap(),
        "--tpg",
    ]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("PickHandoverAndPlace") && t.contains("makespan: sequential"), "{t}");
    assert!(
        t.contains("coupling") && t.contains("establishes holding(right_arm, brick)")
            || t.contains("establishes holding(left_arm, brick)"),
        "{t}"
    );
    let p: schema::plan::Plan = serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    assert_eq!(p.steps.len(), 4);
    let a: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&aidf).unwrap()).unwrap();
    assert_eq!(a["actions"].as_array().unwrap().len(), p.actions.len());
    assert!(std::fs::read_to_string(&dot).unwrap().starts_with("digraph"));
    // a design that cannot be planned: exit 1 and the reason
    let bad = dir.path().join("float.design.json");
    let src =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("schema/data/designs/tower.design.json"))
            .unwrap();
    let v: serde_json::Value = serde_json::from_str(&src).unwrap();
    let mut v = v.clone();
    v["steps"][1]["x"] = 40.into();
    std::fs::write(&bad, v.to_string()).unwrap();
    let o = skillbase(&["plan", "--design", bad.to_str().unwrap()]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("no plan: step 2: the 2x4 brick would float"), "{t}");
}

#[test]
fn simulate_then_replay_passes_and_a_modified_log_fails() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("runs");
    let o = skillbase(&["simulate", "--design", "tower", "--runs", "3", "--seed", "5", "--out", out.to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("summary: 3 runs"), "{t}");
    let files: Vec<PathBuf> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 3, "{files:?}");
    assert!(files.iter().all(|f| f.extension().unwrap() == "mcap"), "no .partial left behind: {files:?}");
    let args: Vec<&str> = std::iter::once("replay").chain(files.iter().map(|f| f.to_str().unwrap())).collect();
    let o = skillbase(&args);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert_eq!(t.matches("(byte-identical)").count(), 3, "{t}");
    let args: Vec<&str> =
        ["replay", "--reconstruct"].into_iter().chain(files.iter().map(|f| f.to_str().unwrap())).collect();
    let o = skillbase(&args);
    assert!(o.status.success(), "the state rebuilt from the log agrees with every logged pre-condition: {}", text(&o));
    // same seed again: byte-identical files
    let out2 = dir.path().join("again");
    assert!(skillbase(&[
        "simulate",
        "--design",
        "tower",
        "--runs",
        "3",
        "--seed",
        "5",
        "--out",
        out2.to_str().unwrap()
    ])
    .status
    .success());
    for f in &files {
        assert_eq!(
            std::fs::read(f).unwrap(),
            std::fs::read(out2.join(f.file_name().unwrap())).unwrap(),
            "{}",
            f.display()
        );
    }
    // a modified log fails the replay
    let mut bytes = std::fs::read(&files[0]).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x20;
    let bad = dir.path().join("modified.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let o = skillbase(&["replay", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("FAIL"), "{}", text(&o));
}

#[test]
fn python_mcap_reader_validates_a_simulated_run() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    // planned with every perception check the hook knows, so the run logs the wrist classifiers'
    // and the third-view camera's readings too
    let plan = dir.path().join("plan.json");
    let o = skillbase(&["plan", "--design", "hanger", "--verify-threshold", "0", "--out", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.path().join("runs");
    let o = skillbase(&[
        "simulate",
        "--design",
        "hanger",
        "--plan",
        plan.to_str().unwrap(),
        "--runs",
        "1",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let run = std::fs::read_dir(&out).unwrap().next().unwrap().unwrap().path();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/check_mcap.py");
    let o = Command::new(&python).arg(&script).arg(&run).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{}{}", out, String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert!(v["schemas"].as_array().unwrap().iter().any(|s| s == "foxglove.JointStates"));
    assert!(v["counts"]["/robot/left_arm/joint_states"].as_u64().unwrap() > 100);
    assert!(v["attachments"].as_array().unwrap().iter().any(|a| a == "world.json"));
    let perception: u64 = v["counts"]
        .as_object()
        .unwrap()
        .iter()
        .filter(|(topic, _)| topic.ends_with("/perception"))
        .map(|(_, n)| n.as_u64().unwrap())
        .sum();
    let plan: schema::plan::Plan = serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let checks = plan.actions.iter().filter(|a| a.inserted).count() as u64;
    assert!(plan.actions.iter().any(|a| a.skill == "AnomalyCheck"), "the plan has structure checks");
    assert!(perception >= checks, "{perception} perception messages for {checks} checks");
}

#[test]
fn execute_runs_aidf_skill_plans_with_their_quirks() {
    let dir = tempfile::tempdir().unwrap();
    // our own export of a bundled design, then AIDF's quirks applied to it
    let exported = dir.path().join("skillplan.json");
    assert!(skillbase(&["plan", "--design", "hanger", "--aidf-out", exported.to_str().unwrap()]).status.success());
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&exported).unwrap()).unwrap();
    let actions = v["actions"].as_array_mut().unwrap();
    let n = actions.len();
    // a 6-entry joint vector, a relative-time trajectory with robot_id −1, and a goal-less action
    let q6: Vec<serde_json::Value> = actions[0]["goal"]["joint_positions"].as_array().unwrap()[..6].to_vec();
    actions[0]["goal"]["joint_positions"] = serde_json::Value::Array(q6.clone());
    actions[0]["trajectory"] = serde_json::json!({"robot_id": -1, "times": [0.5, 1.25], "points": [{"t": 0.5, "joint_positions": q6}, {"t": 1.25, "joint_positions": q6}]});
    actions[2].as_object_mut().unwrap().remove("goal");
    std::fs::write(&exported, serde_json::to_string(&v).unwrap()).unwrap();
    let out = dir.path().join("run.mcap");
    let o = skillbase(&["execute", "--aidf-plan", exported.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains(&format!("{n} actions")), "{t}");
    let s = schema::logread::summarize(&out).unwrap();
    assert!(s.report.complete);
    assert!(s.started > 0);
    assert!(skillbase(&["replay", out.to_str().unwrap()]).status.success());
    // the real sample from AIDF, when ../shared is there
    let Some(aidf) = shared_aidf() else { return };
    let out = dir.path().join("sample.mcap");
    let o = skillbase(&[
        "execute",
        "--aidf-plan",
        aidf.join("skillplan_sample.json").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("3 meta skills, 15 actions"), "{t}");
    // a broken file: a clear error naming the field
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"schema": "aidf.skillplan", "actions": [{"skill": {"name": "Pick"}}]}"#).unwrap();
    let o = skillbase(&[
        "execute",
        "--aidf-plan",
        bad.to_str().unwrap(),
        "--out",
        dir.path().join("x.mcap").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("actions[0].meta_skill.name: missing"), "{}", text(&o));
}

/// The Python with `mcap` and `jsonschema` (SKILLBASE_PYTHON, else python3), or None with a
/// notice; SKILLBASE_REQUIRE_PYTHON=1 turns a missing one into a failure.
fn python() -> Option<String> {
    let python = std::env::var("SKILLBASE_PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = Command::new(&python).args(["-c", "import mcap, jsonschema"]).output();
    if probe.as_ref().is_ok_and(|o| o.status.success()) {
        return Some(python);
    }
    assert!(
        std::env::var("SKILLBASE_REQUIRE_PYTHON").is_err(),
        "SKILLBASE_REQUIRE_PYTHON is set but {python} lacks mcap/jsonschema"
    );
    notice(&format!("{python} lacks the mcap/jsonschema packages; Python reader test skipped"));
    None
}

/// `bench --dir` clears what is in its directory: a directory it did not make, holding a user's
/// file, is refused and left as it was (it used to be deleted whole).
#[test]
fn bench_refuses_a_directory_it_did_not_make() {
    let dir = tempfile::tempdir().unwrap();
    let mine = dir.path().join("notes.txt");
    std::fs::write(&mine, "a user's file").unwrap();
    let d = dir.path().display().to_string();
    for cmd in ["query", "export", "ingest"] {
        let o = skillbase(&["bench", cmd, "--dir", &d]);
        assert!(!o.status.success(), "bench {cmd}: {}", text(&o));
        assert!(text(&o).contains("not a bench directory") && text(&o).contains(&d), "{}", text(&o));
        assert_eq!(std::fs::read_to_string(&mine).unwrap(), "a user's file", "bench {cmd} touched it");
    }
}
