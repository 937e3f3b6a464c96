//! Issue #19, item 2: an agent that knows the floor plan corrects its drifting localisation
//! against the walls it sees (`--floorplan`), and places its objects with the corrected pose.

use crate::common;
use cartomatic_perception::relocalise::RelocaliseConfig;
use cartomatic_sim::{SimConfig, Simulation};
use robot_agent::node::{AgentConfig, FrameProcessor};
use std::process::Command;

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("cartomatic-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn hard_arena() -> Simulation {
    let mut cfg = SimConfig::hard(3);
    cfg.arena.objects = 60;
    Simulation::new(23, &cfg)
}

/// Mean distance from robot r1's observations to the nearest true object (those within
/// 0.5 m), over 20 s of the hard arena.
fn placement_error(sim: &Simulation, relocalise: bool) -> (f64, usize) {
    let mut config = AgentConfig::new("r1");
    if relocalise {
        config.relocalise = Some((RelocaliseConfig::default(), sim.arena.floor_plan()));
    }
    let mut p = FrameProcessor::new(common::sim_model(), &config).unwrap();
    let mut renderer = cartomatic_sim::Renderer::default();
    let (mut sum, mut n) = (0.0, 0);
    for k in 0..40u64 {
        let t = k as f32 * 0.5;
        let f = sim.frame_with(&mut renderer, 0, t);
        let q = f.reported_pose;
        let pose = [f64::from(q.x), f64::from(q.y), f64::from(q.yaw)];
        let stamp = k * 500_000_000;
        for (o, _) in p.process(&f.cloud, "r1", k, stamp, pose) {
            let d = sim
                .arena
                .objects
                .iter()
                .map(|t| {
                    (f64::from(t.xy[0]) - o.position[0]).hypot(f64::from(t.xy[1]) - o.position[1])
                })
                .fold(f64::INFINITY, f64::min);
            if d < 0.5 {
                sum += d;
                n += 1;
            }
        }
    }
    (sum / n.max(1) as f64, n)
}

#[test]
fn with_the_floor_plan_the_agent_places_its_objects_nearer_the_truth() {
    let sim = hard_arena();
    let (raw, n_raw) = placement_error(&sim, false);
    let (fixed, n_fixed) = placement_error(&sim, true);
    eprintln!(
        "mean distance to the true object: {raw:.3} m ({n_raw} views) → {fixed:.3} m ({n_fixed})"
    );
    assert!(n_raw > 50 && n_fixed > 50, "{n_raw} {n_fixed}");
    assert!(fixed < 0.7 * raw, "{raw:.3} → {fixed:.3}");
}

#[test]
fn the_agent_binary_takes_a_floor_plan_and_refuses_a_bad_one() {
    let dir = temp_dir("floorplan");
    let model = dir.join("model.json");
    common::sim_model().save(&model).unwrap();
    let plan = dir.join("arena.json");
    std::fs::write(
        &plan,
        serde_json::to_vec(&hard_arena().arena.ground_truth()).unwrap(),
    )
    .unwrap();
    let endpoint = common::loopback_endpoint(); // nothing listens there
    let run = |extra: &[&std::ffi::OsStr]| {
        Command::new(env!("CARGO_BIN_EXE_robot-agent"))
            .args(["run", "--robot-id", "r1", "--sim-hard", "--sim-robots", "3"])
            .args([
                "--sim-objects",
                "60",
                "--seed",
                "23",
                "--frames",
                "10",
                "--unpaced",
            ])
            .args(["--connect", &endpoint, "--model"])
            .arg(&model)
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&["--floorplan".as_ref(), plan.as_os_str()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(stats["frames_processed"], 10);
    assert!(
        stats["frames_relocalised"].as_u64().unwrap() >= 5,
        "{stats}"
    );
    assert_eq!(
        stats["pose_correction"].as_array().map(Vec::len),
        Some(3),
        "{stats}"
    );
    // Without a floor plan nothing is corrected.
    let out = run(&[]);
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(stats["frames_relocalised"], 0);
    assert!(stats.get("pose_correction").is_none(), "{stats}");
    // A floor plan that is not one, and a [relocalise] table out of range, stop it at start.
    let bad = dir.join("bad.json");
    std::fs::write(&bad, br#"{"walls": [{"from": [0, 0]}]}"#).unwrap();
    let out = run(&["--floorplan".as_ref(), bad.as_os_str()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("floor plan") && err.contains("bad.json"),
        "{err}"
    );
    let toml = dir.join("agent.toml");
    std::fs::write(&toml, "[relocalise]\ngate_m = -1.0\n").unwrap();
    let out = run(&[
        "--floorplan".as_ref(),
        plan.as_os_str(),
        "--config".as_ref(),
        toml.as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("relocalise.gate_m"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
