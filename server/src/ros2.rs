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
//!
//! With `[ros2.wall_map]`, the node also subscribes to the mapping team's occupancy map
//! (`nav_msgs/msg/OccupancyGrid` on `/map`, as slam_toolbox, cartographer or map_server
//! publish it, TRANSIENT_LOCAL: a map published before the server started is fetched from the
//! publisher's cache) and uses its walls as the wall mask, updated with each new map
//! ([`cartomatic_fusion::wallgrid`]). Each map goes through the core's queue, is applied in
//! order with the observations and logged on `/map` as the ROS message itself (CDR, so
//! Foxglove draws it), so that a replay masks the same observations.

use crate::service::Shared;
use cartomatic_ros::rmw::{Attachment, Entity, Graph, Qos, gid};
use cartomatic_ros::types::{self, MsgType};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Duration;

/// The `[ros2]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The occupancy map as wall mask.
    pub wall_map: WallMapConfig,
}

/// `[ros2.wall_map]`: the mapping team's live occupancy map as the wall mask.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WallMapConfig {
    /// Subscribe to the map (needs `[ros2].enabled`).
    pub enabled: bool,
    /// Its topic.
    pub topic: String,
    /// Occupancy (1–100) from which a cell is occupied (map_server's `occupied_thresh` 0.65).
    pub occupied: u8,
    /// Smallest extent of a blob of occupied cells that is a wall, not an object (m).
    pub min_wall_m: f64,
}

impl Default for WallMapConfig {
    fn default() -> Self {
        let p = cartomatic_fusion::wallgrid::GridParams::default();
        Self {
            enabled: false,
            topic: "/map".into(),
            occupied: p.occupied,
            min_wall_m: p.min_wall_m,
        }
    }
}

impl WallMapConfig {
    /// How a map becomes a wall mask.
    pub fn params(&self) -> cartomatic_fusion::wallgrid::GridParams {
        cartomatic_fusion::wallgrid::GridParams {
            occupied: self.occupied,
            min_wall_m: self.min_wall_m,
        }
    }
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
            wall_map: WallMapConfig::default(),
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

/// The running output: its task, its tokens and the map subscription.
#[derive(Debug)]
pub struct Ros2Output {
    task: tokio::task::JoinHandle<()>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    _wall_map: Option<zenoh_ext::AdvancedSubscriber<()>>,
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
    let wall_map = if cfg.wall_map.enabled {
        let token = graph.entity_token(
            &zid,
            0,
            3,
            Entity::Subscription,
            &cfg.wall_map.topic,
            &types::OCCUPANCY_GRID,
            &Qos::LATCHED,
        )?;
        tokens.push(session.liveliness().declare_token(token).await.map_err(z)?);
        let (shared, frame_id) = (Arc::clone(&shared), cfg.frame_id.clone());
        // TRANSIENT_LOCAL in ROS: a map published before the server started is in the
        // publisher's cache, which the history query fetches.
        use zenoh_ext::AdvancedSubscriberBuilderExt;
        let sub = session
            .declare_subscriber(
                graph.topic_key_any_hash(&cfg.wall_map.topic, &types::OCCUPANCY_GRID)?,
            )
            .history(cartomatic_zenoh::presets::history())
            .subscriber_detection()
            .callback(move |sample: zenoh::sample::Sample| {
                let payload = sample.payload().to_bytes();
                match wall_map_record(&payload, &frame_id) {
                    Ok(record) => {
                        let input = crate::service::Input::WallMap {
                            record: Box::new(record),
                            received_ns: crate::service::now_ns(),
                        };
                        if shared.input.send(input).is_err() {
                            tracing::debug!("core stopped; occupancy map dropped at shutdown");
                        }
                    }
                    Err(reason) => {
                        tracing::warn!("occupancy map refused: {reason}");
                        shared.metrics.refuse_wall_map(reason.kind());
                    }
                }
            })
            .await
            .map_err(z)?;
        Some(sub)
    } else {
        None
    };
    let (period, frame_id) = (
        Duration::from_millis(cfg.period_ms.max(10)),
        cfg.frame_id.clone(),
    );
    let task = tokio::spawn(async move {
        let mut sent = crate::service::SentIds::default();
        let mut tick = tokio::time::interval(period);
        loop {
            tick.tick().await;
            let objects = shared.current_objects();
            let removed = sent.removed_since(&objects);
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
        }
    });
    Ok(Ros2Output {
        task,
        _tokens: tokens,
        _wall_map: wall_map,
    })
}

/// Why an occupancy map was refused before the core saw it.
#[derive(Debug, thiserror::Error)]
pub enum MapRefused {
    /// Not an `OccupancyGrid`'s CDR.
    #[error("not a nav_msgs/msg/OccupancyGrid: {0}")]
    Cdr(#[from] cartomatic_ros::cdr::CdrError),
    /// In another frame than the map's.
    #[error("in frame `{got}`, not the map's `{want}`")]
    Frame {
        /// The message's frame.
        got: String,
        /// `[ros2].frame_id`.
        want: String,
    },
}

impl MapRefused {
    /// The counter label.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Cdr(_) => "cdr",
            Self::Frame { .. } => "frame",
        }
    }
}

/// An `OccupancyGrid` message as the record the core applies and logs; `frame_id` is the map's
/// frame (a leading `/` ignored on both sides).
pub fn wall_map_record(
    cdr: &[u8],
    frame_id: &str,
) -> Result<cartomatic_fusion::records::WallMapRecord, MapRefused> {
    let m: cartomatic_ros::msg::OccupancyGrid<'_> = cartomatic_ros::cdr::decode(cdr)?;
    let (got, want) = (
        m.header.frame_id.trim_start_matches('/'),
        frame_id.trim_start_matches('/'),
    );
    if got != want {
        return Err(MapRefused::Frame {
            got: got.to_owned(),
            want: want.to_owned(),
        });
    }
    let o = &m.info.origin;
    let q = &o.orientation;
    let yaw = (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
    Ok(cartomatic_fusion::records::WallMapRecord {
        stamp_ns: m.header.stamp.ns(),
        frame_id: got.to_owned(),
        origin: [o.position.x, o.position.y],
        yaw,
        resolution: f64::from(m.info.resolution),
        width: m.info.width,
        height: m.info.height,
        data: m.data.into_owned(),
    })
}
