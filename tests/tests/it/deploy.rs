//! Issue #18, item 3: the tent's deployment as shipped in `config/tent/` and
//! `deploy/systemd/`. The example configurations load (server, agent, every Zenoh file); the
//! plain Zenoh set-up routes (a router from router.json5, the server's and a robot's client
//! files, their endpoints moved to loopback); the systemd units pass `systemd-analyze verify`
//! without a single warning.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::time::Duration;
use zenoh::Wait;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn the_example_configurations_load() {
    let server =
        cartomatic_server::config::ServerConfig::load(&root().join("config/tent/server.toml"))
            .unwrap();
    assert_eq!(server.http.bind, "0.0.0.0:8080");
    assert!(server.ros2.enabled);
    assert_eq!(
        server.failover.role,
        cartomatic_server::failover::Role::Primary
    );
    let standby =
        cartomatic_server::config::ServerConfig::load(&root().join("config/tent/standby.toml"))
            .unwrap();
    assert_eq!(
        standby.failover.role,
        cartomatic_server::failover::Role::Standby
    );
    // The same arena, so the same map.
    assert_eq!(standby.arena, server.arena);
    let agent = robot_agent::node::AgentFile::load(&root().join("config/tent/agent.toml")).unwrap();
    let mut cfg = robot_agent::node::AgentConfig::new("r1");
    agent.apply(&mut cfg);
    assert_eq!(cfg.extrinsic.xyz, [0.10, 0.0, 0.35]);
    let mut json5 = 0;
    for dir in ["config/tent", "config/secure"] {
        for entry in std::fs::read_dir(root().join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "json5") {
                zenoh::Config::from_file(&path)
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                json5 += 1;
            }
        }
    }
    assert!(json5 >= 7, "{json5} Zenoh files");
}

/// `file`'s Zenoh configuration with its endpoints replaced by `key` = `endpoint`.
fn on_loopback(file: &str, key: &str, endpoint: &str) -> zenoh::Config {
    let mut c = zenoh::Config::from_file(root().join("config/tent").join(file)).unwrap();
    c.insert_json5(key, &format!("[\"{endpoint}\"]")).unwrap();
    c
}

#[test]
fn the_tent_router_routes_between_its_clients() {
    let endpoint = format!("tcp/127.0.0.1:{}", cartomatic_tests::free_port());
    let router = zenoh::open(on_loopback("router.json5", "listen/endpoints", &endpoint))
        .wait()
        .unwrap();
    let server = zenoh::open(on_loopback("server.json5", "connect/endpoints", &endpoint))
        .wait()
        .unwrap();
    let robot = zenoh::open(on_loopback("robot.json5", "connect/endpoints", &endpoint))
        .wait()
        .unwrap();
    let sub = server
        .declare_subscriber("cartomatic/v1/robots/r1/observations")
        .wait()
        .unwrap();
    let publisher = robot
        .declare_publisher("cartomatic/v1/robots/r1/observations")
        .wait()
        .unwrap();
    let start = std::time::Instant::now();
    let got = loop {
        publisher.put("{}").wait().unwrap();
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(200)) {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "nothing routed");
    };
    assert_eq!(got.payload().to_bytes().as_ref(), b"{}");
    for s in [robot, server, router] {
        s.close().wait().unwrap();
    }
}

/// The units with their programs moved to what is here: the built `server` and `robot-agent`;
/// zenohd (not built by this repository) stood in for by /usr/bin/env.
fn units_here(dir: &Path) -> Vec<PathBuf> {
    let bins = cartomatic_tests::robot_agent_bin();
    let bin_dir = bins.parent().unwrap();
    std::fs::create_dir_all(dir).unwrap();
    let mut out = Vec::new();
    for entry in std::fs::read_dir(root().join("deploy/systemd")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("/usr/bin/zenohd", "/usr/bin/env")
            .replace(
                "/usr/local/bin/server",
                bin_dir.join("server").to_str().unwrap(),
            )
            .replace(
                "/usr/local/bin/robot-agent",
                bin_dir.join("robot-agent").to_str().unwrap(),
            );
        let to = dir.join(path.file_name().unwrap());
        std::fs::write(&to, text).unwrap();
        out.push(to);
    }
    out.sort();
    out
}

fn verify(units: &[PathBuf]) -> (bool, String) {
    let out = std::process::Command::new("systemd-analyze")
        .arg("verify")
        .args(units)
        .output()
        .expect("systemd-analyze (Debian's systemd package; tests/setup.sh installs it)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

#[test]
fn the_systemd_units_verify_without_a_warning() {
    let dir = std::env::temp_dir().join(format!("cartomatic-units-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let units = units_here(&dir);
    assert_eq!(units.len(), 3, "{units:?}");
    let (ok, text) = verify(&units);
    assert!(
        ok && text.trim().is_empty(),
        "systemd-analyze verify:\n{text}"
    );
    // The check can fail: a misspelt option is reported (systemd exits 0 on it, so the test
    // reads the output).
    let bad = dir.join("bad.service");
    let server = std::fs::read_to_string(&units[1]).unwrap();
    std::fs::write(
        &bad,
        server.replace("ProtectSystem=strict", "ProtectSystem=strikt"),
    )
    .unwrap();
    let (_, text) = verify(&[bad]);
    assert!(
        text.contains("ProtectSystem") || text.contains("protect system"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
