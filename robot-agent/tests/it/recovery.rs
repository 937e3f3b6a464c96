//! Issue #5, restart recovery: observations go out on an advanced publisher with a cache, so an
//! advanced subscriber (history and recovery) that starts after the agent, or restarts in the
//! middle of its run, still receives every observation: the test counts them against the
//! agent's own count.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_proto::{Observation, keys};
use cartomatic_sim::{SimConfig, Simulation};
use cartomatic_zenoh::presets;
use robot_agent::node::{AgentConfig, Source, run_agent};
use std::collections::BTreeSet;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh_ext::AdvancedSubscriberBuilderExt;

type Received = BTreeSet<(u64, u32)>;

/// Drains `sub` until `deadline`, adding each observation's identity.
fn drain(
    sub: &zenoh_ext::AdvancedSubscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    into: &mut Received,
    until: Instant,
) {
    while Instant::now() < until {
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(50)) {
            let o: Observation = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
            into.insert((o.frame_seq, o.object_index));
        }
    }
}

#[test]
fn late_and_restarted_subscribers_recover_every_observation() {
    let (subscriber_session, agent_session) = common::connected_pair();
    let mut config = AgentConfig::new("r2");
    config.rate_hz = 8.0;
    config.max_frames = Some(32); // 4 s of frames
    let sim = Simulation::new(3, &SimConfig::default());
    let source = Source::Sim {
        sim: Box::new(sim),
        robot: 1,
        start_s: 20.0,
    };
    let model = common::sim_model();
    let agent = std::thread::spawn(move || {
        let stats = run_agent(
            &agent_session,
            model,
            source,
            &config,
            Arc::new(AtomicBool::new(false)),
        )
        .unwrap();
        // Keep the publisher's session a moment so the last samples are delivered.
        std::thread::sleep(Duration::from_millis(500));
        stats
    });

    let declare = || {
        subscriber_session
            .declare_subscriber(keys::ALL_OBSERVATIONS)
            .history(presets::history())
            .recovery(presets::recovery())
            .subscriber_detection()
            .wait()
            .unwrap()
    };
    // Late: starts 1.2 s after the agent.
    std::thread::sleep(Duration::from_millis(1200));
    let late = declare();
    let mut late_got = Received::new();
    // Restarted: a subscriber that runs 0.8 s, goes away, and comes back 0.8 s later.
    let first = declare();
    let mut restarted_got = Received::new();
    drain(
        &first,
        &mut restarted_got,
        Instant::now() + Duration::from_millis(800),
    );
    drop(first);
    let quiet_until = Instant::now() + Duration::from_millis(800);
    drain(&late, &mut late_got, quiet_until);
    let second = declare();
    let stats = {
        let until = Instant::now() + Duration::from_secs(4);
        let mut both = |until: Instant| {
            while Instant::now() < until {
                drain(
                    &late,
                    &mut late_got,
                    Instant::now() + Duration::from_millis(100),
                );
                drain(
                    &second,
                    &mut restarted_got,
                    Instant::now() + Duration::from_millis(100),
                );
            }
        };
        both(until);
        let stats = agent.join().unwrap();
        both(Instant::now() + Duration::from_secs(2));
        stats
    };
    eprintln!(
        "agent published {}; late subscriber got {}, restarted subscriber got {}",
        stats.observations_published,
        late_got.len(),
        restarted_got.len()
    );
    assert!(stats.observations_published >= 20, "{stats:?}");
    assert_eq!(
        late_got.len() as u64,
        stats.observations_published,
        "late subscriber"
    );
    assert_eq!(
        restarted_got.len() as u64,
        stats.observations_published,
        "restarted subscriber"
    );
}
