//! Cartomatic's observations as `vision_msgs/msg/Detection3DArray`, what ROS 2 nodes, RViz2
//! and Foxglove read for 3-D detections.
//!
//! One `Detection3D` per observation: `bbox` centred on the object's centroid in `map`, its
//! orientation the principal axes (largest spread along the box's x), its size the PCA extents;
//! `results` the candidate classes with their scores, best first, each with the centroid and
//! its covariance (position block; the rotation block is unknown, left 0); `id` the
//! observation's identity `robot-session-frame-index`.

use crate::msg::{
    BoundingBox3D, Detection3D, Detection3DArray, Header, ObjectHypothesis,
    ObjectHypothesisWithPose, Point, Pose, PoseWithCovariance, Quaternion, Time, Vector3,
};
use cartomatic_proto::Observation;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3 as V3};

/// The rotation whose columns are `axes` (made right-handed and orthonormal).
pub fn axes_orientation(axes: &[[f64; 3]; 3]) -> Quaternion {
    let a = V3::from(axes[0]);
    let b = V3::from(axes[1]);
    let q = (|| {
        let x = a.try_normalize(1e-12)?;
        let y = (b - x * x.dot(&b)).try_normalize(1e-12)?;
        let z = x.cross(&y);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Some(UnitQuaternion::from_rotation_matrix(&r))
    })()
    .unwrap_or_else(UnitQuaternion::identity);
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

/// A position covariance as a pose's 6×6 one: the position block; rotation unknown (0).
pub fn pose_covariance(position: &[[f64; 3]; 3]) -> crate::msg::Fixed<36> {
    let mut covariance = [0.0; 36];
    for (i, row) in position.iter().enumerate() {
        covariance[6 * i..6 * i + 3].copy_from_slice(row);
    }
    crate::msg::Fixed(covariance)
}

/// One observation, with its principal axes in `map`.
pub fn detection<'a>(
    obs: &'a Observation,
    axes: &[[f64; 3]; 3],
    frame_id: &'a str,
) -> Detection3D<'a> {
    let center = Pose {
        position: Point {
            x: obs.position[0],
            y: obs.position[1],
            z: obs.position[2],
        },
        orientation: axes_orientation(axes),
    };
    let pose = PoseWithCovariance {
        pose: center,
        covariance: pose_covariance(&obs.position_covariance),
    };
    Detection3D {
        header: Header {
            stamp: Time::from_ns(obs.stamp_ns),
            frame_id: frame_id.into(),
        },
        results: obs
            .candidates
            .iter()
            .map(|c| ObjectHypothesisWithPose {
                hypothesis: ObjectHypothesis {
                    class_id: c.class.as_str().into(),
                    score: c.score,
                },
                pose,
            })
            .collect(),
        bbox: BoundingBox3D {
            center,
            size: Vector3 {
                x: obs.size[0],
                y: obs.size[1],
                z: obs.size[2],
            },
        },
        id: format!(
            "{}-{:08x}-{}-{}",
            obs.robot_id, obs.session, obs.frame_seq, obs.object_index
        )
        .into(),
    }
}

/// A frame's detections at `stamp_ns` in `frame_id` (`map`): each observation with its
/// principal axes.
pub fn detection_array<'a>(
    stamp_ns: u64,
    frame_id: &'a str,
    objects: impl IntoIterator<Item = (&'a Observation, &'a [[f64; 3]; 3])>,
) -> Detection3DArray<'a> {
    Detection3DArray {
        header: Header {
            stamp: Time::from_ns(stamp_ns),
            frame_id: frame_id.into(),
        },
        detections: objects
            .into_iter()
            .map(|(o, axes)| detection(o, axes, frame_id))
            .collect(),
    }
}
