//! `skillbase simulate`: execute a plan on the simulated cell, many runs in parallel.

use super::input::DesignInput;
use campaign::advisor::Advising;
use campaign::pool::{run_indexed, RunJob};
use clap::Args;
use evaluators::advice::BanditKind;
use indicatif::{ProgressBar, ProgressStyle};
use planner::plan;
use replay::{Mode, RunSpec};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The design input (a design is required).
    #[command(flatten)]
    pub input: DesignInput,
    /// A plan file (skillbase.plan JSON from `skillbase plan --out`); default: plan now with the static cost model.
    #[arg(long, value_name = "FILE")]
    pub plan: Option<PathBuf>,
    /// Number of runs; run k uses seed SEED + k and run index k (wear and drift accumulate).
    #[arg(long, default_value_t = 1)]
    pub runs: u32,
    /// Seed of the first run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Executor: seq (one robot at a time) or tpg (both arms, TPG order).
    #[arg(long, default_value = "tpg", value_parser = super::word::<Mode>())]
    pub mode: Mode,
    #[command(flatten)]
    pub world: super::input::WorldInput,
    /// Output directory (one MCAP per run).
    #[arg(long, default_value = "skillbase-runs")]
    pub out: PathBuf,
    /// Parallel workers (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Fitted evaluators (a registry such as skillbase-registry, or one of its versions): plan with them (unless --plan) and let
    /// the executor use their bandit and calibration corrector.
    #[arg(long, value_name = "DIR")]
    pub evaluators: Option<PathBuf>,
    /// Transit algorithm choice with --evaluators: thompson, linucb, or off (the plan's).
    #[arg(long, default_value = "thompson", value_parser = super::word::<BanditKind>())]
    pub bandit: BanditKind,
    /// With --evaluators: do not apply the calibration corrector.
    #[arg(long)]
    pub no_corrector: bool,
}

/// Runs `simulate`.
pub fn run(a: SimulateArgs) -> anyhow::Result<ExitCode> {
    let loaded = a.input.load()?;
    let design = super::input::required_design(&loaded)?;
    let world = a.world.load()?;
    let ev = a.evaluators.as_deref().map(super::retrain::load_evaluators).transpose()?;
    let bandit = a.bandit;
    let plan = match &a.plan {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            let plan: schema::plan::Plan = serde_json::from_str(&text)
                .map_err(|e| anyhow::anyhow!("{}: not a skillbase plan: {e}", p.display()))?;
            if plan.design != design.name {
                anyhow::bail!("{}: the plan is for design {:?}, not {:?}", p.display(), plan.design, design.name);
            }
            plan
        }
        None => {
            let costs = campaign::planning::Costs::new(ev.as_ref());
            match plan(
                &loaded.graph,
                &loaded.cell,
                design,
                costs.model(),
                &campaign::planning::planner_options(ev.as_ref(), world.reset_s),
            ) {
                Ok((p, _)) => p,
                Err(e) => {
                    eprintln!("{e}");
                    return Ok(ExitCode::from(1));
                }
            }
        }
    };
    let mode = a.mode;
    std::fs::create_dir_all(&a.out).map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let bar = ProgressBar::new(u64::from(a.runs));
    bar.set_style(
        ProgressStyle::with_template("{spinner} simulating [{bar:30}] {pos}/{len} runs {elapsed_precise} eta {eta}")?
            .progress_chars("=> "),
    );
    let job = RunJob {
        graph: &loaded.graph,
        design,
        plan: &plan,
        world: &world,
        advising: match &ev {
            Some(ev) => Advising::Evaluators { ev, bandit, corrector: !a.no_corrector },
            None => Advising::None,
        },
    };
    let results = run_indexed(a.runs, jobs, |k| {
        let seed = a.seed.wrapping_add(u64::from(k));
        let path = a.out.join(format!("{}-{}-s{seed}-r{k}.mcap", design.name, mode.as_str()));
        let r = job.write_log(&RunSpec { seed, run_index: k, mode }, &path);
        bar.inc(1);
        r
    });
    bar.finish_and_clear();
    let mut ok = vec![];
    let mut failed = 0;
    for (k, r) in results.iter().enumerate() {
        match r {
            Ok(res) => ok.push(res.clone()),
            Err(e) => {
                failed += 1;
                eprintln!("error: run {k}: {e}");
            }
        }
    }
    println!(
        "{:>4}  {:<34} {:<8} {:>9} {:>10} {:>9}  reason",
        "run", "run id", "outcome", "survival", "makespan s", "failures"
    );
    for (i, r) in ok.iter().enumerate() {
        println!(
            "{:>4}  {:<34} {:<8} {:>4} / {:<3} {:>10.1} {:>9}  {}",
            i,
            r.run_id,
            r.outcome.as_str(),
            r.survival_length,
            r.steps_total,
            r.makespan_s,
            r.failures,
            r.reason
        );
    }
    if !ok.is_empty() {
        let n = ok.len() as f64;
        let succ = ok.iter().filter(|r| r.outcome == schema::log::Outcome::Success).count();
        println!(
            "summary: {} runs, success rate {:.0}% ({succ}/{}), mean survival {:.1} of {} bricks, mean makespan {:.1} s ({} mode, plan {}) → {}",
            ok.len(),
            100.0 * succ as f64 / n,
            ok.len(),
            ok.iter().map(|r| r.survival_length as f64).sum::<f64>() / n,
            ok[0].steps_total,
            ok.iter().map(|r| r.makespan_s).sum::<f64>() / n,
            mode.as_str(),
            plan.plan_id,
            a.out.display()
        );
    }
    Ok(if failed > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS })
}
