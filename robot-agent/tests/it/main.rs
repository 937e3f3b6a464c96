//! The integration tests of `robot-agent`, one binary (one link of the crate's dependencies); each
//! module is one former test file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod cli;
mod cli_classify;
mod common;
mod inputs;
mod publish;
mod python;
mod recovery;
mod relocalise;
mod ros2;
mod rosbag;
