//! The `robot-agent` binary as a user runs it (issue #2): `inspect` table, JSON with indices,
//! preview PNG, and clear errors on bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use std::process::Command;

fn agent() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robot-agent"))
}

#[test]
fn inspect_json_with_indices_and_preview() {
    let file = common::real_data().join("scenes/milk_cartoon_all_small_clorox.pcd");
    let preview =
        std::env::temp_dir().join(format!("cartomatic-preview-{}.png", std::process::id()));
    let out = agent()
        .args(["inspect", "--json", "--with-indices", "--preview"])
        .arg(&preview)
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let h = doc["floor"]["camera_height_m"].as_f64().unwrap();
    assert!((h - 0.46).abs() < 0.02);
    let objects = doc["objects"].as_array().unwrap();
    assert!(objects.len() >= 3);
    for o in objects {
        let indices = o["indices"].as_array().unwrap();
        assert_eq!(indices.len() as u64, o["point_count"].as_u64().unwrap());
        assert!(indices.iter().all(|i| i.as_u64().unwrap() < 307_200));
        assert_eq!(o["features"]["size"].as_array().unwrap().len(), 3);
    }
    let png = std::fs::read(&preview).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    std::fs::remove_file(&preview).ok();
}

#[test]
fn inspect_table_names_the_floor_and_objects() {
    let file = common::real_data().join("scenes/table_scene_mug_stereo_textured.pcd");
    let out = agent()
        .arg("inspect")
        .arg(&file)
        .arg("--segmentation")
        .arg("edge-aware")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("floor (auto)") && text.contains("camera height"),
        "{text}"
    );
    assert!(text.contains(" objects"), "{text}");
}

#[test]
fn bad_input_is_a_clear_error_not_a_panic() {
    let dir = std::env::temp_dir().join(format!("cartomatic-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("truncated.pcd");
    std::fs::write(
        &bad,
        b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 10\nHEIGHT 1\nDATA binary\n\x00\x01",
    )
    .unwrap();
    let out = agent().arg("inspect").arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("truncated.pcd") && err.contains("truncated"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    for args in [
        &["inspect", "--gap", "-1"][..],
        &["inspect", "--extrinsic", "1,2,3"][..],
    ] {
        let out = agent().args(args).arg(&bad).output().unwrap();
        assert!(!out.status.success());
        assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
    }
    std::fs::remove_dir_all(&dir).ok();
}
