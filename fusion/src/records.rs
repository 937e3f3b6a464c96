//! Records the server writes to its MCAP log besides the `proto` wire types: rejected messages
//! and admin actions. Both are JSON with a JSON Schema (schemars), like the `proto` channels.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Most payload bytes kept in a [`RejectedRecord`] (the rest is cut, `payload_bytes` says how
/// many there were).
pub const REJECTED_PAYLOAD_KEEP: usize = 4096;

/// One message the server refused (`/rejected` channel).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RejectedRecord {
    /// The Zenoh key it came on.
    pub key: String,
    /// Why, as a metric label (`invalid_json`, `non_finite`, `robot_id_mismatch`, ...).
    pub reason: String,
    /// A human-readable explanation.
    pub detail: String,
    /// Receive time, ns since the Unix epoch.
    pub received_ns: u64,
    /// Size of the payload (bytes).
    pub payload_bytes: u64,
    /// The start of the payload, lossily decoded as UTF-8 (at most [`REJECTED_PAYLOAD_KEEP`]
    /// bytes).
    pub payload: String,
}

/// A hand correction by the mapping team (`/admin` channel), applied in log order on replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum AdminAction {
    /// Fix an object's class: it becomes `resolved` with confidence 1.
    SetClass {
        /// Object id.
        object_id: String,
        /// One of the classes.
        class: String,
    },
    /// Merge `absorb` into `keep` (observations, evidence and position); `absorb` disappears.
    Merge {
        /// Object that stays.
        keep: String,
        /// Object merged into it.
        absorb: String,
    },
    /// Remove an object from the map.
    Delete {
        /// Object id.
        object_id: String,
    },
}

/// An admin action as logged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AdminRecord {
    /// When the server applied it, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Who asked (from the HTTP request: `token` for the bearer token, plus the peer address).
    pub actor: String,
    /// What was done.
    pub action: AdminAction,
}

/// An occupancy map applied as the wall mask (`/wall_map`, [`crate::wallgrid`]), as logged:
/// the grid itself, so that a replay builds the same mask at the same point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct WallMapRecord {
    /// The map's stamp (its header), ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Its frame.
    pub frame_id: String,
    /// The corner of cell (0, 0) in the map frame (m).
    pub origin: [f64; 2],
    /// The grid's rotation about z (rad).
    pub yaw: f64,
    /// Cell size (m).
    pub resolution: f64,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major occupancy (0–100, 255 for −1 unknown), base64.
    #[serde(with = "base64_bytes")]
    #[schemars(with = "String")]
    pub data: Vec<u8>,
}

impl WallMapRecord {
    /// The grid, for [`crate::world::World::set_occupancy`].
    pub fn occupancy(&self) -> crate::wallgrid::Occupancy<'_> {
        crate::wallgrid::Occupancy {
            origin: self.origin,
            yaw: self.yaw,
            resolution: self.resolution,
            width: self.width,
            height: self.height,
            data: &self.data,
        }
    }
}

mod base64_bytes {
    use base64::Engine;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&STANDARD.encode(bytes))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        STANDARD
            .decode(text.as_bytes())
            .map_err(serde::de::Error::custom)
    }
}

/// The JSON Schemas of the server's own log records, by name.
pub fn schemas() -> Vec<(&'static str, serde_json::Value)> {
    vec![
        ("rejected", schemars::schema_for!(RejectedRecord).to_value()),
        ("admin", schemars::schema_for!(AdminRecord).to_value()),
        ("wall_map", schemars::schema_for!(WallMapRecord).to_value()),
    ]
}
