//! `skillbase export`: training sets from the lake.

use clap::{Args, Subcommand};
use indicatif::ProgressBar;
use std::path::PathBuf;
use std::process::ExitCode;

/// Export subcommands.
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// One labeled row per invocation (outcome, failure mode, conditions, context) as Parquet:
    /// the training table for evaluators and failure classifiers.
    Segments(SegmentsArgs),
}

/// Arguments of `export segments`.
#[derive(Debug, Args)]
pub struct SegmentsArgs {
    /// Lake and runs.
    #[command(flatten)]
    pub select: super::sql::LakeSelect,
    /// Output Parquet file.
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
}

/// Runs an export.
pub fn run(c: ExportCommand) -> anyhow::Result<ExitCode> {
    match c {
        ExportCommand::Segments(a) => {
            let opts = datasets::segments::SegmentsOptions { session: a.select.session(), force: a.force };
            let bar = ProgressBar::new_spinner().with_message(format!("exporting segments of {}", a.select.lake));
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
            let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            let r = rt.block_on(datasets::segments::export_segments(&a.select.lake, &a.out, &opts));
            bar.finish_and_clear();
            let r = r?;
            println!(
                "{} segments ({} success, {} not) → {} ({} bytes)",
                r.rows,
                r.successes,
                r.rows - r.successes,
                r.path.display(),
                r.bytes
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}
