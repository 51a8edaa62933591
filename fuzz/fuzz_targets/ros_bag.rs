//! libFuzzer target: [`skillbase_fuzz::ros_bag`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skillbase_fuzz::ros_bag(data));
