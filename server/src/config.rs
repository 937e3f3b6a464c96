//! `server.toml`: every table optional, unknown keys refused. Zenoh's own configuration is a
//! separate JSON5 file (`--zenoh-config`), in Zenoh's format.

use crate::core::CoreOptions;
use crate::http::HttpConfig;
use crate::log::LogConfig;
use cartomatic_fusion::associate::AssociationConfig;
use cartomatic_fusion::classes::ClassList;
use cartomatic_fusion::fusion::FusionConfig;
use cartomatic_fusion::validate::{ArenaBounds, Limits};
use cartomatic_fusion::world::{CoreConfig, DEFAULT_DEDUP_WINDOW};
use cartomatic_proto::model::ModelInfo;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// The `[ingest]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IngestConfig {
    /// Largest payload accepted (bytes).
    pub max_payload_bytes: usize,
    /// Largest object extent (m).
    pub max_size_m: f64,
    /// Largest position variance (m²).
    pub max_variance_m2: f64,
    /// Most points in an object.
    pub max_point_count: u64,
    /// How far ahead of the server's clock a stamp may be (s); further is refused as
    /// `stamp_ahead` (robots' clocks may be hours apart: a day by default).
    pub max_stamp_ahead_s: u64,
    /// Ingest queue depth above which the server warns that it is falling behind (the queue
    /// is bounded in bytes, `queue_bytes`: Zenoh callbacks never block, they drop).
    pub queue: usize,
    /// Live observations a second each robot may send (its fair share; bursts of
    /// `robot_burst`); past it they are dropped as `rate_limited`, and fetched from its cache
    /// later by the loss audit. 0: no limit.
    pub robot_rate: f64,
    /// Burst of `robot_rate` (at least an agent's cache, so a restarted server's history fetch
    /// passes).
    pub robot_burst: f64,
    /// Most observation bytes waiting for the core thread; past it they are dropped as
    /// `overloaded` (and fetched later from the caches).
    pub queue_bytes: u64,
    /// Duplicate-detection window per robot (frames).
    pub dedup_window_frames: u64,
    /// Period of change events (ms).
    pub tick_ms: u64,
    /// Period of `/objects` + `/scene` snapshots in the log (ms).
    pub snapshot_ms: u64,
    /// For this long after start, new Zenoh peers make the server fetch the publication caches
    /// again (see `ingest::start`); 0 turns it off (s).
    pub resync_window_s: u64,
}

impl Default for IngestConfig {
    fn default() -> Self {
        let l = Limits::default();
        Self {
            max_payload_bytes: l.max_payload_bytes,
            max_size_m: l.max_size_m,
            max_variance_m2: l.max_variance_m2,
            max_point_count: l.point_count.1,
            max_stamp_ahead_s: l.max_stamp_ahead_ns / 1_000_000_000,
            queue: 65_536,
            robot_rate: crate::admission::AdmissionConfig::default().robot_rate,
            robot_burst: crate::admission::AdmissionConfig::default().robot_burst,
            queue_bytes: crate::admission::AdmissionConfig::default().queue_bytes,
            dedup_window_frames: DEFAULT_DEDUP_WINDOW,
            tick_ms: 100,
            snapshot_ms: 1000,
            resync_window_s: 30,
        }
    }
}

/// The whole of `server.toml`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Arena bounds.
    pub arena: ArenaBounds,
    /// Ingest limits and queues.
    pub ingest: IngestConfig,
    /// Association.
    pub association: AssociationConfig,
    /// Evidence fusion.
    pub fusion: FusionConfig,
    /// The MCAP log.
    pub log: LogConfig,
    /// The HTTP server.
    pub http: HttpConfig,
    /// The class list (empty: the loaded models' classes, else the thesis's ten).
    pub classes: ClassesConfig,
    /// The map for ROS 2 over rmw_zenoh (off by default).
    pub ros2: crate::ros2::Ros2Config,
    /// The live scene for Foxglove (off by default).
    pub foxglove: crate::foxglove::FoxgloveConfig,
    /// Primary or standby ([`crate::failover`]).
    pub failover: crate::failover::FailoverConfig,
    /// Look requests ([`cartomatic_fusion::look`]).
    pub look: cartomatic_fusion::look::LookConfig,
}

/// The `[classes]` table: the names the server accepts, in this order. Empty (the default):
/// every class of the model files of `[fusion].models` (and `--model`) in order of first
/// appearance, or the thesis's ten when no model is given. At most
/// [`cartomatic_proto::classes::MAX_CLASSES`] names of `[a-z0-9_-]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassesConfig {
    /// The class names.
    pub names: Vec<String>,
}

/// Errors of `server.toml`: each names the file, and the key when a value is refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not TOML of the configuration's shape (an unknown key, a wrong type); TOML's message
    /// names the key and the line.
    #[error("{}{message}", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    Parse {
        /// The file, if read from one.
        path: Option<PathBuf>,
        /// TOML's message.
        message: String,
    },
    /// A value out of range.
    #[error("{}{source}", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    Value {
        /// The file, if read from one.
        path: Option<PathBuf>,
        /// The key and what it must be.
        source: cartomatic_fusion::ConfigError,
    },
}

impl From<cartomatic_fusion::ConfigError> for ConfigError {
    fn from(source: cartomatic_fusion::ConfigError) -> Self {
        Self::Value { path: None, source }
    }
}

fn bad(key: &str, value: impl std::fmt::Display, expected: &str) -> ConfigError {
    cartomatic_fusion::ConfigError::new(key, value, expected).into()
}

impl ServerConfig {
    /// Reads and checks a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text).map_err(|e| match e {
            ConfigError::Parse { message, .. } => ConfigError::Parse {
                path: Some(path.to_owned()),
                message,
            },
            ConfigError::Value { source, .. } => ConfigError::Value {
                path: Some(path.to_owned()),
                source,
            },
            other => other,
        })
    }

    /// Parses and checks TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: None,
            message: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every value once, as loaded: nothing out of range is clamped later.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(-20..=19).contains(&self.http.thread_nice) {
            return Err(bad(
                "http.thread_nice",
                self.http.thread_nice,
                "must be in -20..=19",
            ));
        }
        if self.http.body_limit_bytes == 0 {
            return Err(bad("http.body_limit_bytes", 0, "must be > 0"));
        }
        if self.http.request_timeout_ms == 0 {
            return Err(bad("http.request_timeout_ms", 0, "must be > 0"));
        }
        self.association.validate()?;
        self.fusion.validate()?;
        let period = self.look.period_s;
        if !(period.is_finite() && period >= 0.0) {
            return Err(bad(
                "look.period_s",
                period,
                "must be ≥ 0 s (0: only when the server's owner asks)",
            ));
        }
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            let (lo, hi) = (self.arena.min[a], self.arena.max[a]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(bad(
                    "arena.min",
                    format!("{:?} (max {:?})", self.arena.min, self.arena.max),
                    &format!("must be finite and below arena.max on {axis}"),
                ));
            }
        }
        if !(self.arena.margin_m.is_finite() && self.arena.margin_m >= 0.0) {
            return Err(bad("arena.margin_m", self.arena.margin_m, "must be ≥ 0"));
        }
        for o in &self.http.cors_origins {
            if !(o == "*"
                || (o.starts_with("http://") || o.starts_with("https://"))
                    && axum::http::HeaderValue::from_str(o).is_ok())
            {
                return Err(bad(
                    "http.cors_origins",
                    o,
                    "each must be \"*\" or an origin like \"http://10.0.0.5:3000\"",
                ));
            }
        }
        let geo = &self.http.geojson;
        match (geo.origin_lat_deg, geo.origin_lon_deg) {
            (None, None) => {}
            (Some(lat), Some(lon)) => {
                if !(-89.0..=89.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
                    return Err(bad(
                        "http.geojson.origin_lat_deg",
                        format!("{lat}, {lon}"),
                        "latitude within ±89°, longitude within ±180°",
                    ));
                }
            }
            _ => {
                return Err(bad(
                    "http.geojson.origin_lat_deg",
                    "one of latitude and longitude",
                    "both or neither",
                ));
            }
        }
        if !geo.map_yaw_deg.is_finite() {
            return Err(bad(
                "http.geojson.map_yaw_deg",
                geo.map_yaw_deg,
                "must be finite",
            ));
        }
        let fo = &self.failover;
        if !fo.name.is_empty() && cartomatic_proto::keys::check_robot_id(&fo.name).is_err() {
            return Err(bad("failover.name", &fo.name, "[a-z0-9_-]{1,32}, or empty"));
        }
        for (key, v) in [
            ("failover.takeover_ms", fo.takeover_ms),
            ("failover.probe_ms", fo.probe_ms),
        ] {
            if v > 600_000 {
                return Err(bad(key, v, "at most 600000"));
            }
        }
        let wm = &self.ros2.wall_map;
        if wm.enabled && !self.ros2.enabled {
            return Err(bad(
                "ros2.wall_map.enabled",
                true,
                "needs ros2.enabled (the map comes through the server's ROS 2 node)",
            ));
        }
        if !(1..=100).contains(&wm.occupied) {
            return Err(bad(
                "ros2.wall_map.occupied",
                wm.occupied,
                "must be in 1..=100",
            ));
        }
        if !(wm.min_wall_m.is_finite() && wm.min_wall_m >= 0.0) {
            return Err(bad(
                "ros2.wall_map.min_wall_m",
                wm.min_wall_m,
                "must be ≥ 0",
            ));
        }
        if !self.classes.names.is_empty() {
            ClassList::new(&self.classes.names)
                .map_err(|e| bad("classes.names", format!("{:?}", self.classes.names), &e))?;
        }
        for (key, v) in [
            ("ingest.queue", self.ingest.queue as u64),
            (
                "ingest.dedup_window_frames",
                self.ingest.dedup_window_frames,
            ),
            ("ingest.tick_ms", self.ingest.tick_ms),
            ("ingest.snapshot_ms", self.ingest.snapshot_ms),
            (
                "ingest.max_payload_bytes",
                self.ingest.max_payload_bytes as u64,
            ),
            ("ingest.max_point_count", self.ingest.max_point_count),
            ("ingest.max_stamp_ahead_s", self.ingest.max_stamp_ahead_s),
            ("ingest.queue_bytes", self.ingest.queue_bytes),
            ("log.rotate_bytes", self.log.rotate_bytes),
            (
                "log.flush_period_ms",
                self.log.flush_period.as_millis() as u64,
            ),
        ] {
            if v == 0 {
                return Err(bad(key, 0, "must be > 0"));
            }
        }
        for (key, v) in [
            ("ingest.robot_rate", self.ingest.robot_rate),
            ("ingest.robot_burst", self.ingest.robot_burst),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, v, "must be ≥ 0"));
            }
        }
        for (key, v) in [
            ("ingest.max_size_m", self.ingest.max_size_m),
            ("ingest.max_variance_m2", self.ingest.max_variance_m2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(key, v, "must be > 0"));
            }
        }
        if self.log.chunk_size == 0 || self.log.chunk_size > crate::log::MAX_CHUNK_SIZE {
            return Err(bad(
                "log.chunk_size",
                self.log.chunk_size,
                &format!("must be in 1..={}", crate::log::MAX_CHUNK_SIZE),
            ));
        }
        if !(1..=22).contains(&self.log.zstd_level) {
            return Err(bad(
                "log.zstd_level",
                self.log.zstd_level,
                "must be in 1..=22",
            ));
        }
        Ok(())
    }

    /// The model files' consumer fields ([`ModelInfo`]), in `[fusion].models` order.
    pub fn load_models(&self) -> Result<Vec<ModelInfo>, String> {
        self.fusion
            .models
            .iter()
            .map(|p| ModelInfo::load(p).map_err(|e| e.to_string()))
            .collect()
    }

    /// The class list of a server with these `models` ([`ClassList::resolve`]).
    pub fn class_list(&self, models: &[ModelInfo]) -> Result<Arc<ClassList>, String> {
        ClassList::resolve(&self.classes.names, models).map(Arc::new)
    }

    /// Validation bounds over `classes`.
    pub fn limits(&self, classes: &Arc<ClassList>) -> Limits {
        Limits {
            arena_min: self.arena.min,
            arena_max: self.arena.max,
            margin_m: self.arena.margin_m,
            max_payload_bytes: self.ingest.max_payload_bytes,
            max_size_m: self.ingest.max_size_m,
            max_variance_m2: self.ingest.max_variance_m2,
            point_count: (1, self.ingest.max_point_count),
            classes: Arc::clone(classes),
            max_stamp_ahead_ns: self.ingest.max_stamp_ahead_s.saturating_mul(1_000_000_000),
            ..Limits::default()
        }
    }

    /// The fusion core's parameters over `classes`.
    pub fn core(&self, classes: &Arc<ClassList>) -> CoreConfig {
        CoreConfig {
            association: self.association.clone(),
            fusion: self.fusion.clone(),
            dedup_window: self.ingest.dedup_window_frames,
            classes: Arc::clone(classes),
        }
    }

    /// The admission limits ([`crate::admission`]).
    pub fn admission(&self) -> crate::admission::AdmissionConfig {
        crate::admission::AdmissionConfig {
            robot_rate: self.ingest.robot_rate,
            robot_burst: self.ingest.robot_burst,
            queue_bytes: self.ingest.queue_bytes,
        }
    }

    /// The core thread's options over `classes`.
    pub fn core_options(&self, classes: &Arc<ClassList>) -> CoreOptions {
        CoreOptions {
            limits: self.limits(classes),
            tick: Duration::from_millis(self.ingest.tick_ms),
            snapshot_period: Duration::from_millis(self.ingest.snapshot_ms),
            queue_warn: self.ingest.queue,
            rejected_bytes_per_s: self.log.rejected_bytes_per_s,
            ..CoreOptions::default()
        }
    }
}
