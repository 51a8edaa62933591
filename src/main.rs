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

/// Keeps peak memory down: transparent huge pages off for this process (mimalloc is also built
/// with `no_thp`; with them memory was faulted in 2 MiB at a time and ~15% of ingest's time went
/// to zeroing pages), and freed memory returned to the OS soon (mimalloc's default keeps it 1 s):
/// at once for ingest, whose Parquet writers free and take large buffers all the time (the
/// difference between 300 and 230 MiB peak RSS), after 50 ms for the rest, whose queries reuse
/// what they free. `MIMALLOC_PURGE_DELAY` in the environment still wins (`bench/NOTES.md` has
/// the measurements).
fn tune_memory(command: &cmd::Command) {
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_THP_DISABLE) takes integer arguments and only sets a process flag.
    unsafe {
        libc::prctl(libc::PR_SET_THP_DISABLE, 1, 0, 0, 0);
    }
    let ingest = matches!(command, cmd::Command::Ingest(_) | cmd::Command::Bench(cmd::bench::BenchCommand::Ingest(_)));
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: sets a plain integer option; mimalloc reads it on its next purge.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, if ingest { 0 } else { 50 }) };
    }
}

fn main() -> ExitCode {
    let cli = cmd::Cli::parse();
    tune_memory(&cli.command);
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
