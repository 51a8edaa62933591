//! `skillbase`: the command-line interface. It parses arguments, wires the crates and prints;
//! the work itself lives in the library crates (see docs/architecture.md).

mod cmd;

use clap::Parser;
use std::process::ExitCode;

/// mimalloc: glibc's per-thread arenas fragment badly under ingest's decode threads and Parquet
/// writer (peak RSS ~1.7x higher in `skillbase bench ingest`).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc's `purge_delay` option (`mi_option_purge_delay` in mimalloc 3's `mimalloc.h`; the
/// Rust bindings name no constant for it).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Returns freed memory to the OS at once instead of after mimalloc's default 10 ms (100 ms for
/// arenas): ingest frees a Parquet write's buffers while the next decode allocates, and the delay
/// kept both resident (peak RSS of `bench ingest` ~580 → ~430 MiB). `MIMALLOC_PURGE_DELAY` in the
/// environment still wins.
fn tune_allocator() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: sets a plain integer option; mimalloc reads it on its next purge.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, 0) };
    }
}

fn main() -> ExitCode {
    tune_allocator();
    let cli = cmd::Cli::parse();
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
