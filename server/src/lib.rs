//! Cartomatic fusion server: validation, association, evidence fusion, HTTP API and MCAP log.
//!
//! The fusion core (`validate`, `associate`, `fusion`, `world`) is pure: no zenoh, tokio or
//! axum, tested offline. `ingest`, `http` and `log` are the I/O around it;
//! `demo` runs the whole system in one process.

pub mod app;
pub mod associate;
pub mod config;
pub mod core;
pub mod dedup;
pub mod demo;
pub mod floorplan;
pub mod fusion;
pub mod fuzz;
pub mod hostile;
pub mod http;
pub mod ingest;
pub mod log;
pub mod metrics;
pub mod records;
pub mod replay;
pub mod service;
pub mod validate;
pub mod wire;
pub mod world;
