//! The run pool: many simulated runs on a few threads, results in run order. `simulate` and the
//! loop's rounds both use it.
//!
//! ```
//! let squares = campaign::pool::run_indexed(5, 2, |k| k * k);
//! assert_eq!(squares, vec![0, 1, 4, 9, 16]);
//! ```

use crate::advisor::Advising;
use replay::{RunResult, RunSpec, SimError, WorldConfig};
use schema::design::Design;
use schema::graph::SkillGraph;
use schema::plan::Plan;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Mutex;

/// Runs `work(k)` for every k in `0..n` on up to `jobs` threads; returns the results by k.
pub fn run_indexed<T: Send>(n: u32, jobs: usize, work: impl Fn(u32) -> T + Sync) -> Vec<T> {
    let next = AtomicU32::new(0);
    let out: Mutex<Vec<(u32, T)>> = Mutex::new(Vec::with_capacity(n as usize));
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, n.max(1) as usize) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                if k >= n {
                    break;
                }
                let r = work(k);
                out.lock().unwrap_or_else(|p| p.into_inner()).push((k, r));
            });
        }
    });
    let mut v = out.into_inner().unwrap_or_else(|p| p.into_inner());
    v.sort_by_key(|x| x.0);
    v.into_iter().map(|x| x.1).collect()
}

/// Why one run of a pool failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Its log file could not be created or renamed into place.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// What every run of a pool shares: the plan, the design and skill graph it is for, the world.
#[derive(Clone, Copy)]
pub struct RunJob<'a> {
    /// The skill graph the plan's skills come from.
    pub graph: &'a SkillGraph,
    /// The design being built.
    pub design: &'a Design,
    /// The plan executed.
    pub plan: &'a Plan,
    /// The simulated cell.
    pub world: &'a WorldConfig,
    /// Who advises the executor.
    pub advising: Advising<'a>,
}

impl RunJob<'_> {
    /// Simulates one run into `path`: written as `path.partial`, synced, and renamed when
    /// complete, so neither a crash nor a power cut leaves a file that looks finished.
    pub fn write_log(&self, spec: &RunSpec, path: &Path) -> Result<RunResult, RunError> {
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        let io = |p: &Path| {
            let path = p.to_path_buf();
            move |source| RunError::Io { path, source }
        };
        let f = std::fs::File::create(&partial).map_err(io(&partial))?;
        let mut w = std::io::BufWriter::new(f);
        let r = self.simulate(&mut w, spec)?;
        // on the disk before it gets its name: after a power cut the name never holds a partial log
        let f = w.into_inner().map_err(|e| io(&partial)(e.into_error()))?;
        f.sync_data().map_err(io(&partial))?;
        schema::durable::publish(&partial, path).map_err(io(path))?;
        Ok(r)
    }

    /// Simulates one run without keeping its log (for the outcome and makespan only).
    pub fn outcome_only(&self, spec: &RunSpec) -> Result<RunResult, RunError> {
        Ok(self.simulate(std::io::Cursor::new(Vec::new()), spec)?)
    }

    fn simulate<W: std::io::Write + std::io::Seek>(&self, w: W, spec: &RunSpec) -> Result<RunResult, SimError> {
        let mut adv = self.advising.advisor(spec.seed);
        replay::simulate_with(w, self.graph, self.design, self.plan, self.world, spec, adv.as_mut())
    }
}
