//! `skillbase ingest PATH… --lake DIR` and `skillbase lake info`.

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use ingest::{FileStatus, IngestOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ingest`.
#[derive(Debug, Args)]
pub struct IngestArgs {
    /// Recordings or directories (searched recursively for *.mcap, *.bag, *.bag.active): skillbase
    /// logs, ROS 2 MCAP (rosbag2 directories too), ROS 1 MCAP and ROS 1 bags.
    #[arg(value_name = "PATH", required = true)]
    pub paths: Vec<PathBuf>,
    /// The lake: a directory (created if absent) or a URL (s3://bucket/prefix with the object
    /// store configured from the environment, file:///…).
    #[arg(long, default_value = "skillbase-lake", env = "SKILLBASE_LAKE")]
    pub lake: String,
    /// Files per batch (one commit per table per batch).
    #[arg(long, default_value_t = 64)]
    pub batch_files: usize,
    /// Files decoded in parallel (default: the machine's cores, at most 4).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Rows of a table a decode thread collects before it hands them to the table's writer
    /// (more: more memory; commits and files do not depend on it).
    #[arg(long, default_value_t = ingest::IngestOptions::default().max_buffered_rows)]
    pub buffer_rows: usize,
    /// Cell map of ROS recordings: which topics are which robot's and go to which table
    /// (JSON; default: the paper's dual-arm cell, see docs/real-cell.md).
    #[arg(long, value_name = "FILE")]
    pub cell: Option<PathBuf>,
}

/// Lake maintenance.
#[derive(Debug, Subcommand)]
pub enum LakeCommand {
    /// Tables, Delta versions, visible row counts, Parquet files and sizes.
    Info(LakeArgs),
    /// Rewrites small Parquet files into large ones (one commit per table; same rows).
    Compact(CompactArgs),
    /// Deletes Parquet files no recent version references (after compaction, replaced runs).
    Vacuum(VacuumArgs),
}

/// Arguments of `lake compact`.
#[derive(Debug, Args)]
pub struct CompactArgs {
    #[command(flatten)]
    lake: LakeArgs,
    /// Target Parquet file size in MiB.
    #[arg(long, default_value_t = ingest::DEFAULT_COMPACT_TARGET_MIB)]
    target_mib: u64,
}

/// Arguments of `lake vacuum`.
#[derive(Debug, Args)]
pub struct VacuumArgs {
    #[command(flatten)]
    lake: LakeArgs,
    /// Keep files that versions of the last N hours still reference (time travel to older
    /// versions stops working). 0 deletes every unreferenced file.
    #[arg(long, default_value_t = 168)]
    retain_hours: u64,
    /// List what would be deleted; delete nothing.
    #[arg(long)]
    dry_run: bool,
}

/// Arguments of lake maintenance commands.
#[derive(Debug, Args)]
pub struct LakeArgs {
    /// The lake.
    #[arg(long, default_value = "skillbase-lake", env = "SKILLBASE_LAKE")]
    pub lake: String,
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread().enable_all().build()?)
}

/// Runs `ingest`; exit code 1 if any file failed.
pub fn run(a: IngestArgs) -> anyhow::Result<ExitCode> {
    let files = ingest::collect_files(&a.paths);
    if files.is_empty() {
        anyhow::bail!(
            "no recordings (.mcap, .bag, .bag.active) under {}",
            a.paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{spinner} ingesting [{bar:30}] {bytes}/{total_bytes} {msg} {elapsed_precise}")?
            .progress_chars("=> "),
    );
    let d = IngestOptions::default();
    let opts = IngestOptions {
        batch_files: a.batch_files,
        max_buffered_rows: a.buffer_rows,
        threads: a.threads.unwrap_or(d.threads),
        cell: match &a.cell {
            Some(p) => std::sync::Arc::new(schema::cellmap::CellMap::load(p)?),
            None => d.cell.clone(),
        },
    };
    let reports = runtime()?.block_on(ingest::ingest(&a.lake, &files, &opts, &|p| {
        bar.set_length(p.bytes_total);
        bar.set_position(p.bytes_done);
        bar.set_message(format!("{}/{} files", p.files_done, p.files_total));
    }))?;
    bar.finish_and_clear();
    let (mut new, mut skipped, mut failed, mut truncated, mut dup) = (0, 0, 0, 0, 0);
    let mut rows: std::collections::BTreeMap<&str, usize> = Default::default();
    for r in &reports {
        match &r.status {
            FileStatus::Ingested => {
                new += 1;
                if let Some(old) = &r.supersedes {
                    eprintln!(
                        "note: {} replaces the truncated copy of run {} (sha256 {old})",
                        r.path,
                        r.run_id.as_deref().unwrap_or("?")
                    );
                }
            }
            FileStatus::Truncated(m) => {
                new += 1;
                truncated += 1;
                eprintln!("warning: {m}");
            }
            FileStatus::Skipped => skipped += 1,
            FileStatus::DuplicateRun(m) => {
                dup += 1;
                eprintln!("warning: {m} (not ingested again)");
            }
            FileStatus::Failed(m) => {
                failed += 1;
                eprintln!("error: {m}");
            }
        }
        for m in r.malformed.iter().take(3) {
            eprintln!("warning: payload kept in `messages` (does not parse as its schema): {m}");
        }
        for (t, n) in &r.rows {
            *rows.entry(t).or_default() += n;
        }
    }
    println!("{} file(s): {new} new ({truncated} truncated), {skipped} already in the lake, {dup} duplicate run(s), {failed} failed → {}", reports.len(), a.lake);
    if !rows.is_empty() {
        println!("rows written: {}", rows.iter().map(|(t, n)| format!("{t} {n}")).collect::<Vec<_>>().join(", "));
    }
    Ok(if failed > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

/// Runs a lake command.
pub fn run_lake(c: LakeCommand) -> anyhow::Result<ExitCode> {
    match c {
        LakeCommand::Info(a) => {
            let rt = runtime()?;
            let (counts, stats) = rt.block_on(async {
                let counts = ingest::row_counts(&a.lake).await?;
                let lake = ingest::lake::Lake::open(&a.lake)?;
                let mut stats = vec![];
                for t in schema::tables::TABLES {
                    stats.push(lake.stats(t).await?);
                }
                Ok::<_, ingest::lake::LakeError>((counts, stats))
            })?;
            println!("lake {}", a.lake);
            println!("  {:<14} {:>8} {:>12} {:>8} {:>12}", "table", "version", "rows", "files", "size");
            let (mut files, mut bytes) = (0, 0);
            for ((t, n), s) in counts.iter().zip(&stats) {
                println!(
                    "  {:<14} {:>8} {:>12} {:>8} {:>12}",
                    t,
                    s.version.map(|v| v.to_string()).unwrap_or_else(|| "-".into()),
                    n,
                    s.files,
                    indicatif::HumanBytes(s.bytes).to_string()
                );
                files += s.files;
                bytes += s.bytes;
            }
            println!(
                "  {:<14} {:>8} {:>12} {:>8} {:>12}",
                "total",
                "",
                "",
                files,
                indicatif::HumanBytes(bytes).to_string()
            );
            Ok(ExitCode::SUCCESS)
        }
        LakeCommand::Compact(a) => {
            let r = runtime()?.block_on(ingest::compact(&a.lake.lake, a.target_mib.max(1) << 20))?;
            for (t, removed, added) in &r {
                if *removed > 0 {
                    println!("  {t:<14} {removed} file(s) → {added}");
                }
            }
            let (removed, added) = r.iter().fold((0, 0), |(x, y), (_, r, a)| (x + r, y + a));
            println!("compacted {}: {removed} file(s) rewritten into {added}", a.lake.lake);
            Ok(ExitCode::SUCCESS)
        }
        LakeCommand::Vacuum(a) => {
            let retain = std::time::Duration::from_secs(a.retain_hours * 3600);
            let r = runtime()?.block_on(ingest::vacuum(&a.lake.lake, retain, a.dry_run))?;
            let n: usize = r.iter().map(|(_, f)| f.len()).sum();
            for (t, files) in &r {
                for f in files.iter().filter(|_| a.dry_run) {
                    println!("  {t}: {f}");
                }
            }
            let verb = if a.dry_run { "would delete" } else { "deleted" };
            println!("vacuum {}: {verb} {n} unreferenced file(s) older than {} h", a.lake.lake, a.retain_hours);
            Ok(ExitCode::SUCCESS)
        }
    }
}
