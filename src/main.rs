//! `skillbase`: the command-line interface. It parses arguments, wires the crates and prints;
//! the work itself lives in the library crates (see docs/architecture.md).

mod cmd;

use clap::Parser;
use std::process::ExitCode;

/// mimalloc: glibc's per-thread arenas fragment badly under ingest's decode threads and Parquet
/// writer (peak RSS ~1.7x higher in `skillbase bench ingest`).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    let cli = cmd::Cli::parse();
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
