//! Association: which observations are the same object (issue #6). Pure.
//!
//! A track keeps its position in information form (`Σ Rᵢ⁻¹`, `Σ Rᵢ⁻¹ xᵢ`), so its mean and
//! covariance do not depend on the order in which the same observations arrive. Each
//! observation's covariance `Rᵢ` is the agent's `position_covariance` plus a *viewpoint* term
//! in the floor plane, `(view_factor · wᵢ)²`, where `wᵢ` is the object's second principal
//! extent (a robust footprint width: the first is often the height): the centroid of the
//! visible surface moves with the viewpoint by up to about `0.64 r` for a cylinder seen from
//! one side (thesis §2.1 segments only what the camera sees), so views from opposite sides of
//! one object differ by more than the sensor noise says.
//!
//! An observation joins the track that minimises `d² − 2a`, where `d²` is the Mahalanobis
//! distance in the floor plane with innovation covariance `P + R` (gated at `gate_chi2`,
//! 99.7 % for 2 degrees of freedom, and at `max_gate_radius_m`), and `a` is the class affinity
//! ([`crate::fusion::class_affinity`]); a track whose posterior makes the observation's set
//! `e^class_veto` times less likely than a new object does is not a candidate, which keeps close
//! objects of different classes apart. At most one observation per track from one frame: two
//! objects of the same frame are two objects; a later view of the frame that a track explains
//! better than the earlier view that took it takes it back, when that lowers the two views'
//! summed cost (`swap_in_frame`). With no candidate a new track starts.
//!
//! A uniform grid of `cell_m` ≥ `max_gate_radius_m` indexes the tracks, so an observation
//! looks at 9 cells whatever the map size. After each update, tracks that have converged onto
//! the updated one (within the gate of each other, compatible classes, never seen in one frame)
//! merge into the older one, and so do pieces of one object that the gate keeps apart: two
//! footprints over each other (`overlap_merge`), two tracks sure of one class
//! (`same_class_merge`), a face or a sliver never seen in one frame with the object it
//! agrees with (`piece_merge`), and two tracks of one class that one view of that class holds
//! (`span_merge`).

use crate::drift::{Drift, DriftConfig};
use crate::fusion::{ClassVector, log_sum_exp, posterior};
use cartomatic_proto::Observation;
use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};
use std::cell::OnceCell;
use std::collections::{HashMap, VecDeque};

/// The `[association]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssociationConfig {
    /// Gate on the squared Mahalanobis distance in the floor plane (χ²₂ 99.7 % = 11.83).
    pub gate_chi2: f64,
    /// Never associate farther than this (m).
    pub max_gate_radius_m: f64,
    /// Viewpoint spread as a share of the object's footprint width.
    pub view_factor: f64,
    /// Floor on each observation's position standard deviation (m).
    pub min_sigma_m: f64,
    /// An observation whose candidate set a track explains `e^class_veto` times worse than a
    /// new object does is not associated with it (ln 100).
    pub class_veto: f64,
    /// Spatial-index cell (m); raised to `max_gate_radius_m` if smaller.
    pub cell_m: f64,
    /// Recent observations kept per track (for `GET /api/v1/objects/{id}`).
    pub recent_observations: usize,
    /// Merge tracks that converge onto one object.
    pub merge: bool,
    /// With a floor plan: observations whose centroid lies within this distance of a wall's
    /// surface are pieces of the building, not objects, and are refused (m). Segmentation
    /// leaves short wall pieces at the image borders; in the simulated arena their centroids
    /// lie within 0.08 m of the wall surface, and those of objects standing against a wall at
    /// least 0.2 m from it (`cartomatic-demo`, seed 7: 509 of 513 pieces within 0.08 m, none of
    /// 1,875 object views within 0.15 m).
    pub wall_margin_m: f64,
    /// Two tracks closer than this share of the wider one's footprint width merge: objects
    /// stand apart on the floor, so their centroids cannot be that close (a chair seen as two
    /// pieces, or split in two tracks by an early class mistake, is one chair). Two tracks
    /// seen in one frame that two classes explain must also have overlapping footprints
    /// ([`OVERLAP_TOUCH`]): objects that touch. 0 turns it off. 0.8: in `cartomatic-demo` (3
    /// robots, seeds 7 to 10) 0.5 left 8 duplicate chairs and boxes and 0.8 one; two objects of the arena
    /// (footprint circles 0.3 m apart) are never that close, and neither are the red ball and
    /// the orange cylinder 0.3 m apart of the fusion tests (0.8 × 0.27 m).
    pub overlap_merge: f64,
    /// Two tracks whose posteriors both put more than [`SAME_CLASS_SURE`] on one class merge
    /// when closer than this share of the longer one's longest extent: pieces of one chair
    /// (its seat and legs in some frames, its backrest in others) that `overlap_merge`, with
    /// the footprint's narrower width, keeps apart where objects touch. Two objects of one
    /// class standing side by side are at least their width apart. 0 turns it off. 0.7: on
    /// the hard arena (`cartomatic-demo --hard --robots 3 --objects 60 --duration 30
    /// --background --active --lockstep`, seeds 23–27) duplicates 6 → 1 with 265 of 300 true
    /// objects found (266 without); 0.6: 3 duplicates, 266 found; 0.8: 2 and 261 (two objects
    /// of one class taken for one).
    pub same_class_merge: f64,
    /// Two tracks never seen in one frame, one of them a face or a sliver (thinner than
    /// [`PIECE_THIN_M`]), whose posteriors agree (the chance that both name the same class,
    /// `Σ p q`, above [`PIECE_AGREE`]) merge when closer than this share of the longer one's
    /// longest extent: a face of an object that only some viewpoints show, placed off its
    /// centre (a box's face 0.37 m from the box, a chair's seat 0.5 m from its track), is not
    /// a second object. Two objects that touch are seen together in the frames that see
    /// either, which keeps them apart (each track remembers, for its whole life, the tracks
    /// seen in one frame with it; letting pairs seen together in one frame in ten through, as
    /// a face split from its box in a frame would be, found 6 fewer objects over the seeds
    /// below). 0 turns it off. 1.0: on the hard arena
    /// (`cartomatic-demo --hard --robots 3 --objects 60 --duration 45 --background
    /// --lockstep`, seeds 23–35), passive, the same frames: duplicates 5 → 3, true objects
    /// found 564 either way; active: duplicates 14 → 8, found 722 → 721.
    pub piece_merge: f64,
    /// `piece_merge`'s reach, as a share of the longer one's length, for two faces: both
    /// tracks thinner than [`PIECE_THIN_M`], each over at least [`FACE_VIEWS`] views. Two faces
    /// of one box seen from opposite sides lie about its depth apart, plus what the
    /// localisation drifted between the two views (on the hard arena, faces 0.33–0.4 m long
    /// 0.35–0.37 m apart, beyond `piece_merge`'s 1.0). A track's first views measure its
    /// thickness badly: the arcs of two touching cylinders, each seen once or twice, look as
    /// thin as faces. 0 (or less than `piece_merge`): `piece_merge`'s reach. 1.3: the hard
    /// arena's logs replayed through the fusion (`cartomatic-replay`, the 82 runs of
    /// `span_merge`), duplicates 30 → 25 and nothing else changed (1.2 the same, 1.5 24); on
    /// five runs of seeds never looked at before (41–45, active, simulated clock), no change.
    pub face_merge: f64,
    /// Two tracks sure of one class merge when one view, whose best candidate is that class
    /// and a member of its set (its closed boundary, which bounds the view's size, takes the
    /// view for one object of the class), has both within this share of its half-width (its
    /// second PCA extent, the footprint's) of its centre and was not seen beside either: one
    /// object, seen whole, over two pieces' tracks (a wheeled chair seen from 4–5 m as its
    /// dark base and its seat, tracks 0.5 m apart, beyond `same_class_merge`, then whole,
    /// 0.7–0.87 m wide, between them). Two touching objects of one class joined by the
    /// segmentation make a view about twice an object's size, which the class's boundary
    /// leaves out. 0 turns it off. 1.0 (the half-width itself): the hard arena's logs
    /// (`cartomatic-demo --hard --robots 3 --objects 60 --duration 45 --background`, 82 runs:
    /// seeds 23–40 active and 23–35 passive on the simulated clock, four real-time runs of
    /// seeds 23–27) replayed through the fusion (`cartomatic-replay`): duplicates 33 → 30
    /// (seed 25's chair, passive and in two real-time runs), nothing else changed.
    pub span_merge: f64,
    /// Two views of one frame are two objects, so a track takes one view a frame, and views
    /// are associated in the order they arrive. With this on, a later view of the frame that
    /// the track explains better takes it back when the two views' costs, summed, fall (each
    /// view's other choice: its best free track, or a new one at the gate's cost): the earlier
    /// view leaves the track and is associated again without it. On the hard arena in real
    /// time (seed 25, robot r3 with its pose 0.4 m off), a near view of a yellow chair, whose
    /// class counts for little ([`crate::fusion::FusionConfig::near_weight`]), took the red
    /// ball's track at cost 1.6, against 2.7 for the chair's own; the ball's view of that
    /// frame (cost −2.8 on its track) then began a second ball. Greedy association in arrival
    /// order is the approximation; this is one step of the joint assignment of a frame's
    /// views (global nearest neighbour). Off with `[association.drift]` on (the drift
    /// filter's state moved with the earlier view) or without `recent_observations` (the
    /// earlier view is associated again from its JSON). On: the hard arena's logs replayed
    /// (`cartomatic-replay`; seeds 23–45 active on the simulated clock and five real-time
    /// runs of seeds 23–27, 28 runs): 1,556 true objects found against 1,548, 1,538 right
    /// against 1,528, duplicates (5) and false objects (1) the same; seed 25's second ball
    /// gone, one chair split on seed 24.
    pub swap_in_frame: bool,
    /// Most tracks in all; an observation that would start one more is refused
    /// (`track_cap`). A CAROTTE arena holds tens of objects; the cap bounds memory (each track
    /// keeps `recent_observations` payloads) and the cost of each tick's object list.
    pub max_tracks: usize,
    /// Most tracks seen by one robot alone (a robot reporting hundreds of tiny objects per
    /// frame cannot crowd the map out); further new tracks it would start are refused
    /// (`track_cap`).
    pub max_tracks_per_robot: usize,
    /// An unconfirmed track seen by one robot alone (one frame) is dropped once that robot's
    /// stamps have moved on this long without seeing it again (s); 0 keeps them. Checked every
    /// [`crate::world::EXPIRY_EVERY`] observations of the robot, from the robots' own stamps
    /// (so a replay expires the same tracks).
    pub tentative_expiry_s: u64,
    /// Frames in which one robot alone must see a track before it is confirmed (no longer
    /// `tentative`); two robots confirm it in two frames. One robot's artefact (a sliver of
    /// floor, a door frame's edge) repeats in two consecutive frames more often than in three.
    /// On the hard arena (`cartomatic-demo --hard --robots 3 --objects 60 --duration 45
    /// --background --active --lockstep`, seeds 23–27), 3 against 2: false objects 2 → 0,
    /// duplicates 3 → 2, true objects found 286 → 282 of 300.
    pub confirm_solo_frames: u64,
    /// Each robot's localisation drift, estimated from the other robots' views and corrected
    /// before association ([`crate::drift`]; off by default: a LIDAR's localisation does not
    /// drift).
    pub drift: DriftConfig,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            gate_chi2: 11.83,
            max_gate_radius_m: 1.0,
            view_factor: 0.3,
            min_sigma_m: 0.02,
            class_veto: 100f64.ln(),
            cell_m: 1.0,
            recent_observations: 20,
            merge: true,
            wall_margin_m: 0.1,
            overlap_merge: 0.8,
            same_class_merge: 0.7,
            piece_merge: 1.0,
            face_merge: 1.3,
            span_merge: 1.0,
            swap_in_frame: true,
            max_tracks: 10_000,
            max_tracks_per_robot: 1_000,
            tentative_expiry_s: 600,
            confirm_solo_frames: 3,
            drift: DriftConfig::default(),
        }
    }
}

impl AssociationConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), crate::ConfigError> {
        let err = |name: &str, v: f64, expected: &str| {
            Err(crate::ConfigError::new(
                format!("association.{name}"),
                v,
                expected,
            ))
        };
        for (name, v) in [
            ("gate_chi2", self.gate_chi2),
            ("max_gate_radius_m", self.max_gate_radius_m),
            ("min_sigma_m", self.min_sigma_m),
            ("cell_m", self.cell_m),
            ("class_veto", self.class_veto),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return err(name, v, "must be > 0");
            }
        }
        for (name, v) in [
            ("overlap_merge", self.overlap_merge),
            ("same_class_merge", self.same_class_merge),
            ("piece_merge", self.piece_merge),
            ("span_merge", self.span_merge),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return err(name, v, "must be in [0, 1]");
            }
        }
        if !(self.face_merge.is_finite() && (0.0..=2.0).contains(&self.face_merge)) {
            return err("face_merge", self.face_merge, "must be in [0, 2]");
        }
        for (name, v) in [
            ("wall_margin_m", self.wall_margin_m),
            ("view_factor", self.view_factor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return err(name, v, "must be ≥ 0");
            }
        }
        if self.confirm_solo_frames == 0 {
            return Err(crate::ConfigError::new(
                "association.confirm_solo_frames",
                self.confirm_solo_frames,
                "must be ≥ 1",
            ));
        }
        if self.max_tracks == 0 || self.max_tracks_per_robot == 0 {
            return Err(crate::ConfigError::new(
                "association.max_tracks",
                format!("{} / {}", self.max_tracks, self.max_tracks_per_robot),
                "max_tracks and max_tracks_per_robot must be > 0",
            ));
        }
        self.drift.validate()?;
        if self.recent_observations > 1000 {
            return Err(crate::ConfigError::new(
                "association.recent_observations",
                self.recent_observations,
                "must be at most 1000",
            ));
        }
        Ok(())
    }
}

/// The information matrix `R⁻¹` of an observation's effective covariance `r`, by Cholesky.
/// A covariance that is not positive definite (validation refuses them on the wire; a log
/// replay or a direct caller may still bring one) contributes its diagonal only, each variance
/// at least `floor`: it still places the object, but cannot tilt a well-seen track's
/// information into an indefinite matrix and throw its position off the map.
pub fn information<const D: usize>(r: &SMatrix<f64, D, D>, floor: f64) -> SMatrix<f64, D, D> {
    match r.cholesky() {
        Some(ch) => ch.inverse(),
        None => SMatrix::from_fn(|i, j| {
            if i == j {
                1.0 / r[(i, i)].max(floor).max(f64::MIN_POSITIVE)
            } else {
                0.0
            }
        }),
    }
}

/// Objects farther than this from the robot (m) are not drift-corrected and do not measure
/// the drift: no depth camera sees that far (a Kinect to about 5 m), and the heading's lever
/// arm would make a wrong pose's correction arbitrary.
pub const MAX_DRIFT_LEVER_M: f64 = 8.0;

/// Frames remembered per track for the one-observation-per-frame rule.
const FRAME_RING: usize = 16;

/// The least agreement `Σ p q` of two posteriors for [`AssociationConfig::piece_merge`]: more
/// likely the same class than not.
pub const PIECE_AGREE: f64 = 0.5;

/// Two tracks seen in one frame whose posteriors agree less than this (`Σ p q`) are taken
/// for two objects that touch: [`AssociationConfig::overlap_merge`] joins them only when
/// their footprints overlap ([`OVERLAP_TOUCH`]).
pub const OVERLAP_DISAGREE: f64 = 0.1;

/// Such a pair (seen in one frame, two classes) merges under `overlap_merge` only when
/// closer than this share of the sum of their half-widths, their footprint circles over
/// each other, not within 0.8 of the wider one's width: where objects touch, each centroid
/// pulled towards the camera, a plant came 0.53 m from a wheeled chair 0.7 m wide (sum of
/// half-widths 0.52 m) and a green cylinder 0.46 m from a black chair (0.42 m), both within
/// 0.8 × the chair's width. The pieces of one object seen in one frame and taken for two
/// classes lie much closer (at most 0.76 of their half-widths in the runs below). On the
/// hard arena (`cartomatic-demo --hard --robots 3 --objects 60 --duration 45 --background
/// --active --lockstep`, seeds 23–35): duplicates 6 → 4, true objects found 717 → 724, right
/// 710 / 722 → 720 / 727. Leaving every such pair apart, whatever the distance, gave 22
/// duplicates (chairs and plants seen in pieces).
pub const OVERLAP_TOUCH: f64 = 0.9;

/// [`AssociationConfig::piece_merge`] takes a pair only when one of the two tracks is thinner
/// than this (its mean third PCA extent, m): a face or a sliver, which the camera saw from
/// one side (a box's face 6 cm thick, a chair's seat 5 cm), where the objects of the arena
/// are solids at least 0.25 m across. Two whole objects of one class that touch (two plants,
/// two fans, 0.18–0.2 m thick as seen) are left to the other rules: on the hard arena, active,
/// seeds 28–35, the rule without this condition took three such pairs for one object.
pub const PIECE_THIN_M: f64 = 0.08;

/// The views each of two faces must have for [`AssociationConfig::face_merge`]'s reach: its
/// mean thickness is then measured, not guessed from a view or two.
pub const FACE_VIEWS: u64 = 4;

/// A recent observation of a track, kept as its validated JSON (the bytes the robot sent,
/// shared with the log): one buffer instead of a decoded `Observation`'s dozen allocations.
/// Kept decoded, the 20 recent observations of 1,000 tracks cost a fifth of the load
/// benchmark's rate (91,700–93,500/s without them against 73,900–78,100/s with them).
#[derive(Debug, Clone)]
pub struct Recent {
    /// Its order: stamp (ns), frame, object index.
    pub key: (u64, u64, u32),
    /// `Observation` JSON.
    pub json: bytes::Bytes,
}

impl Recent {
    /// The observation (`None` only if `json` is not one, which the callers rule out).
    pub fn decode(&self) -> Option<Observation> {
        serde_json::from_slice(&self.json).ok()
    }
}

/// One object as the tracker knows it.
#[derive(Debug, Clone)]
pub struct Track {
    /// Id, increasing with creation.
    pub id: u64,
    info: Matrix3<f64>,
    info_mean: Vector3<f64>,
    /// Fused position (m).
    pub mean: Vector3<f64>,
    /// Its covariance (m²).
    pub cov: Matrix3<f64>,
    size_sum: [f64; 3],
    /// Observations fused.
    pub observations: u64,
    /// Summed log-likelihoods over classes.
    pub evidence: ClassVector,
    frames: VecDeque<(u32, u64)>, // (agent run, frame_seq)
    /// The tracks seen in one frame with this one (sorted ids), over its whole life: two
    /// objects, whatever their classes and positions say (see `piece_merge`).
    seen_with: Vec<u64>,
    distinct_frames: u64,
    /// Robots that saw it (sorted).
    pub robots: Vec<String>,
    /// First / last observation stamp (ns).
    pub first_seen_ns: u64,
    /// Last observation stamp (ns).
    pub last_seen_ns: u64,
    /// The most recent observations, newest last.
    pub recent: VecDeque<Recent>,
    /// Class set by hand (admin), if any.
    pub class_override: Option<usize>,
    cell: (i32, i32),
    /// Per robot: the floor-plane information (`Σ R⁻¹`, `Σ R⁻¹ x`) of its observations, so
    /// that the other robots' view of the track is at hand (the drift's reference; kept only
    /// with `[association.drift]` on).
    by_robot: Vec<ByRobot>,
}

/// What a view added to a track, to take it out again (`swap_in_frame`).
#[derive(Debug, Clone)]
struct LastView {
    track: u64,
    /// Its association cost on the track (`d² − 2a`).
    cost: f64,
    key: (u64, u64, u32),
    json: bytes::Bytes,
    ll: ClassVector,
    info_r: Matrix3<f64>,
    x: Vector3<f64>,
    size: [f64; 3],
    r_xy: Matrix2<f64>,
}

/// One robot's part of a track (see `Track::by_robot`).
#[derive(Debug, Clone)]
struct ByRobot {
    robot: String,
    info: Matrix2<f64>,
    info_mean: Vector2<f64>,
    /// When its views last measured the robot's drift (ns).
    measured_ns: Option<u64>,
}

impl Track {
    /// Mean size (m).
    pub fn size(&self) -> [f64; 3] {
        let n = self.observations.max(1) as f64;
        self.size_sum.map(|s| s / n)
    }

    /// Seen in two frames by two robots at least, or by one robot alone in `solo_frames`
    /// frames (`[association] confirm_solo_frames`).
    pub fn confirmed(&self, solo_frames: u64) -> bool {
        self.distinct_frames >= solo_frames || (self.distinct_frames >= 2 && self.robots.len() >= 2)
    }

    /// Adds `other` to the tracks seen with this one (kept sorted, each once).
    fn add_seen_with(&mut self, other: u64) {
        if let Err(i) = self.seen_with.binary_search(&other) {
            self.seen_with.insert(i, other);
        }
    }

    fn has_frame(&self, f: (u32, u64)) -> bool {
        self.frames.contains(&f)
    }

    fn xy(&self) -> Vector2<f64> {
        Vector2::new(self.mean.x, self.mean.y)
    }

    fn cov_xy(&self) -> Matrix2<f64> {
        self.cov.fixed_view::<2, 2>(0, 0).into_owned()
    }

    /// Where the robots other than `robot` put the track (floor plane) and its covariance;
    /// `None` if no other robot saw it.
    fn seen_by_others(&self, robot: &str) -> Option<(Vector2<f64>, Matrix2<f64>)> {
        let (mut info, mut info_mean) = (Matrix2::zeros(), Vector2::zeros());
        for b in &self.by_robot {
            if b.robot != robot {
                info += b.info;
                info_mean += b.info_mean;
            }
        }
        let cov = info.cholesky()?.inverse();
        Some((cov * info_mean, cov))
    }

    fn by_robot_mut(&mut self, robot: &str) -> &mut ByRobot {
        let k = match self.by_robot.iter().position(|b| b.robot == robot) {
            Some(k) => k,
            None => {
                self.by_robot.push(ByRobot {
                    robot: robot.to_owned(),
                    info: Matrix2::zeros(),
                    info_mean: Vector2::zeros(),
                    measured_ns: None,
                });
                self.by_robot.len() - 1
            }
        };
        &mut self.by_robot[k]
    }

    fn add_by_robot(&mut self, robot: &str, info: Matrix2<f64>, info_mean: Vector2<f64>) {
        let b = self.by_robot_mut(robot);
        b.info += info;
        b.info_mean += info_mean;
    }

    /// Whether `robot`'s view at `stamp_ns` measures its drift (at most one per
    /// `interval_ns`); if so, remembers it.
    fn take_measurement(&mut self, robot: &str, stamp_ns: u64, interval_ns: u64) -> bool {
        let b = self.by_robot_mut(robot);
        if b.measured_ns
            .is_some_and(|t| stamp_ns < t.saturating_add(interval_ns))
        {
            return false;
        }
        b.measured_ns = Some(stamp_ns);
        true
    }

    /// The covariance and mean from the information form; kept as they were unless the
    /// information matrix is positive definite (Cholesky), so a track never holds a covariance
    /// that is not.
    fn refresh(&mut self) {
        if let Some(ch) = self.info.cholesky() {
            let c = ch.inverse();
            self.cov = c;
            self.mean = c * self.info_mean;
        }
    }
}

/// Result of [`Tracker::associate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Association {
    /// The track the observation joined (after merges: the surviving one).
    pub track: u64,
    /// True when the observation started the track.
    pub created: bool,
    /// Tracks absorbed by merges this step.
    pub absorbed: Vec<u64>,
    /// Earlier views of the frame that this one took a track from (`swap_in_frame`), each
    /// associated again: where they went.
    pub moved: Vec<Moved>,
}

/// An earlier view of a frame that left its track for a later one (`swap_in_frame`).
#[derive(Debug, Clone, PartialEq)]
pub struct Moved {
    /// The view.
    pub observation: Observation,
    /// The track it joined instead (after merges: the surviving one).
    pub track: u64,
    /// True when it started that track.
    pub created: bool,
    /// Tracks absorbed by merges on its way.
    pub absorbed: Vec<u64>,
}

/// Where `track` is after `b`: the track of the step of `b` whose merges absorbed it, or
/// itself.
fn survivor_of(track: u64, b: &Association) -> u64 {
    if b.absorbed.contains(&track) {
        return b.track;
    }
    b.moved
        .iter()
        .find(|m| m.absorbed.contains(&track))
        .map_or(track, |m| m.track)
}

/// Longest chain of views handed back by one view (`swap_in_frame`): each hand-back lowers
/// the frame's summed cost, so chains end; this bounds one observation's work.
const MAX_SWAP_DEPTH: usize = 4;

/// Most bytes of recent observations a track keeps (beyond the newest one):
/// [`AssociationConfig::recent_observations`] payloads of a typical 1–2 KiB fit.
pub const RECENT_BYTES_MAX: usize = 64 * 1024;

/// The tracks and their spatial index.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: AssociationConfig,
    cell: f64,
    // Fx hashing (rustc-hash) for the track ids and grid cells, both made here: the grid is
    // probed 18 times per observation (two 3 × 3 neighbourhoods), where SipHash cost more than
    // the probe. Robot ids, which come from outside, keep the default hasher.
    tracks: FxHashMap<u64, Track>,
    grid: FxHashMap<(i32, i32), Vec<u64>>,
    robot_index: HashMap<String, HashMap<u32, u32>>,
    drift: HashMap<String, Drift>,
    runs: u64,
    next_id: u64,
    merges: u64,
    /// Per agent run (the `robot` index of the frame keys): its latest frame and the tracks
    /// that frame's observations joined, which tells which tracks were seen together
    /// ([`Track`]'s `seen_with`). An agent publishes a frame's objects together, so they
    /// arrive one after the other; one entry per run, reused, costs no allocation per frame.
    frame_tracks: FxHashMap<u32, (u64, Vec<u64>)>,
    /// Per agent run: its latest frame and what each of that frame's views added to its
    /// track, while a later view of the frame may take the track back (`swap_in_frame`).
    /// Reused like `frame_tracks`: no allocation per view.
    frame_views: FxHashMap<u32, (u64, Vec<LastView>)>,
}

impl Tracker {
    /// An empty map.
    pub fn new(cfg: AssociationConfig) -> Self {
        let cell = cfg.cell_m.max(cfg.max_gate_radius_m);
        Self {
            cfg,
            cell,
            tracks: FxHashMap::default(),
            grid: FxHashMap::default(),
            robot_index: HashMap::new(),
            drift: HashMap::new(),
            runs: 0,
            next_id: 1,
            merges: 0,
            frame_tracks: FxHashMap::default(),
            frame_views: FxHashMap::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &AssociationConfig {
        &self.cfg
    }

    /// Number of tracks.
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    /// True with no track.
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// Merges performed since start.
    pub fn merges(&self) -> u64 {
        self.merges
    }

    /// One track.
    pub fn get(&self, id: u64) -> Option<&Track> {
        self.tracks.get(&id)
    }

    /// One track, mutable (admin corrections).
    pub fn get_mut(&mut self, id: u64) -> Option<&mut Track> {
        self.tracks.get_mut(&id)
    }

    /// Track ids in increasing order.
    pub fn ids(&self) -> Vec<u64> {
        let mut ids: Vec<u64> = self.tracks.keys().copied().collect();
        ids.sort_unstable();
        ids
    }

    /// Each robot's drift estimate ([`crate::drift`]; empty unless `[association.drift]` is
    /// enabled).
    pub fn drifts(&self) -> &HashMap<String, Drift> {
        &self.drift
    }

    /// The id the next new track will get.
    pub fn next_id(&self) -> u64 {
        self.next_id
    }

    fn cell_of(&self, x: f64, y: f64) -> (i32, i32) {
        // Positions are validated to lie in the arena, so the casts cannot saturate in use;
        // `as` saturates anyway.
        (
            (x / self.cell).floor() as i32,
            (y / self.cell).floor() as i32,
        )
    }

    fn neighbours(&self, c: (i32, i32)) -> Vec<u64> {
        let mut out = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(v) = self
                    .grid
                    .get(&(c.0.saturating_add(dx), c.1.saturating_add(dy)))
                {
                    out.extend_from_slice(v);
                }
            }
        }
        out.sort_unstable();
        out
    }

    fn grid_remove(&mut self, id: u64, c: (i32, i32)) {
        if let Some(v) = self.grid.get_mut(&c) {
            v.retain(|&t| t != id);
            if v.is_empty() {
                self.grid.remove(&c);
            }
        }
    }

    /// A small number for one run of one robot's agent (`robot_id`, `session`): the frame
    /// keys of the tracks. A rebooted robot's frame 0 is not its earlier frame 0.
    fn robot(&mut self, id: &str, session: u32) -> u32 {
        if let Some(&i) = self.robot_index.get(id).and_then(|runs| runs.get(&session)) {
            return i;
        }
        let i = u32::try_from(self.runs).unwrap_or(u32::MAX);
        self.runs += 1;
        self.robot_index
            .entry(id.to_owned())
            .or_default()
            .insert(session, i);
        i
    }

    /// The observation's position covariance with the viewpoint term and the floor.
    fn effective_cov(&self, obs: &Observation) -> Matrix3<f64> {
        let c = &obs.position_covariance;
        let mut r = Matrix3::from_fn(|i, j| c[i][j]);
        let width = obs.size[1].max(0.0);
        let view = (self.cfg.view_factor * width).powi(2);
        let floor = self.cfg.min_sigma_m.powi(2);
        r[(0, 0)] += view + floor;
        r[(1, 1)] += view + floor;
        r[(2, 2)] += floor;
        r
    }

    /// Associates one observation (already validated and de-duplicated) whose candidate set
    /// has log-likelihoods `obs_ll`, updating or creating a track, then merging.
    /// `json` is the observation's JSON, kept among the track's recent observations.
    /// With `may_create` false, an observation that would start a track is not fused (`None`):
    /// the caller's track caps (see [`crate::world`]).
    pub fn associate(
        &mut self,
        obs: &Observation,
        json: bytes::Bytes,
        obs_ll: &ClassVector,
        may_create: bool,
    ) -> Option<Association> {
        self.associate_depth(obs, json, obs_ll, may_create, 0)
    }

    /// [`Tracker::associate`], `depth` views deep in a chain of views handed back.
    fn associate_depth(
        &mut self,
        obs: &Observation,
        json: bytes::Bytes,
        obs_ll: &ClassVector,
        may_create: bool,
        depth: usize,
    ) -> Option<Association> {
        let swap = depth < MAX_SWAP_DEPTH && may_create;
        let (mut a, back) = self.associate_ref(obs, &json, obs_ll, may_create, swap)?;
        self.push_recent(a.track, obs, json);
        // The view this one took its track from, associated again (the track now holds this
        // frame, so it goes elsewhere).
        if let Some((back, earlier)) = back
            && let Some(b) =
                self.associate_depth(&earlier, back.json.clone(), &back.ll, may_create, depth + 1)
        {
            a.track = survivor_of(a.track, &b);
            a.moved.push(Moved {
                observation: earlier,
                track: b.track,
                created: b.created,
                absorbed: b.absorbed,
            });
            a.moved.extend(b.moved);
        }
        Some(a)
    }

    /// Keeps `obs` (its JSON) among `track`'s recent observations.
    fn push_recent(&mut self, track: u64, obs: &Observation, json: bytes::Bytes) {
        if self.cfg.recent_observations > 0
            && let Some(t) = self.tracks.get_mut(&track)
        {
            if t.recent.len() >= self.cfg.recent_observations {
                t.recent.pop_front();
            }
            t.recent.push_back(Recent {
                key: (obs.stamp_ns, obs.frame_seq, obs.object_index),
                json,
            });
            // Bounded in bytes too: 20 payloads of 64 KiB (the largest valid) would make a
            // robot flooding large observations cost 1.3 MB a track.
            let mut bytes: usize = t.recent.iter().map(|r| r.json.len()).sum();
            while bytes > RECENT_BYTES_MAX && t.recent.len() > 1 {
                if let Some(old) = t.recent.pop_front() {
                    bytes -= old.json.len();
                }
            }
        }
    }

    /// `d² − 2a` of a view at `z` (floor-plane covariance `r_xy`, log-likelihoods `obs_ll`)
    /// on track `t`; `None` outside the gate or under the class veto.
    fn cost_on(
        &self,
        t: &Track,
        z: Vector2<f64>,
        r_xy: &Matrix2<f64>,
        obs_ll: &ClassVector,
    ) -> Option<f64> {
        let delta = z - t.xy();
        if delta.norm() > self.cfg.max_gate_radius_m {
            return None;
        }
        let s_inv = (t.cov_xy() + r_xy).try_inverse()?;
        let d2 = (delta.transpose() * s_inv * delta)[(0, 0)];
        if d2 > self.cfg.gate_chi2 {
            return None;
        }
        let a = match t.class_override {
            Some(_) => 0.0,
            None => crate::fusion::class_affinity(&t.evidence, obs_ll),
        };
        if a < -self.cfg.class_veto {
            return None;
        }
        Some(d2 - 2.0 * a)
    }

    /// The cheapest track near `z` that `frame` has not fed yet, with its cost.
    fn best_free(
        &self,
        z: Vector2<f64>,
        r_xy: &Matrix2<f64>,
        frame: (u32, u64),
        obs_ll: &ClassVector,
    ) -> Option<(f64, u64)> {
        let mut best: Option<(f64, u64)> = None;
        for id in self.neighbours(self.cell_of(z.x, z.y)) {
            let Some(t) = self.tracks.get(&id) else {
                continue;
            };
            if t.has_frame(frame) {
                continue;
            }
            if let Some(cost) = self.cost_on(t, z, r_xy, obs_ll)
                && best.is_none_or(|(c, _)| cost < c)
            {
                best = Some((cost, id));
            }
        }
        best
    }

    /// The cheapest track, with its cost, that an earlier view of `frame` joined and may hand
    /// back (`swap_in_frame`): only the frame's own views are read.
    fn cheapest_taken(
        &self,
        (run, seq): (u32, u64),
        z: Vector2<f64>,
        r_xy: &Matrix2<f64>,
        obs_ll: &ClassVector,
    ) -> Option<(f64, u64)> {
        let (s, views) = self.frame_views.get(&run)?;
        if *s != seq {
            return None;
        }
        views
            .iter()
            .filter_map(|l| {
                let t = self.tracks.get(&l.track)?;
                Some((self.cost_on(t, z, r_xy, obs_ll)?, l.track))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// What `frame`'s view added to track `id`, if it may still be taken back.
    fn view_in_frame(&self, (run, seq): (u32, u64), id: u64) -> Option<&LastView> {
        let (s, views) = self.frame_views.get(&run)?;
        if *s != seq {
            return None;
        }
        views.iter().find(|l| l.track == id)
    }

    /// Remembers what a view of `frame` added to its track (`swap_in_frame`).
    fn note_view(&mut self, (run, seq): (u32, u64), view: LastView) {
        let entry = self.frame_views.entry(run).or_insert((seq, Vec::new()));
        if seq < entry.0 {
            return;
        }
        if seq > entry.0 {
            entry.0 = seq;
            entry.1.clear();
        }
        entry.1.retain(|l| l.track != view.track);
        entry.1.push(view);
    }

    /// Takes `frame`'s view out of track `id` (`swap_in_frame`); `None` (nothing changed)
    /// unless the view is known and the track is still well defined without it.
    fn take_back(&mut self, frame: (u32, u64), id: u64) -> Option<LastView> {
        let l = self.view_in_frame(frame, id)?;
        let t = self.tracks.get(&id)?;
        let info = t.info - l.info_r;
        if t.observations < 2 || info.cholesky().is_none() {
            return None;
        }
        let views = &mut self.frame_views.get_mut(&frame.0)?.1;
        let k = views.iter().position(|l| l.track == id)?;
        let l = views.swap_remove(k);
        let t = self.tracks.get_mut(&id)?;
        t.info = info;
        t.info_mean -= l.info_r * l.x;
        t.refresh();
        for k in 0..3 {
            t.size_sum[k] -= l.size[k];
        }
        t.observations -= 1;
        for (e, v) in t.evidence.iter_mut().zip(l.ll.iter()) {
            *e -= v;
        }
        t.recent.retain(|r| r.key != l.key);
        let old_cell = t.cell;
        self.move_in_grid(id, old_cell);
        Some(l)
    }

    /// Whether tracks keep recent observations (`[association].recent_observations` > 0).
    pub fn keeps_recent(&self) -> bool {
        self.cfg.recent_observations > 0
    }

    /// The association itself; also the earlier view of this frame it took the track from,
    /// if `swap` allows one (`swap_in_frame`), with that view decoded, for the caller to
    /// associate again.
    fn associate_ref(
        &mut self,
        obs: &Observation,
        json: &bytes::Bytes,
        obs_ll: &ClassVector,
        may_create: bool,
        swap: bool,
    ) -> Option<(Association, Option<(LastView, Observation)>)> {
        let swap = swap && self.swaps();
        let robot = self.robot(&obs.robot_id, obs.session);
        let frame = (robot, obs.frame_seq);
        let mut r = self.effective_cov(obs);
        let r_raw_xy = r.fixed_view::<2, 2>(0, 0).into_owned();
        let seen = Vector2::new(obs.position[0], obs.position[1]);
        let origin = Vector2::new(obs.robot_pose.position[0], obs.robot_pose.position[1]);
        let mut x = Vector3::from(obs.position);
        let drift = self.cfg.drift.enabled && (seen - origin).norm() <= MAX_DRIFT_LEVER_M;
        if drift {
            let cfg = &self.cfg.drift;
            let d = self
                .drift
                .entry(obs.robot_id.clone())
                .or_insert_with(|| Drift::new(cfg, obs.stamp_ns));
            d.predict(cfg, obs.stamp_ns);
            let (corrected, extra) = d.correct(seen, origin);
            x.x = corrected.x;
            x.y = corrected.y;
            let mut xy = r.fixed_view_mut::<2, 2>(0, 0);
            xy += extra;
        }
        let r_xy = r.fixed_view::<2, 2>(0, 0).into_owned();
        let z = x.xy();
        let cell = self.cell_of(z.x, z.y);
        let mut best = self.best_free(z, &r_xy, frame, obs_ll);
        // Each view's other choice costs its best free track, or a new one at the gate.
        let mut back = None;
        if swap && let Some((cost, id)) = self.cheapest_taken(frame, z, &r_xy, obs_ll) {
            let alone = best.map_or(self.cfg.gate_chi2, |b| b.0);
            if let Some(l) = self.view_in_frame(frame, id)
                && cost < alone
            {
                let elsewhere = self
                    .best_free(l.x.xy(), &l.r_xy, frame, &l.ll)
                    .map_or(self.cfg.gate_chi2, |b| b.0);
                // Decoded before it leaves the track, so that it cannot be lost.
                if cost + elsewhere < l.cost + alone
                    && let Ok(earlier) = serde_json::from_slice::<Observation>(&l.json)
                    && let Some(l) = self.take_back(frame, id)
                {
                    back = Some((l, earlier));
                    best = Some((cost, id));
                }
            }
        }
        let (id, created, cost) = match best {
            Some((cost, id)) => (id, false, cost),
            None if may_create => (self.create(cell, obs_ll.len()), true, self.cfg.gate_chi2),
            None => return None,
        };
        if drift
            && !created
            && let Some(t) = self.tracks.get_mut(&id)
            && let Some((reference, reference_cov)) = t.seen_by_others(&obs.robot_id)
            && t.take_measurement(
                &obs.robot_id,
                obs.stamp_ns,
                (self.cfg.drift.interval_s * 1e9) as u64,
            )
            && let Some(d) = self.drift.get_mut(&obs.robot_id)
        {
            d.update(
                &self.cfg.drift,
                seen,
                origin,
                &r_raw_xy,
                reference,
                &reference_cov,
            );
        }
        let info_r = information(&r, self.cfg.min_sigma_m.powi(2));
        let old_cell;
        let last;
        {
            let Some(t) = self.tracks.get_mut(&id) else {
                return Some((
                    Association {
                        track: id,
                        created,
                        absorbed: Vec::new(),
                        moved: Vec::new(),
                    },
                    back,
                ));
            };
            // The update is refused where it would leave the information matrix not positive
            // definite (it cannot with a positive-definite `info_r`; this guards the rest).
            let info = t.info + info_r;
            let fused = info.cholesky().is_some();
            if fused {
                t.info = info;
                t.info_mean += info_r * x;
                t.refresh();
            }
            // What this view added, while a later view of its frame may take the track back.
            last = (swap && fused && !created && !json.is_empty()).then(|| LastView {
                track: id,
                cost,
                key: (obs.stamp_ns, obs.frame_seq, obs.object_index),
                json: json.clone(),
                ll: *obs_ll,
                info_r,
                x,
                size: obs.size,
                r_xy,
            });
            for k in 0..3 {
                t.size_sum[k] += obs.size[k];
            }
            if self.cfg.drift.enabled {
                // Only the drift's reference needs each robot's part of the track.
                let info_xy = information(&r_xy, self.cfg.min_sigma_m.powi(2));
                t.add_by_robot(&obs.robot_id, info_xy, info_xy * z);
            }
            t.observations += 1;
            for (e, l) in t.evidence.iter_mut().zip(obs_ll.iter()) {
                *e += l;
            }
            if !t.has_frame(frame) {
                t.distinct_frames += 1;
                t.frames.push_back(frame);
                if t.frames.len() > FRAME_RING {
                    t.frames.pop_front();
                }
            }
            if let Err(i) = t.robots.binary_search(&obs.robot_id) {
                t.robots.insert(i, obs.robot_id.clone());
            }
            if t.observations == 1 {
                t.first_seen_ns = obs.stamp_ns;
                t.last_seen_ns = obs.stamp_ns;
            } else {
                t.first_seen_ns = t.first_seen_ns.min(obs.stamp_ns);
                t.last_seen_ns = t.last_seen_ns.max(obs.stamp_ns);
            }
            old_cell = t.cell;
        }
        if let Some(view) = last {
            self.note_view(frame, view);
        }
        self.move_in_grid(id, old_cell);
        let mut absorbed = Vec::new();
        let mut survivor = id;
        if self.cfg.merge {
            let span = self.span_of(obs, obs_ll, z);
            while let Some(other) = self
                .merge_candidate(survivor)
                .or_else(|| span.and_then(|s| self.span_candidate(survivor, &s, frame)))
            {
                let (keep, gone) = (survivor.min(other), survivor.max(other));
                self.merge(keep, gone);
                absorbed.push(gone);
                survivor = keep;
            }
        }
        self.seen_in_frame(frame, survivor);
        Some((
            Association {
                track: survivor,
                created,
                absorbed,
                moved: Vec::new(),
            },
            back,
        ))
    }

    /// Whether a later view of a frame may take a track back from an earlier one
    /// (`swap_in_frame`; not with the drift filter, whose state moved with the earlier view).
    fn swaps(&self) -> bool {
        self.cfg.swap_in_frame && !self.cfg.drift.enabled
    }

    /// Records that `id` was seen in `frame`, and so with every track seen in it before.
    fn seen_in_frame(&mut self, (run, seq): (u32, u64), id: u64) {
        let entry = self.frame_tracks.entry(run).or_insert((seq, Vec::new()));
        if seq < entry.0 {
            // A late observation of an older frame: not linked.
            return;
        }
        if seq > entry.0 {
            entry.0 = seq;
            entry.1.clear();
        }
        if entry.1.contains(&id) {
            return;
        }
        entry.1.push(id);
        if entry.1.len() == 1 {
            return;
        }
        let others = std::mem::take(&mut entry.1);
        for &o in &others {
            if o != id {
                self.link(id, o);
                self.link(o, id);
            }
        }
        if let Some(e) = self.frame_tracks.get_mut(&run) {
            e.1 = others;
        }
    }

    /// Adds `other` to `id`'s `seen_with`.
    fn link(&mut self, id: u64, other: u64) {
        if let Some(t) = self.tracks.get_mut(&id) {
            t.add_seen_with(other);
        }
    }

    fn create(&mut self, cell: (i32, i32), classes: usize) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        self.tracks.insert(
            id,
            Track {
                id,
                info: Matrix3::zeros(),
                info_mean: Vector3::zeros(),
                mean: Vector3::zeros(),
                cov: Matrix3::identity(),
                size_sum: [0.0; 3],
                observations: 0,
                evidence: ClassVector::zeros(classes),
                frames: VecDeque::new(),
                seen_with: Vec::new(),
                distinct_frames: 0,
                robots: Vec::new(),
                first_seen_ns: 0,
                last_seen_ns: 0,
                recent: VecDeque::new(),
                class_override: None,
                cell,
                by_robot: Vec::new(),
            },
        );
        self.grid.entry(cell).or_default().push(id);
        id
    }

    fn move_in_grid(&mut self, id: u64, old: (i32, i32)) {
        let Some(t) = self.tracks.get(&id) else {
            return;
        };
        let new = self.cell_of(t.mean.x, t.mean.y);
        if new != old {
            self.grid_remove(id, old);
            self.grid.entry(new).or_default().push(id);
            if let Some(t) = self.tracks.get_mut(&id) {
                t.cell = new;
            }
        }
    }

    /// A track that has converged onto `id`, if any (the nearest by Mahalanobis distance).
    fn merge_candidate(&self, id: u64) -> Option<u64> {
        let t = self.tracks.get(&id)?;
        let t_size = t.size();
        let width = t_size[1].max(0.0);
        let view = (self.cfg.view_factor * width).powi(2) + self.cfg.min_sigma_m.powi(2);
        let post_t = posterior(&t.evidence);
        let mut best: Option<(f64, u64)> = None;
        for other in self.neighbours(t.cell) {
            if other == id {
                continue;
            }
            let Some(o) = self.tracks.get(&other) else {
                continue;
            };
            let delta = o.xy() - t.xy();
            if delta.norm() > self.cfg.max_gate_radius_m {
                continue;
            }
            let o_size = o.size();
            let wider = width.max(o_size[1].max(0.0));
            let longer = t_size[0].max(o_size[0]).max(0.0);
            // The tests below run for every neighbour of every updated track: each is worked
            // out only when a rule needs it, and once.
            let post_o = OnceCell::new();
            let post_o = || post_o.get_or_init(|| posterior(&o.evidence));
            let agree = OnceCell::new();
            let agree = || *agree.get_or_init(|| agreement(&post_t, post_o()));
            // The frame being associated is recorded in `seen_with` only once its merges are
            // done; the frame rings hold it already.
            let shared_frame = || o.frames.iter().any(|f| t.has_frame(*f));
            let seen_together = || t.seen_with.binary_search(&other).is_ok() || shared_frame();
            let same_class = self.cfg.same_class_merge > 0.0
                && delta.norm() < self.cfg.same_class_merge * longer
                && sure_of_one_class(&post_t, post_o());
            // Seen in one frame and explained by two classes: two objects unless their
            // footprints (circles of their widths) overlap.
            let overlap = delta.norm() < self.cfg.overlap_merge * wider
                && (delta.norm() < OVERLAP_TOUCH * 0.5 * (width + o_size[1].max(0.0))
                    || !seen_together()
                    || agree() >= OVERLAP_DISAGREE);
            let faces = t_size[2].max(o_size[2]) < PIECE_THIN_M
                && t.observations.min(o.observations) >= FACE_VIEWS;
            let reach = if faces {
                self.cfg.piece_merge.max(self.cfg.face_merge)
            } else {
                self.cfg.piece_merge
            };
            let piece = self.cfg.piece_merge > 0.0
                && delta.norm() < reach * longer
                && t_size[2].min(o_size[2]) < PIECE_THIN_M
                && !seen_together()
                && agree() > PIECE_AGREE;
            if (overlap || same_class || piece)
                && t.class_override
                    .is_none_or(|c| o.class_override.is_none_or(|d| c == d))
            {
                // One footprint over the other: one object (see `overlap_merge`).
                let d2 = delta.norm_squared();
                if best.is_none_or(|(c, _)| d2 < c) {
                    best = Some((d2 - 1e9, other));
                }
                continue;
            }
            // Seen as two objects in one frame: two objects.
            if shared_frame() {
                continue;
            }
            let s = t.cov_xy() + o.cov_xy() + Matrix2::identity() * view;
            let Some(s_inv) = s.try_inverse() else {
                continue;
            };
            let d2 = (delta.transpose() * s_inv * delta)[(0, 0)];
            if d2 > self.cfg.gate_chi2 {
                continue;
            }
            if t.class_override.is_none() && o.class_override.is_none() {
                // ln (K Σ p q): 0 for uninformative posteriors, ln K for identical certain
                // ones, very negative for disjoint ones.
                if (post_t.len() as f64 * agree()).ln() < -self.cfg.class_veto {
                    continue;
                }
            } else if t.class_override.is_some()
                && o.class_override.is_some()
                && t.class_override != o.class_override
            {
                continue;
            }
            if best.is_none_or(|(c, _)| d2 < c) {
                best = Some((d2, other));
            }
        }
        best.map(|(_, o)| o)
    }

    /// What `obs` (placed at `z`) spans for [`AssociationConfig::span_merge`]: `None` unless
    /// the rule is on and the view's best candidate is a member of its set. Its class is the
    /// best of its likelihoods (the posterior's best, without working the posterior out: this
    /// runs for every observation).
    fn span_of(&self, obs: &Observation, obs_ll: &ClassVector, z: Vector2<f64>) -> Option<Span> {
        if self.cfg.span_merge <= 0.0 || !obs.candidates.first().is_some_and(|c| c.member) {
            return None;
        }
        let class = best_class(obs_ll)?.0;
        let radius = self.cfg.span_merge * 0.5 * obs.size[1].max(0.0);
        Some(Span {
            xy: z,
            radius,
            class,
        })
    }

    /// A track that the view `span`, which joined `id` in `frame`, spans with it (see
    /// [`AssociationConfig::span_merge`]), if any: the nearest to the view's centre. Only the
    /// cells under the view's disc are read, in place (this runs for most observations).
    fn span_candidate(&self, id: u64, span: &Span, frame: (u32, u64)) -> Option<u64> {
        let t = self.tracks.get(&id)?;
        let sure = |evidence: &ClassVector| {
            best_class(evidence).is_some_and(|(c, l)| {
                c == span.class && (l - log_sum_exp(evidence)).exp() > SAME_CLASS_SURE
            })
        };
        if (t.xy() - span.xy).norm() >= span.radius {
            return None;
        }
        // Worked out only once another track lies within the view (rarely).
        let t_sure = OnceCell::new();
        let mut best: Option<(f64, u64)> = None;
        let r = span.radius;
        let (lo, hi) = (
            self.cell_of(span.xy.x - r, span.xy.y - r),
            self.cell_of(span.xy.x + r, span.xy.y + r),
        );
        for cx in lo.0..=hi.0 {
            for cy in lo.1..=hi.1 {
                for &other in self.grid.get(&(cx, cy)).into_iter().flatten() {
                    let Some(o) = self.tracks.get(&other) else {
                        continue;
                    };
                    let d = (o.xy() - span.xy).norm();
                    // Seen in this frame beside the view: another object.
                    if other == id || d >= span.radius || o.has_frame(frame) {
                        continue;
                    }
                    if t.class_override
                        .is_none_or(|c| o.class_override.is_none_or(|e| c == e))
                        && *t_sure.get_or_init(|| sure(&t.evidence))
                        && sure(&o.evidence)
                        && best.is_none_or(|(b, k)| (d, other) < (b, k))
                    {
                        best = Some((d, other));
                    }
                }
            }
        }
        best.map(|(_, o)| o)
    }

    /// Merges track `gone` into `keep` (also the admin merge). Returns false if either is
    /// missing or they are the same.
    pub fn merge(&mut self, keep: u64, gone: u64) -> bool {
        if keep == gone || !self.tracks.contains_key(&keep) {
            return false;
        }
        let Some(g) = self.tracks.remove(&gone) else {
            return false;
        };
        self.grid_remove(gone, g.cell);
        let keep_recent = self.cfg.recent_observations;
        let old_cell;
        {
            let Some(t) = self.tracks.get_mut(&keep) else {
                return false;
            };
            old_cell = t.cell;
            t.info += g.info;
            t.info_mean += g.info_mean;
            t.refresh();
            for k in 0..3 {
                t.size_sum[k] += g.size_sum[k];
            }
            for (e, l) in t.evidence.iter_mut().zip(g.evidence.iter()) {
                *e += l;
            }
            if t.observations == 0 {
                t.first_seen_ns = g.first_seen_ns;
            }
            t.first_seen_ns = t.first_seen_ns.min(g.first_seen_ns);
            t.last_seen_ns = t.last_seen_ns.max(g.last_seen_ns);
            t.observations += g.observations;
            t.distinct_frames += g.distinct_frames;
            for f in g.frames {
                if !t.has_frame(f) {
                    t.frames.push_back(f);
                }
            }
            while t.frames.len() > FRAME_RING {
                t.frames.pop_front();
            }
            for r in g.robots {
                if let Err(i) = t.robots.binary_search(&r) {
                    t.robots.insert(i, r);
                }
            }
            t.recent.extend(g.recent);
            t.recent.make_contiguous().sort_by_key(|o| o.key);
            while t.recent.len() > keep_recent {
                t.recent.pop_front();
            }
            if t.class_override.is_none() {
                t.class_override = g.class_override;
            }
            for b in g.by_robot {
                t.add_by_robot(&b.robot, b.info, b.info_mean);
            }
            for &o in &g.seen_with {
                t.add_seen_with(o);
            }
            t.seen_with.retain(|&o| o != keep && o != gone);
        }
        // Who was seen with `gone` was seen with `keep`.
        for &o in &g.seen_with {
            if let Some(u) = self.tracks.get_mut(&o) {
                u.seen_with.retain(|&x| x != gone);
                if o != keep {
                    u.add_seen_with(keep);
                }
            }
        }
        // A merged track is no longer what its views of the frame joined.
        for (_, views) in self.frame_views.values_mut() {
            views.retain(|l| l.track != keep && l.track != gone);
        }
        for (_, ids) in self.frame_tracks.values_mut() {
            if let Some(k) = ids.iter().position(|&x| x == gone) {
                if ids.contains(&keep) {
                    ids.swap_remove(k);
                } else {
                    ids[k] = keep;
                }
            }
        }
        self.move_in_grid(keep, old_cell);
        self.merges += 1;
        true
    }

    /// Removes a track (admin delete).
    pub fn remove(&mut self, id: u64) -> bool {
        match self.tracks.remove(&id) {
            Some(t) => {
                self.grid_remove(id, t.cell);
                true
            }
            None => false,
        }
    }
}

/// The least posterior on one class for [`AssociationConfig::same_class_merge`]: a little
/// below `[fusion] resolve_confidence` (0.95), so that a track about to be resolved counts.
pub const SAME_CLASS_SURE: f64 = 0.9;

/// The chance that two posteriors name the same class, `Σ p q`.
fn agreement(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

/// A view's centre, reach and class for [`AssociationConfig::span_merge`].
#[derive(Debug, Clone, Copy)]
struct Span {
    xy: Vector2<f64>,
    radius: f64,
    class: usize,
}

/// The best class of a posterior or of log-likelihoods, and its value.
fn best_class(p: &[f64]) -> Option<(usize, f64)> {
    p.iter()
        .copied()
        .enumerate()
        .max_by(|x, y| x.1.total_cmp(&y.1))
}

/// Both posteriors put more than [`SAME_CLASS_SURE`] on the same class.
fn sure_of_one_class(a: &[f64], b: &[f64]) -> bool {
    matches!(
        (best_class(a), best_class(b)),
        (Some((i, p)), Some((j, q))) if i == j && p > SAME_CLASS_SURE && q > SAME_CLASS_SURE
    )
}
