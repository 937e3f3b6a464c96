//! Observation decoder and validation, then fusion of what is accepted
//! (`cartomatic_server::fuzz::observation`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| cartomatic_server::fuzz::observation(data));
