//! The networked agent: frames from a source, through perception, a model and placement, to
//! observations on Zenoh (`design.md` keys). The only module of the library that touches the
//! network; everything it computes comes from the pure modules.
//!
//! - Observations go out on an advanced publisher (zenoh-ext): a cache of recent samples and
//!   sample-miss detection with heartbeats, so an advanced subscriber that joins late or
//!   restarts recovers what it missed from the cache.
//! - A liveliness token at `.../alive` while the agent runs; a `RobotStatus` every second.
//! - One frame at a time: when processing falls behind the source's rate, the frames that came
//!   due meanwhile are dropped and counted, never queued.

use cartomatic_classify::model::Model;
use cartomatic_perception::geometry::Extrinsic;
use cartomatic_perception::pipeline::{Perception, PerceptionConfig};
use cartomatic_perception::placement::{
    FrameContext, PlacementConfig, map_from_robot, observation, place,
};
use cartomatic_perception::relocalise::{RelocaliseConfig, Relocaliser};
use cartomatic_perception::{FloorMode, PointCloud};
use cartomatic_proto::floorplan::Wall;
use cartomatic_proto::{Observation, Pose, RobotStatus, keys};
use cartomatic_sim::{Renderer, Simulation};
use cartomatic_zenoh::presets;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh_ext::{AdvancedPublisherBuilderExt, AdvancedSubscriberBuilderExt};

/// Errors of the networked agent.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A bad Zenoh configuration (file or flags), or a session that could not be opened.
    #[error(transparent)]
    Session(#[from] cartomatic_zenoh::ZenohError),
    /// Zenoh failed (open, declare).
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A bad robot id.
    #[error(transparent)]
    RobotId(#[from] keys::BadRobotId),
    /// The recording could not be written.
    #[error("recording: {0}")]
    Record(String),
    /// A frame source could not be opened (its folder, its poses file, its recording).
    #[error("{}: {message}", path.display())]
    Source {
        /// The folder or file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The model does not take the pipeline's features.
    #[error(
        "model {model_id} takes {got} features ({names:?}); the pipeline gives the 12 of design.md"
    )]
    Model {
        /// The model.
        model_id: String,
        /// Its input size.
        got: usize,
        /// Its feature names.
        names: Vec<String>,
    },
}

fn zerr(e: impl std::fmt::Display) -> NodeError {
    NodeError::Zenoh(e.to_string())
}

/// Where frames come from.
#[derive(Debug)]
pub enum Source {
    /// A robot of a simulated arena: frames rendered from its true pose, its reported pose used
    /// for placement.
    Sim {
        /// The simulation.
        sim: Box<Simulation>,
        /// Robot index.
        robot: usize,
        /// Simulation time of frame 0 (s).
        start_s: f32,
    },
    /// PCD frames of a folder in name order, with poses from its `poses.csv`
    /// (`stamp_ns,x,y,z,qx,qy,qz,qw`, one line per frame in the same order).
    Pcd {
        /// The frame files, sorted.
        files: Vec<PathBuf>,
        /// One pose per frame: stamp and x, y, yaw (NaN when the line is missing or bad).
        poses: Vec<(u64, [f64; 3])>,
    },
    /// A recording made by the agent (`--record`).
    Recording {
        /// Its frames, in order.
        frames: Vec<(crate::record::PoseRecord, PointCloud)>,
    },
    /// Live from the robot's ROS 2 graph over rmw_zenoh ([`crate::ros2`]): its frames as they
    /// come; each frame's objects also go out as a `Detection3DArray`.
    Ros2 {
        /// The agent's ROS 2 node.
        node: Box<crate::ros2::Ros2Node>,
    },
    /// A ROS 2 bag (MCAP): clouds or depth images and their pose from TF or a pose topic
    /// ([`cartomatic_ros::bag`]); each frame keeps its stamp and its camera mounting.
    Rosbag {
        /// The bag's frames, read as they are asked for.
        frames: Box<cartomatic_ros::bag::BagFrames>,
        /// Paced by the frames' stamps (a recorder's log times follow them), else unpaced.
        paced: bool,
        /// The first frame's stamp and when it was given out.
        first: Option<(u64, Instant)>,
    },
}

/// A ROS source's cloud as the pipeline's (the same vectors, moved).
fn point_cloud(c: cartomatic_ros::cloud::Cloud) -> PointCloud {
    PointCloud {
        width: c.width,
        height: c.height,
        xyz: c.xyz,
        rgb: c.rgb,
        labels: None,
    }
}

/// The simulation time of frame `k` at `rate_hz` from `start_s` (s).
fn sim_time(start_s: f32, k: u64, rate_hz: f64) -> f64 {
    start_s as f64 + k as f64 / rate_hz
}

/// One frame from a source.
#[derive(Debug)]
pub struct SourceFrame {
    /// The cloud (camera frame).
    pub cloud: PointCloud,
    /// The pose the localisation reported: x, y (m), yaw (rad); NaN when it has none.
    pub pose: [f64; 3],
    /// Source time of the frame (s).
    pub time_s: f64,
    /// The frame's own stamp (ns since the epoch), when the source has one (ROS sources);
    /// otherwise the agent stamps it from its start time and `time_s`.
    pub stamp_ns: Option<u64>,
    /// `base_link ← camera` at this frame, when the source knows it (TF); otherwise the
    /// configured extrinsic.
    pub robot_from_camera: Option<nalgebra::Isometry3<f64>>,
}

/// What a source gives for frame `k`.
#[derive(Debug)]
pub enum Next {
    /// A frame.
    Frame(SourceFrame),
    /// A frame that could not be read (counted by kind; the agent carries on).
    Bad(&'static str),
    /// No frame yet (a live source): the agent reports its status and asks again.
    Wait,
    /// No more frames.
    End,
}

impl Source {
    /// The `pcd:DIR` source.
    pub fn pcd_folder(dir: &std::path::Path) -> Result<Self, NodeError> {
        let source = |path: &std::path::Path, e: std::io::Error| NodeError::Source {
            path: path.to_owned(),
            message: e.to_string(),
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| source(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "pcd"))
            .collect();
        files.sort();
        let csv = dir.join("poses.csv");
        let text = std::fs::read_to_string(&csv).map_err(|e| source(&csv, e))?;
        let poses = text
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.starts_with("stamp_ns"))
            .map(|l| {
                let v: Vec<f64> = l
                    .split(',')
                    .map(|f| f.trim().parse().unwrap_or(f64::NAN))
                    .collect();
                if v.len() != 8 {
                    return (0, [f64::NAN; 3]);
                }
                let (qx, qy, qz, qw) = (v[4], v[5], v[6], v[7]);
                let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
                (v[0].max(0.0) as u64, [v[1], v[2], yaw])
            })
            .collect();
        Ok(Source::Pcd { files, poses })
    }

    /// The `mcap:FILE` source.
    pub fn recording(path: &std::path::Path) -> Result<Self, NodeError> {
        let r = crate::record::Recording::read(path).map_err(|e| NodeError::Source {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        Ok(Source::Recording { frames: r.frames })
    }

    /// Frame `k` at `rate_hz`.
    pub fn frame(&mut self, renderer: &mut Renderer, k: u64, rate_hz: f64) -> Next {
        match self {
            Source::Sim {
                sim,
                robot,
                start_s,
            } => {
                let t = sim_time(*start_s, k, rate_hz);
                let f = sim.frame_with(renderer, *robot, t as f32);
                Next::Frame(SourceFrame {
                    cloud: f.cloud,
                    pose: [
                        f.reported_pose.x as f64,
                        f.reported_pose.y as f64,
                        f.reported_pose.yaw as f64,
                    ],
                    time_s: t,
                    stamp_ns: None,
                    robot_from_camera: None,
                })
            }
            Source::Pcd { files, poses } => {
                let Some(file) = files.get(k as usize) else {
                    return Next::End;
                };
                let Some(&(stamp, pose)) = poses.get(k as usize) else {
                    return Next::Bad("bad_pose");
                };
                match cartomatic_perception::io::read_cloud(file) {
                    Ok(cloud) => Next::Frame(SourceFrame {
                        cloud,
                        pose,
                        time_s: stamp as f64 * 1e-9,
                        stamp_ns: None,
                        robot_from_camera: None,
                    }),
                    Err(e) => {
                        tracing::warn!("{e}");
                        Next::Bad("bad_frame")
                    }
                }
            }
            Source::Recording { frames } => match frames.get(k as usize) {
                Some((p, cloud)) => Next::Frame(SourceFrame {
                    cloud: cloud.clone(),
                    pose: [p.x, p.y, p.yaw],
                    time_s: p.stamp_ns as f64 * 1e-9,
                    stamp_ns: None,
                    robot_from_camera: None,
                }),
                None => Next::End,
            },
            Source::Rosbag {
                frames,
                paced,
                first,
            } => match frames.next_frame() {
                Some(Ok(f)) => {
                    let (t0, started) = *first.get_or_insert((f.stamp_ns, Instant::now()));
                    if *paced {
                        let due = Duration::from_nanos(f.stamp_ns.saturating_sub(t0));
                        if let Some(wait) = due.checked_sub(started.elapsed()) {
                            std::thread::sleep(wait);
                        }
                    }
                    Next::Frame(SourceFrame {
                        cloud: point_cloud(f.cloud),
                        pose: f.pose,
                        time_s: f.stamp_ns.saturating_sub(t0) as f64 * 1e-9,
                        stamp_ns: Some(f.stamp_ns),
                        robot_from_camera: Some(f.robot_from_camera),
                    })
                }
                Some(Err(kind)) => Next::Bad(kind),
                None => Next::End,
            },
            Source::Ros2 { node } => match node.next_frame(Duration::from_millis(200)) {
                Some(f) => Next::Frame(SourceFrame {
                    cloud: point_cloud(f.cloud),
                    pose: f.pose,
                    time_s: f.stamp_ns as f64 * 1e-9,
                    stamp_ns: Some(f.stamp_ns),
                    robot_from_camera: Some(f.robot_from_camera),
                }),
                None => Next::Wait,
            },
        }
    }

    /// The `rosbag:FILE` source.
    pub fn rosbag(
        path: &std::path::Path,
        frames: cartomatic_ros::frames::FrameConfig,
        paced: bool,
    ) -> Result<Self, NodeError> {
        let frames =
            cartomatic_ros::bag::BagFrames::open(path, frames).map_err(|e| NodeError::Source {
                path: path.to_owned(),
                message: e.to_string(),
            })?;
        Ok(Source::Rosbag {
            frames: Box::new(frames),
            paced,
            first: None,
        })
    }

    /// Sends the robot to look from `viewpoint` (issue #19, item 3), at the time of frame `k`
    /// at `rate_hz` (sim) or of the last frame, `now` (s, source time). Returns the source time
    /// until which the robot is busy with it, or `None` when this source cannot move (recorded
    /// sources) or the goal is unreachable.
    pub fn go_to(
        &mut self,
        k: u64,
        rate_hz: f64,
        now: f64,
        viewpoint: &cartomatic_proto::Viewpoint,
        follow: &crate::look::LookFollow,
    ) -> Result<Option<f64>, NodeError> {
        match self {
            Source::Sim {
                sim,
                robot,
                start_s,
            } => {
                let t = sim_time(*start_s, k, rate_hz);
                let goal = cartomatic_sim::Pose2 {
                    x: viewpoint.x as f32,
                    y: viewpoint.y as f32,
                    yaw: viewpoint.yaw as f32,
                };
                let Simulation { arena, robots, .. } = sim.as_mut();
                let arrived = robots
                    .get_mut(*robot)
                    .and_then(|traj| traj.divert(arena, t as f32, goal, follow.dwell_s as f32));
                Ok(arrived.map(|a| a as f64 + follow.dwell_s))
            }
            Source::Ros2 { node } => {
                node.publish_goal(viewpoint)?;
                Ok(Some(now + follow.goal_timeout_s))
            }
            _ => Ok(None),
        }
    }

    /// Whether the source paces itself (the agent then neither paces nor drops its frames).
    fn self_paced(&self) -> bool {
        matches!(self, Source::Rosbag { .. } | Source::Ros2 { .. })
    }

    /// What the source refused, by kind (ROS sources), for the agent's error counters.
    pub fn refused(&self) -> BTreeMap<String, u64> {
        match self {
            Source::Rosbag { frames, .. } => frames
                .counts()
                .into_iter()
                .map(|(k, v)| (k.to_owned(), v))
                .collect(),
            Source::Ros2 { node } => node.counts(),
            _ => BTreeMap::new(),
        }
    }
}

/// The agent's parameters.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    /// Robot id (`r1` …).
    pub robot_id: String,
    /// Frames per second asked of the source.
    pub rate_hz: f64,
    /// Perception.
    pub perception: PerceptionConfig,
    /// The camera on the robot.
    pub extrinsic: Extrinsic,
    /// Placement uncertainties.
    pub placement: PlacementConfig,
    /// Stop after this many frames (None: until stopped).
    pub max_frames: Option<u64>,
    /// Observations kept in the publisher's cache for late or restarting subscribers.
    pub cache_samples: usize,
    /// Time between status reports.
    pub status_period: Duration,
    /// Run as fast as frames can be processed (no pacing, nothing dropped): replays and tests.
    pub unpaced: bool,
    /// Least points of an object worth publishing.
    pub min_points: usize,
    /// Record frames, poses and observations to this MCAP file.
    pub record: Option<PathBuf>,
    /// Also publish objects with an empty candidate set (no class accepts them).
    pub publish_unrecognised: bool,
    /// Follow the server's look requests ([`crate::look`]); `None`: explore only.
    pub look: Option<crate::look::LookFollow>,
    /// Run on a shared simulated clock as this robot (its index): frames when granted, its
    /// observations and status in turn, stamps from the clock's epoch ([`crate::lockstep`]).
    /// Implies `unpaced`.
    pub lockstep: Option<(std::sync::Arc<crate::lockstep::Lockstep>, usize)>,
    /// Correct the localisation's drift against these walls of the floor plan
    /// ([`cartomatic_perception::relocalise`]); `None`: the reported pose as it is.
    pub relocalise: Option<(RelocaliseConfig, Vec<Wall>)>,
}

impl AgentConfig {
    /// Defaults for a robot: 5 Hz, the simulator's perception and camera.
    pub fn new(robot_id: &str) -> Self {
        let sim = cartomatic_sim::SimConfig::default();
        Self {
            robot_id: robot_id.to_string(),
            rate_hz: 5.0,
            perception: sim.perception(),
            extrinsic: sim.extrinsic(),
            placement: PlacementConfig::default(),
            max_frames: None,
            cache_samples: 10_000,
            status_period: Duration::from_secs(1),
            unpaced: false,
            min_points: 200,
            record: None,
            publish_unrecognised: false,
            look: None,
            lockstep: None,
            relocalise: None,
        }
    }
}

/// Counters of a run (also what the status reports).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct AgentStats {
    /// Frames processed.
    pub frames_processed: u64,
    /// Frames dropped (processing fell behind).
    pub frames_dropped: u64,
    /// Observations published.
    pub observations_published: u64,
    /// Of those, evicted from the publication cache before any subscriber could take them
    /// ([`CacheWatch`]).
    pub observations_evicted: u64,
    /// Look requests taken as goals ([`crate::look`]).
    pub look_goals: u64,
    /// Segments the model's `background` class took: not objects, not published.
    pub background_rejected: u64,
    /// Frames whose pose the floor plan's walls corrected (`--floorplan`: enough wall points
    /// in view); the others kept the correction of the frames before.
    pub frames_relocalised: u64,
    /// The correction in use against the floor plan: `[dx, dy]` (m) and `dyaw` (rad) added to
    /// the reported pose.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pose_correction: Option<[f64; 3]>,
    /// Errors by kind.
    pub errors: BTreeMap<String, u64>,
    /// Per-frame processing times of the last frames (ms).
    #[serde(skip)]
    pub recent_ms: Vec<f64>,
}

/// The agent's TOML configuration file (`robot-agent run --config agent.toml`): the camera's
/// mounting, the placement's error model and the perception settings; what it leaves out
/// keeps its default.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentFile {
    /// `[perception]`.
    pub perception: Option<PerceptionConfig>,
    /// `[placement]`.
    pub placement: Option<cartomatic_perception::placement::PlacementConfig>,
    /// `[extrinsic]`.
    pub extrinsic: Option<Extrinsic>,
    /// `[look]`: follow the server's look requests with these settings.
    pub look: Option<crate::look::LookFollow>,
    /// `[relocalise]`: the correction against the floor plan (`robot-agent run --floorplan`
    /// turns it on).
    pub relocalise: Option<RelocaliseConfig>,
}

impl AgentFile {
    /// Reads and parses `path`.
    pub fn load(path: &std::path::Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("reading {}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| format!("parsing {}: {e}", path.display()))
    }

    /// Sets what the file gives in `config`.
    pub fn apply(self, config: &mut AgentConfig) {
        if let Some(p) = self.perception {
            config.perception = p;
        }
        if let Some(p) = self.placement {
            config.placement = p;
        }
        if let Some(e) = self.extrinsic {
            config.extrinsic = e;
        }
        if let Some(l) = self.look {
            config.look = Some(l);
        }
    }
}

/// Counts the observations a long outage costs (issue #16, scenario 10): while no subscriber
/// matches the observation publisher, what is published waits in its cache, which keeps the
/// last `cache` of them. When a subscriber comes back (and fetches the cache), the ones before
/// those are gone; while none is there, each publish past `cache` evicts one more. The agent
/// warns (every 10 s at most) and reports the count in its status
/// (`observations_evicted`), so that the server records the loss instead of asking for it
/// again and again.
#[derive(Debug, Clone)]
pub struct CacheWatch {
    cache: u64,
    /// Published since a subscriber last matched.
    unmatched: u64,
    /// Evicted during earlier outages.
    lost: u64,
    last_warn: Option<Instant>,
}

impl CacheWatch {
    /// A watch over a cache of `cache` observations.
    pub fn new(cache: usize) -> Self {
        Self {
            cache: cache as u64,
            unmatched: 0,
            lost: 0,
            last_warn: None,
        }
    }

    /// Records one observation published, with whether a subscriber matched then.
    pub fn published(&mut self, matched: bool) {
        if matched {
            self.lost += self.unmatched.saturating_sub(self.cache);
            self.unmatched = 0;
        } else {
            self.unmatched += 1;
        }
    }

    /// Observations evicted before any subscriber could take them.
    pub fn evicted(&self) -> u64 {
        self.lost + self.unmatched.saturating_sub(self.cache)
    }

    /// Warns (at most every 10 s) while observations are being evicted unseen.
    fn warn(&mut self, robot: &str) {
        if self.unmatched > self.cache
            && self
                .last_warn
                .is_none_or(|t| t.elapsed() >= Duration::from_secs(10))
        {
            self.last_warn = Some(Instant::now());
            tracing::warn!(
                robot,
                evicted = self.evicted(),
                "no server for {} observations: the publication cache ({} observations) is \
                 full and the oldest are lost",
                self.unmatched,
                self.cache
            );
        }
    }
}

impl AgentStats {
    fn error(&mut self, kind: &str) {
        *self.errors.entry(kind.to_string()).or_default() += 1;
    }

    fn record(&mut self, ms: f64) {
        if self.recent_ms.len() >= 512 {
            self.recent_ms.remove(0);
        }
        self.recent_ms.push(ms);
    }

    /// The `q` quantile of the recent processing times (ms).
    pub fn quantile_ms(&self, q: f64) -> f64 {
        let mut v = self.recent_ms.clone();
        v.sort_by(f64::total_cmp);
        v.get(((v.len() as f64 - 1.0) * q).round().max(0.0) as usize)
            .copied()
            .unwrap_or(0.0)
    }
}

pub use cartomatic_zenoh::now_ns;

/// Frame processing without the network: perception, classification and placement of every
/// object of `frame`; the building block of the agent, its benchmark and its tests.
#[derive(Debug)]
pub struct FrameProcessor {
    /// The pipeline.
    pub perception: Perception,
    /// The model.
    pub model: Model,
    robot_from_camera: nalgebra::Isometry3<f64>,
    floor: FloorMode,
    placement: PlacementConfig,
    min_points: usize,
    publish_unrecognised: bool,
    /// The model's `background` class, if it has one.
    background: Option<usize>,
    /// Segments the background class took (not published).
    pub background_rejected: u64,
    /// The agent run its observations carry (`Observation::session`); 0 until set.
    pub session: u32,
    /// The localisation's correction against the floor plan, if it has one.
    pub relocaliser: Option<Relocaliser>,
}

/// The class name that means "not an object" in a model ([`FrameProcessor`] drops what it
/// scores best): `cartomatic_sim::dataset::BACKGROUND`.
pub const BACKGROUND_CLASS: &str = cartomatic_sim::dataset::BACKGROUND;

/// A fresh `Observation::session`: random, non-zero, different at each call (std's randomly
/// keyed hasher over the time, the process and a counter; no RNG crate needed for 32 bits of
/// "not the last run").
pub fn new_session_id() -> u32 {
    use std::hash::{BuildHasher, Hasher};
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(cartomatic_zenoh::now_ns());
    h.write_u32(std::process::id());
    h.write_u64(CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed));
    let v = h.finish();
    // Fold the 64 bits into 32 (the truncation is the point).
    ((v ^ (v >> 32)) as u32).max(1)
}

impl FrameProcessor {
    /// A processor for `config` and `model`; the model must take the 12 features.
    pub fn new(model: Model, config: &AgentConfig) -> Result<Self, NodeError> {
        if model.dim() != cartomatic_perception::features::FEATURE_DIM {
            return Err(NodeError::Model {
                model_id: model.model_id.clone(),
                got: model.dim(),
                names: model.feature_names.clone(),
            });
        }
        let rc = config.extrinsic.robot_from_camera();
        Ok(Self {
            perception: Perception::new(config.perception.clone()),
            robot_from_camera: rc,
            floor: FloorMode::Calibrated(rc),
            placement: config.placement.clone(),
            min_points: config.min_points,
            publish_unrecognised: config.publish_unrecognised,
            background: model.classes.iter().position(|c| c == BACKGROUND_CLASS),
            background_rejected: 0,
            session: 0,
            relocaliser: config
                .relocalise
                .as_ref()
                .map(|(c, walls)| Relocaliser::new(c.clone(), walls)),
            model,
        })
    }

    /// The camera's mounting (`base_link ← camera`) in use.
    pub fn robot_from_camera(&self) -> nalgebra::Isometry3<f64> {
        self.robot_from_camera
    }

    /// Sets the camera's mounting (`base_link ← camera`) for the next frames: a ROS source
    /// gives it per frame from TF.
    pub fn set_robot_from_camera(&mut self, rc: nalgebra::Isometry3<f64>) {
        self.robot_from_camera = rc;
        if matches!(self.floor, FloorMode::Calibrated(_)) {
            self.floor = FloorMode::Calibrated(rc);
        }
    }

    /// The observations of one frame, with each object's point indices.
    pub fn process(
        &mut self,
        cloud: &PointCloud,
        robot_id: &str,
        frame_seq: u64,
        stamp_ns: u64,
        pose: [f64; 3],
    ) -> Vec<(Observation, Vec<u32>)> {
        self.process_placed(cloud, robot_id, frame_seq, stamp_ns, pose)
            .into_iter()
            .map(|(o, i, _)| (o, i))
            .collect()
    }

    /// [`FrameProcessor::process`] with each object's principal axes in `map` (its box's
    /// orientation).
    pub fn process_placed(
        &mut self,
        cloud: &PointCloud,
        robot_id: &str,
        frame_seq: u64,
        stamp_ns: u64,
        pose: [f64; 3],
    ) -> Vec<(Observation, Vec<u32>, [[f64; 3]; 3])> {
        let result = self.perception.process(cloud, &self.floor);
        // The wall points put the pose right before anything is placed with it.
        let (pose, pose_cov) = match self.relocaliser.as_mut() {
            Some(r) => {
                let walls = r.wall_points(cloud, &result.objects, &self.robot_from_camera, pose);
                r.correct(stamp_ns as f64 * 1e-9, pose, &walls);
                (r.apply(pose), Some(r.covariance()))
            }
            None => (pose, None),
        };
        let m = map_from_robot(pose[0], pose[1], pose[2]);
        let ctx = FrameContext {
            robot_id,
            session: self.session,
            frame_seq,
            stamp_ns,
            pose,
            classes: &self.model.classes,
            classifier: self.model.classifier(),
            model_id: &self.model.model_id,
        };
        let mut out = Vec::new();
        for o in result
            .objects
            .into_iter()
            .filter(|o| o.point_count >= self.min_points)
        {
            let Ok(prediction) = self.model.predict(&o.feature_vector()) else {
                continue;
            };
            // A segment that no class's networks accept (a wall's end, a door frame) is not an
            // object of the arena: nothing to publish.
            if !self.publish_unrecognised && !prediction.members.iter().any(|&m| m) {
                continue;
            }
            // A model with a `background` class (issue #19, item 4: trained on what walls and
            // furniture give the pipeline) says "not an object" when that class scores best.
            if self.background.is_some() && prediction.best() == self.background {
                self.background_rejected += 1;
                continue;
            }
            let placed = place(
                &o,
                &m,
                &self.robot_from_camera,
                &self.placement,
                pose_cov.as_ref(),
            );
            let obs = observation(
                &ctx,
                out.len() as u32,
                &o,
                &placed,
                &prediction.scores,
                &prediction.members,
            );
            out.push((obs, o.indices, placed.axes));
        }
        out
    }
}

/// Runs an agent on `session` until the source ends, `max_frames` is reached or `stop` is set.
pub fn run_agent(
    session: &zenoh::Session,
    model: Model,
    mut source: Source,
    config: &AgentConfig,
    stop: Arc<AtomicBool>,
) -> Result<AgentStats, NodeError> {
    let obs_key = keys::observations(&config.robot_id)?;
    let status_key = keys::status(&config.robot_id)?;
    let alive_key = keys::alive(&config.robot_id)?;
    let mut processor = FrameProcessor::new(model, config)?;
    processor.session = new_session_id();
    tracing::info!(robot = %config.robot_id, session = processor.session, "agent run started");
    let publisher = session
        .declare_publisher(obs_key)
        .encoding(Encoding::APPLICATION_JSON)
        .cache(presets::cache(config.cache_samples))
        .sample_miss_detection(presets::miss_detection())
        .publisher_detection()
        .wait()
        .map_err(zerr)?;
    let status_pub = session
        .declare_publisher(status_key)
        .encoding(Encoding::APPLICATION_JSON)
        .wait()
        .map_err(zerr)?;
    let token = session
        .liveliness()
        .declare_token(alive_key)
        .wait()
        .map_err(zerr)?;
    let mut recorder = match &config.record {
        Some(path) => Some(
            crate::record::Recorder::create(path, &config.robot_id)
                .map_err(|e| NodeError::Record(e.to_string()))?,
        ),
        None => None,
    };
    let mut stats = AgentStats::default();
    let mut follower = config
        .look
        .clone()
        .map(|l| crate::look::Follower::new(&config.robot_id, l));
    let _looks = match &follower {
        Some(f) => {
            if let Source::Ros2 { node } = &mut source {
                node.advertise_goals(&f.cfg.goal_topic)?;
            }
            let receive = f.receiver();
            Some(
                // With history: the server's latest list at once (its publisher caches
                // it), and again from a server that starts after this robot.
                session
                    .declare_subscriber(keys::SERVER_LOOK_REQUESTS)
                    .history(presets::history())
                    .callback(move |sample| receive(&sample.payload().to_bytes()))
                    .wait()
                    .map_err(zerr)?,
            )
        }
        None => None,
    };
    let mut cache_watch = CacheWatch::new(config.cache_samples);
    let mut renderer = Renderer::default();
    let started = Instant::now();
    let mut last_status = Instant::now();
    let mut frames_at_status = 0u64;
    let mut last_pose: Option<Pose> = None;
    let mut k = 0u64;
    let period = Duration::from_secs_f64(1.0 / config.rate_hz.max(1e-3));
    let lockstep = config.lockstep.as_ref();
    if let (Some((clock, r)), Some(f)) = (lockstep, follower.as_ref()) {
        clock.watch(*r, f.received_counter());
    }
    let _leave = lockstep.map(|(clock, r)| Leave(clock, *r));
    let base_ns = lockstep.map_or_else(now_ns, |(clock, _)| clock.epoch_ns());
    let paced = !config.unpaced && !source.self_paced() && lockstep.is_none();
    // In lockstep, a status report every this many frames (the status period in source time).
    let status_every = (config.status_period.as_secs_f64() * config.rate_hz)
        .round()
        .max(1.0) as u64;
    while !stop.load(Ordering::Relaxed) && config.max_frames.is_none_or(|m| k < m) {
        if let Some((clock, _)) = lockstep {
            // Frame k when granted (the conductor sees to it that the look requests sent
            // before it have reached this robot).
            if !clock.begin(k) {
                break;
            }
        } else {
            maybe_status(
                config,
                &mut stats,
                &processor,
                &status_pub,
                (&mut last_status, &mut frames_at_status),
                &last_pose,
            );
        }
        if paced {
            // Frame k is due at k periods after the start; sleep until then.
            let due = period.mul_f64(k as f64);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let next = source.frame(&mut renderer, k, config.rate_hz);
        stats.errors.extend(source.refused());
        if let Some(m) = follower.as_ref().map(|f| f.malformed()).filter(|&m| m > 0) {
            stats.errors.insert("look_requests_malformed".into(), m);
        }
        let frame = match next {
            Next::Frame(f) => f,
            Next::Bad(kind) => {
                stats.error(kind);
                if let Some((clock, r)) = lockstep
                    && clock.publish_turn(*r, k)
                {
                    clock.done(*r, k, stats.observations_published, None);
                }
                k += 1;
                continue;
            }
            // The status goes out at the top of the loop, also while a live source is quiet.
            Next::Wait => continue,
            Next::End => break,
        };
        if let Some(rc) = frame.robot_from_camera {
            processor.set_robot_from_camera(rc);
        }
        let t0 = Instant::now();
        let mut in_turn = false;
        if frame.pose.iter().any(|v| !v.is_finite()) {
            stats.error("bad_pose");
        } else if frame.cloud.is_empty() {
            stats.error("bad_frame");
        } else {
            let stamp = frame
                .stamp_ns
                .unwrap_or(base_ns + (frame.time_s * 1e9) as u64);
            if let Some(r) = recorder.as_mut() {
                let pose = crate::record::PoseRecord {
                    frame_seq: k,
                    stamp_ns: stamp,
                    x: frame.pose[0],
                    y: frame.pose[1],
                    yaw: frame.pose[2],
                };
                let mount = frame
                    .robot_from_camera
                    .unwrap_or_else(|| processor.robot_from_camera());
                if r.frame(&frame.cloud, &pose, &mount).is_err() {
                    stats.error("record");
                }
            }
            let objects =
                processor.process_placed(&frame.cloud, &config.robot_id, k, stamp, frame.pose);
            if let Some((clock, r)) = lockstep {
                // The frames were processed in parallel; they go out in the robots' order.
                clock.publish_turn(*r, k);
                in_turn = true;
            }
            if let Source::Ros2 { node } = &mut source {
                let msg = cartomatic_ros::detections::detection_array(
                    stamp,
                    "map",
                    objects.iter().map(|(o, _, a)| (o, a)),
                );
                if node.publish(&msg).is_err() {
                    stats.error("publish");
                }
            }
            for (obs, _, _) in objects {
                if let Some(r) = recorder.as_mut()
                    && r.observation(&obs).is_err()
                {
                    stats.error("record");
                }
                match serde_json::to_vec(&obs) {
                    Ok(bytes) => {
                        // Whether a subscriber (the server) took this observation: matched both
                        // just before and just after the put. An observation put as a server
                        // appears may have reached it live or through the cache; in doubt it is
                        // counted unmatched, so that the loss reported is never less than the
                        // loss (the server's audit then never asks again for what is gone).
                        let before = matching(&publisher);
                        let put = publisher.put(bytes).wait();
                        let matched = before && matching(&publisher);
                        match put {
                            Ok(()) => {
                                stats.observations_published += 1;
                                cache_watch.published(matched);
                            }
                            Err(_) => stats.error("publish"),
                        }
                    }
                    Err(_) => stats.error("encode"),
                }
            }
            stats.background_rejected = processor.background_rejected;
            cache_watch.warn(&config.robot_id);
            stats.observations_evicted = cache_watch.evicted();
            // The status reports the pose the frame's objects were placed with.
            let pose = match &processor.relocaliser {
                Some(r) => {
                    stats.frames_relocalised = r.frames_fixed;
                    stats.pose_correction = Some(r.correction());
                    r.apply(frame.pose)
                }
                None => frame.pose,
            };
            last_pose = Some(Pose {
                position: [pose[0], pose[1], 0.0],
                orientation: cartomatic_perception::placement::yaw_quaternion(pose[2]),
            });
            if let Some(f) = follower.as_mut()
                && let Some((object, viewpoint)) =
                    f.next_goal(frame.time_s, [frame.pose[0], frame.pose[1]])
            {
                match source.go_to(k + 1, config.rate_hz, frame.time_s, &viewpoint, &f.cfg) {
                    Ok(Some(until)) => {
                        f.busy_until(until);
                        stats.look_goals = f.goals;
                        tracing::debug!(robot = %config.robot_id, %object, x = viewpoint.x, y = viewpoint.y, "going to look");
                    }
                    Ok(None) => {}
                    Err(e) => {
                        tracing::warn!("look goal: {e}");
                        stats.error("look_goal");
                    }
                }
            }
        }
        stats.frames_processed += 1;
        stats.record(t0.elapsed().as_secs_f64() * 1e3);
        if let Some((clock, r)) = lockstep {
            if !in_turn {
                // A frame not processed still takes its turn.
                clock.publish_turn(*r, k);
            }
            let status = k.is_multiple_of(status_every).then(|| {
                let mut st = status_of(
                    config,
                    &stats,
                    &processor,
                    last_pose.clone(),
                    config.rate_hz,
                );
                st.stamp_ns = base_ns + (frame.time_s * 1e9) as u64;
                put_status(&status_pub, &st, &mut stats);
                st.stamp_ns
            });
            clock.done(*r, k, stats.observations_published, status);
        }
        k += 1;
        if paced {
            // Frames that came due while this one was processed are dropped, not queued.
            // Not past the last frame asked for: those were never due.
            let next = ((started.elapsed().as_secs_f64() * config.rate_hz).ceil() as u64)
                .min(config.max_frames.unwrap_or(u64::MAX));
            if next > k {
                stats.frames_dropped += next - k;
                k = next;
            }
        }
    }
    // A last status, then the token goes: subscribers see the robot leave.
    let rate = stats.frames_processed as f64 / started.elapsed().as_secs_f64().max(1e-9);
    let mut last = status_of(config, &stats, &processor, last_pose, rate);
    if lockstep.is_some() {
        // On the simulated clock, as the others (the wall clock may be behind it).
        last.stamp_ns = base_ns + (k as f64 / config.rate_hz * 1e9) as u64;
    }
    put_status(&status_pub, &last, &mut stats);
    let _ = token.undeclare().wait();
    if let Some(r) = recorder {
        r.finish().map_err(|e| NodeError::Record(e.to_string()))?;
    }
    Ok(stats)
}

/// Publishes a status when one is due (every `status_period`); `at_last` is when the last one
/// went and how many frames had been processed then.
/// Whether a subscriber matches the observation publisher now (true when Zenoh cannot say: the
/// session is closing, and the put fails and is counted as an error anyway).
fn matching(publisher: &zenoh_ext::AdvancedPublisher<'_>) -> bool {
    publisher
        .matching_status()
        .wait()
        .map_or(true, |m| m.matching())
}

/// Tells the lockstep clock, however the loop ends, that this robot publishes no more.
struct Leave<'a>(&'a std::sync::Arc<crate::lockstep::Lockstep>, usize);

impl Drop for Leave<'_> {
    fn drop(&mut self) {
        self.0.leave(self.1);
    }
}

/// Puts a status report; a failed put is counted (`publish`).
fn put_status(
    status_pub: &zenoh::pubsub::Publisher<'_>,
    status: &RobotStatus,
    stats: &mut AgentStats,
) {
    if let Ok(bytes) = serde_json::to_vec(status)
        && status_pub.put(bytes).wait().is_err()
    {
        stats.error("publish");
    }
}

fn maybe_status(
    config: &AgentConfig,
    stats: &mut AgentStats,
    processor: &FrameProcessor,
    status_pub: &zenoh::pubsub::Publisher<'_>,
    at_last: (&mut Instant, &mut u64),
    last_pose: &Option<Pose>,
) {
    let (last_status, frames_at_status) = at_last;
    if last_status.elapsed() < config.status_period {
        return;
    }
    let dt = last_status.elapsed().as_secs_f64();
    let n = stats.frames_processed - *frames_at_status;
    let status = status_of(config, stats, processor, last_pose.clone(), n as f64 / dt);
    put_status(status_pub, &status, stats);
    *frames_at_status = stats.frames_processed;
    *last_status = Instant::now();
}

fn status_of(
    config: &AgentConfig,
    stats: &AgentStats,
    processor: &FrameProcessor,
    pose: Option<Pose>,
    rate: f64,
) -> RobotStatus {
    RobotStatus {
        robot_id: config.robot_id.clone(),
        stamp_ns: now_ns(),
        pose,
        frames_processed: stats.frames_processed,
        frames_dropped: stats.frames_dropped,
        observations_published: stats.observations_published,
        observations_evicted: stats.observations_evicted,
        frame_rate_hz: rate,
        processing_ms_p50: stats.quantile_ms(0.5),
        processing_ms_p99: stats.quantile_ms(0.99),
        errors: stats.errors.clone(),
        model_id: processor.model.model_id.clone(),
        version: env!("CARGO_PKG_VERSION").to_string(),
    }
}

#[cfg(test)]
mod cache_watch_tests {
    use super::CacheWatch;

    #[test]
    fn an_outage_longer_than_the_cache_is_counted() {
        let mut w = CacheWatch::new(10);
        for _ in 0..5 {
            w.published(true);
        }
        assert_eq!(w.evicted(), 0);
        for _ in 0..25 {
            w.published(false);
        }
        assert_eq!(w.evicted(), 15, "25 unseen, the last 10 in the cache");
        w.published(true);
        assert_eq!(w.evicted(), 15, "the subscriber fetched the last 10");
        for _ in 0..8 {
            w.published(false);
        }
        w.published(true);
        assert_eq!(w.evicted(), 15, "a short outage: all in the cache");
    }
}
