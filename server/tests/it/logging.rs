//! Issue #18, item 5: the server's logs on a file (as under systemd or a log shipper): no
//! colour codes when stderr is not a terminal, and `--log-format json` gives one JSON object
//! per line.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

/// Starts `server serve` with `format`, stderr to a file, until healthy; returns the file.
fn run(format: &str, name: &str) -> String {
    let dir =
        std::env::temp_dir().join(format!("cartomatic-logging-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let stderr = std::fs::File::create(dir.join("stderr")).unwrap();
    let (zp, hp) = (common::free_port(), common::free_port());
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_server"))
        .args(["--log-format", format, "serve", "--listen"])
        .arg(format!("tcp/127.0.0.1:{zp}"))
        .arg("--http")
        .arg(format!("127.0.0.1:{hp}"))
        .arg("--log-dir")
        .arg(dir.join("logs"))
        .env("RUST_LOG", "info")
        .stdout(std::process::Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap();
    common::wait_http_ok(&format!("http://127.0.0.1:{hp}/api/v1/health"), 60);
    common::stop_gracefully(&mut child);
    let text = std::fs::read_to_string(dir.join("stderr")).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    text
}

#[test]
fn logs_to_a_file_are_plain_text_or_json_lines() {
    let text = run("text", "text");
    assert!(text.lines().count() >= 3, "{text}");
    assert!(!text.contains('\x1b'), "colour codes in a file: {text:?}");
    assert!(text.contains(" INFO "), "{text}");

    let json = run("json", "json");
    let lines: Vec<&str> = json.lines().collect();
    assert!(lines.len() >= 3, "{json}");
    for l in &lines {
        let v: serde_json::Value = serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"));
        assert!(v["timestamp"].is_string(), "{l}");
        assert!(
            ["TRACE", "DEBUG", "INFO", "WARN", "ERROR"].contains(&v["level"].as_str().unwrap()),
            "{l}"
        );
        assert!(v["target"].is_string(), "{l}");
        assert!(v["message"].is_string(), "{l}");
    }
}
