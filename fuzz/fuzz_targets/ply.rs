//! The PLY reader (`robot_agent::io::parse_ply`): ascii and binary, both byte orders.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| robot_agent::io::fuzz_cloud(data, "fuzz.ply"));
