//! The server's state: every accepted input applied in order (issue #6). Pure and
//! deterministic: the same sequence of [`World::ingest`], [`World::admin`] calls gives the
//! same objects with the same ids, which is how a restart rebuilds the state from the log.

use crate::associate::{AssociationConfig, Recent, Track, Tracker};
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

/// A robot's pose nearer a wall's surface than this (m) is off by its localisation's error
/// (a robot's body is about that wide), and [`World::set_walls`]' line-of-sight check does not
/// trust it against that wall.
pub const SIGHT_CLEAR_M: f64 = 0.2;

/// What happened to one observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ingested {
    /// Fused into the track with this id.
    Fused(u64),
    /// A repeat of an observation already fused.
    Duplicate,
    /// Older than its robot's duplicate window.
    Stale,
    /// On a wall of the floor plan, or behind one as seen from its robot
    /// ([`World::set_walls`]).
    OnWall,
    /// A frame number further ahead of its run than any camera goes
    /// ([`crate::dedup::Seen::Jump`]).
    FrameJump,
    /// It would start a track past [`AssociationConfig::max_tracks`] or its robot's
    /// [`AssociationConfig::max_tracks_per_robot`].
    TrackCap,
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
    /// The log cannot be written: the action would not survive a restart (the server's
    /// answer; the world never gives it).
    #[error("the log is not durable: {0}")]
    NotDurable(String),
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
    /// Objects created or updated, in track order.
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

/// The id of an object first seen by observation `obs`: `obj-{robot_id}-{session, 8 hex
/// digits}-{frame_seq}-{object_index}`, e.g. `obj-r3-5f3a9c01-1042-2`.
///
/// Ids come from the identity of the track's first observation, not from the order tracks
/// were created in (issue #16, scenario 5): a replay that skips part of a file (a corrupt
/// chunk) numbers tracks differently, and an admin action logged later ("delete obj-000002")
/// would hit another object. An object whose first observation was itself lost gets another
/// id, so such an action finds nothing (counted as a bad record) instead of the wrong object.
/// The same identity twice (an agent without sessions restarting at frame 0) gets `~2`, `~3`.
pub fn first_observation_id(obs: &Observation) -> String {
    format!(
        "obj-{}-{:08x}-{}-{}",
        obs.robot_id, obs.session, obs.frame_seq, obs.object_index
    )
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
    /// Observations refused because they would start a track past a cap.
    pub track_cap: u64,
    /// Unconfirmed single-robot tracks dropped ([`AssociationConfig::tentative_expiry_s`]).
    pub expired: u64,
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
    /// Ids of the objects removed since the last [`World::take_changes`].
    removed: Vec<String>,
    counts: WorldCounts,
    walls: Vec<crate::floorplan::Wall>,
    /// What the robots' cameras have seen ([`World::set_coverage`]).
    coverage: Option<crate::coverage::Coverage>,
    /// The live occupancy map's wall mask, and how a grid becomes one.
    grid: Option<crate::wallgrid::WallGrid>,
    grid_params: crate::wallgrid::GridParams,
    audits: std::collections::HashMap<String, Audit>,
    /// Object id of each track ([`first_observation_id`]), and back.
    names: rustc_hash::FxHashMap<u64, String>,
    by_name: std::collections::HashMap<String, u64>,
    /// Tracks seen by one robot alone, with that robot, and how many each robot has
    /// ([`AssociationConfig::max_tracks_per_robot`]).
    solo: rustc_hash::FxHashMap<u64, String>,
    solo_tracks: BTreeMap<String, BTreeSet<u64>>,
}

/// How often (in a robot's fused observations) its stale unconfirmed tracks are looked for
/// ([`AssociationConfig::tentative_expiry_s`]).
pub const EXPIRY_EVERY: u64 = 256;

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
            coverage: None,
            grid: None,
            grid_params: crate::wallgrid::GridParams::default(),
            audits: std::collections::HashMap::new(),
            names: rustc_hash::FxHashMap::default(),
            by_name: std::collections::HashMap::new(),
            solo: rustc_hash::FxHashMap::default(),
            solo_tracks: BTreeMap::new(),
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
    /// surface, or behind a wall as seen from their robot, are refused ([`Ingested::OnWall`]).
    /// Set before replaying a log, as the live server does, so that a replay decides the same.
    pub fn set_walls(&mut self, walls: Vec<crate::floorplan::Wall>) {
        self.walls = walls;
    }

    /// Counts what the robots' cameras see of `arena` from their status poses
    /// ([`crate::coverage`]), for the look requests' explore targets. Set after the walls.
    pub fn set_coverage(
        &mut self,
        arena: crate::floorplan::ArenaRect,
        cfg: crate::coverage::CoverageConfig,
    ) {
        self.coverage = Some(crate::coverage::Coverage::new(arena, cfg));
    }

    /// What the explore targets are made from, copied so that they are computed without the
    /// world ([`Exploration::targets`]): the coverage, the walls and the robots' last
    /// positions. `None` when coverage is not counted.
    pub fn exploration(&self) -> Option<Exploration> {
        let coverage = self.coverage.clone()?;
        let any_online = self.robots.values().any(|r| r.online && r.pose.is_some());
        let robots = self
            .robots
            .values()
            .filter(|r| r.online || !any_online)
            .filter_map(|r| {
                r.pose
                    .as_ref()
                    .map(|p| (r.robot_id.clone(), [p.position[0], p.position[1]]))
            })
            .collect();
        Some(Exploration {
            coverage,
            walls: self.walls.clone(),
            robots,
        })
    }

    /// How an occupancy grid becomes a wall mask ([`World::set_occupancy`]). Set before
    /// replaying a log, as for [`World::set_walls`].
    pub fn set_grid_params(&mut self, params: crate::wallgrid::GridParams) {
        self.grid_params = params;
    }

    /// The mapping team's live occupancy map (issue #17): its walls, with the wall margin,
    /// refuse observations from now on ([`Ingested::OnWall`]), beside the floor plan's. Each
    /// map replaces the last; a refused map leaves the last in place. The server logs each
    /// map it applies, in order with the observations, so that a replay decides the same.
    pub fn set_occupancy(
        &mut self,
        grid: &crate::wallgrid::Occupancy<'_>,
    ) -> Result<&crate::wallgrid::WallGrid, crate::wallgrid::GridError> {
        let g = crate::wallgrid::WallGrid::new(
            grid,
            &self.grid_params,
            self.cfg.association.wall_margin_m,
        )?;
        Ok(self.grid.insert(g))
    }

    /// The wall mask of the last occupancy map applied, if any.
    pub fn wall_grid(&self) -> Option<&crate::wallgrid::WallGrid> {
        self.grid.as_ref()
    }

    /// Whether `xy`, seen from `from` (the robot's position), lies within the wall margin of a
    /// wall's surface (the floor plan's) or of a wall of the occupancy map, or behind a wall of
    /// the floor plan: no camera sees through a wall, so what is placed beyond one is a piece
    /// of it. An agent places an object behind its visible side
    /// (`cartomatic_perception::placement::visible_centre`), and a piece of a wall's corner,
    /// concave as seen from the room, went behind the arena's outer wall: 0.18 m beyond it, past
    /// the margin (the hard arena's seed 36, active, simulated clock). Objects seen through a
    /// door are seen through its gap. A robot whose pose lies within [`SIGHT_CLEAR_M`] of a
    /// wall is not where its pose says (its body is that wide), and its line of sight is not
    /// checked against that wall.
    fn on_wall(&self, xy: [f64; 2], from: [f64; 2]) -> bool {
        let margin = self.cfg.association.wall_margin_m;
        let surface = |p: [f64; 2], w: &crate::floorplan::Wall| {
            crate::floorplan::distance_to_centreline(p, w) - w.thickness / 2.0
        };
        (margin > 0.0
            && self.walls.iter().any(|w| {
                surface(xy, w) < margin
                    || (crate::look::crosses(w, from, xy) && surface(from, w) > SIGHT_CLEAR_M)
            }))
            || self.grid.as_ref().is_some_and(|g| g.contains(xy))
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
            Seen::Jump => return Ingested::FrameJump,
        }
        let from = obs.robot_pose.position;
        if self.on_wall([obs.position[0], obs.position[1]], [from[0], from[1]]) {
            self.counts.on_wall += 1;
            return Ingested::OnWall;
        }
        let ll = self.likelihoods.log_likelihood(obs);
        let payload = match payload {
            Some(p) => p,
            None if self.tracker.keeps_recent() => {
                serde_json::to_vec(obs).unwrap_or_default().into()
            }
            None => bytes::Bytes::new(),
        };
        // At a cap, the expired tracks go first. A sweep that removes nothing changes nothing,
        // and one that removes a track makes room, so the observation is fused and logged:
        // a replay, which sees only what was fused, sweeps at the same points.
        let mut may_create = self.may_create(&obs.robot_id);
        if !may_create {
            let solo_full =
                self.solo_len(&obs.robot_id) >= self.cfg.association.max_tracks_per_robot;
            if solo_full {
                let now = self.robot_now(&obs.robot_id, obs.stamp_ns);
                self.expire(&obs.robot_id, now);
            } else {
                let robots: Vec<String> = self.solo_tracks.keys().cloned().collect();
                for r in robots {
                    let now = self.robot_now(&r, if r == obs.robot_id { obs.stamp_ns } else { 0 });
                    self.expire(&r, now);
                }
            }
            may_create = self.may_create(&obs.robot_id);
        }
        let Some(a) = self.tracker.associate(obs, payload, &ll, may_create) else {
            self.counts.track_cap += 1;
            return Ingested::TrackCap;
        };
        let r = self.robot_entry(&obs.robot_id);
        r.observations += 1;
        if obs.stamp_ns >= r.last_seen_ns {
            r.last_seen_ns = obs.stamp_ns;
            r.pose = Some(obs.robot_pose.clone());
        }
        let (sweep, robot_now) = (r.observations.is_multiple_of(EXPIRY_EVERY), r.last_seen_ns);
        self.counts.fused += 1;
        self.joined(a.track, a.created, a.absorbed, obs);
        // Earlier views of this frame that left their track for this one (`swap_in_frame`).
        for m in a.moved {
            self.joined(m.track, m.created, m.absorbed, &m.observation);
        }
        if sweep {
            self.expire(&obs.robot_id, robot_now);
        }
        Ingested::Fused(a.track)
    }

    /// The map's side of `obs` joining `track` (started it if `created`), whose merges
    /// absorbed `absorbed`.
    fn joined(&mut self, track: u64, created: bool, absorbed: Vec<u64>, obs: &Observation) {
        self.counts.merges += absorbed.len() as u64;
        if !self.names.contains_key(&track) {
            self.name(track, obs);
        }
        if created {
            self.solo.insert(track, obs.robot_id.clone());
            self.solo_tracks
                .entry(obs.robot_id.clone())
                .or_default()
                .insert(track);
        }
        self.dirty.insert(track);
        for gone in absorbed {
            self.dirty.remove(&gone);
            let id = self.forget(gone);
            self.removed.push(id);
        }
        self.unsolo_if_shared(track);
    }

    /// Gives track `track`, started by `obs`, its id ([`first_observation_id`]).
    fn name(&mut self, track: u64, obs: &Observation) {
        let base = first_observation_id(obs);
        let mut id = base.clone();
        let mut n = 1;
        while self.by_name.contains_key(&id) {
            n += 1;
            id = format!("{base}~{n}");
        }
        self.by_name.insert(id.clone(), track);
        self.names.insert(track, id);
    }

    /// Stops counting `track` against its robot's [`AssociationConfig::max_tracks_per_robot`]
    /// once another robot has seen it.
    fn unsolo_if_shared(&mut self, track: u64) {
        let shared = self.tracker.get(track).is_some_and(|t| t.robots.len() > 1);
        if shared {
            self.unsolo(track);
        }
    }

    fn unsolo(&mut self, track: u64) {
        if let Some(r) = self.solo.remove(&track)
            && let Some(set) = self.solo_tracks.get_mut(&r)
        {
            set.remove(&track);
        }
    }

    /// Tracks `robot` alone saw.
    fn solo_len(&self, robot: &str) -> usize {
        self.solo_tracks.get(robot).map_or(0, BTreeSet::len)
    }

    /// Whether an observation of `robot` may start a track ([`AssociationConfig::max_tracks`],
    /// [`AssociationConfig::max_tracks_per_robot`]).
    fn may_create(&self, robot: &str) -> bool {
        self.tracker.len() < self.cfg.association.max_tracks
            && self.solo_len(robot) < self.cfg.association.max_tracks_per_robot
    }

    /// `robot`'s newest stamp, with `stamp_ns`.
    fn robot_now(&self, robot: &str, stamp_ns: u64) -> u64 {
        self.robots
            .get(robot)
            .map_or(0, |r| r.last_seen_ns)
            .max(stamp_ns)
    }

    /// Drops `robot`'s unconfirmed tracks it alone saw, not seen again for
    /// [`AssociationConfig::tentative_expiry_s`] of its own stamps up to `now_ns`.
    fn expire(&mut self, robot: &str, now_ns: u64) {
        let ttl = self
            .cfg
            .association
            .tentative_expiry_s
            .saturating_mul(1_000_000_000);
        if ttl == 0 {
            return;
        }
        let solo_frames = self.cfg.association.confirm_solo_frames;
        let Some(solo) = self.solo_tracks.get(robot) else {
            return;
        };
        // In track order, so that a replay removes (and reports) them in the same order.
        let gone: Vec<u64> = solo
            .iter()
            .copied()
            .filter(|t| {
                self.tracker.get(*t).is_some_and(|t| {
                    !t.confirmed(solo_frames)
                        && t.class_override.is_none()
                        && t.last_seen_ns.saturating_add(ttl) < now_ns
                })
            })
            .collect();
        for t in gone {
            self.tracker.remove(t);
            self.dirty.remove(&t);
            let id = self.forget(t);
            self.removed.push(id);
            self.counts.expired += 1;
        }
    }

    /// Drops track `track`'s id (merged away or deleted) and returns it.
    fn forget(&mut self, track: u64) -> String {
        self.unsolo(track);
        let id = self
            .names
            .remove(&track)
            .unwrap_or_else(|| format!("obj-track-{track}"));
        self.by_name.remove(&id);
        id
    }

    /// The id of track `track`.
    pub fn object_id(&self, track: u64) -> String {
        self.names
            .get(&track)
            .cloned()
            .unwrap_or_else(|| format!("obj-track-{track}"))
    }

    /// The track of object `id`.
    pub fn track_of(&self, id: &str) -> Option<u64> {
        self.by_name.get(id).copied()
    }

    /// Applies an admin action; returns the object it leaves (none for a delete).
    pub fn admin(&mut self, action: &AdminAction) -> Result<Option<FusedObject>, AdminError> {
        let find = |w: &Self, id: &str| {
            w.track_of(id)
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
                let id = self.forget(a);
                self.removed.push(id);
                self.unsolo_if_shared(k);
                self.dirty.insert(k);
                Some(k)
            }
            AdminAction::Delete { object_id } => {
                let t = find(self, object_id)?;
                self.tracker.remove(t);
                self.dirty.remove(&t);
                let id = self.forget(t);
                self.removed.push(id);
                None
            }
        };
        self.counts.admin_actions += 1;
        Ok(out.and_then(|t| self.fused(t)))
    }

    /// Records a robot's status report.
    pub fn robot_status(&mut self, st: RobotStatus) {
        let r = self.robot_entry(&st.robot_id);
        let mut fresh = None;
        if st.stamp_ns >= r.last_seen_ns {
            r.last_seen_ns = st.stamp_ns;
            if let Some(p) = &st.pose {
                r.pose = Some(p.clone());
                fresh = Some(([p.position[0], p.position[1]], p.yaw()));
            }
        }
        r.status = Some(st);
        if let (Some(c), Some((xy, yaw))) = (self.coverage.as_mut(), fresh) {
            c.look(xy, yaw, &self.walls);
        }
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

    /// The distinct observations of `robot`'s current run that reached the world (whatever
    /// became of them after de-duplication: fused, on a wall, past a cap).
    pub fn unique_observations(&self, robot: &str) -> u64 {
        self.dedup.unique(robot)
    }

    /// Records a robot's liveliness token appearing or going.
    pub fn robot_alive(&mut self, robot_id: &str, alive: bool) {
        self.robot_entry(robot_id).online = alive;
    }

    fn fused_from(&self, t: &Track) -> FusedObject {
        let post = posterior(&t.evidence);
        let (mut status, best, mut confidence) = decide(
            &post,
            t.observations,
            t.confirmed(self.cfg.association.confirm_solo_frames),
            &self.cfg.fusion,
        );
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
            id: self.object_id(t.id),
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
        let (o, recent) = self.object_raw(id)?;
        Some((o, recent.iter().filter_map(Recent::decode).collect()))
    }

    /// [`World::object`] with the recent observations as received, to decode once the world's
    /// lock is released (they are shared, not copied).
    pub fn object_raw(&self, id: &str) -> Option<(FusedObject, Vec<Recent>)> {
        let t = self.tracker.get(self.track_of(id)?)?;
        Some((self.fused_from(t), t.recent.iter().cloned().collect()))
    }

    /// Every object passing `filter`, by id (the order `GET /api/v1/objects` pages in).
    pub fn objects(&self, filter: &ObjectFilter) -> Vec<FusedObject> {
        let mut objects: Vec<FusedObject> = self
            .tracker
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
            .collect();
        objects.sort_unstable_by(|a, b| a.id.cmp(&b.id));
        objects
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
            removed,
        }
    }

    /// Changes since the last call, and the whole list, each object computed once: the ids
    /// of the objects changed, the ids removed, and every object.
    pub fn take_dirty_and_objects(&mut self) -> (BTreeSet<String>, Vec<String>, Vec<FusedObject>) {
        let dirty = std::mem::take(&mut self.dirty);
        let removed = std::mem::take(&mut self.removed);
        let all = self.objects(&ObjectFilter::default());
        let dirty = dirty.into_iter().map(|t| self.object_id(t)).collect();
        (dirty, removed, all)
    }

    /// Whether anything changed since the last [`World::take_changes`].
    pub fn has_changes(&self) -> bool {
        !self.dirty.is_empty() || !self.removed.is_empty()
    }

    /// A robot's drift as the association estimates it (`[association.drift]`; `None` when
    /// off or before its first observation).
    pub fn drift(&self, robot_id: &str) -> Option<&crate::drift::Drift> {
        self.tracker.drifts().get(robot_id)
    }

    /// Counters, without the tracks by status (which cost a posterior per track): the
    /// core thread adds those from the object list it builds anyway.
    pub fn counters(&self) -> WorldCounts {
        let mut c = self.counts;
        c.merges = c.merges.max(self.tracker.merges());
        c
    }

    /// Counters, with the tracks counted by status.
    pub fn counts(&self) -> WorldCounts {
        let mut c = self.counters();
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

/// A copy of what the explore targets are made from ([`World::exploration`]).
#[derive(Debug, Clone)]
pub struct Exploration {
    /// What the cameras have seen.
    pub coverage: crate::coverage::Coverage,
    /// The floor plan's walls.
    pub walls: Vec<crate::floorplan::Wall>,
    /// The online robots' last positions (every robot with a pose when none is online).
    pub robots: Vec<(String, [f64; 2])>,
}

impl Exploration {
    /// The coverage's explore targets ([`crate::coverage::Coverage::targets`]), each marked
    /// with the robot nearest to it: the robots' shares of what is left to explore. (Giving
    /// each robot a best target of its own first, distinct from the others', was tried: on
    /// the exploration model's 20 arenas, `cartomatic_demo::explore`, the fleet took 43 s to
    /// find 95 % of the objects against 37 s with the nearest robot's shares.)
    pub fn targets(&self) -> Vec<cartomatic_proto::Viewpoint> {
        let mut targets = self.coverage.targets(&self.walls);
        self.mark_nearest(&mut targets);
        targets
    }

    /// Marks each of `viewpoints` with the robot nearest to it, or none when no robot has a
    /// position. Nearest by the way there through the floor plan's doors
    /// ([`crate::coverage::Coverage::path_distances`], on the coverage grid), the straight
    /// line without walls or where the grid has no way (a viewpoint or a robot outside the
    /// arena, a closed room).
    ///
    /// Why the way and not the straight line: a robot on the other side of a wall is near in
    /// a straight line and far to drive. With straight lines, on `cartomatic-active`'s seed
    /// 26, the two robots that started in one room both drove on into the room south of it,
    /// through its one door, and the last objects, at the arena's east end, made 95 % right
    /// after 47 s; with the way there, after 25 s. On the demo's ten arenas of
    /// `cartomatic-active` (seeds 23–32, simulated clock), 95 % of the objects right after
    /// 32.4 s on average against 33.6 s; on the exploration model's 60 arenas
    /// (`cartomatic_demo::explore`), 34.1 s against 34.4 s to find 95 % of them, the slowest
    /// tenth 50 s against 55 s.
    pub fn mark_nearest<'a>(
        &self,
        viewpoints: impl IntoIterator<Item = &'a mut cartomatic_proto::Viewpoint>,
    ) {
        let fields: Vec<Vec<f64>> = if self.walls.is_empty() {
            Vec::new()
        } else {
            let blocked = self.coverage.blocked_steps(&self.walls);
            self.robots
                .iter()
                .map(|r| self.coverage.path_distances(r.1, &blocked))
                .collect()
        };
        for v in viewpoints {
            let cell = self.coverage.cell_of([v.x, v.y]);
            let way = |k: usize, p: &[f64; 2]| match (fields.get(k), cell) {
                (Some(field), Some(c)) if field[c].is_finite() => field[c],
                _ => (p[0] - v.x).hypot(p[1] - v.y),
            };
            v.nearest_robot = self
                .robots
                .iter()
                .enumerate()
                .min_by(|(a, ra), (b, rb)| way(*a, &ra.1).total_cmp(&way(*b, &rb.1)))
                .map(|(_, r)| r.0.clone());
        }
    }

    /// Objects per m² of the floor seen so far, for a map of `objects` objects: what an
    /// explore target's unseen floor is worth in objects to find. `None` before anything is
    /// seen.
    pub fn objects_per_m2(&self, objects: usize) -> Option<f64> {
        let seen = self.coverage.seen_m2();
        (seen > 0.0).then(|| objects as f64 / seen)
    }
}
