//! The crate map's rules (ARCHITECTURE.md), checked on Cargo's own resolved graph
//! (`cargo metadata`): the pure crates depend on no async or network crate, and the server
//! library on none of the perception, classifier, simulator, agent or demo crates. Normal
//! dependencies only: a dev-dependency (a test that trains a real model) links nothing into
//! the program.

use std::collections::{BTreeMap, BTreeSet};

/// The pure stages: no network, no async runtime, no HTTP.
const PURE: [&str; 6] = [
    "cartomatic-proto",
    "cartomatic-perception",
    "cartomatic-classify",
    "cartomatic-sim",
    "cartomatic-fusion",
    "cartomatic-ros",
];

/// Crates that do network or async I/O.
const ASYNC_OR_NETWORK: [&str; 13] = [
    "tokio",
    "mio",
    "zenoh",
    "zenoh-ext",
    "axum",
    "hyper",
    "tower",
    "ureq",
    "quinn",
    "async-std",
    "socket2",
    "futures-executor",
    "cartomatic-zenoh",
];

/// Package name → names of its normal dependencies (direct), over the whole workspace graph.
fn normal_graph() -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--locked"])
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let name_of: BTreeMap<&str, &str> = v["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p["name"].as_str().unwrap()))
        .collect();
    let mut graph = BTreeMap::new();
    for node in v["resolve"]["nodes"].as_array().unwrap() {
        let deps = node["deps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k["kind"].is_null())
            })
            .map(|d| name_of[d["pkg"].as_str().unwrap()].to_owned())
            .collect();
        graph.insert(name_of[node["id"].as_str().unwrap()].to_owned(), deps);
    }
    graph
}

/// Every package `root` links (normal dependencies, transitively), `root` excluded.
fn closure(graph: &BTreeMap<String, BTreeSet<String>>, root: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo: Vec<&str> = graph[root].iter().map(String::as_str).collect();
    while let Some(p) = todo.pop() {
        if seen.insert(p.to_owned()) {
            todo.extend(graph[p].iter().map(String::as_str));
        }
    }
    seen
}

#[test]
fn the_pure_crates_link_no_async_or_network_crate() {
    let graph = normal_graph();
    // The check sees what it looks for: the server's runtime links them all.
    let server = closure(&graph, "cartomatic-server");
    for n in ["tokio", "mio", "zenoh", "axum", "hyper", "cartomatic-zenoh"] {
        assert!(server.contains(n), "cartomatic-server should link {n}");
    }
    for krate in PURE {
        let links = closure(&graph, krate);
        let bad: Vec<&&str> = ASYNC_OR_NETWORK
            .iter()
            .filter(|n| links.contains(**n))
            .collect();
        assert!(bad.is_empty(), "{krate} links {bad:?}");
    }
}

#[test]
fn the_server_library_links_no_perception_classifier_simulator_or_agent() {
    let graph = normal_graph();
    let links = closure(&graph, "cartomatic-server");
    for other in [
        "cartomatic-perception",
        "cartomatic-classify",
        "cartomatic-sim",
        "robot-agent",
        "cartomatic-demo",
    ] {
        assert!(!links.contains(other), "cartomatic-server links {other}");
    }
    assert!(links.contains("cartomatic-fusion"));
    let agent = closure(&graph, "robot-agent");
    for other in ["cartomatic-server", "cartomatic-fusion", "cartomatic-demo"] {
        assert!(!agent.contains(other), "robot-agent links {other}");
    }
}

#[test]
fn zenoh_has_only_the_transports_the_project_uses() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["tree", "--locked", "-e", "normal", "-p", "cartomatic-zenoh"])
        .args(["--prefix", "none", "--format", "{p}"])
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8_lossy(&out.stdout);
    for unused in [
        "zenoh-link-quic",
        "zenoh-link-ws",
        "zenoh-link-unixsock_stream",
        "quinn",
        "tokio-tungstenite",
        "rsa",
    ] {
        assert!(
            !tree.lines().any(|l| l.split(' ').next() == Some(unused)),
            "{unused} is built"
        );
    }
    assert!(tree.lines().any(|l| l.starts_with("zenoh-link-tls ")));
}
