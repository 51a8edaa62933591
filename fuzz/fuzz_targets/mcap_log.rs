//! libFuzzer target: [`skillbase_fuzz::mcap_log`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skillbase_fuzz::mcap_log(data));
