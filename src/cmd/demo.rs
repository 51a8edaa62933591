//! `skillbase demo`: the closed improvement loop on the embedded default (a directory under the
//! current one, no server). The loop itself is the `campaign` crate; this module parses the flags,
//! shows progress and prints what the campaign found: the paper's Table I analog per design (before
//! vs after), estimates vs the hidden world, the bandit's regret, the top failure transitions.

use campaign::report;
use campaign::{CampaignOptions, CampaignReport, Observer, RoundStats};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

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
    /// Improved rounds after the baseline (default 3: a learning round, then two whose 48 runs
    /// per design judge the loop; 1 with --quick; at most 10).
    #[arg(long)]
    pub rounds: Option<u32>,
    /// A one-minute version: fewer runs and rounds (its numbers are too few to judge the loop).
    #[arg(long)]
    pub quick: bool,
    /// Seed of the first run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub world: super::input::WorldInput,
    /// Signal rate of the simulated logs (Hz; the evaluators do not need more).
    #[arg(long, default_value_t = 20)]
    pub signal_hz: u32,
    /// Cap on the makespan the improved plans' perception checks may add (fraction; default: none,
    /// the checks are chosen for the most successful builds per hour).
    #[arg(long, value_name = "FRACTION")]
    pub verify_budget: Option<f64>,
    /// Plan the improved rounds for the most builds per hour among plans predicted to succeed at
    /// least this often (default: no floor).
    #[arg(long, value_name = "P")]
    pub min_success: Option<f64>,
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
    /// Execute the improved rounds without the evaluators' calibration corrector (to see what it
    /// adds).
    #[arg(long)]
    pub no_corrector: bool,
}

/// The progress bar, and lines printed above it.
struct Progress {
    bar: ProgressBar,
    header: String,
}

impl Observer for Progress {
    fn started(&self, total_runs: u64) {
        println!("{}", self.header);
        self.bar.set_length(total_runs);
    }
    fn status(&self, what: &str) {
        self.bar.set_message(what.to_string());
    }
    fn run_done(&self) {
        self.bar.inc(1);
    }
    fn line(&self, line: &str) {
        self.bar.suspend(|| println!("{line}"));
    }
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    if let Some(p) = a.min_success.filter(|p| !(0.0..=1.0).contains(p)) {
        anyhow::bail!("--min-success {p}: a probability, 0–1");
    }
    let runs = a.runs.unwrap_or(if a.quick { 8 } else { 24 }).max(2);
    let rounds = a.rounds.unwrap_or(if a.quick { 1 } else { 3 }).clamp(1, 10);
    let mut world = a.world.load()?;
    world.signal_rate_hz = a.signal_hz.clamp(1, 10_000);
    let designs = campaign::designs::load(&a.designs, a.aidf_root.as_ref())?;
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let names: Vec<&str> = designs.iter().map(|d| d.name.as_str()).collect();
    let world_name =
        a.world.world.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "the bundled world".into());
    let header = format!(
        "skillbase demo: {} designs ({}), {runs} runs each per round, baseline + {rounds} improved round(s) → {}\n\
         world: {world_name} (reset after a failed run: {:.0} s)",
        designs.len(),
        names.join(", "),
        a.out.display(),
        world.reset_s
    );
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg:<28} [{bar:30}] {pos}/{len} runs {elapsed_precise}")?
            .progress_chars("=> "),
    );
    let opts = CampaignOptions {
        out: a.out.clone(),
        runs,
        rounds,
        seed: a.seed,
        world,
        verify_budget: a.verify_budget,
        min_success: a.min_success,
        jobs,
        replace_above: a.replace_above,
        replace: !a.no_replace,
        corrector: !a.no_corrector,
    };
    let progress = Progress { bar, header };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let reset_s = opts.world.reset_s;
    let found = rt.block_on(campaign::run(&designs, &opts, &progress))?;
    progress.bar.finish_and_clear();
    print_table(&names, &found.stats);
    print_judged(&names, &found.stats, reset_s);
    print_findings(&found)?;
    Ok(ExitCode::SUCCESS)
}

/// Prints estimates vs the hidden world, the regret, the top transitions and where things are.
fn print_findings(f: &CampaignReport) -> anyhow::Result<()> {
    let v = f.evaluators.version;
    println!(
        "\nper-skill failure probability: estimate (v{v}) vs hidden truth over the {} runs v{v} was fitted on",
        f.fitted_runs
    );
    println!("  {:<22} {:>9} {:>19} {:>9} {:>7}", "skill", "estimate", "95% interval", "truth", "n");
    for t in &f.truth {
        println!("  {:<22} {:>9.4} [{:>7.4}, {:>7.4}] {:>9.4} {:>7}", t.key, t.estimate, t.lo, t.hi, t.truth, t.n);
    }
    println!("\nperception checks and defects: estimate (v{v}) vs hidden world");
    for r in &f.rates {
        let evidence = r.evidence.as_deref().map(|e| format!("   {e}")).unwrap_or_default();
        println!("  {:<22} {:>9.4} {:>9.4}{evidence}", r.label, r.estimate, r.truth);
    }
    println!("\ntransit algorithm choice: cumulative regret against the hidden world's best algorithm per context");
    for (round, (pulls, reg)) in &f.regret {
        println!(
            "  round {round}: {pulls} transits, regret {reg:.2} ({:.4} per transit)",
            reg / (*pulls).max(1) as f64
        );
    }
    println!("\ntop failure transitions (stats transitions):");
    if let Some(top) = &f.top_transitions {
        for line in query::display::table(std::slice::from_ref(top))?.lines() {
            println!("  {line}");
        }
    }
    println!(
        "\nreport: {}   lake: {}   evaluators: {}/current   try: skillbase stats transitions --lake {}",
        f.report.display(),
        f.lake,
        f.registry.display(),
        f.lake
    );
    Ok(())
}

/// Prints the loop judged per design: baseline, learning round, the rounds after it pooled, and
/// the reference policies on the same seeds.
fn print_judged(designs: &[&str], stats: &[Vec<RoundStats>], reset_s: f64) {
    println!(
        "\nthe loop judged (after1 is the learning round; builds/h = successful builds per hour of cell time, \
         {reset_s:.0} s reset after each failed run; references: the same seeds and cell, outcomes only):"
    );
    println!(
        "  {:<10} {:<20} {:>5} {:<30} {:>8} {:>10} {:>9} {:>11} {:>7} {:>9}",
        "design",
        "policy",
        "runs",
        "success [95% Wilson]",
        "planned",
        "mean run s",
        "builds/h",
        "× baseline",
        "checks",
        "overhead"
    );
    for j in report::judge(designs, stats) {
        for (label, p) in report::judged_lines(&j) {
            println!(
                "  {:<10} {:<20} {:>5} {:<30} {:>8} {:>10.1} {:>9.1} {:>11} {:>7} {:>8.1}%",
                j.design,
                label,
                p.runs,
                report::success_cell(&p),
                p.planned().map(|x| format!("{:.0}%", 100.0 * x)).unwrap_or_else(|| "–".into()),
                p.makespan(),
                p.throughput(),
                report::ratio_cell(&p, &j.baseline),
                p.overhead.1 / (p.rounds.max(1) as usize),
                100.0 * p.overhead(),
            );
        }
        if j.pooled.is_none_or(|p| p.runs < report::JUDGED_RUNS) {
            println!(
                "  {:<10} (fewer than {} runs after the learning round: too few to judge)",
                j.design,
                report::JUDGED_RUNS
            );
        }
    }
}

/// Prints the Table I analog, the measured cost of assumed pauses and the pooled success.
fn print_table(designs: &[&str], stats: &[Vec<RoundStats>]) {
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
                d,
                if r == 0 { "before".to_string() } else { format!("after{r}") },
                s.runs,
                100.0 * f64::from(s.successes) / f64::from(s.runs.max(1)),
                report::planned_cell(s),
                s.survival,
                s.makespan_seq,
                s.makespan_tpg,
                s.checks,
                report::overhead_cell(s),
                format!("{}/{}", s.repairs, s.false_alarms),
                s.misaligned,
                s.places,
                format!("{}/{}/{}", s.lost.0, s.lost.1, s.lost.2),
                s.replaced,
                s.evaluator
            );
        }
    }
    if stats.iter().flatten().any(|s| report::predicted_inside(s) == Some(false)) {
        println!("{}", report::OUTSIDE_NOTE);
    }
    let assumed = report::assumed_pauses(designs, stats);
    if !assumed.is_empty() {
        println!("* {}; measured:", report::assumed_note());
        for line in assumed {
            println!("  {line}");
        }
    }
    println!("\nsuccess after the learning round, the improved rounds pooled (95% Wilson interval; a round of a few dozen runs is noisy):");
    for line in report::pooled_after(designs, stats) {
        println!("  {line}");
    }
}
