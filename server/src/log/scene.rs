//! Foxglove well-known messages built from the world, with the `foxglove` crate's own types
//! and protobuf encoding: the object map as a `SceneUpdate`, robot poses as `FrameTransform`s,
//! log lines as `Log`. The MCAP log's `/scene`, `/tf` and `/log` and the live scene
//! ([`crate::foxglove`]) both use them.

use cartomatic_fusion::classes::ClassList;
use cartomatic_proto::{FusedObject, ObjectStatus, Pose};
use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, KeyValuePair, Log, Quaternion, SceneEntity,
    SceneEntityDeletion, SceneUpdate, TextPrimitive, Timestamp, Vector3,
};

/// Foxglove timestamp of a ns count since the Unix epoch (seconds saturate in 2106).
pub fn stamp(ns: u64) -> Option<Timestamp> {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Some(Timestamp::new(sec, (ns % 1_000_000_000) as u32))
}

/// A finite number (Foxglove draws nothing sensible at NaN or infinity).
pub(super) fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

/// A Foxglove vector, non-finite components as 0.
pub fn vector3(v: [f64; 3]) -> Option<Vector3> {
    Some(Vector3 {
        x: finite(v[0]),
        y: finite(v[1]),
        z: finite(v[2]),
    })
}

/// A Foxglove quaternion of `[x, y, z, w]`.
pub fn quaternion(q: [f64; 4]) -> Option<Quaternion> {
    Some(Quaternion {
        x: finite(q[0]),
        y: finite(q[1]),
        z: finite(q[2]),
        w: finite(q[3]),
    })
}

/// A Foxglove colour of `[r, g, b, a]` (0..1).
pub fn color(c: [f64; 4]) -> Option<Color> {
    Some(Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    })
}

fn pose_at(p: [f64; 3]) -> Option<foxglove::messages::Pose> {
    Some(foxglove::messages::Pose {
        position: vector3(p),
        orientation: quaternion([0.0, 0.0, 0.0, 1.0]),
    })
}

/// Smallest drawn cube side (m), so that a point-like object stays visible.
pub const MIN_CUBE_SIDE: f64 = 0.05;

/// Colour of an unresolved object (or of a class outside the class list).
pub const UNRESOLVED_COLOUR: [f64; 4] = [0.5, 0.5, 0.5, 0.5];

/// Display colour (rgba, 0..1) of a class of `classes`: its colour in the one palette
/// ([`cartomatic_proto::classes::colour`]) with alpha 0.9; [`UNRESOLVED_COLOUR`] (grey, alpha
/// 0.5) for `None` or a class outside the list.
pub fn class_colour(class: Option<&str>, classes: &ClassList) -> [f64; 4] {
    class
        .and_then(|c| classes.index(c))
        .map_or(UNRESOLVED_COLOUR, |k| {
            let [r, g, b] = classes.colour(k);
            [r, g, b, 0.9]
        })
}

/// The label drawn over an object: `"red_ball 0.97"`, or `"? 0.41"` while unresolved.
pub fn object_label(object: &FusedObject) -> String {
    let confidence = finite(object.confidence);
    match &object.class {
        Some(class) => format!("{class} {confidence:.2}"),
        None => format!("? {confidence:.2}"),
    }
}

/// A `foxglove.SceneUpdate` of the object map (frame `map`): one entity per object, with the
/// object's id, holding a cube at its position sized by its `size` (at least
/// [`MIN_CUBE_SIDE`] a side; axis-aligned, since a fused object has no orientation) in its
/// class colour (alpha 0.9 when resolved, 0.5 otherwise), a camera-facing label
/// ([`object_label`]) above it and its class, status, confidence, observations and robots as
/// metadata; and a deletion for each of `deleted_ids`.
pub fn scene_update<'a>(
    objects: impl IntoIterator<Item = &'a FusedObject>,
    deleted_ids: &[String],
    stamp_ns: u64,
    classes: &ClassList,
) -> SceneUpdate {
    let entities = objects
        .into_iter()
        .map(|o| {
            let size = o.size.map(|s| finite(s).max(MIN_CUBE_SIDE));
            let mut colour = class_colour(o.class.as_deref(), classes);
            colour[3] = if o.status == ObjectStatus::Resolved {
                0.9
            } else {
                0.5
            };
            let p = o.position;
            let meta = |key: &str, value: String| KeyValuePair {
                key: key.into(),
                value,
            };
            SceneEntity {
                timestamp: stamp(stamp_ns),
                frame_id: "map".into(),
                id: o.id.clone(),
                metadata: vec![
                    meta("class", o.class.clone().unwrap_or_default()),
                    meta("status", o.status.as_str().into()),
                    meta("confidence", format!("{:.3}", finite(o.confidence))),
                    meta("observations", o.observations.to_string()),
                    meta("robots", o.robots.join(",")),
                ],
                cubes: vec![CubePrimitive {
                    pose: pose_at(p),
                    size: vector3(size),
                    color: color(colour),
                }],
                texts: vec![TextPrimitive {
                    pose: pose_at([p[0], p[1], finite(p[2]) + size[2] / 2.0 + 0.1]),
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: color([1.0, 1.0, 1.0, 1.0]),
                    text: object_label(o),
                }],
                ..SceneEntity::default()
            }
        })
        .collect();
    let deletions = deleted_ids
        .iter()
        .map(|id| SceneEntityDeletion {
            timestamp: stamp(stamp_ns),
            r#type: 0, // MATCHING_ID
            id: id.clone(),
        })
        .collect();
    SceneUpdate {
        deletions,
        entities,
    }
}

/// A `foxglove.FrameTransform` placing `<robot_id>/base_link` in `map` at `pose`.
pub fn frame_transform(robot_id: &str, pose: &Pose, stamp_ns: u64) -> FrameTransform {
    FrameTransform {
        timestamp: stamp(stamp_ns),
        parent_frame_id: "map".into(),
        child_frame_id: format!("{robot_id}/base_link"),
        translation: vector3(pose.position),
        rotation: quaternion(pose.orientation),
    }
}

/// Foxglove log level of a `tracing` level (1 debug, 2 info, 3 warning, 4 error).
pub fn log_level(level: tracing::Level) -> u8 {
    match level {
        tracing::Level::TRACE | tracing::Level::DEBUG => 1,
        tracing::Level::INFO => 2,
        tracing::Level::WARN => 3,
        tracing::Level::ERROR => 4,
    }
}

/// A `foxglove.Log` message. `level` is Foxglove's: 1 debug, 2 info, 3 warning, 4 error,
/// 5 fatal (anything else becomes 0, unknown); `name` is the emitter (e.g. `server`).
pub fn log_message(level: u8, name: &str, message: &str, stamp_ns: u64) -> Log {
    Log {
        timestamp: stamp(stamp_ns),
        level: if level <= 5 { i32::from(level) } else { 0 },
        message: message.into(),
        name: name.into(),
        file: String::new(),
        line: 0,
    }
}
