//! The whole perception frame (floor removal, segmentation, features; loading excluded) on the
//! real 640×480 Kinect scenes of `../shared/data/real/scenes`. Target: ≤ 2 ms median per frame on
//! one core. The Open3D peer of the same work is `bench/compare.sh`. `centre`: the cost of
//! placing the objects at their centre, against their features.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use cartomatic_perception::io::read_cloud;
use cartomatic_perception::{FloorMode, Perception, PerceptionConfig, SegmentationMode};
use criterion::{Criterion, criterion_group, criterion_main};
use std::path::PathBuf;

fn scenes() -> Vec<(String, cartomatic_perception::PointCloud)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real/scenes");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "pcd"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            (name, read_cloud(&p).unwrap())
        })
        .collect()
}

fn frame(c: &mut Criterion) {
    let scenes = scenes();
    for (mode, label) in [
        (SegmentationMode::Connectivity, "connectivity"),
        (SegmentationMode::EdgeAware, "edge-aware"),
    ] {
        let mut group = c.benchmark_group(format!("frame/{label}"));
        group.sample_size(30);
        let mut config = PerceptionConfig::default();
        config.segmentation.mode = mode;
        let mut perception = Perception::new(config);
        for (name, cloud) in &scenes {
            group.bench_function(name.as_str(), |b| {
                b.iter(|| perception.process(std::hint::black_box(cloud), &FloorMode::Auto))
            });
        }
        group.finish();
    }
}

/// What placing objects at their centre costs: `placement::visible_centre` on every object of
/// a frame, against `features::extract` on the same objects (the features every object gets).
fn centre(c: &mut Criterion) {
    let scenes = scenes();
    let mut group = c.benchmark_group("centre");
    group.sample_size(30);
    let mut perception = Perception::new(PerceptionConfig::default());
    let frames: Vec<_> = scenes
        .iter()
        .map(|(_, cloud)| {
            let r = perception.process(cloud, &FloorMode::Auto);
            (cloud, r.floor.plane.map(|p| p.normal), r.objects)
        })
        .collect();
    group.bench_function("visible_centre", |b| {
        b.iter(|| {
            for (cloud, up, objects) in &frames {
                for o in objects {
                    std::hint::black_box(cartomatic_perception::placement::visible_centre(
                        cloud, &o.indices, o.centroid, *up,
                    ));
                }
            }
        })
    });
    group.bench_function("features", |b| {
        b.iter(|| {
            for (cloud, _, objects) in &frames {
                for o in objects {
                    std::hint::black_box(cartomatic_perception::features::extract(
                        cloud, &o.indices,
                    ));
                }
            }
        })
    });
    group.finish();
}

criterion_group!(benches, frame, centre);
criterion_main!(benches);
