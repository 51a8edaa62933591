//! `skillbase bench …`: benchmarks that report ratios and absolute numbers measured in one run.

use anyhow::Context;
use clap::{Args, Subcommand};
use planner::{plan, PlannerOptions, StaticCostModel};
use schema::load::{self, InputSpec};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Planning time per design (bundled designs, a 258-step station-fed block, and the designs
    /// of an AIDF tree when --aidf-root is given). Build with --release for meaningful numbers.
    Plan(BenchPlanArgs),
    /// Simulated seconds per wall second of the simulator at 100 Hz signals on one core, logs
    /// encoded into memory (zstd MCAP), for the bundled designs and a 258-step block.
    Simulate(BenchSimArgs),
    /// Ingest throughput: generates a log set (reused when present) with the simulator, or ROS 1
    /// bags / ROS 2 rosbag2 directories with `rosbags` (`--log-set ros1|ros2`), then reports MB/s,
    /// messages/s and peak RSS of (a) raw decode (the ceiling: every message read and decoded,
    /// nothing written; also the sha256 pass alone), (b) full `skillbase ingest` into a fresh
    /// lake, and (c) the Python baseline when its Python is available: `bench/ingest_baseline.py`
    /// (`mcap` reader + pyarrow Parquet) or, for ROS, `bench/ros_baseline.py` (`rosbags`
    /// deserializing every message).
    Ingest(BenchIngestArgs),
    /// Query speed: a lake of >= 1 M invocations and >= 50 M signal rows (simulated runs,
    /// replicated; reused when present), each `stats` analysis and a signal aggregation timed in
    /// DataFusion and in DuckDB on the same Parquet files (`bench/query_duckdb.py`), the engines
    /// taking turns.
    Query(BenchQueryArgs),
    /// LeRobot export speed: a lake of simulated runs (reused when present) exported with
    /// `export lerobot`, frames written per second, against the `lerobot` package's own
    /// `LeRobotDataset.create` + `add_frame` + `save_episode` path on the same frames
    /// (`bench/export_lerobot_baseline.py`).
    Export(BenchExportArgs),
}

/// Arguments of `bench export`.
#[derive(Debug, Args)]
pub struct BenchExportArgs {
    /// Working directory, new or made by bench before (the lake is built once and reused).
    #[arg(long, default_value = "skillbase-bench/export")]
    pub dir: PathBuf,
    /// Simulated runs in the lake (bundled designs in turn).
    #[arg(long, default_value_t = 24)]
    pub runs: u32,
    /// Frames per second of the export.
    #[arg(long, default_value_t = 20)]
    pub fps: u32,
    /// Repetitions of the skillbase export (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// The Python with `lerobot` for the baseline.
    #[arg(long, env = "SKILLBASE_LEROBOT_PYTHON", default_value = "python3")]
    pub python: String,
    /// Frames the lerobot baseline writes (it is slow; frames/s are compared).
    #[arg(long, default_value_t = 20_000)]
    pub python_frames: u64,
}

/// Arguments of `bench query`.
#[derive(Debug, Args)]
pub struct BenchQueryArgs {
    /// Working directory, new or made by bench before (the lake is built once and reused).
    #[arg(long, default_value = "skillbase-bench/query")]
    pub dir: PathBuf,
    /// Invocations in the lake.
    #[arg(long, default_value_t = 1_000_000)]
    pub invocations: u64,
    /// Signal (wrench) rows in the lake.
    #[arg(long, default_value_t = 50_000_000)]
    pub signal_rows: u64,
    /// Repetitions per query (the median is reported; the analyses take 0.05–0.2 s, so fewer
    /// than ~7 leave the ratios to the machine's noise).
    #[arg(long, default_value_t = 7)]
    pub repeat: usize,
    /// Python with `duckdb` and `deltalake` for the comparison (skipped if it lacks them).
    #[arg(long, env = "SKILLBASE_PYTHON", default_value = "python3")]
    pub python: String,
    /// More SQL to time in both engines, named after the file (e.g. a rewrite of an analysis
    /// beside the original); repeatable.
    #[arg(long = "sql", value_name = "FILE")]
    pub sql: Vec<PathBuf>,
    /// Only these jobs (comma-separated: transitions, skills, bricks, bandit, runs, signal, and
    /// the names of `--sql` files); default: all.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// File layout of the lake's tables: `compacted` (one `skillbase lake compact` after building,
    /// as a maintained lake is kept) or `appended` (the many files of the appends that built it).
    #[arg(long, value_enum, default_value_t = BenchLayout::Compacted)]
    pub layout: BenchLayout,
}

/// The file layout `bench query` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchLayout {
    /// Compacted by `skillbase lake compact` after building.
    Compacted,
    /// As the appends left it.
    Appended,
}

/// The recordings `bench ingest` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogSet {
    /// skillbase's own simulated logs (JSON payloads, zstd MCAP).
    Skillbase,
    /// ROS 1 bags written by rosbags: JointState 100 Hz + WrenchStamped 500 Hz per arm.
    Ros1,
    /// ROS 2 rosbag2 directories (MCAP, CDR) written by rosbags, the same signals.
    Ros2,
}

/// Arguments of `bench ingest`.
#[derive(Debug, Args)]
pub struct BenchIngestArgs {
    /// Which recordings: skillbase's own logs, or a real cell's ROS 1 / ROS 2 recordings.
    #[arg(long, value_enum, default_value_t = LogSet::Skillbase)]
    pub log_set: LogSet,
    /// Working directory, new or made by bench before: logs/ (generated once, deterministic,
    /// reused), lake/ and python/ (rebuilt).
    #[arg(long, default_value = "skillbase-bench/ingest")]
    pub dir: PathBuf,
    /// Size of the generated log set in MiB.
    #[arg(long, default_value_t = 1024)]
    pub size_mib: u64,
    /// Python with `mcap` and `pyarrow` for the baseline (skipped if it lacks them); for the ROS
    /// log sets, with `rosbags` (needed to write them too).
    #[arg(long, env = "SKILLBASE_PYTHON", default_value = "python3")]
    pub python: String,
    /// Run the Python baseline on only N files, spread evenly over the log set so they hold its
    /// mix of designs (it is slow; MB/s are compared).
    #[arg(long)]
    pub python_files: Option<usize>,
    /// `ingest --buffer-rows` for (b): rows of a table a decode thread collects before it hands
    /// them to the table's writer (less: lower peak RSS).
    #[arg(long, default_value_t = ingest::IngestOptions::default().max_buffered_rows)]
    pub buffer_rows: usize,
}

/// Arguments of `bench simulate`.
#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Runs per design.
    #[arg(long, default_value_t = 3)]
    pub runs: u64,
}

/// Arguments of `bench plan`.
#[derive(Debug, Args)]
pub struct BenchPlanArgs {
    /// Also plan every design in this AIDF checkout's assembly_tasks/.
    #[arg(long, value_name = "DIR", env = "AIDF_PROJECT_ROOT")]
    pub aidf_root: Option<PathBuf>,
    /// Repetitions per design (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
}

/// Runs a benchmark.
pub fn run(cmd: BenchCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Plan(a) => bench_plan(a),
        BenchCommand::Simulate(a) => bench_simulate(a),
        BenchCommand::Ingest(a) => bench_ingest(a),
        BenchCommand::Query(a) => bench_query(a),
        BenchCommand::Export(a) => bench_export(a),
    }
}

fn bench_plan(a: BenchPlanArgs) -> anyhow::Result<ExitCode> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -- bench plan` for meaningful numbers");
    }
    let mut cases = vec![];
    let bundled = load::load(&InputSpec::default())?;
    for n in load::bundled_design_names() {
        let l = load::load(&InputSpec { design: Some(n.into()), ..Default::default() })?;
        cases.push((format!("bundled/{n}"), l.graph, l.cell, l.design.expect("a design was asked for")));
    }
    let block = planner::bench::synthetic_block(258, &bundled.cell.library);
    cases.push(("synthetic/block258".into(), bundled.graph.clone(), bundled.cell.clone(), block));
    if let Some(root) = &a.aidf_root {
        let dir = schema::aidf::AidfTree::from_root(root).lego_tasks.join("assembly_tasks");
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?
            .flatten()
            .filter_map(|e| e.path().file_stem().and_then(|s| s.to_str()).map(String::from))
            .collect();
        names.sort();
        for n in names {
            match load::load(&InputSpec { aidf_root: Some(root.clone()), graph: None, design: Some(n.clone()) }) {
                Ok(l) => cases.push((format!("aidf/{n}"), l.graph, l.cell, l.design.expect("a design was asked for"))),
                Err(e) => eprintln!("skipping aidf/{n}: {}", e.to_string().lines().nth(1).unwrap_or("").trim()),
            }
        }
    }
    println!(
        "{:<24} {:>6} {:>10} {:>10} {:>10} {:>8} {:>7}",
        "design", "steps", "median ms", "min ms", "kin ms", "search", "TPG/seq"
    );
    let cost = StaticCostModel::default();
    for (name, g, cell, d) in &cases {
        let mut times = vec![];
        let mut last = None;
        for _ in 0..a.repeat.max(1) {
            let t = Instant::now();
            let r = plan(g, cell, d, &cost, &PlannerOptions::default());
            times.push(t.elapsed().as_secs_f64() * 1e3);
            last = Some(r);
        }
        let median_ms = median(&mut times);
        match last.expect("at least one repetition") {
            Ok((p, s)) => {
                let t = p.tpg.as_ref().expect("plans carry their TPG");
                println!(
                    "{name:<24} {:>6} {:>10.2} {:>10.2} {:>10.2} {:>8} {:>7.2}",
                    d.task.steps.len(),
                    median_ms,
                    times[0],
                    s.problem_ms,
                    if s.greedy { format!("{}g", s.expansions) } else { s.expansions.to_string() },
                    t.makespan_s / t.sequential_s
                );
            }
            Err(e) => println!("{name:<24} {:>6} {e}", d.task.steps.len()),
        }
    }
    println!("(search column: expansions; a trailing g means the budget was reached and the plan completed greedily)");
    Ok(ExitCode::SUCCESS)
}

fn bench_simulate(a: BenchSimArgs) -> anyhow::Result<ExitCode> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -- bench simulate` for meaningful numbers");
    }
    let bundled = load::load(&InputSpec::default())?;
    let mut designs: Vec<schema::design::Design> = vec![];
    for n in load::bundled_design_names() {
        designs.push(schema::format::bundled_design(n, &bundled.cell.library).expect("bundled design"));
    }
    designs.push(planner::bench::synthetic_block(258, &bundled.cell.library));
    let world = replay::WorldConfig::default_world();
    let bare = world.without_cameras();
    println!(
        "{:<12} {:<4} {:>5} {:>11} {:>13} {:>13} {:>8} {:>10} {:>8} {:>8}",
        "design", "mode", "runs", "simulated s", "sim/wall", "sim/wall cam", "cam cost", "frames/s", "MB", "MB cam"
    );
    for d in &designs {
        let (p, _) = plan(&bundled.graph, &bundled.cell, d, &StaticCostModel::default(), &PlannerOptions::default())?;
        for mode in [replay::Mode::Sequential, replay::Mode::Tpg] {
            let mut rows = vec![];
            for w in [&bare, &world] {
                let (mut sim_s, mut bytes, mut frames) = (0.0, 0usize, 0.0);
                let t = Instant::now();
                for seed in 0..a.runs {
                    let mut buf = std::io::Cursor::new(Vec::new());
                    let spec = replay::RunSpec { seed, run_index: 0, mode };
                    let r = replay::simulate(&mut buf, &bundled.graph, d, &p, w, &spec)?;
                    sim_s += r.makespan_s;
                    bytes += buf.get_ref().len();
                    frames += w.cameras.iter().map(|c| (r.makespan_s * c.rate_hz).floor() + 1.0).sum::<f64>();
                }
                rows.push((sim_s, t.elapsed().as_secs_f64(), bytes as f64 / 1e6, frames));
            }
            let ((sim_s, wall, mb, _), (_, wall_cam, mb_cam, frames)) = (rows[0], rows[1]);
            println!(
                "{:<12} {:<4} {:>5} {:>11.1} {:>12.0}x {:>12.0}x {:>7.2}x {:>10.0} {:>8.1} {:>8.1}",
                d.name,
                mode.as_str(),
                a.runs,
                sim_s,
                sim_s / wall,
                sim_s / wall_cam,
                wall_cam / wall,
                frames / wall_cam,
                mb,
                mb_cam
            );
        }
    }
    let cams: Vec<String> =
        world.cameras.iter().map(|c| format!("{} {}×{} at {} Hz", c.name, c.width, c.height, c.rate_hz)).collect();
    println!(
        "(signals at {} Hz for both arms: joint states and wrenches, plus commands, perception, invocations; one thread;\n \
         cam: the bundled world's cameras, {}, PNG frames; cam cost: wall time with cameras / without)",
        world.signal_rate_hz,
        cams.join(", ")
    );
    Ok(ExitCode::SUCCESS)
}

/// Generates (or finds) the bench log set: simulated runs of the bundled designs and a 258-step
/// block, seeds 0, 1, …, until `size` bytes.
fn bench_logs(dir: &std::path::Path, size: u64) -> anyhow::Result<Vec<PathBuf>> {
    let logs = dir.join("logs");
    let manifest = logs.join("manifest.json");
    let want = serde_json::json!({ "size_bytes": size, "software_version": env!("CARGO_PKG_VERSION") });
    if std::fs::read(&manifest).ok().and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        == Some(want.clone())
    {
        let files = ingest::collect_files(std::slice::from_ref(&logs));
        eprintln!("reusing {} generated log(s) in {}", files.len(), logs.display());
        return Ok(files);
    }
    let _ = std::fs::remove_dir_all(&logs);
    std::fs::create_dir_all(&logs).map_err(|e| anyhow::anyhow!("{}: {e}", logs.display()))?;
    let bundled = load::load(&InputSpec::default())?;
    let mut designs = vec![];
    for n in load::bundled_design_names() {
        designs.push(schema::format::bundled_design(n, &bundled.cell.library).expect("bundled design"));
    }
    designs.push(planner::bench::synthetic_block(258, &bundled.cell.library));
    let mut plans = vec![];
    for d in &designs {
        let (p, _) = plan(&bundled.graph, &bundled.cell, d, &StaticCostModel::default(), &PlannerOptions::default())?;
        plans.push(p);
    }
    let world = replay::WorldConfig::default_world();
    let bar = indicatif::ProgressBar::new(size);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "generating logs [{bar:30}] {bytes}/{total_bytes} {msg} {elapsed_precise}",
        )
        .expect("a valid progress template")
        .progress_chars("=> "),
    );
    let (mut bytes, mut files, mut seed) = (0u64, vec![], 0u64);
    while bytes < size {
        let i = seed as usize % designs.len();
        let path = logs.join(format!("{}-seed{seed:05}.mcap", designs[i].name));
        let w = std::io::BufWriter::new(
            std::fs::File::create(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?,
        );
        let spec = replay::RunSpec { seed, run_index: seed as u32, mode: replay::Mode::Sequential };
        replay::simulate(w, &bundled.graph, &designs[i], &plans[i], &world, &spec)?;
        bytes += std::fs::metadata(&path)?.len();
        files.push(path);
        seed += 1;
        bar.set_position(bytes.min(size));
        bar.set_message(format!("{} runs", files.len()));
    }
    bar.finish_and_clear();
    std::fs::write(&manifest, serde_json::to_vec(&want)?)?;
    Ok(files)
}

fn bench_ingest(a: BenchIngestArgs) -> anyhow::Result<ExitCode> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -- bench ingest` for meaningful numbers");
    }
    bench_dir(&a.dir)?;
    let (files, pass): (Vec<PathBuf>, ingest::bench::RawPass) = match a.log_set {
        LogSet::Skillbase => (bench_logs(&a.dir, a.size_mib << 20)?, ingest::bench::raw_decode),
        ros => (ros_logs(&a.dir, &a.python, ros, a.size_mib)?, ingest::bench::raw_decode_ros),
    };
    let total: u64 = files.iter().map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0)).sum();
    let bar = |what: &str| {
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{what} [{{bar:30}}] {{bytes}}/{{total_bytes}} {{elapsed_precise}}"
            ))
            .expect("a valid progress template")
            .progress_chars("=> "),
        );
        b
    };
    let mb = |b: u64| b as f64 / 1e6;
    let rss_ok = ingest::bench::reset_peak_rss();
    // (a) raw decode
    let b = bar("raw decode");
    let t = Instant::now();
    let raw = pass(&files, &|n| b.set_position(n))?;
    let raw_s = t.elapsed().as_secs_f64();
    b.finish_and_clear();
    let raw_rss = ingest::bench::peak_rss();
    let threads = ingest::IngestOptions::default().threads;
    let b = bar("raw decode, parallel");
    let t = Instant::now();
    let raw_par = ingest::bench::raw_decode_parallel(&files, threads, pass, &|n| b.set_position(n))?;
    let raw_par_s = t.elapsed().as_secs_f64();
    b.finish_and_clear();
    let b = bar("sha256");
    let t = Instant::now();
    let hashed = ingest::bench::hash_pass(&files, &|n| b.set_position(n))?;
    let hash_s = t.elapsed().as_secs_f64();
    b.finish_and_clear();
    // (b) full ingest into a fresh lake
    let lake = a.dir.join("lake");
    let _ = std::fs::remove_dir_all(&lake);
    ingest::bench::reset_peak_rss();
    let b = bar("ingest");
    let t = Instant::now();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let opts = ingest::IngestOptions { max_buffered_rows: a.buffer_rows, ..Default::default() };
    let reports =
        rt.block_on(ingest::ingest(&lake.display().to_string(), &files, &opts, &|p| b.set_position(p.bytes_done)))?;
    let ing_s = t.elapsed().as_secs_f64();
    b.finish_and_clear();
    let ing_rss = ingest::bench::peak_rss();
    let failed: Vec<_> = reports.iter().filter(|r| !matches!(r.status, ingest::FileStatus::Ingested)).collect();
    if !failed.is_empty() {
        anyhow::bail!("{} generated file(s) did not ingest cleanly, e.g. {:?}", failed.len(), failed[0].status);
    }
    let rows: usize = reports.iter().flat_map(|r| r.rows.values()).sum();
    let rss = |r: Option<u64>| match r {
        Some(r) if rss_ok => format!("{:.0} MiB", r as f64 / 1048576.0),
        _ => "n/a".into(),
    };
    println!(
        "log set: {} files, {:.1} MB, {} messages ({})",
        files.len(),
        mb(total),
        raw.messages,
        a.dir
            .join(match a.log_set {
                LogSet::Skillbase => "logs",
                LogSet::Ros1 => "logs-ros1",
                LogSet::Ros2 => "logs-ros2",
            })
            .display()
    );
    println!("{:<28} {:>9} {:>10} {:>12} {:>11}", "phase", "seconds", "MB/s", "messages/s", "peak RSS");
    let row = |name: &str, s: f64, bytes: u64, msgs: u64, rss: String| {
        println!("{name:<28} {s:>9.2} {:>10.1} {:>12.0} {rss:>11}", mb(bytes) / s, msgs as f64 / s)
    };
    row("(a) raw decode", raw_s, raw.bytes, raw.messages, rss(raw_rss));
    row(&format!("(a) raw decode, {threads} threads"), raw_par_s, raw_par.bytes, raw_par.messages, "-".into());
    row("    sha256 of every file", hash_s, hashed.bytes, 0, "-".into());
    row(&format!("(b) skillbase ingest, {threads} thr"), ing_s, total, raw.messages, rss(ing_rss));
    println!("  {rows} rows into {} (--buffer-rows {})", lake.display(), a.buffer_rows);
    println!(
        "ingest / raw decode throughput: {:.2}x against one thread (target >= 0.5x), {:.2}x against {threads} threads",
        raw_s / ing_s,
        raw_par_s / ing_s
    );
    // (c) the Python baseline
    let subset = spread(&files, a.python_files.unwrap_or(files.len()));
    let out = a.dir.join("python");
    let _ = std::fs::remove_dir_all(&out);
    let (script, modules, args): (&str, &str, Vec<PathBuf>) = match a.log_set {
        LogSet::Skillbase => {
            ("bench/ingest_baseline.py", "mcap, pyarrow", [out].into_iter().chain(subset.clone()).collect())
        }
        // rosbags opens a rosbag2 recording by its directory
        LogSet::Ros1 => ("bench/ros_baseline.py", "rosbags", subset.clone()),
        LogSet::Ros2 => (
            "bench/ros_baseline.py",
            "rosbags",
            subset.iter().filter_map(|f| f.parent().map(Path::to_path_buf)).collect(),
        ),
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join(script);
    let probe = std::process::Command::new(&a.python).args(["-c", &format!("import {modules}")]).output();
    if !probe.is_ok_and(|o| o.status.success()) {
        println!("(c) Python baseline skipped: {} lacks {modules} (pip install it; --python)", a.python);
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!("running the Python baseline on {} file(s)…", subset.len());
    let o = std::process::Command::new(&a.python).arg(&script).args(&args).output()?;
    if !o.status.success() {
        anyhow::bail!("{}: {}", script.display(), String::from_utf8_lossy(&o.stderr));
    }
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)?;
    let (py_s, py_b, py_m) = (
        v["seconds"].as_f64().unwrap_or(f64::NAN),
        v["bytes"].as_u64().unwrap_or(0),
        v["messages"].as_u64().unwrap_or(0),
    );
    row(&format!("(c) Python baseline ({} files)", subset.len()), py_s, py_b, py_m, "-".into());
    // (b) again on exactly the baseline's files, as MB/s differ by design and run length; it takes
    // seconds against the baseline's minute, so the median of 3 fresh lakes counts, not one busy
    // moment of a shared machine
    let sub_lake = a.dir.join("lake-python-files");
    let mut times = vec![];
    for _ in 0..3 {
        let _ = std::fs::remove_dir_all(&sub_lake);
        let t = Instant::now();
        let sub = rt.block_on(ingest::ingest(&sub_lake.display().to_string(), &subset, &opts, &|_| {}))?;
        times.push(t.elapsed().as_secs_f64());
        if let Some(r) = sub.iter().find(|r| !matches!(r.status, ingest::FileStatus::Ingested)) {
            anyhow::bail!("a generated file did not ingest cleanly: {:?}", r.status);
        }
    }
    times.sort_by(f64::total_cmp);
    let sub_s = times[1];
    row(&format!("(b) same {} files, median of 3", subset.len()), sub_s, py_b, py_m, "-".into());
    println!(
        "skillbase ingest / Python baseline throughput: {:.1}x on the same files (target >= 10x); whole log set vs them: {:.1}x",
        py_s / sub_s,
        (mb(total) / ing_s) / (mb(py_b) / py_s)
    );
    Ok(ExitCode::SUCCESS)
}

/// The ROS log set of `kind` in `dir/logs-<kind>` (written by `bench/ros_logs.py` with rosbags
/// once, reused while its manifest matches).
fn ros_logs(dir: &Path, python: &str, kind: LogSet, size_mib: u64) -> anyhow::Result<Vec<PathBuf>> {
    let name = if kind == LogSet::Ros1 { "ros1" } else { "ros2" };
    let logs = dir.join(format!("logs-{name}"));
    let manifest = logs.join("manifest.json");
    let want = serde_json::json!({ "size_mib": size_mib, "kind": name, "generator": "bench/ros_logs.py" });
    let found = std::fs::read(&manifest).ok().and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok());
    if found.as_ref().and_then(|m| m.get("want")) != Some(&want) {
        let _ = std::fs::remove_dir_all(&logs);
        std::fs::create_dir_all(&logs).map_err(|e| anyhow::anyhow!("{}: {e}", logs.display()))?;
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/ros_logs.py");
        eprintln!("writing a {size_mib} MiB {name} log set with rosbags ({}); this takes minutes…", script.display());
        let o = std::process::Command::new(python)
            .arg(&script)
            .arg(&logs)
            .arg(name)
            .arg(size_mib.to_string())
            .stderr(std::process::Stdio::inherit())
            .output()
            .map_err(|e| anyhow::anyhow!("{python}: {e}"))?;
        if !o.status.success() {
            anyhow::bail!("{} failed (it needs rosbags: pip install rosbags==0.11.9; --python)", script.display());
        }
        let made: serde_json::Value = serde_json::from_slice(&o.stdout)?;
        std::fs::write(&manifest, serde_json::to_vec(&serde_json::json!({ "want": want, "made": made }))?)?;
    }
    let files = ingest::collect_files(std::slice::from_ref(&logs));
    eprintln!("{} {name} recording(s) in {}", files.len(), logs.display());
    Ok(files)
}

/// `n` of `files` (all when `n` is not less), evenly spaced: the generated logs cycle through the
/// designs but list sorted by name (design by design), so a prefix would hold one design only.
fn spread(files: &[PathBuf], n: usize) -> Vec<PathBuf> {
    let len = files.len();
    if n >= len {
        return files.to_vec();
    }
    (0..n).map(|i| files[i * len / n].clone()).collect()
}

/// Builds (or finds) the bench query lake: 12 simulated runs of the bundled designs, ingested,
/// then replicated by `query::bench::replicate`.
fn bench_query_lake(a: &BenchQueryArgs, rt: &tokio::runtime::Runtime) -> anyhow::Result<PathBuf> {
    let lake = a.dir.join("lake");
    let manifest = a.dir.join("manifest.json");
    let want = serde_json::json!({
        "invocations": a.invocations, "replica_rows": "copied tables only", "signal_rows": a.signal_rows, "software_version": env!("CARGO_PKG_VERSION"),
        // a lake of other columns is rebuilt, not reused
        "invocation_columns": schema::tables::INVOCATIONS.columns.iter().map(|c| c.name).collect::<Vec<_>>(),
        "compacted": a.layout == BenchLayout::Compacted
    });
    if reuse_bench_lake(&a.dir, &want)? {
        eprintln!("reusing the bench lake {}", lake.display());
        return Ok(lake);
    }
    let logs = a.dir.join("seed-logs");
    std::fs::create_dir_all(&logs)?;
    let files = simulate_bundled_runs(&logs, 12)?;
    let l = lake.display().to_string();
    rt.block_on(ingest::ingest(&l, &files, &ingest::IngestOptions::default(), &|_| {}))?;
    let bar = indicatif::ProgressBar::new(a.invocations);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "building the bench lake [{bar:30}] {pos}/{len} invocations {elapsed_precise}",
        )
        .expect("a valid progress template")
        .progress_chars("=> "),
    );
    let got = rt.block_on(query::bench::replicate(&l, a.invocations, a.signal_rows, &|n| {
        bar.set_position(n.min(a.invocations))
    }))?;
    bar.finish_and_clear();
    eprintln!("bench lake: {} runs, {} invocations, {} signal rows", got.runs, got.invocations, got.signal_rows);
    if a.layout == BenchLayout::Compacted {
        eprintln!("compacting the bench lake (skillbase lake compact)…");
        let done = rt.block_on(ingest::compact(&l, ingest::DEFAULT_COMPACT_TARGET_MIB << 20))?;
        let (removed, added) = done.iter().fold((0, 0), |(r, a), (_, dr, da)| (r + dr, a + da));
        eprintln!("compacted: {removed} file(s) rewritten into {added}");
    }
    std::fs::write(&manifest, serde_json::to_vec(&want)?)?;
    Ok(lake)
}

fn bench_query(a: BenchQueryArgs) -> anyhow::Result<ExitCode> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -- bench query` for meaningful numbers");
    }
    bench_dir(&a.dir)?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let lake = bench_query_lake(&a, &rt)?;
    let l = lake.display().to_string();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let signal_path = root.join("bench/query_signal.sql");
    let signal =
        std::fs::read_to_string(&signal_path).map_err(|e| anyhow::anyhow!("{}: {e}", signal_path.display()))?;
    let t = Instant::now();
    let ctx = rt.block_on(query::open(&l, &query::SessionOptions::default()))?;
    let open_s = t.elapsed().as_secs_f64();
    let counts = rt.block_on(query::run_sql(
        &ctx,
        "SELECT (SELECT COUNT(*) FROM invocations) AS i, (SELECT COUNT(*) FROM wrenches) AS w",
        false,
    ))?;
    let counts = ingest::lake::string_rows(&counts)?;
    println!(
        "lake {} ({} layout): {} invocations, {} signal rows (session opened in {open_s:.2} s)",
        lake.display(),
        match a.layout {
            BenchLayout::Compacted => "compacted",
            BenchLayout::Appended => "appended",
        },
        counts[0][0].as_deref().unwrap_or("?"),
        counts[0][1].as_deref().unwrap_or("?")
    );
    let mut jobs: Vec<(String, String)> = query::ANALYSES.iter().map(|(n, s)| (n.to_string(), s.to_string())).collect();
    jobs.push(("signal".into(), signal));
    for path in &a.sql {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if name.is_empty() || jobs.iter().any(|(n, _)| *n == name) {
            anyhow::bail!("--sql {}: name {name:?} is empty or already taken; rename the file", path.display());
        }
        let sql = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("--sql {}: {e}", path.display()))?;
        jobs.push((name, sql));
    }
    if let Some(unknown) = a.only.iter().find(|o| !jobs.iter().any(|(n, _)| n == *o)) {
        let names: Vec<&str> = jobs.iter().map(|(n, _)| n.as_str()).collect();
        anyhow::bail!("--only {unknown:?}: no such job (jobs: {})", names.join(", "));
    }
    if !a.only.is_empty() {
        jobs.retain(|(n, _)| a.only.contains(n));
    }
    let probe = std::process::Command::new(&a.python).args(["-c", "import duckdb, deltalake"]).output();
    let mut duck = if probe.is_ok_and(|o| o.status.success()) {
        eprintln!("opening the same lake in DuckDB (bench/query_duckdb.py)…");
        Some(DuckServer::start(&a.python, &root.join("bench/query_duckdb.py"), &lake, &root.join("query/sql"))?)
    } else {
        println!(
            "(DuckDB comparison skipped: {} lacks duckdb/deltalake; pip install duckdb deltalake; --python)",
            a.python
        );
        None
    };
    // the engines take turns, one execution each (who goes first alternates), so a slow moment
    // of the shared machine hits both; the ratio is the median of those paired ratios
    let repeat = a.repeat.max(1);
    let bar = indicatif::ProgressBar::new((repeat * jobs.len()) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("timing [{bar:30}] {pos}/{len} {msg}")
            .expect("a valid progress template")
            .progress_chars("=> "),
    );
    // the name column fits the longest job name (a `--sql` file may be named anything)
    let w = jobs.iter().map(|(n, _)| n.chars().count()).max().unwrap_or(0).max(14);
    println!(
        "{:<w$} {:>12} {:>10} {:>12} {:>10} {:>17}",
        "query", "skillbase s", "rows", "DuckDB s", "rows", "skillbase/DuckDB"
    );
    for (name, sql) in &jobs {
        bar.set_message(name.clone());
        let (mut ours, mut theirs, mut ratios) = (vec![], vec![], vec![]);
        let (mut rows, mut duck_rows) = (0, None);
        for k in 0..repeat {
            let mut run_ours = || -> anyhow::Result<f64> {
                let t = Instant::now();
                let b = rt.block_on(query::run_sql(&ctx, sql, false)).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
                rows = b.iter().map(|b| b.num_rows()).sum::<usize>();
                Ok(t.elapsed().as_secs_f64())
            };
            let (o, d) = match duck.as_mut() {
                None => (run_ours()?, None),
                Some(server) if k % 2 == 0 => {
                    let o = run_ours()?;
                    (o, Some(server.time(name, sql)?))
                }
                Some(server) => {
                    let d = server.time(name, sql)?;
                    (run_ours()?, Some(d))
                }
            };
            ours.push(o);
            if let Some((ds, dr)) = d {
                theirs.push(ds);
                ratios.push(o / ds.max(1e-9));
                duck_rows = Some(dr);
            }
            bar.inc(1);
        }
        let (s, ds, ratio) = (
            median(&mut ours),
            (!theirs.is_empty()).then(|| median(&mut theirs)),
            (!ratios.is_empty()).then(|| median(&mut ratios)),
        );
        bar.suspend(|| {
            println!(
                "{name:<w$} {s:>12.3} {rows:>10} {:>12} {:>10} {:>17}",
                ds.map(|x| format!("{x:.3}")).unwrap_or("-".into()),
                duck_rows.map(|x| x.to_string()).unwrap_or("-".into()),
                ratio.map(|x| format!("{x:.2}x")).unwrap_or("-".into())
            )
        });
    }
    bar.finish_and_clear();
    println!(
        "(median of {repeat} runs each, the engines taking turns; the ratio is the median of the paired ratios; target skillbase/DuckDB <= 1.5x)"
    );
    Ok(ExitCode::SUCCESS)
}

/// The median of `xs` (the upper one of an even count; `xs` is left sorted; 0 when empty).
fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs.get(xs.len() / 2).copied().unwrap_or(0.0)
}

/// `bench/query_duckdb.py` kept running: the lake opened once in DuckDB, one timed query per request.
struct DuckServer {
    child: std::process::Child,
    input: std::process::ChildStdin,
    output: std::io::BufReader<std::process::ChildStdout>,
}

impl DuckServer {
    /// Starts the script on `lake` with the views of `sql_dir` and waits until it is ready.
    fn start(python: &str, script: &Path, lake: &Path, sql_dir: &Path) -> anyhow::Result<Self> {
        let mut child = std::process::Command::new(python)
            .arg(script)
            .arg(lake)
            .arg(sql_dir)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .map_err(|e| anyhow::anyhow!("{python} {}: {e}", script.display()))?;
        let input = child.stdin.take().expect("piped stdin");
        let output = std::io::BufReader::new(child.stdout.take().expect("piped stdout"));
        let mut server = DuckServer { child, input, output };
        let ready = server.reply(&"opening the lake")?;
        if ready["ready"].as_bool() != Some(true) {
            anyhow::bail!("{}: expected {{\"ready\": true}}, got {ready}", script.display());
        }
        Ok(server)
    }

    /// One line of the script's output as JSON (its stderr goes to ours).
    fn reply(&mut self, what: &dyn std::fmt::Display) -> anyhow::Result<serde_json::Value> {
        use std::io::BufRead;
        let mut line = String::new();
        if self.output.read_line(&mut line)? == 0 {
            let status = self.child.wait()?;
            anyhow::bail!("bench/query_duckdb.py ended ({status}) while running {what}; its error is above");
        }
        serde_json::from_str(&line).map_err(|e| anyhow::anyhow!("bench/query_duckdb.py, {what}: {e} in {line:?}"))
    }

    /// Runs `sql` once in DuckDB: (seconds, rows).
    fn time(&mut self, name: &str, sql: &str) -> anyhow::Result<(f64, u64)> {
        use std::io::Write;
        writeln!(self.input, "{}", serde_json::json!({ "sql": sql }))?;
        self.input.flush()?;
        let r = self.reply(&name)?;
        if let Some(e) = r["error"].as_str() {
            anyhow::bail!("DuckDB, {name}: {e}");
        }
        Ok((r["seconds"].as_f64().unwrap_or(f64::NAN), r["rows"].as_u64().unwrap_or(0)))
    }
}

impl Drop for DuckServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Simulates `n` TPG runs of the bundled designs in turn (seed = run index) into `logs`.
fn simulate_bundled_runs(logs: &std::path::Path, n: usize) -> anyhow::Result<Vec<PathBuf>> {
    let bundled = load::load(&InputSpec::default())?;
    let world = replay::WorldConfig::default_world();
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("simulating runs [{bar:30}] {pos}/{len} {elapsed_precise}")
            .expect("a valid progress template")
            .progress_chars("=> "),
    );
    let mut files = vec![];
    for (i, name) in load::bundled_design_names().iter().cycle().take(n).enumerate() {
        let d = schema::format::bundled_design(name, &bundled.cell.library).expect("bundled design");
        let (p, _) = plan(&bundled.graph, &bundled.cell, &d, &StaticCostModel::default(), &PlannerOptions::default())?;
        let path = logs.join(format!("{name}-{i:03}.mcap"));
        let w = std::io::BufWriter::new(std::fs::File::create(&path)?);
        let spec = replay::RunSpec { seed: i as u64, run_index: i as u32, mode: replay::Mode::Tpg };
        replay::simulate(w, &bundled.graph, &d, &p, &world, &spec)?;
        files.push(path);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(files)
}

/// True when `dir/manifest.json` says the lake in `dir` was built for `want`; otherwise clears
/// `dir` (a bench directory, see [`bench_dir`]) for a rebuild, keeping its marker.
fn reuse_bench_lake(dir: &Path, want: &serde_json::Value) -> anyhow::Result<bool> {
    let manifest = dir.join("manifest.json");
    if std::fs::read(&manifest).ok().and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok()).as_ref()
        == Some(want)
    {
        return Ok(true);
    }
    bench_dir(dir)?;
    for entry in std::fs::read_dir(dir).with_context(|| dir.display().to_string())? {
        let p = entry?.path();
        if p.file_name().is_some_and(|n| n == BENCH_MARKER) {
            continue;
        }
        if p.is_dir() {
            std::fs::remove_dir_all(&p).with_context(|| p.display().to_string())?;
        } else {
            std::fs::remove_file(&p).with_context(|| p.display().to_string())?;
        }
    }
    Ok(false)
}

/// The file that marks a directory `bench` made: it clears and rebuilds only its own.
const BENCH_MARKER: &str = ".skillbase-bench";

/// Creates the bench directory `dir`, or opens one `bench` made before; refuses a non-empty
/// directory without the marker, which may hold a user's files.
fn bench_dir(dir: &Path) -> anyhow::Result<()> {
    let marker = dir.join(BENCH_MARKER);
    if dir.is_dir() && !marker.exists() && std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some()) {
        anyhow::bail!(
            "{}: not a bench directory (it holds files and no {BENCH_MARKER} marker); bench clears and rebuilds \
             what is in its --dir, so give it a new or empty directory",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    std::fs::write(&marker, "skillbase bench directory\n").with_context(|| marker.display().to_string())
}

/// Builds (or finds) the bench export lake: `runs` simulated runs of the bundled designs.
fn bench_export_lake(a: &BenchExportArgs, rt: &tokio::runtime::Runtime) -> anyhow::Result<PathBuf> {
    let lake = a.dir.join("lake");
    let manifest = a.dir.join("manifest.json");
    let want =
        serde_json::json!({ "runs": a.runs, "software_version": env!("CARGO_PKG_VERSION"), "cameras": ["third_view"] });
    if reuse_bench_lake(&a.dir, &want)? {
        eprintln!("reusing the bench lake {}", lake.display());
        return Ok(lake);
    }
    let logs = a.dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    let files = simulate_bundled_runs(&logs, a.runs as usize)?;
    let l = lake.display().to_string();
    rt.block_on(ingest::ingest(&l, &files, &ingest::IngestOptions::default(), &|_| {}))?;
    std::fs::write(&manifest, serde_json::to_vec(&want)?)?;
    Ok(lake)
}

fn bench_export(a: BenchExportArgs) -> anyhow::Result<ExitCode> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -- bench export` for meaningful numbers");
    }
    bench_dir(&a.dir)?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let lake = bench_export_lake(&a, &rt)?.display().to_string();
    println!("{:<50} {:>9} {:>9} {:>12} {:>9}", "path", "frames", "seconds", "frames/s", "MB");
    let mut ours = vec![];
    for cameras in [vec![], vec!["third_view".to_string()]] {
        let out = a.dir.join(if cameras.is_empty() { "dataset" } else { "dataset-cameras" });
        let opts = datasets::lerobot::LerobotOptions { fps: a.fps, force: true, cameras, ..Default::default() };
        let (r, s) = time_export(&rt, &lake, &out, &opts, a.repeat)?;
        let what = if opts.cameras.is_empty() {
            "(a) skillbase export lerobot (median)"
        } else {
            "(a) … --cameras third_view (median)"
        };
        println!("{:<50} {:>9} {:>9.2} {:>12.0} {:>9.1}", what, r.frames, s, r.frames as f64 / s, r.bytes as f64 / 1e6);
        ours.push((out, r.frames as f64 / s));
    }
    println!(
        "(lake: {} runs, atomic episodes at {} fps; both arms: joints + wrench → state, targets → action; camera 128×128 PNG)",
        a.runs, a.fps
    );
    let probe = std::process::Command::new(&a.python).args(["-c", "import lerobot.datasets.lerobot_dataset"]).output();
    if !probe.is_ok_and(|o| o.status.success()) {
        println!(
            "(b) lerobot baseline skipped: {} cannot import lerobot (pip install lerobot==0.4.4; --python or SKILLBASE_LEROBOT_PYTHON)",
            a.python
        );
        return Ok(ExitCode::SUCCESS);
    }
    for (k, (src, fps_ours)) in ours.iter().enumerate() {
        let (frames, s) = lerobot_baseline(&a, src)?;
        let what =
            if k == 0 { "(b) lerobot create+add_frame+save_episode" } else { "(b) … with the camera's images" };
        println!("{:<50} {:>9} {:>9.2} {:>12.0}", what, frames, s, frames as f64 / s);
        println!("    skillbase / lerobot frames per second: {:.1}x (target >= 20x)", fps_ours / (frames as f64 / s));
    }
    Ok(ExitCode::SUCCESS)
}

/// Exports `repeat` times; the last report and the median seconds.
fn time_export(
    rt: &tokio::runtime::Runtime,
    lake: &str,
    out: &Path,
    opts: &datasets::lerobot::LerobotOptions,
    repeat: usize,
) -> anyhow::Result<(datasets::lerobot::LerobotReport, f64)> {
    let mut times = vec![];
    let mut report = None;
    for k in 0..repeat.max(1) {
        let bar = indicatif::ProgressBar::new_spinner().with_message(format!("export {}/{}", k + 1, repeat.max(1)));
        bar.enable_steady_tick(std::time::Duration::from_millis(120));
        let t = Instant::now();
        let r = rt.block_on(datasets::lerobot::export_lerobot(lake, out, opts, &|_, _| {}))?;
        times.push(t.elapsed().as_secs_f64());
        bar.finish_and_clear();
        report = Some(r);
    }
    Ok((report.expect("one export"), median(&mut times)))
}

/// Runs `bench/export_lerobot_baseline.py` on the frames of the export `src`: (frames, seconds).
fn lerobot_baseline(a: &BenchExportArgs, src: &Path) -> anyhow::Result<(u64, f64)> {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/export_lerobot_baseline.py");
    let py_out = a.dir.join("lerobot-baseline");
    let _ = std::fs::remove_dir_all(&py_out);
    eprintln!("running the lerobot baseline on up to {} frames of {}…", a.python_frames, src.display());
    let o = std::process::Command::new(&a.python)
        .arg(&script)
        .arg(src)
        .arg(&py_out)
        .arg(a.python_frames.to_string())
        .env("HF_HUB_OFFLINE", "1")
        .output()?;
    if !o.status.success() {
        anyhow::bail!("{}: {}", script.display(), String::from_utf8_lossy(&o.stderr));
    }
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)?;
    Ok((v["frames"].as_u64().unwrap_or(0), v["seconds"].as_f64().unwrap_or(f64::NAN)))
}
