//! Issue #18, item 1: the live scene for Foxglove (`[foxglove]`). A client speaking the
//! Foxglove WebSocket protocol (subprotocol `foxglove.sdk.v1`: `serverInfo`, `advertise`,
//! `subscribe`, binary message data) receives the scene while a run goes on, in Foxglove's own
//! protobuf schema, decoded here with the `foxglove` crate's message types.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use cartomatic_proto::{FusedObject, keys};
use futures::{SinkExt, StreamExt};
use prost::Message as _;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use zenoh::Wait;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_foxglove_client_receives_the_scene_while_the_run_goes_on() {
    let (model, test) = common::model_and_test();
    let truth = common::arena_with(5, 8.0, 6.0, 41, 1.0, false);
    let stream = common::stream(&truth, 2, 6, 8.0, 6.0, &model, &test, 44);
    let dir = std::env::temp_dir().join(format!("cartomatic-foxglove-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (zp, hp, fp) = (
        common::free_port(),
        common::free_port(),
        common::free_port(),
    );
    let config = dir.join("server.toml");
    std::fs::write(
        &config,
        format!("[foxglove]\nenabled = true\nbind = \"127.0.0.1:{fp}\"\nperiod_ms = 100\n"),
    )
    .unwrap();
    let mut server = common::spawn_server(
        zp,
        hp,
        &dir.join("logs"),
        &["--config".as_ref(), config.as_os_str()],
        &[],
    );

    // The client, as the Foxglove app connects.
    let mut req = format!("ws://127.0.0.1:{fp}")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, response) = tokio_tungstenite::connect_async(req).await.unwrap();
    assert_eq!(
        response.headers().get("sec-websocket-protocol").unwrap(),
        "foxglove.sdk.v1"
    );
    let mut server_info = None;
    let mut channels = Vec::new();
    let start = Instant::now();
    while (server_info.is_none() || channels.len() < 4) && start.elapsed() < Duration::from_secs(20)
    {
        let Ok(Some(Ok(Message::Text(t)))) =
            tokio::time::timeout(Duration::from_secs(5), ws.next()).await
        else {
            continue;
        };
        let v: serde_json::Value = serde_json::from_str(&t).unwrap();
        match v["op"].as_str() {
            Some("serverInfo") => server_info = Some(v),
            Some("advertise") => channels.extend(v["channels"].as_array().unwrap().clone()),
            _ => {}
        }
    }
    assert_eq!(server_info.unwrap()["name"], "cartomatic-server");
    let channel = |topic: &str| {
        channels
            .iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} not advertised: {channels:?}"))
            .clone()
    };
    let scene = channel("/scene");
    assert_eq!(scene["encoding"], "protobuf");
    assert_eq!(scene["schemaName"], "foxglove.SceneUpdate");
    assert_eq!(channel("/tf")["schemaName"], "foxglove.FrameTransforms");
    assert_eq!(channel("/events")["schemaName"], "foxglove.Log");
    let trails = channel("/trails");
    assert_eq!(trails["schemaName"], "foxglove.SceneUpdate");
    ws.send(Message::text(
        serde_json::json!({
            "op": "subscribe",
            "subscriptions": [
                {"id": 7, "channelId": scene["id"]},
                {"id": 8, "channelId": trails["id"]},
            ],
        })
        .to_string(),
    ))
    .await
    .unwrap();

    // The run: observations from two robots while the client watches.
    let session = common::session_connected_to(zp);
    let publishers: Vec<_> = ["r1", "r2"]
        .iter()
        .map(|r| {
            session
                .declare_publisher(keys::observations(r).unwrap())
                .wait()
                .unwrap()
        })
        .collect();
    tokio::time::sleep(Duration::from_millis(300)).await;
    // Frame by frame, as robots drive: their poses change between two scenes.
    let mut frame = None;
    for o in &stream {
        if frame.is_some_and(|f| f != o.frame_seq) {
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        frame = Some(o.frame_seq);
        let p = &publishers[usize::from(o.robot_id == "r2")];
        p.put(serde_json::to_vec(o).unwrap()).wait().unwrap();
    }
    let objects = || -> Vec<FusedObject> {
        let (_, body) = common::http_get(&format!("http://127.0.0.1:{hp}/api/v1/objects"));
        let v: serde_json::Value = serde_json::from_str(&body).unwrap();
        serde_json::from_value(v["objects"].clone()).unwrap()
    };
    // Scenes until one holds the whole map as HTTP serves it.
    let start = Instant::now();
    let mut scenes = 0;
    let (mut full_scene, mut trail) = (false, false);
    while !(full_scene && trail) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "full scene {full_scene}, trail {trail}"
        );
        let Ok(Some(Ok(Message::Binary(b)))) =
            tokio::time::timeout(Duration::from_secs(5), ws.next()).await
        else {
            continue;
        };
        // Message data: opcode 1, the subscription id (u32 LE), the log time (u64 LE), then
        // the message.
        assert_eq!(b[0], 1);
        let subscription = u32::from_le_bytes(b[1..5].try_into().unwrap());
        let update = foxglove::messages::SceneUpdate::decode(&b[13..]).unwrap();
        if subscription == 8 {
            // The robots' paths: a line strip per robot, from their observations' poses.
            trail |= update.entities.iter().any(|e| {
                e.id.starts_with("trail/r") && e.lines.first().is_some_and(|l| l.points.len() >= 2)
            });
            continue;
        }
        assert_eq!(subscription, 7);
        scenes += 1;
        let map = objects();
        let mut got: Vec<&str> = update.entities.iter().map(|e| e.id.as_str()).collect();
        got.sort();
        let mut want: Vec<&str> = map.iter().map(|o| o.id.as_str()).collect();
        want.sort();
        // The final map: every object, at its place, with its label (an earlier scene may
        // hold the same objects before their last observations).
        let same = |e: &foxglove::messages::SceneEntity| {
            map.iter().find(|o| o.id == e.id).is_some_and(|o| {
                let p = e.cubes[0].pose.as_ref().unwrap().position.as_ref().unwrap();
                e.frame_id == "map"
                    && (p.x - o.position[0]).abs() < 1e-9
                    && (p.y - o.position[1]).abs() < 1e-9
                    && e.texts[0]
                        .text
                        .starts_with(o.class.as_deref().unwrap_or("?"))
            })
        };
        if map.iter().map(|o| o.observations).sum::<u64>() == stream.len() as u64
            && got == want
            && update.entities.iter().all(same)
        {
            full_scene = true;
        }
    }
    assert!(scenes >= 1);
    let _ = ws.close(None).await;
    common::stop_gracefully(&mut server);
    // The same run's log: its scene, checked message by message by Foxglove's own classes.
    let files = cartomatic_server::log::log_files(&dir.join("logs")).unwrap();
    let mut scenes_logged = 0;
    for f in &files {
        let doc = crate::log::check_mcap(f);
        assert_eq!(doc["error_count"], 0, "{doc}");
        scenes_logged += doc["checked"]["foxglove.SceneUpdate"].as_u64().unwrap_or(0);
    }
    assert!(scenes_logged >= 1, "{files:?}");
    std::fs::remove_dir_all(&dir).ok();
}
