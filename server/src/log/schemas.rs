//! The Foxglove well-known JSON schemas used here (`foxglove.SceneUpdate`,
//! `foxglove.FrameTransform`, `foxglove.Log`), after the `schemas/jsonschema` files of the
//! Foxglove SDK: the same titles, fields, types, enumerations and required lists (the optional
//! `message_id`/`lineage` fields of recent versions are left out).
use serde_json::{Map, Value, json};

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn string(description: &str) -> Value {
    json!({"type": "string", "description": description})
}

fn boolean(description: &str) -> Value {
    json!({"type": "boolean", "description": description})
}

fn array(items: Value, description: &str) -> Value {
    json!({"type": "array", "items": items, "description": description})
}

/// An object type whose properties are all required.
fn object(title: &str, description: &str, properties: Vec<(&str, Value)>) -> Value {
    let required: Vec<&str> = properties.iter().map(|(k, _)| *k).collect();
    let properties: Map<String, Value> = properties
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect();
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

fn enumeration(title: &str, description: &str, values: &[(&str, u8, &str)]) -> Value {
    let one_of: Vec<Value> = values
        .iter()
        .map(|(t, v, d)| json!({"title": t, "const": v, "description": d}))
        .collect();
    json!({"title": title, "description": description, "oneOf": one_of})
}

fn time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "description": description,
    })
}

fn duration(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "duration",
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "description": description,
    })
}

fn vector3(description: &str) -> Value {
    object(
        "foxglove.Vector3",
        description,
        vec![
            ("x", number("x length")),
            ("y", number("y length")),
            ("z", number("z length")),
        ],
    )
}

fn point3(description: &str) -> Value {
    object(
        "foxglove.Point3",
        description,
        vec![
            ("x", number("x position")),
            ("y", number("y position")),
            ("z", number("z position")),
        ],
    )
}

fn quaternion(description: &str) -> Value {
    object(
        "foxglove.Quaternion",
        description,
        vec![
            ("x", number("x component")),
            ("y", number("y component")),
            ("z", number("z component")),
            ("w", number("w component")),
        ],
    )
}

fn pose(description: &str) -> Value {
    object(
        "foxglove.Pose",
        description,
        vec![
            ("position", vector3("Position in 3D space")),
            ("orientation", quaternion("Orientation in 3D space")),
        ],
    )
}

fn color(description: &str) -> Value {
    object(
        "foxglove.Color",
        description,
        vec![
            ("r", number("Red, 0 to 1")),
            ("g", number("Green, 0 to 1")),
            ("b", number("Blue, 0 to 1")),
            ("a", number("Alpha, 0 to 1")),
        ],
    )
}

fn indices() -> Value {
    array(
        json!({"type": "integer", "minimum": 0}),
        "Indices into `points` and `colors`; empty means 0, 1, ..., N-1",
    )
}

fn arrow() -> Value {
    object(
        "foxglove.ArrowPrimitive",
        "An arrow",
        vec![
            (
                "pose",
                pose("Tail position and direction (identity points along +x)"),
            ),
            ("shaft_length", number("Shaft length")),
            ("shaft_diameter", number("Shaft diameter")),
            ("head_length", number("Head length")),
            ("head_diameter", number("Head diameter")),
            ("color", color("Arrow colour")),
        ],
    )
}

fn cube() -> Value {
    object(
        "foxglove.CubePrimitive",
        "A cube or rectangular box",
        vec![
            ("pose", pose("Centre and orientation of the box")),
            ("size", vector3("Extent along each axis")),
            ("color", color("Box colour")),
        ],
    )
}

fn sphere() -> Value {
    object(
        "foxglove.SpherePrimitive",
        "A sphere or ellipsoid",
        vec![
            ("pose", pose("Centre and orientation of the sphere")),
            ("size", vector3("Diameter along each axis")),
            ("color", color("Sphere colour")),
        ],
    )
}

fn cylinder() -> Value {
    object(
        "foxglove.CylinderPrimitive",
        "A cylinder, elliptic cylinder or truncated cone",
        vec![
            (
                "pose",
                pose("Centre and orientation; the flat faces are perpendicular to z"),
            ),
            ("size", vector3("Size of the bounding box")),
            (
                "bottom_scale",
                number("0-1, bottom face diameter over the box's"),
            ),
            ("top_scale", number("0-1, top face diameter over the box's")),
            ("color", color("Cylinder colour")),
        ],
    )
}

fn line() -> Value {
    object(
        "foxglove.LinePrimitive",
        "Points joined by lines",
        vec![
            (
                "type",
                enumeration(
                    "foxglove.LineType",
                    "How the points are joined",
                    &[
                        ("LINE_STRIP", 0, "0-1, 1-2, ..., (n-1)-n"),
                        ("LINE_LOOP", 1, "0-1, 1-2, ..., (n-1)-n, n-0"),
                        ("LINE_LIST", 2, "0-1, 2-3, 4-5, ..."),
                    ],
                ),
            ),
            ("pose", pose("Origin of the points in the frame")),
            ("thickness", number("Line thickness")),
            (
                "scale_invariant",
                boolean("Thickness in screen pixels (true) or in world units (false)"),
            ),
            ("points", array(point3("A point in 3D space"), "The points")),
            (
                "color",
                color("Colour of the whole line, unless `colors` is non-empty"),
            ),
            (
                "colors",
                array(color("An RGBA colour"), "Colour of each point (or empty)"),
            ),
            ("indices", indices()),
        ],
    )
}

fn triangles() -> Value {
    object(
        "foxglove.TriangleListPrimitive",
        "A set of triangles",
        vec![
            ("pose", pose("Origin of the vertices in the frame")),
            (
                "points",
                array(
                    point3("A point in 3D space"),
                    "Vertices, three per triangle",
                ),
            ),
            (
                "color",
                color("Colour of the whole shape, unless `colors` is non-empty"),
            ),
            (
                "colors",
                array(color("An RGBA colour"), "Colour of each vertex (or empty)"),
            ),
            ("indices", indices()),
        ],
    )
}

fn text() -> Value {
    object(
        "foxglove.TextPrimitive",
        "A text label",
        vec![
            (
                "pose",
                pose("Centre of the text and its orientation (text in the xy-plane)"),
            ),
            (
                "billboard",
                boolean("Always face the camera (true) or follow `pose.orientation` (false)"),
            ),
            ("font_size", number("Height of one line of text")),
            (
                "scale_invariant",
                boolean("Font size in screen pixels (true) or in world units (false)"),
            ),
            ("color", color("Text colour")),
            ("text", string("The text")),
        ],
    )
}

fn model() -> Value {
    object(
        "foxglove.ModelPrimitive",
        "A 3D model from a URL or embedded data",
        vec![
            ("pose", pose("Origin of the model in the frame")),
            ("scale", vector3("Scale factor along each axis")),
            (
                "color",
                color("Colour of the whole model when `override_color` is set"),
            ),
            (
                "override_color",
                boolean("Use `color` instead of the model's materials"),
            ),
            ("url", string("URL of the model file (this or `data`)")),
            (
                "media_type",
                string("Media type of the model (needed with `data`)"),
            ),
            (
                "data",
                json!({
                    "type": "string",
                    "contentEncoding": "base64",
                    "description": "The embedded model (this or `url`)",
                }),
            ),
        ],
    )
}

fn top_level(mut schema: Value) -> Value {
    if let Some(map) = schema.as_object_mut() {
        map.insert(
            "$comment".into(),
            json!("Foxglove well-known schema (after github.com/foxglove/foxglove-sdk)"),
        );
    }
    schema
}

/// `foxglove.SceneUpdate`.
pub(super) fn scene_update() -> Value {
    let deletion = object(
        "foxglove.SceneEntityDeletion",
        "Removes entities shown before",
        vec![
            (
                "timestamp",
                time("Only matching entities older than this are removed"),
            ),
            (
                "type",
                enumeration(
                    "foxglove.SceneEntityDeletionType",
                    "What to remove",
                    &[
                        ("MATCHING_ID", 0, "The entity of this topic with `id`"),
                        ("ALL", 1, "Every entity of this topic"),
                    ],
                ),
            ),
            ("id", string("Entity id, for MATCHING_ID")),
        ],
    );
    let key_value = object(
        "foxglove.KeyValuePair",
        "A key and its value",
        vec![("key", string("Key")), ("value", string("Value"))],
    );
    let entity = object(
        "foxglove.SceneEntity",
        "A visual element of a 3D scene, made of primitives sharing one frame",
        vec![
            ("timestamp", time("Time of the entity")),
            ("frame_id", string("Frame of reference")),
            (
                "id",
                string("Entity id; replaces an earlier entity of this topic with it"),
            ),
            (
                "lifetime",
                duration("Removed this long after `timestamp`; zero: never"),
            ),
            (
                "frame_locked",
                boolean("Follow `frame_id` as it moves (true) or stay put (false)"),
            ),
            (
                "metadata",
                array(key_value, "Extra key/value pairs (unique keys)"),
            ),
            ("arrows", array(arrow(), "Arrows")),
            ("cubes", array(cube(), "Cubes")),
            ("spheres", array(sphere(), "Spheres")),
            ("cylinders", array(cylinder(), "Cylinders")),
            ("lines", array(line(), "Lines")),
            ("triangles", array(triangles(), "Triangle lists")),
            ("texts", array(text(), "Texts")),
            ("models", array(model(), "Models")),
        ],
    );
    top_level(object(
        "foxglove.SceneUpdate",
        "Changes to the entities of a 3D scene",
        vec![
            ("deletions", array(deletion, "Entities to remove")),
            ("entities", array(entity, "Entities to add or replace")),
        ],
    ))
}

/// `foxglove.FrameTransform`.
pub(super) fn frame_transform() -> Value {
    top_level(object(
        "foxglove.FrameTransform",
        "Pose of a child frame in its parent frame (translation applied first, then rotation)",
        vec![
            ("timestamp", time("Time of the transform")),
            ("parent_frame_id", string("Parent frame")),
            ("child_frame_id", string("Child frame")),
            (
                "translation",
                vector3("Position of the child frame's origin in the parent frame"),
            ),
            (
                "rotation",
                quaternion("Orientation of the child frame in the parent frame"),
            ),
        ],
    ))
}

/// `foxglove.Log`.
pub(super) fn log() -> Value {
    let properties: Vec<(&str, Value)> = vec![
        ("timestamp", time("Time of the message")),
        (
            "level",
            enumeration(
                "foxglove.LogLevel",
                "Log level",
                &[
                    ("UNKNOWN", 0, "Unknown"),
                    ("DEBUG", 1, "Debug"),
                    ("INFO", 2, "Info"),
                    ("WARNING", 3, "Warning"),
                    ("ERROR", 4, "Error"),
                    ("FATAL", 5, "Fatal"),
                ],
            ),
        ),
        ("message", string("The message")),
        ("name", string("Process or node name")),
        ("file", string("Source file")),
        (
            "line",
            json!({"type": "integer", "minimum": 0, "description": "Line in the file"}),
        ),
    ];
    top_level(object("foxglove.Log", "A log message", properties))
}
