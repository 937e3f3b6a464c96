//! ROS 2 bags in MCAP (`ros2 bag record`'s default storage since Iron): the messages of the
//! assembler's topics, in log-time order, through the [`Assembler`], frame by frame.
//!
//! Only CDR channels are read (a bag's `message_encoding` is `cdr`); a topic of the expected
//! name but another type (its schema name) is skipped and counted `bag_wrong_type`, so a bag
//! recorded with other definitions of the same types (other hashes) still plays.

use crate::frames::{Assembler, FrameConfig, RosFrame};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

/// Why a bag cannot be read at all.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not an MCAP file, or its summary is corrupt.
    #[error("{path}: not a readable MCAP file: {message}")]
    Mcap {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
}

/// The frames of a bag, read as they are asked for (chunk by chunk).
pub struct BagFrames {
    stream: mcap::MessageStream<'static>,
    assembler: Assembler,
    /// Expected type (schema name) of each topic read.
    topics: BTreeMap<String, &'static str>,
    ready: VecDeque<RosFrame>,
    done: bool,
    other: BTreeMap<&'static str, u64>,
}

impl std::fmt::Debug for BagFrames {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagFrames")
            .field("topics", &self.topics)
            .field("ready", &self.ready.len())
            .field("done", &self.done)
            .finish()
    }
}

impl BagFrames {
    /// Opens `path` for `cfg`'s topics.
    ///
    /// The file is read into memory once and kept for the life of the process (`MessageStream`
    /// borrows it; an agent opens one bag per run), then decompressed a chunk at a time.
    pub fn open(path: &Path, cfg: FrameConfig) -> Result<Self, BagError> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| BagError::Io {
            path: name.clone(),
            source,
        })?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        let stream = mcap::MessageStream::new(bytes).map_err(|e| BagError::Mcap {
            path: name,
            message: e.to_string(),
        })?;
        let topics = cfg
            .topics()
            .into_iter()
            .map(|(t, ty)| (t, ty.name))
            .collect();
        Ok(Self {
            stream,
            assembler: Assembler::new(cfg),
            topics,
            ready: VecDeque::new(),
            done: false,
            other: BTreeMap::new(),
        })
    }

    /// What was refused, by kind (the assembler's and the bag's own).
    pub fn counts(&self) -> BTreeMap<&'static str, u64> {
        let mut c = self.assembler.counts().clone();
        for (k, v) in &self.other {
            *c.entry(k).or_default() += v;
        }
        c
    }

    /// The next frame; `Err(kind)` for a bag record that could not be read (the rest of the
    /// file is then skipped, as nothing after a corrupt chunk can be trusted to be in order).
    pub fn next_frame(&mut self) -> Option<Result<RosFrame, &'static str>> {
        loop {
            if let Some(f) = self.ready.pop_front() {
                return Some(Ok(f));
            }
            if self.done {
                return None;
            }
            match self.stream.next() {
                Some(Ok(m)) => {
                    let Some(&want) = self.topics.get(&m.channel.topic) else {
                        continue;
                    };
                    let is_type = m.channel.schema.as_ref().is_some_and(|s| s.name == want);
                    if m.channel.message_encoding != "cdr" || !is_type {
                        *self.other.entry("bag_wrong_type").or_default() += 1;
                        continue;
                    }
                    let frames = self.assembler.push(&m.channel.topic, &m.data);
                    self.ready.extend(frames);
                }
                Some(Err(_)) => {
                    self.done = true;
                    self.ready.extend(self.assembler.finish());
                    return Some(Err("bag_corrupt"));
                }
                None => {
                    self.done = true;
                    self.ready.extend(self.assembler.finish());
                }
            }
        }
    }
}
