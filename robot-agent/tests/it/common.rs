//! Shared helpers of the integration tests: the real data sets beside the repository.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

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

/// A split-and-merge model trained on the checked-in simulated database.
pub fn sim_model() -> cartomatic_classify::model::Model {
    use cartomatic_classify::model::{ClassifierSpec, Model};
    use cartomatic_classify::{Dataset, FeatureSets};
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/sim-db");
    let train = Dataset::load_csv(&dir.join("train.csv")).unwrap();
    let spec = ClassifierSpec::parse("rbf-split-merge", &[]).unwrap();
    Model::train(
        &train,
        &spec,
        &FeatureSets::default_for(train.dim),
        0,
        0,
        |_, _| {},
    )
    .unwrap()
}

/// A free TCP endpoint on loopback, as a Zenoh locator.
pub fn loopback_endpoint() -> String {
    cartomatic_zenoh::loopback::endpoint().unwrap()
}

/// Waits until `session` has a peer (messages put before that are lost).
pub fn wait_connected(session: &zenoh::Session) {
    assert!(
        cartomatic_zenoh::loopback::wait_connected(session, std::time::Duration::from_secs(15)),
        "sessions did not connect"
    );
}

/// A listening session and a session connected to it, both on loopback.
pub fn connected_pair() -> (zenoh::Session, zenoh::Session) {
    cartomatic_zenoh::loopback::connected_pair().unwrap()
}

/// The tests' Python venv (`tests/python/setup-venv.sh`; `CARTOMATIC_PY` overrides it).
pub fn python() -> PathBuf {
    let p = std::env::var_os("CARTOMATIC_PY")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../.venv-ci/bin/python"
            ))
        });
    assert!(
        p.exists(),
        "no Python venv at {}: run tests/python/setup-venv.sh",
        p.display()
    );
    p
}

/// A script of `tests/python`.
pub fn script(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/python")).join(name)
}

/// Runs `tests/python/ros_peer.py` with `args` (ROS 2's own code, Fast DDS's rmw as the wheels
/// hold); its stdout, after it succeeded.
pub fn ros_peer(args: &[&std::ffi::OsStr]) -> Vec<u8> {
    let out = std::process::Command::new(python())
        .arg(script("ros_peer.py"))
        .args(args)
        .env_remove("RMW_IMPLEMENTATION")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ros_peer.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}
