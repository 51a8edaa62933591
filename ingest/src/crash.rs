//! Deterministic crash points, for the fault-injection tests.
//!
//! `SKILLBASE_CRASH_AT=STEP:TABLE[#N]` aborts the process the N-th time (default: the first) a
//! table append reaches STEP:
//!
//! - `written:TABLE`: the append's Parquet files are in the table directory, the first of them
//!   cut to half its bytes (as a crash in the middle of writing it leaves it), its commit not made;
//! - `committed:TABLE`: just after the append's Delta commit. `committed:files` is a batch's
//!   commit point.
//!
//! The variable is read once per process; unset, a crash point costs one comparison.

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::OnceLock;

/// The environment variable that arms a crash point.
pub const CRASH_AT_VAR: &str = "SKILLBASE_CRASH_AT";

/// Where in a table append the process can be stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Step {
    /// Data files written, no commit.
    Written,
    /// Commit made.
    Committed,
}

impl Step {
    /// The word `SKILLBASE_CRASH_AT` names this step by.
    fn word(self) -> &'static str {
        match self {
            Step::Written => "written",
            Step::Committed => "committed",
        }
    }
}

/// The armed point (`STEP:TABLE`) and at which pass it fires.
fn armed() -> Option<&'static (String, u32)> {
    static ARMED: OnceLock<Option<(String, u32)>> = OnceLock::new();
    ARMED
        .get_or_init(|| {
            let spec = std::env::var(CRASH_AT_VAR).ok()?;
            match spec.split_once('#') {
                Some((point, n)) => Some((point.to_string(), n.parse().ok()?)),
                None => Some((spec, 1)),
            }
        })
        .as_ref()
}

/// Whether the process is to stop at `step` of an append to `table`, this time.
pub(crate) fn fires(step: Step, table: &str) -> bool {
    static PASSES: AtomicU32 = AtomicU32::new(0);
    let Some((point, n)) = armed() else { return false };
    let matches = point.split_once(':').is_some_and(|(s, t)| s == step.word() && t == table);
    matches && PASSES.fetch_add(1, Ordering::SeqCst) + 1 == *n
}

/// Stops the process as a crash does: no unwinding, no destructors, no flushing.
pub(crate) fn abort(step: Step, table: &str) -> ! {
    eprintln!("skillbase: {CRASH_AT_VAR} reached ({}:{table}): aborting", step.word());
    std::process::abort()
}

/// Cuts `file` to half its length (a torn write), ignoring errors (the crash comes next anyway).
pub(crate) fn tear(file: &std::path::Path) {
    if let Ok(f) = std::fs::OpenOptions::new().write(true).open(file) {
        if let Ok(m) = f.metadata() {
            let _ = f.set_len(m.len() / 2);
        }
    }
}
