//! What the server's tasks share: the world behind a mutex, the metrics, the event stream and
//! the ingest queue. The single core thread ([`crate::core`]) is the only writer of the world
//! and the log, so the log order is the order in which inputs were applied.

use crate::metrics::Metrics;
pub use crate::queue::Input;
use cartomatic_fusion::world::World;
use cartomatic_proto::FusedObject;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Instant;

/// A change of the object map, as streamed (`GET /api/v1/events`, Zenoh `server/updates`).
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectEvent {
    /// Created or updated: the object as `FusedObject` JSON, serialised once per core tick
    /// and shared by the snapshot, the event stream and the Zenoh updates.
    Updated(Arc<[u8]>),
    /// Merged into another object or deleted.
    Removed(String),
}

impl ObjectEvent {
    /// An update event for `object`.
    pub fn updated(object: &FusedObject) -> Self {
        Self::Updated(serde_json::to_vec(object).unwrap_or_default().into())
    }
}

/// State shared by the core thread, the HTTP server and the Zenoh tasks.
#[derive(Debug)]
pub struct Shared {
    world: Mutex<World>,
    /// The class list (the world's; fixed at start).
    pub classes: Arc<cartomatic_fusion::classes::ClassList>,
    /// Metrics.
    pub metrics: Metrics,
    /// Per-robot shares and the queue's byte bound ([`crate::admission`]).
    pub admission: crate::admission::Admission,
    /// Object changes, coalesced by the core thread (at most one per object per tick).
    pub events: tokio::sync::broadcast::Sender<Arc<ObjectEvent>>,
    /// The core thread's queue.
    pub input: flume::Sender<Input>,
    /// The admin bearer token; `None` disables the admin routes (they answer 503).
    pub admin_token: Option<String>,
    ready: AtomicBool,
    /// Whether this server holds the outputs (the queryable, the updates, admin actions); a
    /// standby does not ([`crate::failover`]).
    active: AtomicBool,
    /// Each admin action as the core applied it, for the active server to pass on to a standby.
    pub admin_applied: tokio::sync::broadcast::Sender<Arc<cartomatic_fusion::records::AdminRecord>>,
    /// How look requests are made (`[look]`).
    look: std::sync::RwLock<cartomatic_fusion::look::LookConfig>,
    /// When the server started.
    pub started: Instant,
    /// The log file being written, for `/health`.
    pub log_path: Mutex<Option<std::path::PathBuf>>,
    snapshot: std::sync::RwLock<Option<Arc<ObjectsSnapshot>>>,
    /// What `GET /api/v1/floorplan` serves.
    pub floorplan: std::sync::RwLock<cartomatic_fusion::floorplan::FloorPlan>,
    /// Where cache refetch requests go (set when Zenoh ingest starts).
    refetch: std::sync::OnceLock<tokio::sync::mpsc::UnboundedSender<Refetch>>,
    /// What is wrong without stopping the server, by kind: `/health` says `degraded` and
    /// lists them ([`Shared::set_problem`]).
    problems: Mutex<std::collections::BTreeMap<String, String>>,
    /// The core thread's counters as of its last tick, for `/health` without the world lock.
    counts: Mutex<Option<(Instant, u64, cartomatic_fusion::world::WorldCounts)>>,
}

/// A publication cache to fetch again (the gap filler of [`crate::ingest`]).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Refetch {
    /// The cache of one advanced publisher: Zenoh reported samples missed from it.
    Publisher(zenoh::session::EntityGlobalId),
    /// Every observation cache of a robot: the loss audit ([`World::audit`]) found fewer of
    /// its observations than its status reports say it published.
    Robot(String),
    /// Every observation cache: the start-up re-sync, once the peer set has settled.
    All,
}

/// The object list as of the core's last tick, already serialised: `GET /api/v1/objects`
/// and the Zenoh queryable answer from it without touching the world lock, so their latency
/// does not depend on the ingest rate. At most one tick (100 ms) old.
#[derive(Debug)]
pub struct ObjectsSnapshot {
    /// When it was known to be current.
    pub checked: Instant,
    /// The objects, by id.
    pub objects: Arc<Vec<FusedObject>>,
    /// `{"objects": [...]}` as JSON.
    pub json: Arc<[u8]>,
    /// Its entity tag (`W/"<xxh3-64 of json>"`), computed once per snapshot: a poll of an
    /// unchanged list is a 304 without hashing 2 MB ([`crate::http`]'s `etag`).
    pub etag: Arc<str>,
}

/// The weak entity tag of a body: `W/"<xxh3-64, hex>"`. Weak, because the same tag stands for
/// the body compressed or not.
pub fn etag_of(body: &[u8]) -> String {
    format!("W/\"{:016x}\"", xxhash_rust::xxh3::xxh3_64(body))
}

impl Shared {
    /// Shared state around `world`; returns the receiving end of the ingest queue.
    pub fn new(world: World, admin_token: Option<String>) -> (Arc<Self>, flume::Receiver<Input>) {
        // Unbounded as a channel: the Zenoh callbacks must never block. A callback blocked on a
        // full queue holds the advanced subscriber's state lock, its history and recovery
        // queries then time out behind full links, and the publishers stall (seen under load).
        // Observations are bounded in bytes before they are sent (`crate::admission`: past
        // the bound they are dropped, not waited for); the depth is a metric, and the core
        // warns when it passes `[ingest].queue`.
        let (tx, rx) = flume::unbounded();
        let (events, _) = tokio::sync::broadcast::channel(4096);
        let (admin_applied, _) = tokio::sync::broadcast::channel(1024);
        let shared = Arc::new(Self {
            classes: Arc::clone(world.classes()),
            world: Mutex::new(world),
            metrics: Metrics::new(),
            admission: crate::admission::Admission::default(),
            events,
            input: tx,
            admin_token,
            ready: AtomicBool::new(false),
            active: AtomicBool::new(true),
            admin_applied,
            look: std::sync::RwLock::new(cartomatic_fusion::look::LookConfig::default()),
            started: Instant::now(),
            log_path: Mutex::new(None),
            snapshot: std::sync::RwLock::new(None),
            floorplan: std::sync::RwLock::new(cartomatic_fusion::floorplan::FloorPlan::bounds(
                &cartomatic_fusion::validate::ArenaBounds::default(),
            )),
            refetch: std::sync::OnceLock::new(),
            problems: Mutex::new(std::collections::BTreeMap::new()),
            counts: Mutex::new(None),
        });
        (shared, rx)
    }

    /// Publishes the objects and counters as of now (the core thread, each tick).
    pub fn set_counts(&self, objects: u64, counts: cartomatic_fusion::world::WorldCounts) {
        *self.counts.lock().unwrap_or_else(PoisonError::into_inner) =
            Some((Instant::now(), objects, counts));
    }

    /// The objects and counters of the core's last tick, if within `max_age`.
    pub fn counts(
        &self,
        max_age: std::time::Duration,
    ) -> Option<(u64, cartomatic_fusion::world::WorldCounts)> {
        self.counts
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .filter(|(t, _, _)| t.elapsed() <= max_age)
            .map(|(_, n, c)| (n, c))
    }

    /// Records whether the log is durable (the log thread, after each write and flush); the
    /// problem `log` says why not, and `cartomatic_log_durable` is 0 meanwhile.
    pub fn set_log_durable(&self, durable: bool, why: Option<String>) {
        self.metrics.log_durable.set(i64::from(durable));
        self.set_problem("log", if durable { None } else { why });
    }

    /// Why the log is not durable, if it is not.
    pub fn log_not_durable(&self) -> Option<String> {
        self.problems
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get("log")
            .cloned()
    }

    /// Reports a problem of kind `kind` (`Some`: what it is) or its end (`None`).
    pub fn set_problem(&self, kind: &str, what: Option<String>) {
        let mut p = self.problems.lock().unwrap_or_else(PoisonError::into_inner);
        match what {
            Some(w) => {
                p.insert(kind.to_owned(), w);
            }
            None => {
                p.remove(kind);
            }
        }
    }

    /// The current problems, as `kind: what`, in kind order.
    pub fn problems(&self) -> Vec<String> {
        self.problems
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .map(|(k, w)| format!("{k}: {w}"))
            .collect()
    }

    /// Asks for a cache refetch; dropped before Zenoh ingest has started (log replay).
    pub fn request_refetch(&self, what: Refetch) {
        if let Some(tx) = self.refetch.get() {
            let _ = tx.send(what);
        }
    }

    /// Installs the receiver of [`Shared::request_refetch`]; false if one already was.
    pub fn set_refetch(&self, tx: tokio::sync::mpsc::UnboundedSender<Refetch>) -> bool {
        self.refetch.set(tx).is_ok()
    }

    /// The world, locked. A panic while holding the lock does not poison it for readers: the
    /// world is only mutated by whole operations.
    pub fn world(&self) -> MutexGuard<'_, World> {
        self.world
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// True once the log has been replayed and live ingest runs.
    pub fn is_ready(&self) -> bool {
        self.ready.load(Ordering::Acquire)
    }

    /// Publishes the object list (`GET /api/v1/objects`) from each object's JSON, already
    /// serialised (the core tick serialises each object once for the list, the event stream
    /// and the log).
    pub fn set_snapshot_parts<B: AsRef<[u8]>>(
        &self,
        objects: Vec<FusedObject>,
        parts: &[B],
    ) -> Arc<Vec<FusedObject>> {
        // `{"objects":[a,b,...]}`: byte for byte what serde_json writes for the list.
        let len: usize = parts.iter().map(|p| p.as_ref().len() + 1).sum();
        let mut json = Vec::with_capacity(len + 16);
        json.extend_from_slice(br#"{"objects":["#);
        for (i, p) in parts.iter().enumerate() {
            if i > 0 {
                json.push(b',');
            }
            json.extend_from_slice(p.as_ref());
        }
        json.extend_from_slice(b"]}");
        let objects = Arc::new(objects);
        let snap = Arc::new(ObjectsSnapshot {
            checked: Instant::now(),
            objects: Arc::clone(&objects),
            etag: etag_of(&json).into(),
            json: json.into(),
        });
        *self
            .snapshot
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(snap);
        objects
    }

    /// Marks the snapshot current (the core thread, when nothing changed).
    pub fn touch_snapshot(&self) {
        let mut guard = self
            .snapshot
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(old) = guard.as_ref() {
            *guard = Some(Arc::new(ObjectsSnapshot {
                checked: Instant::now(),
                objects: Arc::clone(&old.objects),
                json: Arc::clone(&old.json),
                etag: Arc::clone(&old.etag),
            }));
        }
    }

    /// The snapshot if it was current within `max_age` (none when no core thread runs).
    pub fn snapshot(&self, max_age: std::time::Duration) -> Option<Arc<ObjectsSnapshot>> {
        let guard = self
            .snapshot
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        guard
            .as_ref()
            .filter(|s| s.checked.elapsed() <= max_age)
            .map(Arc::clone)
    }

    /// The objects now: the core's snapshot when current, else read from the world.
    pub fn current_objects(&self) -> Arc<Vec<FusedObject>> {
        match self.snapshot(SNAPSHOT_MAX_AGE) {
            Some(s) => Arc::clone(&s.objects),
            None => Arc::new(
                self.world()
                    .objects(&cartomatic_fusion::world::ObjectFilter::default()),
            ),
        }
    }

    /// How look requests are made.
    pub fn look_config(&self) -> cartomatic_fusion::look::LookConfig {
        self.look
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// Sets how look requests are made (`[look]`, at start).
    pub fn set_look_config(&self, cfg: cartomatic_fusion::look::LookConfig) {
        *self
            .look
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = cfg;
    }

    /// The look requests of the map now ([`cartomatic_fusion::look`]): its tentative and
    /// ambiguous objects, with the robot positions of their recent observations, against the
    /// floor plan. The world is locked only to copy those objects' recent observations.
    pub fn look_requests(
        &self,
        cfg: &cartomatic_fusion::look::LookConfig,
    ) -> cartomatic_proto::LookRequests {
        self.look_requests_of(&self.current_objects(), cfg)
    }

    /// [`Shared::look_requests`] of the world as it is now, not of the latest snapshot (up
    /// to [`SNAPSHOT_MAX_AGE`] old): for a caller that knows what the world has applied.
    pub fn look_requests_now(
        &self,
        cfg: &cartomatic_fusion::look::LookConfig,
    ) -> cartomatic_proto::LookRequests {
        let objects = self
            .world()
            .objects(&cartomatic_fusion::world::ObjectFilter::default());
        self.look_requests_of(&objects, cfg)
    }

    fn look_requests_of(
        &self,
        objects: &[FusedObject],
        cfg: &cartomatic_fusion::look::LookConfig,
    ) -> cartomatic_proto::LookRequests {
        let open: Vec<&FusedObject> = objects
            .iter()
            .filter(|o| cartomatic_fusion::look::wants_look(o, cfg))
            .collect();
        let (recent, exploration): (Vec<Vec<cartomatic_fusion::associate::Recent>>, _) = {
            let world = self.world();
            (
                open.iter()
                    .map(|o| world.object_raw(&o.id).map(|(_, r)| r).unwrap_or_default())
                    .collect(),
                world.exploration(),
            )
        };
        // Outside the world's lock: the next-best views take milliseconds. Their shares are
        // marked below, with the objects' viewpoints, from one set of way lengths.
        let mut explore = exploration
            .as_ref()
            .map(|e| e.coverage.targets(&e.walls))
            .unwrap_or_default();
        let objects_per_m2 = exploration
            .as_ref()
            .and_then(|e| e.objects_per_m2(objects.len()));
        let seen = recent.iter().map(|r| {
            r.iter()
                .filter_map(|r| r.decode())
                .map(|obs| [obs.robot_pose.position[0], obs.robot_pose.position[1]])
                .collect::<Vec<_>>()
        });
        let plan = self
            .floorplan
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        let mut requests = cartomatic_fusion::look::look_requests(
            open.into_iter().zip(seen),
            &plan.arena,
            &plan.walls,
            cfg,
        );
        if let Some(e) = &exploration {
            e.mark_nearest(
                explore
                    .iter_mut()
                    .chain(requests.iter_mut().flat_map(|r| r.viewpoints.iter_mut())),
            );
        }
        cartomatic_proto::LookRequests {
            requests,
            explore,
            objects_per_m2,
        }
    }

    /// Marks the server ready.
    pub fn set_ready(&self, ready: bool) {
        self.ready.store(ready, Ordering::Release);
    }

    /// Whether this server is the active one (always, unless `[failover]` made it a standby).
    pub fn is_active(&self) -> bool {
        self.active.load(Ordering::Acquire)
    }

    /// Marks the server active or standby.
    pub fn set_active(&self, active: bool) {
        self.active.store(active, Ordering::Release);
        self.metrics.active.set(i64::from(active));
    }
}

/// The ids of the objects a periodic output last sent, to tell the viewers which are gone.
#[derive(Debug, Default)]
pub struct SentIds(std::collections::BTreeSet<String>);

impl SentIds {
    /// Records `objects` as sent; returns the ids sent last time and missing now.
    pub fn removed_since(&mut self, objects: &[FusedObject]) -> Vec<String> {
        let now: std::collections::BTreeSet<String> =
            objects.iter().map(|o| o.id.clone()).collect();
        let removed = self.0.difference(&now).cloned().collect();
        self.0 = now;
        removed
    }
}

/// Oldest snapshot the HTTP handlers and the queryable serve; older means the core thread is
/// stalled, and they read the world instead. Under heavy load the core stretches its tick
/// (see `core`), so this is well above the 100 ms tick.
pub const SNAPSHOT_MAX_AGE: std::time::Duration = std::time::Duration::from_secs(1);

pub use cartomatic_zenoh::now_ns;
