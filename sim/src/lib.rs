//! The simulated arena (pure: no networking): an apartment-like floor plan with objects of the ten
//! thesis classes, a Kinect-like RGB-D sensor ray-cast against it, seven robots exploring it, and
//! the ground truth. Everything is deterministic from a seed: the same seed gives the same frames,
//! byte for byte.
//!
//! ```
//! use cartomatic_sim::{Simulation, SimConfig};
//! let sim = Simulation::new(7, &SimConfig::default());
//! let frame = sim.frame(0, 12.0);
//! assert_eq!((frame.cloud.width, frame.cloud.height), (640, 480));
//! assert!(frame.cloud.labels.is_some());
//! ```

pub mod arena;
pub mod dataset;
pub mod models;
pub mod robots;
pub mod sensor;
pub mod shapes;

pub use arena::{Arena, ArenaConfig};
pub use models::CLASSES;
pub use robots::{Pose2, RobotConfig, Trajectory};
pub use sensor::{Renderer, SensorConfig};

use cartomatic_perception::cloud::PointCloud;
use cartomatic_perception::geometry::Extrinsic;
use nalgebra::Isometry3;

/// All simulation parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Floor plan and objects.
    pub arena: ArenaConfig,
    /// Number of robots (`r1` … `rN`).
    pub robots: usize,
    /// Robot motion and localisation noise.
    pub robot: RobotConfig,
    /// The RGB-D sensor.
    pub sensor: SensorConfig,
    /// Camera mounting: height (m) and downward tilt (deg) on a mast at the robot's centre.
    pub camera_height_m: f64,
    /// See `camera_height_m`.
    pub camera_tilt_deg: f64,
}

/// The standard deviation of [`robots::RobotConfig`]'s drift per unit of amplitude: each axis
/// is the mean of two sinusoids of amplitude U(0.5, 1), so its variance is
/// 2 · E[a²] · ½ / 4 = 0.1458 (E[a²] = 7/12).
pub const DRIFT_SIGMA_PER_AMPLITUDE: f32 = 0.381_88;

/// The footprint merge's group diameter where objects touch (m): its compact stage joins, whatever
/// their colours, only groups that fit in 0.4 m together (a fan's head and pole, a plant's
/// foliage and pot: objects of two colours); the wider parts of one colour are the part stage's
/// ([`TOUCHING_PART_GAP_M`]). Without the part stage 0.6 m was the best trade (seeds 23-27,
/// active, 30 s): 0.7 m found 240 of the 300 objects against 266 (neighbours joined), 0.5 m left
/// 13 duplicates against 6 (chairs in pieces).
pub const TOUCHING_GROUP_DIAMETER_M: f64 = 0.4;

/// The footprint merge's part gap where objects touch (m; its part stage, with colour distance
/// [`TOUCHING_PART_COLOUR_DISTANCE`] and the default union diameter 0.8 m): a wheeled chair's
/// spoke, or a chair's backrest seen apart from its seat, cut off its chair by a depth jump.
///
/// Measured against the simulator's labels in the hard arena's frames (seeds 23-27, 3 robots,
/// a frame every 0.5 s for 45 s; objects cut into several pieces in a frame, and segments that
/// join two objects): the compact stage alone at 0.6 m, 404 pieces and 110 joins; at 0.4 m, 871
/// and 18; 0.6 m and parts within 6 cm (colour 0.2), 218 and 110; 0.4 m and parts within
/// 0.4 m: colour 0.2, 45 and 118; colour 0.15, 95 and 48 (chosen); colour 0.1, 151 and 39;
/// within 0.3 m (0.15), 115 and 42. The colour of two touching objects mostly differs by more
/// than 0.35, that of one object's parts by less than 0.2 (90 %). A wheeled chair's dark base
/// and its fabric are about 0.25 apart: its spokes join its base, and base and seat join only
/// when they fit the compact stage. `hard::parts_of_one_colour_join_their_object...` checks it
/// on seeds 40-41.
pub const TOUCHING_PART_GAP_M: f64 = 0.4;

/// See [`TOUCHING_PART_GAP_M`].
pub const TOUCHING_PART_COLOUR_DISTANCE: f64 = 0.15;

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            arena: ArenaConfig::default(),
            robots: 7,
            robot: RobotConfig::default(),
            sensor: SensorConfig::default(),
            camera_height_m: 0.35,
            camera_tilt_deg: 15.0,
        }
    }
}

impl SimConfig {
    /// A harder arena than the thesis's (issue #19, item 2), for `robots` robots (3 in the
    /// issue): 60 objects, most of them in clusters that touch (60 % placed 0 to 0.2 m from
    /// another's footprint, none kept apart), and a SLAM-like localisation error instead of the
    /// LIDAR's 5 cm: a drift of σ 0.15 m per axis and 3° in heading that varies slowly (sums of
    /// sinusoids of 40 to 90 s periods, [`robots`]), plus the same white noise. The drift's
    /// σ is 0.382 × its amplitude (two sinusoids of amplitude U(0.5, 1), averaged).
    pub fn hard(robots: usize) -> Self {
        let mut c = Self {
            robots,
            ..Self::default()
        };
        c.arena.objects = 60;
        c.arena.beside_other = 0.6;
        c.arena.clearance_m = 0.0;
        c.robot.position_drift_m = 0.15 / DRIFT_SIGMA_PER_AMPLITUDE;
        c.robot.heading_drift_rad = 3f32.to_radians() / DRIFT_SIGMA_PER_AMPLITUDE;
        c
    }

    /// The perception parameters for this simulated robot: the defaults, with footprint
    /// merging on (the parts of one object standing on the floor join; nothing is stacked in the
    /// arena), groups up to 0.7 m across joined (the arena keeps objects `clearance_m` = 0.3 m
    /// apart, and no object is wider than 0.7 m), and walls removed from segments wider than any
    /// object. Edge-aware segmentation was measured too and recovers no more here (81 %, before
    /// wall removal). Where objects may touch (`clearance_m` below 0.3 m: the hard arena),
    /// groups up to [`TOUCHING_GROUP_DIAMETER_M`] only, then the parts of one colour within
    /// [`TOUCHING_PART_GAP_M`] of each other up to 0.8 m (a chair's parts).
    pub fn perception(&self) -> cartomatic_perception::pipeline::PerceptionConfig {
        let mut c = cartomatic_perception::pipeline::PerceptionConfig::default();
        c.segmentation.footprint.enabled = true;
        let touching = self.arena.clearance_m < 0.3;
        c.segmentation.footprint.group_diameter_m = if touching {
            TOUCHING_GROUP_DIAMETER_M
        } else {
            0.7
        };
        if touching {
            c.segmentation.footprint.part_gap_m = TOUCHING_PART_GAP_M;
            c.segmentation.footprint.part_colour_distance = TOUCHING_PART_COLOUR_DISTANCE;
        }
        c.segmentation.structure.enabled = true;
        c
    }

    /// The camera extrinsic of every robot.
    pub fn extrinsic(&self) -> Extrinsic {
        Extrinsic {
            xyz: [0.0, 0.0, self.camera_height_m],
            rpy: [0.0, self.camera_tilt_deg.to_radians(), 0.0],
        }
    }
}

/// One simulated frame.
#[derive(Debug, Clone)]
pub struct SimFrame {
    /// Organized XYZRGB in the camera optical frame; labels are ground-truth object ids.
    pub cloud: PointCloud,
    /// Where the robot really was.
    pub true_pose: Pose2,
    /// What its localisation reported.
    pub reported_pose: Pose2,
    /// Simulation time (s).
    pub time_s: f32,
}

/// A seeded arena with its robots.
#[derive(Debug, Clone)]
pub struct Simulation {
    /// Seed.
    pub seed: u64,
    /// Parameters.
    pub config: SimConfig,
    /// The arena.
    pub arena: Arena,
    /// One trajectory per robot.
    pub robots: Vec<Trajectory>,
}

impl Simulation {
    /// Builds the arena and plans the robots of `seed`.
    pub fn new(seed: u64, config: &SimConfig) -> Self {
        let arena = Arena::generate(seed, &config.arena);
        let robots = (0..config.robots)
            .map(|r| Trajectory::plan(&arena, r, seed, &config.robot))
            .collect();
        Self {
            seed,
            config: config.clone(),
            arena,
            robots,
        }
    }

    /// Robot id of index `r` (`r1` for 0).
    pub fn robot_id(r: usize) -> String {
        format!("r{}", r + 1)
    }

    /// Index of a robot id such as `r3`.
    pub fn robot_index(&self, id: &str) -> Option<usize> {
        id.strip_prefix('r')
            .and_then(|n| n.parse::<usize>().ok())
            .filter(|&n| n >= 1 && n <= self.robots.len())
            .map(|n| n - 1)
    }

    /// `map_from_camera` (optical frame) for a robot pose.
    pub fn map_from_camera(&self, pose: &Pose2) -> Isometry3<f32> {
        let rc: Isometry3<f32> = nalgebra::convert(self.config.extrinsic().robot_from_camera());
        pose.map_from_robot() * rc
    }

    /// The frame robot `r` sees at time `t` (rendered from its true pose).
    pub fn frame(&self, r: usize, t: f32) -> SimFrame {
        let mut renderer = Renderer::default();
        self.frame_with(&mut renderer, r, t)
    }

    /// [`Self::frame`] reusing a renderer's buffers.
    pub fn frame_with(&self, renderer: &mut Renderer, r: usize, t: f32) -> SimFrame {
        let traj = &self.robots[r.min(self.robots.len().saturating_sub(1))];
        let true_pose = traj.pose_at(t);
        let reported_pose = traj.reported_pose_at(t);
        let noise_seed = self.seed ^ ((r as u64 + 1) << 48) ^ (t * 1000.0).round() as i64 as u64;
        let cloud = renderer.render(
            &self.arena,
            &self.map_from_camera(&true_pose),
            &self.config.sensor,
            noise_seed,
        );
        SimFrame {
            cloud,
            true_pose,
            reported_pose,
            time_s: t,
        }
    }
}
