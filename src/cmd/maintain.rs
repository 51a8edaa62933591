//! `skillbase maintain`: the cell operator's brick maintenance from the fitted wear model: which
//! bricks are worn out and the use limit (`worn`), and recording replacements in the registry
//! (`replace`) so the serving evaluators treat a new brick as new until a retrain has seen it.

use clap::{Args, Subcommand};
use evaluators::registry::Registry;
use evaluators::wear::WearModel;
use std::path::PathBuf;
use std::process::ExitCode;

/// The maintenance subcommands.
#[derive(Debug, Subcommand)]
pub enum MaintainCommand {
    /// List the worn-out bricks (predicted next pick failure above --above) and the use limit.
    Worn(WornArgs),
    /// Record that bricks were replaced by new ones (the registry's maintenance.json).
    Replace(ReplaceArgs),
}

/// Arguments of `maintain worn`.
#[derive(Debug, Args)]
pub struct WornArgs {
    /// Fitted evaluators: a registry (its current version), a version directory or a model.json.
    #[arg(long, default_value = "skillbase-registry")]
    pub evaluators: PathBuf,
    /// Pick failure probability a brick's next pick may have before it is worn out.
    #[arg(long, value_name = "P", default_value_t = 0.15)]
    pub above: f64,
    /// Only this design's bricks.
    #[arg(long)]
    pub design: Option<String>,
}

/// Arguments of `maintain replace`.
#[derive(Debug, Args)]
pub struct ReplaceArgs {
    /// The evaluator registry.
    #[arg(long, default_value = "skillbase-registry")]
    pub registry: PathBuf,
    /// The design whose storage the bricks are in.
    #[arg(long)]
    pub design: String,
    /// The serial the new bricks are logged with (`brick_serial`); default: each brick's next.
    #[arg(long)]
    pub serial: Option<u32>,
    /// The replaced bricks (storage names, e.g. b2_22).
    #[arg(required = true, value_name = "BRICK")]
    pub bricks: Vec<String>,
}

/// Runs a maintenance subcommand.
pub fn run(c: MaintainCommand) -> anyhow::Result<ExitCode> {
    match c {
        MaintainCommand::Worn(a) => worn(a),
        MaintainCommand::Replace(a) => replace(a),
    }
}

fn worn(a: WornArgs) -> anyhow::Result<ExitCode> {
    if !(0.0..1.0).contains(&a.above) {
        anyhow::bail!("--above {}: must be a probability in [0, 1)", a.above);
    }
    let e = super::retrain::load_evaluators(&a.evaluators)?;
    let w = &e.wear;
    println!(
        "evaluators v{}: pick failure {:.4} + {:.5} per previous use (fitted wear trend)",
        e.version, w.base, w.per_use
    );
    match w.use_limit(a.above) {
        Some(l) => println!("use limit: swap each brick before it reaches {l} uses (a new brick's pick fails likelier than {} from there)", a.above),
        None => println!("use limit: none (a new brick's pick stays at or under {} by the trend)", a.above),
    }
    let mut rows = vec![];
    for (key, p, picks, failures) in w.ranking() {
        let Some((design, brick)) = key.split_once('/') else { continue };
        if a.design.as_deref().is_some_and(|d| d != design) || picks == 0 || p <= a.above {
            continue;
        }
        let b = &w.bricks[&key];
        rows.push(format!(
            "{design:<12} {brick:<16} {p:>7.3} {picks:>6} {failures:>8} {:>9} {:>6}",
            b.last_uses + 1,
            b.serial
        ));
    }
    if rows.is_empty() {
        println!("no brick is worn out (predicted next pick failure > {})", a.above);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{} worn-out brick(s), most worn first; replace them and record it with `skillbase maintain replace`:",
        rows.len()
    );
    println!(
        "{:<12} {:<16} {:>7} {:>6} {:>8} {:>9} {:>6}",
        "design", "brick", "p_next", "picks", "failures", "next_uses", "serial"
    );
    for r in rows {
        println!("{r}");
    }
    Ok(ExitCode::SUCCESS)
}

fn replace(a: ReplaceArgs) -> anyhow::Result<ExitCode> {
    let reg = Registry::open(&a.registry)?;
    if let Some(v) = reg.current_version() {
        let e = reg.load(v)?;
        for b in &a.bricks {
            if !e.wear.bricks.contains_key(&WearModel::key(&a.design, b)) {
                eprintln!(
                    "warning: {}/{b}: the serving evaluators (v{v}) have no logged pick of it (check the design and brick \
                     names); recorded anyway",
                    a.design
                );
            }
        }
    }
    let items: Vec<_> = a.bricks.iter().map(|b| (a.design.clone(), b.clone(), a.serial)).collect();
    let serials = reg.record_replacements(&items)?;
    for (b, s) in a.bricks.iter().zip(serials) {
        println!(
            "{}/{b}: replaced by a new brick, serial {s} (log `brick_serial`: {s} with its invocations)",
            a.design
        );
    }
    println!(
        "recorded in {}; the serving evaluators treat these bricks as new until a retrain sees their picks",
        reg.root.join(evaluators::registry::MAINTENANCE).display()
    );
    Ok(ExitCode::SUCCESS)
}
