//! The simulated cell: determinism, failure picture, logs readable by our reader.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use planner::{plan, PlannerOptions, StaticCostModel};
use replay::{simulate, Mode, RunSpec, WorldConfig};
use schema::format::{bundled_design, bundled_graph};
use schema::load::{self, InputSpec};
use std::collections::BTreeMap;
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
        // failure statistics over many runs: no pixels needed
        let r = simulate(
            &mut buf,
            g,
            d,
            p,
            &WorldConfig::default_world().without_cameras(),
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

/// Simulates `runs` runs of `p` in `world`; returns (successes, repairs, the log texts of all runs,
/// structure-check durations, survival of successful runs == steps).
fn structure_picture(
    g: &schema::graph::SkillGraph,
    d: &schema::design::Design,
    p: &schema::plan::Plan,
    world: &WorldConfig,
    runs: u64,
) -> (u32, u32, Vec<String>, Vec<f64>) {
    let (mut ok, mut repairs, mut logs, mut check_s) = (0, 0, vec![], vec![]);
    for seed in 0..runs {
        let mut buf = Cursor::new(Vec::new());
        let r =
            simulate(&mut buf, g, d, p, world, &RunSpec { seed, run_index: seed as u32 % 5, mode: Mode::Tpg }).unwrap();
        if r.outcome == schema::log::Outcome::Success {
            ok += 1;
            assert_eq!(r.survival_length, r.steps_total, "a successful run placed every brick without a defect");
        }
        repairs += r.repairs;
        let mut starts = std::collections::HashMap::new();
        // (first-attempt start times, alarm pause windows) of this run, in ns
        let (mut first_starts, mut pauses) = (vec![], vec![]);
        let repair_ns = (world.detection.repair_s * 1e9) as u64;
        schema::logread::read_log(Cursor::new(buf.into_inner()), |item| {
            let schema::logread::LogItem::Message { channel, data, log_time, .. } = item else { return };
            let v: serde_json::Value = serde_json::from_slice(data).unwrap_or_default();
            if channel.topic.contains("log") {
                if let Some(m) = v.get("message").and_then(|m| m.as_str()) {
                    logs.push(m.to_string());
                }
            }
            let id = v.get("invocation_id").and_then(|i| i.as_u64());
            let skill = v.get("skill").and_then(|s| s.as_str());
            if channel.topic.ends_with("invocation/start") && skill == Some("AnomalyCheck") {
                starts.insert(id, log_time);
            } else if channel.topic.ends_with("invocation/start")
                && v.get("kind").and_then(|k| k.as_str()) == Some("atomic")
                && v.pointer("/context/attempt").and_then(|a| a.as_u64()) == Some(0)
            {
                first_starts.push(log_time);
            } else if channel.topic.ends_with("invocation/end") {
                if let Some(t0) = starts.remove(&id) {
                    check_s.push((log_time - t0) as f64 / 1e9);
                    if log_time - t0 >= repair_ns {
                        pauses.push((log_time - repair_ns, log_time));
                    }
                }
            }
        });
        assert!(!first_starts.is_empty(), "the actions' first attempts were seen");
        // an alarm halts the whole cell: no action starts while the intervention lasts
        for (from, to) in &pauses {
            assert!(
                !first_starts.iter().any(|t| t > from && t < to),
                "seed {seed}: an action started during the pause {from}..{to}"
            );
        }
    }
    (ok, repairs, logs, check_s)
}

#[test]
fn structure_checks_find_missed_defects_and_the_repairs_save_runs() {
    let (g, cell) = bundled_graph();
    let d = planner::bench::synthetic_block(24, &cell.library);
    // a cell whose wrist checks miss half the failures: defects slip through to the structure
    let mut world = WorldConfig::default_world().without_cameras();
    world.detection.perception_tpr = 0.5;
    world.signal_rate_hz = 10;
    let opts = PlannerOptions { verify_threshold: Some(0.0), ..Default::default() };
    let (with, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &opts).unwrap();
    let structure = |p: &schema::plan::Plan| p.actions.iter().filter(|a| a.skill == "AnomalyCheck").count();
    assert_eq!(structure(&with), with.steps.len(), "threshold 0: a structure check after every step");
    let mut bare_graph = g.clone();
    bare_graph.skills.retain(|s| s.name != "AnomalyCheck");
    let (without, _) = plan(&bare_graph, &cell, &d, &StaticCostModel::default(), &opts).unwrap();
    assert_eq!(structure(&without), 0);
    let runs = 40;
    let (ok_with, repairs, logs, check_s) = structure_picture(&g, &d, &with, &world, runs);
    let (ok_without, no_repairs, _, _) = structure_picture(&bare_graph, &d, &without, &world, runs);
    notice(&format!(
        "block24 with half-blind wrist checks: {ok_without}/{runs} succeed without structure checks, \
         {ok_with}/{runs} with them ({repairs} repairs)"
    ));
    assert_eq!(no_repairs, 0);
    assert!(repairs >= 5, "defects were found and repaired: {repairs}");
    assert!(ok_with >= ok_without + 8, "repairs save runs: {ok_with} vs {ok_without}");
    let repaired = logs.iter().filter(|m| m.contains("AnomalyCheck after step") && m.contains("re-seated")).count();
    assert_eq!(repaired as u32, repairs, "every repair is logged");
    // the intervention's pause is not part of the check's logged duration (it is a gap after it)
    let paused = check_s.iter().filter(|s| **s >= world.detection.repair_s).count();
    assert_eq!(paused, 0, "{paused} checks logged the pause, {repairs} repairs");
    assert!(check_s.iter().filter(|s| **s < 5.0).count() > check_s.len() / 2, "most checks find nothing");
}

/// Each brick's first logged Pick in a run: (brick_uses, brick_serial, 0 when absent).
fn first_picks(bytes: Vec<u8>) -> std::collections::BTreeMap<String, (u32, u32)> {
    let mut uses = std::collections::BTreeMap::new();
    for (kind, e) in invocation_events(bytes) {
        if kind == "start" && e["skill"] == "Pick" {
            let b = e["brick"].as_str().unwrap().to_string();
            let serial = e["context"]["brick_serial"].as_u64().unwrap_or(0) as u32;
            uses.entry(b).or_insert((e["context"]["brick_uses"].as_u64().unwrap() as u32, serial));
        }
    }
    uses
}

/// Every invocation start and end payload of a run, in log order: (topic suffix, payload).
fn invocation_events(bytes: Vec<u8>) -> Vec<(String, serde_json::Value)> {
    let mut out = vec![];
    schema::logread::read_log(Cursor::new(bytes), |item| {
        let schema::logread::LogItem::Message { channel, data, .. } = item else { return };
        if let Some(kind) = channel.topic.strip_prefix("/skillbase/invocation/") {
            out.push((kind.to_string(), serde_json::from_slice(data).unwrap()));
        }
    });
    out
}

/// A joint at rest reports a velocity of +0.0: no negative zeros in the joint states (a negative
/// distance to the goal times a zero blend rate used to log `-0.0`, which is not a measurement
/// and sent most joint-state payloads down ingest's exact-negative-zero parser).
#[test]
fn joints_at_rest_report_a_positive_zero_velocity() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("hanger", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let (bytes, _) = run_bytes(&g, &d, &p, 5, Mode::Tpg);
    let (mut zero, mut moving, mut negative_zero) = (0usize, 0usize, 0usize);
    schema::logread::read_log(Cursor::new(bytes), |item| {
        let schema::logread::LogItem::Message { channel, data, .. } = item else { return };
        if !channel.topic.ends_with("/joint_states") {
            return;
        }
        let m: serde_json::Value = serde_json::from_slice(data).unwrap();
        for j in m["joints"].as_array().unwrap() {
            let v = j["velocity"].as_f64().unwrap();
            if v != 0.0 {
                moving += 1;
            } else if v.is_sign_negative() {
                negative_zero += 1;
            } else {
                zero += 1;
            }
        }
    });
    assert!(zero > 1000 && moving > 1000, "rest {zero}, moving {moving}");
    assert_eq!(negative_zero, 0, "joint velocities logged as -0.0");
}

#[test]
fn a_failed_pick_moves_the_step_to_its_spare_brick() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let opts = PlannerOptions { spares: true, ..Default::default() };
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &opts).unwrap();
    let planned: Vec<&str> = p.steps.iter().map(|s| s.brick.as_str()).collect();
    let spares: Vec<&str> = p.steps.iter().flat_map(|s| s.alternates.iter().map(|a| a.brick.as_str())).collect();
    assert!(!spares.is_empty(), "tower's storage has bricks to spare");
    for s in &p.steps {
        for a in &s.alternates {
            assert!(!planned.contains(&a.brick.as_str()), "spare {} is used by no step", a.brick);
            let kind = |b: &str| b.split('_').next().unwrap().to_string();
            assert_eq!(kind(&a.brick), kind(&s.brick), "same brick type");
        }
        assert!(s.alternates.len() <= planner::assemble::MAX_SPARES);
        assert!(s.alternates.windows(2).all(|w| w[0].p_fail <= w[1].p_fail), "least risky first");
    }
    for s in &p.steps {
        let mut b: Vec<&str> = s.alternates.iter().map(|a| a.brick.as_str()).collect();
        b.sort_unstable();
        b.dedup();
        assert_eq!(b.len(), s.alternates.len(), "step {} lists each spare once", s.step_index);
    }
    let (bare, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    assert!(bare.steps.iter().all(|s| s.alternates.is_empty()), "no spares unless asked");
    // picks fail half the time and the force check always notices
    let mut world = WorldConfig::default_world();
    world.failure.pick.base = 0.5;
    world.detection.pick_force_check = 1.0;
    world.max_retries = 3;
    world.signal_rate_hz = 10;
    let mut reallocated = 0;
    for seed in 0..12 {
        let mut buf = Cursor::new(Vec::new());
        simulate(&mut buf, &g, &d, &p, &world, &RunSpec { seed, run_index: 0, mode: Mode::Tpg }).unwrap();
        let ev = invocation_events(buf.into_inner());
        let ends: std::collections::HashMap<u64, &serde_json::Value> =
            ev.iter().filter(|e| e.0 == "end").map(|e| (e.1["invocation_id"].as_u64().unwrap(), &e.1)).collect();
        // the spares this run used: each serves once; a noticed pick failure moves the step to
        // its first spare no step has used yet (a failing spare moves it on to the next)
        let mut spent: Vec<&str> = vec![];
        for s in &p.steps {
            let picks: Vec<&serde_json::Value> = ev
                .iter()
                .filter(|e| e.0 == "start" && e.1["skill"] == "Pick" && e.1["step_index"] == s.step_index)
                .map(|e| &e.1)
                .collect();
            let mut now = s.brick.as_str();
            for (k, pick) in picks.iter().enumerate() {
                assert_eq!(pick["brick"], now, "step {} pick {k}", s.step_index);
                assert_eq!(pick["context"]["attempt"].as_u64().map(|a| a > 0), Some(k > 0));
                if ends.get(&pick["invocation_id"].as_u64().unwrap()).is_some_and(|e| e["outcome"] == "failure") {
                    if let Some(spare) = s.alternates.iter().find(|a| !spent.contains(&a.brick.as_str())) {
                        spent.push(spare.brick.as_str());
                        now = spare.brick.as_str();
                        reallocated += 1;
                    }
                }
            }
            let place =
                ev.iter().find(|e| e.0 == "start" && e.1["skill"] == "Place-Down" && e.1["step_index"] == s.step_index);
            if let Some(place) = place {
                assert_eq!(place.1["brick"], now, "step {}: the brick placed is the last one picked", s.step_index);
            }
        }
    }
    assert!(reallocated >= 3, "failed picks were reallocated: {reallocated}");
}

/// A brick the world lists as replaced starts at 0 previous uses (plus the run index); every other
/// brick keeps the use count it had, and a replaced brick of another design changes nothing here.
#[test]
fn a_replaced_brick_starts_fresh_and_leaves_the_others_wear_alone() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let first_uses = |world: &WorldConfig| {
        let mut buf = Cursor::new(Vec::new());
        simulate(&mut buf, &g, &d, &p, world, &RunSpec { seed: 3, run_index: 5, mode: Mode::Sequential }).unwrap();
        first_picks(buf.into_inner())
    };
    let mut world = WorldConfig::default_world();
    world.wear.max_initial_uses = 40;
    world.signal_rate_hz = 10;
    let before = first_uses(&world);
    let (worn, (worn_uses, _)) = before.iter().max_by_key(|x| x.1).map(|(b, u)| (b.clone(), *u)).unwrap();
    assert!(worn_uses > 5, "the most worn picked brick has initial uses beyond the run index: {before:?}");
    assert!(before.values().all(|u| u.1 == 0), "no serial logged for an original brick");
    world.wear.replaced.entry("hanger".into()).or_default().insert(worn.clone(), 1);
    assert_eq!(first_uses(&world), before, "another design's replacement changes nothing");
    world.wear.replaced.entry(d.name.clone()).or_default().insert(worn.clone(), 2);
    let after = first_uses(&world);
    for (b, u) in &before {
        let want = if *b == worn { (5, 2) } else { *u };
        assert_eq!(after.get(b), Some(&want), "{b}: {before:?} -> {after:?}");
    }
    // the world file round-trips the replacement (the log attaches the world: replay reproduces it)
    let back: WorldConfig = serde_json::from_str(&serde_json::to_string(&world).unwrap()).unwrap();
    assert_eq!(back, world);
}

/// The maintenance rule `wear.replace_after_uses`: no brick is picked with that many previous uses;
/// a brick that reached it is new (serial up by one, uses counted from its swap), every other
/// brick keeps its count, and `brick_states` reports what the log shows.
#[test]
fn the_maintenance_rule_swaps_every_brick_that_reached_its_use_limit() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let k = 15;
    let first_uses = |world: &WorldConfig| {
        let mut buf = Cursor::new(Vec::new());
        simulate(&mut buf, &g, &d, &p, world, &RunSpec { seed: 3, run_index: k, mode: Mode::Sequential }).unwrap();
        first_picks(buf.into_inner())
    };
    let mut world = WorldConfig::default_world();
    world.wear.max_initial_uses = 40;
    world.signal_rate_hz = 10;
    let before = first_uses(&world);
    world.wear.replace_after_uses = Some(10);
    let after = first_uses(&world);
    let states = replay::sim::brick_states(&world, &d, k);
    let mut swapped = 0;
    for (b, &(u, serial)) in &before {
        assert_eq!(serial, 0);
        let want = if u < 10 {
            (u, 0)
        } else {
            // swapped before run 15 - (10 - first) when it started at `first` uses, then every 10
            let age = k - 10u32.saturating_sub(u - k);
            (age % 10, 1 + age / 10)
        };
        swapped += (want.1 > 0) as u32;
        assert_eq!(after.get(b), Some(&want), "{b}: {u} uses without the rule");
        assert_eq!((states[b].uses, states[b].serial), want, "{b}: brick_states agrees with the log");
    }
    assert!(swapped >= 3, "some bricks were past the limit: {before:?}");
    assert!(after.values().all(|u| u.0 < 10), "no brick picked at the limit: {after:?}");
    // a brick replaced between rounds starts at 0 and meets the limit at run 10
    let b = before.keys().next().unwrap().clone();
    world.wear.replaced.entry(d.name.clone()).or_default().insert(b.clone(), 2);
    assert_eq!(first_uses(&world)[&b], (5, 3));
    let back: WorldConfig = serde_json::from_str(&serde_json::to_string(&world).unwrap()).unwrap();
    assert_eq!(back, world);
}

/// On an action's last attempt a DetectPlace/DetectSupport alarm does not abort the run when a
/// structure check closes the step: the attempt goes ahead (a failure as a defect), the check's
/// reading flags it, and the structure check that follows finds and re-seats most of those
/// defects. No run aborts on a place or support, whose own skill notices nothing.
#[test]
fn a_place_checks_last_attempt_alarm_defers_to_the_structure_check() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("hanger", &cell.library).unwrap();
    // a check after every action that has one and a structure check after every step, and no
    // retries: every attempt is the last
    let opts = PlannerOptions { verify_threshold: Some(0.0), ..Default::default() };
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &opts).unwrap();
    assert!(p.actions.iter().any(|a| a.skill == "DetectPlace"));
    assert_eq!(p.actions.iter().filter(|a| a.skill == "AnomalyCheck").count(), p.steps.len());
    let mut world = WorldConfig::default_world().without_cameras();
    world.detection.perception_fpr = 0.3;
    world.failure.place_down.base = 0.2;
    world.max_retries = 0;
    world.signal_rate_hz = 5;
    let (mut place_successes, mut deferred_successes, mut deferred_failures, mut found) = (0u32, 0u32, 0u32, 0u32);
    let (mut flagged_readings, mut aborted, runs) = (0u32, 0u32, 200);
    for seed in 0..runs {
        let mut buf = Cursor::new(Vec::new());
        // sequential: the log's order is the order of execution
        let spec = RunSpec { seed, run_index: 0, mode: Mode::Sequential };
        let r = simulate(&mut buf, &g, &d, &p, &world, &spec).unwrap();
        // in log order: the end of the attempt a check deferred and the deferral's line (same
        // time), the check's reading, and the structure check's alarm (if it found the defect)
        let mut last_end: Option<serde_json::Value> = None;
        let mut awaiting_reading = false;
        let mut defect_steps: Vec<u64> = vec![];
        let mut last_action = String::new();
        schema::logread::read_log(Cursor::new(buf.into_inner()), |item| {
            let schema::logread::LogItem::Message { channel, data, .. } = item else { return };
            let v: serde_json::Value = serde_json::from_slice(data).unwrap();
            if channel.topic == "/log" {
                let m = v["message"].as_str().unwrap_or("");
                if m.contains("the step's structure check decides") {
                    assert!(m.starts_with("DetectPlace") || m.starts_with("DetectSupport"), "{m}");
                    let end = last_end.take().expect("the deferred attempt ended");
                    let skill = end["skill"].as_str().unwrap();
                    assert!(skill.starts_with("Place") || skill.starts_with("Support"), "a deferral on {skill}");
                    assert!(m.contains(&format!("of {skill} at step {}", end["step_index"])), "{m} / {end}");
                    awaiting_reading = true;
                    if end["outcome"] == "success" {
                        deferred_successes += 1;
                    } else {
                        assert_eq!(end["detected"], true, "the check did notice the failure it deferred");
                        deferred_failures += 1;
                        defect_steps.push(end["step_index"].as_u64().unwrap());
                    }
                } else if let Some(list) = m.split("re-seated the defective brick(s) of step(s) ").nth(1) {
                    for s in list.split(", ") {
                        let s: u64 = s.trim().parse().unwrap();
                        found += defect_steps.contains(&s) as u32;
                        defect_steps.retain(|x| *x != s);
                    }
                }
            } else if channel.topic.ends_with("invocation/end") && v["kind"] == "atomic" {
                let skill = v["skill"].as_str().unwrap_or("").to_string();
                if (skill.starts_with("Place") || skill.starts_with("Support")) && v["outcome"] == "success" {
                    place_successes += 1;
                }
                if !skill.starts_with("Detect") && skill != "AnomalyCheck" {
                    last_action = skill;
                }
                last_end = Some(v);
            } else if channel.topic.contains("perception")
                && v["kind"].as_str().is_some_and(|k| k.ends_with("_classifier"))
            {
                if std::mem::take(&mut awaiting_reading) {
                    assert_eq!(v["label"], false, "the deferring check's reading flags the attempt");
                    flagged_readings += 1;
                } else {
                    assert_eq!(v["label"], true, "seed {seed}: a check without an alarm reads ok: {v}");
                }
            }
        });
        if r.reason == schema::log::reason::ABORTED_AFTER_RETRIES {
            aborted += 1;
            assert!(
                !last_action.starts_with("Place") && !last_action.starts_with("Support"),
                "seed {seed}: aborted on {last_action}, whose check defers"
            );
        }
    }
    notice(&format!(
        "hanger, checks everywhere, 30% false alarms, no retries: {deferred_successes} of {place_successes} \
         successful places/supports deferred; {deferred_failures} failures deferred, {found} found by the structure \
         check; {aborted}/{runs} runs aborted"
    ));
    assert_eq!(flagged_readings, deferred_successes + deferred_failures);
    assert!(place_successes >= 100, "{place_successes}");
    let n = f64::from(place_successes);
    let rate = f64::from(deferred_successes) / n;
    let sd = (0.3f64 * 0.7 / n).sqrt();
    assert!((rate - 0.3).abs() <= 3.0 * sd + 0.02, "false alarms deferred at the false-alarm rate: {rate}");
    assert!(deferred_failures >= 20, "{deferred_failures}");
    let share = f64::from(found) / f64::from(deferred_failures);
    assert!(share >= 0.7, "the structure check finds the deferred defects at about its 0.9 recall: {share}");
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
fn an_alarm_over_an_intact_structure_is_a_false_alarm_that_pauses_and_repairs_nothing() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let opts = PlannerOptions { verify_threshold: Some(0.0), ..Default::default() };
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &opts).unwrap();
    let looks = p.actions.iter().filter(|a| a.skill == "AnomalyCheck").count() as u32;
    assert!(looks > 0, "threshold 0: the plan holds structure checks");
    // a cell in which nothing fails and the per-action checks never alarm
    let mut world = WorldConfig::default_world().without_failures();
    world.detection.perception_fpr = 0.0;
    world.signal_rate_hz = 10;
    let run = |fpr: f64| {
        let mut w = world.clone();
        w.detection.structure_fpr = fpr;
        let spec = RunSpec { seed: 3, run_index: 0, mode: Mode::Tpg };
        simulate(&mut Cursor::new(Vec::new()), &g, &d, &p, &w, &spec).unwrap()
    };
    let (quiet, alarmed) = (run(0.0), run(1.0));
    assert_eq!((quiet.failures, quiet.repairs, quiet.false_alarms), (0, 0, 0));
    assert_eq!(quiet.outcome, schema::log::Outcome::Success);
    assert_eq!((alarmed.repairs, alarmed.false_alarms), (0, looks), "every look alarmed over an intact structure");
    assert_eq!(alarmed.outcome, schema::log::Outcome::Success, "a false alarm loses nothing but time");
    let paused = alarmed.makespan_s - quiet.makespan_s;
    // the cell halts for each pause (work under way may finish during it)
    let full = f64::from(looks) * world.detection.repair_s;
    assert!(
        paused > 0.8 * full && paused < full + 1.0,
        "each false alarm paused the cell for the intervention: {paused} s for {looks} looks"
    );
}

/// A plan file whose indices point nowhere or whose durations make no sense (hand-edited or
/// damaged) is an error naming the entry; the simulator used to panic, or run without end.
#[test]
fn a_plan_with_out_of_range_indices_is_an_error_not_a_panic() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let n = p.actions.len();
    type Edit = Box<dyn Fn(&mut schema::plan::Plan)>;
    let edits: Vec<(&str, Edit)> = vec![
        ("steps[0].actions", Box::new(move |p| p.steps[0].actions.push(n + 7))),
        ("actions[1]: id", Box::new(|p| p.actions[1].id = 99)),
        ("actions[0]: step_index", Box::new(|p| p.actions[0].step_index = 4242)),
        ("tpg.nodes[0]", Box::new(move |p| p.tpg.as_mut().unwrap().nodes[0].action = n)),
        ("tpg.edges[0]", Box::new(|p| p.tpg.as_mut().unwrap().edges[0].to = 1 << 30)),
        // found by the plan_json fuzzer: a 60-ns expected duration under half-second nodes made a
        // 46-day run and a log of gigabytes
        ("tpg.nodes of actions[0] add up to", Box::new(|p| p.actions[0].expected_duration_s = 6.0e-8)),
        ("actions[2].nominal_duration_s: NaN", Box::new(|p| p.actions[2].nominal_duration_s = f64::NAN)),
        ("tpg.nodes[3].duration_s: 1000000", Box::new(|p| p.tpg.as_mut().unwrap().nodes[3].duration_s = 1e6)),
    ];
    for (what, edit) in edits {
        let mut bad = p.clone();
        edit(&mut bad);
        let spec = RunSpec { seed: 1, run_index: 0, mode: Mode::Tpg };
        match simulate(Cursor::new(Vec::new()), &g, &d, &bad, &WorldConfig::default_world(), &spec) {
            Err(replay::SimError::Plan(m)) => assert!(m.contains(what), "{what}: {m}"),
            other => panic!("{what}: {other:?}"),
        }
    }
}

/// The third-view frames of a run, in log order: (log time, RGB pixels).
fn frames(log: Vec<u8>) -> Vec<(u64, Vec<u8>)> {
    let mut out = vec![];
    schema::logread::read_log(Cursor::new(log), |item| {
        let schema::logread::LogItem::Message { channel, log_time, data, .. } = item else { return };
        if channel.topic == "/camera/third_view/image" {
            let img: schema::log::CompressedImage = serde_json::from_slice(data).unwrap();
            let mut r = png::Decoder::new(Cursor::new(img.data)).read_info().unwrap();
            let mut buf = vec![0; r.output_buffer_size().unwrap()];
            r.next_frame(&mut buf).unwrap();
            out.push((log_time, buf));
        }
    });
    out
}

/// A collapse is visible: the frame after it differs from the frame of the same run, at the same
/// step, in a world where the structure holds; up to the collapse the two runs' frames are equal.
#[test]
fn a_collapse_shows_in_the_camera_frames() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    // every place fails unnoticed; the structure falls after the first step (or holds)
    let mut world = WorldConfig::default_world();
    world.failure.place_down.base = 0.9;
    world.detection.perception_tpr = 0.0;
    world.detection.structure_tpr = 0.0;
    world.failure.collapse_per_step_after_defect = 1.0;
    let mut holds = world.clone();
    holds.failure.collapse_per_step_after_defect = 0.0;
    let spec = RunSpec { seed: 3, run_index: 0, mode: Mode::Sequential };
    let run = |w: &WorldConfig| {
        let mut buf = Cursor::new(Vec::new());
        let r = simulate(&mut buf, &g, &d, &p, w, &spec).unwrap();
        (r, frames(buf.into_inner()))
    };
    let ((fell, a), (held, b)) = (run(&world), run(&holds));
    assert_eq!(fell.reason, "collapse", "{fell:?}");
    assert_ne!(held.reason, "collapse", "{held:?}");
    // the same frames up to the collapse (the collapse draw is made in both worlds)
    let (last, before) = (&a[a.len() - 1], &a[a.len() - 2]);
    let same = b.iter().position(|f| f.0 == before.0).unwrap();
    assert_eq!(b[same].1, before.1, "before the collapse the frames are equal");
    // after it: the fallen bricks against the standing structure of the run that held
    let intact = &b[same + 1];
    assert!(intact.0 >= last.0, "the intact frame is at or after the collapse");
    let differ = last.1.chunks(3).zip(intact.1.chunks(3)).filter(|(x, y)| x != y).count();
    assert!(differ * 100 >= last.1.len() / 3, "only {differ} pixels differ");
}

/// A wrist camera rides on its arm: its frames come at its own rate, carry that arm's open
/// invocation while it works, and it has a calibration but no fixed pose; its view changes as the
/// arm moves.
#[test]
fn a_wrist_camera_follows_its_arm() {
    let (g, cell) = bundled_graph();
    let d = bundled_design("tower", &cell.library).unwrap();
    let (p, _) = plan(&g, &cell, &d, &StaticCostModel::default(), &PlannerOptions::default()).unwrap();
    let mut world = WorldConfig::default_world();
    let mut wrist = world.cameras[0].clone();
    wrist.name = "left_wrist".into();
    wrist.mount = replay::world::CameraMount::Wrist("left_arm".into());
    wrist.rate_hz = 5.0;
    wrist.width = 64;
    wrist.height = 48;
    world.cameras.push(wrist);
    let world = WorldConfig::parse("w.json", &serde_json::to_string(&world).unwrap()).unwrap();
    let mut buf = Cursor::new(Vec::new());
    let r = simulate(&mut buf, &g, &d, &p, &world, &RunSpec { seed: 2, run_index: 0, mode: Mode::Tpg }).unwrap();
    let (mut topics, mut with_inv, mut views) = (BTreeMap::new(), 0, std::collections::BTreeSet::new());
    schema::logread::read_log(Cursor::new(buf.into_inner()), |item| {
        let schema::logread::LogItem::Message { channel, data, .. } = item else { return };
        *topics.entry(channel.topic.clone()).or_insert(0u64) += 1;
        if channel.topic == "/camera/left_wrist/image" {
            let img: schema::log::CompressedImage = serde_json::from_slice(data).unwrap();
            with_inv += img.invocation_id.is_some() as u64;
            views.insert(img.data);
        }
    });
    let frames = (r.makespan_s * 5.0).floor() as u64 + 1;
    assert!(topics["/camera/left_wrist/image"].abs_diff(frames) <= 1, "{topics:?} vs {frames}");
    assert_eq!(topics["/camera/left_wrist/calibration"], 1);
    assert!(!topics.contains_key("/camera/left_wrist/pose"), "{topics:?}");
    assert!(with_inv > 0 && views.len() > 3, "{with_inv} frames with an invocation, {} distinct views", views.len());
}
