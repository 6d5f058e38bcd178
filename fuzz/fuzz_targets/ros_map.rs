#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fusion_nav_fuzz::ros_map(data));
