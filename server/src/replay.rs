//! Rebuilding the world from MCAP logs: on start (the log folder) and offline
//! (`server replay FILES...`).
//!
//! The log holds every input that changed the world, in the order it was applied:
//! `/observations` (the payloads as received), `/admin` (hand corrections), `/robots/status`
//! and `/wall_map` (occupancy maps applied as the wall mask). Applying them again in file order through the same [`World`] functions
//! gives the same objects, ids included. A file cut short by a crash is read up to its last
//! complete chunk; what the chunk lost, the agents' publication caches re-send after restart
//! and de-duplication keeps the rest exactly once.

use crate::log::{Channel, LogError, ReplayRecord, log_files, read_file};
use cartomatic_fusion::records::{AdminRecord, WallMapRecord};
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
    /// Occupancy maps applied as the wall mask.
    pub wall_maps: u64,
    /// Records that did not decode or apply (counted, skipped).
    pub bad_records: u64,
    /// Files that could not be read at all (not MCAP: a file of zeros after a power loss, a
    /// stray file), skipped; [`replay_dir`] moves them aside.
    pub unreadable: Vec<Unreadable>,
}

impl ReplayReport {
    /// One line for the operator: files (truncated, unreadable), records applied, bad records.
    pub fn summary(&self) -> String {
        format!(
            "{} files ({} truncated, {} unreadable), {} observations, {} admin actions, {} bad records",
            self.files.len(),
            self.truncated.len(),
            self.unreadable.len(),
            self.observations,
            self.admin_actions,
            self.bad_records
        )
    }
}

/// The log files that `paths` name, as `server replay` takes them: files as given, folders'
/// `*.mcap` in name order ([`log_files`]). A path that does not exist is an error
/// ([`LogError::Missing`]), not an empty replay.
pub fn log_paths(paths: &[PathBuf]) -> Result<Vec<PathBuf>, LogError> {
    let mut files = Vec::new();
    for f in paths {
        if f.is_dir() {
            files.extend(log_files(f)?);
        } else if f.exists() {
            files.push(f.clone());
        } else {
            return Err(LogError::Missing(f.clone()));
        }
    }
    Ok(files)
}

/// A log file that could not be read at all.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Unreadable {
    /// Where it was.
    pub path: PathBuf,
    /// Why it could not be read.
    pub error: String,
    /// Where [`replay_dir`] moved it (`None`: not moved, see `error`).
    pub moved_to: Option<PathBuf>,
}

/// The folder, inside the log folder, where [`replay_dir`] moves unreadable files: out of the
/// replay's way (it reads `*.mcap` of the log folder itself), kept for a post-mortem.
pub const UNREADABLE_DIR: &str = "unreadable";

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
        Channel::WallMap => match serde_json::from_slice::<WallMapRecord>(&rec.data) {
            Ok(m) => match world.set_occupancy(&m.occupancy()) {
                Ok(_) => report.wall_maps += 1,
                Err(_) => report.bad_records += 1,
            },
            Err(_) => report.bad_records += 1,
        },
        _ => {}
    }
}

/// Replays `files` in order into `world`; `progress` is called after each file. A file that
/// cannot be read at all is skipped and listed in [`ReplayReport::unreadable`].
pub fn replay_files(
    world: &mut World,
    files: &[PathBuf],
    mut progress: impl FnMut(&Path, u64),
) -> ReplayReport {
    let mut report = ReplayReport::default();
    for f in files {
        let r = match read_file(f, |rec| apply(world, &rec, &mut report)) {
            Ok(r) => r,
            Err(e) => {
                report.unreadable.push(Unreadable {
                    path: f.clone(),
                    error: e.to_string(),
                    moved_to: None,
                });
                continue;
            }
        };
        if r.truncated {
            report.truncated.push(f.clone());
        }
        report.files.push(f.clone());
        progress(f, r.messages);
    }
    // Replayed changes are not news.
    world.take_changes();
    report
}

/// Replays every log file of `dir` (none if it does not exist). A file that cannot be read at
/// all does not stop the start: it is reported (a warning, [`ReplayReport::unreadable`]) and
/// moved to [`UNREADABLE_DIR`] (issue #16, scenario 6).
pub fn replay_dir(world: &mut World, dir: &Path) -> Result<ReplayReport, LogError> {
    let files = log_files(dir)?;
    let mut report = replay_files(world, &files, |f, n| {
        tracing::info!("replayed {} ({n} messages)", f.display());
    });
    for u in &mut report.unreadable {
        let aside = dir.join(UNREADABLE_DIR);
        let target = u.path.file_name().map(|name| aside.join(name));
        let moved = target
            .ok_or_else(|| "no file name".to_owned())
            .and_then(|t| {
                std::fs::create_dir_all(&aside)
                    .and_then(|()| std::fs::rename(&u.path, &t))
                    .map(|()| t)
                    .map_err(|e| e.to_string())
            });
        match moved {
            Ok(t) => {
                tracing::warn!(
                    "log file {} unreadable ({}): moved to {}",
                    u.path.display(),
                    u.error,
                    t.display()
                );
                u.moved_to = Some(t);
            }
            Err(e) => {
                tracing::warn!(
                    "log file {} unreadable ({}), skipped; could not move it aside: {e}",
                    u.path.display(),
                    u.error
                );
                u.error = format!("{}; not moved aside: {e}", u.error);
            }
        }
    }
    Ok(report)
}
