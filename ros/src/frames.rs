//! Frames out of a robot's ROS 2 topics: the camera's data and the robot's pose at the frame's
//! stamp, put together whatever order the messages come in. The same assembler serves the live
//! source (rmw_zenoh) and ROS 2 bags.
//!
//! - **Camera**: a `PointCloud2` topic, or registered depth + colour + `CameraInfo` topics
//!   (synchronised by exact stamp, as `message_filters::TimeSynchronizer` does; the newest of
//!   each is kept).
//! - **Pose**, either from TF (`/tf`, `/tf_static`): `map → base_link` at the frame's stamp gives
//!   the robot's pose, `base_link → header.frame_id` the camera's mounting (so no extrinsic is
//!   configured); or from a pose topic (`PoseWithCovarianceStamped` as AMCL publishes,
//!   `Odometry`), interpolated at the stamp, with a static extrinsic.
//! - A frame waits for the pose to cover its stamp (TF comes after the image it goes with):
//!   at most [`FrameConfig::max_pending`] frames wait; one pushed out, or left at the end, with
//!   no pose is counted `no_pose`. A frame older than the last one given out is counted
//!   `stamp_out_of_order` (the pipeline's frames go forward in time).
//!
//! Every refusal is counted by kind ([`Assembler::counts`]); nothing here panics on input.

use crate::cloud::Cloud;
use crate::msg::{CameraInfo, Image, Odometry, PointCloud2, PoseWithCovarianceStamped, TfMessage};
use crate::tf::{TfBuffer, TfError};
use crate::{cdr, cloud, depth};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::collections::{BTreeMap, VecDeque};

/// Where the pose comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum PoseConfig {
    /// TF: `map_frame → base_frame → camera frame`.
    Tf,
    /// A `geometry_msgs/msg/PoseWithCovarianceStamped` topic (the pose of `base_frame` in map).
    PoseTopic {
        /// The topic.
        topic: String,
        /// `base_link ← camera optical frame`.
        robot_from_camera: Isometry3<f64>,
    },
    /// A `nav_msgs/msg/Odometry` topic whose pose is in the map frame (a localiser's output).
    OdometryTopic {
        /// The topic.
        topic: String,
        /// `base_link ← camera optical frame`.
        robot_from_camera: Isometry3<f64>,
    },
}

/// The camera's topics.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraConfig {
    /// One `PointCloud2` topic.
    Cloud(String),
    /// Registered depth, colour and the depth camera's `CameraInfo`.
    Images {
        /// `sensor_msgs/msg/Image`, `16UC1` or `32FC1`.
        depth: String,
        /// `sensor_msgs/msg/Image`, `rgb8`/`bgr8`...
        colour: String,
        /// `sensor_msgs/msg/CameraInfo` of the depth image.
        info: String,
    },
}

/// The assembler's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameConfig {
    /// Camera topics (fully qualified).
    pub camera: CameraConfig,
    /// Pose source.
    pub pose: PoseConfig,
    /// The map frame (REP-105 `map`).
    pub map_frame: String,
    /// The robot's frame (REP-105 `base_link`).
    pub base_frame: String,
    /// The TF topics.
    pub tf_topic: String,
    /// The static TF topic.
    pub tf_static_topic: String,
    /// Frames waiting for their pose at most.
    pub max_pending: usize,
    /// TF kept (s).
    pub tf_cache_s: f64,
}

impl FrameConfig {
    /// A `PointCloud2` topic with the pose from TF, REP-105 frame names.
    pub fn cloud_with_tf(topic: &str) -> Self {
        Self {
            camera: CameraConfig::Cloud(topic.to_owned()),
            pose: PoseConfig::Tf,
            map_frame: "map".into(),
            base_frame: "base_link".into(),
            tf_topic: "/tf".into(),
            tf_static_topic: "/tf_static".into(),
            max_pending: 4,
            tf_cache_s: 10.0,
        }
    }

    /// The same configuration with every topic name passed through `f` (to resolve relative
    /// names in a node's namespace).
    pub fn map_topics<E>(mut self, f: impl Fn(&str) -> Result<String, E>) -> Result<Self, E> {
        match &mut self.camera {
            CameraConfig::Cloud(t) => *t = f(t)?,
            CameraConfig::Images {
                depth,
                colour,
                info,
            } => {
                *depth = f(depth)?;
                *colour = f(colour)?;
                *info = f(info)?;
            }
        }
        match &mut self.pose {
            PoseConfig::Tf => {}
            PoseConfig::PoseTopic { topic, .. } | PoseConfig::OdometryTopic { topic, .. } => {
                *topic = f(topic)?;
            }
        }
        self.tf_topic = f(&self.tf_topic)?;
        self.tf_static_topic = f(&self.tf_static_topic)?;
        Ok(self)
    }

    /// The topics the assembler reads, with their types.
    pub fn topics(&self) -> Vec<(String, &'static crate::types::MsgType)> {
        use crate::types::*;
        let mut t = match &self.camera {
            CameraConfig::Cloud(c) => vec![(c.clone(), &POINT_CLOUD2)],
            CameraConfig::Images {
                depth,
                colour,
                info,
            } => vec![
                (depth.clone(), &IMAGE),
                (colour.clone(), &IMAGE),
                (info.clone(), &CAMERA_INFO),
            ],
        };
        match &self.pose {
            PoseConfig::Tf => {
                t.push((self.tf_topic.clone(), &TF_MESSAGE));
                t.push((self.tf_static_topic.clone(), &TF_MESSAGE));
            }
            PoseConfig::PoseTopic { topic, .. } => {
                t.push((topic.clone(), &POSE_WITH_COVARIANCE_STAMPED));
            }
            PoseConfig::OdometryTopic { topic, .. } => t.push((topic.clone(), &ODOMETRY)),
        }
        t
    }
}

/// A camera frame with its pose.
#[derive(Debug, Clone)]
pub struct RosFrame {
    /// The organized cloud in the camera's optical frame.
    pub cloud: Cloud,
    /// The frame's stamp (ns since the epoch).
    pub stamp_ns: u64,
    /// The robot's pose in the map: x, y (m), yaw (rad).
    pub pose: [f64; 3],
    /// `base_link ← camera frame` at the stamp.
    pub robot_from_camera: Isometry3<f64>,
}

/// A frame's pose: the robot's `x, y, yaw` in the map and `base_link ← camera`.
type Placed = ([f64; 3], Isometry3<f64>);

#[derive(Debug)]
struct Pending {
    cloud: Cloud,
    stamp_ns: u64,
    frame_id: String,
}

/// Puts frames together; see the module's documentation.
#[derive(Debug)]
pub struct Assembler {
    cfg: FrameConfig,
    tf: TfBuffer,
    /// Pose samples of a pose topic: (stamp, map ← base).
    poses: VecDeque<(u64, Isometry3<f64>)>,
    pending: VecDeque<Pending>,
    depth: Option<Vec<u8>>,
    colour: Option<Vec<u8>>,
    info: Option<Vec<u8>>,
    last_out_ns: u64,
    counts: BTreeMap<&'static str, u64>,
}

/// `x, y, yaw` of a planar robot's pose.
fn planar(m: &Isometry3<f64>) -> [f64; 3] {
    let (_, _, yaw) = m.rotation.euler_angles();
    [m.translation.x, m.translation.y, yaw]
}

fn iso(p: &crate::msg::Pose) -> Option<Isometry3<f64>> {
    let q = nalgebra::Quaternion::new(
        p.orientation.w,
        p.orientation.x,
        p.orientation.y,
        p.orientation.z,
    );
    let v = [p.position.x, p.position.y, p.position.z];
    (q.norm() > 1e-9 && v.iter().all(|x| x.is_finite()) && q.coords.iter().all(|x| x.is_finite()))
        .then(|| {
            Isometry3::from_parts(
                Translation3::new(v[0], v[1], v[2]),
                UnitQuaternion::from_quaternion(q),
            )
        })
}

impl Assembler {
    /// An assembler for `cfg`.
    pub fn new(cfg: FrameConfig) -> Self {
        Self {
            tf: TfBuffer::new(cfg.tf_cache_s),
            cfg,
            poses: VecDeque::new(),
            pending: VecDeque::new(),
            depth: None,
            colour: None,
            info: None,
            last_out_ns: 0,
            counts: BTreeMap::new(),
        }
    }

    /// What was refused, by kind.
    pub fn counts(&self) -> &BTreeMap<&'static str, u64> {
        &self.counts
    }

    /// The TF buffer.
    pub fn tf(&self) -> &TfBuffer {
        &self.tf
    }

    fn count(&mut self, kind: &'static str) {
        *self.counts.entry(kind).or_default() += 1;
    }

    /// One message of `topic` (its CDR payload); the frames it completes, oldest first.
    pub fn push(&mut self, topic: &str, payload: &[u8]) -> Vec<RosFrame> {
        let cfg = &self.cfg;
        if topic == cfg.tf_topic || topic == cfg.tf_static_topic {
            if cfg.pose != PoseConfig::Tf {
                return Vec::new();
            }
            let is_static = topic == cfg.tf_static_topic;
            match cdr::decode::<TfMessage<'_>>(payload) {
                Ok(msg) => {
                    for e in self.tf.insert_message(&msg, is_static) {
                        self.count(e.kind());
                    }
                }
                Err(e) => self.count(e.kind()),
            }
            return self.resolve(false);
        }
        match (&cfg.pose, &cfg.camera) {
            (PoseConfig::PoseTopic { topic: t, .. }, _) if t == topic => {
                match cdr::decode::<PoseWithCovarianceStamped<'_>>(payload) {
                    Ok(p) => self.pose_sample(p.header.stamp.ns(), iso(&p.pose.pose)),
                    Err(e) => self.count(e.kind()),
                }
                return self.resolve(false);
            }
            (PoseConfig::OdometryTopic { topic: t, .. }, _) if t == topic => {
                match cdr::decode::<Odometry<'_>>(payload) {
                    Ok(o) => self.pose_sample(o.header.stamp.ns(), iso(&o.pose.pose)),
                    Err(e) => self.count(e.kind()),
                }
                return self.resolve(false);
            }
            (_, CameraConfig::Cloud(t)) if t == topic => {
                match cdr::decode::<PointCloud2<'_>>(payload) {
                    Ok(msg) => match cloud::to_point_cloud(&msg) {
                        Ok(c) => {
                            let frame_id = msg.header.frame_id.to_string();
                            self.camera_frame(c, msg.header.stamp.ns(), frame_id);
                        }
                        Err(e) => self.count(e.kind()),
                    },
                    Err(e) => self.count(e.kind()),
                }
            }
            (
                _,
                CameraConfig::Images {
                    depth,
                    colour,
                    info,
                },
            ) => {
                // A payload that does not decode is counted and not kept.
                let (slot, decoded) = if topic == depth {
                    (&mut self.depth, cdr::decode::<Image<'_>>(payload).err())
                } else if topic == colour {
                    (&mut self.colour, cdr::decode::<Image<'_>>(payload).err())
                } else if topic == info {
                    (&mut self.info, cdr::decode::<CameraInfo<'_>>(payload).err())
                } else {
                    return Vec::new();
                };
                match decoded {
                    Some(e) => self.count(e.kind()),
                    None => {
                        *slot = Some(payload.to_vec());
                        self.try_images();
                    }
                }
            }
            _ => return Vec::new(),
        }
        self.resolve(false)
    }

    fn pose_sample(&mut self, stamp_ns: u64, pose: Option<Isometry3<f64>>) {
        let Some(pose) = pose else {
            self.count("pose_invalid");
            return;
        };
        if self.poses.back().is_some_and(|&(t, _)| stamp_ns <= t) {
            self.count("pose_out_of_order");
            return;
        }
        self.poses.push_back((stamp_ns, pose));
        let keep = (self.cfg.tf_cache_s * 1e9) as u64;
        while self
            .poses
            .front()
            .is_some_and(|&(t, _)| stamp_ns.saturating_sub(t) > keep)
        {
            self.poses.pop_front();
        }
    }

    /// Depth, colour and calibration of one stamp into a frame (each payload decoded when it
    /// came).
    fn try_images(&mut self) {
        let (Some(d), Some(c), Some(i)) = (&self.depth, &self.colour, &self.info) else {
            return;
        };
        let (Ok(d), Ok(c), Ok(i)) = (
            cdr::decode::<Image<'_>>(d),
            cdr::decode::<Image<'_>>(c),
            cdr::decode::<CameraInfo<'_>>(i),
        ) else {
            return;
        };
        let t = d.header.stamp;
        if c.header.stamp != t || i.header.stamp != t {
            return; // not yet the three of one stamp
        }
        let frame_id = d.header.frame_id.to_string();
        let result = depth::to_point_cloud(&d, &c, &i);
        self.depth = None;
        self.colour = None;
        self.info = None;
        match result {
            Ok(cloud) => self.camera_frame(cloud, t.ns(), frame_id),
            Err(e) => self.count(e.kind()),
        }
    }

    fn camera_frame(&mut self, cloud: Cloud, stamp_ns: u64, frame_id: String) {
        let newest = self.pending.back().map_or(self.last_out_ns, |p| p.stamp_ns);
        if stamp_ns <= newest {
            self.count("stamp_out_of_order");
            return;
        }
        self.pending.push_back(Pending {
            cloud,
            stamp_ns,
            frame_id,
        });
    }

    /// The pose of a frame at `stamp_ns` in `frame_id`: `Ok(None)` while it may still come.
    fn pose_of(&self, stamp_ns: u64, frame_id: &str) -> Result<Option<Placed>, &'static str> {
        let cfg = &self.cfg;
        match &cfg.pose {
            PoseConfig::Tf => {
                let lookup = |target: &str, source: &str| self.tf.lookup(target, source, stamp_ns);
                match (
                    lookup(&cfg.map_frame, &cfg.base_frame),
                    lookup(&cfg.base_frame, frame_id),
                ) {
                    (Ok(m), Ok(rc)) => Ok(Some((planar(&m), rc))),
                    // A link or a later sample may still come.
                    (Err(TfError::Extrapolation { .. } | TfError::MissingLink { .. }), _)
                    | (_, Err(TfError::Extrapolation { .. } | TfError::MissingLink { .. })) => {
                        Ok(None)
                    }
                    (Err(e), _) | (_, Err(e)) => Err(e.kind()),
                }
            }
            PoseConfig::PoseTopic {
                robot_from_camera, ..
            }
            | PoseConfig::OdometryTopic {
                robot_from_camera, ..
            } => {
                let at = self.poses.partition_point(|&(t, _)| t <= stamp_ns);
                if at == 0 {
                    return Ok(None);
                }
                let (t0, a) = self.poses[at - 1];
                if t0 == stamp_ns {
                    return Ok(Some((planar(&a), *robot_from_camera)));
                }
                let Some(&(t1, b)) = self.poses.get(at) else {
                    return Ok(None);
                };
                let f = (stamp_ns - t0) as f64 / (t1 - t0) as f64;
                let m = Isometry3::from_parts(
                    a.translation.vector.lerp(&b.translation.vector, f).into(),
                    a.rotation
                        .try_slerp(&b.rotation, f, 1e-9)
                        .unwrap_or(a.rotation),
                );
                Ok(Some((planar(&m), *robot_from_camera)))
            }
        }
    }

    /// Frames whose pose is known, oldest first; with `end`, the rest are counted `no_pose`.
    fn resolve(&mut self, end: bool) -> Vec<RosFrame> {
        let mut out = Vec::new();
        while let Some(p) = self.pending.front() {
            match self.pose_of(p.stamp_ns, &p.frame_id) {
                Ok(Some((pose, robot_from_camera))) => {
                    let Some(p) = self.pending.pop_front() else {
                        break;
                    };
                    self.last_out_ns = p.stamp_ns;
                    out.push(RosFrame {
                        cloud: p.cloud,
                        stamp_ns: p.stamp_ns,
                        pose,
                        robot_from_camera,
                    });
                }
                Ok(None) if !end && self.pending.len() <= self.cfg.max_pending => break,
                Ok(None) => {
                    self.pending.pop_front();
                    self.count("no_pose");
                }
                Err(kind) => {
                    self.pending.pop_front();
                    self.count(kind);
                    self.count("no_pose");
                }
            }
        }
        out
    }

    /// At the end of the input: the frames that can still be placed; the others counted.
    pub fn finish(&mut self) -> Vec<RosFrame> {
        self.resolve(true)
    }
}
