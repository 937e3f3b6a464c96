//! Cartomatic wire types and the Zenoh key space of `design.md` (v1): [`Observation`] (one
//! object seen by one robot in one frame, with its candidate set), [`RobotStatus`] (a robot's
//! 1 Hz health report) and [`FusedObject`] (the server's view of one object), with serde and
//! JSON Schemas (schemars). No I/O.
//!
//! Decoding follows the contract: unknown fields are ignored (a newer sender may add some), a
//! missing required field is an error.
//!
//! ```
//! let json = r#"{"robot_id": "r1", "frame_seq": 7, "object_index": 0, "stamp_ns": 1,
//!   "robot_pose": {"position": [0, 0, 0], "orientation": [0, 0, 0, 1]},
//!   "position": [1, 2, 0.2], "position_covariance": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]],
//!   "size": [0.4, 0.3, 0.2], "point_count": 900, "features": [0,0,0,0,0,0,0,0,0,0,0,0],
//!   "candidates": [{"class": "fan", "score": 0.9, "member": true}],
//!   "classifier": "rbf-split-merge", "model_id": "sha256:00", "extra": "ignored"}"#;
//! let o: cartomatic_proto::Observation = serde_json::from_str(json).unwrap();
//! assert_eq!(cartomatic_proto::keys::observations(&o.robot_id).unwrap(), "cartomatic/v1/robots/r1/observations");
//! ```

pub mod classes;
pub mod csv;
pub mod floorplan;
pub mod keys;
pub mod model;
pub mod wire;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Wire-format version of every type here (the `v1` of the key space).
pub const VERSION: u32 = 1;

pub use classes::THESIS_CLASSES;

/// A pose in `map`: position (m) and orientation as a quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Pose {
    /// Position in `map` (m).
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

impl Pose {
    /// The heading about `z` (rad, the yaw of a ZYX decomposition).
    pub fn yaw(&self) -> f64 {
        let [x, y, z, w] = self.orientation;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }
}

/// One class of a candidate set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Candidate {
    /// Class name: one of the model's classes ([`THESIS_CLASSES`] for the thesis's models).
    pub class: String,
    /// The classifier's score for this class (higher is more likely).
    pub score: f64,
    /// True when the class is in the multi-label candidate set (thesis Algorithm 1).
    pub member: bool,
}

/// One object seen by one robot in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Observation {
    /// The robot, matching `[a-z0-9_-]{1,32}` and the key it was published under.
    pub robot_id: String,
    /// The agent run that made it: a random non-zero number drawn at each start of the agent,
    /// so that a robot that reboots (and numbers its frames from 0 again) is told apart from a
    /// repeat without trusting its clock. 0 (the default when absent) means unknown: an agent
    /// or a log from before the field, or offline processing.
    #[serde(default)]
    pub session: u32,
    /// Frame number of the robot's camera stream (from 0 at each agent start).
    pub frame_seq: u64,
    /// Index of the object within the frame; `(robot_id, session, frame_seq, object_index)`
    /// identifies the observation.
    pub object_index: u32,
    /// Capture time, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// The pose the robot's localisation reported for the frame (`map_from_robot`).
    pub robot_pose: Pose,
    /// The object's centre in `map` (m): where its visible side says it stands (the agent
    /// pushes the centroid of its points back along the line of sight, half its visible width
    /// behind its front).
    pub position: [f64; 3],
    /// Covariance of `position` (m², row-major 3×3).
    pub position_covariance: [[f64; 3]; 3],
    /// Extents along the object's principal axes (m), descending.
    pub size: [f64; 3],
    /// Points in the object.
    pub point_count: u64,
    /// The 12-D feature vector in `design.md` order.
    pub features: Vec<f64>,
    /// Candidate classes, sorted by score, descending.
    pub candidates: Vec<Candidate>,
    /// Classifier name (`rbf`, `rbf-split-merge`, `classomatic`, `svm`).
    pub classifier: String,
    /// Content hash of the model that classified it (`sha256:...`).
    pub model_id: String,
}

/// A robot's health report, published at 1 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RobotStatus {
    /// The robot.
    pub robot_id: String,
    /// Report time, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// The last reported pose, if any.
    pub pose: Option<Pose>,
    /// Frames processed since start.
    pub frames_processed: u64,
    /// Frames dropped because processing fell behind the source.
    pub frames_dropped: u64,
    /// Observations published since start.
    pub observations_published: u64,
    /// Of those, how many left the publication cache while no subscriber was there to take
    /// them (a long outage): lost for good. The server's loss audit does not ask for them
    /// again. Absent (0) from agents before this field.
    #[serde(default)]
    pub observations_evicted: u64,
    /// Frames processed per second over the last report period.
    pub frame_rate_hz: f64,
    /// Median per-frame processing time (ms) over a recent window.
    pub processing_ms_p50: f64,
    /// 99th-percentile per-frame processing time (ms) over a recent window.
    pub processing_ms_p99: f64,
    /// Errors since start, by kind (`bad_frame`, `bad_pose`, `publish`, ...).
    pub errors: BTreeMap<String, u64>,
    /// The model in use.
    pub model_id: String,
    /// Agent version.
    pub version: String,
}

/// Where the server is with one object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum ObjectStatus {
    /// Not yet confirmed: seen once, or by one robot in fewer than `confirm_solo_frames` frames.
    Tentative,
    /// Confirmed, with several classes still possible.
    Ambiguous,
    /// One class has reached the confidence threshold.
    Resolved,
}

impl ObjectStatus {
    /// Every status, in the order of the lifecycle.
    pub const ALL: [Self; 3] = [Self::Tentative, Self::Ambiguous, Self::Resolved];

    /// The name on the wire (`tentative`, `ambiguous`, `resolved`), also the metric label.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Tentative => "tentative",
            Self::Ambiguous => "ambiguous",
            Self::Resolved => "resolved",
        }
    }
}

/// One class of a fused object's posterior.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ClassProbability {
    /// Class name.
    pub class: String,
    /// Posterior probability.
    pub probability: f64,
}

/// The server's view of one object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FusedObject {
    /// Stable object id.
    pub id: String,
    /// The resolved class, null while unresolved.
    pub class: Option<String>,
    /// Probability of the most likely class.
    pub confidence: f64,
    /// Tentative, ambiguous or resolved.
    pub status: ObjectStatus,
    /// Posterior over classes, descending.
    pub candidates: Vec<ClassProbability>,
    /// Fused position in `map` (m).
    pub position: [f64; 3],
    /// Its covariance (m²).
    pub position_covariance: [[f64; 3]; 3],
    /// Fused size (m).
    pub size: [f64; 3],
    /// Observations fused.
    pub observations: u64,
    /// Robots that saw it.
    pub robots: Vec<String>,
    /// First observation time (ns since the Unix epoch).
    pub first_seen_ns: u64,
    /// Last observation time (ns since the Unix epoch).
    pub last_seen_ns: u64,
}

/// Where to stand, facing an object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Viewpoint {
    /// Position in `map` (m).
    pub x: f64,
    /// Position in `map` (m).
    pub y: f64,
    /// Heading that faces the object (rad, `map`).
    pub yaw: f64,
    /// Distance to the object (m).
    pub distance_m: f64,
    /// Why: `unseen_side` (a side no robot has seen it from), `distance` (seen only from
    /// outside the reliable band) or, for explore targets, `unexplored`.
    pub reason: String,
    /// The online robot nearest to it (by the way there through the floor plan's doors, the
    /// straight line without one): for an explore target, its share of the arena (robots
    /// take their own targets first, so that they spread out); for an object's viewpoint, the
    /// robot that looks first (the others wait `[look] handoff_s` before they take it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nearest_robot: Option<String>,
    /// Explore targets: the unseen floor this view brings into the camera's view, beyond what
    /// the targets listed before it show (m²); a robot weighs it against the way there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unseen_m2: Option<f64>,
}

/// A request to look at one object again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LookRequest {
    /// The object's id.
    pub object_id: String,
    /// `tentative` or `ambiguous`; `resolved` when one robot alone has seen it, from one side
    /// only (a request to confirm it from the other side, at a low priority).
    pub status: ObjectStatus,
    /// The object's position in `map` (m).
    pub position: [f64; 3],
    /// Its remaining candidates, most probable first.
    pub candidates: Vec<ClassProbability>,
    /// Views it has had (its recent observations).
    pub views: usize,
    /// How doubtful the object is, higher first: 1 − the best class's probability (at least
    /// 0.5 for a tentative object; the server's `[look] confirm_priority` for a resolved one).
    pub priority: f64,
    /// Where to look from, best first.
    pub viewpoints: Vec<Viewpoint>,
}

/// What the active server puts on `cartomatic/v1/server/look_requests` every second and
/// answers on `GET /api/v1/look-requests`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LookRequests {
    /// The objects still tentative or ambiguous, and those one robot alone resolved from one
    /// side, with somewhere left to look from; the highest priority first.
    pub requests: Vec<LookRequest>,
    /// Where to look from to see the parts of the arena no robot's camera has seen yet, the
    /// most unseen floor first: stand there facing `yaw` (`reason` `unexplored`, `distance_m`
    /// the mean distance to that floor, `unseen_m2` how much of it there is). Empty from a
    /// server that does not count coverage.
    #[serde(default)]
    pub explore: Vec<Viewpoint>,
    /// The map's objects per m² of floor seen so far: what an explore target's `unseen_m2` is
    /// worth in objects to find, against what looking at an object is worth (one object for
    /// one not yet resolved, a confirmation's priority). Absent from a server that does not
    /// count coverage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objects_per_m2: Option<f64>,
}

/// The JSON Schema of each wire type, by file name (`proto/schemas/<name>.json`).
pub fn schemas() -> Vec<(&'static str, serde_json::Value)> {
    let value = |s: schemars::Schema| s.to_value();
    vec![
        ("observation", value(schemars::schema_for!(Observation))),
        ("robot_status", value(schemars::schema_for!(RobotStatus))),
        ("fused_object", value(schemars::schema_for!(FusedObject))),
        ("look_requests", value(schemars::schema_for!(LookRequests))),
    ]
}
