//! `skillbase demo`: the main job on the embedded default (no server): validate the bundled
//! skill graph, plan a bundled design, execute the plan on the simulated cell for a few runs,
//! ingest the logs into a local Delta lake and show what landed. The evaluators and the closed
//! improvement loop join as their issues land.

use super::inspect::{self, InspectArgs};
use clap::Args;
use schema::format::{bundled_design, bundled_graph};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output directory for the run logs.
    #[arg(long, default_value = "skillbase-runs")]
    pub out: PathBuf,
    /// The lake to ingest into.
    #[arg(long, default_value = "skillbase-lake")]
    pub lake: String,
    /// Bundled design to run (tower, overhang, hanger).
    #[arg(long, default_value = "hanger")]
    pub design: String,
    /// Seed of the first run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of simulated runs.
    #[arg(long, default_value_t = 4)]
    pub runs: u32,
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    let (graph, cell) = bundled_graph();
    println!(
        "1. bundled skill graph {:?}: {} skills, {} meta skills, {} edges — valid",
        graph.name,
        graph.skills.len(),
        graph.meta_skills.len(),
        graph.edges().len()
    );
    let design = bundled_design(&a.design, &cell.library).ok_or_else(|| {
        anyhow::anyhow!(
            "no bundled design {:?} (bundled: {})",
            a.design,
            schema::load::bundled_design_names().join(", ")
        )
    })?;
    let (plan, _) = planner::plan(
        &graph,
        &cell,
        &design,
        &planner::StaticCostModel::default(),
        &planner::PlannerOptions::default(),
    )?;
    let tpg = plan.tpg.as_ref().expect("planner builds the TPG");
    println!(
        "2. planned {:?}: {} steps, {} actions, makespan sequential {:.1} s, TPG {:.1} s ({})",
        design.name,
        plan.steps.len(),
        plan.actions.len(),
        tpg.sequential_s,
        tpg.makespan_s,
        plan.plan_id
    );
    std::fs::create_dir_all(&a.out).map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
    let world = replay::WorldConfig::default_world();
    let mut files = vec![];
    let mut ok = 0;
    for k in 0..a.runs {
        let seed = a.seed.wrapping_add(u64::from(k));
        let path = a.out.join(format!("{}-tpg-s{seed}-r{k}.mcap", design.name));
        let f = std::fs::File::create(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let r = replay::simulate(
            std::io::BufWriter::new(f),
            &graph,
            &design,
            &plan,
            &world,
            &replay::RunSpec { seed, run_index: k, mode: replay::Mode::Tpg },
        )?;
        ok += (r.outcome == schema::log::Outcome::Success) as u32;
        println!(
            "   run {k}: {:<8} survival {} / {}, {:.1} s simulated, {} attempts ({} failed) → {}",
            r.outcome.as_str(),
            r.survival_length,
            r.steps_total,
            r.makespan_s,
            r.attempts,
            r.failures,
            path.display()
        );
        files.push(path);
    }
    println!("3. simulated {} runs on the dual-arm cell: {ok} succeeded", a.runs);
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let reports = rt.block_on(ingest::ingest(&a.lake, &files, &ingest::IngestOptions::default(), &|_| {}))?;
    let new = reports
        .iter()
        .filter(|r| matches!(r.status, ingest::FileStatus::Ingested | ingest::FileStatus::Truncated(_)))
        .count();
    println!("4. ingested into the Delta lake {}: {new} new file(s), {} already there", a.lake, reports.len() - new);
    let counts = rt.block_on(ingest::row_counts(&a.lake))?;
    println!("   rows: {}", counts.iter().map(|(t, n)| format!("{t} {n}")).collect::<Vec<_>>().join(", "));
    println!("5. the first run's log:\n");
    inspect::run(InspectArgs { files: vec![files[0].clone()] })
}
