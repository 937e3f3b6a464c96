//! Validation of everything that arrives from the network, before anything else sees it
//! (issue #6, ingest). Pure: bytes and a key in, a checked [`Observation`] or a [`Rejection`]
//! with a metric-label reason out. Nothing here panics on any input.

use crate::classes::ClassList;
use cartomatic_proto::classes::MAX_CLASSES;
use cartomatic_proto::{Observation, RobotStatus, keys};
use serde::Deserialize;
use std::sync::Arc;

/// Bounds an observation must respect. Part of the server's TOML configuration (`[arena]`
/// gives the bounds, `[ingest]` the rest).
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Arena lower corner in `map` (m).
    pub arena_min: [f64; 3],
    /// Arena upper corner in `map` (m).
    pub arena_max: [f64; 3],
    /// Positions may fall this far outside the arena (localisation and segmentation noise).
    pub margin_m: f64,
    /// Largest payload accepted (bytes).
    pub max_payload_bytes: usize,
    /// Largest object extent accepted (m).
    pub max_size_m: f64,
    /// Largest position variance accepted (m²).
    pub max_variance_m2: f64,
    /// Fewest / most points an object may have.
    pub point_count: (u64, u64),
    /// Largest `object_index` (objects per frame).
    pub max_object_index: u32,
    /// Most candidates in a set.
    pub max_candidates: usize,
    /// Longest feature vector.
    pub max_features: usize,
    /// Longest classifier name / model id (bytes).
    pub max_name_len: usize,
    /// The classes a candidate may name (the server's class list).
    pub classes: Arc<ClassList>,
    /// How far a stamp may be ahead of the server's clock (ns): robots' clocks may be hours
    /// apart, but a stamp days ahead (or `u64::MAX`) is a bug that would freeze the robot's
    /// pose and its run's stamps ([`check_stamp`]). `[limits].max_stamp_ahead_s`.
    pub max_stamp_ahead_ns: u64,
}

/// The default of [`Limits::max_stamp_ahead_ns`]: a day, twice the largest skew a robot's
/// unset clock showed in the clock-skew tests.
pub const DEFAULT_MAX_STAMP_AHEAD_NS: u64 = 86_400 * 1_000_000_000;

/// The largest `frame_seq` accepted: 2⁴⁰, 366 years of frames at 100 Hz. Further jumps within a
/// run are bounded by [`crate::dedup::MAX_FRAME_RATE_HZ`].
pub const MAX_FRAME_SEQ: u64 = 1 << 40;

impl Default for Limits {
    fn default() -> Self {
        Self {
            arena_min: ArenaBounds::default().min,
            arena_max: ArenaBounds::default().max,
            margin_m: 1.0,
            max_payload_bytes: 64 * 1024,
            max_size_m: 5.0,
            max_variance_m2: 25.0,
            point_count: (1, 640 * 480),
            max_object_index: crate::dedup::MAX_OBJECT_INDEX,
            max_candidates: 64,
            max_features: 64,
            max_name_len: 128,
            classes: crate::classes::thesis(),
            max_stamp_ahead_ns: DEFAULT_MAX_STAMP_AHEAD_NS,
        }
    }
}

/// The `[arena]` table: the floor area robots explore, in `map`.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArenaBounds {
    /// Lower corner (m).
    pub min: [f64; 3],
    /// Upper corner (m).
    pub max: [f64; 3],
    /// Tolerance outside the bounds (m).
    pub margin_m: f64,
    /// A JSON file whose `walls` the map page draws (see [`crate::floorplan`]); the
    /// simulator's ground truth (`cartomatic-demo --truth-out`) is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floorplan_file: Option<std::path::PathBuf>,
}

impl Default for ArenaBounds {
    /// A 40 m × 40 m area around the origin, floor to 3 m: wider than any CAROTTE arena, so
    /// that a fresh install accepts every real robot; the competition config narrows it.
    fn default() -> Self {
        Self {
            min: [-20.0, -20.0, -0.5],
            max: [20.0, 20.0, 3.0],
            margin_m: 1.0,
            floorplan_file: None,
        }
    }
}

/// Why a message was refused. The label ([`Reason::label`]) is the metric label and the
/// `/rejected` record's `reason`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Reason {
    /// Payload over the size limit.
    PayloadTooLarge,
    /// Not UTF-8 JSON of the expected shape (includes NaN/Infinity literals, which JSON
    /// does not have, numbers out of range, nesting deeper than serde_json's limit).
    InvalidJson,
    /// The key is not `cartomatic/v1/robots/{robot_id}/...` with a valid robot id.
    BadKey,
    /// The payload's `robot_id` differs from the key's.
    RobotIdMismatch,
    /// A number is NaN or infinite.
    NonFinite,
    /// A candidate class is not one of the known classes.
    UnknownClass,
    /// Candidates unsorted, duplicated, empty, or with no member.
    BadCandidates,
    /// Position outside the arena bounds plus margin.
    OutOfBounds,
    /// Size negative or larger than the limit.
    SizeOutOfRange,
    /// A count (`point_count`, `object_index`, features, candidates, name lengths) out of range.
    CountOutOfRange,
    /// Covariance not symmetric positive semi-definite or too large.
    BadCovariance,
    /// Already seen: same `(robot_id, session, frame_seq, object_index)`.
    Duplicate,
    /// Older than the duplicate-detection window of its robot.
    Stale,
    /// On a wall of the floor plan: a piece of the building, not an object
    /// (`[association].wall_margin_m`, see [`crate::world::World::set_walls`]).
    OnWall,
    /// A stamp further ahead of the server's clock than [`Limits::max_stamp_ahead_ns`].
    StampAhead,
    /// A frame number no camera reaches: over [`MAX_FRAME_SEQ`], or further ahead of its run
    /// than [`crate::dedup::MAX_FRAME_RATE_HZ`] allows.
    FrameJump,
    /// Would start a track past `[association].max_tracks` or `max_tracks_per_robot`.
    TrackCap,
    /// Its robot was over its share (`[ingest].robot_rate`): dropped before decoding.
    RateLimited,
    /// The server's queue was full (`[ingest].queue_bytes`): dropped before decoding.
    Overloaded,
}

impl Reason {
    /// Every reason, for metrics pre-registration.
    pub const ALL: [Reason; 19] = [
        Reason::PayloadTooLarge,
        Reason::InvalidJson,
        Reason::BadKey,
        Reason::RobotIdMismatch,
        Reason::NonFinite,
        Reason::UnknownClass,
        Reason::BadCandidates,
        Reason::OutOfBounds,
        Reason::SizeOutOfRange,
        Reason::CountOutOfRange,
        Reason::BadCovariance,
        Reason::Duplicate,
        Reason::Stale,
        Reason::OnWall,
        Reason::StampAhead,
        Reason::FrameJump,
        Reason::TrackCap,
        Reason::RateLimited,
        Reason::Overloaded,
    ];

    /// The snake_case label.
    pub fn label(self) -> &'static str {
        match self {
            Reason::PayloadTooLarge => "payload_too_large",
            Reason::InvalidJson => "invalid_json",
            Reason::BadKey => "bad_key",
            Reason::RobotIdMismatch => "robot_id_mismatch",
            Reason::NonFinite => "non_finite",
            Reason::UnknownClass => "unknown_class",
            Reason::BadCandidates => "bad_candidates",
            Reason::OutOfBounds => "out_of_bounds",
            Reason::SizeOutOfRange => "size_out_of_range",
            Reason::CountOutOfRange => "count_out_of_range",
            Reason::BadCovariance => "bad_covariance",
            Reason::Duplicate => "duplicate",
            Reason::Stale => "stale",
            Reason::OnWall => "on_wall",
            Reason::StampAhead => "stamp_ahead",
            Reason::FrameJump => "frame_jump",
            Reason::TrackCap => "track_cap",
            Reason::RateLimited => "rate_limited",
            Reason::Overloaded => "overloaded",
        }
    }
}

/// A refused message: the reason and a human-readable detail.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {detail}", reason.label())]
pub struct Rejection {
    /// Why.
    pub reason: Reason,
    /// What exactly.
    pub detail: String,
}

fn reject(reason: Reason, detail: impl Into<String>) -> Rejection {
    Rejection {
        reason,
        detail: detail.into(),
    }
}

/// The robot id in `key`, checked.
pub fn robot_of_key(key: &str) -> Result<&str, Rejection> {
    // `robot_of` checks the id too.
    keys::robot_of(key).ok_or_else(|| reject(Reason::BadKey, format!("key {key}")))
}

fn decode<'a, T: Deserialize<'a>>(payload: &'a [u8], limits: &Limits) -> Result<T, Rejection> {
    if payload.len() > limits.max_payload_bytes {
        return Err(reject(
            Reason::PayloadTooLarge,
            format!(
                "{} bytes, limit {}",
                payload.len(),
                limits.max_payload_bytes
            ),
        ));
    }
    serde_json::from_slice(payload).map_err(|e| reject(Reason::InvalidJson, e.to_string()))
}

fn finite(name: &str, values: &[f64]) -> Result<(), Rejection> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(reject(Reason::NonFinite, format!("{name}[{i}]"))),
        None => Ok(()),
    }
}

/// Decodes and checks an observation received on `key`.
pub fn observation(key: &str, payload: &[u8], limits: &Limits) -> Result<Observation, Rejection> {
    let key_robot = robot_of_key(key)?;
    // The fast path for what agents write; serde_json (`decode`, which also refuses an
    // oversized payload) for the rest: the same value, or the error. See `cartomatic_proto::wire`.
    let fast = (payload.len() <= limits.max_payload_bytes)
        .then(|| cartomatic_proto::wire::observation(payload))
        .flatten();
    let obs: Observation = match fast {
        Some(obs) => obs,
        None => decode(payload, limits)?,
    };
    check_observation(&obs, Some(key_robot), limits)?;
    Ok(obs)
}

/// Checks a decoded observation; `key_robot` is the robot id of the key it came on, if any.
pub fn check_observation(
    obs: &Observation,
    key_robot: Option<&str>,
    limits: &Limits,
) -> Result<(), Rejection> {
    keys::check_robot_id(&obs.robot_id).map_err(|e| reject(Reason::BadKey, e.to_string()))?;
    if let Some(k) = key_robot
        && k != obs.robot_id
    {
        return Err(reject(
            Reason::RobotIdMismatch,
            format!("key says {k}, payload says {}", obs.robot_id),
        ));
    }
    finite("robot_pose.position", &obs.robot_pose.position)?;
    finite("robot_pose.orientation", &obs.robot_pose.orientation)?;
    finite("position", &obs.position)?;
    // Static names: this runs for every observation, and `format!` would allocate each time.
    const COV_ROWS: [&str; 3] = [
        "position_covariance[0]",
        "position_covariance[1]",
        "position_covariance[2]",
    ];
    for (name, row) in COV_ROWS.iter().zip(&obs.position_covariance) {
        finite(name, row)?;
    }
    finite("size", &obs.size)?;
    finite("features", &obs.features)?;
    for (i, c) in obs.candidates.iter().enumerate() {
        if !c.score.is_finite() {
            return Err(reject(Reason::NonFinite, format!("candidates[{i}].score")));
        }
    }
    // Counts and lengths.
    if obs.frame_seq > MAX_FRAME_SEQ {
        return Err(reject(
            Reason::FrameJump,
            format!("frame_seq {} > {MAX_FRAME_SEQ}", obs.frame_seq),
        ));
    }
    let (lo, hi) = limits.point_count;
    if obs.point_count < lo || obs.point_count > hi {
        return Err(reject(
            Reason::CountOutOfRange,
            format!("point_count {} not in [{lo}, {hi}]", obs.point_count),
        ));
    }
    if obs.object_index > limits.max_object_index {
        return Err(reject(
            Reason::CountOutOfRange,
            format!(
                "object_index {} > {}",
                obs.object_index, limits.max_object_index
            ),
        ));
    }
    if obs.features.len() > limits.max_features {
        return Err(reject(
            Reason::CountOutOfRange,
            format!("{} features > {}", obs.features.len(), limits.max_features),
        ));
    }
    if obs.candidates.len() > limits.max_candidates {
        return Err(reject(
            Reason::CountOutOfRange,
            format!(
                "{} candidates > {}",
                obs.candidates.len(),
                limits.max_candidates
            ),
        ));
    }
    if obs.classifier.len() > limits.max_name_len || obs.model_id.len() > limits.max_name_len {
        return Err(reject(
            Reason::CountOutOfRange,
            "classifier or model_id too long",
        ));
    }
    // Geometry.
    for axis in 0..3 {
        let p = obs.position[axis];
        if p < limits.arena_min[axis] - limits.margin_m
            || p > limits.arena_max[axis] + limits.margin_m
        {
            return Err(reject(
                Reason::OutOfBounds,
                format!(
                    "position {:?} outside [{:?}, {:?}] ± {} m",
                    obs.position, limits.arena_min, limits.arena_max, limits.margin_m
                ),
            ));
        }
    }
    if obs
        .size
        .iter()
        .any(|&s| !(0.0..=limits.max_size_m).contains(&s))
    {
        return Err(reject(
            Reason::SizeOutOfRange,
            format!("size {:?} not in [0, {}] m", obs.size, limits.max_size_m),
        ));
    }
    check_covariance(&obs.position_covariance, limits.max_variance_m2)?;
    // Candidates: known classes, each once, sorted by score descending, at least one member.
    let mut seen = [false; MAX_CLASSES];
    for (i, c) in obs.candidates.iter().enumerate() {
        let Some(k) = limits.classes.index(&c.class) else {
            let shown: String = c.class.chars().take(40).collect();
            return Err(reject(Reason::UnknownClass, format!("class {shown:?}")));
        };
        if std::mem::replace(&mut seen[k], true) {
            return Err(reject(
                Reason::BadCandidates,
                format!("class {} twice", c.class),
            ));
        }
        if i > 0 && obs.candidates[i - 1].score < c.score {
            return Err(reject(
                Reason::BadCandidates,
                "candidates not sorted by score, descending",
            ));
        }
    }
    if !obs.candidates.iter().any(|c| c.member) {
        return Err(reject(Reason::BadCandidates, "no candidate is a member"));
    }
    Ok(())
}

fn check_covariance(c: &[[f64; 3]; 3], max_variance: f64) -> Result<(), Rejection> {
    for i in 0..3 {
        if c[i][i] < 0.0 || c[i][i] > max_variance {
            return Err(reject(
                Reason::BadCovariance,
                format!(
                    "variance [{i}][{i}] = {} not in [0, {max_variance}]",
                    c[i][i]
                ),
            ));
        }
        for j in 0..i {
            // Rounding in the agent's covariance propagation leaves ~1e-20 asymmetries.
            let tol = 1e-9 * c[i][i].max(c[j][j]) + 1e-15;
            if (c[i][j] - c[j][i]).abs() > tol {
                return Err(reject(Reason::BadCovariance, "not symmetric"));
            }
            // A 2×2 principal minor of a positive semi-definite matrix is non-negative.
            if c[i][j] * c[i][j] > c[i][i] * c[j][j] * (1.0 + 1e-9) {
                return Err(reject(Reason::BadCovariance, "not positive semi-definite"));
            }
        }
    }
    // Sylvester's criterion for semi-definiteness: every principal minor non-negative. The
    // diagonal and the 2×2 minors are checked above; the determinant is the last one (a
    // matrix with fine 2×2 minors and a negative determinant has a negative eigenvalue).
    // Tolerance: relative to the product of the variances, for rounding in the agent.
    let det = c[0][0] * (c[1][1] * c[2][2] - c[1][2] * c[2][1])
        - c[0][1] * (c[1][0] * c[2][2] - c[1][2] * c[2][0])
        + c[0][2] * (c[1][0] * c[2][1] - c[1][1] * c[2][0]);
    if det < -1e-9 * (c[0][0] * c[1][1] * c[2][2]) - 1e-30 {
        return Err(reject(
            Reason::BadCovariance,
            format!("not positive semi-definite (determinant {det:.3e})"),
        ));
    }
    Ok(())
}

/// Checks a stamp (an observation's or a status's) against the server's clock at receipt:
/// more than [`Limits::max_stamp_ahead_ns`] ahead is refused as [`Reason::StampAhead`]. Run on
/// receipt only: a replay applies what passed, whatever the clock says then.
pub fn check_stamp(stamp_ns: u64, received_ns: u64, limits: &Limits) -> Result<(), Rejection> {
    let ahead = stamp_ns.saturating_sub(received_ns);
    if ahead > limits.max_stamp_ahead_ns {
        return Err(reject(
            Reason::StampAhead,
            format!(
                "stamp {stamp_ns} is {} s ahead of the server's clock (at most {} s)",
                ahead / 1_000_000_000,
                limits.max_stamp_ahead_ns / 1_000_000_000
            ),
        ));
    }
    Ok(())
}

/// Decodes and checks a robot status received on `key`.
pub fn status(key: &str, payload: &[u8], limits: &Limits) -> Result<RobotStatus, Rejection> {
    let key_robot = robot_of_key(key)?;
    let st: RobotStatus = decode(payload, limits)?;
    if st.robot_id != key_robot {
        return Err(reject(
            Reason::RobotIdMismatch,
            format!("key says {key_robot}, payload says {}", st.robot_id),
        ));
    }
    if let Some(p) = &st.pose {
        finite("pose.position", &p.position)?;
        finite("pose.orientation", &p.orientation)?;
    }
    finite(
        "rates",
        &[st.frame_rate_hz, st.processing_ms_p50, st.processing_ms_p99],
    )?;
    if st.errors.len() > 64 || st.version.len() > 128 || st.model_id.len() > 128 {
        return Err(reject(Reason::CountOutOfRange, "status fields too long"));
    }
    Ok(st)
}
