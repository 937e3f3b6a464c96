//! The core thread's queue: what goes in ([`Input`], from the Zenoh callbacks and the HTTP
//! admin routes) and what the checks made of it ([`Prechecked`], [`crate::precheck`]). Shared
//! by the producers and the core thread, it imports neither.

use cartomatic_fusion::records::{AdminAction, RejectedRecord, WallMapRecord};
use cartomatic_fusion::validate::Reason;
use cartomatic_fusion::world::AdminError;
use cartomatic_proto::{FusedObject, Observation, RobotStatus};
use std::time::Instant;

/// One input of the core thread.
#[derive(Debug)]
pub enum Input {
    /// An observation payload as received.
    Observation {
        /// Zenoh key.
        key: String,
        /// Payload bytes.
        payload: Vec<u8>,
        /// Receive time (ns since the Unix epoch).
        received_ns: u64,
        /// Receive instant (latency metric).
        received: Instant,
    },
    /// A status payload as received.
    Status {
        /// Zenoh key.
        key: String,
        /// Payload bytes.
        payload: Vec<u8>,
        /// Receive time (ns since the Unix epoch).
        received_ns: u64,
    },
    /// A robot's liveliness token appeared (true) or went (false).
    Alive {
        /// Robot id.
        robot_id: String,
        /// Present or gone.
        alive: bool,
    },
    /// An admin action from HTTP.
    Admin {
        /// The action.
        action: AdminAction,
        /// Who asked.
        actor: String,
        /// Where the result goes.
        reply: tokio::sync::oneshot::Sender<Result<Option<FusedObject>, AdminError>>,
    },
    /// An occupancy map from `[ros2.wall_map]`, decoded and checked where it arrived.
    WallMap {
        /// The grid.
        record: Box<WallMapRecord>,
        /// Receive time (ns since the Unix epoch).
        received_ns: u64,
    },
    /// Write the pending changes and flush the log now (tests, shutdown).
    Flush {
        /// Signalled when done.
        done: tokio::sync::oneshot::Sender<()>,
    },
    /// An observation or status validated off the core thread ([`crate::precheck::precheck`]).
    Checked(Box<Prechecked>),
    /// Stop the core thread after finishing the log.
    Shutdown,
}

/// An input already validated off the core thread ([`precheck`]), with the payload bytes it
/// was admitted with ([`crate::admission`]), released when the core takes it.
#[derive(Debug)]
pub struct Prechecked(pub(crate) Checked, pub(crate) usize);

/// What the check of an input found; the core thread applies it.
#[derive(Debug)]
pub(crate) enum Checked {
    Observation(Box<Observation>, Vec<u8>, u64, Instant),
    Status(Box<RobotStatus>, Vec<u8>, u64),
    Rejected(RejectedRecord, Reason),
    Alive(String, bool),
    Admin(
        AdminAction,
        String,
        tokio::sync::oneshot::Sender<Result<Option<FusedObject>, AdminError>>,
    ),
    WallMap(Box<WallMapRecord>, u64),
    Flush(tokio::sync::oneshot::Sender<()>),
    Shutdown,
}
