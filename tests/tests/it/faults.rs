//! Agent faults (issue #8): a robot's agent process killed (SIGKILL) mid-stream and started
//! again, as a robot that reboots. The restarted agent numbers its frames from 0 again; every
//! observation it publishes must be fused (not taken for a repeat of the dead run's frames),
//! what reached the server before the kill stays, and the map is as good as ever.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_demo::demo;
use cartomatic_tests::*;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const FRAMES: u64 = 200;
const RATE_HZ: f64 = 5.0;
/// r1 is killed once the server has fused this many of its observations.
const KILL_AFTER: u64 = 120;

fn agent_command(model_file: &std::path::Path, port: u16, frames: u64) -> Command {
    let mut c = Command::new(robot_agent_bin());
    c.args(["run", "--robot-id", "r1", "--source", "sim"])
        .args(["--seed", &SEED.to_string()])
        .args(["--sim-robots", &ROBOTS.to_string(), "--sim-objects", "30"])
        .arg("--model")
        .arg(model_file)
        .args(["--frames", &frames.to_string(), "--unpaced"])
        .args(["--connect", &endpoint(port)])
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    c
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_agent_killed_and_restarted_loses_nothing_it_had_sent() {
    let Scenario {
        model,
        model_file,
        sim,
        truth,
        log,
    } = scenario("agent-kill");
    let port = free_port();
    let server = start_listening_server(&sim, &model_file, &log, port).await;
    // r2 and r3 run in this process throughout; r1 is a robot-agent process.
    let others: Vec<_> = (1..ROBOTS)
        .map(|r| {
            demo::spawn_agent(
                &sim,
                r,
                &model,
                zenoh(&[], &[endpoint(port)], "peer"),
                RATE_HZ,
                FRAMES,
                true,
                Duration::ZERO,
                Duration::ZERO,
            )
            .unwrap()
        })
        .collect();
    let mut first = agent_command(&model_file, port, FRAMES).spawn().unwrap();
    let r1_fused = |server: &cartomatic_server::app::Running| {
        server
            .shared
            .world()
            .robots()
            .iter()
            .find(|r| r.robot_id == "r1")
            .map_or(0, |r| r.observations)
    };
    let start = Instant::now();
    while r1_fused(&server) < KILL_AFTER {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "r1 never reached {KILL_AFTER} fused observations"
        );
        assert!(
            first.try_wait().unwrap().is_none(),
            "r1 ended before the kill"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    first.kill().unwrap(); // SIGKILL
    first.wait().unwrap();
    let at_kill = r1_fused(&server);
    println!("r1 killed with {at_kill} observations fused");
    // The robot reboots: a new process, frames from 0 again, the same trajectory (its first
    // half, to keep the test short).
    let second = agent_command(&model_file, port, FRAMES / 2)
        .spawn()
        .unwrap();
    let out = tokio::task::spawn_blocking(move || second.wait_with_output())
        .await
        .unwrap()
        .unwrap();
    assert!(
        out.status.success(),
        "restarted r1 failed: {:?}",
        out.status
    );
    let stats: serde_json::Value = serde_json::from_slice(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .last()
            .unwrap_or_default()
            .as_bytes(),
    )
    .unwrap();
    let second_published = stats["observations_published"].as_u64().unwrap();
    let others_published = join_agents(others).await;
    // Settle: everything the live agents published, and the first run's remainder in flight.
    let start = Instant::now();
    let mut last = (0, Instant::now());
    loop {
        let c = server.shared.world().counts();
        let n = c.fused + c.on_wall;
        if n != last.0 {
            last = (n, Instant::now());
        }
        if (n >= others_published + second_published + at_kill
            && last.1.elapsed() > Duration::from_secs(2))
            || start.elapsed() > Duration::from_secs(60)
        {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let counts = server.shared.world().counts();
    // Duplicates are normal traffic here (a new publisher's cache is fetched while its live
    // samples arrive); what matters is that none of the restarted run's observations is taken
    // for one, which the log count below shows. Nothing may be refused as stale.
    assert_eq!(counts.stale, 0, "nothing refused as stale");
    assert_outcome("agent kill", &score_of(&server, &truth));
    server.shutdown().await;

    let logged = LogCount::of(&log);
    let sessions = logged.sessions("r1");
    assert_eq!(sessions.len(), 2, "two runs of r1 in the log: {sessions:?}");
    assert!(
        sessions.iter().all(|&s| s != 0),
        "sessions drawn: {sessions:?}"
    );
    let per_run: Vec<u64> = sessions
        .iter()
        .map(|&s| logged.accounted("r1", s))
        .collect();
    println!(
        "r1 runs {sessions:?}: {per_run:?} logged; restarted run published {second_published}"
    );
    // Which session is the second run: the one whose count is what it published.
    assert!(
        per_run.contains(&second_published),
        "every observation of the restarted r1 fused or refused as a wall piece: \
         {per_run:?} logged, {second_published} published"
    );
    assert!(
        per_run
            .iter()
            .all(|&n| n >= KILL_AFTER.min(second_published)),
        "what reached the server before the kill stays: {per_run:?}"
    );
    let logged_ref = &logged;
    let others_logged: u64 = ["r2", "r3"]
        .iter()
        .flat_map(|r| {
            logged_ref
                .sessions(r)
                .into_iter()
                .map(move |s| logged_ref.accounted(r, s))
        })
        .sum();
    assert_eq!(others_logged, others_published, "r2 and r3 all logged");
    assert!(
        logged.ids.values().all(|&n| n == 1),
        "every observation logged exactly once"
    );
}

/// The demo arena's server listening on `port`, without the start-up re-sync (whose fresh
/// subscriber would fetch the caches by itself) and without replay.
async fn server_without_resync(
    sim: &cartomatic_sim::Simulation,
    log: &std::path::Path,
    model_file: &std::path::Path,
    port: u16,
) -> cartomatic_server::app::Running {
    let mut config = demo::server_config(sim, "127.0.0.1:0", log, model_file);
    config.ingest.resync_window_s = 0;
    cartomatic_server::app::start(cartomatic_server::app::ServeOptions {
        config,
        zenoh: zenoh(&[endpoint(port)], &[], "peer"),
        replay: false,
        log: true,
        walls: Some(sim.arena.floor_plan()),
    })
    .await
    .unwrap()
}

/// Observations lost without Zenoh noticing are fetched again from the robot's publication
/// cache, found by the loss audit.
///
/// r1's observations are first captured by a plain subscriber (its agent talks to a collector,
/// not the server). A "robot" session then republishes them through an advanced publisher
/// whose samples never leave its session (`Locality::SessionLocal`) and which sends no
/// heartbeat, so the server's subscriber neither receives them nor knows it missed them;
/// only the cache, which answers remote queries, holds them. The robot's status reports then
/// say how many it published: the server's audit must see the shortfall and refetch the
/// robot's caches by itself, bringing in every one. A refetch of the publisher's cache (what
/// the server runs on each miss Zenoh reports) then adds nothing: all duplicates.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn observations_lost_silently_are_refetched_from_the_robot_cache() {
    use cartomatic_proto::{RobotStatus, keys};
    use cartomatic_server::service::Refetch;
    use zenoh::Wait;
    use zenoh_ext::{AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};
    let Scenario {
        model,
        model_file,
        sim,
        log,
        ..
    } = scenario("gap");
    // r1's observations, captured.
    let collector_port = free_port();
    let collector = zenoh::open(zenoh(&[endpoint(collector_port)], &[], "peer"))
        .await
        .unwrap();
    let captured = std::sync::Arc::new(std::sync::Mutex::new(Vec::<Vec<u8>>::new()));
    let sink = std::sync::Arc::clone(&captured);
    let _sub = collector
        .declare_subscriber(keys::ALL_OBSERVATIONS)
        .callback(move |s| {
            sink.lock()
                .unwrap()
                .push(s.payload().to_bytes().into_owned())
        })
        .await
        .unwrap();
    let agent = demo::spawn_agent(
        &sim,
        0,
        &model,
        zenoh(&[], &[endpoint(collector_port)], "peer"),
        RATE_HZ,
        60,
        true,
        Duration::from_millis(500),
        Duration::from_millis(500),
    )
    .unwrap();
    join_agents(vec![agent]).await;
    let payloads = std::mem::take(&mut *captured.lock().unwrap());
    let n = payloads.len() as u64;
    assert!(n >= 20, "only {n} observations captured");

    let port = free_port();
    // Without the start-up re-sync, whose fresh subscriber would fetch the cache by itself.
    let server = server_without_resync(&sim, &log, &model_file, port).await;
    let robot = zenoh::open(zenoh(&[], &[endpoint(port)], "peer"))
        .await
        .unwrap();
    assert!(cartomatic_zenoh::loopback::wait_connected(
        server.session(),
        Duration::from_secs(10)
    ));
    let publisher = robot
        .declare_publisher(keys::observations("r1").unwrap())
        .cache(CacheConfig::default().max_samples(10_000))
        // Sequence numbers, but no heartbeat.
        .sample_miss_detection(MissDetectionConfig::default())
        .allowed_destination(zenoh::sample::Locality::SessionLocal)
        .wait()
        .unwrap();
    for p in payloads {
        publisher.put(p).wait().unwrap();
    }
    tokio::time::sleep(Duration::from_secs(2)).await;
    let c = server.shared.world().counts();
    assert_eq!(
        c.fused + c.on_wall,
        0,
        "the samples stayed in the robot's session"
    );
    assert_eq!(server.shared.metrics.cache_refetches.get(), 0);

    // Status reports every 0.5 s, as the agent sends them (it sends one a second).
    let status = robot
        .declare_publisher(keys::status("r1").unwrap())
        .await
        .unwrap();
    let start = Instant::now();
    let (mut fused, mut on_wall) = (0, 0);
    while fused + on_wall < n && start.elapsed() < Duration::from_secs(30) {
        let report = RobotStatus {
            robot_id: "r1".to_owned(),
            stamp_ns: cartomatic_server::service::now_ns(),
            pose: None,
            frames_processed: 60,
            frames_dropped: 0,
            observations_published: n,
            observations_evicted: 0,
            frame_rate_hz: 5.0,
            processing_ms_p50: 10.0,
            processing_ms_p99: 20.0,
            errors: Default::default(),
            model_id: "test".to_owned(),
            version: "test".to_owned(),
        };
        status
            .put(serde_json::to_vec(&report).unwrap())
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let c = server.shared.world().counts();
        (fused, on_wall) = (c.fused, c.on_wall);
    }
    assert_eq!(
        fused + on_wall,
        n,
        "every cached observation fused or refused as a wall piece (rejected: {})",
        rejected_by_reason(&server)
    );
    let audits = server.shared.metrics.cache_refetches.get();
    assert!(audits >= 1, "the audit asked for the refetch");
    assert_eq!(
        server.shared.metrics.samples_missed.get(),
        0,
        "no miss reported: the publisher sends no heartbeat"
    );

    // The publisher's cache again: everything is a duplicate now.
    let again = server
        .refetch_cache(&Refetch::Publisher(publisher.id()))
        .await
        .unwrap();
    assert_eq!(again, n, "the whole cache came back");
    let start = Instant::now();
    while server.shared.world().counts().duplicates < n && start.elapsed() < Duration::from_secs(20)
    {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let c = server.shared.world().counts();
    assert_eq!((c.fused, c.on_wall), (fused, on_wall));
    assert!(c.duplicates >= n, "{} duplicates", c.duplicates);
    server.shutdown().await;
    let _ = robot.close().await;
    let _ = collector.close().await;
}

/// Issue #16, scenario 10: an outage longer than the agent's publication cache loses
/// observations for good; the audit used to ask for them again every few seconds, for ever
/// (back-off to 5 minutes). The agent now counts what its cache evicted unseen and says so in
/// its status; the server records the loss (`cartomatic_observations_lost_total`) and its loss
/// audit stops asking.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_long_outage_is_recorded_as_lost_and_not_asked_for_again() {
    use robot_agent::node::{AgentConfig, Source, run_agent};
    let Scenario {
        model,
        model_file,
        sim,
        log,
        ..
    } = scenario("long-outage");
    let port = free_port();
    // The agent starts with no server: its observations wait in a cache of 3 (small, so that
    // the outage overflows it even on a loaded machine, whose agent processes few of the
    // outage's 30 frames: 10 went unfilled once, with other jobs running).
    let mut cfg = AgentConfig::new("r1");
    cfg.rate_hz = 10.0;
    cfg.max_frames = Some(80);
    cfg.cache_samples = 3;
    cfg.status_period = Duration::from_millis(500);
    let source = Source::Sim {
        sim: Box::new(sim.clone()),
        robot: 0,
        start_s: 0.0,
    };
    let agent_zenoh = zenoh_retrying(&[endpoint(port)]);
    let agent_model = model.clone();
    let agent = std::thread::spawn(move || {
        let session = zenoh::Wait::wait(zenoh::open(agent_zenoh)).unwrap();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stats = run_agent(&session, agent_model, source, &cfg, stop).unwrap();
        // Online a while after its last frame: statuses keep coming from the last report.
        std::thread::sleep(Duration::from_millis(500));
        let _ = zenoh::Wait::wait(session.close());
        stats
    });
    // The outage: the server comes up 3 s (30 frames) later.
    tokio::time::sleep(Duration::from_secs(3)).await;
    let server = server_without_resync(&sim, &log, &model_file, port).await;
    let stats = tokio::task::spawn_blocking(move || agent.join().unwrap())
        .await
        .unwrap();
    // A status report per 0.5 s reached the server for the last 5 s: enough for the audit to
    // have asked twice (2 s, then 4 s back-off) had it taken the loss for a gap.
    let m = &server.shared.metrics;
    eprintln!(
        "published {}, evicted unseen {}; server: lost {}, audit refetches {}, fused {}",
        stats.observations_published,
        stats.observations_evicted,
        m.observations_lost.get(),
        m.audit_refetches.get(),
        server.shared.world().counts().fused,
    );
    assert!(stats.observations_evicted > 0, "{stats:?}");
    assert_eq!(m.observations_lost.get(), stats.observations_evicted);
    assert_eq!(
        m.audit_refetches.get(),
        0,
        "the audit did not ask for the lost"
    );
    // Everything else arrived. The one observation put at the instant the server appeared may
    // have reached it live, or not: the agent counts it lost in doubt (RELIABILITY.md), so the
    // count may exceed the loss by that one, never fall short of it.
    let c = server.shared.world().counts();
    let recoverable = stats.observations_published - stats.observations_evicted;
    let arrived = c.fused + c.on_wall;
    assert!(
        (recoverable..=recoverable + 1).contains(&arrived),
        "{arrived} arrived of {} published, {} counted evicted",
        stats.observations_published,
        stats.observations_evicted
    );
    server.shutdown().await;
}
