//! `skillbase retrain`: fit every evaluator from the lake into the next registry version, promote
//! it if it is not worse on held-out runs. Also loading evaluators for the other commands.

use clap::Args;
use evaluators::model::Evaluators;
use evaluators::retrain::{Decision, RetrainError, RetrainOptions};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit code when the candidate was stored but not promoted.
pub const EXIT_KEPT: u8 = 3;
/// Exit code when another retrain holds the registry lock (EX_TEMPFAIL: try again later).
pub const EXIT_LOCKED: u8 = 75;

/// Arguments of `retrain`.
#[derive(Debug, Args)]
pub struct RetrainArgs {
    /// The lake to read.
    #[arg(long, default_value = "skillbase-lake")]
    pub lake: String,
    /// The evaluator registry (DIR/vN/, DIR/current).
    #[arg(long, default_value = "skillbase-registry")]
    pub registry: PathBuf,
    /// Fraction of the most recent runs held out for scoring and promotion.
    #[arg(long, default_value_t = 0.2)]
    pub holdout: f64,
    /// Duration weight κ of the bandit reward (success − κ · duration / nominal).
    #[arg(long, default_value_t = evaluators::bandit::DEFAULT_KAPPA)]
    pub kappa: f64,
    /// Fit a new version even when no new data arrived.
    #[arg(long)]
    pub force: bool,
}

/// Runs `retrain`: log lines on stdout (`TIME retrain: …`), exit 0 = promoted or nothing new,
/// 3 = stored but not promoted, 75 = another retrain is running, 1 = error.
pub fn run(a: RetrainArgs) -> anyhow::Result<ExitCode> {
    if !(0.0..1.0).contains(&a.holdout) {
        anyhow::bail!("--holdout {}: must be in [0, 1)", a.holdout);
    }
    let opts = RetrainOptions { holdout: a.holdout, kappa: a.kappa, force: a.force, ..Default::default() };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    match rt.block_on(evaluators::retrain::retrain(&a.lake, &a.registry, &opts)) {
        Ok(report) => {
            let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now());
            for l in &report.lines {
                println!("{now} retrain: {l}");
            }
            if let Some(c) = &report.candidate {
                print_summary(c);
            }
            Ok(match report.decision {
                Decision::Kept { .. } | Decision::Unscored { .. } => ExitCode::from(EXIT_KEPT),
                _ => ExitCode::SUCCESS,
            })
        }
        Err(RetrainError::Registry(evaluators::registry::RegistryError::Locked(p))) => {
            eprintln!(
                "{} retrain: {p}: another retrain is running; try again later",
                humantime::format_rfc3339_seconds(std::time::SystemTime::now())
            );
            Ok(ExitCode::from(EXIT_LOCKED))
        }
        Err(e) => Err(e.into()),
    }
}

/// Prints the held-out scores and the top estimates of an artifact.
pub fn print_summary(c: &Evaluators) {
    let m = &c.metrics;
    println!("held-out scores ({} invocations)       log-loss    Brier      ECE", m.beta_binomial.n);
    println!(
        "  static cost model                  {:>9.5} {:>8.5} {:>8.5}",
        m.static_model.log_loss, m.static_model.brier, m.static_model.ece
    );
    println!(
        "  hierarchical Beta-Binomial + wear  {:>9.5} {:>8.5} {:>8.5}{}",
        m.beta_binomial.log_loss,
        m.beta_binomial.brier,
        m.beta_binomial.ece,
        if c.serving == evaluators::model::Serving::BetaBinomial { "  ← serves" } else { "" }
    );
    if let Some(l) = &m.logistic {
        println!(
            "  logistic (linfa, Platt)            {:>9.5} {:>8.5} {:>8.5}{}",
            l.log_loss,
            l.brier,
            l.ece,
            if c.serving == evaluators::model::Serving::Logistic { "  ← serves" } else { "" }
        );
    }
    println!(
        "  predictions logged at planning      {:>9.5} {:>8.5} {:>8.5}  ({} invocations)",
        m.logged_predictions.log_loss, m.logged_predictions.brier, m.logged_predictions.ece, m.logged_predictions.n
    );
    println!(
        "corrector: tool-offset prediction RMS {:.3} mm (uncorrected {:.3} mm), r = {:.4} mm², q = {:.5} mm²/s",
        m.corrector_rmse_mm, m.uncorrected_rmse_mm, c.corrector.r, c.corrector.q
    );
    println!("skill failure probabilities (95% interval):");
    for (k, n, f, p, lo, hi) in c.failure.skills() {
        println!("  {k:<22} {p:>7.4} [{lo:.4}, {hi:.4}]  {f} / {n}");
    }
    println!("bandit (reward = success − {:.2} · duration/nominal):", c.thompson.kappa);
    for (ctx, arm, n, s, r, rew) in c.thompson.table() {
        println!("  {ctx:<10} {arm:<12} pulls {n:>6}  success {s:.3}  duration ×{r:.2}  reward {rew:.3}");
    }
}

/// Loads an evaluator artifact (a registry version directory, `current`, or a model.json); warns
/// when it was fitted with other context keys than this build looks up.
pub fn load_evaluators(path: &Path) -> anyhow::Result<Evaluators> {
    let e = evaluators::registry::load(path)?;
    if e.context_keys != evaluators::model::CONTEXT_KEYS {
        eprintln!(
            "warning: {} (v{}) was fitted with context keys v{}, this build uses v{}: contexts it has no key \
             for fall back to coarser estimates; run `skillbase retrain` to refit it",
            path.display(),
            e.version,
            e.context_keys,
            evaluators::model::CONTEXT_KEYS
        );
    }
    Ok(e)
}
