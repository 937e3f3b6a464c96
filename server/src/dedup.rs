//! Duplicate detection by `(robot_id, frame_seq, object_index)` in bounded memory.
//!
//! Zenoh's advanced subscriber re-delivers a publisher's cache when the server (re)starts and
//! retransmits missed samples, so repeats are normal traffic, not errors. Per robot, a ring of
//! `window` frame slots keeps a bitmask of the object indices seen in each frame: memory is
//! `window × 40` bytes per robot whatever the run length (16,384 frames ≈ 55 min at 5 Hz, 655 KB).
//! A frame older than the window is refused as `stale` unless its stamp is newer than the
//! robot's newest one, which means the agent restarted and numbers frames from 0 again: the
//! window is then reset for that robot.

use std::collections::HashMap;

/// Largest object index the masks hold (4 × 64 bits).
pub const MAX_OBJECT_INDEX: u32 = 255;

/// What [`Dedup::insert`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// First time: recorded.
    New,
    /// Already recorded.
    Duplicate,
    /// Older than the window.
    Stale,
}

#[derive(Debug, Clone)]
struct Slot {
    seq: u64,
    mask: [u64; 4],
}

#[derive(Debug, Clone)]
struct RobotWindow {
    slots: Vec<Slot>,
    newest_seq: u64,
    newest_stamp_ns: u64,
    restarts: u64,
}

/// Per-robot windows of recently seen observations.
#[derive(Debug, Clone)]
pub struct Dedup {
    window: u64,
    robots: HashMap<String, RobotWindow>,
}

impl Dedup {
    /// Windows of `window` frames per robot (at least 1).
    pub fn new(window: u64) -> Self {
        Self {
            window: window.max(1),
            robots: HashMap::new(),
        }
    }

    /// Records `(robot, seq, index)` unless seen; `stamp_ns` detects agent restarts.
    pub fn insert(&mut self, robot: &str, seq: u64, index: u32, stamp_ns: u64) -> Seen {
        let window = self.window;
        let w = match self.robots.get_mut(robot) {
            Some(w) => w,
            None => self.robots.entry(robot.to_owned()).or_insert(RobotWindow {
                slots: vec![
                    Slot {
                        seq: u64::MAX,
                        mask: [0; 4]
                    };
                    usize::try_from(window).unwrap_or(usize::MAX)
                ],
                newest_seq: seq,
                newest_stamp_ns: stamp_ns,
                restarts: 0,
            }),
        };
        if seq.saturating_add(window) <= w.newest_seq {
            if stamp_ns <= w.newest_stamp_ns {
                return Seen::Stale;
            }
            // The agent restarted and counts from 0 again.
            for s in &mut w.slots {
                s.seq = u64::MAX;
            }
            w.newest_seq = seq;
            w.restarts += 1;
        }
        w.newest_seq = w.newest_seq.max(seq);
        w.newest_stamp_ns = w.newest_stamp_ns.max(stamp_ns);
        let slot = &mut w.slots[(seq % window) as usize];
        if slot.seq != seq {
            if slot.seq != u64::MAX && slot.seq > seq {
                return Seen::Stale;
            }
            slot.seq = seq;
            slot.mask = [0; 4];
        }
        let i = index.min(MAX_OBJECT_INDEX) as usize;
        let bit = 1u64 << (i % 64);
        if slot.mask[i / 64] & bit != 0 {
            return Seen::Duplicate;
        }
        slot.mask[i / 64] |= bit;
        Seen::New
    }

    /// Restarts detected for `robot`.
    pub fn restarts(&self, robot: &str) -> u64 {
        self.robots.get(robot).map_or(0, |w| w.restarts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicates_out_of_order_stale_and_restart() {
        let mut d = Dedup::new(8);
        assert_eq!(d.insert("r1", 5, 0, 100), Seen::New);
        assert_eq!(d.insert("r1", 5, 1, 100), Seen::New);
        assert_eq!(d.insert("r1", 5, 0, 100), Seen::Duplicate);
        assert_eq!(d.insert("r1", 3, 0, 90), Seen::New, "late is fine");
        assert_eq!(d.insert("r1", 3, 0, 90), Seen::Duplicate);
        assert_eq!(d.insert("r2", 5, 0, 100), Seen::New, "robots are separate");
        assert_eq!(d.insert("r1", 20, 0, 200), Seen::New);
        assert_eq!(d.insert("r1", 5, 2, 100), Seen::Stale, "outside the window");
        assert_eq!(d.insert("r1", 13, 0, 150), Seen::New, "inside the window");
        // Frame 0 with a newer stamp: a restart, not a stale message.
        assert_eq!(d.insert("r1", 0, 0, 300), Seen::New);
        assert_eq!(d.restarts("r1"), 1);
        assert_eq!(d.insert("r1", 0, 0, 300), Seen::Duplicate);
        assert_eq!(d.insert("r1", 0, 255, 300), Seen::New);
    }
}
