//! The integration tests of `perception`, one binary (one link of the crate's dependencies); each
//! module is one former test file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
mod features_props;
mod floor_scenes;
mod fuzz_regressions;
mod io_malformed;
mod io_real;
mod segmentation_mosd;
