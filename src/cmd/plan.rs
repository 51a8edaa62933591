//! `skillbase plan`: ground a design into a skill plan and its TPG.

use super::input::DesignInput;
use clap::Args;
use planner::{plan, PlannerOptions, SearchOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The design input (a design is required: --design NAME|FILE).
    #[command(flatten)]
    pub input: DesignInput,
    /// Write the plan (skillbase.plan JSON, with its TPG) here.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Print the TPG's inter-robot edges with their reasons.
    #[arg(long)]
    pub tpg: bool,
    /// Write the TPG as Graphviz DOT here.
    #[arg(long, value_name = "FILE")]
    pub tpg_dot: Option<PathBuf>,
    /// Write the plan in AIDF's skillplan.json shape here.
    #[arg(long, value_name = "FILE")]
    pub aidf_out: Option<PathBuf>,
    /// Risk weight λ: node cost = expected time + λ·(−ln(1 − p_fail)).
    #[arg(long, default_value_t = 10.0)]
    pub lambda: f64,
    /// Insert DetectPick/DetectPlace after Pick/Place-*/Handover whose p_fail exceeds this
    /// (default with --evaluators: 0.002, applied to the probability that a failure goes unnoticed; without: no checks),
    /// unless the evaluators expect the check's false alarms to abort more runs than it saves.
    #[arg(long, value_name = "P")]
    pub verify_threshold: Option<f64>,
    /// Most makespan the inserted checks may add, as a fraction: a hard cap on top of the
    /// objective (default: none; 0.15 with --objective success and --evaluators).
    #[arg(long, value_name = "FRACTION")]
    pub verify_budget: Option<f64>,
    /// What the checks are chosen for: the most successful builds per hour (`throughput`, the
    /// default), or the likeliest success within the budget (`success`).
    #[arg(long, value_enum, default_value_t = ObjectiveArg::Throughput)]
    pub objective: ObjectiveArg,
    /// Time to reset the cell after a failed attempt (s; clear the plate, restock), which the
    /// throughput objective charges to every failure.
    #[arg(long, value_name = "S", default_value_t = planner::DEFAULT_RESET_S)]
    pub reset_s: f64,
    /// With the throughput objective: the most builds per hour among plans predicted to succeed
    /// at least this often (where none does, the likeliest).
    #[arg(long, value_name = "P")]
    pub min_success: Option<f64>,
    /// Most structure checks (AnomalyCheck looks, each from another side view) after a step
    /// (default with --evaluators: 2; without: 1): a further look goes in where what the looks
    /// before it miss would lose the run and the budget allows.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=8))]
    pub structure_looks: Option<u32>,
    /// Plan with fitted evaluators (a registry, which uses its current version, or a version directory):
    /// fitted durations and failure probabilities, brick wear, perception checks where risky.
    #[arg(long, value_name = "DIR")]
    pub evaluators: Option<PathBuf>,
    /// Heuristic weight (1 = A*).
    #[arg(long, default_value_t = 1.0)]
    pub weight: f64,
    /// Expansions before the search completes greedily.
    #[arg(long, default_value_t = 20_000)]
    pub max_expansions: usize,
    /// Storage bricks tried per robot assignment at each step (nearest first; default 1, 3 with --evaluators).
    #[arg(long)]
    pub bricks_per_assignment: Option<usize>,
}

/// `--objective`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ObjectiveArg {
    /// Successful builds per hour.
    Throughput,
    /// The probability of success (within the budget).
    Success,
}

/// Runs `plan`.
pub fn run(a: PlanArgs) -> anyhow::Result<ExitCode> {
    if let Some(p) = a.min_success.filter(|p| !(0.0..=1.0).contains(p)) {
        anyhow::bail!("--min-success {p}: a probability, 0–1");
    }
    let loaded = a.input.load()?;
    let design = super::input::required_design(&loaded)?;
    let ev = a.evaluators.as_deref().map(super::retrain::load_evaluators).transpose()?;
    let opts = PlannerOptions {
        search: SearchOptions {
            lambda: a.lambda,
            weight: a.weight,
            max_expansions: a.max_expansions,
            bricks_per_assignment: a.bricks_per_assignment.unwrap_or(if ev.is_some() {
                campaign::planning::EVALUATOR_BRICKS_PER_ASSIGNMENT
            } else {
                1
            }),
            ..Default::default()
        },
        verify_threshold: a.verify_threshold.or(ev.as_ref().map(|_| campaign::planning::DEFAULT_VERIFY_THRESHOLD)),
        verify_budget: match a.objective {
            ObjectiveArg::Throughput => a.verify_budget,
            ObjectiveArg::Success => a.verify_budget.or(ev.as_ref().map(|_| campaign::planning::DEFAULT_VERIFY_BUDGET)),
        },
        objective: match a.objective {
            ObjectiveArg::Throughput => planner::Objective::Throughput,
            ObjectiveArg::Success => planner::Objective::Success,
        },
        reset_s: a.reset_s,
        min_success: a.min_success,
        spares: ev.is_some(),
        structure_looks: a.structure_looks.unwrap_or(if ev.is_some() {
            campaign::planning::DEFAULT_STRUCTURE_LOOKS
        } else {
            1
        }),
    };
    let costs = campaign::planning::Costs::new(ev.as_ref());
    let cost = costs.model();
    let t0 = std::time::Instant::now();
    let (plan, stats) = match plan(&loaded.graph, &loaded.cell, design, cost, &opts) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{e}");
            return Ok(ExitCode::from(1));
        }
    };
    let elapsed = t0.elapsed();
    println!(
        "plan {} for design {:?} ({} steps, {} actions), cost model {}, planned in {:.1} ms (kinematics {:.1} ms, search {:.1} ms)",
        plan.plan_id,
        plan.design,
        plan.steps.len(),
        plan.actions.len(),
        plan.cost_model,
        elapsed.as_secs_f64() * 1e3,
        stats.problem_ms,
        stats.search_ms
    );
    println!(
        "{:>4}  {:<24} {:<22} {:<14} {:>8} {:>7} {:>9}  support",
        "step", "meta skill", "robot(s)", "brick", "time s", "p_fail", "unplaced"
    );
    for s in &plan.steps {
        let sup = match (s.support, s.support_chosen_by_planner) {
            (Some(p), true) => format!("({}, {}, {}) added by planner", p.x, p.y, p.z),
            (Some(p), false) => format!("({}, {}, {})", p.x, p.y, p.z),
            (None, _) => "-".into(),
        };
        println!(
            "{:>4}  {:<24} {:<22} {:<14} {:>8.1} {:>7.3} {:>9}  {sup}",
            s.step_index,
            s.meta_skill,
            s.robots.join("+"),
            s.brick,
            s.expected_duration_s,
            s.p_fail,
            s.p_unplaced.map(|p| format!("{p:.4}")).unwrap_or_else(|| "-".into())
        );
    }
    let tpg = plan.tpg.as_ref().expect("planner builds the TPG");
    println!(
        "makespan: sequential {:.1} s, TPG {:.1} s ({:.2}x); search: {} expansions, schedule estimate {:.1} s{}",
        tpg.sequential_s,
        tpg.makespan_s,
        tpg.makespan_s / tpg.sequential_s,
        stats.expansions,
        stats.search_makespan_s,
        if stats.greedy { " (budget reached: completed greedily)" } else { "" }
    );
    let checks: Vec<&schema::plan::PlanAction> = plan.actions.iter().filter(|x| x.inserted).collect();
    if !checks.is_empty() {
        let mut by: std::collections::BTreeMap<&str, usize> = Default::default();
        for c in &checks {
            *by.entry(c.skill.as_str()).or_default() += 1;
        }
        println!(
            "perception checks: {} inserted ({}) where an unnoticed failure is likelier than {}",
            checks.len(),
            by.iter().map(|(k, n)| format!("{k} ×{n}")).collect::<Vec<_>>().join(", "),
            plan.verify_threshold.map(|t| format!("{t:.3}")).unwrap_or_default()
        );
    }
    for n in &plan.notes[..plan.notes.len().saturating_sub(1)] {
        println!("note: {n}");
    }
    if opts.verify_threshold.is_some() {
        print_policies(&plan, &loaded, design, cost, &opts)?;
    }
    if a.tpg {
        let cp = planner::tpg::critical_path(tpg);
        let mut by_step: Vec<(u32, String, f64)> = vec![];
        for &n in &cp {
            let node = &tpg.nodes[n];
            let act = &plan.actions[node.action];
            match by_step.last_mut() {
                Some((s, r, d)) if *s == act.step_index && *r == node.robot => *d += node.duration_s,
                _ => by_step.push((act.step_index, node.robot.clone(), node.duration_s)),
            }
        }
        println!("TPG critical path ({} nodes):", cp.len());
        for (s, r, d) in &by_step {
            println!("  step {s:>3} {r:<12} {d:>6.1} s");
        }
        println!("TPG inter-robot edges:");
        for e in tpg.edges.iter().filter(|e| e.kind != schema::plan::TpgEdgeKind::IntraRobot) {
            let (f, t) = (&tpg.nodes[e.from], &tpg.nodes[e.to]);
            println!("  {:>4} → {:<4} {:<10} {}", f.action, t.action, format!("{:?}", e.kind).to_lowercase(), e.reason);
        }
    }
    let write = |path: &PathBuf, text: String| -> anyhow::Result<()> {
        std::fs::write(path, text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        println!("wrote {}", path.display());
        Ok(())
    };
    if let Some(p) = &a.out {
        write(p, serde_json::to_string_pretty(&plan)?)?;
    }
    if let Some(p) = &a.tpg_dot {
        write(p, planner::tpg::to_dot(&plan, tpg))?;
    }
    if let Some(p) = &a.aidf_out {
        write(p, serde_json::to_string_pretty(&planner::aidf_export::export(&plan, &loaded.graph, design))?)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Prints the chosen plan's predicted success, makespan, check overhead and throughput beside
/// the two reference policies' (no checks, every check).
fn print_policies(
    chosen: &schema::plan::Plan,
    loaded: &schema::load::Loaded,
    design: &schema::design::Design,
    cost: &dyn planner::CostModel,
    opts: &PlannerOptions,
) -> anyhow::Result<()> {
    use campaign::planning::Policy;
    let mut rows = vec![(Policy::Chosen, chosen.clone())];
    for p in Policy::REFERENCES {
        let (other, _) = plan(&loaded.graph, &loaded.cell, design, cost, &p.options(opts))?;
        rows.push((p, other));
    }
    let makespan = |p: &schema::plan::Plan| p.tpg.as_ref().map(|t| t.makespan_s).unwrap_or(0.0);
    let bare = makespan(&rows[1].1);
    println!(
        "check policies (predicted; throughput = successful builds per hour, {:.0} s reset after a failure):",
        opts.reset_s
    );
    println!(
        "  {:<12} {:>7} {:>9} {:>10} {:>9} {:>10}",
        "policy", "checks", "success", "makespan s", "overhead", "builds/h"
    );
    for (p, plan) in &rows {
        println!(
            "  {:<12} {:>7} {:>8.1}% {:>10.1} {:>8.1}% {:>10.2}",
            p.name(),
            plan.actions.iter().filter(|x| x.inserted).count(),
            100.0 * plan.planned_success().unwrap_or(0.0),
            makespan(plan),
            100.0 * (makespan(plan) / bare.max(1e-9) - 1.0),
            plan.planned_throughput(opts.reset_s).unwrap_or(0.0)
        );
    }
    Ok(())
}
