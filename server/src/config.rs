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
use std::path::Path;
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
    /// Ingest queue depth above which the server warns that it is falling behind (the queue
    /// itself is unbounded: Zenoh callbacks never block).
    pub queue: usize,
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
            queue: 65_536,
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

impl ServerConfig {
    /// Reads and checks a TOML file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses and checks TOML text.
    pub fn parse(text: &str) -> Result<Self, String> {
        let cfg: Self = toml::from_str(text).map_err(|e| e.to_string())?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), String> {
        if !(-20..=19).contains(&self.http.thread_nice) {
            return Err(format!(
                "[http] thread_nice {}: expected -20 to 19",
                self.http.thread_nice
            ));
        }
        self.association.validate()?;
        self.fusion.validate()?;
        for a in 0..3 {
            if !(self.arena.min[a].is_finite()
                && self.arena.max[a].is_finite()
                && self.arena.min[a] < self.arena.max[a])
            {
                return Err(format!(
                    "arena: min {:?} must be below max {:?}",
                    self.arena.min, self.arena.max
                ));
            }
        }
        if !(self.arena.margin_m.is_finite() && self.arena.margin_m >= 0.0) {
            return Err("arena.margin_m must be ≥ 0".into());
        }
        if !self.classes.names.is_empty() {
            ClassList::new(&self.classes.names).map_err(|e| format!("[classes] names: {e}"))?;
        }
        if self.ingest.queue == 0 || self.ingest.dedup_window_frames == 0 {
            return Err("ingest.queue and ingest.dedup_window_frames must be > 0".into());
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

    /// The core thread's options over `classes`.
    pub fn core_options(&self, classes: &Arc<ClassList>) -> CoreOptions {
        CoreOptions {
            limits: self.limits(classes),
            tick: Duration::from_millis(self.ingest.tick_ms.max(1)),
            snapshot_period: Duration::from_millis(self.ingest.snapshot_ms.max(1)),
            queue_warn: self.ingest.queue,
            ..CoreOptions::default()
        }
    }
}
