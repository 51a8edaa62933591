//! libFuzzer target: [`skillbase_fuzz::config`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skillbase_fuzz::config(data));
