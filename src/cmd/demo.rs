//! `skillbase demo`: the main job on the embedded default. Until the simulator and lake land,
//! it validates the bundled skill graph, plans the design, records a scripted example run (with
//! the plan attached) through the recorder and inspects it.

use super::inspect::{self, InspectArgs};
use clap::Args;
use schema::example::{write_example, ExampleOptions};
use schema::format::{bundled_design, bundled_graph};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output directory for the run log.
    #[arg(long, default_value = "skillbase-runs")]
    pub out: PathBuf,
    /// Bundled design to run (tower, overhang, hanger).
    #[arg(long, default_value = "hanger")]
    pub design: String,
    /// Seed of the example run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Signal rate in Hz.
    #[arg(long, default_value_t = 100)]
    pub rate_hz: u32,
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    let (graph, cell) = bundled_graph();
    println!(
        "bundled skill graph {:?}: {} skills, {} meta skills, {} edges — valid",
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
    std::fs::create_dir_all(&a.out).map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
    let path = a.out.join(format!("example-{}-seed{}.mcap", design.name, a.seed));
    let f = std::fs::File::create(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let (plan, _) = planner::plan(
        &graph,
        &cell,
        &design,
        &planner::StaticCostModel::default(),
        &planner::PlannerOptions::default(),
    )?;
    let tpg = plan.tpg.as_ref().expect("planner builds the TPG");
    println!(
        "planned {:?}: {} steps, {} actions, makespan sequential {:.1} s, TPG {:.1} s ({})",
        design.name,
        plan.steps.len(),
        plan.actions.len(),
        tpg.sequential_s,
        tpg.makespan_s,
        plan.plan_id
    );
    let opts = ExampleOptions {
        seed: a.seed,
        rate_hz: a.rate_hz,
        plan: Some((plan.plan_id.clone(), serde_json::to_value(&plan)?)),
        ..Default::default()
    };
    let stats = write_example(std::io::BufWriter::new(f), &graph, &design, &opts)?;
    println!(
        "recorded a scripted example run of {:?} ({} steps): {} meta + {} atomic invocations, {} messages → {}",
        design.name,
        design.task.steps.len(),
        stats.meta,
        stats.atomic,
        stats.messages,
        path.display()
    );
    println!("(scripted, not simulated: the simulated cell arrives with the executor issue)\n");
    inspect::run(InspectArgs { files: vec![path] })
}
