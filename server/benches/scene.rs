//! The scene of a 1,000-object map, built and encoded: the `foxglove.SceneUpdate` of the MCAP
//! log's `/scene` and of the live view (the `foxglove` crate's types, protobuf), beside the same
//! message as JSON (the crate's serde form, what a JSON channel would store) in the same run
//! (issue #18: the cost of the Foxglove path against a JSON one).
//!
//! `cargo bench -p cartomatic-server --bench scene`
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use cartomatic_fusion::classes::ClassList;
use cartomatic_proto::{ClassProbability, FusedObject, ObjectStatus};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use prost::Message as _;
use std::hint::black_box;

fn objects(n: u64) -> Vec<FusedObject> {
    let classes = ClassList::thesis();
    (0..n)
        .map(|i| {
            let class = classes.names()[(i % 10) as usize].clone();
            FusedObject {
                id: format!("obj-r{}-5f3a9c01-{}-{}", i % 7, 1000 + i, i % 3),
                class: (i % 4 != 0).then_some(class.clone()),
                confidence: 0.4 + (i % 50) as f64 / 100.0,
                status: if i % 4 == 0 {
                    ObjectStatus::Ambiguous
                } else {
                    ObjectStatus::Resolved
                },
                candidates: vec![ClassProbability {
                    class,
                    probability: 0.9,
                }],
                position: [(i % 40) as f64 * 0.5, (i / 40) as f64 * 0.5, 0.2],
                position_covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]],
                size: [0.4, 0.3, 0.25],
                observations: 3 + i % 20,
                robots: vec!["r1".into(), "r2".into(), "r3".into()],
                first_seen_ns: 1_000 + i,
                last_seen_ns: 2_000 + i,
            }
        })
        .collect()
}

fn scene(c: &mut Criterion) {
    let classes = ClassList::thesis();
    let map = objects(1000);
    let removed: Vec<String> = (0..10).map(|i| format!("obj-gone-{i}")).collect();
    let mut group = c.benchmark_group("scene/1000");
    group.throughput(Throughput::Elements(map.len() as u64));
    group.bench_function("foxglove-protobuf", |b| {
        b.iter(|| {
            cartomatic_server::log::scene_update(black_box(&map), &removed, 1, &classes)
                .encode_to_vec()
        })
    });
    group.bench_function("json", |b| {
        b.iter(|| {
            let scene =
                cartomatic_server::log::scene_update(black_box(&map), &removed, 1, &classes);
            serde_json::to_vec(&scene).unwrap()
        })
    });
    group.finish();
    let scene = cartomatic_server::log::scene_update(&map, &removed, 1, &classes);
    let pb = scene.encode_to_vec();
    let js = serde_json::to_vec(&scene).unwrap();
    println!("scene/1000 bytes: protobuf {}, json {}", pb.len(), js.len());
}

criterion_group!(benches, scene);
criterion_main!(benches);
