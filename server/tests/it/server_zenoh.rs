//! The server process end to end on loopback: observations in over Zenoh, the object list on
//! the Zenoh queryable and changes on the updates key; admin corrections over HTTP that
//! survive a SIGKILL and restart.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_proto::{FusedObject, keys};
use std::process::Child;
use std::time::{Duration, Instant};
use zenoh::Wait;

const TOKEN: &str = "s3cret-test-token";

fn start(zp: u16, hp: u16, dir: &std::path::Path) -> Child {
    common::spawn_server(zp, hp, dir, &[], &[("CARTOMATIC_ADMIN_TOKEN", TOKEN)])
}

fn admin(method: &str, url: &str, body: Option<serde_json::Value>, token: Option<&str>) -> u16 {
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    let auth = token.map(|t| format!("Bearer {t}"));
    let r = match (method, body) {
        ("PUT", Some(b)) => {
            let mut req = agent.put(url);
            if let Some(a) = &auth {
                req = req.header("Authorization", a);
            }
            req.send_json(b)
        }
        ("POST", Some(b)) => {
            let mut req = agent.post(url);
            if let Some(a) = &auth {
                req = req.header("Authorization", a);
            }
            req.send_json(b)
        }
        _ => {
            let mut req = agent.delete(url);
            if let Some(a) = &auth {
                req = req.header("Authorization", a);
            }
            req.call()
        }
    };
    r.map(|r| r.status().as_u16()).unwrap_or(0)
}

fn objects(base: &str) -> Vec<FusedObject> {
    let (_, body) = common::http_get(&format!("{base}/api/v1/objects"));
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    serde_json::from_value(v["objects"].clone()).unwrap()
}

fn wait_for(mut f: impl FnMut() -> bool, secs: u64, what: &str) {
    let start = Instant::now();
    while start.elapsed().as_secs() < secs {
        if f() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("timed out waiting for {what}");
}

#[test]
fn queryable_updates_and_admin_actions_that_survive_a_kill() {
    let (model, test) = common::model_and_test();
    let truth = common::arena_with(6, 8.0, 6.0, 31, 1.0, false);
    let stream = common::stream(&truth, 2, 6, 8.0, 6.0, &model, &test, 32);
    let dir = std::env::temp_dir().join(format!("cartomatic-zenoh-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (zp, hp) = (common::free_port(), common::free_port());
    let base = format!("http://127.0.0.1:{hp}");
    let mut server = start(zp, hp, &dir);

    let session = common::session_connected_to(zp);
    let updates = session
        .declare_subscriber(keys::SERVER_UPDATES)
        .wait()
        .unwrap();
    let mut publishers = std::collections::BTreeMap::new();
    for o in &stream {
        if !publishers.contains_key(&o.robot_id) {
            let p = session
                .declare_publisher(keys::observations(&o.robot_id).unwrap())
                .wait()
                .unwrap();
            publishers.insert(o.robot_id.clone(), p);
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    for o in &stream {
        publishers[&o.robot_id]
            .put(serde_json::to_vec(o).unwrap())
            .wait()
            .unwrap();
    }
    let n = stream.len() as u64;
    wait_for(
        || objects(&base).iter().map(|o| o.observations).sum::<u64>() == n,
        30,
        "all observations in the object list",
    );
    let before = objects(&base);

    // The queryable answers the same list as HTTP.
    let replies = session.get(keys::SERVER_OBJECTS).wait().unwrap();
    let reply = replies
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&reply.result().unwrap().payload().to_bytes()).unwrap();
    let over_zenoh: Vec<FusedObject> = serde_json::from_value(v["objects"].clone()).unwrap();
    assert_eq!(over_zenoh, before);
    // Every object was announced on the updates key.
    let mut announced = std::collections::BTreeSet::new();
    while let Ok(Some(s)) = updates.recv_timeout(Duration::from_millis(200)) {
        if let Ok(o) = serde_json::from_slice::<FusedObject>(&s.payload().to_bytes()) {
            announced.insert(o.id);
        }
    }
    for o in &before {
        assert!(announced.contains(&o.id), "{} never announced", o.id);
    }

    // Admin: no token, wrong token → 401; with the token: set a class, merge, delete.
    let (a, b, c) = (&before[0].id, &before[1].id, &before[2].id);
    let set = format!("{base}/api/v1/admin/objects/{a}/class");
    let body = serde_json::json!({"class": "plant"});
    assert_eq!(admin("PUT", &set, Some(body.clone()), None), 401);
    assert_eq!(admin("PUT", &set, Some(body.clone()), Some("wrong")), 401);
    assert_eq!(admin("PUT", &set, Some(body), Some(TOKEN)), 200);
    let merge = format!("{base}/api/v1/admin/merge");
    assert_eq!(
        admin(
            "POST",
            &merge,
            Some(serde_json::json!({"keep": a, "absorb": b})),
            Some(TOKEN)
        ),
        200
    );
    let del = format!("{base}/api/v1/admin/objects/{c}");
    assert_eq!(admin("DELETE", &del, None, Some(TOKEN)), 204);
    wait_for(
        || objects(&base).len() == before.len() - 2,
        5,
        "the admin changes in the list",
    );
    let after = objects(&base);

    // Kill at once: every acknowledged admin action is already on disk.
    server.kill().unwrap();
    server.wait().unwrap();
    let mut server = start(zp, hp, &dir);
    let replayed = objects(&base);
    assert_eq!(replayed, after);
    let fixed = replayed.iter().find(|o| o.id == *a).unwrap();
    assert_eq!(fixed.class.as_deref(), Some("plant"));
    assert_eq!(fixed.confidence, 1.0);
    assert_eq!(
        fixed.observations,
        before[0].observations + before[1].observations
    );
    assert!(!replayed.iter().any(|o| o.id == *b || o.id == *c));
    server.kill().unwrap();
    server.wait().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
