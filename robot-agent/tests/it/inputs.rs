//! Issue #5, the agent against bad input and a bad network: a corrupt PCD frame and a missing or
//! NaN pose are counted and the agent carries on; a model for other features is refused at start
//! with a clear message; an unreachable router does not stop it; when processing falls behind
//! the source, frames are dropped and counted; the status reports it all.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_proto::{RobotStatus, keys};
use cartomatic_sim::{SimConfig, Simulation};
use cartomatic_zenoh::ZenohArgs;
use robot_agent::node::{AgentConfig, FrameProcessor, Source, run_agent};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;
use zenoh::Wait;

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("cartomatic-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn corrupt_frames_and_bad_poses_are_counted_and_the_agent_carries_on() {
    let dir = temp_dir("pcd-source");
    let sim = Simulation::new(4, &SimConfig::default());
    let mut poses = String::from("stamp_ns,x,y,z,qx,qy,qz,qw\n");
    for k in 0..5u64 {
        let f = sim.frame(0, 10.0 + k as f32);
        let path = dir.join(format!("frame_{k:03}.pcd"));
        cartomatic_perception::io::write_pcd(&path, &f.cloud).unwrap();
        let (s, c) = (
            (f.reported_pose.yaw / 2.0).sin(),
            (f.reported_pose.yaw / 2.0).cos(),
        );
        if k == 3 {
            poses.push_str(&format!(
                "{},NaN,{},0,0,0,{s},{c}\n",
                k * 100_000_000,
                f.reported_pose.y
            ));
        } else {
            poses.push_str(&format!(
                "{},{},{},0,0,0,{s},{c}\n",
                k * 100_000_000,
                f.reported_pose.x,
                f.reported_pose.y
            ));
        }
    }
    // Frame 1 is cut short.
    let bytes = std::fs::read(dir.join("frame_001.pcd")).unwrap();
    std::fs::write(dir.join("frame_001.pcd"), &bytes[..bytes.len() / 3]).unwrap();
    std::fs::write(dir.join("poses.csv"), poses).unwrap();

    let session = ZenohArgs::default().open().unwrap();
    let mut config = AgentConfig::new("r1");
    config.unpaced = true;
    let source = Source::pcd_folder(&dir).unwrap();
    let stats = run_agent(
        &session,
        common::sim_model(),
        source,
        &config,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    eprintln!("{stats:?}");
    assert_eq!(stats.errors.get("bad_frame"), Some(&1));
    assert_eq!(stats.errors.get("bad_pose"), Some(&1));
    assert_eq!(
        stats.frames_processed, 4,
        "the good frames and the one without a pose"
    );
    assert!(stats.observations_published > 0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_model_for_other_features_is_refused_at_start() {
    use cartomatic_classify::model::{ClassifierSpec, Model};
    use cartomatic_classify::{Dataset, FeatureSets};
    let iris = Dataset::load_csv(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/tabular/iris_train.csv"
    )))
    .unwrap();
    let spec = ClassifierSpec::parse("classomatic", &[]).unwrap();
    let model = Model::train(&iris, &spec, &FeatureSets::default_for(4), 0, 0, |_, _| {}).unwrap();
    let e = FrameProcessor::new(model.clone(), &AgentConfig::new("r1"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("takes 4 features"), "{e}");
    // The binary exits with the message.
    let dir = temp_dir("bad-model");
    let path = dir.join("iris.json");
    model.save(&path).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_robot-agent"))
        .args(["run", "--robot-id", "r1", "--frames", "2", "--model"])
        .arg(&path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("takes 4 features"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unreachable_router_does_not_stop_the_agent() {
    let dir = temp_dir("unreachable");
    let model = dir.join("model.json");
    common::sim_model().save(&model).unwrap();
    let endpoint = common::loopback_endpoint(); // nothing listens there
    let out = Command::new(env!("CARGO_BIN_EXE_robot-agent"))
        .args([
            "run",
            "--robot-id",
            "r5",
            "--frames",
            "4",
            "--rate",
            "20",
            "--connect",
            &endpoint,
            "--model",
        ])
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        stats["frames_processed"].as_u64().unwrap() + stats["frames_dropped"].as_u64().unwrap(),
        4
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn frames_are_dropped_not_queued_and_the_status_says_so() {
    let (listener, agent_session) = common::connected_pair();
    let status = listener
        .declare_subscriber(keys::ALL_STATUS)
        .wait()
        .unwrap();
    let alive = listener
        .liveliness()
        .declare_subscriber(keys::ALL_ALIVE)
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    // 100 Hz asked; a frame costs more than 10 ms to render and process on one core.
    let mut config = AgentConfig::new("r6");
    config.rate_hz = 100.0;
    config.max_frames = Some(120);
    config.status_period = Duration::from_millis(300);
    let source = Source::Sim {
        sim: Box::new(Simulation::new(5, &SimConfig::default())),
        robot: 5,
        start_s: 5.0,
    };
    let stats = run_agent(
        &agent_session,
        common::sim_model(),
        source,
        &config,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    assert!(stats.frames_dropped > 0, "{stats:?}");
    assert!(stats.frames_processed + stats.frames_dropped >= 120);
    let mut last: Option<RobotStatus> = None;
    while let Ok(Some(s)) = status.recv_timeout(Duration::from_millis(500)) {
        last = Some(serde_json::from_slice(&s.payload().to_bytes()).unwrap());
    }
    let last = last.expect("status messages");
    assert_eq!(last.robot_id, "r6");
    assert_eq!(
        (last.frames_processed, last.frames_dropped),
        (stats.frames_processed, stats.frames_dropped)
    );
    assert!(last.processing_ms_p50 > 0.0 && last.processing_ms_p99 >= last.processing_ms_p50);
    assert!(last.pose.is_some());
    // The liveliness token came (PUT) and went (DELETE) with the run.
    let mut kinds = Vec::new();
    while let Ok(Some(s)) = alive.recv_timeout(Duration::from_millis(300)) {
        kinds.push(s.kind());
    }
    assert_eq!(
        kinds.first(),
        Some(&zenoh::sample::SampleKind::Put),
        "{kinds:?}"
    );
    assert_eq!(
        kinds.last(),
        Some(&zenoh::sample::SampleKind::Delete),
        "{kinds:?}"
    );
}

#[test]
fn a_zenoh_json5_file_configures_the_session() {
    let dir = temp_dir("zenoh-config");
    let endpoint = common::loopback_endpoint();
    let file = dir.join("listener.json5");
    std::fs::write(
        &file,
        format!(
            "// Zenoh's own format, comments allowed\n{{\n  mode: \"peer\",\n  listen: {{ endpoints: [\"{endpoint}\"] }},\n  scouting: {{ multicast: {{ enabled: false }} }},\n}}\n"
        ),
    )
    .unwrap();
    let listener = ZenohArgs {
        zenoh_config: Some(file),
        ..ZenohArgs::default()
    }
    .open()
    .unwrap();
    let connector = ZenohArgs {
        connect: vec![endpoint],
        ..ZenohArgs::default()
    }
    .open()
    .unwrap();
    common::wait_connected(&connector);
    common::wait_connected(&listener);
    let bad = dir.join("bad.json5");
    std::fs::write(&bad, "{ mode: ").unwrap();
    let e = ZenohArgs {
        zenoh_config: Some(bad),
        ..ZenohArgs::default()
    }
    .config()
    .unwrap_err()
    .to_string();
    assert!(e.contains("bad.json5"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ctrl_c_stops_the_agent_cleanly() {
    let dir = temp_dir("ctrl-c");
    let model = dir.join("model.json");
    common::sim_model().save(&model).unwrap();
    let recording = dir.join("run.mcap");
    let child = Command::new(env!("CARGO_BIN_EXE_robot-agent"))
        .args(["run", "--robot-id", "r7", "--rate", "5", "--model"])
        .arg(&model)
        .arg("--record")
        .arg(&recording)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(3));
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(stats["frames_processed"].as_u64().unwrap() >= 3, "{stats}");
    // The recording was finished: it reads back whole.
    let r = robot_agent::record::Recording::read(&recording).unwrap();
    assert_eq!(
        r.frames.len() as u64,
        stats["frames_processed"].as_u64().unwrap()
    );
    assert_eq!(r.bad_messages, 0);
    std::fs::remove_dir_all(&dir).ok();
}
