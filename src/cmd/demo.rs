//! `skillbase demo`: the closed improvement loop on the embedded default (a directory under the
//! current one, no server). For each design: baseline runs planned with the static cost model →
//! ingest → retrain → runs planned with the fitted evaluators (and executed with their bandit and
//! calibration corrector) → ingest → retrain, for up to `--rounds` improved rounds. Prints the
//! paper's Table I analog per design (before vs after), the top failure transitions, the bandit's
//! regret against the hidden world, and writes an HTML report with plots.
//!
//! Every round runs the same run indices (same brick wear, same calibration drift) with fresh
//! seeds, so before and after face the same cell, but for the bricks replaced after a retrain
//! flagged them worn out (`--replace-above`; `--no-replace` keeps every brick); each round's runs
//! start after the previous round's, so the held-out runs of a retrain are the newest round's.

use super::retrain::{planner_options, SimAdvisor};
use clap::Args;
use evaluators::advice::BanditKind;
use evaluators::model::Evaluators;
use indicatif::{ProgressBar, ProgressStyle};
use replay::world::FailureInputs;
use replay::{Mode, RunResult, RunSpec, WorldConfig};
use schema::load::{InputSpec, Loaded};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Marker file of a demo directory (so a rerun may clear it).
const MARKER: &str = ".skillbase-demo";

/// Arguments of `demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Demo directory (runs/, lake/, registry/, report.html); cleared on a rerun.
    #[arg(long, default_value = "skillbase-demo")]
    pub out: PathBuf,
    /// An AIDF checkout: adds its faucet and fish_high designs (default designs then: faucet,
    /// fish_high, tower, hanger).
    #[arg(long, value_name = "DIR", env = "AIDF_PROJECT_ROOT")]
    pub aidf_root: Option<PathBuf>,
    /// Designs, comma-separated (bundled: tower, overhang, hanger, block24; AIDF names with --aidf-root).
    #[arg(long, value_delimiter = ',')]
    pub designs: Vec<String>,
    /// Runs per design per round (default 24; 8 with --quick).
    #[arg(long)]
    pub runs: Option<u32>,
    /// Improved rounds after the baseline (default 2; 1 with --quick).
    #[arg(long)]
    pub rounds: Option<u32>,
    /// A one-minute version: fewer runs and rounds.
    #[arg(long)]
    pub quick: bool,
    /// Seed of the first run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// World configuration (docs/world-config.md); default: the bundled world.
    #[arg(long, value_name = "FILE")]
    pub world: Option<PathBuf>,
    /// Signal rate of the simulated logs (Hz; the evaluators do not need more).
    #[arg(long, default_value_t = 20)]
    pub signal_hz: u32,
    /// Cap on the makespan the improved plans' perception checks may add (fraction; default 0.15;
    /// a large value such as 10 puts a check wherever an unnoticed failure is likelier than 0.2%).
    #[arg(long, value_name = "FRACTION")]
    pub verify_budget: Option<f64>,
    /// Parallel simulation workers (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// After each retrain, replace the bricks whose predicted next pick fails likelier than this
    /// with new ones, and during the next round swap every brick once the fitted wear trend says
    /// its next pick would (the cell's operator following the evaluators' maintenance list and
    /// use limit: the world's `wear.replaced` and `wear.replace_after_uses`, printed per round and
    /// counted in the table's `new` column).
    #[arg(long, value_name = "P", default_value_t = 0.15)]
    pub replace_above: f64,
    /// Replace no bricks (the cell keeps the bricks it started with).
    #[arg(long)]
    pub no_replace: bool,
}

/// One design's results in one round.
#[derive(Debug, Clone, Default)]
struct RoundStats {
    runs: u32,
    successes: u32,
    /// The plan's own success prediction ([`schema::plan::Plan::planned_success`]).
    planned: Option<f64>,
    survival: f64,
    makespan_tpg: f64,
    makespan_seq: f64,
    checks: usize,
    check_overhead: f64,
    /// TPG makespan of the round's plan without its checks (s; 0 when it has none).
    bare_makespan: f64,
    /// The plan's structure checks were planned before any alarm was logged: their false alarms
    /// were priced at the assumed intervention pause and the prior's false-alarm rate.
    pause_assumed: bool,
    repairs: u32,
    /// Structure-check alarms over an intact structure (each a pause that repaired nothing).
    false_alarms: u32,
    /// The world's intervention pause per alarm (s).
    pause_s: f64,
    places: u64,
    misaligned: u64,
    /// Failed runs by why they ended: (aborted after retries, collapsed, completed with defects).
    lost: (u32, u32, u32),
    evaluator: String,
    /// Bricks replaced by new ones before this round or during it (the maintenance rule).
    replaced: usize,
}

struct DesignCtx {
    name: String,
    loaded: Loaded,
    design: schema::design::Design,
}

fn load_designs(a: &DemoArgs) -> anyhow::Result<Vec<DesignCtx>> {
    let names: Vec<String> = if !a.designs.is_empty() {
        a.designs.clone()
    } else if a.aidf_root.is_some() {
        ["faucet", "fish_high", "tower", "hanger"].map(String::from).to_vec()
    } else {
        ["tower", "overhang", "hanger", "block24"].map(String::from).to_vec()
    };
    let mut out = vec![];
    for n in names {
        let (loaded, design) = if n == "block24" {
            let mut l = schema::load::load(&InputSpec::default()).map_err(|e| anyhow::anyhow!("{e}"))?;
            let mut d = planner::bench::synthetic_block(24, &l.cell.library);
            d.name = "block24".into();
            l.design = Some(d.clone());
            (l, d)
        } else {
            let bundled = schema::load::bundled_design_names().contains(&n.as_str());
            let spec = InputSpec {
                aidf_root: if bundled { None } else { a.aidf_root.clone() },
                graph: None,
                design: Some(n.clone()),
            };
            let l = schema::load::load(&spec).map_err(|e| anyhow::anyhow!("design {n}: {e}"))?;
            let d = l.design.clone().ok_or_else(|| anyhow::anyhow!("design {n}: not found"))?;
            (l, d)
        };
        out.push(DesignCtx { name: n, loaded, design });
    }
    Ok(out)
}

fn prepare_dir(out: &Path) -> anyhow::Result<()> {
    if out.exists() {
        let empty = std::fs::read_dir(out).map(|mut d| d.next().is_none()).unwrap_or(false);
        if !empty && !out.join(MARKER).exists() {
            anyhow::bail!("{}: exists and is not a skillbase demo directory; choose another --out", out.display());
        }
        for sub in ["runs", "lake", "registry", "report.html"] {
            let p = out.join(sub);
            if p.is_dir() {
                std::fs::remove_dir_all(&p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            } else if p.exists() {
                std::fs::remove_file(&p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            }
        }
    }
    std::fs::create_dir_all(out).map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
    std::fs::write(out.join(MARKER), "skillbase demo directory\n")?;
    Ok(())
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    let runs = a.runs.unwrap_or(if a.quick { 8 } else { 24 }).max(2);
    let rounds = a.rounds.unwrap_or(if a.quick { 1 } else { 2 }).clamp(1, 3);
    let mut world = WorldConfig::load(a.world.as_deref()).map_err(|e| anyhow::anyhow!(e))?;
    world.signal_rate_hz = a.signal_hz.clamp(1, 10_000);
    let designs = load_designs(&a)?;
    prepare_dir(&a.out)?;
    let lake = a.out.join("lake").display().to_string();
    let registry = a.out.join("registry");
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    println!(
        "skillbase demo: {} designs ({}), {runs} runs each per round, baseline + {rounds} improved round(s) → {}",
        designs.len(),
        designs.iter().map(|d| d.name.as_str()).collect::<Vec<_>>().join(", "),
        a.out.display()
    );
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let total = u64::from(runs) * designs.len() as u64 * u64::from(rounds + 1);
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg:<28} [{bar:30}] {pos}/{len} runs {elapsed_precise}")
            .unwrap()
            .progress_chars("=> "),
    );
    let mut stats: Vec<Vec<RoundStats>> = vec![vec![]; designs.len()];
    let mut run_round: HashMap<String, u32> = HashMap::new();
    let mut ev: Option<Evaluators> = None;
    // design → brick → times replaced (from the world file's own `wear.replaced` on), and how
    // many were replaced before the next round
    let mut replaced: BTreeMap<String, BTreeMap<String, u32>> = world.wear.replaced.clone();
    let mut new_bricks: HashMap<String, usize> = HashMap::new();
    for round in 0..=rounds {
        let dir = a.out.join("runs").join(format!("round{round}"));
        std::fs::create_dir_all(&dir)?;
        let mut files = vec![];
        for (di, d) in designs.iter().enumerate() {
            bar.set_message(format!("round {round}: {}", d.name));
            let static_cost = planner::StaticCostModel::default();
            let cost: &dyn planner::CostModel = match &ev {
                Some(e) => e,
                None => &static_cost,
            };
            let mut opts = planner_options(ev.as_ref());
            if let (Some(_), Some(b)) = (&ev, a.verify_budget) {
                opts.verify_budget = Some(b);
            }
            let (plan, _) = planner::plan(&d.loaded.graph, &d.loaded.cell, &d.design, cost, &opts)
                .map_err(|e| anyhow::anyhow!("planning {}: {e}", d.name))?;
            let checks = plan.actions.iter().filter(|x| x.inserted).count();
            let (check_overhead, bare_makespan) = if checks > 0 {
                let mut o = opts.clone();
                o.verify_threshold = None;
                let (bare, _) = planner::plan(&d.loaded.graph, &d.loaded.cell, &d.design, cost, &o)?;
                let m = |p: &schema::plan::Plan| p.tpg.as_ref().map(|t| t.makespan_s).unwrap_or(0.0);
                (m(&plan) / m(&bare).max(1e-9) - 1.0, m(&bare))
            } else {
                (0.0, 0.0)
            };
            let looks = plan.actions.iter().any(|x| x.inserted && x.skill == schema::plan::STRUCTURE_CHECK);
            let pause_assumed = looks && ev.as_ref().is_some_and(|e| e.intervention_s.is_none());
            // each round happens after the previous one (run k starts k hours after the round's epoch)
            let mut round_world = world.clone();
            round_world.wear.replaced = replaced.clone();
            if let (Some(e), false) = (&ev, a.no_replace) {
                // the maintenance rule from the fitted trend: no brick picked past --replace-above
                round_world.wear.replace_after_uses = e.wear.use_limit(a.replace_above);
            }
            round_world.epoch_ns += u64::from(round) * u64::from(runs + 1) * 3_600_000_000_000;
            let results = simulate_round(
                &a,
                &d.loaded,
                &d.design,
                &plan,
                &round_world,
                ev.as_ref(),
                round,
                runs,
                jobs,
                &dir,
                &bar,
            )?;
            // the bricks the maintenance rule swapped during the round: the next round starts
            // with the new ones (their serials carried into `wear.replaced`)
            let mut swapped = 0;
            if round_world.wear.replace_after_uses.is_some() {
                let start = replay::sim::brick_states(&round_world, &d.design, 0);
                for (b, last) in replay::sim::brick_states(&round_world, &d.design, runs - 1) {
                    let first = start.get(&b).map(|x| x.serial).unwrap_or(0);
                    if last.serial > first {
                        swapped += (last.serial - first) as usize;
                        replaced.entry(d.design.name.clone()).or_default().insert(b, last.serial);
                    }
                }
            }
            let mut s = RoundStats {
                checks,
                check_overhead,
                bare_makespan,
                pause_assumed,
                pause_s: round_world.detection.repair_s,
                planned: plan.planned_success(),
                evaluator: plan.cost_model.clone(),
                replaced: new_bricks.remove(&d.design.name).unwrap_or(0) + swapped,
                ..Default::default()
            };
            for (r, seq_makespan, path) in &results {
                s.runs += 1;
                s.successes += (r.outcome == schema::log::Outcome::Success) as u32;
                s.survival += f64::from(r.survival_length);
                s.makespan_tpg += r.makespan_s;
                s.makespan_seq += seq_makespan;
                s.repairs += r.repairs;
                s.false_alarms += r.false_alarms;
                use schema::log::reason;
                match r.reason.as_str() {
                    reason::ABORTED_AFTER_RETRIES => s.lost.0 += 1,
                    reason::COLLAPSE => s.lost.1 += 1,
                    reason::COMPLETED_WITH_DEFECTS => s.lost.2 += 1,
                    _ => {}
                }
                run_round.insert(r.run_id.clone(), round);
                files.push(path.clone());
            }
            let n = f64::from(s.runs.max(1));
            s.survival /= n;
            s.makespan_tpg /= n;
            s.makespan_seq /= n;
            stats[di].push(s);
        }
        bar.set_message(format!("round {round}: ingest + retrain"));
        let reports = rt.block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {}))?;
        if let Some(bad) = reports.iter().find(|r| matches!(r.status, ingest::FileStatus::Failed(_))) {
            anyhow::bail!("ingest of {} failed: {:?}", bad.path, bad.status);
        }
        let report = rt.block_on(evaluators::retrain::retrain(
            &lake,
            &registry,
            &evaluators::retrain::RetrainOptions::default(),
        ))?;
        bar.suspend(|| {
            for l in &report.lines {
                println!("  round {round}: retrain: {l}");
            }
        });
        let mut e = super::retrain::load_evaluators(&registry.join("current"))?;
        if round < rounds && !a.no_replace {
            for d in &designs {
                let worn = e.wear.worn(&d.design.name, a.replace_above);
                if worn.is_empty() {
                    continue;
                }
                let list: Vec<String> = worn.iter().map(|(b, p)| format!("{b} ({p:.2})")).collect();
                bar.suspend(|| {
                    println!(
                        "  round {round}: replace worn bricks (predicted pick failure > {}): {}: {}",
                        a.replace_above,
                        d.design.name,
                        list.join(", ")
                    )
                });
                new_bricks.insert(d.design.name.clone(), worn.len());
                for (b, _) in worn {
                    *replaced.entry(d.design.name.clone()).or_default().entry(b).or_default() += 1;
                }
            }
        }
        if round < rounds && !a.no_replace {
            let rule = match e.wear.use_limit(a.replace_above) {
                Some(l) => format!(
                    "swap each brick at {l} uses (a new brick's pick fails likelier than {} from there)",
                    a.replace_above
                ),
                None => format!("no use limit (the wear trend stays under {} for a new brick)", a.replace_above),
            };
            bar.suspend(|| println!("  round {round}: maintenance rule for round {}: {rule}", round + 1));
        }
        // the operator records the replacements in the registry (`skillbase maintain replace`),
        // whose serving evaluators then treat the new bricks as new until a retrain sees them
        let items: Vec<_> = replaced
            .iter()
            .flat_map(|(d, bricks)| bricks.iter().map(|(b, s)| (d.clone(), b.clone(), Some(*s))))
            .collect();
        if !items.is_empty() {
            evaluators::registry::Registry::open(&registry)?.record_replacements(&items)?;
            e = super::retrain::load_evaluators(&registry.join("current"))?;
        }
        ev = Some(e);
    }
    bar.finish_and_clear();

    // per-round placement counts from the lake (through the same read path as the evaluators)
    let data = rt.block_on(evaluators::data::load(&lake, query::AsOf::Latest))?;
    let name_of: Vec<&str> = designs.iter().map(|d| d.design.name.as_str()).collect();
    for inv in &data.invocations {
        let (Some(&round), Some(di)) = (run_round.get(&inv.run_id), name_of.iter().position(|n| *n == inv.design))
        else {
            continue;
        };
        if inv.skill.starts_with("Place") {
            let s = &mut stats[di][round as usize];
            s.places += 1;
            s.misaligned += (inv.failure_mode.as_deref() == Some("misaligned")) as u64;
        }
    }
    let ev = ev.expect("at least one retrain");
    print_table(&designs, &stats);
    // like with like: the truth over the invocations the serving model was fitted on (the lake as
    // of its watermark, less its held-out runs), not over later rounds run with the corrector
    let seen = match ev.watermark.lake_version {
        Some(v) => rt.block_on(evaluators::data::load(&lake, query::AsOf::Version(v)))?,
        None => data.clone(),
    };
    let held: std::collections::HashSet<&str> = ev.watermark.holdout_runs.iter().map(String::as_str).collect();
    let fitted: Vec<&evaluators::data::Invocation> =
        seen.invocations.iter().filter(|i| !held.contains(i.run_id.as_str())).collect();
    let fitted_runs = seen.runs.iter().filter(|r| !held.contains(r.run_id.as_str())).count();
    let truth = truth_vs_estimate(&world, &ev, &fitted);
    println!(
        "\nper-skill failure probability: estimate (v{}) vs hidden truth over the {fitted_runs} runs v{} was fitted on",
        ev.version, ev.version
    );
    println!("  {:<22} {:>9} {:>19} {:>9} {:>7}", "skill", "estimate", "95% interval", "truth", "n");
    for t in &truth {
        println!("  {:<22} {:>9.4} [{:>7.4}, {:>7.4}] {:>9.4} {:>7}", t.0, t.1, t.2, t.3, t.4, t.5);
    }
    println!("\nperception checks and defects: estimate (v{}) vs hidden world", ev.version);
    let d = &world.detection;
    let (n, k) = ev.structure_recall;
    println!(
        "  {:<22} {:>9.4} {:>9.4}   ({k} alarms in {n} checks over a defect)",
        "AnomalyCheck recall",
        ev.p_recall(schema::plan::STRUCTURE_CHECK),
        d.structure_tpr
    );
    for check in planner::assemble::PER_ACTION_CHECKS {
        println!("  {:<22} {:>9.4} {:>9.4}", format!("{check} recall"), ev.p_recall(check), d.perception_tpr);
    }
    let (n, k) = ev.collapse;
    println!(
        "  {:<22} {:>9.4} {:>9.4}   ({k} collapses in {n} step ends with an unnoticed defect)",
        "collapse per step",
        ev.p_collapse(),
        world.failure.collapse_per_step_after_defect
    );
    let regret = regret_by_round(&world, &data, &run_round, ev.thompson.kappa);
    println!("\ntransit algorithm choice: cumulative regret against the hidden world's best algorithm per context");
    for (round, (pulls, reg)) in &regret {
        println!(
            "  round {round}: {pulls} transits, regret {reg:.2} ({:.4} per transit)",
            reg / (*pulls).max(1) as f64
        );
    }
    println!("\ntop failure transitions (stats transitions):");
    let ctx = rt.block_on(query::open(&lake, &query::SessionOptions::default()))?;
    let batches = rt.block_on(query::analysis(&ctx, "transitions"))?;
    if let Some(first) = batches.first() {
        let all = deltalake::arrow::compute::concat_batches(&first.schema(), &batches)?;
        let top = all.slice(0, all.num_rows().min(5));
        for line in query::display::table(&[top])?.lines() {
            println!("  {line}");
        }
    }
    let html = report_html(&designs, &stats, &truth, &regret);
    let report = a.out.join("report.html");
    std::fs::write(&report, html).map_err(|e| anyhow::anyhow!("{}: {e}", report.display()))?;
    println!(
        "\nreport: {}   lake: {lake}   evaluators: {}/current   try: skillbase stats transitions --lake {lake}",
        report.display(),
        registry.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The planned check overhead, starred when the plan's looks were planned before any alarm was
/// logged ([`assumed_pauses`]).
fn overhead_cell(s: &RoundStats) -> String {
    format!("{:.1}%{}", 100.0 * s.check_overhead, if s.pause_assumed { "*" } else { "" })
}

/// What a starred overhead means.
fn assumed_note() -> String {
    format!(
        "planned before any alarm was logged: the looks' false alarms are priced at the assumed intervention \
         pause ({:.0} s) and false-alarm rate ({:.0}%), included in the planned overhead (alarms r/f: repairs / \
         false alarms)",
        planner::assemble::ASSUMED_INTERVENTION_S,
        100.0 * planner::assemble::CHECK_FALSE_ALARM
    )
}

/// Per round whose looks were planned before any alarm was logged: what their false alarms cost,
/// measured ("tower after1: 2 false alarm(s) in 24 runs paused the cell 2.5 s per run, 13.2% of
/// the plan without checks").
fn assumed_pauses(designs: &[DesignCtx], stats: &[Vec<RoundStats>]) -> Vec<String> {
    let mut out = vec![];
    for (d, rounds) in designs.iter().zip(stats) {
        for (r, s) in rounds.iter().enumerate().filter(|(_, s)| s.pause_assumed) {
            let per_run = f64::from(s.false_alarms) * s.pause_s / f64::from(s.runs.max(1));
            out.push(format!(
                "{} after{r}: {} false alarm(s) in {} runs paused the cell {per_run:.1} s per run, {:.1}% of the plan \
                 without checks (planned overhead {:.1}%)",
                d.name,
                s.false_alarms,
                s.runs,
                100.0 * per_run / s.bare_makespan.max(1e-9),
                100.0 * s.check_overhead
            ));
        }
    }
    out
}

/// The planned success of a round as a table cell ("–" without one).
fn planned_cell(s: &RoundStats) -> String {
    s.planned.map(|p| format!("{:.0}%", 100.0 * p)).unwrap_or_else(|| "–".into())
}

/// A simulated run: its result, the sequential makespan of the same run, its log file.
type SimulatedRun = (RunResult, f64, PathBuf);

/// Simulates one design's runs of a round; returns (result, sequential makespan, file).
#[allow(clippy::too_many_arguments)]
fn simulate_round(
    a: &DemoArgs,
    loaded: &Loaded,
    design: &schema::design::Design,
    plan: &schema::plan::Plan,
    world: &WorldConfig,
    ev: Option<&Evaluators>,
    round: u32,
    runs: u32,
    jobs: usize,
    dir: &Path,
    bar: &ProgressBar,
) -> anyhow::Result<Vec<SimulatedRun>> {
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<(u32, Result<SimulatedRun, String>)>> = Mutex::new(vec![]);
    std::thread::scope(|s| {
        for _ in 0..jobs.min(runs as usize) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst) as u32;
                if k >= runs {
                    break;
                }
                let seed = a.seed + u64::from(round) * 100_000 + u64::from(k);
                let path = dir.join(format!("{}-tpg-s{seed}-r{k}.mcap", design.name));
                let one =
                    |mode: Mode, w: &mut dyn FnMut(&RunSpec, &mut dyn replay::Advisor) -> Result<RunResult, String>| {
                        let spec = RunSpec { seed, run_index: k, mode };
                        match ev {
                            Some(e) => w(&spec, &mut SimAdvisor::new(e, BanditKind::Thompson, true, seed)),
                            None => w(&spec, &mut replay::NoAdvisor),
                        }
                    };
                let r = (|| {
                    let f = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                    let mut f = Some(std::io::BufWriter::new(f));
                    let tpg = one(Mode::Tpg, &mut |spec, adv| {
                        replay::simulate_with(f.take().unwrap(), &loaded.graph, design, plan, world, spec, adv)
                            .map_err(|e| e.to_string())
                    })?;
                    // the same run executed one robot at a time (same outcomes): its makespan only
                    let seq = one(Mode::Sequential, &mut |spec, adv| {
                        replay::simulate_with(
                            std::io::Cursor::new(Vec::new()),
                            &loaded.graph,
                            design,
                            plan,
                            world,
                            spec,
                            adv,
                        )
                        .map_err(|e| e.to_string())
                    })?;
                    Ok((tpg, seq.makespan_s, path.clone()))
                })();
                out.lock().unwrap().push((k, r));
                bar.inc(1);
            });
        }
    });
    let mut v = out.into_inner().unwrap();
    v.sort_by_key(|x| x.0);
    v.into_iter().map(|(k, r)| r.map_err(|e| anyhow::anyhow!("{} run {k}: {e}", design.name))).collect()
}

fn print_table(designs: &[DesignCtx], stats: &[Vec<RoundStats>]) {
    println!("\nTable I analog (simulated dual-arm cell; before = static cost model, after = fitted evaluators)");
    println!(
        "{:<10} {:<7} {:>5} {:>8} {:>8} {:>9} {:>10} {:>10} {:>7} {:>9} {:>10} {:>11} {:>9} {:>4}  cost model",
        "design",
        "round",
        "runs",
        "success",
        "planned",
        "survival",
        "seq s",
        "TPG s",
        "checks",
        "overhead",
        "alarms r/f",
        "misaligned",
        "lost a/c/d",
        "new"
    );
    for (d, rounds) in designs.iter().zip(stats) {
        for (r, s) in rounds.iter().enumerate() {
            println!(
                "{:<10} {:<7} {:>5} {:>7.0}% {:>8} {:>9.1} {:>10.1} {:>10.1} {:>7} {:>9} {:>10} {:>6} / {:<4} {:>9} {:>4}  {}",
                d.name,
                if r == 0 { "before".to_string() } else { format!("after{r}") },
                s.runs,
                100.0 * f64::from(s.successes) / f64::from(s.runs.max(1)),
                planned_cell(s),
                s.survival,
                s.makespan_seq,
                s.makespan_tpg,
                s.checks,
                overhead_cell(s),
                format!("{}/{}", s.repairs, s.false_alarms),
                s.misaligned,
                s.places,
                format!("{}/{}/{}", s.lost.0, s.lost.1, s.lost.2),
                s.replaced,
                s.evaluator
            );
        }
    }
    let assumed = assumed_pauses(designs, stats);
    if !assumed.is_empty() {
        println!("* {}; measured:", assumed_note());
        for line in assumed {
            println!("  {line}");
        }
    }
    println!("\nsuccess after improvement, the improved rounds pooled (95% Wilson interval; a round of a few dozen runs is noisy):");
    for line in pooled_after(designs, stats) {
        println!("  {line}");
    }
}

/// Per design, its improved rounds' runs pooled: "name: s/n = x% [lo%, hi%] (rounds after1–afterK)".
fn pooled_after(designs: &[DesignCtx], stats: &[Vec<RoundStats>]) -> Vec<String> {
    designs
        .iter()
        .zip(stats)
        .filter(|(_, rounds)| rounds.len() > 1)
        .map(|(d, rounds)| {
            let (s, n) = rounds[1..].iter().fold((0u32, 0u32), |(s, n), r| (s + r.successes, n + r.runs));
            let pct = 100.0 * f64::from(s) / f64::from(n.max(1));
            let interval = query::udf::wilson(f64::from(s), f64::from(n), 0.95)
                .map(|(lo, hi)| format!(" [{:.1}%, {:.1}%]", 100.0 * lo, 100.0 * hi))
                .unwrap_or_default();
            let k = rounds.len() - 1;
            let which = if k == 1 { "round after1".to_string() } else { format!("rounds after1–after{k}") };
            format!("{:<10} {s}/{n} = {pct:.1}%{interval} ({which})", d.name)
        })
        .collect()
}

/// (skill key, estimate, lo, hi, truth, n) per skill key.
type TruthRow = (String, f64, f64, f64, f64, u64);

/// Per skill key: the fitted estimate and the mean hidden failure probability of the
/// given invocations (the world's failure model at each invocation's logged context).
fn truth_vs_estimate(
    world: &WorldConfig,
    ev: &Evaluators,
    invocations: &[&evaluators::data::Invocation],
) -> Vec<TruthRow> {
    let mut acc: BTreeMap<String, (f64, u64)> = BTreeMap::new();
    for i in invocations {
        let p = world.true_p_fail(&FailureInputs {
            skill: &i.skill,
            policy: &i.policy,
            cluttered: i.cluttered,
            brick_uses: i.brick_uses.max(0) as u32,
            offset_mm: i.sim_residual_offset_mm.unwrap_or(0.0),
            layer: i.layer,
            supported: i.supported,
        });
        let e = acc.entry(evaluators::failure::skill_key(&i.skill, &i.policy)).or_default();
        e.0 += p;
        e.1 += 1;
    }
    ev.failure
        .skills()
        .into_iter()
        .filter_map(|(k, _, _, p, lo, hi)| acc.get(&k).map(|(s, n)| (k, p, lo, hi, s / *n as f64, *n)))
        .collect()
}

/// Per round: (transits, cumulative regret) of the logged transit algorithm choices.
fn regret_by_round(
    world: &WorldConfig,
    data: &evaluators::data::TrainingData,
    run_round: &HashMap<String, u32>,
    kappa: f64,
) -> BTreeMap<u32, (u64, f64)> {
    let mut out: BTreeMap<u32, (u64, f64)> = BTreeMap::new();
    for i in data.invocations.iter().filter(|i| i.skill == "Transit") {
        let Some(&round) = run_round.get(&i.run_id) else { continue };
        let best = ["rrt_connect", "bit_star"]
            .iter()
            .map(|p| world.transit_reward(p, i.cluttered, kappa))
            .fold(f64::NEG_INFINITY, f64::max);
        let e = out.entry(round).or_default();
        e.0 += 1;
        e.1 += best - world.transit_reward(&i.policy, i.cluttered, kappa);
    }
    out
}

fn report_html(
    designs: &[DesignCtx],
    stats: &[Vec<RoundStats>],
    truth: &[TruthRow],
    regret: &BTreeMap<u32, (u64, f64)>,
) -> String {
    let (w, h, pad) = (520.0, 260.0, 40.0);
    let colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];
    let rounds = stats.iter().map(|s| s.len()).max().unwrap_or(1).max(2);
    let legend = 90.0; // room right of the success plot for the design names
    let x = |r: usize| pad + (w - 2.0 * pad - legend) * r as f64 / (rounds - 1) as f64;
    let y = |v: f64| h - pad - (h - 2.0 * pad) * v;
    let mut svg1 = format!("<svg width='{w}' height='{h}' xmlns='http://www.w3.org/2000/svg'>");
    svg1 += &format!("<line x1='{pad}' y1='{}' x2='{}' y2='{}' stroke='black'/>", y(0.0), w - pad - legend, y(0.0));
    svg1 += &format!("<line x1='{pad}' y1='{}' x2='{pad}' y2='{}' stroke='black'/>", y(0.0), y(1.0));
    for t in [0.0, 0.5, 0.9, 1.0] {
        svg1 += &format!(
            "<text x='4' y='{}' font-size='10'>{:.0}%</text><line x1='{pad}' x2='{}' y1='{}' y2='{}' stroke='#ddd'/>",
            y(t) + 3.0,
            t * 100.0,
            w - pad - legend,
            y(t),
            y(t)
        );
    }
    for r in 0..rounds {
        svg1 += &format!(
            "<text x='{}' y='{}' font-size='10' text-anchor='middle'>{}</text>",
            x(r),
            h - pad + 14.0,
            if r == 0 { "baseline".to_string() } else { format!("round {r}") }
        );
    }
    for (k, (d, s)) in designs.iter().zip(stats).enumerate() {
        let c = colors[k % colors.len()];
        let pts: Vec<String> = s
            .iter()
            .enumerate()
            .map(|(r, st)| format!("{:.1},{:.1}", x(r), y(f64::from(st.successes) / f64::from(st.runs.max(1)))))
            .collect();
        svg1 += &format!("<polyline fill='none' stroke='{c}' stroke-width='2' points='{}'/>", pts.join(" "));
        svg1 += &format!(
            "<text x='{}' y='{}' font-size='11' fill='{c}'>{}</text>",
            w - pad - legend + 10.0,
            20.0 + 14.0 * k as f64,
            d.name
        );
    }
    svg1 += "</svg>";
    // estimate vs truth
    let maxp = truth.iter().map(|t| t.3.max(t.4)).fold(0.02, f64::max) * 1.1;
    let sx = |v: f64| pad + (w - 2.0 * pad) * v / maxp;
    let sy = |v: f64| h - pad - (h - 2.0 * pad) * v / maxp;
    let mut svg2 = format!("<svg width='{w}' height='{h}' xmlns='http://www.w3.org/2000/svg'>");
    svg2 += &format!(
        "<line x1='{}' y1='{}' x2='{}' y2='{}' stroke='#999' stroke-dasharray='4'/>",
        sx(0.0),
        sy(0.0),
        sx(maxp),
        sy(maxp)
    );
    svg2 += &format!("<text x='{}' y='{}' font-size='10'>truth → (max {maxp:.3})</text>", w / 2.0, h - 8.0);
    svg2 += "<text x='4' y='14' font-size='10'>estimate ↑</text>";
    for t in truth {
        svg2 += &format!(
            "<line x1='{0:.1}' x2='{0:.1}' y1='{1:.1}' y2='{2:.1}' stroke='#1f77b4'/><circle cx='{0:.1}' cy='{3:.1}' r='3' fill='#1f77b4'/><text x='{4:.1}' y='{3:.1}' font-size='9'>{5}</text>",
            sx(t.4),
            sy(t.2),
            sy(t.3),
            sy(t.1),
            sx(t.4) + 5.0,
            t.0
        );
    }
    svg2 += "</svg>";
    let mut rows = String::new();
    for (d, s) in designs.iter().zip(stats) {
        for (r, st) in s.iter().enumerate() {
            rows += &format!(
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.0}%</td><td>{}</td><td>{:.1}</td><td>{:.1}</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{} / {}</td><td>{} / {}</td><td>{} / {} / {}</td><td>{}</td></tr>",
                d.name,
                if r == 0 { "before".into() } else { format!("after {r}") },
                st.runs,
                100.0 * f64::from(st.successes) / f64::from(st.runs.max(1)),
                planned_cell(st),
                st.survival,
                st.makespan_seq,
                st.makespan_tpg,
                st.checks,
                overhead_cell(st),
                st.repairs,
                st.false_alarms,
                st.misaligned,
                st.places,
                st.lost.0,
                st.lost.1,
                st.lost.2,
                st.replaced
            );
        }
    }
    let pooled: String = pooled_after(designs, stats).iter().map(|l| format!("<li>{l}</li>")).collect();
    let assumed: String = match assumed_pauses(designs, stats) {
        u if u.is_empty() => String::new(),
        u => format!(
            "<p>* {}. Measured:</p><ul>{}</ul>",
            assumed_note(),
            u.iter().map(|l| format!("<li>{l}</li>")).collect::<String>()
        ),
    };
    let reg: String = regret
        .iter()
        .map(|(r, (n, g))| format!("<li>round {r}: {n} transits, cumulative regret {g:.2}</li>"))
        .collect();
    format!(
        "<!doctype html><html><head><meta charset='utf-8'><title>skillbase demo</title>\
         <style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}}</style></head><body>\
         <h1>skillbase closed-loop demo</h1>\
         <h2>Success rate per round</h2>{svg1}\
         <h2>Per-skill failure probability: estimate (95% interval) vs hidden truth</h2>{svg2}\
         <h2>Table I analog</h2><table><tr><th>design</th><th>round</th><th>runs</th><th>success</th><th>planned</th><th>survival</th><th>seq s</th><th>TPG s</th><th>checks</th><th>check overhead</th><th>alarms: repairs / false</th><th>misaligned / places</th><th>lost: aborted / collapsed / defects</th><th>new bricks</th></tr>{rows}</table>\
         {assumed}<p>Success after improvement, the improved rounds pooled (95% Wilson interval):</p><ul>{pooled}</ul>\
         <h2>Transit algorithm regret</h2><ul>{reg}</ul></body></html>"
    )
}
