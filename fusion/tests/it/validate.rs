//! Validation: every malformed or hostile observation is refused with the right reason, and a
//! valid one passes untouched.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_fusion::validate::{Limits, Reason, observation, status};
use serde_json::{Value, json};

const KEY: &str = "cartomatic/v1/robots/r3/observations";

fn valid() -> Value {
    serde_json::from_str(include_str!("../../../data/observation.json")).unwrap()
}

fn reason(key: &str, payload: &[u8]) -> Option<Reason> {
    observation(key, payload, &Limits::default())
        .err()
        .map(|r| r.reason)
}

fn with(path: &[&str], v: Value) -> Vec<u8> {
    let mut o = valid();
    let mut cur = &mut o;
    for (i, p) in path.iter().enumerate() {
        if i + 1 == path.len() {
            cur[*p] = v.clone();
        } else {
            cur = &mut cur[*p];
        }
    }
    serde_json::to_vec(&o).unwrap()
}

#[test]
fn the_design_example_is_valid() {
    let bytes = serde_json::to_vec(&valid()).unwrap();
    let o = observation(KEY, &bytes, &Limits::default()).unwrap();
    assert_eq!(o.robot_id, "r3");
}

#[test]
fn each_fault_has_its_reason() {
    let cases: Vec<(&str, Vec<u8>, Reason)> = vec![
        ("not json", b"{\"robot_id\": ".to_vec(), Reason::InvalidJson),
        ("binary", vec![0xff, 0x00, 0x13], Reason::InvalidJson),
        (
            "NaN literal",
            String::from_utf8(with(&["size"], json!([1, 2, 3])))
                .unwrap()
                .replace("[1,2,3]", "[NaN,1,2]")
                .into_bytes(),
            Reason::InvalidJson,
        ),
        (
            "1e999",
            String::from_utf8(with(&["size"], json!([1, 2, 3])))
                .unwrap()
                .replace("[1,2,3]", "[1e999,1,2]")
                .into_bytes(),
            Reason::InvalidJson,
        ),
        (
            "missing field",
            {
                let mut o = valid();
                o.as_object_mut().unwrap().remove("position");
                serde_json::to_vec(&o).unwrap()
            },
            Reason::InvalidJson,
        ),
        (
            "deep nesting",
            format!("{}{}", "[".repeat(10_000), "]".repeat(10_000)).into_bytes(),
            Reason::InvalidJson,
        ),
        ("oversize", vec![b' '; 70_000], Reason::PayloadTooLarge),
        (
            "other robot",
            with(&["robot_id"], json!("r4")),
            Reason::RobotIdMismatch,
        ),
        (
            "bad robot id",
            with(&["robot_id"], json!("R 3!")),
            Reason::BadKey,
        ),
        (
            "unknown class",
            with(
                &["candidates"],
                json!([{"class": "unicorn", "score": 1.0, "member": true}]),
            ),
            Reason::UnknownClass,
        ),
        (
            "unsorted",
            with(
                &["candidates"],
                json!([{"class": "fan", "score": 0.1, "member": true}, {"class": "plant", "score": 0.9, "member": true}]),
            ),
            Reason::BadCandidates,
        ),
        (
            "twice",
            with(
                &["candidates"],
                json!([{"class": "fan", "score": 0.9, "member": true}, {"class": "fan", "score": 0.1, "member": false}]),
            ),
            Reason::BadCandidates,
        ),
        (
            "no member",
            with(
                &["candidates"],
                json!([{"class": "fan", "score": 0.9, "member": false}]),
            ),
            Reason::BadCandidates,
        ),
        (
            "far away",
            with(&["position"], json!([1000.0, 0.0, 0.0])),
            Reason::OutOfBounds,
        ),
        (
            "underground",
            with(&["position"], json!([0.0, 0.0, -5.0])),
            Reason::OutOfBounds,
        ),
        (
            "negative size",
            with(&["size"], json!([-0.1, 0.2, 0.3])),
            Reason::SizeOutOfRange,
        ),
        (
            "huge size",
            with(&["size"], json!([50.0, 0.2, 0.3])),
            Reason::SizeOutOfRange,
        ),
        (
            "no points",
            with(&["point_count"], json!(0)),
            Reason::CountOutOfRange,
        ),
        (
            "index",
            with(&["object_index"], json!(100_000)),
            Reason::CountOutOfRange,
        ),
        (
            "features",
            with(&["features"], json!(vec![0.0; 1000])),
            Reason::CountOutOfRange,
        ),
        (
            "negative variance",
            with(
                &["position_covariance"],
                json!([[-1, 0, 0], [0, 1, 0], [0, 0, 1]]),
            ),
            Reason::BadCovariance,
        ),
        (
            "asymmetric",
            with(
                &["position_covariance"],
                json!([[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]),
            ),
            Reason::BadCovariance,
        ),
        (
            "not psd",
            with(
                &["position_covariance"],
                json!([[1, 2, 0], [2, 1, 0], [0, 0, 1]]),
            ),
            Reason::BadCovariance,
        ),
    ];
    for (name, payload, want) in cases {
        assert_eq!(reason(KEY, &payload), Some(want), "{name}");
    }
    let ok = serde_json::to_vec(&valid()).unwrap();
    assert_eq!(
        reason("cartomatic/v1/robots/R!/observations", &ok),
        Some(Reason::BadKey)
    );
    assert_eq!(reason("elsewhere", &ok), Some(Reason::BadKey));
}

#[test]
fn unknown_fields_are_ignored_and_agent_rounding_is_tolerated() {
    let mut o = valid();
    o["extra"] = json!({"future": true});
    o["position_covariance"] = json!([
        [0.004, 0.002, -6.7e-21],
        [0.002, 0.0065, 1.3e-20],
        [-1.3e-20, 1.3e-20, 0.0004]
    ]);
    assert_eq!(reason(KEY, &serde_json::to_vec(&o).unwrap()), None);
}

#[test]
fn status_is_checked_too() {
    let st = json!({
        "robot_id": "r3", "stamp_ns": 1, "pose": null, "frames_processed": 1, "frames_dropped": 0,
        "observations_published": 0, "frame_rate_hz": 5.0, "processing_ms_p50": 1.0,
        "processing_ms_p99": 2.0, "errors": {}, "model_id": "m", "version": "0.1.0"
    });
    let key = "cartomatic/v1/robots/r3/status";
    assert!(status(key, &serde_json::to_vec(&st).unwrap(), &Limits::default()).is_ok());
    let other = "cartomatic/v1/robots/r4/status";
    assert_eq!(
        status(other, &serde_json::to_vec(&st).unwrap(), &Limits::default())
            .unwrap_err()
            .reason,
        Reason::RobotIdMismatch
    );
}
