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
