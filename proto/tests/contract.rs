//! The wire contract: the checked-in schemas are the types' schemas, the example `Observation`
//! of `design.md` decodes, unknown fields are ignored and a missing required field is an error.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_proto::{FusedObject, Observation, RobotStatus, schemas};

#[test]
fn checked_in_schemas_match_the_types() {
    for (name, schema) in schemas() {
        let path = format!("{}/schemas/{name}.json", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        let on_disk: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        assert_eq!(
            on_disk, schema,
            "{path} is stale: run `cargo run -p cartomatic-proto --bin export-schemas`"
        );
    }
}

/// The first ```json block after the `Observation` heading of design.md.
fn design_example() -> String {
    let design = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/docs/design.md"
    ))
    .unwrap();
    let after = &design[design.find("## `Observation`").unwrap()..];
    let start = after.find("```json").unwrap() + "```json".len();
    let end = after[start..].find("```").unwrap();
    after[start..start + end].to_string()
}

#[test]
fn the_design_example_decodes() {
    let o: Observation = serde_json::from_str(&design_example()).unwrap();
    assert_eq!(o.robot_id, "r3");
    assert_eq!((o.frame_seq, o.object_index), (1042, 2));
    assert_eq!(o.features.len(), 12);
    assert_eq!(o.candidates[0].class, "red_ball");
    assert!(o.candidates.windows(2).all(|w| w[0].score >= w[1].score));
    // Round trip.
    let back: Observation = serde_json::from_str(&serde_json::to_string(&o).unwrap()).unwrap();
    assert_eq!(back, o);
}

#[test]
fn unknown_fields_are_ignored_and_missing_ones_refused() {
    let mut v: serde_json::Value = serde_json::from_str(&design_example()).unwrap();
    v["added_in_v1_1"] = serde_json::json!({"anything": [1, 2]});
    assert!(serde_json::from_value::<Observation>(v.clone()).is_ok());
    for field in ["robot_id", "position", "candidates", "model_id", "stamp_ns"] {
        let mut w = v.clone();
        w.as_object_mut().unwrap().remove(field);
        let e = serde_json::from_value::<Observation>(w)
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
}

#[test]
fn status_and_fused_object_round_trip() {
    let s: RobotStatus = serde_json::from_value(serde_json::json!({
        "robot_id": "r1", "stamp_ns": 5, "pose": null, "frames_processed": 10, "frames_dropped": 1,
        "observations_published": 4, "frame_rate_hz": 5.0, "processing_ms_p50": 3.1,
        "processing_ms_p99": 4.9, "errors": {"bad_frame": 2}, "model_id": "sha256:ab",
        "version": "0.1.0"
    }))
    .unwrap();
    assert_eq!(s.errors["bad_frame"], 2);
    let f: FusedObject = serde_json::from_value(serde_json::json!({
        "id": "o1", "class": null, "confidence": 0.4, "status": "ambiguous",
        "candidates": [{"class": "fan", "probability": 0.4}], "position": [1, 2, 0.3],
        "position_covariance": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], "size": [0.4, 0.4, 1.1],
        "observations": 3, "robots": ["r1", "r2"], "first_seen_ns": 1, "last_seen_ns": 9
    }))
    .unwrap();
    assert_eq!(f.status, cartomatic_proto::ObjectStatus::Ambiguous);
    assert!(f.class.is_none());
}
