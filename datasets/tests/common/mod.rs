//! Shared fixtures of the datasets tests: simulated runs written as real MCAP files.

use schema::format::{bundled_design, bundled_graph};
use std::path::{Path, PathBuf};

/// Simulates `runs` TPG runs of each bundled design in `designs` (seeds `seed0 + k`) with
/// signals at `signal_hz`, one MCAP file `DESIGN-K.mcap` per run in `dir`.
pub fn simulate_runs(dir: &Path, designs: &[&str], runs: u32, signal_hz: u32, seed0: u64) -> Vec<PathBuf> {
    let (graph, cell) = bundled_graph();
    let mut world = replay::WorldConfig::default_world();
    world.signal_rate_hz = signal_hz;
    let mut files = vec![];
    for name in designs {
        let d = bundled_design(name, &cell.library).unwrap();
        let (plan, _) =
            planner::plan(&graph, &cell, &d, &planner::StaticCostModel::default(), &planner::PlannerOptions::default())
                .unwrap();
        for k in 0..runs {
            let p = dir.join(format!("{name}-{k}.mcap"));
            let f = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
            let spec = replay::RunSpec { seed: seed0 + u64::from(k), run_index: k, mode: replay::Mode::Tpg };
            replay::simulate(f, &graph, &d, &plan, &world, &spec).unwrap();
            files.push(p);
        }
    }
    files
}
