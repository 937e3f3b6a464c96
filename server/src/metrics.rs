//! Prometheus metrics (`GET /metrics`), with the `prometheus-client` crate.

use cartomatic_fusion::validate::Reason;
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

/// Label of a message kind.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct KindLabel {
    /// `observation` or `status`.
    pub kind: String,
}

/// Label of a rejection reason.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct ReasonLabel {
    /// [`Reason::label`].
    pub reason: String,
}

/// Label of a robot.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RobotLabel {
    /// Robot id.
    pub robot: String,
}

/// Robots with latency series of their own (label values are bounded: robot ids come from
/// the network).
pub const MAX_ROBOT_LABELS: usize = 64;

/// Label of a track status.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct StatusLabel {
    /// `tentative`, `ambiguous` or `resolved`.
    pub status: String,
}

/// Label of an HTTP cap.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct LimitLabel {
    /// `requests` or `event_streams`.
    pub limit: String,
}

/// Labels of an HTTP request.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct HttpLabel {
    /// Route template (`/api/v1/objects/{id}`).
    pub route: String,
    /// Method.
    pub method: String,
    /// Status code.
    pub code: String,
}

/// Every metric of the server.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    /// Messages received, by kind.
    pub received: Family<KindLabel, Counter>,
    /// Observations fused.
    pub accepted: Counter,
    /// Messages rejected, by reason (duplicates included as `duplicate`).
    pub rejected: Family<ReasonLabel, Counter>,
    /// Tracks by status.
    pub tracks: Family<StatusLabel, Gauge>,
    /// Receive-to-fused latency (s).
    pub ingest_latency: Histogram,
    /// The same by robot, for the first [`MAX_ROBOT_LABELS`] robots (then `(other)`).
    pub robot_ingest_latency: Family<RobotLabel, Histogram>,
    /// HTTP request latency (s).
    pub http_latency: Family<HttpLabel, Histogram>,
    /// Bytes written to the MCAP log.
    pub log_bytes: Counter,
    /// Log write errors.
    pub log_errors: Counter,
    /// Rejected messages counted but not written to `/rejected` (over `[log].rejected_bytes_per_s`).
    pub rejected_unlogged: Counter,
    /// HTTP requests refused by a cap, by `limit` (`requests`, `event_streams`).
    pub http_refused: Family<LimitLabel, Counter>,
    /// Log files found unreadable at start and moved aside.
    pub log_files_unreadable: Counter,
    /// Observations robots reported evicted from their caches before the server took them.
    pub observations_lost: Counter,
    /// Cache refetches the loss audit asked for (a shortfall against a robot's status).
    pub audit_refetches: Counter,
    /// Occupancy maps applied as the wall mask (`[ros2.wall_map]`).
    pub wall_maps: Counter,
    /// Occupancy maps refused, by `reason` (`cdr`, `frame`, `size`, `data`, `geometry`).
    pub wall_maps_refused: Family<ReasonLabel, Counter>,
    /// 1 while the log is durable, 0 from a write or flush error until a flush works again.
    pub log_durable: Gauge,
    /// Messages waiting in the ingest queue.
    pub queue_depth: Gauge,
    /// Robots online.
    pub robots_online: Gauge,
    /// 1 while this server is the active one, 0 as a standby ([`crate::failover`]).
    pub active: Gauge,
    /// Times this server took over as the active one.
    pub takeovers: Counter,
    /// Samples Zenoh's recovery reported missed (gaps it could not fill itself).
    pub samples_missed: Counter,
    /// Publication caches fetched again after a reported miss.
    pub cache_refetches: Counter,
    /// `received{kind="observation"}`, resolved once (no label lookup per message).
    received_observations: Counter,
    /// `received{kind="status"}`.
    received_status: Counter,
    /// Robot label values handed out.
    robot_labels: std::sync::atomic::AtomicU64,
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

impl Metrics {
    /// Registers everything under the `cartomatic` prefix.
    pub fn new() -> Self {
        let mut registry = Registry::with_prefix("cartomatic");
        let received = Family::<KindLabel, Counter>::default();
        let accepted = Counter::default();
        let rejected = Family::<ReasonLabel, Counter>::default();
        let tracks = Family::<StatusLabel, Gauge>::default();
        let ingest_latency = Histogram::new(exponential_buckets(1e-5, 2.0, 20));
        let robot_ingest_latency: Family<RobotLabel, Histogram> =
            Family::new_with_constructor(|| Histogram::new(exponential_buckets(1e-5, 2.0, 20)));
        let http_latency: Family<HttpLabel, Histogram> =
            Family::new_with_constructor(|| Histogram::new(exponential_buckets(1e-4, 2.0, 16)));
        let log_bytes = Counter::default();
        let log_errors = Counter::default();
        let rejected_unlogged = Counter::default();
        let queue_depth = Gauge::default();
        let log_files_unreadable = Counter::default();
        let log_durable = Gauge::default();
        let observations_lost = Counter::default();
        let audit_refetches = Counter::default();
        let wall_maps = Counter::default();
        let wall_maps_refused = Family::<ReasonLabel, Counter>::default();
        log_durable.set(1);
        let http_refused = Family::<LimitLabel, Counter>::default();
        for limit in ["requests", "event_streams"] {
            http_refused
                .get_or_create(&LimitLabel {
                    limit: limit.to_owned(),
                })
                .inc_by(0);
        }
        let robots_online = Gauge::default();
        let active = Gauge::default();
        active.set(1);
        let takeovers = Counter::default();
        let samples_missed = Counter::default();
        let cache_refetches = Counter::default();
        registry.register(
            "messages_received",
            "Messages received from robots, by kind",
            received.clone(),
        );
        registry.register(
            "observations_accepted",
            "Observations validated, de-duplicated and fused",
            accepted.clone(),
        );
        registry.register(
            "messages_rejected",
            "Messages refused, by reason",
            rejected.clone(),
        );
        registry.register("tracks", "Tracks by status", tracks.clone());
        registry.register(
            "ingest_latency_seconds",
            "Time from receiving an observation to having fused it",
            ingest_latency.clone(),
        );
        registry.register(
            "robot_ingest_latency_seconds",
            "Time from receiving an observation to having fused it, by robot",
            robot_ingest_latency.clone(),
        );
        registry.register(
            "http_request_duration_seconds",
            "HTTP request latency by route, method and status",
            http_latency.clone(),
        );
        registry.register(
            "log_written_bytes",
            "Bytes written to the MCAP log",
            log_bytes.clone(),
        );
        registry.register("log_errors", "MCAP log write errors", log_errors.clone());
        registry.register(
            "rejected_unlogged",
            "Rejected messages counted but not written to /rejected: over [log].rejected_bytes_per_s",
            rejected_unlogged.clone(),
        );
        registry.register(
            "http_refused",
            "HTTP requests answered 503 by a cap ([http].max_concurrent_requests, max_event_streams)",
            http_refused.clone(),
        );
        registry.register(
            "observations_lost",
            "Observations robots reported evicted from their publication caches before the server took them (a long outage)",
            observations_lost.clone(),
        );
        registry.register(
            "loss_audit_refetches",
            "Cache refetches asked for by the loss audit (fewer observations recorded than a robot's status says it published)",
            audit_refetches.clone(),
        );
        registry.register(
            "wall_maps",
            "Occupancy maps applied as the wall mask ([ros2.wall_map])",
            wall_maps.clone(),
        );
        registry.register(
            "wall_maps_refused",
            "Occupancy maps refused (bad CDR, another frame, bad size or geometry); the mask in place stays",
            wall_maps_refused.clone(),
        );
        registry.register(
            "log_durable",
            "1 while the MCAP log is durable; 0 after a write or flush error until a flush works",
            log_durable.clone(),
        );
        registry.register(
            "log_files_unreadable",
            "Log files that could not be read at start, skipped and moved aside",
            log_files_unreadable.clone(),
        );
        registry.register(
            "ingest_queue_depth",
            "Messages waiting to be processed",
            queue_depth.clone(),
        );
        registry.register(
            "robots_online",
            "Robots whose liveliness token is present",
            robots_online.clone(),
        );
        registry.register(
            "server_active",
            "1 while this server is the active one (queryable, updates, admin), 0 as a standby",
            active.clone(),
        );
        registry.register(
            "takeovers",
            "Times this server took over as the active one",
            takeovers.clone(),
        );
        registry.register(
            "zenoh_samples_missed",
            "Observations Zenoh's own recovery reported missed; each triggers a cache refetch",
            samples_missed.clone(),
        );
        registry.register(
            "zenoh_cache_refetches",
            "Robot publication caches fetched again after a reported miss",
            cache_refetches.clone(),
        );
        for r in Reason::ALL {
            rejected
                .get_or_create(&ReasonLabel {
                    reason: r.label().to_owned(),
                })
                .inc_by(0);
        }
        for kind in ["observation", "status"] {
            received
                .get_or_create(&KindLabel {
                    kind: kind.to_owned(),
                })
                .inc_by(0);
        }
        let kind = |k: &str| {
            received
                .get_or_create(&KindLabel { kind: k.to_owned() })
                .clone()
        };
        let (received_observations, received_status) = (kind("observation"), kind("status"));
        Self {
            received_observations,
            received_status,
            robot_labels: std::sync::atomic::AtomicU64::new(0),
            registry,
            received,
            accepted,
            rejected,
            tracks,
            ingest_latency,
            robot_ingest_latency,
            http_latency,
            log_bytes,
            log_errors,
            rejected_unlogged,
            log_files_unreadable,
            log_durable,
            observations_lost,
            audit_refetches,
            wall_maps,
            wall_maps_refused,
            http_refused,
            queue_depth,
            robots_online,
            active,
            takeovers,
            samples_missed,
            cache_refetches,
        }
    }

    /// Counts an occupancy map refused for `reason`.
    pub fn refuse_wall_map(&self, reason: &str) {
        self.wall_maps_refused
            .get_or_create(&ReasonLabel {
                reason: reason.to_owned(),
            })
            .inc();
    }

    /// Counts a rejection.
    pub fn reject(&self, reason: Reason) {
        self.rejected
            .get_or_create(&ReasonLabel {
                reason: reason.label().to_owned(),
            })
            .inc();
    }

    /// Messages rejected so far, all reasons.
    pub fn rejected_total(&self) -> u64 {
        Reason::ALL
            .iter()
            .map(|r| {
                self.rejected
                    .get_or_create(&ReasonLabel {
                        reason: r.label().to_owned(),
                    })
                    .get()
            })
            .sum()
    }

    /// Sets the track gauges.
    pub fn set_tracks(&self, tentative: u64, ambiguous: u64, resolved: u64) {
        for (s, v) in [
            ("tentative", tentative),
            ("ambiguous", ambiguous),
            ("resolved", resolved),
        ] {
            self.tracks
                .get_or_create(&StatusLabel {
                    status: s.to_owned(),
                })
                .set(i64::try_from(v).unwrap_or(i64::MAX));
        }
    }

    /// The Prometheus text exposition.
    pub fn encode(&self) -> String {
        let mut out = String::new();
        // Writing to a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &self.registry);
        out
    }
}

impl Metrics {
    /// Counts an observation message received.
    pub fn received_observation(&self) {
        self.received_observations.inc();
    }

    /// `robot`'s latency histogram (`(other)` past [`MAX_ROBOT_LABELS`] robots).
    pub fn robot_latency(&self, robot: &str) -> Histogram {
        let known = self
            .robot_labels
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let robot = if known < MAX_ROBOT_LABELS as u64 {
            robot
        } else {
            "(other)"
        };
        self.robot_ingest_latency
            .get_or_create(&RobotLabel {
                robot: robot.to_owned(),
            })
            .clone()
    }

    /// Counts a request refused by the cap `limit`.
    pub fn http_refused(&self, limit: &str) {
        self.http_refused
            .get_or_create(&LimitLabel {
                limit: limit.to_owned(),
            })
            .inc();
    }

    /// Counts a status message received.
    pub fn received_status(&self) {
        self.received_status.inc();
    }
}
