//! Rounds of the closed loop. For each design: baseline runs planned with the static cost model
//! → ingest → retrain → runs planned with the fitted evaluators (and executed with their bandit
//! and calibration corrector) → ingest → retrain, for each improved round.
//!
//! Every round runs the same run indices (same brick wear, same calibration drift) with fresh
//! seeds, so before and after face the same cell. The exception is maintenance: bricks a retrain
//! flags as worn out are replaced, and during a round every brick is swapped at the fitted use
//! limit. Each round's runs start after the previous round's, so the held-out runs of a retrain
//! are the newest round's.

use crate::advisor::Advising;
use crate::designs::DesignCtx;
use crate::error::{io, CampaignError};
use crate::planning::Policy;
use crate::pool::{run_indexed, RunJob};
use crate::truth::{self, RateRow, TruthRow};
use deltalake::arrow::record_batch::RecordBatch;
use evaluators::advice::BanditKind;
use evaluators::model::Evaluators;
use replay::{Mode, RunResult, RunSpec, WorldConfig};
use schema::plan::Plan;
use schema::vocab::failure;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

/// Marker file of a campaign directory (so a rerun may clear it).
pub const MARKER: &str = ".skillbase-demo";
/// Seeds of round r start at `seed + r · ROUND_SEED_STRIDE`.
pub const ROUND_SEED_STRIDE: u64 = 100_000;

/// What a campaign runs.
#[derive(Debug, Clone)]
pub struct CampaignOptions {
    /// Campaign directory (runs/, lake/, registry/, report.html); cleared on a rerun.
    pub out: PathBuf,
    /// Runs per design per round.
    pub runs: u32,
    /// Improved rounds after the baseline.
    pub rounds: u32,
    /// Seed of the first run.
    pub seed: u64,
    /// The simulated cell.
    pub world: WorldConfig,
    /// Cap on the makespan the improved plans' checks may add (fraction); `None`: no cap, the
    /// checks are chosen for throughput.
    pub verify_budget: Option<f64>,
    /// A floor on the improved plans' predicted success (the most builds per hour among plans
    /// that reach it); `None`: no floor.
    pub min_success: Option<f64>,
    /// Parallel simulation workers.
    pub jobs: usize,
    /// Replace bricks whose predicted next pick fails likelier than this.
    pub replace_above: f64,
    /// Replace worn bricks at all (false: the cell keeps the bricks it started with).
    pub replace: bool,
    /// Apply the evaluators' calibration corrector when executing the improved rounds.
    pub corrector: bool,
}

/// What a campaign tells its caller while it runs.
pub trait Observer: Sync {
    /// The campaign starts `total_runs` runs.
    fn started(&self, _total_runs: u64) {}
    /// What it is doing now ("round 1: tower").
    fn status(&self, _what: &str) {}
    /// One run finished.
    fn run_done(&self) {}
    /// A line for the user (retrain results, maintenance).
    fn line(&self, _line: &str) {}
}

/// One design's results in one round.
#[derive(Debug, Clone, Default)]
pub struct RoundStats {
    /// Runs.
    pub runs: u32,
    /// Successful runs.
    pub successes: u32,
    /// The plan's own success prediction ([`schema::plan::Plan::planned_success`]).
    pub planned: Option<f64>,
    /// Mean bricks placed before a run ended.
    pub survival: f64,
    /// Mean TPG makespan (s).
    pub makespan_tpg: f64,
    /// Mean makespan of the same runs executed one robot at a time (s).
    pub makespan_seq: f64,
    /// Checks the planner inserted.
    pub checks: usize,
    /// Makespan the checks add to the plan (fraction).
    pub check_overhead: f64,
    /// TPG makespan of the round's plan without its checks (s; 0 when it has none).
    pub bare_makespan: f64,
    /// The plan's structure checks were planned before any alarm was logged: their false alarms
    /// were priced at the assumed intervention pause and the prior's false-alarm rate.
    pub pause_assumed: bool,
    /// Structure-check alarms that found a defect.
    pub repairs: u32,
    /// Structure-check alarms over an intact structure (each a pause that repaired nothing).
    pub false_alarms: u32,
    /// The world's intervention pause per alarm (s).
    pub pause_s: f64,
    /// Placements.
    pub places: u64,
    /// Placements that failed misaligned.
    pub misaligned: u64,
    /// Failed runs by why they ended: (aborted after retries, collapsed, completed with defects).
    pub lost: (u32, u32, u32),
    /// The cost model the round planned with.
    pub evaluator: String,
    /// Bricks replaced by new ones before this round or during it (the maintenance rule).
    pub replaced: usize,
    /// The runs' simulated time, each failed run with the world's reset after it (s).
    pub attempt_s: f64,
    /// The reference check policies on the same seeds and cell (improved rounds only), in
    /// [`Policy::REFERENCES`] order.
    pub references: Vec<PolicyRuns>,
}

impl RoundStats {
    /// Success rate (0 without runs).
    pub fn success_rate(&self) -> f64 {
        f64::from(self.successes) / f64::from(self.runs.max(1))
    }

    /// Measured throughput: successful builds per hour of cell time, resets included.
    pub fn throughput(&self) -> f64 {
        throughput(self.successes, self.attempt_s)
    }
}

/// Successful builds per hour of `attempt_s` seconds of cell time.
pub fn throughput(successes: u32, attempt_s: f64) -> f64 {
    if attempt_s > 0.0 {
        f64::from(successes) * 3600.0 / attempt_s
    } else {
        0.0
    }
}

/// One reference policy's runs in a round (outcomes only, not logged or learned from).
#[derive(Debug, Clone)]
pub struct PolicyRuns {
    /// The policy.
    pub policy: Policy,
    /// Runs.
    pub runs: u32,
    /// Successful runs.
    pub successes: u32,
    /// Simulated time with a reset after each failed run (s).
    pub attempt_s: f64,
    /// Summed simulated run time (s).
    pub run_s: f64,
    /// Its plan's predicted success.
    pub planned: Option<f64>,
    /// Checks its plan holds.
    pub checks: usize,
    /// Makespan its checks add to the plan (fraction).
    pub check_overhead: f64,
}

/// What a campaign found.
pub struct CampaignReport {
    /// Per design (in the order given), per round (baseline first).
    pub stats: Vec<Vec<RoundStats>>,
    /// The serving evaluators after the last retrain.
    pub evaluators: Evaluators,
    /// Per skill key: estimate vs hidden truth over the runs the serving evaluators were fitted on.
    pub truth: Vec<TruthRow>,
    /// Runs the serving evaluators were fitted on.
    pub fitted_runs: usize,
    /// Check recall and collapse rate: estimate vs hidden world.
    pub rates: Vec<RateRow>,
    /// Per round: (transits, cumulative regret against the world's best algorithm).
    pub regret: BTreeMap<u32, (u64, f64)>,
    /// The five riskiest transitions (`stats transitions`), if any.
    pub top_transitions: Option<RecordBatch>,
    /// The lake the campaign filled.
    pub lake: String,
    /// The evaluator registry.
    pub registry: PathBuf,
    /// The HTML report.
    pub report: PathBuf,
}

/// Clears (or creates) a campaign directory; refuses a non-empty one without [`MARKER`].
pub fn prepare_dir(out: &Path) -> Result<(), CampaignError> {
    if out.exists() {
        let empty = std::fs::read_dir(out).map(|mut d| d.next().is_none()).unwrap_or(false);
        if !empty && !out.join(MARKER).exists() {
            return Err(CampaignError::NotACampaignDir(out.to_path_buf()));
        }
        for sub in ["runs", "lake", "registry", "report.html"] {
            let p = out.join(sub);
            if p.is_dir() {
                std::fs::remove_dir_all(&p).map_err(io(&p))?;
            } else if p.exists() {
                std::fs::remove_file(&p).map_err(io(&p))?;
            }
        }
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    let marker = out.join(MARKER);
    std::fs::write(&marker, "skillbase demo directory\n").map_err(io(&marker))
}

/// The state carried from round to round.
struct LoopState {
    stats: Vec<Vec<RoundStats>>,
    run_round: HashMap<String, u32>,
    ev: Option<Evaluators>,
    /// design → brick → times replaced (from the world file's own `wear.replaced` on).
    replaced: BTreeMap<String, BTreeMap<String, u32>>,
    /// design → bricks replaced before the next round.
    new_bricks: HashMap<String, usize>,
}

/// Runs the campaign: the baseline and `opts.rounds` improved rounds on `designs`, then the
/// analyses and `report.html`. Simulation blocks the calling thread.
pub async fn run(
    designs: &[DesignCtx],
    opts: &CampaignOptions,
    obs: &dyn Observer,
) -> Result<CampaignReport, CampaignError> {
    prepare_dir(&opts.out)?;
    let lake = opts.out.join("lake").display().to_string();
    let registry = opts.out.join("registry");
    // each improved round also runs the reference policies
    let per_design = u64::from(opts.rounds + 1) + Policy::REFERENCES.len() as u64 * u64::from(opts.rounds);
    obs.started(u64::from(opts.runs) * designs.len() as u64 * per_design);
    let mut st = LoopState {
        stats: vec![vec![]; designs.len()],
        run_round: HashMap::new(),
        ev: None,
        replaced: opts.world.wear.replaced.clone(),
        new_bricks: HashMap::new(),
    };
    for round in 0..=opts.rounds {
        let dir = opts.out.join("runs").join(format!("round{round}"));
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let mut files = vec![];
        for (di, d) in designs.iter().enumerate() {
            obs.status(&format!("round {round}: {}", d.name));
            let (s, paths) = design_round(d, round, &dir, opts, &mut st, obs)?;
            st.stats[di].push(s);
            files.extend(paths);
        }
        obs.status(&format!("round {round}: ingest + retrain"));
        let e = learn(&lake, &registry, &files, round, obs).await?;
        st.ev = Some(maintain(e, designs, round, &registry, opts, &mut st, obs)?);
    }
    finish(designs, opts, st, lake, registry).await
}

/// Plans one design's round, simulates its runs, and sums them up; returns the log files.
fn design_round(
    d: &DesignCtx,
    round: u32,
    dir: &Path,
    opts: &CampaignOptions,
    st: &mut LoopState,
    obs: &dyn Observer,
) -> Result<(RoundStats, Vec<PathBuf>), CampaignError> {
    let ev = st.ev.as_ref();
    let (plan, mut s) = plan_round(d, ev, opts, Policy::Chosen)?;
    let world = round_world(opts, ev, &st.replaced, round);
    let job = RunJob {
        graph: &d.loaded.graph,
        design: &d.design,
        plan: &plan,
        world: &world,
        advising: match ev {
            Some(ev) => Advising::Evaluators { ev, bandit: BanditKind::Thompson, corrector: opts.corrector },
            None => Advising::None,
        },
    };
    let results = simulate_round(&job, opts.seed, round, opts.runs, opts.jobs, dir, obs)?;
    if ev.is_some() {
        for p in Policy::REFERENCES {
            s.references.push(reference_round(d, &job, p, round, opts, obs)?);
        }
    }
    let swapped = swapped_bricks(&world, d, opts.runs, &mut st.replaced);
    s.pause_s = world.detection.repair_s;
    s.replaced = st.new_bricks.remove(&d.design.name).unwrap_or(0) + swapped;
    let mut files = vec![];
    for (r, seq_makespan, path) in results {
        add_run(&mut s, &r, seq_makespan);
        s.attempt_s += attempt_s(&r, &opts.world);
        st.run_round.insert(r.run_id.clone(), round);
        files.push(path);
    }
    let n = f64::from(s.runs.max(1));
    s.survival /= n;
    s.makespan_tpg /= n;
    s.makespan_seq /= n;
    Ok((s, files))
}

/// A run's cell time: its simulated duration, and the reset after it if it failed.
fn attempt_s(r: &RunResult, world: &WorldConfig) -> f64 {
    let failed = r.outcome != schema::log::Outcome::Success;
    r.makespan_s + if failed { world.reset_s } else { 0.0 }
}

/// One reference policy's plan run on the round's seeds and cell, outcomes only.
fn reference_round(
    d: &DesignCtx,
    job: &RunJob,
    policy: Policy,
    round: u32,
    opts: &CampaignOptions,
    obs: &dyn Observer,
) -> Result<PolicyRuns, CampaignError> {
    let ev = match job.advising {
        Advising::Evaluators { ev, .. } => Some(ev),
        Advising::None => None,
    };
    let (plan, s) = plan_round(d, ev, opts, policy)?;
    let job = RunJob { plan: &plan, ..*job };
    obs.status(&format!("round {round}: {} ({})", d.name, policy.name()));
    let one = |k: u32| {
        let seed = opts.seed + u64::from(round) * ROUND_SEED_STRIDE + u64::from(k);
        let r = job.outcome_only(&RunSpec { seed, run_index: k, mode: Mode::Tpg });
        obs.run_done();
        r
    };
    let mut out = PolicyRuns {
        policy,
        runs: 0,
        successes: 0,
        attempt_s: 0.0,
        run_s: 0.0,
        planned: s.planned,
        checks: s.checks,
        check_overhead: s.check_overhead,
    };
    for (k, r) in run_indexed(opts.runs, opts.jobs, one).into_iter().enumerate() {
        let r = r.map_err(|source| CampaignError::Run { design: d.design.name.clone(), run: k as u32, source })?;
        out.runs += 1;
        out.successes += u32::from(r.outcome == schema::log::Outcome::Success);
        out.attempt_s += attempt_s(&r, &opts.world);
        out.run_s += r.makespan_s;
    }
    Ok(out)
}

/// The round's plan (with the evaluators if there are any) under a check policy, and the stats
/// known before running it.
fn plan_round(
    d: &DesignCtx,
    ev: Option<&Evaluators>,
    opts: &CampaignOptions,
    policy: Policy,
) -> Result<(Plan, RoundStats), CampaignError> {
    let costs = crate::planning::Costs::new(ev);
    let mut popts = crate::planning::planner_options(ev, opts.world.reset_s);
    if let (Some(_), Some(b)) = (ev, opts.verify_budget) {
        popts.verify_budget = Some(b);
    }
    popts.min_success = opts.min_success;
    let popts = policy.options(&popts);
    let plan_err = |source| CampaignError::Plan { design: d.name.clone(), source };
    let (plan, _) =
        planner::plan(&d.loaded.graph, &d.loaded.cell, &d.design, costs.model(), &popts).map_err(plan_err)?;
    let checks = plan.actions.iter().filter(|x| x.inserted).count();
    let (check_overhead, bare_makespan) = if checks > 0 {
        let mut o = popts.clone();
        o.verify_threshold = None;
        let (bare, _) =
            planner::plan(&d.loaded.graph, &d.loaded.cell, &d.design, costs.model(), &o).map_err(plan_err)?;
        let m = |p: &Plan| p.tpg.as_ref().map(|t| t.makespan_s).unwrap_or(0.0);
        (m(&plan) / m(&bare).max(1e-9) - 1.0, m(&bare))
    } else {
        (0.0, 0.0)
    };
    let looks = plan.actions.iter().any(|x| x.inserted && x.skill == schema::plan::STRUCTURE_CHECK);
    let s = RoundStats {
        checks,
        check_overhead,
        bare_makespan,
        pause_assumed: looks && ev.is_some_and(|e| e.intervention_s.is_none()),
        planned: plan.planned_success(),
        evaluator: plan.cost_model.clone(),
        ..Default::default()
    };
    Ok((plan, s))
}

/// The world of a round: the bricks replaced so far, the maintenance rule from the fitted wear
/// trend (no brick picked past `replace_above`), and an epoch after the previous round's runs.
fn round_world(
    opts: &CampaignOptions,
    ev: Option<&Evaluators>,
    replaced: &BTreeMap<String, BTreeMap<String, u32>>,
    round: u32,
) -> WorldConfig {
    let mut w = opts.world.clone();
    w.wear.replaced = replaced.clone();
    if let (Some(e), true) = (ev, opts.replace) {
        w.wear.replace_after_uses = e.wear.use_limit(opts.replace_above);
    }
    w.epoch_ns = opts.world.run_start_ns(u64::from(round) * u64::from(opts.runs + 1));
    w
}

/// The bricks the maintenance rule swapped during the round: the next round starts with the
/// new ones (their serials carried into `replaced`). Returns how many were swapped.
fn swapped_bricks(
    world: &WorldConfig,
    d: &DesignCtx,
    runs: u32,
    replaced: &mut BTreeMap<String, BTreeMap<String, u32>>,
) -> usize {
    if world.wear.replace_after_uses.is_none() {
        return 0;
    }
    let mut swapped = 0;
    let start = replay::sim::brick_states(world, &d.design, 0);
    for (b, last) in replay::sim::brick_states(world, &d.design, runs - 1) {
        let first = start.get(&b).map(|x| x.serial).unwrap_or(0);
        if last.serial > first {
            swapped += (last.serial - first) as usize;
            replaced.entry(d.design.name.clone()).or_default().insert(b, last.serial);
        }
    }
    swapped
}

/// Adds one run to a round's sums.
fn add_run(s: &mut RoundStats, r: &RunResult, seq_makespan: f64) {
    use schema::log::reason;
    s.runs += 1;
    s.successes += u32::from(r.outcome == schema::log::Outcome::Success);
    s.survival += f64::from(r.survival_length);
    s.makespan_tpg += r.makespan_s;
    s.makespan_seq += seq_makespan;
    s.repairs += r.repairs;
    s.false_alarms += r.false_alarms;
    match r.reason.as_str() {
        reason::ABORTED_AFTER_RETRIES => s.lost.0 += 1,
        reason::COLLAPSE => s.lost.1 += 1,
        reason::COMPLETED_WITH_DEFECTS => s.lost.2 += 1,
        _ => {}
    }
}

/// A simulated run: its result, the sequential makespan of the same run, its log file.
type SimulatedRun = (RunResult, f64, PathBuf);

/// Simulates one design's runs of a round in TPG mode into `dir`, and each again one robot at a
/// time (same outcomes) for its sequential makespan.
fn simulate_round(
    job: &RunJob,
    seed: u64,
    round: u32,
    runs: u32,
    jobs: usize,
    dir: &Path,
    obs: &dyn Observer,
) -> Result<Vec<SimulatedRun>, CampaignError> {
    let one = |k: u32| -> Result<SimulatedRun, crate::pool::RunError> {
        let seed = seed + u64::from(round) * ROUND_SEED_STRIDE + u64::from(k);
        let path = dir.join(format!("{}-tpg-s{seed}-r{k}.mcap", job.design.name));
        let tpg = job.write_log(&RunSpec { seed, run_index: k, mode: Mode::Tpg }, &path)?;
        let seq = job.outcome_only(&RunSpec { seed, run_index: k, mode: Mode::Sequential })?;
        obs.run_done();
        Ok((tpg, seq.makespan_s, path))
    };
    run_indexed(runs, jobs, one)
        .into_iter()
        .enumerate()
        .map(|(k, r)| r.map_err(|source| CampaignError::Run { design: job.design.name.clone(), run: k as u32, source }))
        .collect()
}

/// Ingests a round's logs and retrains; returns the serving evaluators.
async fn learn(
    lake: &str,
    registry: &Path,
    files: &[PathBuf],
    round: u32,
    obs: &dyn Observer,
) -> Result<Evaluators, CampaignError> {
    let reports = ingest::ingest(lake, files, &ingest::IngestOptions::default(), &|_| {}).await?;
    for r in &reports {
        if let ingest::FileStatus::Failed(why) = &r.status {
            return Err(CampaignError::IngestRejected { path: r.path.clone(), why: why.clone() });
        }
    }
    let report = evaluators::retrain::retrain(lake, registry, &evaluators::retrain::RetrainOptions::default()).await?;
    for l in &report.lines {
        obs.line(&format!("  round {round}: retrain: {l}"));
    }
    Ok(evaluators::registry::load(&registry.join("current"))?)
}

/// Between rounds: the worn bricks replaced, the use limit announced, and the replacements
/// recorded in the registry (as `skillbase maintain replace` would), whose serving evaluators then
/// treat the new bricks as new until a retrain sees them. Returns the evaluators to plan with.
fn maintain(
    mut e: Evaluators,
    designs: &[DesignCtx],
    round: u32,
    registry: &Path,
    opts: &CampaignOptions,
    st: &mut LoopState,
    obs: &dyn Observer,
) -> Result<Evaluators, CampaignError> {
    if round < opts.rounds && opts.replace {
        for d in designs {
            let worn = e.wear.worn(&d.design.name, opts.replace_above);
            if worn.is_empty() {
                continue;
            }
            let list: Vec<String> = worn.iter().map(|(b, p)| format!("{b} ({p:.2})")).collect();
            obs.line(&format!(
                "  round {round}: replace worn bricks (predicted pick failure > {}): {}: {}",
                opts.replace_above,
                d.design.name,
                list.join(", ")
            ));
            st.new_bricks.insert(d.design.name.clone(), worn.len());
            for (b, _) in worn {
                *st.replaced.entry(d.design.name.clone()).or_default().entry(b).or_default() += 1;
            }
        }
        let rule = match e.wear.use_limit(opts.replace_above) {
            Some(l) => format!(
                "swap each brick at {l} uses (a new brick's pick fails likelier than {} from there)",
                opts.replace_above
            ),
            None => format!("no use limit (the wear trend stays under {} for a new brick)", opts.replace_above),
        };
        obs.line(&format!("  round {round}: maintenance rule for round {}: {rule}", round + 1));
    }
    let items: Vec<_> = st
        .replaced
        .iter()
        .flat_map(|(d, bricks)| bricks.iter().map(|(b, s)| (d.clone(), b.clone(), Some(*s))))
        .collect();
    if !items.is_empty() {
        evaluators::registry::Registry::open(registry)?.record_replacements(&items)?;
        e = evaluators::registry::load(&registry.join("current"))?;
    }
    Ok(e)
}

/// After the last round: placements per round from the lake, truth vs estimate, regret, the
/// riskiest transitions, and `report.html`.
async fn finish(
    designs: &[DesignCtx],
    opts: &CampaignOptions,
    mut st: LoopState,
    lake: String,
    registry: PathBuf,
) -> Result<CampaignReport, CampaignError> {
    let data = evaluators::data::load(&lake, query::AsOf::Latest).await?;
    count_places(designs, &data, &st.run_round, &mut st.stats);
    let ev = st.ev.take().ok_or(CampaignError::NoRounds)?;
    // like with like: the truth over the invocations the serving model was fitted on (the lake as
    // of its watermark, less its held-out runs), not over later rounds run with the corrector
    let seen = match ev.watermark.lake_version {
        Some(v) => evaluators::data::load(&lake, query::AsOf::Version(v)).await?,
        None => data.clone(),
    };
    let held: HashSet<&str> = ev.watermark.holdout_runs.iter().map(String::as_str).collect();
    let fitted: Vec<_> = seen.invocations.iter().filter(|i| !held.contains(i.run_id.as_str())).collect();
    let fitted_runs = seen.runs.iter().filter(|r| !held.contains(r.run_id.as_str())).count();
    let truth = truth::truth_vs_estimate(&opts.world, &ev, &fitted);
    let regret = truth::regret_by_round(&opts.world, &data, &st.run_round, ev.thompson.kappa);
    let top_transitions = top_transitions(&lake, 5).await?;
    let names: Vec<&str> = designs.iter().map(|d| d.name.as_str()).collect();
    let html = crate::report::html(&names, &st.stats, &truth, &regret);
    let report = opts.out.join("report.html");
    std::fs::write(&report, html).map_err(io(&report))?;
    Ok(CampaignReport {
        stats: st.stats,
        rates: truth::checks_vs_world(&opts.world, &ev),
        evaluators: ev,
        truth,
        fitted_runs,
        regret,
        top_transitions,
        lake,
        registry,
        report,
    })
}

/// Per-round placement counts from the lake (through the same read path as the evaluators).
fn count_places(
    designs: &[DesignCtx],
    data: &evaluators::data::TrainingData,
    run_round: &HashMap<String, u32>,
    stats: &mut [Vec<RoundStats>],
) {
    for inv in &data.invocations {
        let (Some(&round), Some(di)) =
            (run_round.get(&inv.run_id), designs.iter().position(|d| d.design.name == inv.design))
        else {
            continue;
        };
        if inv.skill.starts_with("Place") {
            let s = &mut stats[di][round as usize];
            s.places += 1;
            s.misaligned += u64::from(inv.failure_mode.as_deref() == Some(failure::MISALIGNED));
        }
    }
}

/// The `n` riskiest transitions of `stats transitions`.
async fn top_transitions(lake: &str, n: usize) -> Result<Option<RecordBatch>, CampaignError> {
    let ctx = query::open(lake, &query::SessionOptions::default()).await?;
    let batches = query::analysis(&ctx, "transitions").await?;
    let Some(first) = batches.first() else { return Ok(None) };
    let all = deltalake::arrow::compute::concat_batches(&first.schema(), &batches)?;
    Ok(Some(all.slice(0, all.num_rows().min(n))))
}
