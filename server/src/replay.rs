//! Rebuilding the world from MCAP logs: on start (the log folder) and offline
//! (`server replay FILES...`).
//!
//! The log holds every input that changed the world, in the order it was applied:
//! `/observations` (the payloads as received), `/admin` (hand corrections) and
//! `/robots/status`. Applying them again in file order through the same [`World`] functions
//! gives the same objects, ids included. A file cut short by a crash is read up to its last
//! complete chunk; what the chunk lost, the agents' publication caches re-send after restart
//! and de-duplication keeps the rest exactly once.

use crate::log::{Channel, LogError, ReplayRecord, log_files, read_file};
use cartomatic_fusion::records::AdminRecord;
use cartomatic_fusion::world::World;
use cartomatic_proto::{Observation, RobotStatus};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What a replay found.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ReplayReport {
    /// Files read.
    pub files: Vec<PathBuf>,
    /// Files that ended early (a crash).
    pub truncated: Vec<PathBuf>,
    /// Observations applied.
    pub observations: u64,
    /// Admin actions applied.
    pub admin_actions: u64,
    /// Status reports applied.
    pub statuses: u64,
    /// Records that did not decode or apply (counted, skipped).
    pub bad_records: u64,
}

/// Applies one record to `world`.
pub fn apply(world: &mut World, rec: &ReplayRecord, report: &mut ReplayReport) {
    match rec.channel {
        Channel::Observations => match serde_json::from_slice::<Observation>(&rec.data) {
            Ok(o) => {
                world.ingest_payload(&o, bytes::Bytes::copy_from_slice(&rec.data));
                report.observations += 1;
            }
            Err(_) => report.bad_records += 1,
        },
        Channel::Admin => match serde_json::from_slice::<AdminRecord>(&rec.data) {
            Ok(a) => match world.admin(&a.action) {
                Ok(_) => report.admin_actions += 1,
                Err(_) => report.bad_records += 1,
            },
            Err(_) => report.bad_records += 1,
        },
        Channel::RobotStatus => match serde_json::from_slice::<RobotStatus>(&rec.data) {
            Ok(s) => {
                world.robot_status(s);
                report.statuses += 1;
            }
            Err(_) => report.bad_records += 1,
        },
        _ => {}
    }
}

/// Replays `files` in order into `world`; `progress` is called after each file.
pub fn replay_files(
    world: &mut World,
    files: &[PathBuf],
    mut progress: impl FnMut(&Path, u64),
) -> Result<ReplayReport, LogError> {
    let mut report = ReplayReport::default();
    for f in files {
        let r = read_file(f, |rec| apply(world, &rec, &mut report))?;
        if r.truncated {
            report.truncated.push(f.clone());
        }
        report.files.push(f.clone());
        progress(f, r.messages);
    }
    // Replayed changes are not news.
    world.take_changes();
    Ok(report)
}

/// Replays every log file of `dir` (none if it does not exist).
pub fn replay_dir(world: &mut World, dir: &Path) -> Result<ReplayReport, LogError> {
    let files = log_files(dir)?;
    replay_files(world, &files, |f, n| {
        tracing::info!("replayed {} ({n} messages)", f.display());
    })
}
