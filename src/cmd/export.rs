//! `skillbase export`: training sets from the lake.

use anyhow::Context;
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
    /// The lake's signals as a LeRobot v3.0 dataset (joint states + wrenches → observation.state,
    /// commanded joint targets → action) on a fixed frame grid, one episode per run, meta or
    /// atomic invocation, with outcome labels (`next.done`, `next.success`, `episode_success`),
    /// the active skill and invocation per frame and a language instruction per episode.
    Lerobot(LerobotArgs),
}

/// Episode granularity of `export lerobot`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum EpisodeArg {
    /// One episode per run.
    Run,
    /// One episode per meta invocation (PickAndPlace, …).
    Meta,
    /// One episode per atomic invocation (Pick, Place, Transit, …).
    Atomic,
}

/// Arguments of `export lerobot`.
#[derive(Debug, Args)]
pub struct LerobotArgs {
    /// Lake and runs.
    #[command(flatten)]
    pub select: super::sql::LakeSelect,
    /// Output dataset directory (must be empty or missing unless --force).
    #[arg(long)]
    pub out: PathBuf,
    /// Frames per second of the frame grid.
    #[arg(long, default_value_t = 20)]
    pub fps: u32,
    /// Episode filter: a SQL expression over the columns of query/sql/export_episodes.sql
    /// (run_id, invocation_id, design, mode, step_index, skill, verb, meta_skill, robot, robots,
    /// brick, policy, context, start_ns, end_ns, outcome, failure_mode), e.g.
    /// "skill = 'Pick' AND outcome = 'failure'".
    #[arg(long = "where", value_name = "SQL")]
    pub where_sql: Option<String>,
    /// What one episode is.
    #[arg(long, value_enum, default_value = "atomic")]
    pub episode: EpisodeArg,
    /// Splits and fractions; an episode's split comes from a hash of its id (deterministic).
    #[arg(long, default_value = "train=0.9,val=0.1")]
    pub split: String,
    /// Arms in the state/action vectors: a robot name, or `both` (all robots, in name order).
    #[arg(long, default_value = "both")]
    pub robot: String,
    /// Maximum age (ms) of a joint-state or wrench sample at a frame; staler frames are dropped.
    #[arg(long, default_value_t = 100.0)]
    pub tolerance_ms: f64,
    /// Leave the wrench out of observation.state.
    #[arg(long)]
    pub no_wrench: bool,
    /// `robot_type` written to meta/info.json.
    #[arg(long, default_value = "skillbase_dual_arm")]
    pub robot_type: String,
    /// Replace a non-empty output directory.
    #[arg(long)]
    pub force: bool,
    /// Cameras to export as observation.images.<camera> (the `camera` of the images table, e.g.
    /// third_view, or a ROS topic), comma-separated.
    #[arg(long, value_delimiter = ',', value_name = "NAME,...")]
    pub cameras: Vec<String>,
    /// Maximum age (ms) of a camera frame at a frame of the grid; staler frames are dropped.
    #[arg(long, default_value_t = 150.0)]
    pub image_tolerance_ms: f64,
    /// Store the cameras as MP4 videos (H.264; needs ffmpeg on PATH or $SKILLBASE_FFMPEG)
    /// instead of PNG frames in the data files.
    #[arg(long, requires = "cameras")]
    pub video: bool,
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
            let r = r.map_err(hint)?;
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
        ExportCommand::Lerobot(a) => {
            use datasets::lerobot::{EpisodeLevel, LerobotOptions, RobotSelection};
            let split = datasets::lerobot::parse_split(&a.split).context("--split")?;
            let opts = LerobotOptions {
                session: a.select.session(),
                fps: a.fps,
                where_sql: a.where_sql.clone(),
                episode: match a.episode {
                    EpisodeArg::Run => EpisodeLevel::Run,
                    EpisodeArg::Meta => EpisodeLevel::Meta,
                    EpisodeArg::Atomic => EpisodeLevel::Atomic,
                },
                split,
                robot: if a.robot == "both" { RobotSelection::Both } else { RobotSelection::Named(a.robot.clone()) },
                tolerance_ms: a.tolerance_ms,
                wrench: !a.no_wrench,
                robot_type: a.robot_type.clone(),
                force: a.force,
                cameras: a.cameras.clone(),
                image_tolerance_ms: a.image_tolerance_ms,
                video: a.video,
            };
            let bar = ProgressBar::new(0).with_style(
                indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} episodes ({eta})")
                    .expect("template")
                    .progress_chars("=> "),
            );
            bar.set_message(format!("exporting {} to LeRobot", a.select.lake));
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
            let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            let progress = |done: u64, total: u64| {
                bar.set_length(total);
                bar.set_position(done);
            };
            let r = rt.block_on(datasets::lerobot::export_lerobot(&a.select.lake, &a.out, &opts, &progress));
            bar.finish_and_clear();
            let r = r.map_err(hint)?;
            let splits: Vec<String> = r.splits.iter().map(|(n, c)| format!("{n} {c}")).collect();
            println!(
                "{} episodes ({}) of {} candidates, {} frames at {} fps, {} tasks → {} ({} data files{}, {} bytes)",
                r.episodes,
                splits.join(", "),
                r.candidates,
                r.frames,
                a.fps,
                r.tasks,
                r.path.display(),
                r.data_files,
                if r.video_files > 0 { format!(", {} video files", r.video_files) } else { String::new() },
                r.bytes
            );
            if r.frames_dropped_stale > 0 || r.episodes_dropped_gap > 0 || r.episodes_dropped_empty > 0 {
                println!(
                    "dropped: {} frames with a stale stream (> {} ms), {} episodes with a gap inside, {} with no fresh frame",
                    r.frames_dropped_stale, a.tolerance_ms, r.episodes_dropped_gap, r.episodes_dropped_empty
                );
            }
            if r.episodes_dropped_unended > 0 {
                println!(
                    "skipped: {} episodes that never ended (runs of cut-off recordings: no end, no label)",
                    r.episodes_dropped_unended
                );
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The export error with the flag that gets past it, where there is one.
fn hint(e: datasets::segments::ExportError) -> anyhow::Error {
    match e {
        datasets::segments::ExportError::Exists(p) => anyhow::anyhow!("{p}: exists; pass --force to overwrite it"),
        other => other.into(),
    }
}
