//! `skillbase replay RUN.mcap…`: the determinism check.

use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Simulated run logs to re-execute and compare.
    #[arg(value_name = "RUN.mcap", required = true)]
    pub files: Vec<PathBuf>,
    /// Instead of re-executing, rebuild the world state after each invocation from the log alone
    /// and report any logged pre-condition that disagrees with it.
    #[arg(long)]
    pub reconstruct: bool,
}

/// Re-executes each run from its attached plan, design, skill graph, world and seed, and compares
/// the new log with the old one; exit code 1 on any difference.
pub fn run(a: ReplayArgs) -> anyhow::Result<ExitCode> {
    let mut bad = false;
    for f in &a.files {
        if a.reconstruct {
            match replay::verify::reconstruct(f) {
                Ok(r) if r.disagreements.is_empty() => println!(
                    "ok    {}: {} invocations, {} pre-conditions agree with the state rebuilt from the log",
                    f.display(),
                    r.invocations,
                    r.checked
                ),
                Ok(r) => {
                    bad = true;
                    println!(
                        "FAIL  {}: {} of {} pre-conditions disagree with the rebuilt state",
                        f.display(),
                        r.disagreements.len(),
                        r.checked
                    );
                    for (id, c, logged, rebuilt) in r.disagreements.iter().take(10) {
                        println!("      invocation {id}: {c} logged {logged}, rebuilt {rebuilt}");
                    }
                }
                Err(e) => {
                    bad = true;
                    println!("FAIL  {e}");
                }
            }
            continue;
        }
        match replay::verify::verify(f) {
            Ok(r) => match &r.first_difference {
                None => println!(
                    "ok    {}: run {} re-executed: {} messages match{}",
                    f.display(),
                    r.run_id,
                    r.messages,
                    if r.byte_identical { " (byte-identical)" } else { " (within float tolerance)" }
                ),
                Some((i, topic, what)) => {
                    bad = true;
                    println!("FAIL  {}: run {} diverges at message {i} ({topic}): {what}", f.display(), r.run_id);
                }
            },
            Err(e) => {
                bad = true;
                println!("FAIL  {e}");
            }
        }
    }
    Ok(if bad { ExitCode::from(1) } else { ExitCode::SUCCESS })
}
