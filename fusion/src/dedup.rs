//! Duplicate detection by `(robot_id, session, frame_seq, object_index)` in bounded memory.
//!
//! Zenoh's advanced subscriber re-delivers a publisher's cache when the server (re)starts and
//! retransmits missed samples, so repeats are normal traffic, not errors. Per robot, a ring of
//! `window` frame slots keeps a bitmask of the object indices seen in each frame: memory is
//! `window × 40` bytes per robot whatever the run length (16,384 frames ≈ 55 min at 5 Hz, 655 KB).
//!
//! **Agent restarts.** A robot that reboots numbers its frames from 0 again. Its agent draws a
//! new `session` at each start (`Observation::session`), so the server tells a new run from a
//! repeat by that number alone, whatever the robot's clock says: the first observation of a new
//! session retires the robot's current one (its window starts afresh) and later messages of a
//! retired session are refused as `stale` (they can only be leftovers of a process that is
//! gone; its publication cache died with it). The last [`RETIRED_SESSIONS`] retired sessions
//! are remembered per robot. One window per robot, not per session, keeps memory as it was.
//!
//! Within a session, a frame older than the window is refused as `stale` unless its stamp is
//! newer than the robot's newest one: for agents that send no session (0), that is how a
//! restart is detected, trusting the robot's clock (RELIABILITY.md, "Clock skew and reboots").
//!
//! **Frame jumps.** A frame more than the window plus [`FRAME_JUMP_SLACK`] ahead of its run's
//! newest, beyond what [`MAX_FRAME_RATE_HZ`] allows in the time its stamp says has passed, is
//! refused as a jump ([`Seen::Jump`]) and changes nothing: a frame number near 10¹⁵ (a bug, a
//! flipped bit) would otherwise make every later frame of the run look older than the window.
//! Stamps are trusted here only because the server refuses those far ahead of its own clock
//! before they reach the window ([`crate::validate::check_stamp`]).

use std::collections::{HashMap, VecDeque};

/// Retired sessions remembered per robot (older ones would be taken for new runs).
pub const RETIRED_SESSIONS: usize = 16;

/// Largest object index the masks hold (4 × 64 bits).
pub const MAX_OBJECT_INDEX: u32 = 255;

/// The fastest frame rate a run may number its frames at: a Kinect gives 30 frames a second;
/// a third of a margin for agents that number sub-frames.
pub const MAX_FRAME_RATE_HZ: u64 = 100;

/// Frames a run may jump ahead beyond its window whatever its stamps say (dropped frames,
/// stamps of coarse clocks).
pub const FRAME_JUMP_SLACK: u64 = 1_000;

/// What [`Dedup::insert`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// First time: recorded.
    New,
    /// Already recorded.
    Duplicate,
    /// Older than the window.
    Stale,
    /// Further ahead of its run's newest frame than any camera can go in the time its stamp
    /// says has passed: refused, the window unchanged.
    Jump,
}

#[derive(Debug, Clone)]
struct Slot {
    seq: u64,
    mask: [u64; 4],
}

#[derive(Debug, Clone)]
struct RobotWindow {
    session: u32,
    retired: VecDeque<u32>,
    slots: Vec<Slot>,
    newest_seq: u64,
    newest_stamp_ns: u64,
    restarts: u64,
    /// Distinct observations recorded for the current run (session).
    unique: u64,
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

    /// Records `(robot, session, seq, index)` unless seen; a new `session` (or, without
    /// sessions, a newer `stamp_ns` far behind the window) is an agent restart.
    pub fn insert(
        &mut self,
        robot: &str,
        session: u32,
        seq: u64,
        index: u32,
        stamp_ns: u64,
    ) -> Seen {
        let window = self.window;
        let w = match self.robots.get_mut(robot) {
            Some(w) => w,
            None => self.robots.entry(robot.to_owned()).or_insert(RobotWindow {
                session,
                retired: VecDeque::new(),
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
                unique: 0,
            }),
        };
        if session != w.session {
            if w.retired.contains(&session) {
                return Seen::Stale;
            }
            // A new run of the agent: retire the current one and start the window afresh.
            if w.retired.len() >= RETIRED_SESSIONS {
                w.retired.pop_front();
            }
            w.retired.push_back(w.session);
            w.session = session;
            for s in &mut w.slots {
                s.seq = u64::MAX;
            }
            w.newest_seq = seq;
            w.newest_stamp_ns = stamp_ns;
            w.restarts += 1;
            w.unique = 0;
        } else if seq > w.newest_seq
            && seq - w.newest_seq > max_jump(window, w.newest_stamp_ns, stamp_ns)
        {
            return Seen::Jump;
        } else if seq.saturating_add(window) <= w.newest_seq {
            if stamp_ns <= w.newest_stamp_ns {
                return Seen::Stale;
            }
            // The agent restarted and counts from 0 again.
            for s in &mut w.slots {
                s.seq = u64::MAX;
            }
            w.newest_seq = seq;
            w.restarts += 1;
            w.unique = 0;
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
        w.unique += 1;
        Seen::New
    }

    /// Distinct observations recorded for `robot`'s current run (since its session started,
    /// or since a restart was detected by the window).
    pub fn unique(&self, robot: &str) -> u64 {
        self.robots.get(robot).map_or(0, |w| w.unique)
    }

    /// Restarts detected for `robot`.
    pub fn restarts(&self, robot: &str) -> u64 {
        self.robots.get(robot).map_or(0, |w| w.restarts)
    }
}

/// The largest forward jump of a run's frame number from a frame stamped `newest_ns` to one
/// stamped `stamp_ns`: the window, the slack, and [`MAX_FRAME_RATE_HZ`] frames per second.
fn max_jump(window: u64, newest_ns: u64, stamp_ns: u64) -> u64 {
    let elapsed_s = stamp_ns.saturating_sub(newest_ns) / 1_000_000_000;
    window
        .saturating_add(FRAME_JUMP_SLACK)
        .saturating_add(elapsed_s.saturating_mul(MAX_FRAME_RATE_HZ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicates_out_of_order_stale_and_restart() {
        let mut d = Dedup::new(8);
        assert_eq!(d.insert("r1", 0, 5, 0, 100), Seen::New);
        assert_eq!(d.insert("r1", 0, 5, 1, 100), Seen::New);
        assert_eq!(d.insert("r1", 0, 5, 0, 100), Seen::Duplicate);
        assert_eq!(d.insert("r1", 0, 3, 0, 90), Seen::New, "late is fine");
        assert_eq!(d.insert("r1", 0, 3, 0, 90), Seen::Duplicate);
        assert_eq!(
            d.insert("r2", 0, 5, 0, 100),
            Seen::New,
            "robots are separate"
        );
        assert_eq!(d.insert("r1", 0, 20, 0, 200), Seen::New);
        assert_eq!(
            d.insert("r1", 0, 5, 2, 100),
            Seen::Stale,
            "outside the window"
        );
        assert_eq!(
            d.insert("r1", 0, 13, 0, 150),
            Seen::New,
            "inside the window"
        );
        // Frame 0 with a newer stamp: a restart, not a stale message.
        assert_eq!(d.insert("r1", 0, 0, 0, 300), Seen::New);
        assert_eq!(d.restarts("r1"), 1);
        assert_eq!(d.insert("r1", 0, 0, 0, 300), Seen::Duplicate);
        assert_eq!(d.insert("r1", 0, 0, 255, 300), Seen::New);
        assert_eq!(d.unique("r1"), 2, "counted from the restart");
        assert_eq!(d.unique("r2"), 1);
    }

    #[test]
    fn a_new_session_is_a_restart_whatever_the_clock() {
        let mut d = Dedup::new(1000);
        for seq in 0..50 {
            assert_eq!(d.insert("r1", 7, seq, 0, 1_000 + seq), Seen::New);
        }
        assert_eq!(d.insert("r1", 7, 3, 0, 1_003), Seen::Duplicate);
        // Rebooted with its clock an hour behind: frames from 0 again, stamps earlier.
        for seq in 0..10 {
            assert_eq!(
                d.insert("r1", 9, seq, 0, 10 + seq),
                Seen::New,
                "frame {seq}"
            );
        }
        assert_eq!(d.restarts("r1"), 1);
        assert_eq!(d.insert("r1", 9, 4, 0, 14), Seen::Duplicate);
        // A leftover of the dead run is refused, and does not disturb the new one.
        assert_eq!(d.insert("r1", 7, 49, 1, 1_049), Seen::Stale);
        assert_eq!(d.insert("r1", 9, 10, 0, 20), Seen::New);
        assert_eq!(d.insert("r1", 9, 4, 0, 14), Seen::Duplicate);
        assert_eq!(d.restarts("r1"), 1);
        // Another robot is not affected.
        assert_eq!(d.insert("r2", 7, 3, 0, 1_003), Seen::New);
    }

    #[test]
    fn retired_sessions_are_bounded() {
        let mut d = Dedup::new(4);
        for s in 1..=(RETIRED_SESSIONS as u32 + 2) {
            assert_eq!(d.insert("r1", s, 0, 0, 0), Seen::New, "session {s}");
        }
        assert_eq!(d.insert("r1", 2, 0, 0, 0), Seen::Stale, "remembered");
        assert_eq!(
            d.insert("r1", 1, 0, 0, 0),
            Seen::New,
            "forgotten: taken for a new run"
        );
    }

    #[test]
    fn a_frame_jump_no_camera_can_make_is_refused() {
        let mut d = Dedup::new(100);
        let s = 1_000_000_000u64;
        for seq in 0..50 {
            assert_eq!(d.insert("r1", 3, seq, 0, 10 * s + seq), Seen::New);
        }
        // A frame near 10^15 a moment later: refused, the run untouched.
        assert_eq!(
            d.insert("r1", 3, 1_000_000_000_000_000, 0, 10 * s + 60),
            Seen::Jump
        );
        assert_eq!(d.insert("r1", 3, 50, 0, 10 * s + 50), Seen::New);
        assert_eq!(d.insert("r1", 3, 49, 0, 10 * s + 49), Seen::Duplicate);
        assert_eq!(d.unique("r1"), 51);
        assert_eq!(d.restarts("r1"), 0);
        // The window plus the slack is always allowed; an hour later, 100 frames a second more.
        assert_eq!(
            d.insert("r1", 3, 50 + 100 + FRAME_JUMP_SLACK, 0, 10 * s + 70),
            Seen::New
        );
        let later = 3_600 * s;
        assert_eq!(d.insert("r1", 3, 300_000, 0, 10 * s + later), Seen::New);
        assert_eq!(
            d.insert("r1", 3, 300_000 + 2 * FRAME_JUMP_SLACK, 0, 10 * s + later),
            Seen::Jump
        );
    }
}
