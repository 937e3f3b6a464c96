//! The PCD reader (`robot_agent::io::parse_pcd`): ascii, binary and binary_compressed (LZF).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| robot_agent::io::fuzz_cloud(data, "fuzz.pcd"));
