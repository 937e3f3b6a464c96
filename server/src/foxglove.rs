//! The live scene for Foxglove (`[foxglove]`, off by default): the `foxglove` crate's WebSocket
//! server (the Foxglove WebSocket protocol, which the Foxglove app opens with "Open connection"
//! → `ws://<server>:8765`), with Foxglove's own well-known schemas in protobuf:
//!
//! - `/scene` (`foxglove.SceneUpdate`, every `period_ms`): a cube and a label per object in its
//!   class colour, as in the MCAP log's `/scene`, with a deletion for each object removed since;
//! - `/tf` (`foxglove.FrameTransforms`): `map` → `<robot>/base_link` for each robot with a pose;
//! - `/events` (`foxglove.Log`): each object created, changed or removed, as it happens.
//!
//! Messages go only to channels a client subscribed to, so with nobody connected the task
//! does no more than read the snapshot once a period.

use crate::log::{MIN_CUBE_SIDE, class_colour, object_label};
use crate::service::{ObjectEvent, Shared};
use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, FrameTransforms, KeyValuePair, Log, Pose, Quaternion,
    SceneEntity, SceneEntityDeletion, SceneUpdate, TextPrimitive, Timestamp, Vector3,
};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Duration;

/// `[foxglove]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FoxgloveConfig {
    /// Serve the live scene.
    pub enabled: bool,
    /// Address of the WebSocket server (`host:port`; Foxglove's default is port 8765).
    pub bind: String,
    /// Time between two scenes (ms).
    pub period_ms: u64,
}

impl Default for FoxgloveConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            bind: "127.0.0.1:8765".into(),
            period_ms: 500,
        }
    }
}

/// Why the live scene could not start.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveStartError {
    /// `bind` is not `host:port`.
    #[error("[foxglove].bind {0:?}: expected host:port")]
    Bind(String),
    /// The WebSocket server did not start.
    #[error("[foxglove]: {0}")]
    Server(#[from] foxglove::FoxgloveError),
}

/// The running live scene.
#[derive(Debug)]
pub struct FoxgloveLive {
    /// The context binds the channels to the server: dropped, they would be disconnected.
    _ctx: Arc<foxglove::Context>,
    server: foxglove::WebSocketServerHandle,
    task: tokio::task::JoinHandle<()>,
    events: tokio::task::JoinHandle<()>,
    /// The port it listens on (the configured one, or the one chosen for port 0).
    pub port: u16,
}

impl FoxgloveLive {
    /// Stops the server and its tasks.
    pub fn stop(self) {
        self.task.abort();
        self.events.abort();
        let _ = self.server.stop();
    }
}

fn stamp(ns: u64) -> Option<Timestamp> {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Some(Timestamp::new(sec, (ns % 1_000_000_000) as u32))
}

fn v3(v: [f64; 3]) -> Option<Vector3> {
    let f = |x: f64| if x.is_finite() { x } else { 0.0 };
    Some(Vector3 {
        x: f(v[0]),
        y: f(v[1]),
        z: f(v[2]),
    })
}

fn rgba(c: [f64; 4]) -> Option<Color> {
    Some(Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    })
}

fn identity() -> Option<Quaternion> {
    Some(Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    })
}

/// The scene of `objects`, with deletions for `removed`, in `map`.
pub fn scene(
    objects: &[cartomatic_proto::FusedObject],
    removed: &[String],
    stamp_ns: u64,
    classes: &cartomatic_fusion::classes::ClassList,
) -> SceneUpdate {
    let entities = objects
        .iter()
        .map(|o| {
            let size = o.size.map(|s| s.max(MIN_CUBE_SIDE));
            let p = o.position;
            let at = |z: f64| {
                Some(Pose {
                    position: v3([p[0], p[1], z]),
                    orientation: identity(),
                })
            };
            SceneEntity {
                timestamp: stamp(stamp_ns),
                frame_id: "map".into(),
                id: o.id.clone(),
                cubes: vec![CubePrimitive {
                    pose: at(p[2]),
                    size: v3(size),
                    color: rgba(class_colour(o.class.as_deref(), classes)),
                }],
                texts: vec![TextPrimitive {
                    pose: at(p[2] + size[2] / 2.0 + 0.1),
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: rgba([1.0, 1.0, 1.0, 1.0]),
                    text: object_label(o),
                }],
                metadata: vec![
                    KeyValuePair {
                        key: "status".into(),
                        value: format!("{:?}", o.status).to_lowercase(),
                    },
                    KeyValuePair {
                        key: "observations".into(),
                        value: o.observations.to_string(),
                    },
                    KeyValuePair {
                        key: "robots".into(),
                        value: o.robots.join(","),
                    },
                ],
                ..SceneEntity::default()
            }
        })
        .collect();
    let deletions = removed
        .iter()
        .map(|id| SceneEntityDeletion {
            timestamp: stamp(stamp_ns),
            r#type: 0, // MATCHING_ID
            id: id.clone(),
        })
        .collect();
    SceneUpdate {
        deletions,
        entities,
    }
}

/// Starts the WebSocket server and its publishing tasks on the current tokio runtime.
pub async fn start(
    shared: Arc<Shared>,
    cfg: &FoxgloveConfig,
) -> Result<FoxgloveLive, FoxgloveStartError> {
    let (host, port) = cfg
        .bind
        .rsplit_once(':')
        .and_then(|(h, p)| {
            Some((
                h.trim_matches(['[', ']']).to_owned(),
                p.parse::<u16>().ok()?,
            ))
        })
        .ok_or_else(|| FoxgloveStartError::Bind(cfg.bind.clone()))?;
    let ctx = foxglove::Context::new();
    let scene_ch = ctx.channel_builder("/scene").build::<SceneUpdate>();
    let tf_ch = ctx.channel_builder("/tf").build::<FrameTransforms>();
    let events_ch = ctx.channel_builder("/events").build::<Log>();
    let server = ctx
        .websocket_server()
        .name("cartomatic-server")
        .bind(host, port)
        .start()
        .await?;
    let port = server.port();
    let period = Duration::from_millis(cfg.period_ms.max(20));
    let task = {
        let shared = Arc::clone(&shared);
        tokio::spawn(async move {
            let mut sent = crate::service::SentIds::default();
            let mut tick = tokio::time::interval(period);
            loop {
                tick.tick().await;
                let now = crate::service::now_ns();
                if scene_ch.has_sinks() {
                    let objects = shared.current_objects();
                    let removed = sent.removed_since(&objects);
                    scene_ch.log(&scene(&objects, &removed, now, &shared.classes));
                }
                if tf_ch.has_sinks() {
                    let transforms = shared
                        .world()
                        .robots()
                        .into_iter()
                        .filter_map(|r| {
                            let p = r.pose?;
                            let q = p.orientation;
                            Some(FrameTransform {
                                timestamp: stamp(now),
                                parent_frame_id: "map".into(),
                                child_frame_id: format!("{}/base_link", r.robot_id),
                                translation: v3(p.position),
                                rotation: Some(Quaternion {
                                    x: q[0],
                                    y: q[1],
                                    z: q[2],
                                    w: q[3],
                                }),
                            })
                        })
                        .collect();
                    tf_ch.log(&FrameTransforms { transforms });
                }
            }
        })
    };
    let events = {
        let mut rx = shared.events.subscribe();
        tokio::spawn(async move {
            loop {
                let event = match rx.recv().await {
                    Ok(e) => e,
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
                };
                if !events_ch.has_sinks() {
                    continue;
                }
                let message = match &*event {
                    ObjectEvent::Updated(json) => {
                        format!("updated {}", String::from_utf8_lossy(json))
                    }
                    ObjectEvent::Removed(id) => format!("removed {id}"),
                };
                events_ch.log(&Log {
                    timestamp: stamp(crate::service::now_ns()),
                    level: 2, // INFO
                    message,
                    name: "cartomatic.objects".into(),
                    ..Log::default()
                });
            }
        })
    };
    Ok(FoxgloveLive {
        _ctx: ctx,
        server,
        task,
        events,
        port,
    })
}
