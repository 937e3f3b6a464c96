//! The live scene for Foxglove (`[foxglove]`, off by default): the `foxglove` crate's WebSocket
//! server (the Foxglove WebSocket protocol, which the Foxglove app opens with "Open connection"
//! → `ws://<server>:8765`), with Foxglove's own well-known schemas in protobuf:
//!
//! - `/scene` (`foxglove.SceneUpdate`, every `period_ms`): a cube and a label per object in its
//!   class colour, as in the MCAP log's `/scene`, with a deletion for each object removed since;
//! - `/tf` (`foxglove.FrameTransforms`): `map` → `<robot>/base_link` for each robot with a pose;
//! - `/trails` (`foxglove.SceneUpdate`): each robot's path so far, a line strip of its last
//!   [`TRAIL_POINTS`] positions 5 cm or more apart;
//! - `/events` (`foxglove.Log`): each object created, changed or removed, as it happens.
//!
//! Messages go only to channels a client subscribed to, so with nobody connected the task
//! does no more than read the snapshot once a period.

use crate::log::{color, scene_update, stamp, vector3};
use crate::service::{ObjectEvent, Shared};
use foxglove::messages::{
    FrameTransforms, LinePrimitive, Log, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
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

/// Positions kept per robot trail.
pub const TRAIL_POINTS: usize = 2000;

/// The robots' paths: a position is added when the robot moved 5 cm or more.
#[derive(Debug, Default)]
pub struct Trails(std::collections::BTreeMap<String, std::collections::VecDeque<[f64; 3]>>);

impl Trails {
    /// Adds `robot`'s position `p`.
    pub fn push(&mut self, robot: &str, p: [f64; 3]) {
        let trail = self.0.entry(robot.to_owned()).or_default();
        let moved = trail
            .back()
            .is_none_or(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= 0.05);
        if moved && p.iter().all(|v| v.is_finite()) {
            if trail.len() == TRAIL_POINTS {
                trail.pop_front();
            }
            trail.push_back(p);
        }
    }

    /// The trails as a scene: a line strip per robot, in `map`.
    pub fn scene(&self, stamp_ns: u64) -> SceneUpdate {
        let entities = self
            .0
            .iter()
            .filter(|(_, t)| t.len() >= 2)
            .map(|(robot, t)| SceneEntity {
                timestamp: stamp(stamp_ns),
                frame_id: "map".into(),
                id: format!("trail/{robot}"),
                lines: vec![LinePrimitive {
                    r#type: 0, // LINE_STRIP
                    pose: Some(Pose {
                        position: vector3([0.0; 3]),
                        orientation: Some(Quaternion {
                            w: 1.0,
                            ..Quaternion::default()
                        }),
                    }),
                    thickness: 0.03,
                    scale_invariant: false,
                    points: t
                        .iter()
                        .map(|p| Point3 {
                            x: p[0],
                            y: p[1],
                            z: p[2],
                        })
                        .collect(),
                    color: color([0.2, 0.6, 1.0, 0.8]),
                    ..LinePrimitive::default()
                }],
                ..SceneEntity::default()
            })
            .collect();
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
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
    let trails_ch = ctx.channel_builder("/trails").build::<SceneUpdate>();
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
            let mut trails = Trails::default();
            let mut tick = tokio::time::interval(period);
            loop {
                tick.tick().await;
                let now = crate::service::now_ns();
                if scene_ch.has_sinks() {
                    let objects = shared.current_objects();
                    let removed = sent.removed_since(&objects);
                    scene_ch.log(&scene_update(
                        objects.iter(),
                        &removed,
                        now,
                        &shared.classes,
                    ));
                }
                let robots = shared.world().robots();
                for r in &robots {
                    if let Some(p) = &r.pose {
                        trails.push(&r.robot_id, p.position);
                    }
                }
                if trails_ch.has_sinks() {
                    trails_ch.log(&trails.scene(now));
                }
                if tf_ch.has_sinks() {
                    let transforms = robots
                        .into_iter()
                        .filter_map(|r| {
                            let p = r.pose?;
                            Some(crate::log::frame_transform(&r.robot_id, &p, now))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trail_keeps_moves_of_5_cm_and_its_last_points() {
        let mut t = Trails::default();
        t.push("r1", [0.0, 0.0, 0.0]);
        t.push("r1", [0.01, 0.0, 0.0]); // 1 cm: not a move
        t.push("r1", [0.1, 0.0, 0.0]);
        t.push("r1", [f64::NAN, 0.0, 0.0]);
        let scene = t.scene(1);
        assert_eq!(scene.entities.len(), 1);
        assert_eq!(scene.entities[0].id, "trail/r1");
        assert_eq!(scene.entities[0].lines[0].points.len(), 2);
        for k in 0..TRAIL_POINTS + 10 {
            t.push("r2", [k as f64, 0.0, 0.0]);
        }
        let scene = t.scene(1);
        let r2 = scene
            .entities
            .iter()
            .find(|e| e.id == "trail/r2")
            .map(|e| &e.lines[0]);
        let points = &r2.map(|l| l.points.clone()).unwrap_or_default();
        assert_eq!(points.len(), TRAIL_POINTS);
        assert_eq!(points.first().map(|p| p.x), Some(10.0));
    }
}
