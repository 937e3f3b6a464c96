//! The Zenoh side of the server: subscribers feeding the core thread, the objects queryable
//! and the updates publisher (design.md, Zenoh key space).
//!
//! - `cartomatic/v1/robots/*/observations`: a zenoh-ext *advanced subscriber* with history
//!   (late-joining publishers' caches are fetched, so a restarted server gets what it missed)
//!   and recovery (sample-miss detection by heartbeat, retransmission from the cache).
//! - `cartomatic/v1/robots/*/status`: a plain subscriber.
//! - `cartomatic/v1/robots/*/alive`: a liveliness subscriber with history: presence.
//! - `cartomatic/v1/server/objects`: a queryable answering the object list JSON
//!   (`{"objects": [...]}`, as `GET /api/v1/objects`).
//! - `cartomatic/v1/server/updates`: a `FusedObject` JSON put on each change (coalesced per
//!   core tick), and a delete with the object id as attachment when an object goes.
//! - `cartomatic/v1/server/admin`: each admin action applied (`AdminRecord` JSON).
//!
//! The queryable and the two publishers are the server's *outputs* ([`Outputs`]): only the
//! active server declares them ([`crate::failover`]). A standby subscribes to the active one's
//! admin actions (and applies them) and to its updates (remembering what it published, so that
//! on taking over it publishes exactly what changed since).
//!
//! Callbacks only copy the payload into the core queue. When the queue is full the callback
//! blocks, which makes Zenoh's reliable, blocking congestion control push back on the
//! publishers rather than drop.

use crate::admission::Admit;
use crate::service::{Input, ObjectEvent, Refetch, Shared, now_ns};
use cartomatic_fusion::validate::{Limits, Reason};
use cartomatic_fusion::world::ObjectFilter;
use cartomatic_proto::keys;
use cartomatic_zenoh::presets;
use std::sync::Arc;
use std::time::Instant;
use zenoh::Wait;
use zenoh::sample::SampleKind;
use zenoh_ext::{AdvancedPublisherBuilderExt, AdvancedSubscriberBuilderExt};

/// Errors of the Zenoh side.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// A Zenoh call failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
}

fn z(e: impl std::fmt::Display) -> IngestError {
    IngestError::Zenoh(e.to_string())
}

/// The live Zenoh entities; dropping it undeclares them.
#[allow(missing_debug_implementations)]
pub struct ZenohIngest {
    /// The session.
    pub session: zenoh::Session,
    _observations: Arc<std::sync::Mutex<Option<zenoh_ext::AdvancedSubscriber<()>>>>,
    resync: tokio::task::JoinHandle<()>,
    gap_filler: tokio::task::JoinHandle<()>,
    limits: Arc<Limits>,
    _status: zenoh::pubsub::Subscriber<()>,
    _alive: zenoh::pubsub::Subscriber<()>,
    _admin: zenoh::pubsub::Subscriber<()>,
    _updates_seen: zenoh::pubsub::Subscriber<()>,
    /// What the active server last published for each object, as seen from a standby.
    pub(crate) published: Arc<std::sync::Mutex<Published>>,
}

impl ZenohIngest {
    /// Fetches a publication cache again, as the server does on its own when Zenoh reports a
    /// miss or the loss audit finds a shortfall (see [`refetch_cache`]).
    pub async fn refetch_cache(
        &self,
        shared: &Arc<Shared>,
        what: &Refetch,
    ) -> Result<u64, IngestError> {
        refetch_cache(shared, &self.session, &self.limits, what).await
    }

    /// Stops the tasks and closes the session.
    pub async fn close(&self) {
        self.resync.abort();
        self.gap_filler.abort();
        let _ = self.session.close().await;
    }
}

fn send(shared: &Shared, input: Input) {
    // Blocks when the queue is full (back-pressure); fails only when the core has stopped.
    if shared.input.send(input).is_err() {
        tracing::debug!("core stopped; message dropped at shutdown");
    }
}

/// Objects list JSON, as served over HTTP.
pub fn objects_json(shared: &Shared) -> Vec<u8> {
    if let Some(s) = shared.snapshot(crate::service::SNAPSHOT_MAX_AGE) {
        return s.json.to_vec();
    }
    let objects = shared.world().objects(&ObjectFilter::default());
    serde_json::to_vec(&serde_json::json!({ "objects": objects })).unwrap_or_default()
}

/// An observation received on `key`, into the core queue (decoded and validated first), if
/// admitted ([`crate::admission`]: `live` ones pass their robot's share; a cache refetch's
/// only the queue's bound).
fn feed(shared: &Shared, limits: &Limits, key: &str, payload: &zenoh::bytes::ZBytes, live: bool) {
    let bytes = payload.len();
    let robot = keys::robot_of(key);
    if let Some(robot) = robot {
        let reason = match shared.admission.admit(robot, bytes, live) {
            Admit::Yes => None,
            Admit::RateLimited => Some(Reason::RateLimited),
            Admit::Overloaded => Some(Reason::Overloaded),
        };
        if let Some(reason) = reason {
            shared.metrics.received_observation();
            shared.metrics.reject(reason);
            return;
        }
    }
    // Copied out of Zenoh's buffers only once admitted.
    let input = Input::Observation {
        key: key.to_owned(),
        payload: payload.to_bytes().into_owned(),
        received_ns: now_ns(),
        received: Instant::now(),
    };
    let input = match crate::precheck::precheck(input, limits) {
        Input::Checked(mut p) => {
            // Admitted bytes only (a bad key was not admitted).
            p.1 = if robot.is_some() { bytes } else { 0 };
            Input::Checked(p)
        }
        other => other,
    };
    send(shared, input);
}

/// How long reported misses are gathered before the caches are fetched, so that a burst of
/// misses from one publisher costs one fetch.
const REFETCH_COALESCE: std::time::Duration = std::time::Duration::from_millis(300);
/// How long a cache refetch may take.
const REFETCH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Fills the gaps that Zenoh's own recovery gives up on, or never sees.
///
/// The advanced subscriber asks a publisher's cache for what it missed (on a heartbeat that
/// shows a gap), but when that query fails or times out, it delivers what it has and reports
/// the rest as *missed*; and a live sample that overtakes a late publisher's history query
/// makes it skip the older ones without a report. The agent's cache still holds them, so
/// the server fetches a cache again, in full, on each [`Refetch`] request: one from every miss
/// Zenoh reports (counted in `cartomatic_zenoh_samples_missed_total`) and one from the core's
/// loss audit ([`cartomatic_fusion::world::World::audit`]) when a robot's status reports more
/// observations than arrived. De-duplication drops what was already fused. Seen on the loaded
/// 2-core CI machine: one observation in 1,627 lost when the server started after the agents.
fn start_gap_filler(
    shared: &Arc<Shared>,
    session: &zenoh::Session,
    limits: &Arc<Limits>,
) -> tokio::task::JoinHandle<()> {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<Refetch>();
    if !shared.set_refetch(tx) {
        tracing::debug!("cache refetches already handled by an earlier ingest");
    }
    let (shared, session, limits) = (Arc::clone(shared), session.clone(), Arc::clone(limits));
    tokio::spawn(async move {
        while let Some(first) = rx.recv().await {
            tokio::time::sleep(REFETCH_COALESCE).await;
            let mut wanted = std::collections::HashSet::from([first]);
            while let Ok(w) = rx.try_recv() {
                wanted.insert(w);
            }
            for what in wanted {
                match refetch_cache(&shared, &session, &limits, &what).await {
                    Ok(n) => tracing::info!("refetched {n} observations ({what:?})"),
                    Err(e) => tracing::warn!("refetching a cache ({what:?}): {e}"),
                }
            }
        }
    })
}

/// A miss reported by Zenoh, which calls this with its state locked: count and hand over.
fn missed(shared: &Shared, miss: &zenoh_ext::Miss) {
    shared.metrics.samples_missed.inc_by(u64::from(miss.nb()));
    tracing::warn!(
        "Zenoh reported {} observation(s) missed from publisher {}/{}; fetching its cache again",
        miss.nb(),
        miss.source().zid(),
        miss.source().eid()
    );
    shared.request_refetch(Refetch::Publisher(miss.source()));
}

/// Fetches a publication cache in full (one advanced publisher's, or all of a robot's
/// observation caches) and feeds every observation in it to the core (de-duplication drops
/// what was already fused); returns how many were fed.
pub async fn refetch_cache(
    shared: &Arc<Shared>,
    session: &zenoh::Session,
    limits: &Arc<Limits>,
    what: &Refetch,
) -> Result<u64, IngestError> {
    shared.metrics.cache_refetches.inc();
    // A cache's queryable: `<publisher key>/@adv/pub/<zid>/<eid>/<meta or _>`.
    let selector = match what {
        Refetch::Publisher(source) => format!(
            "{}/@adv/pub/{}/{}/**",
            keys::ALL_OBSERVATIONS,
            source.zid(),
            source.eid()
        ),
        Refetch::Robot(robot) => format!("{}/@adv/pub/**", keys::observations(robot).map_err(z)?),
        Refetch::All => format!("{}/@adv/pub/**", keys::ALL_OBSERVATIONS),
    };
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    session
        .get(selector)
        // Zenoh drops the callback, and so the sender, when the query is finished.
        .callback(move |reply| {
            let _ = tx.send(reply);
        })
        .consolidation(zenoh::query::ConsolidationMode::None)
        .accept_replies(zenoh::query::ReplyKeyExpr::Any)
        .target(zenoh::query::QueryTarget::All)
        .timeout(REFETCH_TIMEOUT)
        .await
        .map_err(z)?;
    let all = zenoh::key_expr::KeyExpr::try_from(keys::ALL_OBSERVATIONS).map_err(z)?;
    let mut fed = 0;
    while let Some(reply) = rx.recv().await {
        if let Ok(sample) = reply.result()
            && all.intersects(sample.key_expr())
        {
            feed(
                shared,
                limits,
                sample.key_expr().as_str(),
                sample.payload(),
                false,
            );
            fed += 1;
        }
    }
    Ok(fed)
}

async fn observations_subscriber(
    shared: &Arc<Shared>,
    session: &zenoh::Session,
    limits: &Arc<Limits>,
    keys: &KeyDeclarer,
) -> Result<zenoh_ext::AdvancedSubscriber<()>, IngestError> {
    let s = Arc::clone(shared);
    let limits = Arc::clone(limits);
    let keys = keys.clone();
    let subscriber = session
        .declare_subscriber(keys::ALL_OBSERVATIONS)
        .history(presets::history())
        .recovery(presets::recovery())
        .subscriber_detection()
        .callback(move |sample| {
            // Decoded and validated here, on Zenoh's receive threads, in parallel with the
            // core thread, which then only applies and logs.
            keys.saw(sample.key_expr().as_str());
            feed(
                &s,
                &limits,
                sample.key_expr().as_str(),
                sample.payload(),
                true,
            );
        })
        .await
        .map_err(z)?;
    let s = Arc::clone(shared);
    subscriber
        .sample_miss_listener()
        .callback(move |miss| missed(&s, &miss))
        .background()
        .await
        .map_err(z)?;
    Ok(subscriber)
}

/// Declares each robot's observation key on the server's session, once, off the callback
/// thread. A wildcard subscriber otherwise has Zenoh compute the route of every sample afresh
/// (a concrete per-robot key never exists on the receiving side); with the key declared, the
/// route is cached: a plain sink went from about 90,000 to 435,000 samples/s of advanced
/// publishers on the 2-core machine.
#[derive(Clone)]
struct KeyDeclarer {
    seen: Arc<std::sync::Mutex<std::collections::HashSet<String>>>,
    tx: tokio::sync::mpsc::UnboundedSender<String>,
}

impl KeyDeclarer {
    fn new(session: &zenoh::Session) -> Self {
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<String>();
        let session = session.clone();
        tokio::spawn(async move {
            let mut declared = Vec::new();
            while let Some(key) = rx.recv().await {
                match session.declare_keyexpr(key.clone()).await {
                    Ok(k) => declared.push(k),
                    Err(e) => tracing::debug!("declaring {key}: {e}"),
                }
            }
        });
        Self {
            seen: Arc::new(std::sync::Mutex::new(std::collections::HashSet::new())),
            tx,
        }
    }

    fn saw(&self, key: &str) {
        let mut seen = self
            .seen
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        // Bounded: robot ids are validated later; keys past the 4,096th are not declared.
        if seen.len() < 4096 && !seen.contains(key) {
            seen.insert(key.to_owned());
            let _ = self.tx.send(key.to_owned());
        }
    }
}

/// How often the peer set is checked for new peers.
const PEER_POLL: std::time::Duration = std::time::Duration::from_millis(500);
/// How long the peer set must be stable before the history is fetched again.
const RESYNC_SETTLE: std::time::Duration = std::time::Duration::from_secs(1);

/// Declares everything on `session`.
///
/// Start-up history re-sync: the advanced subscriber fetches a publisher's cache when it
/// first detects it, but when whole sessions connect to a freshly (re)started server, a
/// publisher's liveliness token can arrive before the route to its cache, and that one query
/// then finds nothing. So during the first `resync_window` after start, whenever new peers have
/// appeared and the peer set has then been stable for [`RESYNC_SETTLE`], a second advanced
/// subscriber is declared, fetches every cache again and replaces the first (they overlap, so
/// nothing falls between); de-duplication drops what was already fused. After the window,
/// new publishers are found by the subscriber's late-publisher detection and gaps of known ones
/// by its heartbeat recovery. A zero window turns the re-sync off.
pub async fn start(
    shared: Arc<Shared>,
    session: zenoh::Session,
    limits: Limits,
    resync_window: std::time::Duration,
) -> Result<ZenohIngest, IngestError> {
    let limits = Arc::new(limits);
    let gap_filler = start_gap_filler(&shared, &session, &limits);
    // One for the session's life: the re-sync's subscriber takes over the keys the first one
    // declared. (A declarer per subscriber undeclared its keys with the subscriber it replaced,
    // while the agents' advanced publishers went on sending their heartbeats by the ids of
    // those declarations: Zenoh dropped each as "Received Data for unknown key_expr: Remote
    // resource N not found", one per robot every heartbeat.)
    let keys = KeyDeclarer::new(&session);
    let observations = Arc::new(std::sync::Mutex::new(Some(
        observations_subscriber(&shared, &session, &limits, &keys).await?,
    )));
    let resync = {
        let (shared, session, slot, limits, keys) = (
            Arc::clone(&shared),
            session.clone(),
            Arc::clone(&observations),
            Arc::clone(&limits),
            keys.clone(),
        );
        tokio::spawn(async move {
            let started = Instant::now();
            let mut seen = std::collections::BTreeSet::new();
            let mut pending = 0usize;
            let mut stable_since = Instant::now();
            while started.elapsed() < resync_window {
                tokio::time::sleep(PEER_POLL).await;
                let info = session.info();
                let mut now: Vec<String> = info.peers_zid().await.map(|z| z.to_string()).collect();
                now.extend(info.routers_zid().await.map(|z| z.to_string()));
                let fresh = now.into_iter().filter(|z| seen.insert(z.clone())).count();
                if fresh > 0 {
                    pending += fresh;
                    stable_since = Instant::now();
                    continue;
                }
                if pending == 0 || stable_since.elapsed() < RESYNC_SETTLE {
                    continue;
                }
                match observations_subscriber(&shared, &session, &limits, &keys).await {
                    Ok(sub) => {
                        let old = slot
                            .lock()
                            .unwrap_or_else(std::sync::PoisonError::into_inner)
                            .replace(sub);
                        // Undeclaring waits on Zenoh: not on a runtime worker.
                        let _ = tokio::task::spawn_blocking(move || drop(old)).await;
                        // And every cache read in full, past the advanced subscriber: its
                        // history can still skip samples that a live one overtakes (seen on
                        // the loaded CI machine: 10 of 1,627 observations of robots that
                        // published before the server started).
                        shared.request_refetch(Refetch::All);
                        tracing::info!(
                            "{pending} new Zenoh peer(s) since start: publication caches fetched again"
                        );
                        pending = 0;
                    }
                    Err(e) => tracing::warn!("history re-sync failed: {e}"),
                }
            }
        })
    };
    let s = Arc::clone(&shared);
    let status = session
        .declare_subscriber(keys::ALL_STATUS)
        .callback(move |sample| {
            send(
                &s,
                Input::Status {
                    key: sample.key_expr().as_str().to_owned(),
                    payload: sample.payload().to_bytes().into_owned(),
                    received_ns: now_ns(),
                },
            );
        })
        .await
        .map_err(z)?;
    let s = Arc::clone(&shared);
    let alive = session
        .liveliness()
        .declare_subscriber(keys::ALL_ALIVE)
        .history(true)
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            match keys::robot_of(key) {
                Some(robot) if keys::check_robot_id(robot).is_ok() => send(
                    &s,
                    Input::Alive {
                        robot_id: robot.to_owned(),
                        alive: sample.kind() == SampleKind::Put,
                    },
                ),
                _ => tracing::warn!("liveliness token on an unexpected key: {key}"),
            }
        })
        .await
        .map_err(z)?;
    let s = Arc::clone(&shared);
    let admin = session
        .declare_subscriber(keys::SERVER_ADMIN)
        .callback(move |sample| {
            // The active server's own actions come back to it: applied once, already.
            if s.is_active() {
                return;
            }
            match serde_json::from_slice::<cartomatic_fusion::records::AdminRecord>(
                &sample.payload().to_bytes(),
            ) {
                Ok(rec) => {
                    // Nobody waits for the answer: the active server answered its client.
                    let (reply, _) = tokio::sync::oneshot::channel();
                    send(
                        &s,
                        Input::Admin {
                            action: rec.action,
                            actor: format!("{} (from the active server)", rec.actor),
                            reply,
                        },
                    );
                }
                Err(e) => {
                    s.metrics.reject(Reason::InvalidJson);
                    tracing::warn!("admin action from the active server refused: {e}");
                }
            }
        })
        .await
        .map_err(z)?;
    let s = Arc::clone(&shared);
    let mirror = Arc::new(std::sync::Mutex::new(Published::default()));
    let m = Arc::clone(&mirror);
    let updates_seen = session
        .declare_subscriber(keys::SERVER_UPDATES)
        .callback(move |sample| {
            if !s.is_active() {
                m.lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .saw(&sample);
            }
        })
        .await
        .map_err(z)?;
    Ok(ZenohIngest {
        session,
        _observations: observations,
        resync,
        gap_filler,
        limits,
        _status: status,
        _alive: alive,
        _admin: admin,
        _updates_seen: updates_seen,
        published: mirror,
    })
}

/// The object updates another (the active) server published, by object id: what a client of
/// `cartomatic/v1/server/updates` now believes the map is.
#[derive(Debug, Default)]
pub(crate) struct Published(std::collections::HashMap<String, Vec<u8>>);

#[derive(serde::Deserialize)]
struct IdOnly {
    id: String,
}

impl Published {
    fn saw(&mut self, sample: &zenoh::sample::Sample) {
        match sample.kind() {
            SampleKind::Put => {
                let json = sample.payload().to_bytes().into_owned();
                if let Ok(o) = serde_json::from_slice::<IdOnly>(&json) {
                    self.0.insert(o.id, json);
                }
            }
            SampleKind::Delete => {
                if let Some(id) = sample
                    .attachment()
                    .and_then(|a| a.try_to_string().ok().map(|s| s.into_owned()))
                {
                    self.0.remove(&id);
                }
            }
        }
    }

    /// The changes that bring a client from what was published to `objects`: a put for each
    /// object whose JSON differs or was never published, a delete for each published one gone.
    fn catch_up(&mut self, objects: &[cartomatic_proto::FusedObject]) -> Vec<ObjectEvent> {
        let mut out = Vec::new();
        let mut now = std::collections::HashSet::new();
        for o in objects {
            now.insert(o.id.as_str());
            let json = serde_json::to_vec(o).unwrap_or_default();
            if self.0.get(&o.id) != Some(&json) {
                out.push(ObjectEvent::Updated(json.into()));
            }
        }
        let mut gone: Vec<&String> = self
            .0
            .keys()
            .filter(|id| !now.contains(id.as_str()))
            .collect();
        gone.sort();
        out.extend(gone.into_iter().map(|id| ObjectEvent::Removed(id.clone())));
        self.0.clear();
        out
    }
}

/// The outputs of the active server: the objects queryable, the updates publisher and the
/// admin-action publisher. Dropping them undeclares them.
#[allow(missing_debug_implementations)]
pub struct Outputs {
    _objects: zenoh::query::Queryable<()>,
    updates: tokio::task::JoinHandle<()>,
    admin: tokio::task::JoinHandle<()>,
    look: tokio::task::JoinHandle<()>,
}

impl Drop for Outputs {
    fn drop(&mut self) {
        self.updates.abort();
        self.admin.abort();
        self.look.abort();
    }
}

impl ZenohIngest {
    /// Declares the outputs on the session. First, the updates that bring the clients of
    /// `cartomatic/v1/server/updates` from what the previous active server published (as this
    /// one saw it as a standby) to this server's map; then every change as it comes.
    pub async fn declare_outputs(&self, shared: &Arc<Shared>) -> Result<Outputs, IngestError> {
        let session = &self.session;
        let s = Arc::clone(shared);
        let objects = session
            .declare_queryable(keys::SERVER_OBJECTS)
            .callback(move |query| {
                let body = objects_json(&s);
                if let Err(e) = query
                    .reply(keys::SERVER_OBJECTS, body)
                    .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                    .wait()
                {
                    tracing::warn!("objects query reply failed: {e}");
                }
            })
            .await
            .map_err(z)?;
        let publisher = session
            .declare_publisher(keys::SERVER_UPDATES)
            .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            .await
            .map_err(z)?;
        // Subscribed before the catch-up is computed: a change in between is sent twice at
        // worst, never missed.
        let mut events = shared.events.subscribe();
        let catch_up = {
            let objects = shared.current_objects();
            self.published
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .catch_up(&objects)
        };
        if !catch_up.is_empty() {
            tracing::info!(
                "{} updates to bring the clients up to this server's map",
                catch_up.len()
            );
        }
        let updates = tokio::spawn(async move {
            let put = |ev: &ObjectEvent| match ev {
                ObjectEvent::Updated(json) => publisher.put(json.to_vec()).into_future(),
                ObjectEvent::Removed(id) => {
                    publisher.delete().attachment(id.as_str()).into_future()
                }
            };
            for ev in &catch_up {
                if let Err(e) = put(ev).await {
                    tracing::warn!("update publish failed: {e}");
                }
            }
            loop {
                match events.recv().await {
                    Ok(ev) => {
                        if let Err(e) = put(&ev).await {
                            tracing::warn!("update publish failed: {e}");
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(n)) => {
                        tracing::warn!("updates publisher lagged: {n} changes skipped");
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
                }
            }
        });
        let admin_pub = session
            .declare_publisher(keys::SERVER_ADMIN)
            .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            .await
            .map_err(z)?;
        let mut applied = shared.admin_applied.subscribe();
        let admin = tokio::spawn(async move {
            loop {
                match applied.recv().await {
                    Ok(rec) => {
                        let json = serde_json::to_vec(&*rec).unwrap_or_default();
                        if let Err(e) = admin_pub.put(json).await {
                            tracing::warn!("admin action publish failed: {e}");
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(n)) => {
                        tracing::error!("{n} admin actions not passed on to the standby");
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
                }
            }
        });
        // The latest list is cached: a robot that joins (or a server that restarts under
        // running robots, with publisher detection) has it at once, not at the next period.
        // In `cartomatic-demo` real time, two robots of three started just after the server's
        // first list and went without one for a second, while the third chose at once. (A
        // cache needs sequence numbers: the miss detection's, without heartbeats, in lieu of
        // timestamping.)
        let look_pub = session
            .declare_publisher(keys::SERVER_LOOK_REQUESTS)
            .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            .cache(presets::cache(1))
            .sample_miss_detection(zenoh_ext::MissDetectionConfig::default())
            .publisher_detection()
            .await
            .map_err(z)?;
        let s = Arc::clone(shared);
        let period = s.look_config().period_s;
        let look = tokio::spawn(async move {
            if !(period > 0.0 && period.is_finite()) {
                // Only when asked (`Running::publish_look_requests`).
                return;
            }
            let mut tick = tokio::time::interval(std::time::Duration::from_secs_f64(period));
            loop {
                tick.tick().await;
                let s = Arc::clone(&s);
                let Ok(body) =
                    tokio::task::spawn_blocking(move || s.look_requests(&s.look_config())).await
                else {
                    continue;
                };
                let json = serde_json::to_vec(&body).unwrap_or_default();
                if let Err(e) = look_pub.put(json).await {
                    tracing::warn!("look requests publish failed: {e}");
                }
            }
        });
        Ok(Outputs {
            _objects: objects,
            updates,
            admin,
            look,
        })
    }
}
