//! The simulated cell: determinism, failure picture, logs readable by our reader.

use planner::{plan, PlannerOptions, StaticCostModel};
use replay::{simulate, Mode, RunSpec, WorldConfig};
use schema::format::{bundled_design, bundled_graph};
use schema::load::{self, InputSpec};
use std::io::Cursor;
use std::path::Path;

fn notice(msg: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "NOTICE: {msg}");
}

fn run_bytes(
    g: &schema::graph::SkillGraph,
    d: &schema::design::Design,
    p: &schema::plan::Plan,
    seed: u64,
    mode: Mode,
) -> (Vec<u8>, replay::RunResult) {
    let mut buf = Cursor::new(Vec::new());
    let r = simulate(&mut buf, g, d, p, &WorldConfig::default_world(), &RunSpec { seed, run_index: 0, mode }).unwrap();
    (buf.into_inner(), r)
}

#[test]
fn same_seed_same_bytes_different_seed_different_bytes() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("hanger", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    for mode in [Mode::Sequential, Mode::Tpg] {
        let (a, ra) = run_bytes(&g, &d, &p, 11, mode);
        let (b, _) = run_bytes(&g, &d, &p, 11, mode);
        assert_eq!(a, b, "{mode:?}: byte-identical for the same seed");
        let (c, _) = run_bytes(&g, &d, &p, 12, mode);
        assert_ne!(a, c);
        assert!(ra.messages > 1000);
    }
}

#[test]
fn logs_summarize_consistently_with_the_result() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for seed in 0..6 {
        let path = dir.path().join(format!("r{seed}.mcap"));
        let f = std::fs::File::create(&path).unwrap();
        let r = simulate(
            std::io::BufWriter::new(f),
            &g,
            &d,
            &p,
            &WorldConfig::default_world(),
            &RunSpec { seed, run_index: 0, mode: Mode::Tpg },
        )
        .unwrap();
        let s = schema::logread::summarize(&path).unwrap();
        assert!(s.report.complete && s.report.problems.is_empty() && s.bad_payloads.is_empty(), "{:?}", s.report);
        let ev = s.run_end_event.clone().unwrap();
        assert_eq!(ev.survival_length, Some(r.survival_length));
        assert_eq!(ev.outcome, Some(r.outcome));
        assert_eq!(s.atomic_ended() as u32, r.attempts);
        let failed: u64 = s.ended.iter().filter(|((k, o), _)| k == "atomic" && o == "failure").map(|(_, n)| *n).sum();
        assert_eq!(failed as u32, r.failures);
        assert!(s.channels.iter().any(|c| c.schema_name == "foxglove.JointStates"));
        assert!(s.attachments.iter().any(|a| a.0 == "world.json"));
    }
}

fn picture(
    name: &str,
    g: &schema::graph::SkillGraph,
    d: &schema::design::Design,
    p: &schema::plan::Plan,
    runs: u64,
) -> (f64, f64) {
    let mut ok = 0;
    let mut surv = 0.0;
    for seed in 0..runs {
        let mut buf = Cursor::new(Vec::new());
        let r = simulate(
            &mut buf,
            g,
            d,
            p,
            &WorldConfig::default_world(),
            &RunSpec { seed, run_index: seed as u32 % 5, mode: Mode::Tpg },
        )
        .unwrap();
        ok += (r.outcome == schema::log::Outcome::Success) as u32;
        surv += r.survival_length as f64;
    }
    let rate = ok as f64 / runs as f64;
    let mean = surv / runs as f64;
    notice(&format!("{name}: {ok}/{runs} succeeded, mean survival {mean:.1} of {} steps", d.task.steps.len()));
    (rate, mean)
}

#[test]
fn baseline_plans_fail_like_table_one_and_small_designs_mostly_succeed() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let (rate, _) = picture("tower", &g, &d, &p, 40);
    assert!(rate >= 0.6, "a small design mostly succeeds: {rate}");
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/aidf");
    if !src.join("skillgraph.json").is_file() {
        notice("../shared/aidf not found; faucet/fish_high failure picture skipped");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let lego = tmp.path().join("config/lego_tasks");
    copy_dir(&src, &lego);
    for (name, max_rate) in [("faucet", 0.5), ("fish_high", 0.25)] {
        let l = load::load(&InputSpec {
            aidf_root: Some(tmp.path().to_path_buf()),
            graph: None,
            design: Some(name.into()),
        })
        .unwrap();
        let d = l.design.unwrap();
        let (p, _) = plan(&l.graph, &l.cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
        let (rate, surv) = picture(name, &l.graph, &d, &p, 40);
        assert!(rate <= max_rate, "{name}: many runs fail before the end ({rate})");
        assert!(surv < d.task.steps.len() as f64 * 0.85, "{name}: mean survival {surv}");
        assert!(surv >= 3.0, "{name}: but not immediately ({surv})");
    }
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
