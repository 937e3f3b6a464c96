//! Floor removal and segmentation on the real Kinect scenes with a floor (issue #2).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_perception::geometry::Extrinsic;
use cartomatic_perception::{FloorMode, Perception, PerceptionConfig};

#[test]
fn auto_mode_finds_the_carpet_and_the_three_objects_standing_on_it() {
    let cloud = common::load("scenes/milk_cartoon_all_small_clorox.pcd");
    let mut perception = Perception::new(PerceptionConfig::default());
    let frame = perception.process(&cloud, &FloorMode::Auto);
    let h = frame.floor.camera_height_m.unwrap();
    assert!((h - 0.46).abs() < 0.02, "camera height {h}");
    let tilt = frame.floor.camera_tilt_rad.unwrap().to_degrees();
    assert!((20.0..50.0).contains(&tilt), "tilt {tilt}°");
    // The detergent jug, the milk carton and the Clorox bottle: three large objects within a
    // metre of the camera, 20-30 cm tall, well apart.
    let near: Vec<_> = frame
        .objects
        .iter()
        .filter(|o| o.point_count > 5000 && o.centroid[2] < 1.0)
        .collect();
    assert_eq!(
        near.len(),
        3,
        "objects: {:?}",
        frame
            .objects
            .iter()
            .map(|o| (o.point_count, o.centroid))
            .collect::<Vec<_>>()
    );
    for o in &near {
        assert!(
            (0.15..0.35).contains(&o.features.size[0]),
            "height {:?}",
            o.features.size
        );
    }
    for (i, a) in near.iter().enumerate() {
        for b in &near[i + 1..] {
            let d: f64 = (0..3)
                .map(|k| (a.centroid[k] - b.centroid[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(d > 0.15, "objects {d} m apart");
        }
    }
}

#[test]
fn camera_heights_of_the_floor_scenes_match_their_provenance_notes() {
    // MANIFEST.tsv: grabber frames ~0.71 m, region-growing tutorial ~0.8 m above the floor.
    for (file, expected) in [
        ("scenes/grabber_frame_20121214T142255.814212.pcd", 0.71),
        ("scenes/grabber_frame_20121214T142256.068683.pcd", 0.71),
        ("scenes/grabber_frame_20121214T142256.332395.pcd", 0.71),
        ("scenes/region_growing_rgb_tutorial.pcd", 0.80),
    ] {
        let cloud = common::load(file);
        let frame = Perception::new(PerceptionConfig::default()).process(&cloud, &FloorMode::Auto);
        let h = frame.floor.camera_height_m.unwrap();
        assert!((h - expected).abs() < 0.03, "{file}: camera height {h}");
    }
}

#[test]
fn calibrated_mode_with_the_auto_mode_extrinsic_agrees() {
    // Derive an extrinsic from the auto plane (height and tilt; roll from the plane's x), then
    // calibrated removal must keep the same objects.
    let cloud = common::load("scenes/milk_cartoon_all_small_clorox.pcd");
    let auto = Perception::new(PerceptionConfig::default()).process(&cloud, &FloorMode::Auto);
    let plane = auto.floor.plane.unwrap();
    let n = plane.normal;
    // Up in the optical frame is n; camera body pitch (down) and roll from it.
    let pitch = (-n[2]).asin();
    let roll = (-n[0] / pitch.cos()).asin();
    let e = Extrinsic {
        xyz: [0.0, 0.0, plane.d],
        rpy: [roll, pitch, 0.0],
    };
    let t = e.robot_from_camera();
    let up = t.rotation.inverse() * nalgebra::Vector3::z();
    for k in 0..3 {
        assert!(
            (up[k] - n[k]).abs() < 1e-6,
            "extrinsic's up {up:?} vs plane normal {n:?}"
        );
    }
    let calibrated =
        Perception::new(PerceptionConfig::default()).process(&cloud, &FloorMode::Calibrated(t));
    let big = |f: &cartomatic_perception::FrameResult| {
        f.objects.iter().filter(|o| o.point_count > 5000).count()
    };
    assert_eq!(big(&calibrated), 3);
    assert_eq!(big(&auto), 3);
    assert!((calibrated.floor.camera_height_m.unwrap() - plane.d).abs() < 1e-9);
}

#[test]
fn organized_and_voxel_paths_agree_on_a_real_frame() {
    // One definition, two paths: the same points segmented on the pixel grid and, with the
    // grid forgotten, by the exact radius definition.
    use cartomatic_perception::floor::remove_floor;
    use cartomatic_perception::segment::Segmenter;
    let cloud = common::load("scenes/milk_cartoon_all_small_clorox.pcd");
    let config = PerceptionConfig::default();
    let mut keep = Vec::new();
    remove_floor(&cloud, &FloorMode::Auto, &config.floor, &mut keep);
    let grid = Segmenter::default().segment(&cloud, &keep, &config.segmentation);
    let mut flat = cloud.clone();
    flat.width = flat.len();
    flat.height = 1;
    let voxel = Segmenter::default().segment(&flat, &keep, &config.segmentation);
    // Every large grid object is (almost) one voxel object: the radius definition can only join
    // more, through pairs that are close in space but not adjacent in the image.
    for g in grid.iter().filter(|g| g.len() > 5000) {
        let best = voxel
            .iter()
            .map(|v| {
                let inter = g.iter().filter(|i| v.binary_search(i).is_ok()).count();
                inter as f64 / (g.len() + v.len() - inter) as f64
            })
            .fold(0.0, f64::max);
        assert!(
            best > 0.9,
            "grid object of {} points: best voxel IoU {best}",
            g.len()
        );
    }
}
