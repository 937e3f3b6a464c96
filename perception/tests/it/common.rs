//! The real data sets beside the repository.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/data/real` seen from the repository root.
pub fn real_data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real")
}

/// Loads a file of the real data set, panicking with its path on error.
pub fn load(rel: &str) -> cartomatic_perception::PointCloud {
    let path = real_data().join(rel);
    cartomatic_perception::io::read_cloud(&path).unwrap_or_else(|e| panic!("{e}"))
}
