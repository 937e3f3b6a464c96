//! Cartomatic fusion server: validation, association, evidence fusion, HTTP API and MCAP log.
//!
//! The fusion core (`validate`, `associate`, `fusion`, `world`) is pure: no zenoh, tokio or
//! axum, tested offline. `ingest`, `http` and `log` are the I/O around it.

pub mod log;
pub mod records;
pub mod associate;
pub mod dedup;
pub mod fusion;
pub mod validate;
pub mod world;
pub mod metrics;
pub mod service;
pub mod http;
pub mod core;
pub mod replay;
pub mod config;
pub mod ingest;
pub mod app;
