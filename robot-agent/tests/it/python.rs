//! Issue #5, interoperability with clients nobody here wrote: the Python `eclipse-zenoh` package
//! subscribes to an agent's observations and decodes every one, and the agent's recording opens
//! in the Python `mcap` reader with every frame, pose and observation, the frames
//! (`foxglove.PointCloud`) and transforms checked by Foxglove's own protobuf classes
//! (`tests/python/check_mcap.py`). Then the recording is replayed (`Source::Recording`) and
//! gives the same observations again.
//!
//! The Python venv comes from `tests/python/setup-venv.sh` (`.ci/run` runs it); `CARTOMATIC_PY`
//! overrides the interpreter.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_sim::{SimConfig, Simulation};
use cartomatic_zenoh::ZenohArgs;
use robot_agent::node::{AgentConfig, Source, run_agent};
use robot_agent::record::Recording;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};
use zenoh::Wait;

use common::{python, script};

#[test]
fn python_zenoh_client_and_mcap_reader_read_what_the_agent_sends_and_records() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut child = Command::new(python())
        .arg(script("zenoh_subscriber.py"))
        .args([endpoint.as_str(), "60"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap().trim(), "READY");

    let session = ZenohArgs {
        connect: vec![endpoint],
        ..ZenohArgs::default()
    }
    .open()
    .unwrap();
    let t = Instant::now();
    while session.info().peers_zid().wait().next().is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(15),
            "no connection to the Python client"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));

    let dir = std::env::temp_dir().join(format!("cartomatic-py-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let recording = dir.join("run.mcap");
    let mut config = AgentConfig::new("r4");
    config.unpaced = true;
    config.max_frames = Some(8);
    config.rate_hz = 2.0;
    config.record = Some(recording.clone());
    let sim = Simulation::new(2, &SimConfig::default());
    let source = Source::Sim {
        sim: Box::new(sim),
        robot: 3,
        start_s: 12.0,
    };
    let stats = run_agent(
        &session,
        common::sim_model(),
        source,
        &config,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    assert!(stats.observations_published >= 5, "{stats:?}");
    std::thread::sleep(Duration::from_millis(800));
    drop(session);
    // The client stops at its deadline or when killed; ask it to stop now.
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let summary = lines.next().map(|l| l.unwrap()).unwrap_or_default();
    let _ = child.wait();
    let doc: serde_json::Value =
        serde_json::from_str(&summary).unwrap_or_else(|e| panic!("{e}: {summary:?}"));
    eprintln!("python eclipse-zenoh: {doc}");
    assert_eq!(doc["decoded"].as_u64(), Some(stats.observations_published));
    assert_eq!(doc["bad"], 0);
    assert_eq!(doc["robots"], serde_json::json!(["r4"]));

    // Every message checked by a schema nobody here wrote: the frames and transforms by
    // Foxglove's own protobuf classes (foxglove-schemas-protobuf), through the Python `mcap`
    // reader.
    let out = Command::new(python())
        .arg(script("check_mcap.py"))
        .arg(&recording)
        .output()
        .unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    eprintln!("check_mcap.py: {doc}");
    assert!(out.status.success(), "{doc}");
    assert_eq!(doc["error_count"], 0, "{doc}");
    assert_eq!(doc["messages"]["/frames"], 8);
    assert_eq!(doc["messages"]["/tf"], 16);
    assert_eq!(
        doc["messages"]["/observations"].as_u64(),
        Some(stats.observations_published)
    );
    assert_eq!(doc["checked"]["foxglove.PointCloud"], 8);
    assert_eq!(doc["checked"]["foxglove.FrameTransform"], 16);
    assert_eq!(
        doc["checked"]["cartomatic.Observation"].as_u64(),
        Some(stats.observations_published)
    );
    let frames = &doc["stats"]["/frames"];
    assert_eq!(frames["frame_ids"], serde_json::json!(["r4/camera"]));
    assert_eq!(
        frames["fields"],
        // The simulator labels each point with its object (ground truth).
        serde_json::json!(["x,y,z,red,green,blue,alpha,label"])
    );
    assert!(
        frames["points"]
            .as_array()
            .unwrap()
            .iter()
            .all(|n| n.as_u64().unwrap() > 1000),
        "{frames}"
    );
    assert_eq!(
        doc["stats"]["/tf"]["children"],
        serde_json::json!(["map>r4/base_link", "r4/base_link>r4/camera"])
    );

    // Replay: the recording through the agent again gives the same observations.
    let original = Recording::read(&recording).unwrap();
    assert_eq!((original.frames.len(), original.bad_messages), (8, 0));
    let replay_file = dir.join("replay.mcap");
    let mut replay = config.clone();
    replay.record = Some(replay_file.clone());
    let session = ZenohArgs::default().open().unwrap();
    let again = run_agent(
        &session,
        common::sim_model(),
        Source::recording(&recording).unwrap(),
        &replay,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    assert_eq!(again.observations_published, stats.observations_published);
    let replayed = Recording::read(&replay_file).unwrap();
    let key = |o: &cartomatic_proto::Observation| {
        (
            o.frame_seq,
            o.object_index,
            o.position.map(|v| (v * 1e6).round() as i64),
        )
    };
    let a: Vec<_> = original.observations.iter().map(key).collect();
    let b: Vec<_> = replayed.observations.iter().map(key).collect();
    assert_eq!(a, b, "the replay gives the same observations");
    std::fs::remove_dir_all(&dir).ok();
}
