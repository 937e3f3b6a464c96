//! The integration tests of `server`, one binary (one link of the crate's dependencies); each
//! module is one former test file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod classes;
mod clock_skew;
mod common;
mod foxglove;
mod fusion_streams;
mod fuzz_regressions;
mod hardening;
mod hostile;
mod http;
mod log;
mod logging;
mod look;
mod recovery;
mod ros2;
mod server_zenoh;
mod standby;
