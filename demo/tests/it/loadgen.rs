//! The load benchmark's tool (`cartomatic-loadgen`, bench/load.sh) end to end on loopback: a
//! sink receives every observation a raw and an advanced publisher put, the payloads decode as
//! `Observation`s, and the HTTP poller and the counter watcher work against a tiny HTTP server.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::process::{Child, Command, Output, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

const LOADGEN: &str = env!("CARGO_BIN_EXE_cartomatic-loadgen");

fn free_port() -> u16 {
    cartomatic_zenoh::loopback::free_port().unwrap()
}

/// The JSON summary line a command printed.
fn summary(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_else(|| {
        panic!(
            "no summary; stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    serde_json::from_str(line).unwrap()
}

/// Starts a sink on `endpoint` and waits until it subscribes.
fn start_sink(endpoint: &str, expect: u64) -> Child {
    let mut sink = Command::new(LOADGEN)
        .args(["sink", "--listen", endpoint, "--check", "--timeout", "60"])
        .args(["--expect", &expect.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = sink.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut lines = BufReader::new(stderr).lines();
        for line in lines.by_ref().map_while(Result::ok) {
            if line.contains("sink ready") {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(30))
        .expect("the sink did not get ready");
    sink
}

fn sink_and_publish(raw: bool) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let n = 2000u64;
    let sink = start_sink(&endpoint, n);
    let mut publish = Command::new(LOADGEN);
    publish.args(["publish", "--connect", &endpoint, "--count", &n.to_string()]);
    publish.args(["--robots", "10", "--objects", "50", "--sessions", "2"]);
    publish.args(["--linger-ms", "300", "--settle-ms", "200"]);
    if raw {
        publish.arg("--raw");
    }
    let published = publish.output().unwrap();
    assert!(
        published.status.success(),
        "{}",
        String::from_utf8_lossy(&published.stderr)
    );
    let p = summary(&published);
    assert_eq!(p["published"], n);
    assert_eq!(p["errors"], 0);
    assert_eq!(p["mode"], if raw { "raw" } else { "advanced" });

    let received = sink.wait_with_output().unwrap();
    assert!(received.status.success(), "sink failed: {:?}", received);
    let s = summary(&received);
    assert_eq!(s["received"], n);
    assert_eq!(s["invalid"], 0);
    assert_eq!(s["robots"], 10);
    assert_eq!(s["bytes"], p["bytes"]);
}

#[test]
fn sink_receives_every_raw_observation() {
    sink_and_publish(true);
}

#[test]
fn sink_receives_every_advanced_observation() {
    sink_and_publish(false);
}

#[test]
fn publish_help_lists_its_options() {
    let out = Command::new(LOADGEN)
        .args(["publish", "--help"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--robots",
        "--objects",
        "--rate",
        "--duration",
        "--count",
        "--seed",
        "--raw",
        "--connect",
    ] {
        assert!(help.contains(flag), "{flag} missing from:\n{help}");
    }
    // One of --duration and --count is required.
    let out = Command::new(LOADGEN).arg("publish").output().unwrap();
    assert!(!out.status.success());
}

/// A one-request-per-connection HTTP server: `/objects` answers three objects, `/metrics` a
/// counter that rises by 10 per request.
fn http_server() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let hits = Arc::new(AtomicU64::new(0));
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let mut request = Vec::new();
            let mut buf = [0u8; 1024];
            while !request.windows(4).any(|w| w == b"\r\n\r\n") {
                match stream.read(&mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(k) => request.extend_from_slice(&buf[..k]),
                }
            }
            let request = String::from_utf8_lossy(&request);
            let body = if request.starts_with("GET /metrics") {
                let n = hits.fetch_add(1, Ordering::SeqCst) * 10;
                format!(
                    "# TYPE cartomatic_observations_accepted counter\n\
                     cartomatic_observations_accepted_total{{robot=\"a\"}} {n}\n\
                     cartomatic_observations_accepted_total{{robot=\"b\"}} 1\n# EOF\n"
                )
            } else {
                r#"{"objects": [{"id": "a"}, {"id": "b"}, {"id": "c"}]}"#.to_string()
            };
            let _ = write!(
                stream,
                "HTTP/1.1 200 OK\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
        }
    });
    port
}

#[test]
fn poll_and_metrics_against_a_tiny_server() {
    let port = http_server();
    let t = Instant::now();
    let out = Command::new(LOADGEN)
        .args(["poll", "--url", &format!("http://127.0.0.1:{port}/objects")])
        .args(["--duration", "0.5", "--interval-ms", "20"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{:?}", out);
    assert!(t.elapsed() < Duration::from_secs(10));
    let s = summary(&out);
    assert!(s["requests"].as_u64().unwrap() >= 10, "{s}");
    assert_eq!(s["errors"], 0);
    assert_eq!(s["last_objects"], 3);
    assert!(s["p99_ms"].as_f64().unwrap() >= s["p50_ms"].as_f64().unwrap());

    let out = Command::new(LOADGEN)
        .args([
            "metrics",
            "--url",
            &format!("http://127.0.0.1:{port}/metrics"),
        ])
        .args(["--increase", "50", "--interval-ms", "10", "--timeout", "20"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{:?}", out);
    let s = summary(&out);
    assert_eq!(s["reason"], "increase");
    assert_eq!(s["baseline"], 1.0);
    assert!(s["increase"].as_f64().unwrap() >= 50.0);
    assert!(s["rate_per_s"].as_f64().unwrap() > 0.0);
}
