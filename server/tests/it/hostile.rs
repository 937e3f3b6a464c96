//! Bad-input campaign (issue #8): 100,000 hostile observations (`cartomatic_demo::hostile`:
//! invalid JSON, NaN and infinity, deep nesting, huge arrays, oversize payloads, wrong robot for
//! the key, bad keys, unknown classes, far outside the arena, bad covariances, empty sets, huge
//! sizes) mixed with a valid stream, published over Zenoh to a real `server` process. The
//! server must stay up, reject every hostile message with its reason (counted per reason in
//! `/metrics`), accept every valid one, and end with the object list that the valid stream alone
//! gives.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_demo::hostile::{HostileKind, hostile};
use cartomatic_fusion::world::{CoreConfig, ObjectFilter, World};
use cartomatic_proto::{FusedObject, Observation, keys};
use rand::SeedableRng;
use std::collections::BTreeMap;
use std::process::Command;
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

const HOSTILE: usize = 100_000;

/// `cartomatic_messages_rejected_total{reason="..."}` and the accepted counter from `/metrics`.
fn counters(base: &str) -> (u64, BTreeMap<String, u64>) {
    let (status, text) = common::http_get(&format!("{base}/metrics"));
    assert_eq!(status, 200);
    let mut rejected = BTreeMap::new();
    let mut accepted = 0;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("cartomatic_messages_rejected_total{reason=\"") {
            let (reason, value) = rest.split_once("\"} ").unwrap();
            rejected.insert(reason.to_owned(), value.trim().parse().unwrap());
        } else if let Some(v) = line.strip_prefix("cartomatic_observations_accepted_total ") {
            accepted = v.trim().parse().unwrap();
        }
    }
    (accepted, rejected)
}

fn objects(base: &str) -> Vec<FusedObject> {
    let (status, body) = common::http_get(&format!("{base}/api/v1/objects"));
    assert_eq!(status, 200);
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    serde_json::from_value(v["objects"].clone()).unwrap()
}

#[test]
fn hostile_messages_are_all_rejected_by_reason_and_change_nothing() {
    let (model, test) = common::model_and_test();
    let truth = common::arena(40, 10.0, 8.0, 21);
    let valid: Vec<Observation> = common::stream(&truth, 7, 25, 10.0, 8.0, &model, &test, 22);
    assert!(valid.len() > 500, "{} valid observations", valid.len());

    // The reference: the valid stream alone, through the same pure core.
    let mut reference = World::new(CoreConfig::default());
    reference.add_model(&model.info()).unwrap();
    for o in &valid {
        reference.ingest(o);
    }
    let reference = reference.objects(&ObjectFilter::default());

    let dir = std::env::temp_dir().join(format!("cartomatic-hostile-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let model_file = dir.join("model.json");
    model.save(&model_file).unwrap();
    let (zp, hp) = (common::free_port(), common::free_port());
    let server_started = Instant::now();
    let mut child = common::spawn_server(
        zp,
        hp,
        &dir.join("logs"),
        &[
            "--no-replay".as_ref(),
            "--model".as_ref(),
            model_file.as_os_str(),
        ],
        &[],
    );
    let base = format!("http://127.0.0.1:{hp}");

    let session = common::session_connected_to(zp);
    // Let the server's subscriber routes reach this session (messages put before are lost),
    // and let its start-up re-sync for this new peer pass (within 2 s: `ingest::start`).
    // While that re-sync's two subscribers overlap, invalid messages can be counted twice
    // (valid ones are de-duplicated: the overlap is what keeps the caches' history safe);
    // this campaign measures the steady state.
    std::thread::sleep(Duration::from_secs(3));
    let mut publishers: BTreeMap<String, zenoh::pubsub::Publisher<'_>> = BTreeMap::new();
    let mut put = |key: &str, payload: Vec<u8>| {
        let p = publishers.entry(key.to_owned()).or_insert_with(|| {
            session
                .declare_publisher(key.to_owned())
                .congestion_control(CongestionControl::Block)
                .wait()
                .unwrap()
        });
        p.put(payload).wait().unwrap();
    };

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    let mut expected: BTreeMap<String, u64> = BTreeMap::new();
    let per_valid = HOSTILE.div_ceil(valid.len());
    let mut sent_hostile = 0usize;
    for o in &valid {
        let key = keys::observations(&o.robot_id).unwrap();
        put(&key, serde_json::to_vec(o).unwrap());
        for _ in 0..per_valid {
            if sent_hostile == HOSTILE {
                break;
            }
            let kind = HostileKind::draw(&mut rng);
            let (k, payload) = hostile(kind, o, &mut rng);
            put(&k, payload);
            *expected
                .entry(kind.reason().label().to_owned())
                .or_default() += 1;
            sent_hostile += 1;
        }
    }
    assert_eq!(sent_hostile, HOSTILE);

    // Everything arrives and is accounted for.
    let start = Instant::now();
    let total = (valid.len() + HOSTILE) as u64;
    let (accepted, rejected) = loop {
        let (a, r) = counters(&base);
        if a + r.values().sum::<u64>() >= total || start.elapsed() > Duration::from_secs(120) {
            break (a, r);
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(child.try_wait().unwrap().is_none(), "the server died");
    assert_eq!(
        accepted,
        valid.len() as u64,
        "every valid observation accepted"
    );
    let rejected: BTreeMap<String, u64> = rejected.into_iter().filter(|(_, n)| *n > 0).collect();
    assert_eq!(
        rejected, expected,
        "every hostile message rejected with its reason"
    );
    println!(
        "{} valid, {HOSTILE} hostile: rejected by reason {rejected:?}",
        valid.len()
    );

    // The valid traffic's result is what it is without the hostile messages.
    // (the list is served from the core's snapshot of its last tick: wait for it to catch up)
    let start = Instant::now();
    let got = loop {
        let got = objects(&base);
        let n: u64 = got.iter().map(|o| o.observations).sum();
        if n == valid.len() as u64 || start.elapsed() > Duration::from_secs(10) {
            break got;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(got.len(), reference.len());
    for (g, r) in got.iter().zip(&reference) {
        assert_eq!(
            (&g.id, &g.class, g.status, g.observations, &g.robots),
            (&r.id, &r.class, r.status, r.observations, &r.robots)
        );
        for i in 0..3 {
            assert!((g.position[i] - r.position[i]).abs() < 1e-9, "{}", g.id);
        }
    }
    let (status, _) = common::http_get(&format!("{base}/api/v1/health"));
    assert_eq!(status, 200, "the server still answers");
    let (_, metrics) = common::http_get(&format!("{base}/metrics"));
    let unlogged: u64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("cartomatic_rejected_unlogged_total "))
        .map(|v| v.trim().parse().unwrap())
        .unwrap();

    let _ = session.close().wait();
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let ran = server_started.elapsed().as_secs_f64();

    // Issue #16, scenario 4: the `/rejected` channel keeps to its byte budget
    // (`[log].rejected_bytes_per_s`, 256 KiB/s by default, bursts of one second's worth), so
    // garbage cannot fill the disk; what it does not write is counted.
    let (mut logged, mut logged_bytes) = (0u64, 0usize);
    cartomatic_server::log::read_dir(&dir.join("logs"), |rec| {
        if rec.channel == cartomatic_server::log::Channel::Rejected {
            logged += 1;
            logged_bytes += rec.data.len();
        }
    })
    .unwrap();
    let budget = 256.0 * 1024.0 * (ran + 1.0);
    println!(
        "/rejected: {logged} records, {logged_bytes} bytes in {ran:.1} s (budget {budget:.0}); \
         {unlogged} counted, not written"
    );
    assert!(
        (logged_bytes as f64) <= budget,
        "{logged_bytes} bytes over {budget:.0}"
    );
    assert!(unlogged > 0, "the campaign is larger than the budget");
    assert_eq!(
        logged + unlogged,
        HOSTILE as u64,
        "each rejection logged or counted"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
