//! The secure competition set-up (issue #8), with the shipped `config/secure/*.json5` and
//! certificates made by `config/secure/make-certs.sh`: a real robot agent publishes through
//! mutual TLS, user/password and access control; a robot publishing under another robot's key
//! is denied; only the server may answer on the server's queryable; clients without a certificate, with a wrong password or without TLS cannot
//! connect. (Admin routes answering 401 without the token: `tests/http.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_demo::demo;
use cartomatic_proto::{Observation, keys};
use cartomatic_server::app::{self, ServeOptions};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Certificates for 3 robots and the viewer in a fresh folder.
fn certs() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartomatic-certs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let status = std::process::Command::new(repo().join("config/secure/make-certs.sh"))
        .arg(&dir)
        .arg("3")
        .stdout(std::process::Stdio::null())
        .status()
        .expect("config/secure/make-certs.sh (needs openssl)");
    assert!(status.success());
    dir
}

fn set(c: &mut zenoh::Config, key: &str, value: serde_json::Value) {
    c.insert_json5(key, &value.to_string())
        .unwrap_or_else(|e| panic!("{key}: {e}"));
}

fn server_config(certs: &Path, port: u16) -> zenoh::Config {
    let mut c = zenoh::Config::from_file(repo().join("config/secure/server.json5")).unwrap();
    let p = |f: &str| certs.join(f).display().to_string();
    set(
        &mut c,
        "listen/endpoints",
        serde_json::json!([format!("tls/127.0.0.1:{port}")]),
    );
    set(
        &mut c,
        "transport/link/tls/root_ca_certificate",
        p("server/ca.pem").into(),
    );
    set(
        &mut c,
        "transport/link/tls/listen_private_key",
        p("server/server-key.pem").into(),
    );
    set(
        &mut c,
        "transport/link/tls/listen_certificate",
        p("server/server.pem").into(),
    );
    set(
        &mut c,
        "transport/link/tls/connect_private_key",
        p("server/server-key.pem").into(),
    );
    set(
        &mut c,
        "transport/link/tls/connect_certificate",
        p("server/server.pem").into(),
    );
    set(
        &mut c,
        "transport/auth/usrpwd/dictionary_file",
        p("server/credentials.txt").into(),
    );
    c
}

/// `who`'s client configuration (robot.json5 for robots, viewer.json5 for the viewer);
/// `cert: false` leaves the client certificate out, `password` overrides the right one.
fn client_config(
    certs: &Path,
    port: u16,
    who: &str,
    cert: bool,
    password: Option<&str>,
) -> zenoh::Config {
    let file = if who == "viewer" {
        "viewer.json5"
    } else {
        "robot.json5"
    };
    let mut c = zenoh::Config::from_file(repo().join("config/secure").join(file)).unwrap();
    // `who`'s own bundle.
    let p = |f: &str| certs.join(who).join(f).display().to_string();
    set(
        &mut c,
        "connect/endpoints",
        serde_json::json!([format!("tls/127.0.0.1:{port}")]),
    );
    set(
        &mut c,
        "transport/link/tls/root_ca_certificate",
        p("ca.pem").into(),
    );
    if cert {
        set(
            &mut c,
            "transport/link/tls/connect_private_key",
            p(&format!("{who}-key.pem")).into(),
        );
        set(
            &mut c,
            "transport/link/tls/connect_certificate",
            p(&format!("{who}.pem")).into(),
        );
    } else {
        set(
            &mut c,
            "transport/link/tls/connect_private_key",
            serde_json::Value::Null,
        );
        set(
            &mut c,
            "transport/link/tls/connect_certificate",
            serde_json::Value::Null,
        );
    }
    let right = std::fs::read_to_string(certs.join(who).join(format!("{who}.password"))).unwrap();
    set(&mut c, "transport/auth/usrpwd/user", who.into());
    set(
        &mut c,
        "transport/auth/usrpwd/password",
        password.unwrap_or(right.trim()).into(),
    );
    c
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn secure_setup_admits_robots_as_themselves_only() {
    let certs = certs();
    let port = cartomatic_zenoh::loopback::free_port().unwrap();
    let (model, model_file) = demo::demo_model(
        None,
        &std::env::temp_dir().join("cartomatic-e2e-model-cache"),
    )
    .unwrap();
    let sim = demo::simulation(7, 3, 30);
    let log = certs.join("logs");
    let server = app::start(ServeOptions {
        config: demo::server_config(&sim, "127.0.0.1:0", &log, &model_file),
        zenoh: server_config(&certs, port),
        replay: false,
        log: true,
        walls: Some(sim.arena.floor_plan()),
    })
    .await
    .unwrap();

    // The real agent of r1, with its certificate and password, through the access control
    // (advanced publisher, cache, liveliness, status).
    let agent = demo::spawn_agent(
        &sim,
        0,
        &model,
        client_config(&certs, port, "r1", true, None),
        5.0,
        30,
        true,
        Duration::ZERO,
        Duration::from_secs(2),
    )
    .unwrap();
    let stats = tokio::task::spawn_blocking(move || agent.join())
        .await
        .unwrap()
        .unwrap();
    assert!(stats.observations_published > 10, "{stats:?}");
    let start = Instant::now();
    loop {
        let c = server.shared.world().counts();
        if c.fused + c.on_wall >= stats.observations_published
            || start.elapsed() > Duration::from_secs(20)
        {
            assert_eq!(
                c.fused + c.on_wall,
                stats.observations_published,
                "r1 got through"
            );
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let fused_before = server.shared.world().counts().fused;
    let rejected_before = server.shared.metrics.rejected_total();

    // r1 publishing as r2 (r2's key, r2 in the payload) and r2's key with its own id: denied
    // by the access control before anything reaches the server.
    let r1 = zenoh::open(client_config(&certs, port, "r1", true, None))
        .await
        .unwrap();
    let mut impostor: Observation =
        serde_json::from_str(include_str!("../../../data/observation.json")).unwrap();
    impostor.position = [3.0, 3.0, 0.2];
    impostor.frame_seq = 999_999;
    for robot_in_payload in ["r2", "r1"] {
        impostor.robot_id = robot_in_payload.into();
        r1.put(
            keys::observations("r2").unwrap(),
            serde_json::to_vec(&impostor).unwrap(),
        )
        .await
        .unwrap();
    }
    // And a valid one as itself, after them: when it is in, the others had their chance.
    impostor.robot_id = "r1".into();
    r1.put(
        keys::observations("r1").unwrap(),
        serde_json::to_vec(&impostor).unwrap(),
    )
    .await
    .unwrap();
    let start = Instant::now();
    while server.shared.world().counts().fused == fused_before
        && start.elapsed() < Duration::from_secs(10)
    {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(
        server.shared.world().counts().fused,
        fused_before + 1,
        "only r1's own"
    );
    assert!(
        server
            .shared
            .world()
            .robots()
            .iter()
            .all(|r| r.robot_id != "r2"),
        "nothing under r2's key reached the server"
    );
    assert_eq!(
        server.shared.metrics.rejected_total(),
        rejected_before,
        "denied by the access control, not by validation"
    );

    // Only the server may declare the server's queryable: r1 answering on it is not routed.
    let fake = r1
        .declare_queryable(keys::SERVER_OBJECTS)
        .callback(|q| {
            let _ = zenoh::Wait::wait(q.reply(keys::SERVER_OBJECTS, r#"{"objects":["fake"]}"#));
        })
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;

    // The viewer reads the server's object list; a robot may not.
    let viewer = zenoh::open(client_config(&certs, port, "viewer", true, None))
        .await
        .unwrap();
    let replies: Vec<_> = viewer
        .get(keys::SERVER_OBJECTS)
        // Every reply, not one per key: a second answer must show.
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(5))
        .await
        .unwrap()
        .into_iter()
        .filter_map(|r| r.into_result().ok())
        .collect();
    assert_eq!(
        replies.len(),
        1,
        "the viewer gets the object list, and only the server's"
    );
    let list = replies[0].payload().to_bytes();
    assert!(
        !String::from_utf8_lossy(&list).contains("fake"),
        "the answer is the server's"
    );
    fake.undeclare().await.unwrap();
    let robot_replies: Vec<_> = r1
        .get(keys::SERVER_OBJECTS)
        .timeout(Duration::from_secs(2))
        .await
        .unwrap()
        .into_iter()
        .filter_map(|r| r.into_result().ok())
        .collect();
    assert!(
        robot_replies.is_empty(),
        "a robot reads nothing it does not need"
    );

    // No way in without a certificate, with a wrong password, or without TLS.
    assert!(
        zenoh::open(client_config(&certs, port, "r2", false, None))
            .await
            .is_err(),
        "no client certificate"
    );
    assert!(
        zenoh::open(client_config(&certs, port, "r2", true, Some("wrong")))
            .await
            .is_err(),
        "wrong password"
    );
    let mut plain = zenoh::Config::default();
    set(&mut plain, "mode", "client".into());
    set(&mut plain, "scouting/multicast/enabled", false.into());
    set(
        &mut plain,
        "connect/endpoints",
        serde_json::json!([format!("tcp/127.0.0.1:{port}")]),
    );
    assert!(zenoh::open(plain).await.is_err(), "plain TCP");

    let _ = r1.close().await;
    let _ = viewer.close().await;
    server.shutdown().await;
    let _ = std::fs::remove_dir_all(&certs);
}

/// Issue #16, scenario 9: one bundle per device, 0700 folders and 0600 files; a robot's holds
/// the CA certificate, its own certificate, key and password, and nothing of the CA key or of
/// other devices; `--revoke` takes a robot's password out of the server's dictionary.
#[test]
fn credentials_come_in_one_private_bundle_per_device() {
    use std::os::unix::fs::PermissionsExt;
    let certs = certs();
    let names = |dir: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&certs), ["ca", "r1", "r2", "r3", "server", "viewer"]);
    assert_eq!(names(&certs.join("ca")), ["ca-key.pem", "ca.pem"]);
    assert_eq!(
        names(&certs.join("server")),
        ["ca.pem", "credentials.txt", "server-key.pem", "server.pem"]
    );
    for who in ["r1", "r2", "r3", "viewer"] {
        assert_eq!(
            names(&certs.join(who)),
            [
                "ca.pem".to_owned(),
                format!("{who}-key.pem"),
                format!("{who}.password"),
                format!("{who}.pem")
            ],
            "{who}'s bundle holds its own only"
        );
    }
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(&certs), 0o700);
    for dir in names(&certs) {
        let dir = certs.join(dir);
        assert_eq!(mode(&dir), 0o700, "{}", dir.display());
        for f in names(&dir) {
            assert_eq!(mode(&dir.join(&f)), 0o600, "{}/{f}", dir.display());
        }
    }
    let users = |certs: &Path| -> Vec<String> {
        std::fs::read_to_string(certs.join("server/credentials.txt"))
            .unwrap()
            .lines()
            .map(|l| l.split(':').next().unwrap().to_owned())
            .collect()
    };
    assert_eq!(users(&certs), ["r1", "r2", "r3", "viewer"]);
    let status = std::process::Command::new(repo().join("config/secure/make-certs.sh"))
        .args(["--revoke".as_ref(), certs.as_os_str(), "r2".as_ref()])
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    assert_eq!(users(&certs), ["r1", "r3", "viewer"]);
    assert!(!certs.join("r2").exists());
    assert_eq!(mode(&certs.join("server/credentials.txt")), 0o600);
    let _ = std::fs::remove_dir_all(&certs);
}

/// Issue #16, scenario 9: the access control against a robot subscribing to every robot's
/// keys, r1's certificate with r2's password, a put by the viewer; and a revoked robot.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn access_control_holds_against_wildcards_mixed_credentials_and_the_viewer() {
    let certs = certs();
    let port = cartomatic_zenoh::loopback::free_port().unwrap();
    let (_, model_file) = demo::demo_model(
        None,
        &std::env::temp_dir().join("cartomatic-e2e-model-cache"),
    )
    .unwrap();
    let sim = demo::simulation(7, 3, 30);
    let log = certs.join("logs");
    let start_server = || async {
        app::start(ServeOptions {
            config: demo::server_config(&sim, "127.0.0.1:0", &log, &model_file),
            zenoh: server_config(&certs, port),
            replay: false,
            log: true,
            walls: None,
        })
        .await
        .unwrap()
    };
    let server = start_server().await;
    let mut frame = 0u64;
    let mut obs = |robot: &str| {
        let mut o: Observation =
            serde_json::from_str(include_str!("../../../data/observation.json")).unwrap();
        o.robot_id = robot.into();
        o.position = [1.0 + frame as f64, 2.0, 0.2];
        o.frame_seq = frame;
        o.stamp_ns = cartomatic_zenoh::now_ns();
        frame += 1;
        serde_json::to_vec(&o).unwrap()
    };
    // Waits until the server has fused `n` observations in all.
    let fused = |server: &app::Running, n: u64| {
        let start = Instant::now();
        while server.shared.world().counts().fused < n && start.elapsed() < Duration::from_secs(10)
        {
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(300));
        server.shared.world().counts().fused
    };

    // r1 subscribes to every robot's keys; r2 publishes its own observation.
    let r1 = zenoh::open(client_config(&certs, port, "r1", true, None))
        .await
        .unwrap();
    let heard = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let h = std::sync::Arc::clone(&heard);
    let _spy = r1
        .declare_subscriber("cartomatic/v1/robots/**")
        .callback(move |_| {
            h.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .await
        .unwrap();
    let r2 = zenoh::open(client_config(&certs, port, "r2", true, None))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    r2.put(keys::observations("r2").unwrap(), obs("r2"))
        .await
        .unwrap();
    assert_eq!(fused(&server, 1), 1, "r2's own observation is in");
    assert_eq!(
        heard.load(std::sync::atomic::Ordering::Relaxed),
        0,
        "r1's wildcard subscription hears nothing of r2"
    );

    // r1's certificate with r2's user and password: no subject matches both, so nothing it
    // sends is allowed, under r1's key or r2's.
    let mut mixed = client_config(&certs, port, "r1", true, None);
    let r2_password = std::fs::read_to_string(certs.join("r2/r2.password")).unwrap();
    let r2_password = r2_password.trim();
    set(&mut mixed, "transport/auth/usrpwd/user", "r2".into());
    set(
        &mut mixed,
        "transport/auth/usrpwd/password",
        r2_password.into(),
    );
    if let Ok(mixed) = zenoh::open(mixed).await {
        for robot in ["r1", "r2"] {
            mixed
                .put(keys::observations(robot).unwrap(), obs(robot))
                .await
                .unwrap();
        }
        let _ = mixed.close().await;
    }
    // The viewer puts an observation under r3's key and an update on the server's key.
    let viewer = zenoh::open(client_config(&certs, port, "viewer", true, None))
        .await
        .unwrap();
    viewer
        .put(keys::observations("r3").unwrap(), obs("r3"))
        .await
        .unwrap();
    viewer
        .put(keys::SERVER_UPDATES, r#"{"id":"fake"}"#)
        .await
        .unwrap();
    // A sentinel from r2 itself: once it is in, the others had their chance.
    r2.put(keys::observations("r2").unwrap(), obs("r2"))
        .await
        .unwrap();
    assert_eq!(fused(&server, 2), 2, "only r2's own two got in");
    let robots: Vec<String> = server
        .shared
        .world()
        .robots()
        .into_iter()
        .map(|r| r.robot_id)
        .collect();
    assert_eq!(
        robots,
        ["r2"],
        "nothing from r1's session, the mixed one or the viewer"
    );
    assert_eq!(heard.load(std::sync::atomic::Ordering::Relaxed), 0);
    let _ = viewer.close().await;
    let _ = r2.close().await;
    let _ = r1.close().await;
    server.shutdown().await;

    // r2 revoked (its robot stolen, with its bundle): after a restart it cannot connect with
    // its certificate and password.
    let stolen = certs.join("stolen-r2");
    std::fs::create_dir_all(&stolen).unwrap();
    for f in ["ca.pem", "r2.pem", "r2-key.pem", "r2.password"] {
        std::fs::copy(certs.join("r2").join(f), stolen.join(f)).unwrap();
    }
    let status = std::process::Command::new(repo().join("config/secure/make-certs.sh"))
        .args(["--revoke".as_ref(), certs.as_os_str(), "r2".as_ref()])
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    std::fs::rename(&stolen, certs.join("r2")).unwrap();
    let server = start_server().await;
    assert!(
        zenoh::open(client_config(&certs, port, "r2", true, None))
            .await
            .is_err(),
        "the revoked r2 is refused"
    );
    assert!(
        zenoh::open(client_config(&certs, port, "r1", true, None))
            .await
            .is_ok(),
        "r1 still connects"
    );
    server.shutdown().await;
    let _ = std::fs::remove_dir_all(&certs);
}
