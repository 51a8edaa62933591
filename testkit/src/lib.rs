//! # testkit
//!
//! The fixture most tests need: plan a bundled design, simulate runs of it into real MCAP files,
//! ingest them into a real lake. Only tests depend on this crate.
//!
//! ```no_run
//! let dir = std::path::Path::new("/tmp/runs");
//! let runs = testkit::Simulation::new(&["hanger"], 4).write(dir);
//! let files: Vec<_> = runs.iter().map(|r| r.path.clone()).collect();
//! testkit::ingest_all("/tmp/lake", &files);
//! ```

#![allow(clippy::unwrap_used, clippy::missing_panics_doc)]

use planner::{PlannerOptions, StaticCostModel};
use replay::{Mode, RunResult, RunSpec, WorldConfig};
use std::path::{Path, PathBuf};

/// A multi-threaded tokio runtime for the async library calls of a test.
pub fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap()
}

/// The log file name of run `k` (seed `seed`) of `design`.
pub type Naming = fn(design: &str, k: u32, seed: u64) -> String;

/// Simulated runs to write: which designs, how many, how planned and in which world.
#[derive(Clone)]
pub struct Simulation {
    /// Bundled designs, each simulated `runs` times.
    pub designs: Vec<String>,
    /// Runs per design.
    pub runs: u32,
    /// Seed of run 0 (run k has seed `seed0 + k`).
    pub seed0: u64,
    /// Run k has run index `k % index_cycle` (wear and drift accumulate over run indices).
    pub index_cycle: u32,
    /// The simulated cell.
    pub world: WorldConfig,
    /// Planner options (the static cost model plans).
    pub planner: PlannerOptions,
    /// Executor mode.
    pub mode: Mode,
    /// File names.
    pub naming: Naming,
}

impl Simulation {
    /// `runs` TPG runs of each design in the bundled world, seeds from 1, files `DESIGN-K.mcap`.
    pub fn new(designs: &[&str], runs: u32) -> Simulation {
        Simulation {
            designs: designs.iter().map(|d| d.to_string()).collect(),
            runs,
            seed0: 1,
            index_cycle: u32::MAX,
            world: WorldConfig::default_world(),
            planner: PlannerOptions::default(),
            mode: Mode::Tpg,
            naming: |design, k, _| format!("{design}-{k}.mcap"),
        }
    }

    /// Seeds from `seed0`.
    pub fn seed(mut self, seed0: u64) -> Simulation {
        self.seed0 = seed0;
        self
    }

    /// In `world`.
    pub fn world(mut self, world: WorldConfig) -> Simulation {
        self.world = world;
        self
    }

    /// Signals at `hz`.
    pub fn signal_hz(mut self, hz: u32) -> Simulation {
        self.world.signal_rate_hz = hz;
        self
    }

    /// Run indices cycle every `n` runs.
    pub fn index_cycle(mut self, n: u32) -> Simulation {
        self.index_cycle = n;
        self
    }

    /// Planned with `opts`.
    pub fn planner(mut self, opts: PlannerOptions) -> Simulation {
        self.planner = opts;
        self
    }

    /// Files named by `naming`.
    pub fn naming(mut self, naming: Naming) -> Simulation {
        self.naming = naming;
        self
    }

    /// Plans each design and writes its runs into `dir`, design by design.
    pub fn write(&self, dir: &Path) -> Vec<SimulatedRun> {
        let (graph, cell) = schema::format::bundled_graph();
        let mut out = vec![];
        for name in &self.designs {
            let d = schema::format::bundled_design(name, &cell.library).unwrap();
            let (plan, _) = planner::plan(&graph, &cell, &d, &StaticCostModel::default(), &self.planner).unwrap();
            for k in 0..self.runs {
                let seed = self.seed0 + u64::from(k);
                let path = dir.join((self.naming)(name, k, seed));
                let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
                let spec = RunSpec { seed, run_index: k % self.index_cycle, mode: self.mode };
                let result = replay::simulate(f, &graph, &d, &plan, &self.world, &spec).unwrap();
                out.push(SimulatedRun { path, result });
            }
        }
        out
    }

    /// [`Simulation::write`], the paths only.
    pub fn files(&self, dir: &Path) -> Vec<PathBuf> {
        self.write(dir).into_iter().map(|r| r.path).collect()
    }
}

/// One written run: its log file and what happened.
pub struct SimulatedRun {
    /// The MCAP file.
    pub path: PathBuf,
    /// The simulator's account of the run.
    pub result: RunResult,
}

/// Ingests `files` into the lake at `lake` and checks that every file went in whole.
pub fn ingest_all(lake: &str, files: &[PathBuf]) -> Vec<ingest::FileReport> {
    let reports = rt().block_on(ingest::ingest(lake, files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    for r in &reports {
        assert!(matches!(r.status, ingest::FileStatus::Ingested), "{}: {:?}", r.path, r.status);
    }
    reports
}

/// The Python named by environment variable `var` (default `python3`) when it imports `modules`
/// (`"rosbags, mcap"`); otherwise None with a notice, or a panic when SKILLBASE_REQUIRE_PYTHON is
/// set (CI sets it, so a missing package fails instead of skipping).
pub fn python(var: &str, modules: &str) -> Option<String> {
    let python = std::env::var(var).unwrap_or_else(|_| "python3".into());
    let probe = std::process::Command::new(&python).args(["-c", &format!("import {modules}")]).output();
    if probe.as_ref().is_ok_and(|o| o.status.success()) {
        return Some(python);
    }
    assert!(
        std::env::var("SKILLBASE_REQUIRE_PYTHON").is_err(),
        "SKILLBASE_REQUIRE_PYTHON is set but {python} ({var}) lacks {modules}"
    );
    eprintln!("NOTICE: {python} ({var}) lacks {modules}; test skipped");
    None
}
