//! A TF buffer: the transforms of `/tf` and `/tf_static`, and the chain between two frames at a
//! time, as `tf2::BufferCore::lookupTransform` gives it.
//!
//! The frames form a tree: each child has one parent (the last one a message gave it). A dynamic
//! edge keeps [`TfBuffer::cache`] of samples (10 s by default, tf2's default) and is interpolated
//! between the two samples around the time asked (translation linearly, rotation by slerp);
//! a time outside the samples is refused, as tf2 refuses to extrapolate. A static edge holds at
//! every time. A lookup walks from both frames up to their common ancestor; a loop (a frame its
//! own ancestor) and a missing link are errors of their own, never a hang.

use crate::msg::TfMessage;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::{HashMap, VecDeque};

/// Most frames walked up from one frame: a deeper chain is taken for a loop.
pub const MAX_DEPTH: usize = 64;

/// Most frames the buffer holds (a message naming more is refused past it).
pub const MAX_FRAMES: usize = 4096;

/// Why a transform was not found or not stored; [`TfError::kind`] labels it.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TfError {
    /// No chain of edges between the two frames.
    #[error("no transform chain from {source_frame:?} to {target:?}")]
    MissingLink {
        /// Frame the data is in.
        source_frame: String,
        /// Frame wanted.
        target: String,
    },
    /// A frame that is its own ancestor.
    #[error("the TF tree has a loop through {0:?}")]
    Loop(String),
    /// The time asked is outside an edge's samples.
    #[error("{child:?} in {parent:?} at {stamp_ns} ns: the samples cover {first_ns}..={last_ns}")]
    Extrapolation {
        /// Parent frame.
        parent: String,
        /// Child frame.
        child: String,
        /// Time asked.
        stamp_ns: u64,
        /// Oldest sample.
        first_ns: u64,
        /// Newest sample.
        last_ns: u64,
    },
    /// A sample older than the edge's cache: dropped.
    #[error("transform {child:?} in {parent:?} older than the buffer's {cache_s} s")]
    TooOld {
        /// Parent frame.
        parent: String,
        /// Child frame.
        child: String,
        /// The cache length.
        cache_s: f64,
    },
    /// A sample that cannot be a transform: non-finite, a zero quaternion, a frame naming itself
    /// as its parent, empty frame names.
    #[error("bad transform {child:?} in {parent:?}: {why}")]
    Invalid {
        /// Parent frame.
        parent: String,
        /// Child frame.
        child: String,
        /// What is wrong.
        why: &'static str,
    },
    /// More than [`MAX_FRAMES`] frames.
    #[error("more than {MAX_FRAMES} frames")]
    TooManyFrames,
}

impl TfError {
    /// The counter label of this error.
    pub fn kind(&self) -> &'static str {
        match self {
            TfError::MissingLink { .. } => "tf_missing_link",
            TfError::Loop(_) => "tf_loop",
            TfError::Extrapolation { .. } => "tf_extrapolation",
            TfError::TooOld { .. } => "tf_out_of_order",
            TfError::Invalid { .. } => "tf_invalid",
            TfError::TooManyFrames => "tf_too_many_frames",
        }
    }
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    /// `(stamp_ns, parent_from_child)`, sorted by stamp; one sample for a static edge.
    samples: VecDeque<(u64, Isometry3<f64>)>,
    is_static: bool,
}

/// The buffer.
#[derive(Debug, Clone)]
pub struct TfBuffer {
    /// Edges by child frame.
    edges: HashMap<String, Edge>,
    cache_ns: u64,
}

impl Default for TfBuffer {
    fn default() -> Self {
        Self::new(10.0)
    }
}

/// Frame names without a leading `/` (tf2 refuses them; older publishers still send them).
fn frame(name: &str) -> &str {
    name.strip_prefix('/').unwrap_or(name)
}

impl TfBuffer {
    /// A buffer keeping `cache_s` seconds of each dynamic edge.
    pub fn new(cache_s: f64) -> Self {
        Self {
            edges: HashMap::new(),
            cache_ns: (cache_s.max(0.0) * 1e9) as u64,
        }
    }

    /// The cache length (s).
    pub fn cache(&self) -> f64 {
        self.cache_ns as f64 / 1e9
    }

    /// Stores every transform of `msg` (`is_static` for `/tf_static`); returns the errors of
    /// those refused, the others stored.
    pub fn insert_message(&mut self, msg: &TfMessage<'_>, is_static: bool) -> Vec<TfError> {
        msg.transforms
            .iter()
            .filter_map(|t| {
                let r = &t.transform.rotation;
                let v = &t.transform.translation;
                self.insert(
                    &t.header.frame_id,
                    &t.child_frame_id,
                    t.header.stamp.ns(),
                    [v.x, v.y, v.z],
                    [r.x, r.y, r.z, r.w],
                    is_static,
                )
                .err()
            })
            .collect()
    }

    /// Stores `child`'s pose in `parent` at `stamp_ns`: translation and quaternion `[x, y, z, w]`
    /// (normalised here).
    pub fn insert(
        &mut self,
        parent: &str,
        child: &str,
        stamp_ns: u64,
        translation: [f64; 3],
        rotation: [f64; 4],
        is_static: bool,
    ) -> Result<(), TfError> {
        let (parent, child) = (frame(parent), frame(child));
        let invalid = |why| TfError::Invalid {
            parent: parent.to_owned(),
            child: child.to_owned(),
            why,
        };
        if parent.is_empty() || child.is_empty() {
            return Err(invalid("empty frame name"));
        }
        if parent == child {
            return Err(invalid("a frame cannot be its own parent"));
        }
        if !translation.iter().chain(&rotation).all(|v| v.is_finite()) {
            return Err(invalid("non-finite value"));
        }
        let [x, y, z, w] = rotation;
        let q = Quaternion::new(w, x, y, z);
        if q.norm() < 1e-9 {
            return Err(invalid("zero quaternion"));
        }
        let iso = Isometry3::from_parts(
            Translation3::new(translation[0], translation[1], translation[2]),
            UnitQuaternion::from_quaternion(q),
        );
        if !self.edges.contains_key(child) && self.edges.len() >= MAX_FRAMES {
            return Err(TfError::TooManyFrames);
        }
        let cache_ns = self.cache_ns;
        let edge = self.edges.entry(child.to_owned()).or_insert_with(|| Edge {
            parent: parent.to_owned(),
            samples: VecDeque::new(),
            is_static,
        });
        if edge.parent != parent || edge.is_static != is_static {
            // Re-parented (or turned static/dynamic): the old samples describe another edge.
            edge.parent = parent.to_owned();
            edge.is_static = is_static;
            edge.samples.clear();
        }
        if is_static {
            edge.samples.clear();
            edge.samples.push_back((stamp_ns, iso));
            return Ok(());
        }
        let newest = edge.samples.back().map_or(0, |s| s.0);
        if newest > cache_ns && stamp_ns < newest - cache_ns {
            return Err(TfError::TooOld {
                parent: parent.to_owned(),
                child: child.to_owned(),
                cache_s: cache_ns as f64 / 1e9,
            });
        }
        // Sorted insert: samples usually come in order, so this is a push at the back.
        let at = edge.samples.partition_point(|s| s.0 <= stamp_ns);
        if at > 0 && edge.samples[at - 1].0 == stamp_ns {
            edge.samples[at - 1].1 = iso;
        } else {
            edge.samples.insert(at, (stamp_ns, iso));
        }
        let newest = edge.samples.back().map_or(0, |s| s.0);
        while edge
            .samples
            .front()
            .is_some_and(|s| newest.saturating_sub(s.0) > cache_ns)
        {
            edge.samples.pop_front();
        }
        Ok(())
    }

    /// `parent_from_child` of one edge at `stamp_ns`.
    fn edge_at(&self, child: &str, edge: &Edge, stamp_ns: u64) -> Result<Isometry3<f64>, TfError> {
        let s = &edge.samples;
        let (Some(first), Some(last)) = (s.front(), s.back()) else {
            return Err(TfError::MissingLink {
                source_frame: child.to_owned(),
                target: edge.parent.clone(),
            });
        };
        if edge.is_static {
            return Ok(first.1);
        }
        // tf2's rule: time 0 means the latest.
        if stamp_ns == 0 || stamp_ns == last.0 {
            return Ok(last.1);
        }
        if stamp_ns < first.0 || stamp_ns > last.0 {
            return Err(TfError::Extrapolation {
                parent: edge.parent.clone(),
                child: child.to_owned(),
                stamp_ns,
                first_ns: first.0,
                last_ns: last.0,
            });
        }
        let at = s.partition_point(|x| x.0 <= stamp_ns);
        let (t0, a) = s[at - 1];
        if t0 == stamp_ns {
            return Ok(a);
        }
        let (t1, b) = s[at];
        let f = (stamp_ns - t0) as f64 / (t1 - t0) as f64;
        let translation = a.translation.vector.lerp(&b.translation.vector, f);
        let rotation = a
            .rotation
            .try_slerp(&b.rotation, f, 1e-9)
            .unwrap_or(a.rotation);
        Ok(Isometry3::from_parts(translation.into(), rotation))
    }

    /// Frames from `start` up to its root, `start` first.
    fn ancestors(&self, start: &str) -> Result<Vec<String>, TfError> {
        let mut out = vec![start.to_owned()];
        while let Some(edge) = self.edges.get(out.last().map_or("", String::as_str)) {
            if out.len() > MAX_DEPTH || out.contains(&edge.parent) {
                return Err(TfError::Loop(edge.parent.clone()));
            }
            out.push(edge.parent.clone());
        }
        Ok(out)
    }

    /// `frames[k]_from_frames[0]` for the chain `frames` (each the parent of the one before).
    fn compose(&self, frames: &[String], stamp_ns: u64) -> Result<Isometry3<f64>, TfError> {
        let mut acc = Isometry3::identity();
        for child in frames.iter().take(frames.len().saturating_sub(1)) {
            if let Some(edge) = self.edges.get(child) {
                acc = self.edge_at(child, edge, stamp_ns)? * acc;
            }
        }
        Ok(acc)
    }

    /// `target_from_source` at `stamp_ns` (0: the latest of every edge). Only the edges up to
    /// the two frames' common ancestor are read, as tf2 does.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp_ns: u64,
    ) -> Result<Isometry3<f64>, TfError> {
        let (target, source) = (frame(target), frame(source));
        if target == source {
            return Ok(Isometry3::identity());
        }
        let up = self.ancestors(source)?;
        let down = self.ancestors(target)?;
        let Some((i, j)) = up
            .iter()
            .enumerate()
            .find_map(|(i, f)| down.iter().position(|g| g == f).map(|j| (i, j)))
        else {
            return Err(TfError::MissingLink {
                source_frame: source.to_owned(),
                target: target.to_owned(),
            });
        };
        let ancestor_from_source = self.compose(&up[..=i], stamp_ns)?;
        let ancestor_from_target = self.compose(&down[..=j], stamp_ns)?;
        Ok(ancestor_from_target.inverse() * ancestor_from_source)
    }

    /// Frames known (as a child or a parent).
    pub fn frames(&self) -> Vec<String> {
        let mut f: Vec<String> = self
            .edges
            .iter()
            .flat_map(|(c, e)| [c.clone(), e.parent.clone()])
            .collect();
        f.sort();
        f.dedup();
        f
    }
}
