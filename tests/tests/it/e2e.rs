//! The whole system end to end (issue #7): three simulated robot agents and the server, each
//! on its own Zenoh session, on loopback; the fused map scored against the simulator's truth
//! (`cartomatic_tests::assert_outcome`). Agents run unpaced (as fast as frames are processed)
//! over the first 40 s of their trajectories, so each test takes seconds, not minutes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_tests::*;
use std::time::Duration;

/// 40 s of trajectory at 5 frames per second.
const FRAMES: u64 = 200;
const RATE_HZ: f64 = 5.0;
const SETTLE: Duration = Duration::from_secs(30);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_agents_connected_to_the_server() {
    let Scenario {
        model,
        model_file,
        sim,
        truth,
        log,
    } = scenario("direct");
    let port = free_port();
    let server = start_listening_server(&sim, &model_file, &log, port).await;
    let agents = start_agents(&sim, &model, FRAMES, RATE_HZ, true, Duration::ZERO, |_| {
        zenoh(&[], &[endpoint(port)], "peer")
    });
    finish_and_check("direct", server, agents, &truth, SETTLE).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_agents_through_a_zenoh_router() {
    let Scenario {
        model,
        model_file,
        sim,
        truth,
        log,
    } = scenario("router");
    let router_ep = endpoint(free_port());
    let router = zenoh::open(zenoh(std::slice::from_ref(&router_ep), &[], "router"))
        .await
        .unwrap();
    // The server is a peer of the router, the robots its clients: every sample goes through
    // the router.
    let server = start_server(
        &sim,
        &model_file,
        &log,
        zenoh(&[], std::slice::from_ref(&router_ep), "peer"),
    )
    .await;
    assert!(cartomatic_zenoh::loopback::wait_connected(
        server.session(),
        Duration::from_secs(10)
    ));
    let agents = start_agents(&sim, &model, FRAMES, RATE_HZ, true, Duration::ZERO, |_| {
        zenoh(&[], std::slice::from_ref(&router_ep), "client")
    });
    finish_and_check("router", server, agents, &truth, SETTLE).await;
    router.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_server_started_after_the_agents_gets_everything() {
    let Scenario {
        model,
        model_file,
        sim,
        truth,
        log,
    } = scenario("late");
    let port = free_port();
    // The agents publish into their caches before any server exists, and stay online after
    // their last frame, as robots do.
    let agents = start_agents(
        &sim,
        &model,
        FRAMES,
        RATE_HZ,
        true,
        Duration::from_secs(20),
        |_| zenoh_retrying(&[endpoint(port)]),
    );
    tokio::time::sleep(Duration::from_secs(3)).await;
    let server = start_server(
        &sim,
        &model_file,
        &log,
        zenoh(&[endpoint(port)], &[], "peer"),
    )
    .await;
    finish_and_check("server after the agents", server, agents, &truth, SETTLE).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_restarted_during_the_run_loses_nothing() {
    let Scenario {
        model,
        model_file,
        sim,
        truth,
        log,
    } = scenario("restart");
    let port = free_port();
    let server = start_listening_server(&sim, &model_file, &log, port).await;
    let agents = start_agents(
        &sim,
        &model,
        FRAMES,
        RATE_HZ,
        true,
        Duration::from_secs(20),
        |_| zenoh_retrying(&[endpoint(port)]),
    );
    // Mid-stream: stop the server, start it again on the same log folder and port.
    let start = std::time::Instant::now();
    while server.shared.world().counts().fused < 300 && start.elapsed() < SETTLE {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let before = server.shared.world().counts().fused;
    server.shutdown().await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let server = start_server(
        &sim,
        &model_file,
        &log,
        zenoh(&[endpoint(port)], &[], "peer"),
    )
    .await;
    assert!(
        server.replayed.observations >= before,
        "replayed {} of {before} fused before the restart",
        server.replayed.observations
    );
    let published = finish_and_check("server restarted", server, agents, &truth, SETTLE).await;
    assert!(
        before < published,
        "the restart came mid-stream ({before} of {published})"
    );
}

/// Issue #8: the Zenoh link between the robots and the server cut and restored. Every sample
/// goes through a router (the robots are its clients); mid-stream the router is stopped, the
/// robots keep publishing into their caches, and a new router comes up on the same port 1 s
/// later. The server's advanced subscriber recovers the gap from the caches.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_link_cut_and_restored_loses_nothing() {
    let Scenario {
        model,
        model_file,
        sim,
        truth,
        log,
    } = scenario("link-cut");
    let router_ep = endpoint(free_port());
    let router_cfg = || zenoh(std::slice::from_ref(&router_ep), &[], "router");
    let router = zenoh::open(router_cfg()).await.unwrap();
    let server = start_server(
        &sim,
        &model_file,
        &log,
        zenoh_retrying(std::slice::from_ref(&router_ep)),
    )
    .await;
    assert!(cartomatic_zenoh::loopback::wait_connected(
        server.session(),
        Duration::from_secs(10)
    ));
    let agents = start_agents(
        &sim,
        &model,
        FRAMES,
        RATE_HZ,
        true,
        Duration::from_secs(20),
        |_| zenoh_retrying_as(std::slice::from_ref(&router_ep), "client"),
    );
    let start = std::time::Instant::now();
    while server.shared.world().counts().fused < 300 && start.elapsed() < SETTLE {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let before = server.shared.world().counts().fused;
    router.close().await.unwrap();
    drop(router);
    tokio::time::sleep(Duration::from_secs(1)).await;
    let router = zenoh::open(router_cfg()).await.unwrap();
    let published = finish_and_check("link cut and restored", server, agents, &truth, SETTLE).await;
    assert!(
        before < published,
        "the cut came mid-stream ({before} of {published})"
    );
    router.close().await.unwrap();
}
