//! Foxglove well-known messages built from the world: the object map as a `SceneUpdate`, robot
//! poses as `FrameTransform`s, log lines as `Log`.

use super::*;
use cartomatic_fusion::classes::ClassList;

/// Foxglove `time` / `duration` of a ns count.
pub(super) fn foxglove_time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A finite number (non-finite values would serialise as `null`).
pub(super) fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

pub(super) fn xyz(v: [f64; 3]) -> Value {
    json!({"x": finite(v[0]), "y": finite(v[1]), "z": finite(v[2])})
}

pub(super) fn quaternion_xyzw(q: [f64; 4]) -> Value {
    json!({"x": finite(q[0]), "y": finite(q[1]), "z": finite(q[2]), "w": finite(q[3])})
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
/// ([`object_label`]) above it and its status, confidence, observations and robots as
/// metadata; and a deletion for each of `deleted_ids`.
pub fn scene_update(
    objects: &[FusedObject],
    deleted_ids: &[String],
    stamp_ns: u64,
    classes: &ClassList,
) -> Value {
    serde_json::to_value(scene(objects.iter(), deleted_ids, stamp_ns, classes)).unwrap_or_default()
}

/// [`scene_update`] serialised: what the core thread logs once a second for every object
/// changed, written straight from typed records (building `serde_json::Value` trees for a
/// thousand objects was 4 % of the server under load).
pub fn scene_update_json<'a>(
    objects: impl IntoIterator<Item = &'a FusedObject>,
    deleted_ids: &'a [String],
    stamp_ns: u64,
    classes: &ClassList,
) -> Vec<u8> {
    serde_json::to_vec(&scene(objects, deleted_ids, stamp_ns, classes)).unwrap_or_default()
}

/// The records of a `foxglove.SceneUpdate`, as [`Channel::Scene`]'s schema spells them.
pub(super) mod scene_json {
    use serde::Serialize;

    #[derive(Serialize)]
    pub struct Time {
        pub sec: u64,
        pub nsec: u64,
    }

    impl Time {
        pub fn of(ns: u64) -> Self {
            Self {
                sec: ns / 1_000_000_000,
                nsec: ns % 1_000_000_000,
            }
        }
    }

    #[derive(Serialize)]
    pub struct Xyz {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    #[derive(Serialize)]
    pub struct Quat {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }

    #[derive(Serialize)]
    pub struct Rgba {
        pub r: f64,
        pub g: f64,
        pub b: f64,
        pub a: f64,
    }

    #[derive(Serialize)]
    pub struct PoseJ {
        pub position: Xyz,
        pub orientation: Quat,
    }

    #[derive(Serialize)]
    pub struct KeyValue<'a> {
        pub key: &'static str,
        pub value: std::borrow::Cow<'a, str>,
    }

    #[derive(Serialize)]
    pub struct Cube {
        pub pose: PoseJ,
        pub size: Xyz,
        pub color: Rgba,
    }

    #[derive(Serialize)]
    pub struct Text {
        pub pose: PoseJ,
        pub billboard: bool,
        pub font_size: f64,
        pub scale_invariant: bool,
        pub color: Rgba,
        pub text: String,
    }

    /// The primitive lists this map does not use (always empty).
    pub const NONE: [u8; 0] = [];

    #[derive(Serialize)]
    pub struct Entity<'a> {
        pub timestamp: Time,
        pub frame_id: &'static str,
        pub id: &'a str,
        pub lifetime: Time,
        pub frame_locked: bool,
        pub metadata: [KeyValue<'a>; 5],
        pub arrows: [u8; 0],
        pub cubes: [Cube; 1],
        pub spheres: [u8; 0],
        pub cylinders: [u8; 0],
        pub lines: [u8; 0],
        pub triangles: [u8; 0],
        pub texts: [Text; 1],
        pub models: [u8; 0],
    }

    #[derive(Serialize)]
    pub struct Deletion<'a> {
        pub timestamp: Time,
        #[serde(rename = "type")]
        pub kind: u8,
        pub id: &'a str,
    }

    #[derive(Serialize)]
    pub struct SceneUpdate<'a> {
        pub deletions: Vec<Deletion<'a>>,
        pub entities: Vec<Entity<'a>>,
    }
}

pub(super) fn scene<'a>(
    objects: impl IntoIterator<Item = &'a FusedObject>,
    deleted_ids: &'a [String],
    stamp_ns: u64,
    classes: &ClassList,
) -> scene_json::SceneUpdate<'a> {
    use scene_json::*;
    let xyz = |v: [f64; 3]| Xyz {
        x: finite(v[0]),
        y: finite(v[1]),
        z: finite(v[2]),
    };
    let identity = || Quat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
    let rgba = |c: [f64; 4]| Rgba {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    };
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
            let label_at = [
                o.position[0],
                o.position[1],
                finite(o.position[2]) + size[2] / 2.0 + 0.1,
            ];
            Entity {
                timestamp: Time::of(stamp_ns),
                frame_id: "map",
                id: &o.id,
                lifetime: Time::of(0),
                frame_locked: false,
                metadata: [
                    KeyValue {
                        key: "class",
                        value: o.class.as_deref().unwrap_or("").into(),
                    },
                    KeyValue {
                        key: "status",
                        value: o.status.as_str().into(),
                    },
                    KeyValue {
                        key: "confidence",
                        value: format!("{:.3}", finite(o.confidence)).into(),
                    },
                    KeyValue {
                        key: "observations",
                        value: o.observations.to_string().into(),
                    },
                    KeyValue {
                        key: "robots",
                        value: o.robots.join(",").into(),
                    },
                ],
                arrows: NONE,
                cubes: [Cube {
                    pose: PoseJ {
                        position: xyz(o.position),
                        orientation: identity(),
                    },
                    size: xyz(size),
                    color: rgba(colour),
                }],
                spheres: NONE,
                cylinders: NONE,
                lines: NONE,
                triangles: NONE,
                texts: [Text {
                    pose: PoseJ {
                        position: xyz(label_at),
                        orientation: identity(),
                    },
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: rgba([1.0, 1.0, 1.0, 1.0]),
                    text: object_label(o),
                }],
                models: NONE,
            }
        })
        .collect();
    let deletions = deleted_ids
        .iter()
        .map(|id| Deletion {
            timestamp: Time::of(stamp_ns),
            kind: 0,
            id,
        })
        .collect();
    SceneUpdate {
        deletions,
        entities,
    }
}

/// A `foxglove.FrameTransform` placing `<robot_id>/base_link` in `map` at `pose`.
pub fn frame_transform(robot_id: &str, pose: &Pose, stamp_ns: u64) -> Value {
    json!({
        "timestamp": foxglove_time(stamp_ns),
        "parent_frame_id": "map",
        "child_frame_id": format!("{robot_id}/base_link"),
        "translation": xyz(pose.position),
        "rotation": quaternion_xyzw(pose.orientation),
    })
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
pub fn log_message(level: u8, name: &str, message: &str, stamp_ns: u64) -> Value {
    json!({
        "timestamp": foxglove_time(stamp_ns),
        "level": if level <= 5 { level } else { 0 },
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    })
}
