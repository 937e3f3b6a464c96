//! The integration tests of `fusion`, one binary (one link of the crate's dependencies); each
//! module is one former test file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod confirm;
mod covariance;
mod drift;
mod explore;
mod frame;
mod merge;
mod validate;
mod walls;
