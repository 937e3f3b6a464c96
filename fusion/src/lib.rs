//! Cartomatic's fusion core, pure (no network, no async, no I/O): what the server does with
//! each observation, in order.
//!
//! 1. [`validate`]: the checks of an observation or status payload (JSON, ranges, key, class
//!    names of the configured list).
//! 2. [`dedup`]: repeats dropped by `(robot_id, session, frame_seq, object_index)`.
//! 3. [`fusion`]: the candidate set turned into a likelihood over the classes with the model's
//!    calibration table, and the posterior of each object (thesis ch. 5, the CARTOMATIC
//!    fusion).
//! 4. [`associate`]: which object an observation belongs to, by map position and class
//!    affinity (Mahalanobis gating, information-form position).
//! 5. [`world`]: the objects and robots, deterministic in the order of its calls, so that a
//!    log replay rebuilds the same state; [`floorplan`] masks observations on walls, and
//!    [`wallgrid`] on the walls of the mapping team's live occupancy map;
//!    [`records`] are the server's own log records (rejections, admin actions).
//!
//! The server's runtime (`cartomatic-server`) feeds it from Zenoh and serves it over HTTP.

pub mod associate;
pub mod classes;
pub mod coverage;
pub mod dedup;
pub mod drift;
pub mod floorplan;
pub mod fusion;
pub mod look;
pub mod records;
pub mod validate;
pub mod wallgrid;
pub mod world;

/// A configuration value out of range, named by its `server.toml` key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: {expected}")]
pub struct ConfigError {
    /// The key, `table.name` (`fusion.resolve_confidence`).
    pub key: String,
    /// The value given.
    pub value: String,
    /// What it must be.
    pub expected: String,
}

impl ConfigError {
    /// `key = value`: `expected`.
    pub fn new(
        key: impl Into<String>,
        value: impl std::fmt::Display,
        expected: impl Into<String>,
    ) -> Self {
        Self {
            key: key.into(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}
