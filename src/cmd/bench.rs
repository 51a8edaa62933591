//! `skillbase bench …`: benchmarks that report ratios and absolute numbers measured in one run.

use clap::{Args, Subcommand};
use planner::{plan, PlannerOptions, StaticCostModel};
use schema::load::{self, InputSpec};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Planning time per design (bundled designs, a 258-step station-fed block, and the designs
    /// of an AIDF tree when --aidf-root is given). Build with --release for meaningful numbers.
    Plan(BenchPlanArgs),
    /// Simulated seconds per wall second of the simulator at 100 Hz signals on one core, logs
    /// encoded into memory (zstd MCAP), for the bundled designs and a 258-step block.
    Simulate(BenchSimArgs),
}

/// Arguments of `bench simulate`.
#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Runs per design.
    #[arg(long, default_value_t = 3)]
    pub runs: u64,
}

/// Arguments of `bench plan`.
#[derive(Debug, Args)]
pub struct BenchPlanArgs {
    /// Also plan every design in this AIDF checkout's assembly_tasks/.
    #[arg(long, value_name = "DIR", env = "AIDF_PROJECT_ROOT")]
    pub aidf_root: Option<PathBuf>,
    /// Repetitions per design (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
}

/// Runs a benchmark.
pub fn run(cmd: BenchCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Plan(a) => bench_plan(a),
        BenchCommand::Simulate(a) => bench_simulate(a),
    }
}

fn bench_plan(a: BenchPlanArgs) -> anyhow::Result<ExitCode> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -- bench plan` for meaningful numbers");
    }
    let mut cases = vec![];
    let bundled = load::load(&InputSpec::default()).map_err(|e| anyhow::anyhow!("{e}"))?;
    for n in load::bundled_design_names() {
        let l = load::load(&InputSpec { design: Some(n.into()), ..Default::default() })
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        cases.push((format!("bundled/{n}"), l.graph, l.cell, l.design.unwrap()));
    }
    let block = planner::bench::synthetic_block(258, &bundled.cell.library);
    cases.push(("synthetic/block258".into(), bundled.graph.clone(), bundled.cell.clone(), block));
    if let Some(root) = &a.aidf_root {
        let dir = schema::aidf::AidfTree::from_root(root).lego_tasks.join("assembly_tasks");
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?
            .flatten()
            .filter_map(|e| e.path().file_stem().and_then(|s| s.to_str()).map(String::from))
            .collect();
        names.sort();
        for n in names {
            match load::load(&InputSpec { aidf_root: Some(root.clone()), graph: None, design: Some(n.clone()) }) {
                Ok(l) => cases.push((format!("aidf/{n}"), l.graph, l.cell, l.design.unwrap())),
                Err(e) => eprintln!("skipping aidf/{n}: {}", e.to_string().lines().nth(1).unwrap_or("").trim()),
            }
        }
    }
    println!(
        "{:<24} {:>6} {:>10} {:>10} {:>10} {:>8} {:>7}",
        "design", "steps", "median ms", "min ms", "kin ms", "search", "TPG/seq"
    );
    let cost = StaticCostModel::default();
    for (name, g, cell, d) in &cases {
        let mut times = vec![];
        let mut last = None;
        for _ in 0..a.repeat.max(1) {
            let t = Instant::now();
            let r = plan(g, cell, d, &cost, &PlannerOptions::default());
            times.push(t.elapsed().as_secs_f64() * 1e3);
            last = Some(r);
        }
        times.sort_by(f64::total_cmp);
        match last.unwrap() {
            Ok((p, s)) => {
                let t = p.tpg.as_ref().unwrap();
                println!(
                    "{name:<24} {:>6} {:>10.2} {:>10.2} {:>10.2} {:>8} {:>7.2}",
                    d.task.steps.len(),
                    times[times.len() / 2],
                    times[0],
                    s.problem_ms,
                    if s.greedy { format!("{}g", s.expansions) } else { s.expansions.to_string() },
                    t.makespan_s / t.sequential_s
                );
            }
            Err(e) => println!("{name:<24} {:>6} {e}", d.task.steps.len()),
        }
    }
    println!("(search column: expansions; a trailing g means the budget was reached and the plan completed greedily)");
    Ok(ExitCode::SUCCESS)
}

fn bench_simulate(a: BenchSimArgs) -> anyhow::Result<ExitCode> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -- bench simulate` for meaningful numbers");
    }
    let bundled = load::load(&InputSpec::default()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut designs: Vec<schema::design::Design> = vec![];
    for n in load::bundled_design_names() {
        designs.push(schema::format::bundled_design(n, &bundled.cell.library).expect("bundled design"));
    }
    designs.push(planner::bench::synthetic_block(258, &bundled.cell.library));
    let world = replay::WorldConfig::default_world();
    println!(
        "{:<12} {:<4} {:>5} {:>12} {:>10} {:>12} {:>12}",
        "design", "mode", "runs", "simulated s", "wall s", "sim/wall", "MB written"
    );
    for d in &designs {
        let (p, _) = plan(&bundled.graph, &bundled.cell, d, &StaticCostModel::default(), &PlannerOptions::default())
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        for mode in [replay::Mode::Sequential, replay::Mode::Tpg] {
            let (mut sim_s, mut bytes) = (0.0, 0usize);
            let t = Instant::now();
            for seed in 0..a.runs {
                let mut buf = std::io::Cursor::new(Vec::new());
                let r = replay::simulate(
                    &mut buf,
                    &bundled.graph,
                    d,
                    &p,
                    &world,
                    &replay::RunSpec { seed, run_index: 0, mode },
                )?;
                sim_s += r.makespan_s;
                bytes += buf.get_ref().len();
            }
            let wall = t.elapsed().as_secs_f64();
            println!(
                "{:<12} {:<4} {:>5} {:>12.1} {:>10.3} {:>11.0}x {:>12.1}",
                d.name,
                mode.as_str(),
                a.runs,
                sim_s,
                wall,
                sim_s / wall,
                bytes as f64 / 1e6
            );
        }
    }
    println!("(signals at {} Hz for both arms: joint states and wrenches, plus commands, perception, invocations; one thread)", world.signal_rate_hz);
    Ok(ExitCode::SUCCESS)
}
