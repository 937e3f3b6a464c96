//! The PCD reader (`cartomatic_perception::io::parse_pcd`): ascii, binary and binary_compressed (LZF).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| cartomatic_perception::io::fuzz_cloud(data, "fuzz.pcd"));
