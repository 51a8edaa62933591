//! `skillbase execute --aidf-plan skillplan.json`: run an AIDF-exported plan on the simulated cell.

use super::input::DesignInput;
use clap::Args;
use replay::{simulate, Mode, RunSpec};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `execute`.
#[derive(Debug, Args)]
pub struct ExecuteArgs {
    /// The AIDF skill plan (schema aidf.skillplan).
    #[arg(long, value_name = "FILE")]
    pub aidf_plan: PathBuf,
    /// Skill graph and cell to execute on (default: the bundled graph, or --aidf-root's).
    #[command(flatten)]
    pub input: DesignInput,
    /// Executor: seq (AIDF's sequential chain) or tpg (a TPG built from the plan).
    #[arg(long, default_value = "seq", value_parser = super::word::<Mode>())]
    pub mode: Mode,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub world: super::input::WorldInput,
    /// Output MCAP file.
    #[arg(long, default_value = "aidf-run.mcap")]
    pub out: PathBuf,
}

/// Runs `execute`.
pub fn run(a: ExecuteArgs) -> anyhow::Result<ExitCode> {
    let loaded = a.input.load()?;
    let file = a.aidf_plan.display().to_string();
    let text = std::fs::read_to_string(&a.aidf_plan).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{file}: invalid JSON: {e}"))?;
    if v.get("schema").and_then(|s| s.as_str()).is_some_and(|s| s != "aidf.skillplan") {
        anyhow::bail!("{file}: schema = {}: expected \"aidf.skillplan\"", v["schema"]);
    }
    let (design, mut plan) = replay::aidf_plan::convert(&file, &v, &loaded.graph)?;
    let mode = a.mode;
    if mode == Mode::Tpg {
        plan.tpg = Some(planner::tpg::build(&plan, &loaded.graph, &loaded.cell.library));
    }
    let world = a.world.load()?;
    let f = std::fs::File::create(&a.out).map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
    let r = simulate(
        std::io::BufWriter::new(f),
        &loaded.graph,
        &design,
        &plan,
        &world,
        &RunSpec { seed: a.seed, run_index: 0, mode },
    )?;
    println!(
        "executed {file}: {} meta skills, {} actions ({} mode) → {}: {} after {:.1} s simulated, survival {} / {} ({}), {} attempts, {} failed",
        plan.steps.len(),
        plan.actions.len(),
        mode.as_str(),
        a.out.display(),
        r.outcome.as_str(),
        r.makespan_s,
        r.survival_length,
        r.steps_total,
        r.reason,
        r.attempts,
        r.failures
    );
    Ok(ExitCode::SUCCESS)
}
