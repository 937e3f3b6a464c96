//! The core thread: the only writer of the world, and the only source of the log.
//!
//! It takes inputs from the ingest queue in batches (observations arrive already validated by
//! the Zenoh callbacks, see [`precheck`]), applies them to the [`World`] in arrival order under
//! one lock per batch, then hands them in that same order to the log thread, which writes the
//! MCAP file. Because the log order is the apply order, replaying the log ([`crate::replay`])
//! rebuilds the same world with the same object ids. Admin replies are sent only once the log
//! thread has flushed the action to the file.
//!
//! Every `tick` (100 ms, stretched under load so that building the object list costs at most a
//! tenth of the thread) it publishes the objects changed since the last tick on
//! [`Shared::events`] (one event per object however many observations it got: at 100,000
//! observations a second the stream stays readable); every `snapshot_period` (1 s) it logs the
//! changed objects on `/objects`, a `foxglove.SceneUpdate` on `/scene`, and flushes the log.

use crate::admission::{RobotMap, TokenBucket};
use crate::log::{Channel, LogError, LogWriter, frame_transform, log_message, scene_update};
use crate::precheck::{check, rejected};
use crate::queue::Checked;
use crate::service::{Input, ObjectEvent, Refetch, Shared, now_ns};
use cartomatic_fusion::records::AdminRecord;
use cartomatic_fusion::validate::{Limits, Reason, Rejection};
use cartomatic_fusion::world::{AdminError, Ingested, WorldCounts};
use cartomatic_proto::{FusedObject, ObjectStatus};
use prost::Message as _;
use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The loss audit runs on a status report only while at most this many messages wait in the
/// ingest queue.
const AUDIT_MAX_QUEUE: usize = 256;

/// Timing of the core thread.
#[derive(Debug, Clone)]
pub struct CoreOptions {
    /// Validation bounds.
    pub limits: Limits,
    /// Period of the change events.
    pub tick: Duration,
    /// Period of `/objects` and `/scene` snapshots in the log.
    pub snapshot_period: Duration,
    /// Most inputs applied under one lock.
    pub batch: usize,
    /// Queue depth above which the core warns (at most every 10 s).
    pub queue_warn: usize,
    /// `[log].rejected_bytes_per_s`: the `/rejected` channel's byte budget.
    pub rejected_bytes_per_s: u64,
}

impl Default for CoreOptions {
    fn default() -> Self {
        Self {
            limits: Limits::default(),
            tick: Duration::from_millis(100),
            snapshot_period: Duration::from_secs(1),
            batch: 512,
            queue_warn: 65_536,
            rejected_bytes_per_s: crate::log::LogConfig::default().rejected_bytes_per_s,
        }
    }
}

/// What the core thread did, returned when it stops.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CoreReport {
    /// Observations fused.
    pub fused: u64,
    /// Messages rejected (duplicates included).
    pub rejected: u64,
    /// Log write errors.
    pub log_errors: u64,
}

/// Log writes of one batch, in apply order.
enum Entry {
    Raw(Channel, u64, bytes::Bytes),
    Json(Channel, u64, serde_json::Value),
}

/// What the log thread is asked to do, in order.
enum LogMsg {
    /// A batch's entries, in order: one channel message per batch, not per observation.
    Entries(Vec<Entry>),
    /// Flush (and with `sync`, `fsync`), then run the callback with whether everything written
    /// since the last good flush is now on disk (admin replies, `Input::Flush`).
    Flush {
        sync: bool,
        then: Option<AfterFlush>,
    },
}

/// What runs once a flush is done, told whether the log is durable (`Err`: why not).
type AfterFlush = Box<dyn FnOnce(Result<(), String>) + Send>;

/// Batches waiting for the log thread at most.
const LOG_QUEUE_BATCHES: usize = 64;

/// The log writer on its own thread: the core thread only hands it entries, in apply order
/// (the MCAP write with zstd was a third of the core thread in the load benchmark).
struct LogSink {
    tx: flume::Sender<LogMsg>,
    handle: std::thread::JoinHandle<u64>,
}

impl LogSink {
    fn spawn(mut log: LogWriter, shared: Arc<Shared>) -> std::io::Result<Self> {
        // Bounded: a slow disk holds the core thread back, whose own queue is bounded in bytes
        // (`crate::admission`), instead of filling memory with batches.
        let (tx, rx) = flume::bounded::<LogMsg>(LOG_QUEUE_BATCHES);
        let handle = std::thread::Builder::new()
            .name("cartomatic-log".into())
            .spawn(move || {
                let mut errors = 0u64;
                // The first error since the last good flush: what that flush will report.
                let mut lost: Option<String> = None;
                let fail = |errors: &mut u64,
                            lost: &mut Option<String>,
                            what: &str,
                            err: &dyn std::fmt::Display| {
                    *errors += 1;
                    shared.metrics.log_errors.inc();
                    if errors.is_power_of_two() {
                        tracing::error!("MCAP log {what} failed ({errors} so far): {err}");
                    }
                    let message = format!("{what} failed: {err}");
                    shared.set_log_durable(false, Some(message.clone()));
                    lost.get_or_insert(message);
                };
                // After a flush (and sync): `Ok` if everything written since the last good flush
                // is on disk. A flush that works makes the log durable again from there on.
                let flushed = |lost: &mut Option<String>, r: &Result<(), LogError>| match r {
                    Ok(()) => {
                        shared.set_log_durable(true, None);
                        lost.take().map_or(Ok(()), Err)
                    }
                    Err(e) => Err(lost.clone().unwrap_or_else(|| e.to_string())),
                };
                loop {
                    match rx.recv_timeout(Duration::from_millis(200)) {
                        Ok(LogMsg::Entries(entries)) => {
                            for e in &entries {
                                let before = log.bytes_written();
                                let r = match e {
                                    Entry::Raw(ch, t, bytes) => log.write(*ch, *t, bytes),
                                    Entry::Json(ch, t, v) => match serde_json::to_vec(v) {
                                        Ok(bytes) => log.write(*ch, *t, &bytes),
                                        Err(err) => {
                                            tracing::warn!("log record not serialisable: {err}");
                                            Ok(())
                                        }
                                    },
                                };
                                match r {
                                    Ok(()) => shared
                                        .metrics
                                        .log_bytes
                                        .inc_by(log.bytes_written().saturating_sub(before)),
                                    Err(err) => {
                                        fail(&mut errors, &mut lost, "write", &err);
                                        0
                                    }
                                };
                            }
                        }
                        Ok(LogMsg::Flush { sync, then }) => {
                            let r = if sync { log.sync() } else { log.flush() };
                            if let Err(err) = &r {
                                fail(&mut errors, &mut lost, "flush", err);
                            }
                            let r = flushed(&mut lost, &r);
                            if let Some(f) = then {
                                f(r);
                            }
                        }
                        Err(flume::RecvTimeoutError::Timeout) => {
                            // Data waits at most `flush_period` for the OS and `fsync_period`
                            // for the disk; a log that failed is retried here until it works.
                            if lost.is_some() {
                                // Failing: try again (quietly: the failure was reported).
                                if log.flush().is_ok() {
                                    let _ = flushed(&mut lost, &Ok(()));
                                }
                            } else if let Err(err) =
                                log.maybe_flush().and_then(|()| log.maybe_sync())
                            {
                                fail(&mut errors, &mut lost, "flush", &err);
                            }
                        }
                        Err(flume::RecvTimeoutError::Disconnected) => break,
                    }
                }
                if let Err(err) = log.finish() {
                    fail(&mut errors, &mut lost, "finish", &err);
                }
                errors
            })?;
        Ok(Self { tx, handle })
    }
}

/// A tick's objects, with each one's JSON.
type TickObjects = (Arc<Vec<FusedObject>>, Vec<Arc<[u8]>>);

struct Core {
    shared: Arc<Shared>,
    log: Option<LogSink>,
    opts: CoreOptions,
    report: CoreReport,
    /// Tracks changed since the last log snapshot, and ids removed.
    snapshot_updated: BTreeSet<String>,
    snapshot_removed: Vec<String>,
    /// The last tick's objects, with each one's JSON (what the log snapshot writes).
    last_objects: Option<TickObjects>,
    last_tick: Instant,
    last_snapshot: Instant,
    snapshot_made: bool,
    /// Tracks by status (tentative, ambiguous, resolved) in the last object list built.
    by_status: [u64; 3],
    /// Per robot, the observations its last status said its cache evicted unseen.
    evicted: RobotMap<u64>,
    /// Per robot, its ingest latency histogram (looked up without allocating).
    latency: RobotMap<prometheus_client::metrics::histogram::Histogram>,
    last_queue_warn: Instant,
    last_build: Duration,
    /// The `/rejected` byte budget: `rejected_bytes_per_s`, bursts of one second's worth.
    rejected_budget: TokenBucket,
    /// Rejections not logged since the last warning about them.
    rejected_unlogged: u64,
    last_unlogged_warn: Instant,
}

impl Core {
    /// Records `robot`'s ingest latency (`cartomatic_robot_ingest_latency_seconds`).
    fn robot_latency(&mut self, robot: &str, seconds: f64) {
        if let Some(h) = self.latency.get(robot) {
            h.observe(seconds);
            return;
        }
        let h = self.shared.metrics.robot_latency(robot);
        h.observe(seconds);
        self.latency.insert(robot.to_owned(), h);
    }

    fn write_all(&mut self, entries: Vec<Entry>) {
        if let Some(log) = &self.log
            && !entries.is_empty()
        {
            let _ = log.tx.send(LogMsg::Entries(entries));
        }
    }

    /// Flushes (with `sync`, `fsync`s) the log, then runs `then` with whether it is durable
    /// (at once, durable, when there is no log).
    fn flush_log_then(&mut self, sync: bool, then: Option<AfterFlush>) {
        match &self.log {
            Some(log) => {
                if let Err(flume::SendError(LogMsg::Flush { then: Some(f), .. })) =
                    log.tx.send(LogMsg::Flush { sync, then })
                {
                    f(Err("the log writer stopped".to_owned()));
                }
            }
            None => {
                if let Some(f) = then {
                    f(Ok(()));
                }
            }
        }
    }

    fn flush_log(&mut self) {
        self.flush_log_then(false, None);
    }

    /// Applies one batch; returns false on shutdown.
    fn batch(&mut self, inputs: Vec<Input>) -> bool {
        let admitted: usize = inputs
            .iter()
            .map(|i| match i {
                Input::Checked(p) => p.1,
                _ => 0,
            })
            .sum();
        self.shared.admission.release(admitted);
        let checked: Vec<Checked> = inputs
            .into_iter()
            .map(|i| check(i, &self.opts.limits))
            .collect();
        let mut entries = Vec::with_capacity(checked.len());
        let mut replies = Vec::new();
        let mut flushes = Vec::new();
        let mut admin_done = false;
        let mut keep_running = true;
        {
            let shared = Arc::clone(&self.shared);
            let mut world = shared.world();
            for c in checked {
                match c {
                    Checked::Observation(obs, payload, received_ns, received) => {
                        shared.metrics.received_observation();
                        // Shared, not copied, by the track's recent list and the log.
                        let payload = bytes::Bytes::from(payload);
                        match world.ingest_payload(&obs, payload.clone()) {
                            Ingested::Fused(_) => {
                                self.report.fused += 1;
                                shared.metrics.accepted.inc();
                                let latency = received.elapsed().as_secs_f64();
                                shared.metrics.ingest_latency.observe(latency);
                                self.robot_latency(&obs.robot_id, latency);
                                entries.push(Entry::Raw(
                                    Channel::Observations,
                                    received_ns,
                                    payload,
                                ));
                            }
                            Ingested::Duplicate => {
                                self.report.rejected += 1;
                                shared.metrics.reject(Reason::Duplicate);
                            }
                            outcome @ (Ingested::Stale
                            | Ingested::OnWall
                            | Ingested::FrameJump
                            | Ingested::TrackCap) => {
                                let (reason, detail) = match outcome {
                                    Ingested::Stale => (
                                        Reason::Stale,
                                        format!(
                                            "frame {}: older than the window, or an earlier run",
                                            obs.frame_seq
                                        ),
                                    ),
                                    Ingested::FrameJump => (
                                        Reason::FrameJump,
                                        format!(
                                            "frame {}: further ahead of its run than {} frames/s",
                                            obs.frame_seq,
                                            cartomatic_fusion::dedup::MAX_FRAME_RATE_HZ
                                        ),
                                    ),
                                    Ingested::TrackCap => (
                                        Reason::TrackCap,
                                        "it would start a track past [association].max_tracks or \
                                         max_tracks_per_robot"
                                            .to_owned(),
                                    ),
                                    _ => (
                                        Reason::OnWall,
                                        "centroid on a wall of the floor plan or of the occupancy map".to_owned(),
                                    ),
                                };
                                self.report.rejected += 1;
                                shared.metrics.reject(reason);
                                let r = Rejection { reason, detail };
                                let key = cartomatic_proto::keys::observations(&obs.robot_id)
                                    .unwrap_or_default();
                                let rec = rejected(&key, &payload, received_ns, &r);
                                entries.push(Entry::Json(
                                    Channel::Rejected,
                                    received_ns,
                                    serde_json::to_value(rec).unwrap_or_default(),
                                ));
                            }
                        }
                    }
                    Checked::Status(st, payload, received_ns) => {
                        shared.metrics.received_status();
                        if let Some(pose) = &st.pose {
                            entries.push(Entry::Raw(
                                Channel::Tf,
                                received_ns,
                                frame_transform(&st.robot_id, pose, st.stamp_ns)
                                    .encode_to_vec()
                                    .into(),
                            ));
                        }
                        // What the robot says its cache lost in an outage is lost: recorded,
                        // and not asked for again (issue #16, scenario 10).
                        let seen = self.evicted.entry(st.robot_id.clone()).or_default();
                        if st.observations_evicted < *seen {
                            *seen = 0; // a new run of the agent
                        }
                        let newly = st.observations_evicted - *seen;
                        if newly > 0 {
                            *seen = st.observations_evicted;
                            shared.metrics.observations_lost.inc_by(newly);
                            tracing::warn!(
                                robot = %st.robot_id,
                                lost = st.observations_evicted,
                                "the robot's publication cache evicted {newly} more observations \
                                 before the server could take them: lost"
                            );
                        }
                        let recoverable = st
                            .observations_published
                            .saturating_sub(st.observations_evicted);
                        // The loss audit, only when the queue is short: a backed-up queue
                        // holds observations the status already counts.
                        if shared.input.len() <= AUDIT_MAX_QUEUE
                            && world.audit(&st.robot_id, recoverable, Instant::now())
                        {
                            tracing::warn!(
                                robot = %st.robot_id,
                                "fewer observations arrived than the robot reported published; \
                                 fetching its caches again"
                            );
                            shared.metrics.audit_refetches.inc();
                            shared.request_refetch(Refetch::Robot(st.robot_id.clone()));
                        }
                        world.robot_status(*st);
                        entries.push(Entry::Raw(
                            Channel::RobotStatus,
                            received_ns,
                            payload.into(),
                        ));
                    }
                    Checked::Rejected(rec, reason) => {
                        self.report.rejected += 1;
                        shared.metrics.reject(reason);
                        if rec.key.ends_with("/status") {
                            shared.metrics.received_status();
                        } else {
                            shared.metrics.received_observation();
                        }
                        let t = rec.received_ns;
                        let json = serde_json::to_vec(&rec).unwrap_or_default();
                        if self.rejected_budget.take(json.len() as f64) {
                            entries.push(Entry::Raw(Channel::Rejected, t, json.into()));
                        } else {
                            shared.metrics.rejected_unlogged.inc();
                            self.rejected_unlogged += 1;
                            if self.last_unlogged_warn.elapsed() >= Duration::from_secs(10) {
                                tracing::warn!(
                                    "{} rejected messages not written to /rejected: over \
                                     [log].rejected_bytes_per_s = {} (counted by reason in \
                                     cartomatic_messages_rejected_total)",
                                    self.rejected_unlogged,
                                    self.opts.rejected_bytes_per_s
                                );
                                self.rejected_unlogged = 0;
                                self.last_unlogged_warn = Instant::now();
                            }
                        }
                    }
                    Checked::Alive(robot, alive) => {
                        world.robot_alive(&robot, alive);
                        let online = world.robots().iter().filter(|r| r.online).count();
                        shared
                            .metrics
                            .robots_online
                            .set(i64::try_from(online).unwrap_or(i64::MAX));
                        let t = now_ns();
                        let text = if alive { "online" } else { "offline" };
                        entries.push(Entry::Raw(
                            Channel::Log,
                            t,
                            log_message(2, "presence", &format!("robot {robot} {text}"), t)
                                .encode_to_vec()
                                .into(),
                        ));
                    }
                    Checked::Admin(action, actor, reply) => {
                        // A log known to fail would lose the action: refused, not applied.
                        if self.log.is_some()
                            && let Some(why) = shared.log_not_durable()
                        {
                            tracing::warn!(%actor, ?action, "admin action refused: log not durable");
                            let _ = reply
                                .send(Err(AdminError::NotDurable(format!("not applied: {why}"))));
                            continue;
                        }
                        let result = world.admin(&action);
                        let t = now_ns();
                        match &result {
                            Ok(_) => {
                                tracing::info!(%actor, ?action, "admin action applied");
                                let rec = AdminRecord {
                                    stamp_ns: t,
                                    actor,
                                    action,
                                };
                                // For a standby to apply too ([`crate::failover`]); nobody
                                // listens unless this server is active.
                                let _ = shared.admin_applied.send(Arc::new(rec.clone()));
                                entries.push(Entry::Json(
                                    Channel::Admin,
                                    t,
                                    serde_json::to_value(rec).unwrap_or_default(),
                                ));
                                admin_done = true;
                            }
                            Err(e) => tracing::info!(%actor, ?action, "admin action refused: {e}"),
                        }
                        replies.push((reply, result));
                    }
                    Checked::WallMap(record, received_ns) => {
                        match world.set_occupancy(&record.occupancy()) {
                            Ok(grid) => {
                                shared.metrics.wall_maps.inc();
                                let (w, h) = grid.size();
                                let text = format!(
                                    "occupancy map {w}×{h} at {} m applied as the wall mask: \
                                     {} wall cells",
                                    record.resolution,
                                    grid.wall_cells()
                                );
                                tracing::info!("{text}");
                                entries.push(Entry::Json(
                                    Channel::WallMap,
                                    received_ns,
                                    serde_json::to_value(&*record).unwrap_or_default(),
                                ));
                                entries.push(Entry::Raw(
                                    Channel::Log,
                                    received_ns,
                                    log_message(2, "wall_map", &text, received_ns)
                                        .encode_to_vec()
                                        .into(),
                                ));
                            }
                            Err(e) => {
                                tracing::warn!("occupancy map refused: {e}");
                                shared.metrics.refuse_wall_map(e.kind());
                            }
                        }
                    }
                    Checked::Flush(done) => flushes.push(done),
                    Checked::Shutdown => {
                        keep_running = false;
                        break;
                    }
                }
            }
        }
        self.write_all(entries);
        if admin_done {
            // An acknowledged admin action is on disk (`fsync`ed): the replies go after; if
            // the log could not make it durable, they say so (503), though it was applied.
            self.flush_log_then(
                true,
                Some(Box::new(move |durable: Result<(), String>| {
                    for (reply, result) in replies {
                        let result = match (&durable, result) {
                            (Err(why), Ok(_)) => Err(AdminError::NotDurable(format!(
                                "applied, but not on disk: {why}"
                            ))),
                            (_, r) => r,
                        };
                        let _ = reply.send(result);
                    }
                })),
            );
        } else {
            for (reply, result) in replies {
                let _ = reply.send(result);
            }
        }
        if !flushes.is_empty() {
            self.tick(true);
            self.snapshot(true);
            self.flush_log_then(
                false,
                Some(Box::new(move |_| {
                    for done in flushes {
                        let _ = done.send(());
                    }
                })),
            );
        }
        keep_running
    }

    /// Publishes the changes since the last tick.
    fn tick(&mut self, force: bool) {
        // The period stretches so that building the object list costs at most a tenth of this
        // thread: at 100 robots × 1,000 objects a build takes tens of ms.
        let period = self.opts.tick.max(self.last_build * 9);
        if !force && self.last_tick.elapsed() < period {
            return;
        }
        self.last_tick = Instant::now();
        let (dirty, removed, all, counters, len) = {
            let mut world = self.shared.world();
            let (counters, len) = (world.counters(), world.len() as u64);
            if world.has_changes() || !self.snapshot_made {
                let (dirty, removed, all) = world.take_dirty_and_objects();
                (dirty, removed, Some(all), counters, len)
            } else {
                (BTreeSet::new(), Vec::new(), None, counters, len)
            }
        };
        match all {
            // Serialised outside the world lock, each object once: the list, the events and
            // the log snapshot share the bytes.
            Some(objects) => {
                // Tracks by status from the list just built (`World::counts` would compute
                // every posterior again).
                let mut by_status = [0u64; 3];
                for o in &objects {
                    by_status[match o.status {
                        ObjectStatus::Tentative => 0,
                        ObjectStatus::Ambiguous => 1,
                        ObjectStatus::Resolved => 2,
                    }] += 1;
                }
                self.by_status = by_status;
                let [tentative, ambiguous, resolved] = by_status;
                self.shared
                    .metrics
                    .set_tracks(tentative, ambiguous, resolved);
                let parts: Vec<Arc<[u8]>> = objects
                    .iter()
                    .map(|o| serde_json::to_vec(o).unwrap_or_default().into())
                    .collect();
                for (o, json) in objects.iter().zip(&parts) {
                    if dirty.contains(&o.id) {
                        self.snapshot_updated.insert(o.id.clone());
                        let _ = self
                            .shared
                            .events
                            .send(Arc::new(ObjectEvent::Updated(Arc::clone(json))));
                    }
                }
                let snap = self.shared.set_snapshot_parts(objects, &parts);
                self.last_objects = Some((snap, parts));
                self.snapshot_made = true;
            }
            None => self.shared.touch_snapshot(),
        }
        let [tentative, ambiguous, resolved] = self.by_status;
        self.shared.set_counts(
            len,
            WorldCounts {
                tentative,
                ambiguous,
                resolved,
                ..counters
            },
        );
        for id in removed {
            self.snapshot_updated.remove(&id);
            self.snapshot_removed.push(id.clone());
            let _ = self.shared.events.send(Arc::new(ObjectEvent::Removed(id)));
        }
        self.last_build = self.last_tick.elapsed();
        let depth = self.shared.input.len();
        self.shared
            .metrics
            .queue_depth
            .set(i64::try_from(depth).unwrap_or(i64::MAX));
        if depth > self.opts.queue_warn && self.last_queue_warn.elapsed() > Duration::from_secs(10)
        {
            self.last_queue_warn = Instant::now();
            tracing::warn!("ingest queue at {depth} messages: the core thread is falling behind");
        }
    }

    /// Logs the objects changed since the last snapshot and flushes.
    fn snapshot(&mut self, force: bool) {
        if !force && self.last_snapshot.elapsed() < self.opts.snapshot_period {
            return;
        }
        self.last_snapshot = Instant::now();
        let t = now_ns();
        // The latest version of each object changed since the last snapshot, by id, from
        // the last tick (which ran just before: `run` ticks, then snapshots).
        let changed = std::mem::take(&mut self.snapshot_updated);
        let removed = std::mem::take(&mut self.snapshot_removed);
        let mut updated = Vec::new();
        let mut entries = Vec::new();
        if let Some((objects, parts)) = &self.last_objects
            && !changed.is_empty()
        {
            for (o, json) in objects.iter().zip(parts) {
                if changed.contains(&o.id) {
                    updated.push(o);
                    let bytes = bytes::Bytes::from_owner(Arc::clone(json));
                    entries.push(Entry::Raw(Channel::Objects, t, bytes));
                }
            }
        }
        if !updated.is_empty() || !removed.is_empty() {
            let scene = scene_update(
                updated.iter().copied(),
                &removed,
                t,
                &self.opts.limits.classes,
            );
            entries.push(Entry::Raw(Channel::Scene, t, scene.encode_to_vec().into()));
            self.write_all(entries);
        }
        self.flush_log();
    }
}

/// Runs the core loop on the calling thread until [`Input::Shutdown`] or until every sender
/// is gone; finishes the log.
pub fn run(
    shared: Arc<Shared>,
    rx: flume::Receiver<Input>,
    log: Option<LogWriter>,
    opts: CoreOptions,
) -> CoreReport {
    if let Some(l) = &log {
        *shared
            .log_path
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(l.path().to_owned());
    }
    let log = log.and_then(|l| match LogSink::spawn(l, Arc::clone(&shared)) {
        Ok(sink) => Some(sink),
        Err(e) => {
            tracing::error!("cannot start the log thread: {e}; running without a log");
            None
        }
    });
    let mut core = Core {
        shared,
        log,
        report: CoreReport::default(),
        snapshot_updated: BTreeSet::new(),
        snapshot_removed: Vec::new(),
        last_objects: None,
        last_tick: Instant::now(),
        last_snapshot: Instant::now(),
        snapshot_made: false,
        by_status: [0; 3],
        evicted: RobotMap::default(),
        latency: RobotMap::default(),
        last_queue_warn: Instant::now(),
        last_build: Duration::ZERO,
        rejected_budget: TokenBucket::new(
            opts.rejected_bytes_per_s as f64,
            opts.rejected_bytes_per_s as f64,
        ),
        rejected_unlogged: 0,
        last_unlogged_warn: Instant::now()
            .checked_sub(Duration::from_secs(10))
            .unwrap_or_else(Instant::now),
        opts,
    };
    loop {
        let wait = core
            .opts
            .tick
            .max(core.last_build * 9)
            .saturating_sub(core.last_tick.elapsed());
        let first = match rx.recv_timeout(wait.max(Duration::from_millis(1))) {
            Ok(i) => Some(i),
            Err(flume::RecvTimeoutError::Timeout) => None,
            Err(flume::RecvTimeoutError::Disconnected) => break,
        };
        let mut running = true;
        if let Some(first) = first {
            let mut inputs = Vec::with_capacity(core.opts.batch);
            inputs.push(first);
            while inputs.len() < core.opts.batch {
                match rx.try_recv() {
                    Ok(i) => inputs.push(i),
                    Err(_) => break,
                }
            }
            running = core.batch(inputs);
        }
        core.tick(false);
        core.snapshot(false);
        if !running {
            break;
        }
    }
    core.tick(true);
    core.snapshot(true);
    if let Some(log) = core.log.take() {
        drop(log.tx);
        core.report.log_errors += log.handle.join().unwrap_or(1);
    }
    core.report
}

/// Starts [`run`] on its own thread.
pub fn spawn(
    shared: Arc<Shared>,
    rx: flume::Receiver<Input>,
    log: Option<LogWriter>,
    opts: CoreOptions,
) -> std::io::Result<std::thread::JoinHandle<CoreReport>> {
    std::thread::Builder::new()
        .name("cartomatic-core".into())
        .spawn(move || run(shared, rx, log, opts))
}
