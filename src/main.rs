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
/// to zeroing pages), and freed memory returned to the OS after 50 ms instead of mimalloc's
/// default 1 s, during which a flushed Parquet write's buffers stay resident next to the next
/// batch. Measured on `skillbase bench ingest`'s log set (peak RSS, wall time), with the tables
/// written concurrently: 200 ms 480–510 MiB 14.4–15.3 s, 100 ms 426–518 MiB 15.4–15.7 s (over
/// the 512 MiB budget once), 50 ms 421–457 MiB 15.5–16.2 s; before that 10 ms gave 390 MiB but
/// 17.2 s, re-faulting pages with 25% of the CPU time in the kernel. `MIMALLOC_PURGE_DELAY` in
/// the environment still wins.
fn tune_memory() {
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_THP_DISABLE) takes integer arguments and only sets a process flag.
    unsafe {
        libc::prctl(libc::PR_SET_THP_DISABLE, 1, 0, 0, 0);
    }
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: sets a plain integer option; mimalloc reads it on its next purge.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, 50) };
    }
}

fn main() -> ExitCode {
    tune_memory();
    let cli = cmd::Cli::parse();
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
