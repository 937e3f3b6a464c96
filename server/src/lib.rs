//! Cartomatic fusion server: the runtime around the pure fusion core ([`cartomatic_fusion`]).
//!
//! - [`ingest`]: Zenoh subscribers (advanced, with history and recovery) and the gap filler;
//!   payloads are checked on Zenoh's threads ([`precheck`]) and queued ([`queue`]).
//! - [`core`]: the apply thread, the only writer of the world, and the log thread behind it;
//!   [`service`] is the state they share with the HTTP handlers (the input queue, the world,
//!   the snapshots, the event broadcast).
//! - [`http`]: the REST API, server-sent events, the map page, metrics ([`metrics`]) and
//!   OpenAPI, on axum.
//! - [`log`]: the MCAP log (writer, reader, Foxglove scene), and [`replay`] of a log folder
//!   into a world.
//! - [`failover`]: primary and standby; only the active server holds the outputs.
//! - [`config`]: `server.toml`, checked once when loaded; [`app`] starts and stops the whole
//!   server in-process; [`fuzz`]: the bodies of the fuzz targets.

pub mod admission;
pub mod app;
pub mod config;
pub mod core;
pub mod failover;
pub mod foxglove;
pub mod fuzz;
pub mod http;
pub mod ingest;
pub mod log;
pub mod metrics;
pub mod precheck;
pub mod queue;
pub mod replay;
pub mod ros2;
pub mod service;
