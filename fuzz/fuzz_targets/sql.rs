//! libFuzzer target: [`skillbase_fuzz::sql`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skillbase_fuzz::sql(data));

/// AddressSanitizer's defaults for this target: a 16 MiB quarantine of freed memory (instead of
/// 256) and 8-frame allocation stacks (instead of 30). With the defaults, the one-time lake and
/// DataFusion's planning of the corpus peaked at 1.26 GB, over `-rss_limit_mb=1024`; with these
/// at 0.8 GB. `ASAN_OPTIONS` still wins.
#[no_mangle]
pub extern "C" fn __asan_default_options() -> *const std::ffi::c_char {
    c"quarantine_size_mb=16:malloc_context_size=8".as_ptr()
}
