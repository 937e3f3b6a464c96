//! Request and response bodies of the API (their OpenAPI schemas come from these types).

use super::*;

/// `GET /api/v1/classes`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ClassListBody {
    /// The classes, in the order of the server's list.
    pub classes: Vec<ClassEntry>,
}

/// One class and its display colour.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ClassEntry {
    /// The class name, as on the wire.
    pub name: String,
    /// Its display colour, `#rrggbb`.
    pub colour: String,
}

/// The body of every error answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    /// What went wrong.
    pub error: String,
}

/// `GET /api/v1/objects`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ObjectList {
    /// The objects passing the filters, by id.
    pub objects: Vec<FusedObject>,
    /// With `limit`, when more objects pass the filters: the `cursor` of the next page.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub next: Option<String>,
}

/// Largest page of `GET /api/v1/objects?limit=`.
pub const MAX_PAGE: usize = 10_000;

/// `GET /api/v1/objects/{id}`: the object and the observations fused into it last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ObjectDetail {
    /// The object (its fields are inlined).
    #[serde(flatten)]
    pub object: FusedObject,
    /// Its most recent observations, oldest first.
    pub recent_observations: Vec<Observation>,
}

/// `GET /api/v1/robots`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct RobotList {
    /// Robots, by id.
    pub robots: Vec<RobotInfo>,
}

/// One row of the competition report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ReportRow {
    /// Object id.
    pub id: String,
    /// Resolved class.
    pub class: String,
    /// Position in `map` (m).
    pub x: f64,
    /// Position in `map` (m).
    pub y: f64,
    /// Position in `map` (m).
    pub z: f64,
    /// Probability of the class (1 when set by hand).
    pub confidence: f64,
}

/// `GET /api/v1/report?format=json`: the resolved objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Report {
    /// Resolved objects, by id.
    pub objects: Vec<ReportRow>,
}

/// Readiness of the server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum HealthStatus {
    /// Ready: the log has been replayed and live ingest runs.
    Ok,
    /// Still replaying the log.
    Starting,
    /// Ready, but something is wrong that an operator must look at (`problems` says what:
    /// the log not durable, an unreadable log file moved aside, ...).
    Degraded,
    /// A standby server (`[failover] role = "standby"`, or a primary that found another server
    /// active): it keeps the map and serves it read-only, and takes over when the active
    /// server goes. 503, so that a health-checking proxy sends clients to the active one.
    Standby,
}

/// `GET /api/v1/health`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Health {
    /// `ok` when ready, `starting` while the log is replayed, `degraded` when ready with
    /// `problems`, `standby` when ready as a standby.
    pub status: HealthStatus,
    /// Ready to serve live data.
    pub ready: bool,
    /// `active` (this server answers the queryable, publishes the updates and takes admin
    /// actions) or `standby`.
    #[schema(example = "active")]
    pub role: String,
    /// Seconds since the server started.
    pub uptime_s: f64,
    /// Objects in the map.
    pub objects: u64,
    /// Counters of the fusion core.
    pub counts: WorldCounts,
    /// The MCAP log being written, if any.
    pub log_file: Option<String>,
    /// What is wrong, as `kind: what` (empty when all is well).
    pub problems: Vec<String>,
}

/// Body of `PUT /api/v1/admin/objects/{id}/class`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SetClassBody {
    /// One of the ten classes.
    #[schema(example = "red_ball")]
    pub class: String,
}

/// Body of `POST /api/v1/admin/merge`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MergeBody {
    /// The object that stays.
    #[schema(example = "obj-r3-5f3a9c01-1042-2")]
    pub keep: String,
    /// The object merged into it (it disappears).
    #[schema(example = "obj-r1-5f3a9c01-977-0")]
    pub absorb: String,
}

/// Data of a `removed` event: an object was merged into another or deleted.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct RemovedEvent {
    /// Id of the object gone.
    pub id: String,
}

/// Data of a `lagged` event: the client read too slowly and missed events.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct LaggedEvent {
    /// Events skipped.
    pub missed: u64,
}

/// Query of `GET /api/v1/objects`. Empty values are ignored.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ObjectsQuery {
    /// Only objects of this class (resolved or set by hand).
    #[param(value_type = Option<String>, example = "red_ball")]
    pub class: Option<String>,
    /// Only objects with this status.
    #[param(value_type = Option<ObjectStatus>)]
    pub status: Option<String>,
    /// Only objects at least this confident (0 to 1).
    #[param(value_type = Option<f64>, minimum = 0, maximum = 1)]
    pub min_confidence: Option<String>,
    /// At most this many objects (1 to 10,000); the answer's `next` is the cursor of the rest.
    #[param(value_type = Option<usize>, minimum = 1, maximum = 10000)]
    pub limit: Option<String>,
    /// Only objects whose id comes after this one (the `next` of the previous page).
    #[param(value_type = Option<String>)]
    pub cursor: Option<String>,
}

/// Format of the competition report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReportFormat {
    /// `{"objects": [...]}`.
    #[default]
    Json,
    /// `id,class,x,y,z,confidence` with a header line.
    Csv,
}

/// Query of `GET /api/v1/report`. An empty value means the default.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ReportQuery {
    /// `json` (default) or `csv`.
    #[param(value_type = Option<ReportFormat>)]
    pub format: Option<String>,
}

// ---------------------------------------------------------------------------------------------
// Errors and extractors
