//! One simulated 640×480 frame rendered (ray casting plus sensor noise), one core. Issue #3
//! target: at most 15 ms. And the correction of a drifting pose against the floor plan's walls
//! (`cartomatic_perception::relocalise`) on frames of the hard arena, beside the perception of
//! the same frames, with the footprint merge's part stage and with its compact stage alone.
#![allow(missing_docs)]

use cartomatic_sim::{Renderer, SimConfig, Simulation};
use criterion::{Criterion, criterion_group, criterion_main};

fn render(c: &mut Criterion) {
    let sim = Simulation::new(1, &SimConfig::default());
    let mut renderer = Renderer::default();
    let mut group = c.benchmark_group("sim");
    group.sample_size(20);
    for (r, t) in [(0usize, 30.0f32), (4, 45.0)] {
        group.bench_function(format!("render_r{}_t{}", r + 1, t), |b| {
            b.iter(|| sim.frame_with(&mut renderer, r, std::hint::black_box(t)))
        });
    }
    group.finish();
}

fn relocalise(c: &mut Criterion) {
    use cartomatic_perception::relocalise::{RelocaliseConfig, Relocaliser};
    use cartomatic_perception::{FloorMode, Perception};
    let cfg = SimConfig::hard(3);
    let sim = Simulation::new(23, &cfg);
    let rc = cfg.extrinsic().robot_from_camera();
    let walls = sim.arena.floor_plan();
    let mut perception = Perception::new(cfg.perception());
    // Ten frames of robot r1 over its first 10 s, with the objects perception found in each.
    let frames: Vec<_> = (0..10)
        .map(|k| {
            let f = sim.frame(0, k as f32);
            let objects = perception
                .process(&f.cloud, &FloorMode::Calibrated(rc))
                .objects;
            let p = f.reported_pose;
            (
                f.cloud,
                objects,
                [f64::from(p.x), f64::from(p.y), f64::from(p.yaw)],
            )
        })
        .collect();
    let mut group = c.benchmark_group("relocalise");
    group.sample_size(20);
    group.bench_function("perception_10_frames", |b| {
        b.iter(|| {
            for (cloud, _, _) in &frames {
                std::hint::black_box(perception.process(cloud, &FloorMode::Calibrated(rc)));
            }
        })
    });
    // The footprint merge before the part stage: the compact stage alone, at 0.6 m.
    let mut no_parts = cfg.perception();
    no_parts.segmentation.footprint.part_gap_m = 0.0;
    no_parts.segmentation.footprint.group_diameter_m = 0.6;
    let mut no_parts = Perception::new(no_parts);
    group.bench_function("perception_10_frames_compact_only", |b| {
        b.iter(|| {
            for (cloud, _, _) in &frames {
                std::hint::black_box(no_parts.process(cloud, &FloorMode::Calibrated(rc)));
            }
        })
    });
    group.bench_function("relocalise_10_frames", |b| {
        b.iter(|| {
            let mut r = Relocaliser::new(RelocaliseConfig::default(), &walls);
            for (k, (cloud, objects, pose)) in frames.iter().enumerate() {
                let points = r.wall_points(cloud, objects, &rc, *pose);
                std::hint::black_box(r.correct(k as f64, *pose, &points));
            }
        })
    });
    group.finish();
}

criterion_group!(benches, render, relocalise);
criterion_main!(benches);
