//! The agent as a node of its robot's ROS 2 graph, natively over rmw_zenoh (ROS 2 Kilted's
//! Tier-1 middleware): no ROS installed, no bridge. The conventions (keys, attachments, tokens)
//! are [`cartomatic_ros::rmw`]'s; this module puts them on a Zenoh session.
//!
//! - **In**: one subscriber per topic of the [`FrameConfig`] on its data key with any type hash
//!   (`<domain>/<topic>/<type>/*`), into an [`Assembler`]; `/tf_static` (TRANSIENT_LOCAL in ROS)
//!   through a zenoh-ext advanced subscriber with history, as rmw_zenoh's own subscribers, so
//!   that static transforms sent before the agent started are fetched from their publisher's
//!   cache; finished frames go to the agent's loop
//!   through a queue of one: a frame that comes while the last is still waiting is dropped and
//!   counted (`ros_frames_dropped`), never queued, as the agent does for every source.
//! - **Out**: each frame's objects as a `vision_msgs/msg/Detection3DArray` on
//!   `<namespace>/detections` (in `map`), with rmw_zenoh's attachment (sequence number, source
//!   time, the publisher's GID).
//! - **Goals** (when the agent follows look requests, [`crate::look`]): each taken as a
//!   `geometry_msgs/msg/PoseStamped` in `map` on the goal topic (Nav2's `goal_pose`, which its
//!   BT navigator takes as a new navigation goal).
//! - **Graph**: liveliness tokens for the node, its subscriptions and its publication, so that
//!   `ros2 node list` and `ros2 topic list` on the robot show the agent.

use crate::node::NodeError;
use cartomatic_ros::frames::{Assembler, FrameConfig, RosFrame};
use cartomatic_ros::rmw::{Attachment, Entity, Graph, Qos, gid};
use cartomatic_ros::types::{self, MsgType};
use std::collections::BTreeMap;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;
use zenoh::Wait;

/// The topic the agent's detections go out on (relative: in the node's namespace).
pub const DETECTIONS_TOPIC: &str = "detections";

fn zerr(e: impl std::fmt::Display) -> NodeError {
    NodeError::Zenoh(e.to_string())
}

/// The agent's ROS 2 side: its subscriptions, its publication and its tokens.
pub struct Ros2Node {
    graph: Graph,
    frames: Receiver<RosFrame>,
    assembler: Arc<Mutex<Assembler>>,
    dropped: Arc<Mutex<u64>>,
    publisher: zenoh::pubsub::Publisher<'static>,
    publisher_gid: [u8; 16],
    sequence: i64,
    session: zenoh::Session,
    next_entity: u32,
    goals: Option<GoalPublisher>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _latched: Vec<zenoh_ext::AdvancedSubscriber<()>>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
}

/// The goal topic's publisher.
struct GoalPublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
    _token: zenoh::liveliness::LivelinessToken,
}

impl std::fmt::Debug for Ros2Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Node")
            .field("graph", &self.graph)
            .field("sequence", &self.sequence)
            .finish_non_exhaustive()
    }
}

fn name_err(e: cartomatic_ros::rmw::BadName) -> NodeError {
    NodeError::Zenoh(e.to_string())
}

impl Ros2Node {
    /// Joins the ROS 2 graph on `session` as `graph`'s node, reading `frames`' topics.
    pub fn join(
        session: &zenoh::Session,
        graph: Graph,
        frames: FrameConfig,
    ) -> Result<Self, NodeError> {
        let zid = session.zid().to_string();
        let frames = frames.map_topics(|t| graph.resolve(t)).map_err(name_err)?;
        let assembler = Arc::new(Mutex::new(Assembler::new(frames.clone())));
        let dropped = Arc::new(Mutex::new(0u64));
        let (tx, rx): (SyncSender<RosFrame>, Receiver<RosFrame>) = sync_channel(1);
        let node_id = 0;
        let mut tokens = vec![
            session
                .liveliness()
                .declare_token(graph.node_token(&zid, node_id))
                .wait()
                .map_err(zerr)?,
        ];
        let mut subscribers = Vec::new();
        let mut latched = Vec::new();
        let mut entity = 1;
        for (topic, ty) in frames.topics() {
            let fq = topic;
            let key = graph.topic_key_any_hash(&fq, ty).map_err(name_err)?;
            let (assembler, tx, dropped, name) =
                (assembler.clone(), tx.clone(), dropped.clone(), fq.clone());
            let callback = move |sample: zenoh::sample::Sample| {
                let payload = sample.payload().to_bytes();
                let out = assembler
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .push(&name, &payload);
                for f in out {
                    if let Err(TrySendError::Full(_)) = tx.try_send(f) {
                        *dropped.lock().unwrap_or_else(PoisonError::into_inner) += 1;
                    }
                }
            };
            if fq == frames.tf_static_topic {
                // TRANSIENT_LOCAL in ROS: rmw_zenoh's publisher keeps it in a zenoh-ext cache,
                // which a late subscriber's history query fetches (robot_state_publisher sends
                // the static transforms once, at its start).
                use zenoh_ext::AdvancedSubscriberBuilderExt;
                let sub = session
                    .declare_subscriber(key)
                    .history(cartomatic_zenoh::presets::history())
                    .subscriber_detection()
                    .callback(callback)
                    .wait()
                    .map_err(zerr)?;
                latched.push(sub);
            } else {
                let sub = session
                    .declare_subscriber(key)
                    .callback(callback)
                    .wait()
                    .map_err(zerr)?;
                subscribers.push(sub);
            }
            let qos = if fq == frames.tf_static_topic {
                Qos::LATCHED
            } else if ty == &types::TF_MESSAGE {
                Qos::DEFAULT
            } else {
                Qos::SENSOR_DATA
            };
            let token = graph
                .entity_token(&zid, node_id, entity, Entity::Subscription, &fq, ty, &qos)
                .map_err(name_err)?;
            tokens.push(
                session
                    .liveliness()
                    .declare_token(token)
                    .wait()
                    .map_err(zerr)?,
            );
            entity += 1;
        }
        let out_ty: &MsgType = &types::DETECTION3D_ARRAY;
        let pub_token = graph
            .entity_token(
                &zid,
                node_id,
                entity,
                Entity::Publisher,
                DETECTIONS_TOPIC,
                out_ty,
                &Qos::DEFAULT,
            )
            .map_err(name_err)?;
        let publisher = session
            .declare_publisher(
                graph
                    .topic_key(DETECTIONS_TOPIC, out_ty)
                    .map_err(name_err)?,
            )
            .wait()
            .map_err(zerr)?;
        tokens.push(
            session
                .liveliness()
                .declare_token(pub_token.clone())
                .wait()
                .map_err(zerr)?,
        );
        tracing::info!(
            node = %graph.node,
            namespace = %graph.namespace,
            domain = graph.domain,
            "joined the ROS 2 graph (rmw_zenoh)"
        );
        Ok(Self {
            graph,
            frames: rx,
            assembler,
            dropped,
            publisher,
            publisher_gid: gid(&pub_token),
            sequence: 0,
            session: session.clone(),
            next_entity: entity + 1,
            goals: None,
            _subscribers: subscribers,
            _latched: latched,
            _tokens: tokens,
        })
    }

    /// Declares the publication of navigation goals on `topic` (a `PoseStamped` publisher in
    /// the graph, as `ros2 topic info` shows it).
    pub fn advertise_goals(&mut self, topic: &str) -> Result<(), NodeError> {
        let ty: &MsgType = &types::POSE_STAMPED;
        let zid = self.session.zid().to_string();
        let token = self
            .graph
            .entity_token(
                &zid,
                0,
                self.next_entity,
                Entity::Publisher,
                topic,
                ty,
                &Qos::DEFAULT,
            )
            .map_err(name_err)?;
        self.next_entity += 1;
        let publisher = self
            .session
            .declare_publisher(self.graph.topic_key(topic, ty).map_err(name_err)?)
            .wait()
            .map_err(zerr)?;
        let live = self
            .session
            .liveliness()
            .declare_token(token.clone())
            .wait()
            .map_err(zerr)?;
        self.goals = Some(GoalPublisher {
            publisher,
            gid: gid(&token),
            sequence: 0,
            _token: live,
        });
        Ok(())
    }

    /// Sends a navigation goal: stand at `viewpoint`, facing its object (`map`, stamped now).
    /// An error when [`Ros2Node::advertise_goals`] was not called.
    pub fn publish_goal(
        &mut self,
        viewpoint: &cartomatic_proto::Viewpoint,
    ) -> Result<(), NodeError> {
        let Some(g) = self.goals.as_mut() else {
            return Err(NodeError::Zenoh("no goal topic advertised".into()));
        };
        let stamp = crate::node::now_ns();
        let half = viewpoint.yaw / 2.0;
        let msg = cartomatic_ros::msg::PoseStamped {
            header: cartomatic_ros::msg::Header {
                stamp: cartomatic_ros::msg::Time::from_ns(stamp),
                frame_id: "map".into(),
            },
            pose: cartomatic_ros::msg::Pose {
                position: cartomatic_ros::msg::Point {
                    x: viewpoint.x,
                    y: viewpoint.y,
                    z: 0.0,
                },
                orientation: cartomatic_ros::msg::Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: half.sin(),
                    w: half.cos(),
                },
            },
        };
        let attachment = Attachment::next(&mut g.sequence, stamp, g.gid);
        g.publisher
            .put(cartomatic_ros::cdr::encode(&msg))
            .attachment(attachment.encode().to_vec())
            .wait()
            .map_err(zerr)
    }

    /// The next frame, waiting at most `wait`.
    pub fn next_frame(&self, wait: Duration) -> Option<RosFrame> {
        self.frames.recv_timeout(wait).ok()
    }

    /// What was refused, by kind, and the frames dropped while the agent was busy.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        let mut c: BTreeMap<String, u64> = self
            .assembler
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .counts()
            .iter()
            .map(|(k, v)| ((*k).to_owned(), *v))
            .collect();
        let dropped = *self.dropped.lock().unwrap_or_else(PoisonError::into_inner);
        if dropped > 0 {
            c.insert("ros_frames_dropped".into(), dropped);
        }
        c
    }

    /// Publishes one frame's detections (CDR with rmw_zenoh's attachment).
    pub fn publish(
        &mut self,
        detections: &cartomatic_ros::msg::Detection3DArray<'_>,
    ) -> Result<(), NodeError> {
        let attachment = Attachment::next(
            &mut self.sequence,
            crate::node::now_ns(),
            self.publisher_gid,
        );
        self.publisher
            .put(cartomatic_ros::cdr::encode(detections))
            .attachment(attachment.encode().to_vec())
            .wait()
            .map_err(zerr)
    }
}
