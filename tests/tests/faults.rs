//! Agent faults (issue #8): a robot's agent process killed (SIGKILL) mid-stream and started
//! again, as a robot that reboots. The restarted agent numbers its frames from 0 again; every
//! observation it publishes must be fused (not taken for a repeat of the dead run's frames),
//! what reached the server before the kill stays, and the map is as good as ever.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_server::demo;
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
