//! libFuzzer target: [`skillbase_fuzz::ingest_rows`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skillbase_fuzz::ingest_rows(data));
