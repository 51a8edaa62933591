//! libFuzzer target: [`skillbase_fuzz::sql`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skillbase_fuzz::sql(data));
