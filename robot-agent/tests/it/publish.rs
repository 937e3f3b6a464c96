//! Issue #5 on loopback: an agent on the simulator publishes observations over Zenoh; a plain
//! subscriber (another session, connected by TCP on 127.0.0.1) receives and decodes every one,
//! and their positions are within 0.3 m of the ground truth of the objects they came from.
//! Which object an observation came from is found by processing the same deterministic frame
//! again and taking the ground-truth id that owns most of the segment's points.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_proto::{Observation, keys};
use cartomatic_sim::{SimConfig, Simulation};
use robot_agent::node::{AgentConfig, FrameProcessor, Source, run_agent};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};
use zenoh::Wait;

#[test]
fn observations_reach_a_plain_subscriber_at_the_right_place() {
    let (listener, agent_session) = common::connected_pair();
    let subscriber = listener
        .declare_subscriber(keys::ALL_OBSERVATIONS)
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300)); // declarations propagate

    let (seed, robot, start, frames) = (1u64, 2usize, 10.0f32, 25u64);
    let mut config = AgentConfig::new("r3");
    config.unpaced = true;
    config.max_frames = Some(frames);
    config.rate_hz = 2.0;
    let sim = Simulation::new(seed, &SimConfig::default());
    let source = Source::Sim {
        sim: Box::new(sim.clone()),
        robot,
        start_s: start,
    };
    let stats = run_agent(
        &agent_session,
        common::sim_model(),
        source,
        &config,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    assert!(stats.observations_published >= 10, "{stats:?}");

    let mut received: Vec<Observation> = Vec::new();
    let t = Instant::now();
    while (received.len() as u64) < stats.observations_published
        && t.elapsed() < Duration::from_secs(10)
    {
        if let Ok(Some(sample)) = subscriber.recv_timeout(Duration::from_millis(200)) {
            assert_eq!(
                sample.key_expr().as_str(),
                keys::observations("r3").unwrap()
            );
            let o: Observation = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
            received.push(o);
        }
    }
    assert_eq!(
        received.len() as u64,
        stats.observations_published,
        "every observation arrives"
    );

    // Ground truth of each observation: the same frame processed again.
    let mut processor = FrameProcessor::new(common::sim_model(), &config).unwrap();
    let truth = sim.arena.ground_truth();
    let objects = truth["objects"].as_array().unwrap();
    let mut by_frame: BTreeMap<u64, Vec<Vec<u32>>> = BTreeMap::new();
    for k in 0..frames {
        let f = sim.frame(robot, start + k as f32 / config.rate_hz as f32);
        let pose = [
            f.reported_pose.x as f64,
            f.reported_pose.y as f64,
            f.reported_pose.yaw as f64,
        ];
        let segs = processor.process(&f.cloud, "r3", k, 0, pose);
        let labels = f.cloud.labels.clone().unwrap();
        by_frame.insert(
            k,
            segs.into_iter()
                .map(|(_, idx)| idx.iter().map(|&i| labels[i as usize]).collect())
                .collect(),
        );
    }
    let (mut checked, mut walls, mut worst) = (0, 0, 0.0f64);
    for o in &received {
        let labels = &by_frame[&o.frame_seq][o.object_index as usize];
        let mut count: BTreeMap<u32, usize> = BTreeMap::new();
        for &l in labels {
            *count.entry(l).or_default() += 1;
        }
        let (&owner, &n) = count.iter().max_by_key(|(_, n)| **n).unwrap();
        if owner == 0 || n * 2 < labels.len() {
            walls += 1; // a wall fragment or a mixed segment: no object to compare with
            continue;
        }
        let gt = objects.iter().find(|g| g["id"] == owner).unwrap();
        let p = gt["position"].as_array().unwrap();
        let d = ((o.position[0] - p[0].as_f64().unwrap()).powi(2)
            + (o.position[1] - p[1].as_f64().unwrap()).powi(2))
        .sqrt();
        worst = worst.max(d);
        checked += 1;
        assert!(
            d <= 0.3,
            "frame {} object {}: {d:.3} m from object {owner}",
            o.frame_seq,
            o.object_index
        );
    }
    eprintln!(
        "{} observations received, {checked} checked against the ground truth (worst {worst:.3} m), {walls} of walls or mixed",
        received.len()
    );
    assert!(
        checked >= 10 && walls * 5 <= received.len(),
        "{checked} checked, {walls} walls"
    );
}
