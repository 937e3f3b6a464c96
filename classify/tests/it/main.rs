//! The integration tests of `classify`, one binary (one link of the crate's dependencies); each
//! module is one former test file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod classomatic;
mod models;
mod sim;
mod svm;
mod tabular;
