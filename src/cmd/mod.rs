//! Subcommands, one module each. Flags are defined here with their documentation; help text
//! derives from it.

pub mod bench;
pub mod demo;
pub mod execute;
pub mod export;
pub mod graph;
pub mod ingest;
pub mod input;
pub mod inspect;
pub mod maintain;
pub mod plan;
pub mod replay;
pub mod retrain;
pub mod simulate;
pub mod sql;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Data backbone and analytics pipeline for Skill-Graph robotic assembly.
#[derive(Debug, Parser)]
#[command(name = "skillbase", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Validate, show or draw skill graphs and designs (own format or AIDF).
    #[command(subcommand)]
    Graph(graph::GraphCommand),
    /// Summarize MCAP run logs: run metadata, channels, invocations by outcome (works on truncated files).
    Inspect(inspect::InspectArgs),
    /// Ground a design into a skill plan (best-first search with kinematic checks) and its TPG.
    Plan(plan::PlanArgs),
    /// Execute a plan on the simulated dual-arm cell: one MCAP per run, runs in parallel.
    Simulate(simulate::SimulateArgs),
    /// Execute an AIDF-exported skillplan.json on the simulated cell.
    Execute(execute::ExecuteArgs),
    /// Re-execute simulated runs from their logs and check the new logs match (determinism).
    Replay(replay::ReplayArgs),
    /// Ingest MCAP run logs into the lake's Delta tables (exactly once per file).
    Ingest(ingest::IngestArgs),
    /// Run SQL on the lake (read-only unless --allow-write), as a table, CSV, JSON or Parquet.
    Sql(sql::SqlArgs),
    /// Ready analyses: transitions, skills, bricks, bandit, runs.
    Stats(sql::StatsArgs),
    /// Fit every evaluator from the lake into the next registry version; promote it if not worse on held-out runs.
    Retrain(retrain::RetrainArgs),
    /// Export training sets from the lake: labeled skill segments, LeRobot v3.0 datasets.
    #[command(subcommand)]
    Export(export::ExportCommand),
    /// Lake maintenance: info, compact, vacuum.
    #[command(subcommand)]
    Lake(ingest::LakeCommand),
    /// Benchmarks (planning time, …); build with --release.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Brick maintenance from the fitted wear model: worn-out bricks, the use limit, replacements.
    #[command(subcommand)]
    Maintain(maintain::MaintainCommand),
    /// The closed improvement loop: baseline runs → ingest → retrain → improved runs …, with Table I and an HTML report.
    Demo(demo::DemoArgs),
}

/// The parser of a flag that takes a vocabulary word (`--mode`, `--bandit`): its possible values
/// are the vocabulary's strings ([`schema::vocab`]).
pub fn word<T: schema::vocab::Word + Send + Sync + Clone>() -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(T::NAMES.iter().copied())
        .map(|s| T::from_name(&s).expect("a possible value parses"))
}

/// Runs the parsed command; the exit code is 0 on success, 1 when the input was rejected.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Graph(c) => graph::run(c),
        Command::Inspect(a) => inspect::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Plan(a) => plan::run(a),
        Command::Bench(c) => bench::run(c),
        Command::Sql(a) => sql::run_sql(a),
        Command::Stats(a) => sql::run_stats(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Execute(a) => execute::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Lake(c) => ingest::run_lake(c),
        Command::Retrain(a) => retrain::run(a),
        Command::Export(c) => export::run(c),
        Command::Maintain(c) => maintain::run(c),
    }
}
