//! Frame to publish (issue #5): one simulated 640×480 frame through perception (floor removal,
//! segmentation with wall removal and footprint merging, features), the split-and-merge model,
//! placement and JSON encoding of every observation, one core. Target: median ≤ 5 ms. The
//! Zenoh put itself is timed by the agent's own status (`processing_ms_p50`).
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use cartomatic_classify::model::{ClassifierSpec, Model};
use cartomatic_classify::{Dataset, FeatureSets};
use cartomatic_sim::{SimConfig, Simulation};
use criterion::{Criterion, criterion_group, criterion_main};
use robot_agent::node::{AgentConfig, FrameProcessor};
use std::path::Path;

fn frame_to_publish(c: &mut Criterion) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/sim-db/");
    let train = Dataset::load_csv(&Path::new(dir).join("train.csv")).unwrap();
    let spec = ClassifierSpec::parse("rbf-split-merge", &[]).unwrap();
    let model = Model::train(
        &train,
        &spec,
        &FeatureSets::default_for(12),
        0,
        0,
        |_, _| {},
    )
    .unwrap();
    let sim = Simulation::new(1, &SimConfig::default());
    // 28 frames: every robot at four times.
    let frames: Vec<_> = (0..7)
        .flat_map(|r| [8.0f32, 31.0, 54.0, 77.0].map(move |t| (r, t)))
        .map(|(r, t)| sim.frame(r, t))
        .collect();
    let config = AgentConfig::new("r1");
    let mut processor = FrameProcessor::new(model, &config).unwrap();
    let mut k = 0usize;
    c.bench_function("agent/frame_to_publish", |b| {
        b.iter(|| {
            let f = &frames[k % frames.len()];
            k += 1;
            let pose = [
                f.reported_pose.x as f64,
                f.reported_pose.y as f64,
                f.reported_pose.yaw as f64,
            ];
            let mut bytes = 0;
            for (obs, _) in processor.process(&f.cloud, "r1", k as u64, 0, pose) {
                bytes += serde_json::to_vec(&obs).unwrap().len();
            }
            bytes
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = frame_to_publish
}
criterion_main!(benches);
