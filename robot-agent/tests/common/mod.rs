//! Shared helpers of the integration tests: the real data sets beside the repository.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

/// `../shared/data/real` seen from the repository root.
pub fn real_data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real")
}

/// Loads a file of the real data set, panicking with its path on error.
pub fn load(rel: &str) -> robot_agent::PointCloud {
    let path = real_data().join(rel);
    robot_agent::io::read_cloud(&path).unwrap_or_else(|e| panic!("{e}"))
}
