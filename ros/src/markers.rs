//! The fused map as ROS 2 messages: `visualization_msgs/msg/MarkerArray` (a box and a text
//! label per object, coloured by class, what RViz2 and Foxglove draw) and
//! `vision_msgs/msg/Detection3DArray` (for ROS 2 nodes).
//!
//! Each object has two markers, namespaces `objects` (a `CUBE` of the object's size at its
//! position) and `labels` (a `TEXT_VIEW_FACING` with its class and confidence, above the box),
//! with one id, the low 31 bits of XXH3 of the object's id: stable across publications and
//! server restarts, so that an update replaces the marker and a `DELETE` removes it. An object
//! with no class yet is grey. The box is axis-aligned in `map` (the fused map keeps extents,
//! not axes).

use crate::msg::{
    BoundingBox3D, ColorRgba, Detection3D, Detection3DArray, Header, Marker, MarkerArray,
    ObjectHypothesis, ObjectHypothesisWithPose, Point, Pose, PoseWithCovariance, Time, Vector3,
    marker,
};
use cartomatic_proto::FusedObject;

/// Grey, for an object with no class yet.
pub const UNRESOLVED: [f64; 3] = [0.6, 0.6, 0.6];

/// The marker id of the object `id`.
pub fn marker_id(id: &str) -> i32 {
    (xxhash_rust::xxh3::xxh3_64(id.as_bytes()) & 0x7fff_ffff) as i32
}

fn pose(o: &FusedObject) -> Pose {
    Pose {
        position: Point {
            x: o.position[0],
            y: o.position[1],
            z: o.position[2],
        },
        ..Default::default()
    }
}

fn size(o: &FusedObject) -> Vector3 {
    // A marker of size 0 is not drawn: at least 1 cm.
    let s = |v: f64| if v.is_finite() { v.max(0.01) } else { 0.01 };
    Vector3 {
        x: s(o.size[0]),
        y: s(o.size[1]),
        z: s(o.size[2]),
    }
}

/// The markers of `objects` (added or updated) and of `removed` (deleted), at `stamp_ns` in
/// `frame_id`; `colour` gives a class's RGB (0–1).
pub fn marker_array<'a>(
    objects: &'a [FusedObject],
    removed: &'a [String],
    colour: impl Fn(&str) -> [f64; 3],
    stamp_ns: u64,
    frame_id: &'a str,
) -> MarkerArray<'a> {
    let header = || Header {
        stamp: Time::from_ns(stamp_ns),
        frame_id: frame_id.into(),
    };
    let mut markers = Vec::with_capacity(2 * (objects.len() + removed.len()));
    for o in objects {
        let rgb = o.class.as_deref().map_or(UNRESOLVED, &colour);
        let color = |a: f32| ColorRgba {
            r: rgb[0] as f32,
            g: rgb[1] as f32,
            b: rgb[2] as f32,
            a,
        };
        let id = marker_id(&o.id);
        let scale = size(o);
        markers.push(Marker {
            header: header(),
            ns: "objects".into(),
            id,
            kind: marker::CUBE,
            action: marker::ADD,
            pose: pose(o),
            scale,
            color: color(0.6),
            ..Default::default()
        });
        let mut label = pose(o);
        label.position.z += scale.z / 2.0 + 0.15;
        markers.push(Marker {
            header: header(),
            ns: "labels".into(),
            id,
            kind: marker::TEXT_VIEW_FACING,
            action: marker::ADD,
            pose: label,
            scale: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.15,
            },
            color: color(1.0),
            text: format!(
                "{} {:.0} %",
                o.class.as_deref().unwrap_or("?"),
                100.0 * o.confidence
            )
            .into(),
            ..Default::default()
        });
    }
    for gone in removed {
        for ns in ["objects", "labels"] {
            markers.push(Marker {
                header: header(),
                ns: ns.into(),
                id: marker_id(gone),
                action: marker::DELETE,
                ..Default::default()
            });
        }
    }
    MarkerArray { markers }
}

/// The fused map as detections: one per object, its class probabilities as hypotheses.
pub fn map_detections<'a>(
    objects: &'a [FusedObject],
    stamp_ns: u64,
    frame_id: &'a str,
) -> Detection3DArray<'a> {
    let header = || Header {
        stamp: Time::from_ns(stamp_ns),
        frame_id: frame_id.into(),
    };
    Detection3DArray {
        header: header(),
        detections: objects
            .iter()
            .map(|o| {
                let with_cov = PoseWithCovariance {
                    pose: pose(o),
                    covariance: crate::detections::pose_covariance(&o.position_covariance),
                };
                Detection3D {
                    header: header(),
                    results: o
                        .candidates
                        .iter()
                        .map(|c| ObjectHypothesisWithPose {
                            hypothesis: ObjectHypothesis {
                                class_id: c.class.as_str().into(),
                                score: c.probability,
                            },
                            pose: with_cov,
                        })
                        .collect(),
                    bbox: BoundingBox3D {
                        center: pose(o),
                        size: size(o),
                    },
                    id: o.id.as_str().into(),
                }
            })
            .collect(),
    }
}
