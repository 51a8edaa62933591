//! Replays every committed corpus and regression input through its fuzz target's entry point,
//! on stable Rust, so `cargo test` checks what the fuzzers found without nightly.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator, remembering the largest single request: the fuzzers' bugs were claims
/// of gigabytes that a 64-bit machine grants without touching (no crash on stable, an abort
/// under a memory limit), so the replay checks the requests, not only for panics.
struct Largest;

/// The largest request since the last reset.
static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is passed through to `System` unchanged.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Largest = Largest;

/// The largest single allocation an input may cause (the fuzzers ran with a 1 GiB limit; real
/// inputs of these sizes stay far below this).
const MAX_ALLOCATION: usize = 64 << 20;

/// A target's entry point.
type Entry = fn(&[u8]);

/// Every target with its entry point.
const TARGETS: &[(&str, Entry)] = &[
    ("mcap_log", skillbase_fuzz::mcap_log),
    ("ros_schema", skillbase_fuzz::ros_schema),
    ("ros_message", skillbase_fuzz::ros_message),
    ("ros_bag", skillbase_fuzz::ros_bag),
    ("config", skillbase_fuzz::config),
    ("plan_json", skillbase_fuzz::plan_json),
    ("ingest_rows", skillbase_fuzz::ingest_rows),
    ("sql", skillbase_fuzz::sql),
];

#[test]
fn every_corpus_file_replays_through_its_target_without_a_panic_or_a_huge_allocation() {
    let mut failed = vec![];
    for (target, entry) in TARGETS {
        // A target's one-time setup (the SQL target's lake) is not an input's allocation.
        entry(b"");
        let files = skillbase_fuzz::committed_inputs(target);
        assert!(files.len() >= 3, "{target}: only {} corpus files; the corpus is missing", files.len());
        for p in files {
            let data = std::fs::read(&p).unwrap();
            LARGEST.store(0, Ordering::Relaxed);
            let panicked = catch_unwind(AssertUnwindSafe(|| entry(&data))).is_err();
            let largest = LARGEST.load(Ordering::Relaxed);
            if panicked || largest > MAX_ALLOCATION {
                failed.push(format!("{} (panicked: {panicked}, largest allocation: {largest} bytes)", p.display()));
            }
        }
    }
    assert!(failed.is_empty(), "inputs that panic or allocate too much: {failed:#?}");
}
