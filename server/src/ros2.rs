//! The fused map for ROS 2, natively over rmw_zenoh (`[ros2]`, off by default): RViz2,
//! Foxglove and the mapping team's ROS 2 nodes see it as their own topics.
//!
//! Every `period_ms` the server publishes, in its node's namespace (`/cartomatic` by default):
//!
//! - `markers`: a `visualization_msgs/msg/MarkerArray` with a box and a label per object,
//!   coloured by class ([`cartomatic_ros::markers`]), and a `DELETE` for each object removed
//!   since the last one (merged or deleted), so a viewer that keeps markers drops them;
//! - `objects`: the whole map as a `vision_msgs/msg/Detection3DArray`.
//!
//! Both in `frame_id` (`map`), with rmw_zenoh's attachment; the node and its two publications
//! are in the ROS graph (liveliness tokens), so `ros2 topic list` shows them. The map is sent
//! whole each period, so a viewer that starts late has it within one period.

use crate::service::Shared;
use cartomatic_ros::rmw::{Attachment, Entity, Graph, Qos, gid};
use cartomatic_ros::types::{self, MsgType};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::Duration;

/// The `[ros2]` table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Config {
    /// Publish the map to ROS 2.
    pub enabled: bool,
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The server node's namespace.
    pub namespace: String,
    /// The server node's name.
    pub node: String,
    /// Time between publications (ms).
    pub period_ms: u64,
    /// The frame of the map.
    pub frame_id: String,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            enabled: false,
            domain: 0,
            namespace: "/cartomatic".into(),
            node: "cartomatic_server".into(),
            period_ms: 1000,
            frame_id: "map".into(),
        }
    }
}

/// The topics, relative to the namespace.
pub const MARKERS_TOPIC: &str = "markers";
/// See [`MARKERS_TOPIC`].
pub const OBJECTS_TOPIC: &str = "objects";

/// Why the ROS 2 output could not start.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    /// A bad namespace or node name.
    #[error("[ros2]: {0}")]
    Name(#[from] cartomatic_ros::rmw::BadName),
    /// Zenoh refused a declaration.
    #[error("[ros2]: zenoh: {0}")]
    Zenoh(String),
}

struct Output {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
}

impl Output {
    async fn put(&mut self, payload: Vec<u8>) -> zenoh::Result<()> {
        let a = Attachment::next(&mut self.sequence, crate::service::now_ns(), self.gid);
        self.publisher
            .put(payload)
            .attachment(a.encode().to_vec())
            .await
    }
}

/// The running output: its task and its tokens.
#[derive(Debug)]
pub struct Ros2Output {
    task: tokio::task::JoinHandle<()>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
}

impl Ros2Output {
    /// Stops publishing.
    pub fn stop(self) {
        self.task.abort();
    }
}

/// Starts the output on `session`.
pub async fn start(
    shared: Arc<Shared>,
    session: &zenoh::Session,
    cfg: &Ros2Config,
) -> Result<Ros2Output, Ros2Error> {
    let z = |e: zenoh::Error| Ros2Error::Zenoh(e.to_string());
    let graph = Graph::new(cfg.domain, &cfg.namespace, &cfg.node)?;
    let zid = session.zid().to_string();
    let mut tokens = vec![
        session
            .liveliness()
            .declare_token(graph.node_token(&zid, 0))
            .await
            .map_err(z)?,
    ];
    let mut publication = async |entity: u32, topic: &str, ty: &MsgType| {
        let token =
            graph.entity_token(&zid, 0, entity, Entity::Publisher, topic, ty, &Qos::DEFAULT)?;
        let publisher = session
            .declare_publisher(graph.topic_key(topic, ty)?)
            .await
            .map_err(z)?;
        tokens.push(
            session
                .liveliness()
                .declare_token(token.clone())
                .await
                .map_err(z)?,
        );
        Ok::<_, Ros2Error>(Output {
            publisher,
            gid: gid(&token),
            sequence: 0,
        })
    };
    let mut markers = publication(1, MARKERS_TOPIC, &types::MARKER_ARRAY).await?;
    let mut detections = publication(2, OBJECTS_TOPIC, &types::DETECTION3D_ARRAY).await?;
    let (period, frame_id) = (
        Duration::from_millis(cfg.period_ms.max(10)),
        cfg.frame_id.clone(),
    );
    let task = tokio::spawn(async move {
        let mut last: BTreeSet<String> = BTreeSet::new();
        let mut tick = tokio::time::interval(period);
        loop {
            tick.tick().await;
            let objects = match shared.snapshot(crate::service::SNAPSHOT_MAX_AGE) {
                Some(s) => Arc::clone(&s.objects),
                None => Arc::new(
                    shared
                        .world()
                        .objects(&cartomatic_fusion::world::ObjectFilter::default()),
                ),
            };
            let now: BTreeSet<String> = objects.iter().map(|o| o.id.clone()).collect();
            let removed: Vec<String> = last.difference(&now).cloned().collect();
            let stamp = crate::service::now_ns();
            let classes = &shared.classes;
            let colour = |c: &str| {
                classes
                    .index(c)
                    .map_or(cartomatic_ros::markers::UNRESOLVED, |k| classes.colour(k))
            };
            let m =
                cartomatic_ros::markers::marker_array(&objects, &removed, colour, stamp, &frame_id);
            let d = cartomatic_ros::markers::map_detections(&objects, stamp, &frame_id);
            let (m, d) = (
                cartomatic_ros::cdr::encode(&m),
                cartomatic_ros::cdr::encode(&d),
            );
            if let Err(e) = markers.put(m).await {
                tracing::warn!("ROS 2 markers publish failed: {e}");
            }
            if let Err(e) = detections.put(d).await {
                tracing::warn!("ROS 2 objects publish failed: {e}");
            }
            last = now;
        }
    });
    Ok(Ros2Output {
        task,
        _tokens: tokens,
    })
}
