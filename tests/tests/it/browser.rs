//! The live map page in a real browser (issue #7): headless Chromium driven over WebDriver by
//! `chromedriver` (Debian's `chromium` and `chromium-driver`, which `.ci/run` installs). The
//! page must load, show every object of the server, and update from the event stream while
//! robots keep publishing.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use base64::Engine;
use cartomatic_tests::*;
use serde_json::{Value, json};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

struct Driver {
    child: Child,
    base: String,
    agent: ureq::Agent,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Driver {
    fn start() -> Self {
        for bin in [CHROMIUM, CHROMEDRIVER] {
            assert!(
                std::path::Path::new(bin).exists(),
                "{bin} is missing: install Debian's chromium and chromium-driver (.ci/run does)"
            );
        }
        let port = free_port();
        let child = Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(60)))
            .build()
            .into();
        let d = Self {
            child,
            base: format!("http://127.0.0.1:{port}"),
            agent,
        };
        let start = Instant::now();
        while d.get("/status").is_none_or(|v| v["value"]["ready"] != true) {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "chromedriver did not start"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        d
    }

    fn get(&self, path: &str) -> Option<Value> {
        let mut r = self
            .agent
            .get(&format!("{}{path}", self.base))
            .call()
            .ok()?;
        r.body_mut().read_json().ok()
    }

    fn post(&self, path: &str, body: Value) -> Value {
        let mut r = self
            .agent
            .post(&format!("{}{path}", self.base))
            .send_json(body)
            .unwrap();
        let v: Value = r.body_mut().read_json().unwrap();
        assert!(v["value"].get("error").is_none(), "WebDriver {path}: {v}");
        v
    }

    fn session(&self) -> String {
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": CHROMIUM,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                         "--disable-dev-shm-usage", "--window-size=1500,950"]
            }
        }}});
        let v = self.post("/session", caps);
        v["value"]["sessionId"].as_str().unwrap().to_owned()
    }

    fn script(&self, session: &str, js: &str) -> Value {
        self.post(
            &format!("/session/{session}/execute/sync"),
            json!({"script": js, "args": []}),
        )["value"]
            .clone()
    }
}

/// Waits until `js` returns something `ok` accepts; the last value.
fn wait_for(d: &Driver, session: &str, js: &str, ok: impl Fn(&Value) -> bool) -> Value {
    let start = Instant::now();
    loop {
        let v = d.script(session, js);
        if ok(&v) || start.elapsed() > Duration::from_secs(30) {
            return v;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_map_page_shows_the_objects_and_updates_live() {
    let Scenario {
        model,
        model_file,
        sim,
        truth: _,
        log,
    } = scenario("browser");
    let port = free_port();
    let server = start_listening_server(&sim, &model_file, &log, port).await;
    // A first sweep: objects on the map before the page opens.
    let first = start_agents(&sim, &model, 40, 5.0, true, Duration::ZERO, |_| {
        zenoh(&[], &[endpoint(port)], "peer")
    });
    let published = join_agents(first).await;
    settle(&server, published, Duration::from_secs(20)).await;
    let url = format!("http://{}/", server.http_addr);
    let n_before = server.shared.world().len();
    assert!(
        n_before >= 5,
        "only {n_before} objects after the first sweep"
    );

    let driver = tokio::task::spawn_blocking(Driver::start).await.unwrap();
    let d = &driver;
    let session = d.session();
    d.post(&format!("/session/{session}/url"), json!({ "url": url }));
    let live = wait_for(
        d,
        &session,
        "return document.getElementById('conn-state').textContent",
        |v| v == "live",
    );
    assert_eq!(live, "live", "the event stream did not open");
    let rows = wait_for(
        d,
        &session,
        "return document.querySelectorAll('#objects-body tr.object-row').length",
        |v| v.as_u64() == Some(n_before as u64),
    );
    assert_eq!(rows.as_u64(), Some(n_before as u64), "table rows");
    let shown = d.script(
        &session,
        "return document.getElementById('count-objects').textContent",
    );
    assert_eq!(shown, json!(n_before.to_string()));
    let ids: Vec<String> = serde_json::from_value(d.script(
        &session,
        "return [...document.querySelectorAll('#objects-body tr.object-row')].map(r => r.dataset.id)",
    ))
    .unwrap();
    let mut server_ids: Vec<String> = server
        .shared
        .world()
        .objects(&Default::default())
        .into_iter()
        .map(|o| o.id)
        .collect();
    let mut page_ids = ids.clone();
    page_ids.sort();
    server_ids.sort();
    assert_eq!(page_ids, server_ids, "the page lists the server's objects");

    // The robots keep exploring: the page follows from the event stream alone.
    let events_before = d
        .script(
            &session,
            "return Number(document.getElementById('event-count').textContent)",
        )
        .as_u64()
        .unwrap_or(0);
    let second = start_agents(&sim, &model, 120, 5.0, true, Duration::ZERO, |_| {
        zenoh(&[], &[endpoint(port)], "peer")
    });
    let published = published + join_agents(second).await;
    settle(&server, published, Duration::from_secs(20)).await;
    let n_after = server.shared.world().len();
    let events = wait_for(
        d,
        &session,
        "return Number(document.getElementById('event-count').textContent)",
        |v| v.as_u64().is_some_and(|e| e > events_before),
    );
    assert!(
        events.as_u64().unwrap_or(0) > events_before,
        "no event reached the page"
    );
    let shown = wait_for(
        d,
        &session,
        "return document.getElementById('count-objects').textContent",
        |v| *v == json!(n_after.to_string()),
    );
    assert_eq!(
        shown,
        json!(n_after.to_string()),
        "the page follows the map"
    );

    // A picture of it, for whoever looks at the test's output.
    let png = d
        .get(&format!("/session/{session}/screenshot"))
        .and_then(|v| v["value"].as_str().map(str::to_owned))
        .unwrap();
    let png = base64::engine::general_purpose::STANDARD
        .decode(png)
        .unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    std::fs::write(log.join("map-page.png"), &png).unwrap();
    println!("screenshot: {}", log.join("map-page.png").display());
    let _ = d
        .agent
        .delete(&format!("{}/session/{session}", d.base))
        .call();
    server.shutdown().await;
}
