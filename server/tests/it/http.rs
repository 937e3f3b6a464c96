//! The HTTP API (`server/src/http.rs`): every route through `oneshot` on the router, a real
//! listening server driven by `ureq` (GETs, admin calls, the event stream, graceful shutdown),
//! and the OpenAPI document checked against the routes and their answers.
//!
//! The world is filled through the real fusion path (`World::ingest`); a tiny stand-in for the
//! core thread answers `Input::Admin` and `Input::Flush`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use axum::Router;
use axum::body::Body;
use axum::http::{Method, Request, StatusCode, header};
use cartomatic_fusion::world::{CoreConfig, World};
use cartomatic_proto::{Candidate, Observation, RobotStatus};
use cartomatic_server::http::{self, HttpConfig};
use cartomatic_server::service::{Input, ObjectEvent, Shared};
use futures::StreamExt;
use serde_json::{Value, json};
use std::collections::{BTreeMap, BTreeSet};
use std::io::BufRead;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tower::ServiceExt;

const TOKEN: &str = "s3cret-admin-token";

// ---------------------------------------------------------------------------------------------
// Fixture

fn base_observation() -> Observation {
    serde_json::from_str(include_str!("../../../data/observation.json")).unwrap()
}

/// An observation of `robot` in frame `seq` at `position`; `members` are the candidate set,
/// the other classes score low.
fn observation(
    robot: &str,
    seq: u64,
    index: u32,
    position: [f64; 3],
    members: &[&str],
) -> Observation {
    let mut o = base_observation();
    o.robot_id = robot.to_owned();
    o.frame_seq = seq;
    o.object_index = index;
    o.stamp_ns = 1_765_560_000_000_000_000 + seq * 100_000_000;
    o.position = position;
    o.robot_pose.position = [position[0] - 1.0, position[1] - 1.0, 0.0];
    o.candidates = cartomatic_proto::THESIS_CLASSES
        .iter()
        .map(|c| {
            let member = members.contains(c);
            Candidate {
                class: (*c).to_owned(),
                score: if member { 0.9 } else { 0.05 },
                member,
            }
        })
        .collect();
    o.candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    o
}

/// Where the fixture's objects are.
const BALL: [f64; 3] = [2.31, 4.02, 0.21];
const FAN: [f64; 3] = [6.0, 1.0, 0.5];
const BOX: [f64; 3] = [-3.0, 5.0, 0.15];
const PLANT: [f64; 3] = [0.0, -4.0, 0.4];

/// Four objects, through the real fusion path: a resolved red ball and a resolved plant (three
/// robots, one class in every set), an ambiguous fan (always `{fan, white_box}`, which no view
/// separates) and a tentative blue box (seen once). Robot `r1` has a status and is online.
fn fill(world: &mut World) {
    let mut seq = 1;
    for robot in ["r1", "r2", "r3"] {
        for _ in 0..3 {
            world.ingest(&observation(robot, seq, 0, BALL, &["red_ball"]));
            world.ingest(&observation(robot, seq, 1, FAN, &["fan", "white_box"]));
            world.ingest(&observation(robot, seq, 2, PLANT, &["plant"]));
            seq += 1;
        }
    }
    world.ingest(&observation("r4", 1, 0, BOX, &["blue_box"]));
    world.robot_status(RobotStatus {
        robot_id: "r1".into(),
        stamp_ns: 1_765_560_009_000_000_000,
        pose: None,
        frames_processed: 100,
        frames_dropped: 1,
        observations_published: 27,
        observations_evicted: 0,
        frame_rate_hz: 10.0,
        processing_ms_p50: 12.0,
        processing_ms_p99: 30.0,
        errors: BTreeMap::from([("bad_frame".to_owned(), 2)]),
        model_id: "sha256:4f2a...".into(),
        version: "0.1.0".into(),
    });
    world.robot_alive("r1", true);
}

/// Publishes the world's pending changes as the core thread does.
fn publish(shared: &Shared) {
    let changes = shared.world().take_changes();
    for o in changes.updated {
        let _ = shared.events.send(Arc::new(ObjectEvent::updated(&o)));
    }
    for id in changes.removed {
        let _ = shared.events.send(Arc::new(ObjectEvent::Removed(id)));
    }
}

/// A stand-in for `crate::core`: applies admin actions and flushes; records the actors.
fn spawn_core(shared: &Arc<Shared>, rx: flume::Receiver<Input>) -> Arc<Mutex<Vec<String>>> {
    let actors = Arc::new(Mutex::new(Vec::new()));
    let seen = actors.clone();
    let weak = Arc::downgrade(shared);
    std::thread::spawn(move || {
        while let Ok(input) = rx.recv() {
            let Some(shared) = weak.upgrade() else { break };
            match input {
                Input::Admin {
                    action,
                    actor,
                    reply,
                } => {
                    seen.lock().unwrap().push(actor);
                    let result = shared.world().admin(&action);
                    let _ = reply.send(result);
                    publish(&shared);
                }
                Input::Flush { done } => {
                    publish(&shared);
                    let _ = done.send(());
                }
                Input::Shutdown => break,
                _ => {}
            }
        }
    });
    actors
}

struct Fixture {
    shared: Arc<Shared>,
    app: Router,
    actors: Arc<Mutex<Vec<String>>>,
}

fn fixture_with(token: Option<&str>, cfg: &HttpConfig) -> Fixture {
    let mut world = World::new(CoreConfig::default());
    fill(&mut world);
    world.take_changes();
    let (shared, rx) = Shared::new(world, token.map(str::to_owned));
    shared.set_ready(true);
    let actors = spawn_core(&shared, rx);
    let app = http::router(shared.clone(), cfg);
    Fixture {
        shared,
        app,
        actors,
    }
}

fn fixture() -> Fixture {
    fixture_with(Some(TOKEN), &HttpConfig::default())
}

/// Id of the object at `position`.
fn id_at(shared: &Shared, position: [f64; 3]) -> String {
    let objects = shared.world().objects(&Default::default());
    objects
        .into_iter()
        .find(|o| (0..3).all(|i| (o.position[i] - position[i]).abs() < 0.2))
        .map(|o| o.id)
        .expect("an object at the position")
}

// ---------------------------------------------------------------------------------------------
// Requests

struct Answer {
    status: StatusCode,
    headers: axum::http::HeaderMap,
    body: Vec<u8>,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }

    fn text(&self) -> String {
        String::from_utf8(self.body.clone()).unwrap()
    }

    fn content_type(&self) -> &str {
        self.headers
            .get(header::CONTENT_TYPE)
            .map_or("", |v| v.to_str().unwrap())
    }

    /// An error answer with `status` and a JSON `{"error": ...}` body.
    fn assert_error(&self, status: StatusCode) -> String {
        assert_eq!(
            self.status,
            status,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        assert!(self.content_type().starts_with("application/json"));
        let v = self.json();
        assert_eq!(v.as_object().unwrap().len(), 1, "{v}");
        v["error"].as_str().unwrap().to_owned()
    }
}

fn request(method: Method, uri: &str, token: Option<&str>, body: Option<Value>) -> Request<Body> {
    let mut b = Request::builder().method(method).uri(uri);
    if let Some(t) = token {
        b = b.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    match body {
        Some(v) => b
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(v.to_string()))
            .unwrap(),
        None => b.body(Body::empty()).unwrap(),
    }
}

async fn send(app: &Router, req: Request<Body>) -> Answer {
    let response = app.clone().oneshot(req).await.unwrap();
    let status = response.status();
    let headers = response.headers().clone();
    let body = axum::body::to_bytes(response.into_body(), usize::MAX)
        .await
        .unwrap()
        .to_vec();
    Answer {
        status,
        headers,
        body,
    }
}

async fn get(app: &Router, uri: &str) -> Answer {
    send(app, request(Method::GET, uri, None, None)).await
}

fn ids(v: &Value) -> Vec<String> {
    v["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["id"].as_str().unwrap().to_owned())
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Routes

#[tokio::test]
async fn objects_list_and_filters() {
    let f = fixture();
    let (ball, fan, bx, plant) = (
        id_at(&f.shared, BALL),
        id_at(&f.shared, FAN),
        id_at(&f.shared, BOX),
        id_at(&f.shared, PLANT),
    );
    let all = get(&f.app, "/api/v1/objects").await;
    assert_eq!(all.status, StatusCode::OK);
    assert!(all.content_type().starts_with("application/json"));
    let v = all.json();
    let mut expected = vec![ball.clone(), fan.clone(), bx.clone(), plant.clone()];
    expected.sort();
    assert_eq!(ids(&v), expected);
    let ball_json = v["objects"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["id"] == ball.as_str())
        .unwrap();
    assert_eq!(ball_json["class"], "red_ball");
    assert_eq!(ball_json["status"], "resolved");
    assert_eq!(ball_json["observations"], 9);
    assert_eq!(ball_json["robots"], json!(["r1", "r2", "r3"]));

    let mut resolved = vec![ball.clone(), plant.clone()];
    resolved.sort();
    for (query, want) in [
        ("class=red_ball", vec![ball.clone()]),
        ("class=plant", vec![plant.clone()]),
        ("class=fan", vec![]),
        ("status=resolved", resolved.clone()),
        ("status=ambiguous", vec![fan.clone()]),
        ("status=tentative", vec![bx.clone()]),
        ("status=resolved&class=red_ball", vec![ball.clone()]),
        ("min_confidence=0.95", resolved.clone()),
        ("min_confidence=1", vec![]),
        // Empty values are no filter (the form `?class=&status=&min_confidence=`).
        ("class=&status=&min_confidence=", expected.clone()),
    ] {
        let a = get(&f.app, &format!("/api/v1/objects?{query}")).await;
        assert_eq!(a.status, StatusCode::OK, "{query}");
        assert_eq!(ids(&a.json()), want, "{query}");
    }
    for query in [
        "status=lost",
        "class=unicorn",
        "min_confidence=high",
        "min_confidence=1.5",
        "min_confidence=-0.1",
        "min_confidence=NaN",
        "colour=red",
        "class=fan&class=plant",
    ] {
        let a = get(&f.app, &format!("/api/v1/objects?{query}")).await;
        let e = a.assert_error(StatusCode::BAD_REQUEST);
        assert!(!e.is_empty(), "{query}");
    }
}

#[tokio::test]
async fn object_detail_and_404() {
    let f = fixture();
    let ball = id_at(&f.shared, BALL);
    let a = get(&f.app, &format!("/api/v1/objects/{ball}")).await;
    assert_eq!(a.status, StatusCode::OK);
    let v = a.json();
    assert_eq!(v["id"], ball.as_str());
    assert_eq!(v["class"], "red_ball");
    assert_eq!(v["observations"], 9);
    let recent = v["recent_observations"].as_array().unwrap();
    assert_eq!(recent.len(), 9);
    assert!(
        recent
            .iter()
            .all(|o| o["candidates"][0]["class"] == "red_ball")
    );
    let first: Observation = serde_json::from_value(recent[0].clone()).unwrap();
    assert_eq!(first.position, BALL);

    let e = get(&f.app, "/api/v1/objects/obj-999999")
        .await
        .assert_error(StatusCode::NOT_FOUND);
    assert!(e.contains("obj-999999"));
    get(&f.app, "/api/v1/objects/nonsense")
        .await
        .assert_error(StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn robots_list() {
    let f = fixture();
    let a = get(&f.app, "/api/v1/robots").await;
    assert_eq!(a.status, StatusCode::OK);
    let v = a.json();
    let robots = v["robots"].as_array().unwrap();
    let names: Vec<&str> = robots
        .iter()
        .map(|r| r["robot_id"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["r1", "r2", "r3", "r4"]);
    assert_eq!(robots[0]["online"], true);
    assert_eq!(robots[1]["online"], false);
    assert_eq!(robots[0]["observations"], 9);
    assert_eq!(robots[0]["status"]["frames_processed"], 100);
    assert!(robots[3]["pose"]["position"].is_array());
    assert_eq!(robots[3]["status"], Value::Null);
}

#[tokio::test]
async fn report_json_and_csv() {
    let f = fixture();
    let (ball, plant) = (id_at(&f.shared, BALL), id_at(&f.shared, PLANT));
    let mut resolved = [(ball.clone(), "red_ball"), (plant.clone(), "plant")];
    resolved.sort();

    for uri in [
        "/api/v1/report",
        "/api/v1/report?format=json",
        "/api/v1/report?format=",
    ] {
        let a = get(&f.app, uri).await;
        assert_eq!(a.status, StatusCode::OK, "{uri}");
        assert!(a.content_type().starts_with("application/json"));
        let v = a.json();
        let rows = v["objects"].as_array().unwrap();
        assert_eq!(rows.len(), 2);
        for (row, (id, class)) in rows.iter().zip(&resolved) {
            let keys: BTreeSet<&str> = row
                .as_object()
                .unwrap()
                .keys()
                .map(String::as_str)
                .collect();
            assert_eq!(
                keys,
                BTreeSet::from(["id", "class", "x", "y", "z", "confidence"])
            );
            assert_eq!(row["id"], id.as_str());
            assert_eq!(row["class"], *class);
            assert!(row["confidence"].as_f64().unwrap() >= 0.95);
        }
        assert!(
            (rows.iter().find(|r| r["id"] == ball.as_str()).unwrap()["x"]
                .as_f64()
                .unwrap()
                - BALL[0])
                .abs()
                < 0.05
        );
    }

    let a = get(&f.app, "/api/v1/report?format=csv").await;
    assert_eq!(a.status, StatusCode::OK);
    assert!(
        a.content_type().starts_with("text/csv"),
        "{}",
        a.content_type()
    );
    let text = a.text();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "id,class,x,y,z,confidence");
    assert_eq!(lines.len(), 3);
    for (line, (id, class)) in lines[1..].iter().zip(&resolved) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), 6, "{line}");
        assert_eq!(cells[0], id);
        assert_eq!(cells[1], *class);
        for c in &cells[2..] {
            c.parse::<f64>().unwrap();
        }
    }

    get(&f.app, "/api/v1/report?format=xml")
        .await
        .assert_error(StatusCode::BAD_REQUEST);
}

#[tokio::test]
async fn health_starting_then_ready() {
    let f = fixture();
    f.shared.set_ready(false);
    let a = get(&f.app, "/api/v1/health").await;
    assert_eq!(a.status, StatusCode::SERVICE_UNAVAILABLE);
    let v = a.json();
    assert_eq!(v["status"], "starting");
    assert_eq!(v["ready"], false);
    assert_eq!(v["objects"], 4);
    assert_eq!(v["log_file"], Value::Null);

    f.shared.set_ready(true);
    *f.shared.log_path.lock().unwrap() = Some("/var/log/cartomatic/run.mcap".into());
    let a = get(&f.app, "/api/v1/health").await;
    assert_eq!(a.status, StatusCode::OK);
    let v = a.json();
    assert_eq!(v["status"], "ok");
    assert_eq!(v["ready"], true);
    assert!(v["uptime_s"].as_f64().unwrap() >= 0.0);
    assert_eq!(v["counts"]["fused"], 28);
    assert_eq!(v["counts"]["resolved"], 2);
    assert_eq!(v["counts"]["ambiguous"], 1);
    assert_eq!(v["counts"]["tentative"], 1);
    assert_eq!(v["log_file"], "/var/log/cartomatic/run.mcap");
}

#[tokio::test]
async fn metrics_text() {
    let f = fixture();
    let ball = id_at(&f.shared, BALL);
    get(&f.app, &format!("/api/v1/objects/{ball}")).await;
    get(&f.app, "/nowhere").await;
    let a = get(&f.app, "/metrics").await;
    assert_eq!(a.status, StatusCode::OK);
    assert!(
        a.content_type()
            .starts_with("application/openmetrics-text; version=1.0.0"),
        "{}",
        a.content_type()
    );
    let text = a.text();
    for needle in [
        "cartomatic_observations_accepted_total",
        "cartomatic_http_request_duration_seconds",
        // The track gauges are refreshed from the world on each scrape.
        "cartomatic_tracks{status=\"resolved\"} 2",
        "cartomatic_tracks{status=\"ambiguous\"} 1",
        "cartomatic_tracks{status=\"tentative\"} 1",
    ] {
        assert!(text.contains(needle), "{needle} missing from\n{text}");
    }
    let count_line = |route: &str, code: &str| {
        text.lines().find(|l| {
            l.starts_with("cartomatic_http_request_duration_seconds_count")
                && l.contains(&format!("route=\"{route}\""))
                && l.contains("method=\"GET\"")
                && l.contains(&format!("code=\"{code}\""))
        })
    };
    assert!(
        count_line("/api/v1/objects/{id}", "200").is_some(),
        "{text}"
    );
    assert!(count_line("unmatched", "404").is_some(), "{text}");
}

#[tokio::test]
async fn unknown_routes_and_methods() {
    let f = fixture();
    let e = get(&f.app, "/api/v2/objects")
        .await
        .assert_error(StatusCode::NOT_FOUND);
    assert!(e.starts_with("no route"), "{e}");
    assert!(e.contains("/api/v2/objects"));
    get(&f.app, "/index.php")
        .await
        .assert_error(StatusCode::NOT_FOUND);
    let a = send(&f.app, request(Method::POST, "/api/v1/objects", None, None)).await;
    a.assert_error(StatusCode::METHOD_NOT_ALLOWED);
    assert!(a.headers.contains_key(header::ALLOW), "{:?}", a.headers);
    // HEAD is answered on GET routes.
    let a = send(&f.app, request(Method::HEAD, "/api/v1/robots", None, None)).await;
    assert_eq!(a.status, StatusCode::OK);
}

// ---------------------------------------------------------------------------------------------
// Admin

fn admin_requests(shared: &Shared) -> Vec<Request<Body>> {
    let (ball, fan) = (id_at(shared, BALL), id_at(shared, FAN));
    vec![
        request(
            Method::PUT,
            &format!("/api/v1/admin/objects/{ball}/class"),
            None,
            Some(json!({"class": "fan"})),
        ),
        request(
            Method::POST,
            "/api/v1/admin/merge",
            None,
            Some(json!({"keep": ball, "absorb": fan})),
        ),
        request(
            Method::DELETE,
            &format!("/api/v1/admin/objects/{ball}"),
            None,
            None,
        ),
    ]
}

#[tokio::test]
async fn admin_needs_the_token() {
    let f = fixture();
    for bad in [
        None,
        Some("Bearer wrong"),
        Some("Basic czNjcmV0"),
        Some("Bearer"),
        Some(TOKEN),
    ] {
        for mut req in admin_requests(&f.shared) {
            if let Some(b) = bad {
                req.headers_mut()
                    .insert(header::AUTHORIZATION, b.parse().unwrap());
            }
            let what = format!("{} {} with {bad:?}", req.method(), req.uri());
            let a = send(&f.app, req).await;
            a.assert_error(StatusCode::UNAUTHORIZED);
            let challenge = a.headers.get(header::WWW_AUTHENTICATE).expect(&what);
            assert!(challenge.to_str().unwrap().starts_with("Bearer"), "{what}");
        }
    }
    // Nothing reached the core, nothing changed.
    assert!(f.actors.lock().unwrap().is_empty());
    assert_eq!(f.shared.world().len(), 4);
}

#[tokio::test]
async fn admin_disabled_without_a_token() {
    let f = fixture_with(None, &HttpConfig::default());
    for mut req in admin_requests(&f.shared) {
        req.headers_mut().insert(
            header::AUTHORIZATION,
            format!("Bearer {TOKEN}").parse().unwrap(),
        );
        let e = send(&f.app, req)
            .await
            .assert_error(StatusCode::SERVICE_UNAVAILABLE);
        assert_eq!(e, "admin disabled: no token configured");
    }
}

#[tokio::test]
async fn admin_actions_with_the_token() {
    let f = fixture();
    let (ball, fan, bx) = (
        id_at(&f.shared, BALL),
        id_at(&f.shared, FAN),
        id_at(&f.shared, BOX),
    );
    let admin = |method: Method, uri: String, body: Option<Value>| {
        let app = f.app.clone();
        async move { send(&app, request(method, &uri, Some(TOKEN), body)).await }
    };

    // Set a class: the tentative box becomes a resolved white box.
    let a = admin(
        Method::PUT,
        format!("/api/v1/admin/objects/{bx}/class"),
        Some(json!({"class": "white_box"})),
    )
    .await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.text());
    let v = a.json();
    assert_eq!(v["id"], bx.as_str());
    assert_eq!(v["class"], "white_box");
    assert_eq!(v["status"], "resolved");
    assert_eq!(v["confidence"], 1.0);
    assert_eq!(
        get(&f.app, &format!("/api/v1/objects/{bx}")).await.json()["class"],
        "white_box"
    );
    admin(
        Method::PUT,
        format!("/api/v1/admin/objects/{bx}/class"),
        Some(json!({"class": "unicorn"})),
    )
    .await
    .assert_error(StatusCode::BAD_REQUEST);
    admin(
        Method::PUT,
        "/api/v1/admin/objects/obj-999999/class".into(),
        Some(json!({"class": "fan"})),
    )
    .await
    .assert_error(StatusCode::NOT_FOUND);
    // Malformed bodies are refused before reaching the core.
    admin(
        Method::PUT,
        format!("/api/v1/admin/objects/{bx}/class"),
        Some(json!({"klass": "fan"})),
    )
    .await
    .assert_error(StatusCode::UNPROCESSABLE_ENTITY);
    let mut req = request(
        Method::PUT,
        &format!("/api/v1/admin/objects/{bx}/class"),
        Some(TOKEN),
        None,
    );
    *req.body_mut() = Body::from("{\"class\": ");
    req.headers_mut()
        .insert(header::CONTENT_TYPE, "application/json".parse().unwrap());
    send(&f.app, req)
        .await
        .assert_error(StatusCode::BAD_REQUEST);
    let mut req = request(
        Method::PUT,
        &format!("/api/v1/admin/objects/{bx}/class"),
        Some(TOKEN),
        None,
    );
    *req.body_mut() = Body::from("{\"class\": \"fan\"}");
    send(&f.app, req)
        .await
        .assert_error(StatusCode::UNSUPPORTED_MEDIA_TYPE);

    // Merge the fan into the ball.
    let a = admin(
        Method::POST,
        "/api/v1/admin/merge".into(),
        Some(json!({"keep": ball, "absorb": fan})),
    )
    .await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.text());
    let v = a.json();
    assert_eq!(v["id"], ball.as_str());
    assert_eq!(v["observations"], 18);
    get(&f.app, &format!("/api/v1/objects/{fan}"))
        .await
        .assert_error(StatusCode::NOT_FOUND);
    admin(
        Method::POST,
        "/api/v1/admin/merge".into(),
        Some(json!({"keep": ball, "absorb": ball})),
    )
    .await
    .assert_error(StatusCode::BAD_REQUEST);
    admin(
        Method::POST,
        "/api/v1/admin/merge".into(),
        Some(json!({"keep": ball, "absorb": fan})),
    )
    .await
    .assert_error(StatusCode::NOT_FOUND);

    // Delete the ball.
    let a = admin(
        Method::DELETE,
        format!("/api/v1/admin/objects/{ball}"),
        None,
    )
    .await;
    assert_eq!(a.status, StatusCode::NO_CONTENT);
    assert!(a.body.is_empty());
    get(&f.app, &format!("/api/v1/objects/{ball}"))
        .await
        .assert_error(StatusCode::NOT_FOUND);
    admin(
        Method::DELETE,
        format!("/api/v1/admin/objects/{ball}"),
        None,
    )
    .await
    .assert_error(StatusCode::NOT_FOUND);

    assert_eq!(f.shared.world().len(), 2);
    let actors = f.actors.lock().unwrap();
    assert_eq!(actors.len(), 8);
    assert!(actors.iter().all(|a| a == "token@unknown"), "{actors:?}");
}

#[tokio::test]
async fn admin_with_the_core_stopped() {
    let mut world = World::new(CoreConfig::default());
    fill(&mut world);
    let (shared, rx) = Shared::new(world, Some(TOKEN.into()));
    drop(rx);
    let app = http::router(shared.clone(), &HttpConfig::default());
    let bx = id_at(&shared, BOX);
    send(
        &app,
        request(
            Method::DELETE,
            &format!("/api/v1/admin/objects/{bx}"),
            Some(TOKEN),
            None,
        ),
    )
    .await
    .assert_error(StatusCode::SERVICE_UNAVAILABLE);
}

#[tokio::test]
async fn body_limit_and_timeout() {
    let cfg = HttpConfig {
        body_limit_bytes: 256,
        request_timeout_ms: 300,
        ..HttpConfig::default()
    };
    // A core that takes every input and never answers.
    let mut world = World::new(CoreConfig::default());
    fill(&mut world);
    let (shared, rx) = Shared::new(world, Some(TOKEN.into()));
    let app = http::router(shared.clone(), &cfg);
    let bx = id_at(&shared, BOX);
    let uri = format!("/api/v1/admin/objects/{bx}/class");
    let big = json!({"class": "x".repeat(400)});

    // Declared length over the limit.
    let mut req = request(Method::PUT, &uri, Some(TOKEN), Some(big.clone()));
    req.headers_mut()
        .insert(header::CONTENT_LENGTH, big.to_string().len().into());
    send(&app, req)
        .await
        .assert_error(StatusCode::PAYLOAD_TOO_LARGE);
    // No declared length: cut while reading.
    let req = request(Method::PUT, &uri, Some(TOKEN), Some(big));
    send(&app, req)
        .await
        .assert_error(StatusCode::PAYLOAD_TOO_LARGE);

    // The core never answers: 408 after the request timeout.
    let start = Instant::now();
    let req = request(
        Method::PUT,
        &uri,
        Some(TOKEN),
        Some(json!({"class": "fan"})),
    );
    send(&app, req)
        .await
        .assert_error(StatusCode::REQUEST_TIMEOUT);
    let took = start.elapsed();
    assert!(
        took >= Duration::from_millis(300) && took < Duration::from_secs(5),
        "{took:?}"
    );
    assert_eq!(rx.len(), 1);

    // The event stream is not cut by the timeout.
    let response = app
        .clone()
        .oneshot(request(Method::GET, "/api/v1/events", None, None))
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    let mut body = response.into_body().into_data_stream();
    tokio::time::sleep(Duration::from_millis(500)).await;
    shared
        .world()
        .ingest(&observation("r9", 1, 0, [9.0, 9.0, 0.2], &["fan"]));
    publish(&shared);
    let chunk = tokio::time::timeout(Duration::from_secs(5), body.next())
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    let text = String::from_utf8(chunk.to_vec()).unwrap();
    assert!(text.starts_with("event: object\ndata: {"), "{text}");
}

// ---------------------------------------------------------------------------------------------
// Event stream

/// Parses `event:`/`data:` frames from SSE text.
fn sse_frames(text: &str) -> Vec<(String, Value)> {
    text.split("\n\n")
        .filter_map(|frame| {
            let mut event = None;
            let mut data = None;
            for line in frame.lines() {
                if let Some(e) = line.strip_prefix("event: ") {
                    event = Some(e.to_owned());
                } else if let Some(d) = line.strip_prefix("data: ") {
                    data = Some(serde_json::from_str(d).unwrap());
                }
            }
            Some((event?, data?))
        })
        .collect()
}

#[tokio::test]
async fn events_stream_changes_and_report_lag() {
    let f = fixture();
    let response = f
        .app
        .clone()
        .oneshot(request(Method::GET, "/api/v1/events", None, None))
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert_eq!(
        response.headers().get(header::CONTENT_TYPE).unwrap(),
        "text/event-stream"
    );
    let mut body = response.into_body().into_data_stream();
    let mut next_frames = async || {
        let chunk = tokio::time::timeout(Duration::from_secs(5), body.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        sse_frames(std::str::from_utf8(&chunk).unwrap())
    };

    // An update and a removal.
    let ball = id_at(&f.shared, BALL);
    f.shared
        .world()
        .ingest(&observation("r5", 1, 0, BALL, &["red_ball"]));
    publish(&f.shared);
    let frames = next_frames().await;
    assert_eq!(frames[0].0, "object");
    assert_eq!(frames[0].1["id"], ball.as_str());
    assert_eq!(frames[0].1["observations"], 10);
    let removed = f
        .shared
        .events
        .send(Arc::new(ObjectEvent::Removed(ball.clone())));
    assert!(removed.is_ok());
    let frames = next_frames().await;
    assert_eq!(frames, [("removed".to_owned(), json!({"id": ball}))]);

    // A slow reader: more events than the channel holds.
    let object = f.shared.world().objects(&Default::default())[0].clone();
    for _ in 0..5000 {
        let _ = f
            .shared
            .events
            .send(Arc::new(ObjectEvent::updated(&object)));
    }
    let frames = next_frames().await;
    assert_eq!(frames[0].0, "lagged");
    let missed = frames[0].1["missed"].as_u64().unwrap();
    assert_eq!(missed, 5000 - 4096);
    // And the stream goes on.
    let frames = next_frames().await;
    assert_eq!(frames[0].0, "object");
}

// ---------------------------------------------------------------------------------------------
// A real server

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(10)))
        .build()
        .into()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_server() {
    // Short enough for the event stream to outlive it below, long enough for a loaded machine.
    let cfg = HttpConfig {
        request_timeout_ms: 1000,
        ..HttpConfig::default()
    };
    let f = fixture_with(Some(TOKEN), &cfg);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let listener = http::CappedListener::new(listener, cfg.max_connections);
    let server = tokio::spawn(http::serve(listener, f.app.clone(), async move {
        let _ = stop_rx.await;
    }));
    let base = format!("http://{addr}");
    let ball = id_at(&f.shared, BALL);
    let bx = id_at(&f.shared, BOX);

    // Plain GETs and admin calls.
    let (b, ball2, bx2) = (base.clone(), ball.clone(), bx.clone());
    tokio::task::spawn_blocking(move || {
        let agent = agent();
        let mut r = agent
            .get(format!("{b}/api/v1/objects?status=resolved"))
            .call()
            .unwrap();
        assert_eq!(r.status(), 200);
        let v: Value = r.body_mut().read_json().unwrap();
        assert_eq!(v["objects"].as_array().unwrap().len(), 2);
        let mut r = agent
            .get(format!("{b}/api/v1/objects/{ball2}"))
            .call()
            .unwrap();
        assert_eq!(r.status(), 200);
        let v: Value = r.body_mut().read_json().unwrap();
        assert_eq!(v["class"], "red_ball");
        let mut r = agent
            .get(format!("{b}/api/v1/report?format=csv"))
            .call()
            .unwrap();
        assert_eq!(r.status(), 200);
        assert!(
            r.body_mut()
                .read_to_string()
                .unwrap()
                .starts_with("id,class,x,y,z,confidence\n")
        );
        let r = agent.get(format!("{b}/api/v1/health")).call().unwrap();
        assert_eq!(r.status(), 200);
        let r = agent.get(format!("{b}/no/such/route")).call().unwrap();
        assert_eq!(r.status(), 404);
        let r = agent
            .put(format!("{b}/api/v1/admin/objects/{bx2}/class"))
            .send_json(json!({"class": "blue_box"}))
            .unwrap();
        assert_eq!(r.status(), 401);
        let mut r = agent
            .put(format!("{b}/api/v1/admin/objects/{bx2}/class"))
            .header("Authorization", format!("Bearer {TOKEN}"))
            .send_json(json!({"class": "blue_box"}))
            .unwrap();
        assert_eq!(r.status(), 200);
        let v: Value = r.body_mut().read_json().unwrap();
        assert_eq!(v["class"], "blue_box");
    })
    .await
    .unwrap();
    {
        let actors = f.actors.lock().unwrap();
        assert_eq!(actors.len(), 1);
        assert!(actors[0].starts_with("token@127.0.0.1:"), "{actors:?}");
    }

    // The event stream, read line by line past the request timeout.
    let (lines_tx, lines_rx) = std::sync::mpsc::channel::<String>();
    let (connected_tx, connected_rx) = tokio::sync::oneshot::channel::<()>();
    let b = base.clone();
    let reader = std::thread::spawn(move || {
        let r = agent().get(format!("{b}/api/v1/events")).call().unwrap();
        assert_eq!(r.status(), 200);
        assert_eq!(
            r.headers().get("content-type").unwrap(),
            "text/event-stream"
        );
        let _ = connected_tx.send(());
        let reader = std::io::BufReader::new(r.into_body().into_reader());
        for line in reader.lines() {
            let Ok(line) = line else { break };
            if lines_tx.send(line).is_err() {
                break;
            }
        }
        // The server ended the stream (shutdown).
    });
    connected_rx.await.unwrap();
    tokio::time::sleep(Duration::from_millis(1100)).await;
    f.shared
        .world()
        .ingest(&observation("r6", 1, 0, BALL, &["red_ball"]));
    let (done_tx, done_rx) = tokio::sync::oneshot::channel();
    f.shared
        .input
        .send_async(Input::Flush { done: done_tx })
        .await
        .unwrap();
    done_rx.await.unwrap();
    let (b, ball2) = (base.clone(), ball.clone());
    tokio::task::spawn_blocking(move || {
        let r = agent()
            .delete(format!("{b}/api/v1/admin/objects/{ball2}"))
            .header("Authorization", format!("Bearer {TOKEN}"))
            .call()
            .unwrap();
        assert_eq!(r.status(), 204);
    })
    .await
    .unwrap();
    let lines = tokio::task::spawn_blocking(move || {
        let mut lines = Vec::new();
        while lines
            .iter()
            .filter(|l: &&String| l.starts_with("data: "))
            .count()
            < 2
        {
            lines.push(lines_rx.recv_timeout(Duration::from_secs(5)).unwrap());
        }
        lines
    })
    .await
    .unwrap();
    let frames = sse_frames(&(lines.join("\n") + "\n\n"));
    assert_eq!(frames.len(), 2, "{lines:?}");
    assert_eq!(frames[0].0, "object");
    assert_eq!(frames[0].1["id"], ball.as_str());
    assert_eq!(frames[0].1["observations"], 10);
    assert_eq!(frames[1], ("removed".to_owned(), json!({"id": ball})));

    // Graceful shutdown ends the open event stream and returns.
    let _ = stop_tx.send(());
    tokio::time::timeout(Duration::from_secs(5), server)
        .await
        .expect("serve returns after shutdown despite an open event stream")
        .unwrap()
        .unwrap();
    tokio::task::spawn_blocking(move || reader.join().unwrap())
        .await
        .unwrap();
}

// ---------------------------------------------------------------------------------------------
// The OpenAPI document against the routes

/// Every route the router serves (method, path template), listed by hand.
const ROUTES: [(&str, &str); 15] = [
    ("get", "/api/v1/objects"),
    ("get", "/api/v1/look-requests"),
    ("get", "/api/v1/objects.geojson"),
    ("get", "/api/v1/floorplan"),
    ("get", "/api/v1/objects/{id}"),
    ("get", "/api/v1/robots"),
    ("get", "/api/v1/classes"),
    ("get", "/api/v1/report"),
    ("get", "/api/v1/health"),
    ("get", "/api/v1/openapi.json"),
    ("get", "/api/v1/events"),
    ("get", "/metrics"),
    ("put", "/api/v1/admin/objects/{id}/class"),
    ("post", "/api/v1/admin/merge"),
    ("delete", "/api/v1/admin/objects/{id}"),
];

fn doc() -> Value {
    serde_json::to_value(http::openapi()).unwrap()
}

fn operations(doc: &Value) -> BTreeSet<(String, String)> {
    let mut ops = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in [
            "get", "put", "post", "delete", "patch", "head", "options", "trace",
        ] {
            if item.get(method).is_some() {
                ops.insert((method.to_owned(), path.clone()));
            }
        }
    }
    ops
}

#[tokio::test]
async fn every_route_is_documented() {
    let doc = doc();
    let listed: BTreeSet<(String, String)> = ROUTES
        .iter()
        .map(|(m, p)| ((*m).to_owned(), (*p).to_owned()))
        .collect();
    assert_eq!(operations(&doc), listed);
    assert_eq!(doc["openapi"], "3.1.0");
    // The admin operations, and only they, need the bearer token.
    assert_eq!(
        doc["components"]["securitySchemes"]["bearer"],
        json!({"type": "http", "scheme": "bearer", "description": doc["components"]["securitySchemes"]["bearer"]["description"]})
    );
    for (method, path) in ROUTES {
        let op = &doc["paths"][path][method];
        let secured = op["security"] == json!([{"bearer": []}]);
        assert_eq!(secured, path.contains("/admin/"), "{method} {path}");
        // Path parameters are declared.
        if path.contains("{id}") {
            let params = op["parameters"].as_array().unwrap();
            assert!(
                params
                    .iter()
                    .any(|p| p["name"] == "id" && p["in"] == "path"),
                "{method} {path}"
            );
        }
        if method != "get" && method != "delete" {
            assert!(op["requestBody"]["content"]["application/json"]["schema"]["$ref"].is_string());
        }
    }
    let schemas = doc["components"]["schemas"].as_object().unwrap();
    for name in [
        "FusedObject",
        "Observation",
        "ClassProbability",
        "ObjectStatus",
        "Pose",
        "Candidate",
        "RobotInfo",
        "RobotStatus",
        "WorldCounts",
        "AdminAction",
        "SetClassBody",
        "MergeBody",
        "ErrorBody",
        "ObjectList",
        "ObjectDetail",
        "RobotList",
        "Report",
        "ReportRow",
        "Health",
        "RemovedEvent",
        "LaggedEvent",
    ] {
        assert!(schemas.contains_key(name), "schema {name} missing");
    }
    // Every reference resolves.
    fn refs(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                if let Some(Value::String(r)) = m.get("$ref") {
                    out.push(r.clone());
                }
                m.values().for_each(|v| refs(v, out));
            }
            Value::Array(a) => a.iter().for_each(|v| refs(v, out)),
            _ => {}
        }
    }
    let mut all = Vec::new();
    refs(&doc, &mut all);
    for r in all {
        let name = r.strip_prefix("#/components/schemas/").expect(&r);
        assert!(schemas.contains_key(name), "dangling {r}");
    }
    // The served document is this one.
    let f = fixture();
    let served = get(&f.app, "/api/v1/openapi.json").await.json();
    assert_eq!(served, doc);
}

/// A JSON Schema validator of `schema` (an OpenAPI schema object) with the document's
/// components. Object schemas get `unevaluatedProperties: false`, so an undocumented field
/// fails too (except those composed with `allOf`, which the composing schema checks).
fn validator(doc: &Value, schema: &Value) -> jsonschema::Validator {
    let mut components = doc["components"].clone();
    let schemas = components["schemas"].as_object_mut().unwrap();
    let composed: BTreeSet<String> = schemas
        .values()
        .filter_map(|s| s["allOf"].as_array())
        .flatten()
        .filter_map(|s| s["$ref"].as_str())
        .filter_map(|r| r.strip_prefix("#/components/schemas/"))
        .map(str::to_owned)
        .collect();
    for (name, s) in schemas.iter_mut() {
        let is_object = s.get("properties").is_some() || s.get("allOf").is_some();
        if is_object && !composed.contains(name) {
            s["unevaluatedProperties"] = json!(false);
        }
    }
    let root = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "components": components,
        "allOf": [schema],
    });
    jsonschema::validator_for(&root).unwrap()
}

#[test]
fn the_schema_check_is_not_vacuous() {
    let doc = doc();
    let v = validator(&doc, &json!({"$ref": "#/components/schemas/ObjectDetail"}));
    let mut world = World::new(CoreConfig::default());
    fill(&mut world);
    let id = world.objects(&Default::default())[0].id.clone();
    let (object, recent) = world.object(&id).unwrap();
    let good = serde_json::to_value(http::ObjectDetail {
        object,
        recent_observations: recent,
    })
    .unwrap();
    assert!(v.is_valid(&good));
    let mut extra = good.clone();
    extra["colour"] = json!("red");
    assert!(!v.is_valid(&extra), "an undocumented field passes");
    let mut wrong = good.clone();
    wrong["status"] = json!("lost");
    assert!(!v.is_valid(&wrong));
    let mut missing = good.clone();
    missing["recent_observations"][0]
        .as_object_mut()
        .unwrap()
        .remove("robot_id");
    assert!(!v.is_valid(&missing));
    let mut missing = good;
    missing.as_object_mut().unwrap().remove("confidence");
    assert!(!v.is_valid(&missing));
}

/// A request for each documented operation, with real ids; admin ones carry the token. The
/// delete goes last since it removes the object.
fn example_request(ball: &str, fan: &str, method: &str, path: &str) -> Request<Body> {
    let uri = path.replace("{id}", ball);
    let token = path.contains("/admin/").then_some(TOKEN);
    let body = match (method, path) {
        ("put", "/api/v1/admin/objects/{id}/class") => Some(json!({"class": "red_ball"})),
        ("post", "/api/v1/admin/merge") => Some(json!({"keep": ball, "absorb": fan})),
        ("get", _) | ("delete", _) => None,
        other => panic!("no example request for {other:?}: add one"),
    };
    request(method.to_uppercase().parse().unwrap(), &uri, token, body)
}

async fn check_against_doc(
    f: &Fixture,
    doc: &Value,
    method: &str,
    path: &str,
    req: Request<Body>,
) -> StatusCode {
    let what = format!("{} {}", req.method(), req.uri());
    let response = f.app.clone().oneshot(req).await.unwrap();
    let status = response.status();
    assert_ne!(status, StatusCode::METHOD_NOT_ALLOWED, "{what}");
    let documented = &doc["paths"][path][method]["responses"][status.as_str()];
    assert!(
        documented.is_object(),
        "{what}: status {status} not in the document"
    );
    let content_type = response
        .headers()
        .get(header::CONTENT_TYPE)
        .map(|v| v.to_str().unwrap().to_owned());
    let Some(content_type) = content_type else {
        assert!(
            documented.get("content").is_none(),
            "{what}: no body but one documented"
        );
        return status;
    };
    let media = |s: &str| s.split(';').next().unwrap_or("").trim().to_owned();
    let content = documented["content"].as_object().expect(&what);
    let (_, entry) = content
        .iter()
        .find(|(k, _)| media(k) == media(&content_type))
        .unwrap_or_else(|| panic!("{what}: content type {content_type} not documented"));
    if media(&content_type) == "text/event-stream" {
        return status; // endless
    }
    let body = axum::body::to_bytes(response.into_body(), usize::MAX)
        .await
        .unwrap();
    if ["application/json", "application/geo+json"].contains(&media(&content_type).as_str()) {
        let instance: Value = serde_json::from_slice(&body).unwrap();
        let error = instance["error"].as_str().unwrap_or("");
        assert!(!error.starts_with("no route"), "{what}: {error}");
        let v = validator(doc, &entry["schema"]);
        let errors: Vec<String> = v
            .iter_errors(&instance)
            .map(|e| format!("{} at {}", e, e.instance_path))
            .collect();
        assert!(
            errors.is_empty(),
            "{what}: body does not match the document: {errors:#?}\n{instance}"
        );
    } else {
        assert_eq!(entry["schema"]["type"], "string", "{what}");
        std::str::from_utf8(&body).unwrap();
    }
    status
}

#[tokio::test]
async fn routes_answer_as_documented() {
    let doc = doc();
    let f = fixture();
    let mut ops: Vec<(String, String)> = operations(&doc).into_iter().collect();
    // Deletes last: they remove the object the others use.
    ops.sort_by_key(|(m, _)| m == "delete");
    let (ball, fan) = (id_at(&f.shared, BALL), id_at(&f.shared, FAN));
    let mut seen = BTreeMap::new();
    for (method, path) in &ops {
        let req = example_request(&ball, &fan, method, path);
        let status = check_against_doc(&f, &doc, method, path, req).await;
        assert!(status.is_success(), "{method} {path}: {status}");
        seen.insert((method.clone(), path.clone()), status);
    }
    assert_eq!(seen.len(), ROUTES.len());

    // Documented error answers match the document too.
    let f = fixture();
    let ball = id_at(&f.shared, BALL);
    let errors = [
        (
            "get",
            "/api/v1/objects",
            request(Method::GET, "/api/v1/objects?status=lost", None, None),
        ),
        (
            "get",
            "/api/v1/objects/{id}",
            request(Method::GET, "/api/v1/objects/obj-999999", None, None),
        ),
        (
            "get",
            "/api/v1/report",
            request(Method::GET, "/api/v1/report?format=pdf", None, None),
        ),
        (
            "put",
            "/api/v1/admin/objects/{id}/class",
            request(
                Method::PUT,
                &format!("/api/v1/admin/objects/{ball}/class"),
                None,
                Some(json!({"class": "fan"})),
            ),
        ),
        (
            "put",
            "/api/v1/admin/objects/{id}/class",
            request(
                Method::PUT,
                &format!("/api/v1/admin/objects/{ball}/class"),
                Some(TOKEN),
                Some(json!({"class": "unicorn"})),
            ),
        ),
        (
            "put",
            "/api/v1/admin/objects/{id}/class",
            request(
                Method::PUT,
                &format!("/api/v1/admin/objects/{ball}/class"),
                Some(TOKEN),
                Some(json!({"colour": "red"})),
            ),
        ),
        (
            "post",
            "/api/v1/admin/merge",
            request(
                Method::POST,
                "/api/v1/admin/merge",
                Some(TOKEN),
                Some(json!({"keep": ball, "absorb": ball})),
            ),
        ),
        (
            "post",
            "/api/v1/admin/merge",
            request(
                Method::POST,
                "/api/v1/admin/merge",
                Some(TOKEN),
                Some(json!({"keep": ball, "absorb": "obj-999999"})),
            ),
        ),
        (
            "delete",
            "/api/v1/admin/objects/{id}",
            request(
                Method::DELETE,
                "/api/v1/admin/objects/obj-999999",
                Some(TOKEN),
                None,
            ),
        ),
    ];
    for (method, path, req) in errors {
        let status = check_against_doc(&f, &doc, method, path, req).await;
        assert!(status.is_client_error(), "{method} {path}: {status}");
    }
    f.shared.set_ready(false);
    let req = request(Method::GET, "/api/v1/health", None, None);
    let status = check_against_doc(&f, &doc, "get", "/api/v1/health", req).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
}

// ---------------------------------------------------------------------------------------------
// Configuration

#[test]
fn config_defaults_and_toml() {
    let d = HttpConfig::default();
    assert_eq!(d.bind, "127.0.0.1:8080");
    assert_eq!(d.body_limit_bytes, 64 * 1024);
    assert_eq!(d.request_timeout_ms, 10_000);
    assert_eq!(d.admin_token_file, None);
    assert_eq!(d.admin_token_env, "CARTOMATIC_ADMIN_TOKEN");
    let c: HttpConfig =
        toml::from_str("bind = \"0.0.0.0:9000\"\nrequest_timeout_ms = 500\n").unwrap();
    assert_eq!(c.bind, "0.0.0.0:9000");
    assert_eq!(c.request_timeout_ms, 500);
    assert_eq!(c.body_limit_bytes, d.body_limit_bytes);
    assert!(toml::from_str::<HttpConfig>("bnid = \"x\"").is_err());
    // `thread_nice`: 0 (unchanged) by default, -20 to 19, and the load benchmark's -10.
    assert_eq!(d.thread_nice, 0);
    use cartomatic_server::config::ServerConfig;
    let c = ServerConfig::parse("[http]\nthread_nice = -10\n").unwrap();
    assert_eq!(c.http.thread_nice, -10);
    for bad in [-21, 20] {
        let e = ServerConfig::parse(&format!("[http]\nthread_nice = {bad}\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("http.thread_nice"), "{e}");
    }
    let bench = std::fs::read_to_string("../bench/load-server.toml").unwrap();
    assert_eq!(ServerConfig::parse(&bench).unwrap().http.thread_nice, -10);
}

#[test]
fn token_from_file() {
    let path =
        std::env::temp_dir().join(format!("cartomatic-http-test-token-{}", std::process::id()));
    let cfg = HttpConfig {
        admin_token_file: Some(path.clone()),
        // Not set in the test environment: the file is used.
        admin_token_env: "CARTOMATIC_TEST_UNSET_TOKEN_VARIABLE".into(),
        ..HttpConfig::default()
    };
    std::fs::write(&path, "  abc123-and-some-more\n").unwrap();
    assert_eq!(cfg.load_token(), Ok(Some("abc123-and-some-more".into())));
    // Issue #16, scenario 9: a token shorter than 16 bytes (or empty) is refused.
    for short in [" \n", "abc123\n", "fifteen-bytes.."] {
        std::fs::write(&path, short).unwrap();
        assert!(
            cfg.load_token().unwrap_err().contains("at least 16"),
            "{short:?}"
        );
    }
    std::fs::remove_file(&path).unwrap();
    assert!(cfg.load_token().unwrap_err().contains("cannot read"));
    let none = HttpConfig {
        admin_token_env: "CARTOMATIC_TEST_UNSET_TOKEN_VARIABLE".into(),
        ..HttpConfig::default()
    };
    assert_eq!(none.load_token(), Ok(None));
}

// ---------------------------------------------------------------------------------------------
// The map page and its floor plan (issue #7)

#[tokio::test]
async fn the_map_page_and_its_assets_are_served() {
    let f = fixture();
    let page = get(&f.app, "/").await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(page.content_type().starts_with("text/html"));
    let html = page.text();
    for needed in [
        "/app.js",
        "/style.css",
        "objects-body",
        "conn-state",
        "count-objects",
    ] {
        assert!(html.contains(needed), "the page lacks {needed}");
    }
    let js = get(&f.app, "/app.js").await;
    assert_eq!(js.status, StatusCode::OK);
    assert!(js.content_type().starts_with("text/javascript"));
    for api in [
        "/api/v1/events",
        "/api/v1/objects",
        "/api/v1/robots",
        "/api/v1/floorplan",
    ] {
        assert!(js.text().contains(api), "app.js does not use {api}");
    }
    let css = get(&f.app, "/style.css").await;
    assert_eq!(css.status, StatusCode::OK);
    assert!(css.content_type().starts_with("text/css"));
}

#[tokio::test]
async fn the_floor_plan_serves_the_bounds_and_the_walls() {
    let f = fixture();
    let plan = get(&f.app, "/api/v1/floorplan").await.json();
    let default = cartomatic_fusion::validate::ArenaBounds::default();
    assert_eq!(plan["arena"]["min"], json!(default.min));
    assert_eq!(plan["walls"], json!([]));
    *f.shared.floorplan.write().unwrap() = cartomatic_fusion::floorplan::FloorPlan {
        arena: cartomatic_fusion::floorplan::ArenaRect {
            min: [0.0, 0.0, -0.5],
            max: [12.0, 8.0, 3.0],
        },
        walls: vec![cartomatic_fusion::floorplan::Wall {
            from: [0.0, 0.0],
            to: [12.0, 0.0],
            thickness: 0.1,
        }],
    };
    let plan = get(&f.app, "/api/v1/floorplan").await.json();
    assert_eq!(plan["arena"]["max"], json!([12.0, 8.0, 3.0]));
    assert_eq!(plan["walls"][0]["to"], json!([12.0, 0.0]));
}

/// Issue #16, scenario 8: requests in flight and event streams are capped; past a cap the
/// answer is 503 with `Retry-After` at once, counted, and health still answers.
#[tokio::test]
async fn slow_handlers_are_capped_and_health_still_answers() {
    let cfg = HttpConfig {
        max_concurrent_requests: 3,
        max_event_streams: 2,
        request_timeout_ms: 60_000,
        ..HttpConfig::default()
    };
    // A core that takes every input and never answers: admin requests stay in flight.
    let mut world = World::new(CoreConfig::default());
    fill(&mut world);
    let (shared, rx) = Shared::new(world, Some(TOKEN.into()));
    shared.set_ready(true);
    let app = http::router(shared.clone(), &cfg);
    let bx = id_at(&shared, BOX);
    let uri = format!("/api/v1/admin/objects/{bx}/class");
    let slow = || {
        let app = app.clone();
        let uri = uri.clone();
        tokio::spawn(async move {
            send(
                &app,
                request(
                    Method::PUT,
                    &uri,
                    Some(TOKEN),
                    Some(json!({"class": "fan"})),
                ),
            )
            .await
        })
    };
    let in_flight: Vec<_> = (0..3).map(|_| slow()).collect();
    let start = Instant::now();
    while rx.len() < 3 && start.elapsed() < Duration::from_secs(10) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(rx.len(), 3, "three admin requests waiting on the core");
    let refused = get(&app, "/api/v1/objects").await;
    refused.assert_error(StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(refused.headers[header::RETRY_AFTER], "1");
    let health = get(&app, "/api/v1/health").await;
    assert_eq!(health.status, StatusCode::OK, "health is not capped");
    let metrics = get(&app, "/metrics").await.text();
    assert!(
        metrics.contains("cartomatic_http_refused_total{limit=\"requests\"} 1"),
        "{metrics}"
    );
    for h in in_flight {
        h.abort();
    }
    tokio::time::timeout(Duration::from_secs(5), async {
        while get(&app, "/api/v1/objects").await.status != StatusCode::OK {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .expect("the permits come back when the requests end");

    // Event streams: two open, the third refused, one closed, the next one accepted.
    let open = || {
        app.clone()
            .oneshot(request(Method::GET, "/api/v1/events", None, None))
    };
    let a = open().await.unwrap();
    let b = open().await.unwrap();
    assert_eq!((a.status(), b.status()), (StatusCode::OK, StatusCode::OK));
    let c = open().await.unwrap();
    assert_eq!(c.status(), StatusCode::SERVICE_UNAVAILABLE);
    drop(a);
    let d = open().await.unwrap();
    assert_eq!(
        d.status(),
        StatusCode::OK,
        "a closed stream frees its place"
    );
    let metrics = get(&app, "/metrics").await.text();
    assert!(
        metrics.contains("cartomatic_http_refused_total{limit=\"event_streams\"} 1"),
        "{metrics}"
    );
    drop((b, d));
}

/// Issue #16, scenario 8: at most `[http].max_connections` connections are held; one more waits
/// in the accept queue and is served when one closes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_are_capped() {
    let cfg = HttpConfig {
        max_connections: 2,
        ..HttpConfig::default()
    };
    let f = fixture_with(Some(TOKEN), &cfg);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let listener = http::CappedListener::new(listener, cfg.max_connections);
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(http::serve(listener, f.app.clone(), async move {
        let _ = stop_rx.await;
    }));
    let held: Vec<std::net::TcpStream> = (0..2)
        .map(|_| std::net::TcpStream::connect(addr).unwrap())
        .collect();
    // Let the server accept both (each holds a permit while open).
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(http_get_status(&format!("http://{addr}/api/v1/health")));
    });
    assert!(
        rx.recv_timeout(Duration::from_millis(700)).is_err(),
        "a third connection is not served while two are held"
    );
    drop(held);
    assert_eq!(rx.recv_timeout(Duration::from_secs(10)).unwrap(), 200);
    let _ = stop_tx.send(());
    server.await.unwrap().unwrap();
}

fn http_get_status(url: &str) -> u16 {
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(20)))
        .build()
        .into();
    agent.get(url).call().map_or(0, |r| r.status().as_u16())
}

/// Issue #16, scenario 3: the list pages by id with `limit` and `cursor`.
#[tokio::test]
async fn the_object_list_pages_by_cursor() {
    let f = fixture();
    let all = get(&f.app, "/api/v1/objects").await.json();
    let all = ids(&all);
    assert!(all.len() >= 3, "{all:?}");
    let mut sorted = all.clone();
    sorted.sort();
    assert_eq!(all, sorted, "listed by id");
    for limit in [1, 2] {
        let (mut paged, mut cursor) = (Vec::new(), None::<String>);
        loop {
            let uri = match &cursor {
                Some(c) => format!("/api/v1/objects?limit={limit}&cursor={c}"),
                None => format!("/api/v1/objects?limit={limit}"),
            };
            let page = get(&f.app, &uri).await;
            assert_eq!(page.status, StatusCode::OK);
            let v = page.json();
            let got = ids(&v);
            assert!(got.len() <= limit);
            paged.extend(got);
            match v.get("next").and_then(Value::as_str) {
                Some(n) => cursor = Some(n.to_owned()),
                None => break,
            }
        }
        assert_eq!(paged, all, "limit {limit}");
    }
    let last = all.last().unwrap();
    let v = get(&f.app, &format!("/api/v1/objects?limit=5&cursor={last}"))
        .await
        .json();
    assert!(ids(&v).is_empty() && v.get("next").is_none(), "{v}");
    for bad in ["0", "10001", "x"] {
        get(&f.app, &format!("/api/v1/objects?limit={bad}"))
            .await
            .assert_error(StatusCode::BAD_REQUEST);
    }
}

// ---------------------------------------------------------------------------------------------
// HTTP as clients expect (issue #18, item 2)

async fn get_with(app: &Router, uri: &str, headers: &[(&str, &str)]) -> Answer {
    let mut req = request(Method::GET, uri, None, None);
    for (k, v) in headers {
        req.headers_mut().insert(
            axum::http::HeaderName::from_bytes(k.as_bytes()).unwrap(),
            axum::http::HeaderValue::from_str(v).unwrap(),
        );
    }
    send(app, req).await
}

fn header<'a>(a: &'a Answer, name: &str) -> Option<&'a str> {
    a.headers.get(name).map(|v| v.to_str().unwrap())
}

#[tokio::test]
async fn answers_are_compressed_when_the_client_asks() {
    let f = fixture();
    for uri in [
        "/api/v1/objects",
        "/api/v1/report",
        "/api/v1/report?format=csv",
        "/api/v1/objects.geojson",
    ] {
        let plain = get(&f.app, uri).await;
        assert_eq!(plain.status, StatusCode::OK);
        assert_eq!(header(&plain, "content-encoding"), None, "{uri}");
        let gz = get_with(&f.app, uri, &[("accept-encoding", "gzip")]).await;
        assert_eq!(header(&gz, "content-encoding"), Some("gzip"), "{uri}");
        assert!(header(&gz, "vary").unwrap().contains("accept-encoding"));
        let mut out = Vec::new();
        std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&gz.body[..]), &mut out)
            .unwrap();
        assert_eq!(out, plain.body, "{uri}");
        let zs = get_with(&f.app, uri, &[("accept-encoding", "zstd")]).await;
        assert_eq!(header(&zs, "content-encoding"), Some("zstd"), "{uri}");
        assert_eq!(zstd::decode_all(&zs.body[..]).unwrap(), plain.body, "{uri}");
    }
    // Never the event stream: a compressor would hold its events back.
    let req = {
        let mut r = request(Method::GET, "/api/v1/events", None, None);
        r.headers_mut().insert(
            "accept-encoding",
            axum::http::HeaderValue::from_static("gzip"),
        );
        r
    };
    let res = f.app.clone().oneshot(req).await.unwrap();
    assert_eq!(res.status(), StatusCode::OK);
    assert!(res.headers().get("content-encoding").is_none());
}

#[tokio::test]
async fn a_matching_etag_gets_304_and_a_change_a_new_tag() {
    let f = fixture();
    for uri in [
        "/api/v1/objects",
        "/api/v1/objects?status=resolved",
        "/api/v1/report",
        "/api/v1/objects.geojson",
    ] {
        let first = get(&f.app, uri).await;
        let tag = header(&first, "etag").expect("an ETag").to_owned();
        assert!(tag.starts_with("W/\""), "{tag}");
        let again = get_with(&f.app, uri, &[("if-none-match", &tag)]).await;
        assert_eq!(again.status, StatusCode::NOT_MODIFIED, "{uri}");
        assert!(again.body.is_empty());
        assert_eq!(header(&again, "etag"), Some(tag.as_str()));
        // A list of tags, the strong form of the same tag, and `*` match too; another does not.
        let strong = tag.trim_start_matches("W/").to_owned();
        for inm in [format!("\"x\", {tag}"), strong, "*".to_owned()] {
            let r = get_with(&f.app, uri, &[("if-none-match", &inm)]).await;
            assert_eq!(r.status, StatusCode::NOT_MODIFIED, "{uri} {inm}");
        }
        let other = get_with(&f.app, uri, &[("if-none-match", "W/\"0\"")]).await;
        assert_eq!(other.status, StatusCode::OK);
        assert_eq!(other.body, first.body);
    }
    // A change: the list's tag changes, and the old one no longer matches.
    let old = get(&f.app, "/api/v1/objects").await;
    let old_tag = header(&old, "etag").unwrap().to_owned();
    f.shared
        .world()
        .ingest(&observation("r4", 2, 0, BOX, &["blue_box"]));
    let new = get_with(&f.app, "/api/v1/objects", &[("if-none-match", &old_tag)]).await;
    assert_eq!(new.status, StatusCode::OK);
    assert_ne!(header(&new, "etag").unwrap(), old_tag);

    // From the core's snapshot: its tag, computed once per snapshot.
    let objects = f.shared.world().objects(&Default::default());
    let parts: Vec<Vec<u8>> = objects
        .iter()
        .map(|o| serde_json::to_vec(o).unwrap())
        .collect();
    f.shared.set_snapshot_parts(objects, &parts);
    let snap = f.shared.snapshot(Duration::from_secs(5)).unwrap();
    let from_snap = get(&f.app, "/api/v1/objects").await;
    assert_eq!(header(&from_snap, "etag"), Some(&*snap.etag));
    assert_eq!(
        *snap.etag,
        cartomatic_server::service::etag_of(&from_snap.body)
    );
    let cached = get_with(&f.app, "/api/v1/objects", &[("if-none-match", &snap.etag)]).await;
    assert_eq!(cached.status, StatusCode::NOT_MODIFIED);
}

/// GeoJSON's own JSON Schema (the geojson-schema npm package of geojson/schema, installed by
/// tests/setup.sh into tests/js).
fn geojson_schema() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/js/node_modules/geojson-schema/FeatureCollection.json"
    );
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{path}: {e} (run tests/setup.sh)"));
    serde_json::from_str(&text).unwrap()
}

#[tokio::test]
async fn the_map_as_geojson_validates_against_the_specifications_schema() {
    let schema = geojson_schema();
    let validator = jsonschema::validator_for(&schema).unwrap();
    // In map metres.
    let f = fixture();
    let a = get(&f.app, "/api/v1/objects.geojson").await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(a.content_type(), "application/geo+json");
    let doc = a.json();
    let errors: Vec<String> = validator.iter_errors(&doc).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{errors:?}");
    let features = doc["features"].as_array().unwrap();
    assert_eq!(features.len(), 4);
    let ball = id_at(&f.shared, BALL);
    let fb = features.iter().find(|x| x["id"] == ball.as_str()).unwrap();
    assert_eq!(fb["properties"]["class"], "red_ball");
    assert_eq!(fb["properties"]["status"], "resolved");
    assert!(fb["properties"]["confidence"].as_f64().unwrap() > 0.5);
    assert_eq!(fb["properties"]["size_m"].as_array().unwrap().len(), 3);
    let c = &fb["geometry"]["coordinates"];
    assert!((c[0].as_f64().unwrap() - BALL[0]).abs() < 0.2);
    // The list's filters apply.
    let resolved = get(&f.app, "/api/v1/objects.geojson?status=resolved")
        .await
        .json();
    assert_eq!(resolved["features"].as_array().unwrap().len(), 2);
    get(&f.app, "/api/v1/objects.geojson?status=lost")
        .await
        .assert_error(StatusCode::BAD_REQUEST);
    // Paged as the list: `next` (a foreign member, RFC 7946 §6.1) is the next page's cursor.
    let first = get(&f.app, "/api/v1/objects.geojson?limit=3").await.json();
    assert_eq!(first["features"].as_array().unwrap().len(), 3);
    assert!(validator.iter_errors(&first).next().is_none());
    let next = first["next"].as_str().unwrap();
    let rest = get(
        &f.app,
        &format!("/api/v1/objects.geojson?limit=3&cursor={next}"),
    )
    .await
    .json();
    assert_eq!(rest["features"].as_array().unwrap().len(), 1);
    assert!(rest.get("next").is_none());

    // Georeferenced: WGS 84 longitude and latitude; the map's x axis pointing north (yaw 90°).
    let mut cfg = HttpConfig::default();
    cfg.geojson.origin_lat_deg = Some(48.7);
    cfg.geojson.origin_lon_deg = Some(2.2);
    cfg.geojson.map_yaw_deg = 90.0;
    let g = fixture_with(Some(TOKEN), &cfg);
    let doc = get(&g.app, "/api/v1/objects.geojson").await.json();
    assert!(validator.iter_errors(&doc).next().is_none());
    let ball = id_at(&g.shared, BALL);
    let fb = doc["features"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["id"] == ball.as_str())
        .unwrap();
    let o = g.shared.world().objects(&Default::default());
    let p = o.iter().find(|x| x.id == ball).unwrap().position;
    let (lon, lat) = (
        fb["geometry"]["coordinates"][0].as_f64().unwrap(),
        fb["geometry"]["coordinates"][1].as_f64().unwrap(),
    );
    // x north, y west: 1 m of latitude is 1/111,319.5 degree; of longitude at 48.7°, that over
    // cos 48.7°.
    let m_per_deg = 6_378_137.0 * std::f64::consts::PI / 180.0;
    assert!((lat - (48.7 + p[0] / m_per_deg)).abs() < 1e-9, "{lat}");
    let lon_want = 2.2 - p[1] / (m_per_deg * 48.7f64.to_radians().cos());
    assert!((lon - lon_want).abs() < 1e-9, "{lon} {lon_want}");
}

#[tokio::test]
async fn cors_only_for_the_configured_origins() {
    // Off by default: no CORS headers.
    let f = fixture();
    let a = get_with(
        &f.app,
        "/api/v1/objects",
        &[("origin", "http://tool.local:3000")],
    )
    .await;
    assert_eq!(header(&a, "access-control-allow-origin"), None);

    let cfg = HttpConfig {
        cors_origins: vec!["http://tool.local:3000".into()],
        ..HttpConfig::default()
    };
    let g = fixture_with(Some(TOKEN), &cfg);
    let a = get_with(
        &g.app,
        "/api/v1/objects",
        &[("origin", "http://tool.local:3000")],
    )
    .await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(
        header(&a, "access-control-allow-origin"),
        Some("http://tool.local:3000")
    );
    assert!(
        header(&a, "access-control-expose-headers")
            .unwrap()
            .contains("etag")
    );
    let other = get_with(
        &g.app,
        "/api/v1/objects",
        &[("origin", "http://evil.example")],
    )
    .await;
    assert_eq!(header(&other, "access-control-allow-origin"), None);
    // A preflight for an admin call.
    let mut pre = request(Method::OPTIONS, "/api/v1/admin/merge", None, None);
    for (k, v) in [
        ("origin", "http://tool.local:3000"),
        ("access-control-request-method", "POST"),
        (
            "access-control-request-headers",
            "authorization,content-type",
        ),
    ] {
        pre.headers_mut()
            .insert(k, axum::http::HeaderValue::from_static(v));
    }
    let p = send(&g.app, pre).await;
    assert_eq!(p.status, StatusCode::OK);
    assert!(
        header(&p, "access-control-allow-methods")
            .unwrap()
            .contains("POST")
    );
    assert!(
        header(&p, "access-control-allow-headers")
            .unwrap()
            .contains("authorization")
    );
}

/// `/metrics` as Prometheus reads it: the Prometheus Python client's OpenMetrics parser (strict:
/// `# EOF`, `_total` counters, one `# TYPE` per family) takes the whole page, with its content
/// type.
#[tokio::test]
async fn metrics_parse_with_the_prometheus_clients_openmetrics_parser() {
    let f = fixture();
    get(&f.app, "/api/v1/objects").await;
    let a = get(&f.app, "/metrics").await;
    assert!(
        a.content_type()
            .starts_with("application/openmetrics-text; version=1.0.0")
    );
    let script = r#"
import json, sys
from prometheus_client.openmetrics.parser import text_string_to_metric_families
families = {f.name: (f.type, len(f.samples)) for f in text_string_to_metric_families(sys.stdin.read())}
print(json.dumps(families))
"#;
    let mut child = std::process::Command::new(crate::common::python())
        .args(["-c", script])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::io::Write::write_all(&mut child.stdin.take().unwrap(), &a.body).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "the parser refused /metrics: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let families: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(families["cartomatic_observations_accepted"][0], "counter");
    assert_eq!(families["cartomatic_tracks"][0], "gauge");
    assert_eq!(
        families["cartomatic_http_request_duration_seconds"][0],
        "histogram"
    );
    assert_eq!(families["cartomatic_wall_maps_refused"][0], "counter");
    assert!(families.as_object().unwrap().len() >= 20, "{families}");
}

#[test]
fn cors_and_geojson_settings_are_checked() {
    use cartomatic_server::config::ServerConfig;
    let ok = ServerConfig::parse(
        "[http]\ncors_origins = [\"http://10.0.0.5:3000\", \"*\"]\n\
         [http.geojson]\norigin_lat_deg = 48.7\norigin_lon_deg = 2.2\nmap_yaw_deg = 30\n",
    )
    .unwrap();
    assert_eq!(ok.http.cors_origins.len(), 2);
    assert_eq!(ok.http.geojson.origin_lon_deg, Some(2.2));
    for bad in [
        "[http]\ncors_origins = [\"10.0.0.5\"]\n",
        "[http.geojson]\norigin_lat_deg = 48.7\n",
        "[http.geojson]\norigin_lat_deg = 95\norigin_lon_deg = 2\n",
        "[http.geojson]\nmap_yaw = 3\n",
        "[ros2.wall_map]\nenabled = true\n",
        "[ros2]\nenabled = true\n[ros2.wall_map]\noccupied = 0\n",
    ] {
        assert!(ServerConfig::parse(bad).is_err(), "{bad}");
    }
}
