//! The integration tests of `tests`, one binary (one link of the crate's dependencies); each
//! module is one former test file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod browser;
mod deploy;
mod e2e;
mod faults;
mod layout;
