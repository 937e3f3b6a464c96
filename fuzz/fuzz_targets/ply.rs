//! The PLY reader (`cartomatic_perception::io::parse_ply`): ascii and binary, both byte orders.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| cartomatic_perception::io::fuzz_cloud(data, "fuzz.ply"));
