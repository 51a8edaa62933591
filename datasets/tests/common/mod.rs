//! Shared fixtures of the datasets tests: simulated runs written as real MCAP files.

use std::path::{Path, PathBuf};

/// Simulates `runs` TPG runs of each bundled design in `designs` (seeds `seed0 + k`) with
/// signals at `signal_hz`, one MCAP file `DESIGN-K.mcap` per run in `dir`.
pub fn simulate_runs(dir: &Path, designs: &[&str], runs: u32, signal_hz: u32, seed0: u64) -> Vec<PathBuf> {
    testkit::Simulation::new(designs, runs).signal_hz(signal_hz).seed(seed0).files(dir)
}
