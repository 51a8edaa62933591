//! libFuzzer target: [`skillbase_fuzz::ros_message`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skillbase_fuzz::ros_message(data));
