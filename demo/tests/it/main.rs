//! The integration tests of `demo`, one binary (one link of the crate's dependencies); each
//! module is one former test file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod background;
mod explore;
mod loadgen;
mod secure;
mod timeline;
