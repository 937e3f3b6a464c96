//! The server's state: every accepted input applied in order (issue #6). Pure and
//! deterministic: the same sequence of [`World::ingest`], [`World::admin`] calls gives the
//! same objects with the same ids, which is how a restart rebuilds the state from the log.

use crate::associate::{AssociationConfig, Track, Tracker};
use crate::classes::ClassList;
use crate::dedup::{Dedup, Seen};
use crate::fusion::{FusionConfig, Likelihoods, decide, posterior};
use crate::records::AdminAction;
use cartomatic_proto::{
    ClassProbability, FusedObject, ObjectStatus, Observation, Pose, RobotStatus,
};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// Duplicate window per robot (frames) unless configured.
pub const DEFAULT_DEDUP_WINDOW: u64 = 16_384;

/// What happened to one observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ingested {
    /// Fused into the track with this id.
    Fused(u64),
    /// A repeat of an observation already fused.
    Duplicate,
    /// Older than its robot's duplicate window.
    Stale,
    /// On a wall of the floor plan ([`World::set_walls`]).
    OnWall,
}

/// An admin action that cannot be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AdminError {
    /// No such object.
    #[error("no object {0}")]
    NotFound(String),
    /// Not a class name.
    #[error("unknown class {0:?}")]
    UnknownClass(String),
    /// Merge of an object with itself.
    #[error("cannot merge {0} with itself")]
    SameObject(String),
}

/// A robot as the server knows it (`GET /api/v1/robots`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RobotInfo {
    /// Robot id.
    pub robot_id: String,
    /// Its liveliness token is present.
    pub online: bool,
    /// Last known pose (from its status or its last observation).
    pub pose: Option<Pose>,
    /// Last message from it (its own stamp, ns).
    pub last_seen_ns: u64,
    /// Observations fused from it.
    pub observations: u64,
    /// Duplicates of its observations dropped.
    pub duplicates: u64,
    /// Its last status report.
    pub status: Option<RobotStatus>,
}

/// Filters of `GET /api/v1/objects`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjectFilter {
    /// Only this class (resolved or hand-set).
    pub class: Option<String>,
    /// Only this status.
    pub status: Option<ObjectStatus>,
    /// Only objects at least this confident.
    pub min_confidence: Option<f64>,
}

impl ObjectFilter {
    /// Whether `o` passes.
    pub fn matches(&self, o: &FusedObject) -> bool {
        self.class
            .as_ref()
            .is_none_or(|c| o.class.as_ref() == Some(c))
            && self.status.is_none_or(|s| o.status == s)
            && self.min_confidence.is_none_or(|m| o.confidence >= m)
    }
}

/// Objects changed since the last [`World::take_changes`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Changes {
    /// Objects created or updated, by id order.
    pub updated: Vec<FusedObject>,
    /// Ids of objects gone (merged into another or deleted).
    pub removed: Vec<String>,
}

/// The server's configuration of the fusion core.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CoreConfig {
    /// Association parameters.
    pub association: AssociationConfig,
    /// Fusion parameters.
    pub fusion: FusionConfig,
    /// Duplicate window (frames per robot); 0 means [`DEFAULT_DEDUP_WINDOW`].
    pub dedup_window: u64,
    /// The class list ([`ClassList::resolve`]; the thesis's by default).
    pub classes: std::sync::Arc<ClassList>,
}

/// Object id as served: `obj-` and the track number.
pub fn object_id(track: u64) -> String {
    format!("obj-{track:06}")
}

/// Track number of an object id.
pub fn track_of(id: &str) -> Option<u64> {
    id.strip_prefix("obj-")?.parse().ok()
}

/// Counters of the state (for metrics and `/health`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct WorldCounts {
    /// Observations fused.
    pub fused: u64,
    /// Duplicates dropped.
    pub duplicates: u64,
    /// Stale observations dropped.
    pub stale: u64,
    /// Observations on a wall of the floor plan, refused.
    pub on_wall: u64,
    /// Track merges (automatic and admin).
    pub merges: u64,
    /// Admin actions applied.
    pub admin_actions: u64,
    /// Tracks by status: tentative, ambiguous, resolved.
    pub tentative: u64,
    /// Confirmed tracks with several classes possible.
    pub ambiguous: u64,
    /// Resolved tracks.
    pub resolved: u64,
}

/// The fused map and everything needed to extend it.
#[derive(Debug)]
pub struct World {
    cfg: CoreConfig,
    likelihoods: Likelihoods,
    tracker: Tracker,
    dedup: Dedup,
    robots: BTreeMap<String, RobotInfo>,
    dirty: BTreeSet<u64>,
    removed: Vec<u64>,
    counts: WorldCounts,
    walls: Vec<crate::floorplan::Wall>,
    audits: std::collections::HashMap<String, Audit>,
}

/// Shortest wait between two cache refetches of one robot asked by [`World::audit`]; it
/// doubles while the shortfall persists, up to [`AUDIT_BACKOFF_MAX`].
pub const AUDIT_BACKOFF_MIN: std::time::Duration = std::time::Duration::from_secs(2);
/// Longest wait between two cache refetches of one robot.
pub const AUDIT_BACKOFF_MAX: std::time::Duration = std::time::Duration::from_secs(300);

/// Per robot: what its last audited status report said it had published, and the refetch
/// back-off.
#[derive(Debug, Clone, Default)]
struct Audit {
    prev_published: Option<u64>,
    backoff: std::time::Duration,
    next_allowed: Option<std::time::Instant>,
}

impl World {
    /// An empty map.
    pub fn new(cfg: CoreConfig) -> Self {
        let window = if cfg.dedup_window == 0 {
            DEFAULT_DEDUP_WINDOW
        } else {
            cfg.dedup_window
        };
        Self {
            likelihoods: Likelihoods::new(&cfg.fusion, std::sync::Arc::clone(&cfg.classes)),
            tracker: Tracker::new(cfg.association.clone()),
            dedup: Dedup::new(window),
            robots: BTreeMap::new(),
            dirty: BTreeSet::new(),
            removed: Vec::new(),
            counts: WorldCounts::default(),
            walls: Vec::new(),
            audits: std::collections::HashMap::new(),
            cfg,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &CoreConfig {
        &self.cfg
    }

    /// The class list.
    pub fn classes(&self) -> &std::sync::Arc<ClassList> {
        &self.cfg.classes
    }

    /// Adds a model's calibration table (see [`crate::fusion`]).
    pub fn add_model(&mut self, model: &cartomatic_proto::model::ModelInfo) -> Result<(), String> {
        self.likelihoods.add_model(model, &self.cfg.fusion)
    }

    /// The floor plan's walls: observations within `[association].wall_margin_m` of a wall's
    /// surface are refused ([`Ingested::OnWall`]). Set before replaying a log, as the live
    /// server does, so that a replay decides the same.
    pub fn set_walls(&mut self, walls: Vec<crate::floorplan::Wall>) {
        self.walls = walls;
    }

    /// Whether `xy` lies within the wall margin of a wall's surface.
    fn on_wall(&self, xy: [f64; 2]) -> bool {
        let margin = self.cfg.association.wall_margin_m;
        margin > 0.0
            && self.walls.iter().any(|w| {
                crate::floorplan::distance_to_centreline(xy, w) - w.thickness / 2.0 < margin
            })
    }

    fn robot_entry(&mut self, id: &str) -> &mut RobotInfo {
        // The key is copied only for a new robot (this runs for every observation).
        if !self.robots.contains_key(id) {
            self.robots.insert(id.to_owned(), Self::new_robot(id));
        }
        match self.robots.get_mut(id) {
            Some(r) => r,
            None => unreachable!("inserted above"),
        }
    }

    fn new_robot(id: &str) -> RobotInfo {
        RobotInfo {
            robot_id: id.to_owned(),
            online: false,
            pose: None,
            last_seen_ns: 0,
            observations: 0,
            duplicates: 0,
            status: None,
        }
    }

    /// Applies one validated observation.
    pub fn ingest(&mut self, obs: &Observation) -> Ingested {
        self.ingest_with(obs, None)
    }

    /// [`World::ingest`] for an observation the caller gives away.
    pub fn ingest_owned(&mut self, obs: Observation) -> Ingested {
        self.ingest(&obs)
    }

    /// [`World::ingest`] of an observation decoded from `payload` (its JSON as received,
    /// validated), which is kept among the track's recent observations without a copy.
    pub fn ingest_payload(&mut self, obs: &Observation, payload: bytes::Bytes) -> Ingested {
        self.ingest_with(obs, Some(payload))
    }

    /// Without `payload`, the observation is serialised for the recent list, if it is fused.
    fn ingest_with(&mut self, obs: &Observation, payload: Option<bytes::Bytes>) -> Ingested {
        match self.dedup.insert(
            &obs.robot_id,
            obs.session,
            obs.frame_seq,
            obs.object_index,
            obs.stamp_ns,
        ) {
            Seen::New => {}
            Seen::Duplicate => {
                self.counts.duplicates += 1;
                self.robot_entry(&obs.robot_id).duplicates += 1;
                return Ingested::Duplicate;
            }
            Seen::Stale => {
                self.counts.stale += 1;
                return Ingested::Stale;
            }
        }
        if self.on_wall([obs.position[0], obs.position[1]]) {
            self.counts.on_wall += 1;
            return Ingested::OnWall;
        }
        let ll = self.likelihoods.log_likelihood(obs);
        // The robot's bookkeeping first, while the observation is still here (no copy of
        // its id): association always fuses it.
        let r = self.robot_entry(&obs.robot_id);
        r.observations += 1;
        if obs.stamp_ns >= r.last_seen_ns {
            r.last_seen_ns = obs.stamp_ns;
            r.pose = Some(obs.robot_pose.clone());
        }
        let payload = match payload {
            Some(p) => p,
            None if self.tracker.keeps_recent() => {
                serde_json::to_vec(obs).unwrap_or_default().into()
            }
            None => bytes::Bytes::new(),
        };
        let a = self.tracker.associate(obs, payload, &ll);
        self.counts.fused += 1;
        self.counts.merges += a.absorbed.len() as u64;
        self.dirty.insert(a.track);
        for gone in a.absorbed {
            self.dirty.remove(&gone);
            self.removed.push(gone);
        }
        Ingested::Fused(a.track)
    }

    /// Applies an admin action; returns the object it leaves (none for a delete).
    pub fn admin(&mut self, action: &AdminAction) -> Result<Option<FusedObject>, AdminError> {
        let find = |w: &Self, id: &str| {
            track_of(id)
                .filter(|t| w.tracker.get(*t).is_some())
                .ok_or_else(|| AdminError::NotFound(id.to_owned()))
        };
        let out = match action {
            AdminAction::SetClass { object_id, class } => {
                let t = find(self, object_id)?;
                let k = self
                    .cfg
                    .classes
                    .index(class)
                    .ok_or_else(|| AdminError::UnknownClass(class.clone()))?;
                if let Some(track) = self.tracker.get_mut(t) {
                    track.class_override = Some(k);
                }
                self.dirty.insert(t);
                Some(t)
            }
            AdminAction::Merge { keep, absorb } => {
                let (k, a) = (find(self, keep)?, find(self, absorb)?);
                if k == a {
                    return Err(AdminError::SameObject(keep.clone()));
                }
                self.tracker.merge(k, a);
                self.counts.merges += 1;
                self.dirty.remove(&a);
                self.removed.push(a);
                self.dirty.insert(k);
                Some(k)
            }
            AdminAction::Delete { object_id } => {
                let t = find(self, object_id)?;
                self.tracker.remove(t);
                self.dirty.remove(&t);
                self.removed.push(t);
                None
            }
        };
        self.counts.admin_actions += 1;
        Ok(out.and_then(|t| self.fused(t)))
    }

    /// Records a robot's status report.
    pub fn robot_status(&mut self, st: RobotStatus) {
        let r = self.robot_entry(&st.robot_id);
        if st.stamp_ns >= r.last_seen_ns {
            r.last_seen_ns = st.stamp_ns;
            if st.pose.is_some() {
                r.pose = st.pose.clone();
            }
        }
        r.status = Some(st);
    }

    /// The end-to-end loss check, run on each status report of a robot while the ingest queue
    /// is short: whether the robot's publication cache should be fetched again.
    ///
    /// A status report says how many observations the agent has published since it started
    /// (`observations_published`, one run = one session). If the previous report's count, a
    /// status period ago, is above the distinct observations the server has recorded for the
    /// robot's current run, some never arrived and Zenoh did not say so (its recovery can skip
    /// a gap silently, e.g. when a live sample overtakes a late publisher's history query).
    /// The answer is yes at most once per back-off, which starts at [`AUDIT_BACKOFF_MIN`],
    /// doubles while a shortfall remains (observations the server refuses before
    /// de-duplication, such as ones outside the arena, are never recorded, so a robot that
    /// sends them keeps a shortfall) and resets when there is none.
    pub fn audit(&mut self, robot: &str, published: u64, now: std::time::Instant) -> bool {
        let unique = self.dedup.unique(robot);
        let a = self.audits.entry(robot.to_owned()).or_default();
        match a.prev_published.replace(published) {
            Some(prev) if prev > unique => {
                if a.next_allowed.is_some_and(|t| now < t) {
                    return false;
                }
                a.backoff = if a.backoff.is_zero() {
                    AUDIT_BACKOFF_MIN
                } else {
                    (a.backoff * 2).min(AUDIT_BACKOFF_MAX)
                };
                a.next_allowed = Some(now + a.backoff);
                true
            }
            _ => {
                a.backoff = std::time::Duration::ZERO;
                a.next_allowed = None;
                false
            }
        }
    }

    /// Records a robot's liveliness token appearing or going.
    pub fn robot_alive(&mut self, robot_id: &str, alive: bool) {
        self.robot_entry(robot_id).online = alive;
    }

    fn fused_from(&self, t: &Track) -> FusedObject {
        let post = posterior(&t.evidence);
        let (mut status, best, mut confidence) =
            decide(&post, t.observations, t.confirmed(), &self.cfg.fusion);
        let classes = &self.cfg.classes;
        let mut class = best.map(|k| classes.name(k).to_owned());
        if let Some(k) = t.class_override {
            status = ObjectStatus::Resolved;
            class = Some(classes.name(k).to_owned());
            confidence = 1.0;
        }
        let mut candidates: Vec<ClassProbability> = classes
            .names()
            .iter()
            .zip(post.iter())
            .map(|(c, &p)| ClassProbability {
                class: c.clone(),
                probability: p,
            })
            .collect();
        candidates.sort_by(|a, b| b.probability.total_cmp(&a.probability));
        FusedObject {
            id: object_id(t.id),
            class,
            confidence,
            status,
            candidates,
            position: [t.mean.x, t.mean.y, t.mean.z],
            position_covariance: std::array::from_fn(|i| std::array::from_fn(|j| t.cov[(i, j)])),
            size: t.size(),
            observations: t.observations,
            robots: t.robots.clone(),
            first_seen_ns: t.first_seen_ns,
            last_seen_ns: t.last_seen_ns,
        }
    }

    /// One object by track number.
    pub fn fused(&self, track: u64) -> Option<FusedObject> {
        self.tracker.get(track).map(|t| self.fused_from(t))
    }

    /// One object by id, with its recent observations (oldest first).
    pub fn object(&self, id: &str) -> Option<(FusedObject, Vec<Observation>)> {
        let t = self.tracker.get(track_of(id)?)?;
        Some((
            self.fused_from(t),
            t.recent.iter().filter_map(|r| r.decode()).collect(),
        ))
    }

    /// Every object passing `filter`, by id.
    pub fn objects(&self, filter: &ObjectFilter) -> Vec<FusedObject> {
        self.tracker
            .ids()
            .into_iter()
            .filter_map(|id| self.tracker.get(id))
            .map(|t| self.fused_from(t))
            .filter(|o| {
                filter
                    .class
                    .as_ref()
                    .is_none_or(|c| o.class.as_ref() == Some(c))
                    && filter.status.is_none_or(|s| o.status == s)
                    && filter.min_confidence.is_none_or(|m| o.confidence >= m)
            })
            .collect()
    }

    /// Robots, by id.
    pub fn robots(&self) -> Vec<RobotInfo> {
        self.robots.values().cloned().collect()
    }

    /// Objects changed since the last call.
    pub fn take_changes(&mut self) -> Changes {
        let dirty = std::mem::take(&mut self.dirty);
        let removed = std::mem::take(&mut self.removed);
        Changes {
            updated: dirty.into_iter().filter_map(|t| self.fused(t)).collect(),
            removed: removed.into_iter().map(object_id).collect(),
        }
    }

    /// Changes since the last call, and the whole list, each object computed once: the tracks
    /// changed, the ids removed, and every object.
    pub fn take_dirty_and_objects(&mut self) -> (BTreeSet<u64>, Vec<String>, Vec<FusedObject>) {
        let dirty = std::mem::take(&mut self.dirty);
        let removed = std::mem::take(&mut self.removed);
        let all = self.objects(&ObjectFilter::default());
        (dirty, removed.into_iter().map(object_id).collect(), all)
    }

    /// Whether anything changed since the last [`World::take_changes`].
    pub fn has_changes(&self) -> bool {
        !self.dirty.is_empty() || !self.removed.is_empty()
    }

    /// Counters, with the tracks counted by status.
    pub fn counts(&self) -> WorldCounts {
        let mut c = self.counts;
        c.merges = c.merges.max(self.tracker.merges());
        for id in self.tracker.ids() {
            if let Some(o) = self.fused(id) {
                match o.status {
                    ObjectStatus::Tentative => c.tentative += 1,
                    ObjectStatus::Ambiguous => c.ambiguous += 1,
                    ObjectStatus::Resolved => c.resolved += 1,
                }
            }
        }
        c
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.tracker.len()
    }

    /// True with no object.
    pub fn is_empty(&self) -> bool {
        self.tracker.is_empty()
    }
}
