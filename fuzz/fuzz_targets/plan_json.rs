//! libFuzzer target: [`skillbase_fuzz::plan_json`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skillbase_fuzz::plan_json(data));
